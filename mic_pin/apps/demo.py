"""The demo (``mic-pin demo --out DIR``, ``make demo``): two Pandas carry a box into a wall.

Under MIC, OIC and per-arm impedance; then a model-mismatch study and the same comparison on three Pandas.

What runs (``metrics.json`` records the wall time of a run; docs/demo_results.md the measured figures):

1. **Two Pandas** (:func:`mic_pin.scenarios.two_panda_wall_task`): a 2.5 kg box, rigid grasps, moved 0.18 m by a 1 s
   minimum-jerk segment whose end lies 8 cm beyond a wall 10 cm ahead; 2 s in all. MIC, OIC and per-arm impedance
   with the same gains (:func:`mic_pin.scenarios.default_gains`).
2. **Model mismatch**: MIC and OIC again with the controllers' object mass (and inertia) at 0.7 and 1.3 times
   the truth. Per-arm impedance has no object model, so it is not rerun.
3. **Three Pandas** (:func:`mic_pin.scenarios.three_panda_wall_task`): a 3 kg box, two arms at its sides and one on
   its top face, the same wall task; the three controllers.
4. **Compliant wrists** (:func:`mic_pin.scenarios.compliant_wrist_wall_task`, :mod:`mic_pin.apps.compliant_demo`):
   the two-Panda task with each hand holding the box through a lightly damped RCC; the three controllers.

Plant: Pinocchio constrained dynamics, RK4, physics step = control period = 1 ms (the peak contact force changes
by < 1 % from 1 ms to 0.25 ms), Panda torque limits from the URDF, perfect sensors.

Written to ``--out``: ``fig_object_error.png``, ``fig_contact_force.png``, ``fig_internal_force.png``,
``fig_ee_error.png``, ``fig_mismatch.png``, ``fig_three_panda.png``, ``fig_compliant_wrist.png``, ``metrics.json``
and ``replay.html`` (the
MIC two-Panda run, offline Meshcat page drawn with the collision meshes, with the wall and force arrows).
``--fast`` runs only the two-Panda comparison for 0.8 s (Euler) and skips the rest (for tests).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mic_pin.apps._report import events_markdown, json_clean, run_events, task_replay, write_json
from mic_pin.apps.compliant_demo import compliant_figure, compliant_metrics, compliant_table
from mic_pin.exceptions import InvalidInputError
from mic_pin.scenarios import (
    CONTROLLER_KINDS,
    CooperativeTask,
    TaskRun,
    TaskSeries,
    compliant_wrist_wall_task,
    run_task,
    three_panda_wall_task,
    two_panda_wall_task,
)

if TYPE_CHECKING:
    from mic_pin.sim import Integrator

__all__ = ["DemoResult", "DemoSettings", "report_markdown", "run_cli", "run_demo", "summary", "task_replay"]

_COLORS = {"mic": "tab:blue", "oic": "tab:orange", "impedance": "tab:green"}
_NAMES = {"mic": "MIC", "oic": "OIC", "impedance": "per-arm impedance"}


@dataclass(frozen=True)
class DemoSettings:
    """What the demo simulates.

    Attributes:
        box_mass: Two-Panda box mass [kg].
        three_arm_box_mass: Three-Panda box mass [kg].
        depth: How far the reference ends beyond the wall [m].
        wall_gap: Initial gap between the box and the wall [m].
        move_time: Duration of the point-to-point segment [s].
        duration: Run length [s].
        dt: Physics step [s].
        control_period: Controller period [s].
        integrator: Plant integrator.
        mismatch_scales: Object-mass factors of the controllers' models in the mismatch study.
        mismatch: Run the mismatch study.
        three_arms: Run the three-Panda comparison.
        compliant: Run the compliant-wrist comparison.
    """

    box_mass: float = 2.5
    three_arm_box_mass: float = 3.0
    depth: float = 0.08
    wall_gap: float = 0.1
    move_time: float = 1.0
    duration: float = 2.0
    dt: float = 1e-3
    control_period: float = 1e-3
    integrator: Integrator = "rk4"
    mismatch_scales: tuple[float, ...] = (0.7, 1.3)
    mismatch: bool = True
    three_arms: bool = True
    compliant: bool = True

    @classmethod
    def fast(cls) -> DemoSettings:
        """The ``--fast`` settings: two Pandas only, 0.8 s (just past the impact), Euler steps."""
        return cls(duration=0.8, integrator="euler", mismatch=False, three_arms=False, compliant=False)


@dataclass
class DemoResult:
    """Everything the demo produced.

    Attributes:
        settings: The settings used.
        runs: Two-Panda runs by controller kind.
        mismatch: Mismatch runs: kind -> mass factor -> run.
        three_arm_runs: Three-Panda runs by controller kind.
        compliant_runs: Compliant-wrist runs by controller kind.
        metrics: The content of ``metrics.json``.
        files: Paths written.
    """

    settings: DemoSettings
    runs: dict[str, TaskRun]
    mismatch: dict[str, dict[float, TaskRun]] = field(default_factory=dict)
    three_arm_runs: dict[str, TaskRun] = field(default_factory=dict)
    compliant_runs: dict[str, TaskRun] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)


def run_cli(args: argparse.Namespace) -> dict[str, Any]:
    """Entry point of ``mic-pin demo``: ``args.out`` (folder), ``args.fast``, ``args.no_progress``.

    Returns:
        The metrics written to ``metrics.json`` (a short summary is what the CLI prints).
    """
    out = Path(getattr(args, "out", "out/demo"))
    settings = DemoSettings.fast() if getattr(args, "fast", False) else DemoSettings()
    res = run_demo(out, settings, progress=not getattr(args, "no_progress", False))
    return summary(res.metrics)


def summary(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """The headline numbers of ``metrics.json`` (what the command line prints)."""
    keys = (
        "stable",
        "chatter",
        "object_error_rms_free",
        "object_error_final",
        "contact_force_peak",
        "contact_force_steady",
        "contact_force_predicted",
        "internal_force_peak",
        "torque_saturated",
    )
    out: dict[str, Any] = {"mode": metrics.get("mode")}
    for kind, m in metrics.get("two_panda", {}).items():
        out[kind] = {k: m.get(k) for k in keys}
    out["wall_time"] = metrics.get("wall_time")
    return out


def run_demo(out: str | Path, settings: DemoSettings | None = None, *, progress: bool = True) -> DemoResult:
    """Run the demo and write its figures, ``metrics.json`` and ``replay.html`` into ``out``.

    Args:
        out: Output folder (created).
        settings: What to simulate (default :class:`DemoSettings`).
        progress: Show progress bars.

    Raises:
        InvalidInputError: ``out`` exists and is not a folder.
    """
    start = time.perf_counter()
    s = settings or DemoSettings()
    out_dir = Path(out)
    if out_dir.exists() and not out_dir.is_dir():
        raise InvalidInputError(f"--out {out_dir} exists and is not a folder", name="out", value=str(out_dir))
    out_dir.mkdir(parents=True, exist_ok=True)

    task = two_panda_wall_task(
        box_mass=s.box_mass,
        depth=s.depth,
        wall_gap=s.wall_gap,
        move_time=s.move_time,
        duration=s.duration,
        with_geometry=True,
    )
    task3 = (
        three_panda_wall_task(
            box_mass=s.three_arm_box_mass,
            depth=s.depth,
            wall_gap=s.wall_gap,
            move_time=s.move_time,
            duration=s.duration,
        )
        if s.three_arms
        else None
    )
    plan: list[tuple[str, CooperativeTask, str, float]] = [("two_panda", task, k, 1.0) for k in CONTROLLER_KINDS]
    if s.mismatch:
        plan += [("mismatch", task, k, f) for k in ("mic", "oic") for f in s.mismatch_scales]
    if task3 is not None:
        plan += [("three_panda", task3, k, 1.0) for k in CONTROLLER_KINDS]
    task_c = (
        compliant_wrist_wall_task(
            box_mass=s.box_mass, depth=s.depth, wall_gap=s.wall_gap, move_time=s.move_time, duration=s.duration
        )
        if s.compliant
        else None
    )
    if task_c is not None:
        plan += [("compliant", task_c, k, 1.0) for k in CONTROLLER_KINDS]

    res = DemoResult(settings=s, runs={})
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(plan), desc="demo", unit="run")
    sim_time = 0.0
    try:
        for group, tk, kind, factor in plan:
            label = f"{group}/{kind}" + ("" if factor == 1.0 else f" x{factor:g}")
            if bar is not None:
                bar.set_description(f"demo: {label}")
            run = run_task(
                tk,
                kind,
                object_mass_scale=factor,
                dt=s.dt,
                control_period=s.control_period,
                integrator=s.integrator,
                progress=progress,
            )
            sim_time += run.metrics.wall_time
            if group == "two_panda":
                res.runs[kind] = run
            elif group == "mismatch":
                res.mismatch.setdefault(kind, {})[factor] = run
            elif group == "compliant":
                res.compliant_runs[kind] = run
            else:
                res.three_arm_runs[kind] = run
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()

    res.files += _figures(res, out_dir)
    if res.compliant_runs:
        res.files.append(compliant_figure(res.compliant_runs, out_dir / "fig_compliant_wrist.png"))
    res.files.append(task_replay(res.runs["mic"], out_dir / "replay.html"))
    res.metrics = _metrics(res, task, task3, wall=time.perf_counter() - start, sim=sim_time)
    path = write_json(out_dir / "metrics.json", res.metrics)
    res.files.append(path)
    report = out_dir / "report.md"
    report.write_text(report_markdown(json_clean(res.metrics)))
    res.files.append(report)
    res.metrics["files"] = sorted(p.name for p in res.files)
    res.metrics["wall_time"]["total"] = time.perf_counter() - start
    write_json(path, res.metrics)
    return res


def _f(x: Any, scale: float = 1.0, fmt: str = ".3g") -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    return format(float(x) * scale, fmt)


def _controller_table(entries: Mapping[str, Mapping[str, Any]]) -> list[str]:
    lines = [
        "| controller | stable | object err. RMS free / RMS / final [mm] | EE err. RMS free / final [mm] | "
        "rotation err. RMS [mrad] | peak contact [N] | steady contact [N] (predicted) | internal force RMS / peak "
        "[N] | internal moment peak [N m] | contact losses (steady) | chatter | torque saturated |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for kind, m in entries.items():
        lines.append(
            f"| {_NAMES.get(kind, kind)} | {_f(m['stable'])} | {_f(m['object_error_rms_free'], 1e3)} / "
            f"{_f(m['object_error_rms'], 1e3)} / {_f(m['object_error_final'], 1e3)} | "
            f"{_f(m['ee_error_rms_free'], 1e3)} / {_f(m['ee_error_final'], 1e3)} | "
            f"{_f(m['object_rotation_error_rms'], 1e3)} | {_f(m['contact_force_peak'], fmt='.0f')} | "
            f"{_f(m['contact_force_steady'], fmt='.2f')} ({_f(m['contact_force_predicted'], fmt='.2f')}) | "
            f"{_f(m['internal_force_rms'])} / {_f(m['internal_force_peak'])} | {_f(m['internal_moment_peak'])} | "
            f"{m['contact_losses']} ({m.get('contact_losses_steady', 0)}) | {_chatter(m)} | "
            f"{_f(m['torque_saturated'])} |"
        )
    return lines


def _chatter(m: Mapping[str, Any]) -> str:
    """``no`` or ``yes (the failed tests)`` (:class:`mic_pin.scenarios.ChatterThresholds`)."""
    if not m.get("chatter"):
        return "no"
    return f"yes ({str(m.get('chatter_reasons') or '').replace(',', ', ')})"


def report_markdown(metrics: Mapping[str, Any]) -> str:
    """The demo's tables (comparison, mismatch, three arms) as Markdown, from the content of ``metrics.json``."""
    lines = [f"# mic-pin demo ({metrics.get('mode')} mode)", "", f"Produced by `{metrics.get('command')}`.", ""]
    lines += [f"**Two Pandas**: {metrics.get('task')}.", ""]
    lines += _controller_table(metrics.get("two_panda", {}))
    mm = metrics.get("mismatch", {})
    if "scales" in mm:
        lines += [
            "",
            "**Model mismatch** (controllers' object mass and inertia x scale; per-arm impedance has no object model):",
            "",
            "| controller | mass x | stable | object err. RMS free [mm] | final sag e_z [mm] (predicted "
            "(1 - x) m g / k_p) | final err. [mm] | peak contact [N] (change) | steady contact [N] | internal "
            "force peak [N] (change) | torque saturated |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for kind in ("mic", "oic"):
            nominal = metrics.get("two_panda", {}).get(kind)
            rows = [("1", nominal, None)] if nominal else []
            rows += [(f, m, m.get("delta_vs_nominal", {})) for f, m in mm.get(kind, {}).items()]
            for f, m, d in sorted(rows, key=lambda r: float(r[0])):
                sag = m.get("delta_vs_nominal", {}).get("final_sag_z") if d else None
                pred = mm.get("predicted_sag_z", {}).get(f)
                dpk = f" ({_f(d['contact_force_peak'], fmt='+.0f')})" if d else ""
                dint = f" ({_f(d['internal_force_peak'], fmt='+.1f')})" if d else ""
                lines.append(
                    f"| {_NAMES.get(kind, kind)} | {f} | {_f(m['stable'])} | {_f(m['object_error_rms_free'], 1e3)} | "
                    f"{_f(sag, 1e3) if d else '0'} ({_f(pred, 1e3) if pred is not None else '0'}) | "
                    f"{_f(m['object_error_final'], 1e3)} | {_f(m['contact_force_peak'], fmt='.0f')}{dpk} | "
                    f"{_f(m['contact_force_steady'], fmt='.2f')} | {_f(m['internal_force_peak'])}{dint} | "
                    f"{_f(m['torque_saturated'])} |"
                )
    three = metrics.get("three_panda", {})
    if three and "skipped" not in three:
        lines += ["", f"**Three Pandas**: {metrics.get('three_panda_task')}.", ""]
        lines += _controller_table(three)
    comp = metrics.get("compliant_wrist", {})
    if comp and "skipped" not in comp:
        lines += ["", f"**Compliant wrists**: {metrics.get('compliant_wrist_task')}.", ""]
        lines += compliant_table(comp)
    lines += events_markdown(metrics.get("events", {}))
    wt = metrics.get("wall_time", {})
    lines += [
        "",
        f"Wall time: {_f(wt.get('total'), fmt='.1f')} s in all, {_f(wt.get('simulation'), fmt='.1f')} s simulating.",
        "",
    ]
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------------------------
def _tau_ms() -> str:
    from mic_pin.core.estimation import DEFAULT_FILTER_TIME_CONSTANT

    return f"{1e3 * DEFAULT_FILTER_TIME_CONSTANT:g}"


def _metrics(
    res: DemoResult, task: CooperativeTask, task3: CooperativeTask | None, wall: float, sim: float
) -> dict[str, Any]:
    s = res.settings
    out: dict[str, Any] = {
        "mode": "fast" if s == DemoSettings.fast() else "full",
        "command": "mic-pin demo --out DIR" + (" --fast" if s == DemoSettings.fast() else ""),
        "settings": {
            "box_mass": s.box_mass,
            "three_arm_box_mass": s.three_arm_box_mass,
            "depth": s.depth,
            "wall_gap": s.wall_gap,
            "move_time": s.move_time,
            "duration": s.duration,
            "dt": s.dt,
            "control_period": s.control_period,
            "integrator": s.integrator,
            "gains": {
                "M_des": np.diag(task.gains.M_des).tolist(),
                "k_d": np.diag(task.gains.k_d).tolist(),
                "k_p": np.diag(task.gains.k_p).tolist(),
            },
            "wall_stiffness": task.scene.walls[0].stiffness,
            "wall_damping": task.scene.walls[0].damping,
            "estimators": {
                "mic": f"velocity_difference (A.3), {_tau_ms()} ms low-pass",
                "oic": f"commanded (A.2), {_tau_ms()} ms low-pass",
            },
        },
        "units": {
            "object_error*": "m",
            "object_rotation_error*": "rad",
            "ee_error*": "m",
            "contact_force*": "N",
            "internal_force*": "N",
            "internal_moment*": "N m",
            "final_speed": "m/s",
            "t_contact": "s",
            "wall_time": "s",
        },
        "task": task.description,
        "two_panda": {k: r.metrics.as_dict() for k, r in res.runs.items()},
    }
    if s.mismatch:
        mm: dict[str, Any] = {
            "scales": list(s.mismatch_scales),
            "note": "controllers' object mass and inertia = scale x truth; per-arm impedance has "
            "no object model (unchanged, not rerun)",
        }
        for kind, runs in res.mismatch.items():
            nominal = res.runs[kind].metrics
            mm[kind] = {}
            for f, r in runs.items():
                m = r.metrics.as_dict()
                m["delta_vs_nominal"] = {
                    "object_error_rms_free": r.metrics.object_error_rms_free - nominal.object_error_rms_free,
                    "object_error_final": r.metrics.object_error_final - nominal.object_error_final,
                    "final_sag_z": float(r.series.object_error[-1, 2]),
                    "contact_force_peak": r.metrics.contact_force_peak - nominal.contact_force_peak,
                    "contact_force_steady": r.metrics.contact_force_steady - nominal.contact_force_steady,
                    "internal_force_peak": r.metrics.internal_force_peak - nominal.internal_force_peak,
                }
                mm[kind][f"{f:g}"] = m
        mm["predicted_sag_z"] = {
            f"{f:g}": (1.0 - f) * task.scene.payload.mass * 9.81 / float(task.gains.k_p[2, 2])
            for f in s.mismatch_scales
        }
        out["mismatch"] = mm
    else:
        out["mismatch"] = {"skipped": "fast mode"}
    if task3 is not None:
        out["three_panda_task"] = task3.description
        out["three_panda"] = {k: r.metrics.as_dict() for k, r in res.three_arm_runs.items()}
    else:
        out["three_panda"] = {"skipped": "fast mode"}
    events = {f"two Pandas, {k}": run_events(r) for k, r in res.runs.items()}
    events.update({f"mismatch, {k} x{f:g}": run_events(r) for k, runs in res.mismatch.items() for f, r in runs.items()})
    events.update({f"three Pandas, {k}": run_events(r) for k, r in res.three_arm_runs.items()})
    out["events"] = events
    if res.compliant_runs:
        out["compliant_wrist_task"] = next(iter(res.compliant_runs.values())).task.description
        out["compliant_wrist"] = compliant_metrics(res.compliant_runs)
    else:
        out["compliant_wrist"] = {"skipped": "fast mode"}
    out["files"] = [*sorted(p.name for p in res.files), "metrics.json"]
    out["wall_time"] = {"simulation": sim, "total": wall}
    return out


# ----------------------------------------------------------------------------------------------------------------
def _pyplot() -> Any:
    from mic_pin.viz.figures import pyplot

    return pyplot()


def _mark_contact(ax: Any, runs: Sequence[TaskRun]) -> None:
    tcs = [r.metrics.t_contact for r in runs if r.metrics.t_contact is not None]
    if tcs:
        ax.axvline(min(tcs), color="0.5", lw=0.8, ls="--")


def _panels(
    plt: Any,
    runs: Mapping[str, TaskRun],
    panels: Sequence[tuple[str, Callable[[TaskSeries], np.ndarray]]],
    figsize: tuple[float, float],
) -> tuple[Any, Any]:
    """One figure, one row per panel ``(y label, series -> y)`` over t, a line per controller of ``runs``.

    Shared t axis, the first contact dashed, grid; the legend is the caller's.
    """
    fig, axes = plt.subplots(len(panels), 1, sharex=True, figsize=figsize)
    for k, r in runs.items():
        for ax, (_, y) in zip(axes, panels):
            ax.plot(r.series.t, y(r.series), color=_COLORS[k], label=_NAMES[k])
    for ax, (ylabel, _) in zip(axes, panels):
        ax.set_ylabel(ylabel)
    axes[-1].set_xlabel("t [s]")
    for ax in axes:
        _mark_contact(ax, list(runs.values()))
        ax.grid(True, alpha=0.3)
    return fig, axes


def _figures(res: DemoResult, out: Path) -> list[Path]:
    plt = _pyplot()
    files = []
    runs = list(res.runs.values())
    kinds = list(res.runs)

    def save(fig: Any, name: str) -> None:
        fig.tight_layout()
        p = out / name
        fig.savefig(p, dpi=110)
        plt.close(fig)
        files.append(p)

    # object error
    fig, axes = _panels(
        plt,
        res.runs,
        [
            ("|p_ref - p| [mm]", lambda s: 1e3 * np.linalg.norm(s.object_error, axis=1)),
            ("e_z (sag) [mm]", lambda s: 1e3 * s.object_error[:, 2]),
            ("|log3(R_ref R^T)| [mrad]", lambda s: 1e3 * np.linalg.norm(s.object_rotation_error, axis=1)),
        ],
        figsize=(7.5, 7.0),
    )
    axes[0].axhline(1e3 * res.settings.depth, color="k", lw=0.8, ls=":", label="reference depth beyond the wall")
    axes[0].legend(fontsize="small")
    fig.suptitle("Two Pandas, box into a wall: object tracking error (dashed: first contact)")
    save(fig, "fig_object_error.png")

    # contact force
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 6.0))
    tcs = [r.metrics.t_contact for r in runs if r.metrics.t_contact is not None]
    tc = min(tcs) if tcs else 0.0
    for k in kinds:
        r = res.runs[k]
        for ax in axes:
            ax.plot(r.series.t, r.series.contact_normal, color=_COLORS[k], label=_NAMES[k])
        pred = r.metrics.contact_force_predicted
        if pred is not None:
            axes[0].axhline(pred, color=_COLORS[k], lw=0.8, ls=":")
    axes[0].set_ylabel("normal contact force [N]")
    axes[0].set_title("dotted: impedance prediction k_p d (in series with the wall)", fontsize="small")
    axes[1].set_xlim(tc - 0.02, tc + 0.15)
    axes[1].set_ylabel("zoom on the impact [N]")
    for ax in axes:
        ax.set_xlabel("t [s]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize="small")
    fig.suptitle("Two Pandas: contact force on the box")
    save(fig, "fig_contact_force.png")

    # internal force
    fig, axes = _panels(
        plt,
        res.runs,
        [("internal force [N]", lambda s: s.internal_force), ("internal moment [N m]", lambda s: s.internal_moment)],
        figsize=(7.5, 5.5),
    )
    axes[0].legend(fontsize="small")
    fig.suptitle("Two Pandas: internal (null-space) part of the measured wrist wrenches, (1 - G#G) F_e")
    save(fig, "fig_internal_force.png")

    # EE errors
    n = runs[0].task.n_arms
    fig, axes = plt.subplots(n, 1, sharex=True, figsize=(7.5, 2.6 * n), squeeze=False)
    for k in kinds:
        r = res.runs[k]
        for i in range(n):
            axes[i, 0].semilogy(
                r.series.t, np.maximum(1e3 * r.series.ee_error[:, i], 1e-4), color=_COLORS[k], label=_NAMES[k]
            )
    for i in range(n):
        axes[i, 0].set_ylabel(f"arm {i} EE error [mm]")
        axes[i, 0].set_ylim(1e-4, 300)
        axes[i, 0].grid(True, alpha=0.3)
        _mark_contact(axes[i, 0], runs)
    axes[-1, 0].set_xlabel("t [s]")
    axes[0, 0].legend(fontsize="small")
    fig.suptitle("Two Pandas: EE position error against the grasp-constraint references (25), log scale")
    save(fig, "fig_ee_error.png")

    if res.mismatch:
        fig, axes = plt.subplots(3, 2, sharex=True, figsize=(10, 7.5))
        styles = {0.7: ":", 1.0: "-", 1.3: "--"}
        for col, kind in enumerate(("mic", "oic")):
            variants = {1.0: res.runs[kind], **res.mismatch.get(kind, {})}
            for f in sorted(variants):
                r = variants[f]
                ls = styles.get(f, "-.")
                lab = f"mass x{f:g}"
                axes[0, col].plot(r.series.t, 1e3 * r.series.object_error[:, 2], color=_COLORS[kind], ls=ls, label=lab)
                axes[1, col].plot(r.series.t, r.series.contact_normal, color=_COLORS[kind], ls=ls, label=lab)
                axes[2, col].plot(r.series.t, r.series.internal_force, color=_COLORS[kind], ls=ls, label=lab)
            axes[0, col].set_title(_NAMES[kind])
            axes[-1, col].set_xlabel("t [s]")
        axes[0, 0].set_ylabel("e_z (sag) [mm]")
        axes[1, 0].set_ylabel("normal contact force [N]")
        axes[2, 0].set_ylabel("internal force [N]")
        for ax in axes.ravel():
            ax.grid(True, alpha=0.3)
        axes[0, 0].legend(fontsize="small")
        fig.suptitle("Model mismatch: the controllers' object mass at 0.7 / 1.0 / 1.3 x the truth")
        save(fig, "fig_mismatch.png")

    if res.three_arm_runs:
        fig, axes = _panels(
            plt,
            res.three_arm_runs,
            [
                ("|p_ref - p| [mm]", lambda s: 1e3 * np.linalg.norm(s.object_error, axis=1)),
                ("normal contact force [N]", lambda s: s.contact_normal),
                ("internal force [N]", lambda s: s.internal_force),
            ],
            figsize=(7.5, 7.0),
        )
        axes[0].legend(fontsize="small")
        fig.suptitle("Three Pandas (sides + top), box into a wall")
        save(fig, "fig_three_panda.png")
    return files
