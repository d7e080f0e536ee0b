"""The paper's Example 1 in simulation (Figs. 5 and 6): MIC beside OIC on the three-mass chain.

``mic-pin paper example1 --kp 100 --out DIR`` simulates 10 s under both laws (exact masses, exact contact force,
Butterworth 30 rad/s actuator, ±80 N limit applied to the filter output) and writes

- ``fig_example1.png``: object tracking error e3, applied force F1 and contact force f_c; MIC left, OIC right;
- ``metrics.json``: for ``mic`` and ``oic``: ``t_contact`` [s], ``limit_cycle`` (bool), ``e3_amplitude_last_2s`` [m],
  ``contact_force_mean_last_2s`` [N] (f_c <= 0: the obstacle pushes back), ``peak_applied_force`` [N];
- ``convergence.json`` (not with ``--fast``): the step-halving check (dt = 1e-4 s against 5e-5 s) and the
  limit-cycle criterion's numbers;
- ``replay.html``: both chains side by side in an offline Meshcat animation (MIC in front, OIC behind), with a bar
  growing from the obstacle with the contact force.

See ``docs/reproduction_example1.md`` for the reading of the paper behind every choice.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from mic_pin.apps._report import write_json
from mic_pin.linear import PAPER_CHAIN, ImpedanceGains, make_law
from mic_pin.linear.simulate import ChainRun, first_contact_time, oscillation, simulate, step_convergence

__all__ = ["LAWS", "example1_figure", "replay_example1", "run_cli", "run_example1", "run_metrics"]

LAWS = ("mic", "oic")
DT = 1e-4
DT_FAST = 5e-4
T_END = 10.0


def run_metrics(run: ChainRun, xw: float = PAPER_CHAIN.xw, window: float = 2.0) -> dict[str, Any]:
    """The five metrics of one run (keys as in the issue)."""
    last = run.t >= run.t[-1] - window
    return {
        "t_contact": first_contact_time(run, xw),
        "limit_cycle": oscillation(run, window).limit_cycle,
        "e3_amplitude_last_2s": 0.5 * float(np.ptp(run.e3[last])),
        "contact_force_mean_last_2s": float(np.mean(run.contact_force[last])),
        "peak_applied_force": float(np.max(np.abs(run.force_applied))),
    }


def run_example1(kp: float, dt: float = DT, t_end: float = T_END, progress: bool = True) -> dict[str, ChainRun]:
    """Simulate both laws with gains (m_des, k_d, k_p) = (100, 700, kp); returns ``{"mic": run, "oic": run}``."""
    from tqdm import tqdm

    gains = ImpedanceGains(kp=kp)
    steps = round(t_end / dt)
    runs: dict[str, ChainRun] = {}
    with tqdm(
        total=steps * len(LAWS),
        desc=f"example1 kp={kp:g} dt={dt:g}",
        unit="step",
        file=sys.stderr,
        disable=not progress,
        leave=False,
    ) as bar:
        for name in LAWS:
            runs[name] = simulate(
                make_law(name, PAPER_CHAIN, gains), PAPER_CHAIN, t_end=t_end, dt=dt, progress=bar.update
            )
    return runs


def example1_figure(runs: dict[str, ChainRun], kp: float, title: str | None = None) -> Any:
    """Figs. 5/6 layout: rows e3 [m], F1 [N] and f_c [N]; columns MIC, OIC.

    F1 is the applied force (the commanded one clipped at ±200 N for the plot). Returns the matplotlib ``Figure``
    (the caller saves or shows and closes it).

    Args:
        runs: ``{"mic": run, "oic": run}`` (:func:`run_example1`).
        kp: The object stiffness of the runs [N/m] (column titles).
        title: Figure title (default: the paper's actuator, Butterworth 30 rad/s then ±80 N).
    """
    from mic_pin.viz.figures import pyplot

    plt = pyplot()

    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True, sharey="row")
    for j, name in enumerate(LAWS):
        r = runs[name]
        axes[0, j].plot(r.t, r.e3, lw=1)
        axes[1, j].plot(r.t, r.force_applied, lw=1, label="applied")
        axes[1, j].plot(r.t, np.clip(r.force_cmd, -200, 200), lw=0.6, alpha=0.5, label="commanded (clipped at ±200)")
        axes[2, j].plot(r.t, r.contact_force, lw=1)
        axes[0, j].set_title(f"{name.upper()}  (k_p = {kp:g} N/m)")
        axes[2, j].set_xlabel("t [s]")
        for ax in axes[:, j]:
            ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("e3 = x3,des - x3 [m]")
    axes[1, 0].set_ylabel("F1 [N]")
    axes[2, 0].set_ylabel("f_c [N]")
    axes[1, 0].legend(fontsize=7, loc="lower right")
    fig.suptitle(title or "Example 1: MIC (left) vs OIC (right); Butterworth 30 rad/s then ±80 N")
    fig.tight_layout()
    return fig


def plot_example1(runs: dict[str, ChainRun], kp: float, path: Path) -> None:
    """Write :func:`example1_figure` to ``path`` (PNG, 110 dpi)."""
    from mic_pin.viz.figures import pyplot

    fig = example1_figure(runs, kp)
    fig.savefig(path, dpi=110)
    pyplot().close(fig)


def replay_example1(
    runs: dict[str, ChainRun],
    path: Path | None = None,
    *,
    xw: float = PAPER_CHAIN.xw,
    fps: float = 30.0,
    force_scale: float = 0.005,
    title: str = "Example 1: MIC (front) vs OIC (back)",
) -> str:
    """An offline Meshcat page animating the chains of ``runs`` side by side (one row per law).

    Each mass is a cube at its position x_i (m3's front face touches the obstacle when x3 = x_w); a red bar grows
    from the obstacle with the contact force, ``force_scale`` [m/N] long. The page needs no server.

    Args:
        runs: ``{"mic": run, "oic": run}`` (any subset of :data:`LAWS`), as from :func:`run_example1`.
        path: Where to write the page (not written when None).
        xw: Obstacle position [m].
        fps: Animation frame rate [1/s].
        force_scale: Contact-force bar length per newton [m/N].
        title: Page title and caption.

    Returns:
        The HTML page.
    """
    import meshcat
    import meshcat.geometry as mg
    from meshcat.animation import Animation

    from mic_pin.viz import RecordingWindow
    from mic_pin.viz.animation import add_track, frames_of, sample_indices

    win = RecordingWindow(title=title, caption=f"{title}; red bars: contact force. Controls > Animations to scrub")
    vis = meshcat.Visualizer(window=win)
    sizes = {"m1": 0.10, "m2": 0.06, "m3": 0.05}  # cube edges [m] (drawing only)
    colors = {"mic": 0x1F77B4, "oic": 0xFF7F0E}
    rows = {"mic": -0.2, "oic": 0.2}  # y of each chain [m]
    face = 0.5 * sizes["m3"]
    vis["obstacle"].set_object(mg.Box([0.01, 0.8, 0.3]), mg.MeshLambertMaterial(color=0x888888, opacity=0.6))
    vis["obstacle"].set_transform(
        np.array([[1, 0, 0, xw + face + 0.005], [0, 1, 0, 0], [0, 0, 1, 0.15], [0, 0, 0, 1.0]])
    )
    anim = Animation(default_framerate=fps)
    for law, r in runs.items():
        idx = sample_indices(r.t, fps)
        frames = frames_of(r.t[idx], fps)
        for k, name in enumerate(sizes):
            node = vis[f"{law}/{name}"]
            node.set_object(mg.Box([sizes[name]] * 3), mg.MeshLambertMaterial(color=colors.get(law, 0x2CA02C)))
            offset = -0.5 * sizes[name] + face if name == "m3" else 0.0
            pos = np.column_stack(
                [r.x[idx, k] + offset, np.full(idx.size, rows.get(law, 0.0)), np.full(idx.size, 0.05)]
            )
            add_track(anim, node.path, "position", "vector3", frames, pos)
        bar = vis[f"{law}/contact_force"]
        bar.set_object(mg.Box([1.0, 0.02, 0.02]), mg.MeshLambertMaterial(color=0xD62728))
        length = np.maximum(force_scale * np.abs(r.contact_force[idx]), 1e-4)  # [m]
        add_track(anim, bar.path, "scale", "vector3", frames, np.column_stack([length, np.ones((idx.size, 2))]))
        add_track(
            anim,
            bar.path,
            "position",
            "vector3",
            frames,
            np.column_stack([xw + face - 0.5 * length, np.full(idx.size, rows.get(law, 0.0)), np.full(idx.size, 0.16)]),
        )
    vis.set_animation(anim, play=True, repetitions=1)
    # Meshcat's orbit controls aim at the origin: shift the scene by -target and put the camera at
    # position - target, in the viewer's y-up frame (x, z, -y).
    target, position = np.array([0.25, 0.0, 0.05]), np.array([0.15, -1.0, 0.45])
    for node in ("/meshcat", "/Grid", "/Axes"):
        vis[node].set_transform(np.vstack([np.column_stack([np.eye(3), -target]), [0, 0, 0, 1.0]]))
    x, y, z = position - target
    vis["/Cameras/default/rotated/<object>"].set_property("position", [x, z, -y])
    page = win.get_scene()
    if path is not None:
        Path(path).write_text(page, encoding="utf-8")
    return page


def run_cli(args: argparse.Namespace) -> dict[str, Any]:
    """Entry point of ``mic-pin paper example1``: figures, ``metrics.json``; returns the metrics."""
    out = Path(args.out)
    kp = float(getattr(args, "kp", 100.0))
    fast = bool(getattr(args, "fast", False))
    progress = not bool(getattr(args, "no_progress", False))
    dt = DT_FAST if fast else DT
    runs = run_example1(kp, dt=dt, progress=progress)
    metrics = {name: run_metrics(runs[name]) for name in LAWS}
    plot_example1(runs, kp, out / "fig_example1.png")
    replay_example1(runs, out / "replay.html", title=f"Example 1, k_p = {kp:g} N/m: MIC (front) vs OIC (back)")
    if not fast:
        fine = run_example1(kp, dt=dt / 2.0, progress=progress)
        conv = {
            name: {
                "step_halving": asdict(step_convergence(runs[name], fine[name], PAPER_CHAIN.xw)),
                "metrics_half_step": run_metrics(fine[name]),
                "oscillation": asdict(oscillation(runs[name])),
            }
            for name in LAWS
        }
        write_json(out / "convergence.json", conv)
    write_json(out / "metrics.json", metrics)
    return metrics
