"""The demo's compliant-wrist comparison: the paper's claim (OIC keeps bouncing where MIC settles) on 3-D arms.

Two Pandas push the box into the wall holding it through compliant wrists
(:func:`mic_pin.scenarios.compliant_wrist_wall_task`: Example 2's RCC stiffness, light damping), under MIC, OIC and
per-arm impedance with the same gains. :func:`compliant_figure` draws the contact force and the object error,
:func:`compliant_metrics` scores the runs (with the steady window's oscillation), :func:`compliant_table` is the
report's table. Used by :mod:`mic_pin.apps.demo` (``fig_compliant_wrist.png``) and notebook 03.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from mic_pin.scenarios import TaskRun

__all__ = ["compliant_figure", "compliant_metrics", "compliant_table", "steady_oscillation"]

_COLORS = {"mic": "tab:blue", "oic": "tab:orange", "impedance": "tab:green"}
_NAMES = {"mic": "MIC", "oic": "OIC", "impedance": "per-arm impedance"}


def steady_oscillation(run: TaskRun, window: float = 0.3) -> dict[str, float]:
    """Peak-to-peak over the last ``window`` [s]: object position error norm [m] and normal contact force [N]."""
    s = run.series
    if s.t.size == 0:
        return {"object_error_ptp": float("nan"), "contact_force_ptp": float("nan")}
    st = s.t >= s.t[-1] - window
    e = np.linalg.norm(s.object_error, axis=1)
    return {"object_error_ptp": float(np.ptp(e[st])), "contact_force_ptp": float(np.ptp(s.contact_normal[st]))}


def compliant_metrics(runs: Mapping[str, TaskRun]) -> dict[str, Any]:
    """Per controller: its :class:`~mic_pin.scenarios.TaskMetrics` and :func:`steady_oscillation`."""
    out: dict[str, Any] = {}
    for kind, r in runs.items():
        out[kind] = {**r.metrics.as_dict(), "steady_oscillation": steady_oscillation(r)}
    return out


def compliant_table(entries: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """The report's table (Markdown lines) from :func:`compliant_metrics`' content."""
    lines = [
        "| controller | stable | chatter tests failed | steady contact [N] (predicted) | steady force p-p [N] | "
        "steady object err. p-p [mm] | contact losses (steady) | peak contact [N] | object err. RMS free [mm] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for kind, m in entries.items():
        osc = m.get("steady_oscillation", {})
        lines.append(
            f"| {_NAMES.get(kind, kind)} | {'yes' if m['stable'] else 'no'} | {m.get('chatter_reasons') or '-'} | "
            f"{_num(m.get('contact_force_steady'))} ({_num(m.get('contact_force_predicted'))}) | "
            f"{_num(osc.get('contact_force_ptp'))} | {_num(osc.get('object_error_ptp'), 1e3, '.3f')} | "
            f"{m['contact_losses']} ({m.get('contact_losses_steady', 0)}) | "
            f"{_num(m.get('contact_force_peak'), fmt='.0f')} | "
            f"{_num(m.get('object_error_rms_free'), 1e3)} |"
        )
    return lines


def _num(x: Any, scale: float = 1.0, fmt: str = ".2f") -> str:
    """``x * scale`` formatted, ``-`` for None (a non-finite number after JSON cleaning)."""
    return "-" if x is None else format(float(x) * scale, fmt)


def compliant_figure(runs: Mapping[str, TaskRun], path: Path) -> Path:
    """Contact force (the run, and zoomed on the end) and object error of each controller; written to ``path``."""
    from mic_pin.viz.figures import pyplot

    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 8.0))
    t_end = max((float(r.series.t[-1]) for r in runs.values() if r.series.t.size), default=1.0)
    for k, r in runs.items():
        s = r.series
        axes[0].plot(s.t, s.contact_normal, color=_COLORS.get(k, "k"), label=_NAMES.get(k, k), lw=1.0)
        axes[1].plot(s.t, s.contact_normal, color=_COLORS.get(k, "k"), lw=1.0)
        axes[2].plot(s.t, 1e3 * np.linalg.norm(s.object_error, axis=1), color=_COLORS.get(k, "k"), lw=1.0)
        pred = r.metrics.contact_force_predicted
        if pred is not None:
            axes[1].axhline(pred, color=_COLORS.get(k, "k"), lw=0.8, ls=":")
    axes[0].set_ylabel("normal contact force [N]")
    axes[1].set_xlim(t_end - 0.6, t_end)
    axes[1].set_ylim(0.0, 150.0)
    axes[1].set_ylabel("the last 0.6 s [N]")
    axes[1].set_title("dotted: the impedance's prediction", fontsize="small")
    axes[2].set_ylabel("|p_ref - p| [mm]")
    for ax in axes:
        ax.set_xlabel("t [s]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize="small")
    task = next(iter(runs.values())).task
    fig.suptitle(
        f"Compliant wrists: MIC vs OIC vs per-arm impedance\n{textwrap.fill(task.description, 110)}", fontsize=9
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
