"""Friction demo: two Pandas hold a box by frictional contacts and carry it into a wall.

MIC with and without the internal-force QP.

The plant (:func:`mic_pin.scenarios.two_panda_wall_task`: rigid, bilateral grasps on the box's ±y faces) never lets a
hand slip, but each hand is *modelled* as a soft-finger contact (:class:`SoftFingerContact`: Coulomb coefficient
mu, torsional coefficient gamma, normal into the box). At every tick the true wrist wrench (the wrench the EE
applies on the box, world-aligned at the EE origin, which the rigid grasp holds on the grasp point) is expressed in
the contact's frame and its margins inside the TRUE friction cone are recorded (:func:`friction_margins`):

.. math::

    m_t = \\mu f_n - \\|f - f_n n\\| \\ [N], \\qquad m_\\tau = \\gamma f_n - |n^T \\tau| \\ [N\\,m],
    \\qquad f_n = n^T f.

A negative margin means a real frictional contact would slip there. The task runs twice:

- ``"qp"``: MIC with :class:`mic_pin.internal_forces.FrictionQPSolver` (squeeze reference, minimum normal force,
  pyramid margin delta);
- ``"min_norm"``: MIC with the paper's minimum-norm wrenches (20), ``F_int = 0``. Held from the sides with zero
  squeeze, the box's weight and the wall's push are carried by tangential force alone: f_n = 0, so m_t < 0.

The sample at t = 0 is left out of the margins: it is the wrench under the torque held before the first command
acts (see :mod:`mic_pin.sim.simulator`: sensors read the state before the new command);
:func:`mic_pin.scenarios.run_task` warm-starts the plant, so that torque is the controller's own first command, not
zero.

Example::

    from mic_pin.apps.friction_demo import FrictionDemoSettings, run_friction_demo

    res = run_friction_demo(FrictionDemoSettings(), out="out/friction")
    res.metrics["qp"]["min_margin"], res.metrics["min_norm"]["min_margin"]
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from mic_pin.apps._report import json_clean, task_replay, write_json
from mic_pin.exceptions import InvalidInputError
from mic_pin.internal_forces.contacts import SoftFingerContact, friction_margins
from mic_pin.internal_forces.mic_solver import FrictionQPSolver, FrictionQPStats, QPDiagnostics
from mic_pin.scenarios import CooperativeTask, TaskRun, run_task, two_panda_wall_task

if TYPE_CHECKING:
    from mic_pin.sim import SimResult

__all__ = [
    "VARIANTS",
    "FrictionDemoResult",
    "FrictionDemoSettings",
    "FrictionRun",
    "MarginSeries",
    "friction_contacts",
    "friction_figure",
    "friction_task",
    "margin_series",
    "run_friction_demo",
    "run_variant",
    "summary_lines",
]

VARIANTS: tuple[str, ...] = ("qp", "min_norm")
_LABELS = {"qp": "MIC + friction QP", "min_norm": "MIC min-norm (paper's (20))"}
_COLORS = {"qp": "tab:blue", "min_norm": "tab:red"}


@dataclass(frozen=True)
class FrictionDemoSettings:
    """What the friction demo simulates (units in brackets).

    Attributes:
        mu: Coulomb friction coefficient of both hands.
        gamma: Torsional friction coefficient [m].
        facets: Faces of the QP's inscribed pyramid.
        squeeze: The QP's preferred normal force per hand [N] (its reference internal force).
        f_min: Minimum normal force per hand [N] (QP constraint).
        f_max: Maximum normal force per hand [N] (QP constraint; ``inf`` for none).
        margin: Pyramid safety margin delta [N] (QP constraint; the true-cone margin of the plan is >= delta).
        box_mass: [kg]. depth: Where the reference ends beyond the wall [m]. wall_gap: Initial gap [m].
        move_time: Duration of the minimum-jerk approach [s]. duration: Simulated time [s].
        wall_stiffness: Penalty stiffness per box corner [N/m]. wall_damping: Per corner [N s/m].
        dt: Physics step = control period [s]. integrator: ``"euler"``, ``"rk2"`` or ``"rk4"``.
        solver: ``"persistent"`` (warm-started OSQP) or a qpsolvers backend name.
        torque_limits: Give the QP each Panda's joint-torque limits (the URDF efforts) as constraints
            (see :class:`FrictionQPSolver`).
        with_geometry: Load the Pandas' meshes (for replays).
    """

    mu: float = 0.6
    gamma: float = 0.02
    facets: int = 8
    squeeze: float = 50.0
    f_min: float = 20.0
    f_max: float = 200.0
    margin: float = 5.0
    box_mass: float = 2.5
    depth: float = 0.08
    wall_gap: float = 0.1
    move_time: float = 1.5
    duration: float = 2.5
    wall_stiffness: float = 2e4
    wall_damping: float = 50.0
    dt: float = 1e-3
    integrator: str = "rk4"
    solver: str = "persistent"
    torque_limits: bool = False
    with_geometry: bool = False

    @classmethod
    def fast(cls, **overrides: Any) -> FrictionDemoSettings:
        """A short run (through the impact, 1.2 s, Euler) for tests and ``MIC_PIN_FAST=1`` notebooks."""
        return replace(cls(duration=1.2, integrator="euler"), **overrides)


@dataclass(frozen=True)
class MarginSeries:
    """Per-contact friction quantities of the recorded true wrist wrenches (time along axis 0; t = 0 left out).

    Attributes:
        t: Time [s], (T,).
        tangential: True-cone margin mu f_n - ||f_t|| [N], (T, n).
        torsional: gamma f_n - |n^T tau| [N m], (T, n).
        normal_force: f_n [N], (T, n).
        tangential_force: ||f_t|| [N], (T, n).
        tangential_torque: ||tau - (n^T tau) n||, torque a soft finger cannot transmit (the rigid plant grasp
            does) [N m], (T, n).
    """

    t: np.ndarray
    tangential: np.ndarray
    torsional: np.ndarray
    normal_force: np.ndarray
    tangential_force: np.ndarray
    tangential_torque: np.ndarray


@dataclass
class FrictionRun:
    """One variant's run.

    Attributes:
        variant: ``"qp"`` or ``"min_norm"``.
        run: The :class:`mic_pin.scenarios.TaskRun` (record, series, metrics).
        margins: The :class:`MarginSeries` of the true wrist wrenches.
        stats: The QP's counters (None for min-norm).
    """

    variant: str
    run: TaskRun
    margins: MarginSeries
    stats: FrictionQPStats | None = None


@dataclass
class FrictionDemoResult:
    """Both runs, the metrics and the files written.

    Attributes:
        settings: What ran. task: The task. contacts: The contact models.
        runs: Per variant, its :class:`FrictionRun`.
        metrics: JSON-ready numbers (see :func:`run_friction_demo`).
        files: Paths written (figure, metrics).
    """

    settings: FrictionDemoSettings
    task: CooperativeTask
    contacts: list[SoftFingerContact]
    runs: dict[str, FrictionRun]
    metrics: dict[str, Any]
    files: list[Path] = field(default_factory=list)


def friction_contacts(settings: FrictionDemoSettings) -> list[SoftFingerContact]:
    """The two hands as soft-finger contacts.

    Arm 0 on the -y face (normal +y into the box), arm 1 on the +y face (normal -y); normals in the box frame,
    pyramids oriented with t1 = +x (the push direction).
    """
    kw: dict[str, Any] = {
        "mu": settings.mu,
        "gamma": settings.gamma,
        "f_min": settings.f_min,
        "f_max": settings.f_max,
        "facets": settings.facets,
        "margin": settings.margin,
        "tangent": np.array([1.0, 0.0, 0.0]),
    }
    return [SoftFingerContact(normal=np.array([0.0, s, 0.0]), **kw) for s in (1.0, -1.0)]


def friction_task(settings: FrictionDemoSettings) -> CooperativeTask:
    """The two-Panda wall task with the settings' box, wall and approach (rigid grasps on the ±y faces)."""
    return two_panda_wall_task(
        box_mass=settings.box_mass,
        depth=settings.depth,
        wall_gap=settings.wall_gap,
        move_time=settings.move_time,
        duration=settings.duration,
        wall_stiffness=settings.wall_stiffness,
        wall_damping=settings.wall_damping,
        with_geometry=settings.with_geometry,
    )


def margin_series(result: SimResult, contacts: Sequence[SoftFingerContact], *, skip_first: bool = True) -> MarginSeries:
    """Friction margins of the recorded TRUE wrist wrenches ``wrist_wrench_true{i}`` in each contact's frame.

    Args:
        result: A recorded run of the two-Panda task (arm i holds contact i).
        contacts: The contact models (normals in the box frame).
        skip_first: Leave out the t = 0 sample (the wrench under the initial torques, before any command).
    """
    t = np.asarray(result["t"], dtype=float)
    quat = np.asarray(result["object_quaternion"], dtype=float)
    n = len(contacts)
    keys = [
        f"wrist_wrench_true{i}" if f"wrist_wrench_true{i}" in result.series else f"wrist_wrench{i}" for i in range(n)
    ]
    W = np.stack([np.asarray(result[k], dtype=float) for k in keys], axis=1)  # (T, n, 6)
    start = 1 if skip_first and t.shape[0] > 1 else 0
    T = t.shape[0] - start
    out = {k: np.zeros((T, n)) for k in ("tan", "tors", "fn", "ft", "tilt")}
    for j, k in enumerate(range(start, t.shape[0])):
        q = quat[k]
        R = pin.Quaternion(q[3], q[0], q[1], q[2]).normalized().toRotationMatrix()
        fm = friction_margins(list(W[k]), contacts, rotation=R)
        out["tan"][j] = fm.tangential
        out["fn"][j] = fm.normal_force
        out["ft"][j] = np.array([c.mu for c in contacts]) * fm.normal_force - fm.tangential
        out["tors"][j, list(fm.torsional_index)] = fm.torsional
        out["tilt"][j, list(fm.torsional_index)] = fm.tangential_torque
    return MarginSeries(
        t=t[start:],
        tangential=out["tan"],
        torsional=out["tors"],
        normal_force=out["fn"],
        tangential_force=out["ft"],
        tangential_torque=out["tilt"],
    )


def run_variant(
    task: CooperativeTask,
    contacts: Sequence[SoftFingerContact],
    variant: str,
    settings: FrictionDemoSettings,
    *,
    progress: bool = False,
) -> FrictionRun:
    """Simulate one variant (``"qp"`` or ``"min_norm"``) of the task and compute its margins.

    Raises:
        InvalidInputError: unknown variant.
    """
    if variant not in VARIANTS:
        raise InvalidInputError(
            f"unknown variant {variant!r}; valid: {', '.join(VARIANTS)}", name="variant", value=variant
        )
    stats: FrictionQPStats | None = None
    if variant == "qp":
        limits = (
            [np.asarray(r.model.effortLimit, dtype=float) for r in task.scene.robots]
            if settings.torque_limits
            else None
        )
        solver = FrictionQPSolver(contacts, squeeze=settings.squeeze, solver=settings.solver, torque_limits=limits)
        ctl: Any = QPDiagnostics(
            task.make_controller("mic", internal_force_solver=solver, estimator=_ESTIMATOR), solver
        )
        run = run_task(
            task,
            ctl,
            dt=settings.dt,
            integrator=settings.integrator,  # type: ignore[arg-type]
            label=_LABELS[variant],
            progress=progress,
        )
        stats = solver.stats
    else:
        run = run_task(
            task,
            "mic",
            estimator=_ESTIMATOR,
            dt=settings.dt,
            integrator=settings.integrator,  # type: ignore[arg-type]
            label=_LABELS[variant],
            progress=progress,
        )
    return FrictionRun(variant=variant, run=run, margins=margin_series(run.result, contacts), stats=stats)


#: The demo pins the unfiltered (A.3): its friction plan needs the impact's contact force as it happens (the
#: library default's 50 ms low-pass lags it, and the plan's margins go negative at the impact).
_ESTIMATOR = "velocity_difference"


def _variant_metrics(fr: FrictionRun) -> dict[str, Any]:
    m = fr.margins
    i = np.unravel_index(int(np.argmin(m.tangential)), m.tangential.shape) if m.t.size else (0, 0)
    met = fr.run.metrics
    out: dict[str, Any] = {
        "completed": bool(met.completed),
        "min_margin": [float(x) for x in m.tangential.min(axis=0)],
        "min_margin_time": float(m.t[i[0]]) if m.t.size else math.nan,
        "negative_margin_fraction": [float(x) for x in (m.tangential < 0.0).mean(axis=0)],
        "min_torsional_margin": [float(x) for x in m.torsional.min(axis=0)],
        "normal_force_min": [float(x) for x in m.normal_force.min(axis=0)],
        "normal_force_max": [float(x) for x in m.normal_force.max(axis=0)],
        "tangential_force_peak": [float(x) for x in m.tangential_force.max(axis=0)],
        "untransmittable_torque_peak": [float(x) for x in m.tangential_torque.max(axis=0)],
        "t_contact": met.t_contact,
        "contact_force_peak": float(met.contact_force_peak),
        "contact_force_steady": float(met.contact_force_steady),
        "object_error_rms_free": float(met.object_error_rms_free),
        "wall_time": float(met.wall_time),
    }
    if fr.stats is not None:
        s = fr.stats
        times = np.asarray(s.solve_times) * 1e6
        planned = np.asarray(fr.run.result["ctrl/qp_margin"], dtype=float)
        out.update(
            {
                "qp_calls": s.calls,
                "qp_found": s.found,
                "qp_fallback": s.fallback,
                "qp_fallback_reasons": s.reasons,
                "qp_solve_time_median_us": float(np.median(times)) if times.size else math.nan,
                "qp_solve_time_p99_us": float(np.percentile(times, 99)) if times.size else math.nan,
                "planned_min_margin": [float(x) for x in planned.min(axis=0)],
            }
        )
    return out


def run_friction_demo(
    settings: FrictionDemoSettings | None = None,
    out: str | Path | None = None,
    *,
    variants: Sequence[str] = VARIANTS,
    progress: bool = False,
) -> FrictionDemoResult:
    """Run the variants and compute the metrics; with ``out``, write the figure and the metrics there.

    The files are ``fig_friction_margins.png`` and ``friction_metrics.json``.

    Metrics per variant: ``min_margin`` (per contact, [N]; true cone, true wrist wrenches), its time, the fraction
    of ticks with a negative margin, ``min_torsional_margin`` [N m], normal-force range [N], peak tangential force
    [N], the task's contact metrics; for the QP also ``qp_calls``, ``qp_found``, ``qp_fallback`` (with reasons),
    the median and 99th-percentile adapter time per tick [us] and the planned (QP) minimum margin [N].

    Raises:
        InvalidInputError: an unknown variant.
    """
    st = settings or FrictionDemoSettings()
    task = friction_task(st)
    contacts = friction_contacts(st)
    runs = {v: run_variant(task, contacts, v, st, progress=progress) for v in variants}
    metrics: dict[str, Any] = {"settings": asdict(st), **{v: _variant_metrics(r) for v, r in runs.items()}}
    res = FrictionDemoResult(settings=st, task=task, contacts=contacts, runs=runs, metrics=metrics)
    if out is not None:
        d = Path(out)
        d.mkdir(parents=True, exist_ok=True)
        res.files.append(friction_figure(res, d / "fig_friction_margins.png"))
        res.files.append(write_json(d / "friction_metrics.json", metrics))
    return res


def friction_figure(res: FrictionDemoResult, path: str | Path | None = None) -> Any:
    """Margins, normal forces and the wall's force over time for every variant.

    Saved to ``path`` when given (returns the path), else the matplotlib figure is returned.
    """
    from mic_pin.viz.figures import pyplot

    plt = pyplot()  # the user's backend is left alone (matplotlib goes headless by itself without a display)

    fig, axes = plt.subplots(4, 1, figsize=(10, 11), sharex=True)
    styles = ["-", "--"]
    for v, fr in res.runs.items():
        m = fr.margins
        for i in range(m.tangential.shape[1]):
            kw: dict[str, Any] = {
                "color": _COLORS.get(v, "k"),
                "ls": styles[i % 2],
                "lw": 1.4,
                "label": f"{_LABELS.get(v, v)}, hand {i}",
            }
            axes[0].plot(m.t, m.tangential[:, i], **kw)
            axes[1].plot(m.t, m.torsional[:, i], **kw)
            axes[2].plot(m.t, m.normal_force[:, i], **kw)
        s = fr.run.series
        axes[3].plot(s.t, s.contact_normal, color=_COLORS.get(v, "k"), label=_LABELS.get(v, v))
    for ax in axes[:2]:
        ax.axhline(0.0, color="k", lw=0.8)
    t_c = next((fr.run.metrics.t_contact for fr in res.runs.values() if fr.run.metrics.t_contact is not None), None)
    if t_c is not None:
        for ax in axes:
            ax.axvline(t_c, color="gray", ls=":", lw=1.0)
    st = res.settings
    axes[0].set_ylabel("friction margin\nmu f_n - |f_t| [N]")
    axes[0].set_title(
        f"Two Pandas hold a {st.box_mass:g} kg box by friction (mu = {st.mu:g}, gamma = {st.gamma:g} m) "
        f"and push it into a wall (dotted: impact)"
    )
    axes[1].set_ylabel("torsional margin\ngamma f_n - |tau_n| [N m]")
    axes[2].set_ylabel("normal force f_n [N]")
    axes[3].set_ylabel("wall force [N]")
    axes[3].set_xlabel("t [s]")
    axes[0].legend(fontsize=8, ncol=2)
    axes[3].legend(fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    if path is None:
        return fig
    p = Path(path)
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def summary_lines(metrics: Mapping[str, Any]) -> list[str]:
    """A few lines of text with the headline numbers of :func:`run_friction_demo`'s metrics."""
    lines = []
    for v in VARIANTS:
        if v not in metrics:
            continue
        m = metrics[v]
        mm = ", ".join(f"{x:.2f}" for x in m["min_margin"])
        lines.append(
            f"{_LABELS[v]}: min friction margin per hand [{mm}] N at t = {m['min_margin_time']:.3f} s; "
            f"min torsional margin {min(m['min_torsional_margin']):.3f} N m; normal force "
            f"{min(m['normal_force_min']):.1f} .. {max(m['normal_force_max']):.1f} N; wall force peak "
            f"{m['contact_force_peak']:.0f} N"
        )
        if "qp_calls" in m:
            lines.append(
                f"  QP: {m['qp_calls']} ticks, found {m['qp_found']}, fallback {m['qp_fallback']}; "
                f"{m['qp_solve_time_median_us']:.0f} us median per tick (p99 {m['qp_solve_time_p99_us']:.0f}"
                f" us); planned min margin {min(m['planned_min_margin']):.2f} N"
            )
    return lines


def run_cli(args: Any) -> dict[str, Any]:
    """Entry point of ``mic-pin friction``; returns the metrics.

    Runs both variants and writes ``fig_friction_margins.png``, ``metrics.json`` and ``replay.html`` (the QP run)
    into ``args.out``.
    """
    out = Path(args.out)
    settings = FrictionDemoSettings.fast() if getattr(args, "fast", False) else FrictionDemoSettings()
    res = run_friction_demo(settings, progress=not getattr(args, "no_progress", False))
    friction_figure(res, out / "fig_friction_margins.png")
    metrics = json_clean(res.metrics)
    write_json(out / "metrics.json", metrics)
    if "qp" in res.runs:
        task_replay(
            res.runs["qp"].run,
            out / "replay.html",
            title="mic-pin friction: two Pandas, MIC with the internal-force QP",
        )
    print("\n".join(summary_lines(res.metrics)))
    return dict(metrics)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m mic_pin.apps.friction_demo [--out DIR] [--fast] [--set key=value ...]``: run, print, write files."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m mic_pin.apps.friction_demo", description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="out/friction", help="output folder (figure, metrics JSON)")
    parser.add_argument("--fast", action="store_true", help="the short run of FrictionDemoSettings.fast()")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a FrictionDemoSettings field, e.g. --set mu=0.3 --set wall_stiffness=1e5",
    )
    args = parser.parse_args(argv)
    overrides: dict[str, Any] = {}
    fields = FrictionDemoSettings.__dataclass_fields__
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep or key not in fields:
            raise InvalidInputError(
                f"--set expects KEY=VALUE with KEY one of {sorted(fields)}, got {item!r}", name="set", value=item
            )
        default = getattr(FrictionDemoSettings(), key)
        overrides[key] = (value.lower() in ("1", "true", "yes")) if isinstance(default, bool) else type(default)(value)
    settings = FrictionDemoSettings.fast(**overrides) if args.fast else FrictionDemoSettings(**overrides)
    res = run_friction_demo(settings, out=args.out)
    print("\n".join(summary_lines(res.metrics)))
    print("written:", ", ".join(str(p) for p in res.files))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
