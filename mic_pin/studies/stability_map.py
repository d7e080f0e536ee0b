"""Contact stability against stiff walls: wall stiffness x wall damping x estimator x control rate, MIC vs OIC.

Each point of the map is one run of the two-Panda wall push (:func:`mic_pin.scenarios.two_panda_wall_task`, a
short version: the box starts ``wall_gap`` from the wall and is pushed ``depth`` beyond it) against a penalty wall
of the given stiffness [N/m] and damping [N s/m] per contact point, scored by
:class:`~mic_pin.scenarios.TaskMetrics` (``stable``: at rest, settled, no chatter). The plant's step is chosen
from the wall so that the contact's fastest mode is resolved (:func:`plant_step`); the controller runs at the
given control period. ``mic-pin stiffness`` runs the map and writes the figure and the table.

Example (one point):
    >>> from mic_pin.studies.stability_map import MapEstimator, run_map_point
    >>> p = run_map_point("mic", 1e7, 200.0, MapEstimator("vd 50 ms", "velocity_difference", 0.05))  # doctest: +SKIP
    >>> p.stable, p.contact_losses_steady  # doctest: +SKIP
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

from mic_pin.core.estimation import DEFAULT_FILTER_TIME_CONSTANT, make_estimator
from mic_pin.exceptions import InvalidInputError
from mic_pin.scenarios.task import run_task
from mic_pin.scenarios.wall_tasks import two_panda_wall_task

__all__ = [
    "DEFAULT_ESTIMATORS",
    "MapEstimator",
    "MapPoint",
    "boundary",
    "map_table_markdown",
    "plant_step",
    "run_map_point",
    "stability_map",
]


@dataclass(frozen=True)
class MapEstimator:
    """One estimator column of the map.

    Attributes:
        label: Shown in the figure and the table.
        name: A :func:`mic_pin.core.estimation.make_estimator` name, or None for the controller's default
            (MIC (A.3), OIC (A.2)).
        filter_time_constant: Low-pass time constant [s] (0: unfiltered).
    """

    label: str
    name: str | None
    filter_time_constant: float


#: The library's default (the controller's estimator, low-passed) against the raw and a 10 ms low-pass.
DEFAULT_ESTIMATORS: tuple[MapEstimator, ...] = (
    MapEstimator("raw", None, 0.0),
    MapEstimator("10 ms low-pass", None, 0.01),
    MapEstimator(f"default ({1e3 * DEFAULT_FILTER_TIME_CONSTANT:g} ms low-pass)", None, DEFAULT_FILTER_TIME_CONSTANT),
)


@dataclass(frozen=True)
class MapPoint:
    """One run of the map (its settings and the verdict; forces [N], times [s]).

    Attributes:
        controller: ``"mic"`` or ``"oic"``.
        wall_stiffness: Per contact point [N/m].
        wall_damping: Per contact point [N s/m].
        estimator: The estimator's label.
        filter_time_constant: [s].
        control_period: [s].
        dt: The plant's step [s].
        stable: :attr:`mic_pin.scenarios.TaskMetrics.stable`.
        chatter: :attr:`mic_pin.scenarios.TaskMetrics.chatter`.
        reasons: The failed chatter tests, comma-separated.
        contact_force_steady: Mean steady normal force [N].
        contact_force_predicted: The impedance's prediction [N].
        contact_force_spread: Peak-to-peak steady normal force [N].
        contact_force_peak: [N].
        contact_losses: After the first contact.
        contact_losses_steady: In the steady window.
        torque_saturated: Any command beyond the actuator limit.
        final_speed: [m/s].
        wall_time: Simulation wall time [s].
    """

    controller: str
    wall_stiffness: float
    wall_damping: float
    estimator: str
    filter_time_constant: float
    control_period: float
    dt: float
    stable: bool
    chatter: bool
    reasons: str
    contact_force_steady: float
    contact_force_predicted: float
    contact_force_spread: float
    contact_force_peak: float
    contact_losses: int
    contact_losses_steady: int
    torque_saturated: bool
    final_speed: float
    wall_time: float

    def as_dict(self) -> dict[str, Any]:
        """A flat dict (one table row)."""
        return asdict(self)


def plant_step(
    wall_stiffness: float, mass: float, points: int, control_period: float, resolution: float = 0.3
) -> float:
    """The plant step [s]: the control period divided until the contact mode is resolved.

    .. math:: \\Delta t = T_c / \\lceil T_c \\omega_w / r \\rceil, \\qquad \\omega_w = \\sqrt{K k_w / m}

    with ``resolution`` r [rad per step] (RK4 is stable to 2.8 rad per step; 0.3 keeps it accurate).

    Args:
        wall_stiffness: Per contact point [N/m].
        mass: The object's mass [kg] (the arms' reflected inertia only lowers the mode).
        points: Contact points touching (K).
        control_period: [s].
        resolution: Largest phase advance of the contact mode per step [rad].
    """
    omega = math.sqrt(max(points, 1) * float(wall_stiffness) / float(mass))
    n = max(1, math.ceil(control_period * omega / resolution))
    return control_period / n


def run_map_point(
    controller: str,
    wall_stiffness: float,
    wall_damping: float,
    estimator: MapEstimator,
    *,
    control_period: float = 1e-3,
    duration: float = 1.2,
    wall_gap: float = 0.02,
    move_time: float = 0.4,
    depth: float = 0.08,
) -> MapPoint:
    """One run of the map (see the module docstring).

    Raises:
        InvalidInputError: a controller other than ``"mic"`` or ``"oic"``.
    """
    if controller not in ("mic", "oic"):
        raise InvalidInputError(
            f"the stability map compares 'mic' and 'oic', got {controller!r}", name="controller", value=controller
        )
    task = two_panda_wall_task(
        wall_stiffness=wall_stiffness,
        wall_damping=wall_damping,
        wall_gap=wall_gap,
        move_time=move_time,
        depth=depth,
        duration=duration,
    )
    default = "velocity_difference" if controller == "mic" else "commanded"
    est = make_estimator(estimator.name or default, filter_time_constant=estimator.filter_time_constant)
    dt = plant_step(wall_stiffness, task.scene.payload.mass, 4, control_period)
    run = run_task(task, controller, estimator=est, dt=dt, control_period=control_period)
    m = run.metrics
    return MapPoint(
        controller=controller,
        wall_stiffness=float(wall_stiffness),
        wall_damping=float(wall_damping),
        estimator=estimator.label,
        filter_time_constant=estimator.filter_time_constant,
        control_period=control_period,
        dt=dt,
        stable=m.stable,
        chatter=m.chatter,
        reasons=",".join(m.chatter_reasons),
        contact_force_steady=m.contact_force_steady,
        contact_force_predicted=float(m.contact_force_predicted or math.nan),
        contact_force_spread=m.contact_force_spread,
        contact_force_peak=m.contact_force_peak,
        contact_losses=m.contact_losses,
        contact_losses_steady=m.contact_losses_steady,
        torque_saturated=m.torque_saturated,
        final_speed=m.final_speed,
        wall_time=m.wall_time,
    )


def stability_map(
    stiffnesses: Sequence[float],
    dampings: Sequence[float],
    estimators: Sequence[MapEstimator] = DEFAULT_ESTIMATORS,
    controllers: Sequence[str] = ("mic", "oic"),
    control_periods: Sequence[float] = (1e-3,),
    *,
    duration: float = 1.2,
    on_point: Callable[[MapPoint], None] | None = None,
) -> list[MapPoint]:
    """Every combination of the axes, run one after the other (``on_point`` is called after each)."""
    out = []
    for cp in control_periods:
        for est in estimators:
            for ctl in controllers:
                for b in dampings:
                    for k in stiffnesses:
                        p = run_map_point(ctl, k, b, est, control_period=cp, duration=duration)
                        out.append(p)
                        if on_point is not None:
                            on_point(p)
    return out


def boundary(points: Iterable[MapPoint]) -> list[str]:
    """One sentence per (controller, estimator, control period, damping): the stiffnesses where it settles.

    "settles up to K" means stable at every mapped stiffness <= K and not at the next one; "settles at all" and
    "chatters at all" name the extremes.
    """
    groups: dict[tuple[str, str, float, float], list[MapPoint]] = {}
    for p in points:
        groups.setdefault((p.controller, p.estimator, p.control_period, p.wall_damping), []).append(p)
    lines = []
    for (ctl, est, cp, b), ps in groups.items():
        ps = sorted(ps, key=lambda q: q.wall_stiffness)
        ok = [q.stable for q in ps]
        head = f"{ctl.upper()}, {est}, control period {1e3 * cp:g} ms, damping {b:g} N s/m:"
        if all(ok):
            lines.append(f"{head} settles at every stiffness ({ps[0].wall_stiffness:g}-{ps[-1].wall_stiffness:g} N/m)")
        elif not any(ok):
            lines.append(f"{head} chatters at every stiffness ({ps[0].wall_stiffness:g}-{ps[-1].wall_stiffness:g} N/m)")
        else:
            first_bad = ok.index(False)
            last = f"{ps[first_bad - 1].wall_stiffness:g} N/m" if first_bad > 0 else "none"
            tail = "" if not any(ok[first_bad:]) else " (not monotone: see the table)"
            lines.append(f"{head} settles up to {last}, chatters from {ps[first_bad].wall_stiffness:g} N/m{tail}")
    return lines


def map_table_markdown(points: Sequence[MapPoint]) -> str:
    """The map as a Markdown table (one row per run)."""
    head = (
        "| controller | estimator | T_c [ms] | k_w [N/m] | b_w [N s/m] | dt [us] | stable | chatter tests failed | "
        "steady / predicted [N] | spread [N] | peak [N] | losses (steady) | saturated |"
    )
    rows = [head, "|" + "---|" * 13]
    for p in points:
        rows.append(
            f"| {p.controller.upper()} | {p.estimator} | {1e3 * p.control_period:g} | {p.wall_stiffness:.0e} | "
            f"{p.wall_damping:g} | {1e6 * p.dt:.0f} | {'yes' if p.stable else 'no'} | {p.reasons or '-'} | "
            f"{p.contact_force_steady:.2f} / {p.contact_force_predicted:.2f} | {p.contact_force_spread:.2f} | "
            f"{p.contact_force_peak:.0f} | {p.contact_losses} ({p.contact_losses_steady}) | "
            f"{'yes' if p.torque_saturated else 'no'} |"
        )
    return "\n".join(rows) + "\n"
