"""``mic-pin run TASK.toml --out DIR``: run a task file and write its report, as the demo does for its tasks.

Written to ``--out``: ``metrics.json`` (the task, the settings and the run's :class:`~mic_pin.scenarios.TaskMetrics`),
``report.md`` (the same as a table), ``fig_tracking.png`` (object and EE errors), ``fig_forces.png`` (contact
and internal forces) and ``replay.html`` (offline Meshcat page; with the wall and force arrows when the task has
a wall). ``--fast`` runs at most 0.8 s with Euler steps (for smoke tests).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from mic_pin.apps._report import events_markdown, json_clean, run_events, task_replay, write_json
from mic_pin.scenarios.taskfile import TaskSpec, load_task, run_spec

__all__ = ["FAST_DURATION", "report_markdown", "run_cli", "run_file"]

#: Longest run of ``--fast`` [s].
FAST_DURATION = 0.8


def run_cli(args: argparse.Namespace) -> dict[str, Any]:
    """Entry point of ``mic-pin run``: ``args.task`` (file or shipped name), ``args.out``, ``args.fast``."""
    metrics = run_file(args.task, Path(args.out), fast=args.fast, progress=not args.no_progress)
    keys = (
        "stable",
        "chatter",
        "object_error_rms",
        "object_error_final",
        "contact_force_peak",
        "contact_force_steady",
    )
    return {"task": metrics["task"]["name"], **{k: metrics["metrics"][k] for k in keys}}


def run_file(task: str | Path, out: Path, *, fast: bool = False, progress: bool = True) -> dict[str, Any]:
    """Load and run the task file ``task``; write metrics.json, report.md, the figures and replay.html to ``out``.

    Returns:
        The content of ``metrics.json``.

    Raises:
        TaskFileError: an invalid task file.
    """
    start = time.perf_counter()
    spec = load_task(task)
    out.mkdir(parents=True, exist_ok=True)
    duration = min(FAST_DURATION, spec.simulation.duration) if fast else spec.simulation.duration
    integrator = "euler" if fast else spec.simulation.integrator
    run = run_spec(spec, duration=duration, integrator=integrator, progress=progress)
    files = _figures(run, out)
    if spec.task.scene.walls:
        files.append(task_replay(run, out / "replay.html", title=f"mic-pin run: {spec.task.name}"))
    else:
        files.append(_plain_replay(run, out / "replay.html"))
    metrics = _metrics(spec, run.metrics.as_dict(), duration, integrator, fast)
    metrics["events"] = run_events(run)
    if run.prediction is not None:
        metrics["prediction"] = run.prediction._asdict()
    metrics["wall_time"] = {"simulation": run.metrics.wall_time, "total": time.perf_counter() - start}
    metrics["files"] = sorted([*(p.name for p in files), "metrics.json", "report.md"])
    (out / "report.md").write_text(report_markdown(json_clean(metrics)), encoding="utf-8")
    write_json(out / "metrics.json", metrics)
    return metrics


def _metrics(spec: TaskSpec, m: dict[str, Any], duration: float, integrator: str, fast: bool) -> dict[str, Any]:
    t, c, s = spec.task, spec.controller, spec.simulation
    return {
        "command": f"mic-pin run {spec.source} --out DIR" + (" --fast" if fast else ""),
        "mode": "fast" if fast else "full",
        "task": {"name": t.name, "description": t.description, "file": str(spec.source), "n_arms": t.n_arms},
        "controller": {
            "kind": c.kind,
            "estimator": c.estimator,
            "object_mass_scale": c.object_mass_scale,
            "arm_mass_scale": c.arm_mass_scale,
        },
        "simulation": {
            "duration": duration,
            "dt": s.dt,
            "control_period": s.control_period,
            "integrator": integrator,
            "warm_start": s.warm_start,
        },
        "gains": {k: np.diag(getattr(t.gains, k)).tolist() for k in ("M_des", "k_d", "k_p")},
        "metrics": m,
    }


def report_markdown(metrics: dict[str, Any]) -> str:
    """``report.md``: the task, the settings and the metrics of the run (from ``metrics.json``'s content)."""
    task, m = metrics["task"], metrics["metrics"]
    lines = [
        f"# mic-pin run: {task['name']} ({metrics['mode']} mode)",
        "",
        f"Produced by `{metrics['command']}`. {task['description']}",
        "",
        f"Controller: {metrics['controller']['kind']}; simulation: {metrics['simulation']['duration']:g} s, "
        f"dt = {metrics['simulation']['dt']:g} s, {metrics['simulation']['integrator']}.",
        "",
        "| metric | value |",
        "|---|---|",
    ]
    lines += [f"| {k} | {'-' if v is None else v} |" for k, v in m.items()]
    reason = metrics.get("prediction", {}).get("reason")
    if reason:
        lines += ["", f"No contact force prediction: {reason}."]
    lines += events_markdown({metrics["controller"]["kind"]: metrics.get("events", {})})
    wt = metrics.get("wall_time", {})
    lines += ["", f"Wall time: {wt.get('total', float('nan')):.1f} s in all.", ""]
    return "\n".join(lines)


def _figures(run: Any, out: Path) -> list[Path]:
    from mic_pin.viz.figures import pyplot

    plt = pyplot()
    s = run.series
    tc = run.metrics.t_contact
    files = []
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7.5, 5.5))
    axes[0].plot(s.t, 1e3 * np.linalg.norm(s.object_error, axis=1), label="|p_ref - p|")
    axes[0].plot(s.t, 1e3 * s.object_error[:, 2], label="e_z (sag)")
    axes[0].set_ylabel("object error [mm]")
    for i in range(s.ee_error.shape[1]):
        axes[1].plot(s.t, 1e3 * s.ee_error[:, i], label=f"arm {i}")
    axes[1].set_ylabel("EE error [mm]")
    fig.suptitle(f"{run.task.name}: tracking ({run.label})")
    files.append(_save(plt, fig, axes, tc, out / "fig_tracking.png"))
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7.5, 5.5))
    axes[0].plot(s.t, s.contact_normal, label="normal contact force")
    pred = run.metrics.contact_force_predicted
    if pred is not None:
        axes[0].axhline(pred, color="k", lw=0.8, ls=":", label="impedance prediction")
    axes[0].set_ylabel("contact force [N]")
    axes[1].plot(s.t, s.internal_force, label="internal force [N]")
    axes[1].plot(s.t, s.internal_moment, label="internal moment [N m]")
    axes[1].set_ylabel("internal wrench")
    fig.suptitle(f"{run.task.name}: forces ({run.label})")
    files.append(_save(plt, fig, axes, tc, out / "fig_forces.png"))
    return files


def _save(plt: Any, fig: Any, axes: Any, t_contact: float | None, path: Path) -> Path:
    for ax in axes:
        if t_contact is not None:
            ax.axvline(t_contact, color="0.5", lw=0.8, ls="--")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _plain_replay(run: Any, path: Path) -> Path:
    from mic_pin.viz import replay_html

    r, task = run.result, run.task
    pose = np.column_stack([np.asarray(r["object_position"]), np.asarray(r["object_quaternion"])])
    return replay_html(
        task.scene.robots,
        task.scene.payload,
        r["t"],
        [r[f"q{i}"] for i in range(task.n_arms)],
        pose,
        path,
        visual=False,
        title=f"mic-pin run: {task.name}",
    )
