"""Figures of a sweep's table: each metric against each parameter, and a stability map over two parameters.

- ``fig_<parameter>.png``: one panel per metric (:attr:`~mic_pin.studies.sweep.SweepSpec.metrics`) against the
  parameter, every run a dot (``error`` rows left out), the mean per parameter value a line when the parameter
  repeats (a grid with draws) and, for a categorical parameter (e.g. ``controller.kind``), one column per value.
  When another swept parameter takes 2 to 6 values, the points are coloured by it (one line per value) instead.
- ``fig_stability_map.png``: over two parameters, each run a marker: stable (filled), completed but not stable
  (open), diverged or error (cross).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pandas as pd

    from mic_pin.studies.sweep import SweepSpec

__all__ = ["stability_map", "sweep_figures"]


def _slug(key: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", key).strip("_")


def _numeric(col: pd.Series) -> bool:
    import pandas as pd

    return bool(pd.api.types.is_numeric_dtype(col)) and not pd.api.types.is_bool_dtype(col)


def _x(col: pd.Series) -> tuple[np.ndarray, list[str] | None]:
    """Positions on the x axis and, for a categorical column, the tick labels."""
    if _numeric(col):
        return col.to_numpy(dtype=float), None
    labels = sorted({str(v) for v in col})
    return np.array([labels.index(str(v)) for v in col], dtype=float), labels


def _metric_panels(
    plt: Any, table: pd.DataFrame, key: str, metrics: list[str], out: Path, group: str | None = None
) -> Path:
    fig, axes = plt.subplots(len(metrics), 1, sharex=True, figsize=(6.5, 2.2 * len(metrics) + 0.6), squeeze=False)
    x, labels = _x(table[key])
    groups = sorted({str(v) for v in table[group]}) if group is not None else []
    for ax, m in zip(axes[:, 0], metrics):
        y = table[m].to_numpy(dtype=float)
        if groups:  # one colour per value of the other parameter
            col = table[group].astype(str).to_numpy()
            for gv in groups:
                sel = np.flatnonzero(col == gv)
                sel = sel[np.argsort(x[sel], kind="stable")]
                ax.plot(x[sel], y[sel], "o-", ms=4, lw=0.8, alpha=0.8, label=f"{group} = {gv}")
            ax.legend(fontsize="x-small")
        else:
            ax.plot(x, y, "o", ms=4, alpha=0.6)
            ux = np.unique(x)
            if ux.size < x.size:
                ax.plot(ux, [np.nanmean(y[x == u]) for u in ux], "-", color="k", lw=1, label="mean")
                ax.legend(fontsize="small")
        ax.set_ylabel(m, fontsize="small")
        ax.grid(True, alpha=0.3)
    ax = axes[-1, 0]
    ax.set_xlabel(key)
    if labels is not None:
        ax.set_xticks(range(len(labels)), labels)
    fig.suptitle(f"sweep: metrics against {key}", fontsize="medium")
    fig.tight_layout()
    path = out / f"fig_{_slug(key)}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def stability_map(table: pd.DataFrame, axes: tuple[str, str], path: Path) -> Path:
    """Draw the stability map of ``table`` over the two parameters ``axes`` into ``path`` (returned)."""
    from mic_pin.viz.figures import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    xs, xl = _x(table[axes[0]])
    ys, yl = _x(table[axes[1]])
    status = table["status"].astype(str).to_numpy()
    stable = table["stable"].fillna(False).astype(bool).to_numpy() if "stable" in table else np.zeros(len(table), bool)
    groups = [
        ("stable", (status == "ok") & stable, {"marker": "o", "color": "tab:green"}),
        ("completed, not stable", (status == "ok") & ~stable, {"marker": "o", "mfc": "none", "color": "tab:orange"}),
        ("diverged / error", status != "ok", {"marker": "x", "color": "tab:red"}),
    ]
    for label, mask, style in groups:
        if mask.any():
            ax.plot(xs[mask], ys[mask], ls="none", ms=8, label=label, **style)
    if xl is not None:
        ax.set_xticks(range(len(xl)), xl)
    if yl is not None:
        ax.set_yticks(range(len(yl)), yl)
    ax.set_xlabel(axes[0])
    ax.set_ylabel(axes[1])
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.02, 1.0))
    ax.set_title("stability map (stable: completed, at rest, contact force settled)", fontsize="small")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def sweep_figures(spec: SweepSpec, table: pd.DataFrame, out: Path) -> list[Path]:
    """Every figure of a sweep (see the module docstring); returns the paths written."""
    from mic_pin.viz.figures import pyplot

    files: list[Path] = []
    if table.empty:
        return files
    plt = pyplot()
    done = table[table["status"] != "error"]
    metrics = [m for m in spec.metrics if m in done and not done[m].isna().all()]
    for key in spec.parameters:
        if key in done and metrics and len(done):
            # a second swept parameter with few values colours the points (e.g. the controller kind)
            others = [k for k in spec.parameters if k != key and k in done and 1 < done[k].astype(str).nunique() <= 6]
            files.append(_metric_panels(plt, done, key, metrics, out, group=others[0] if others else None))
    axes = spec.map_axes or (tuple(spec.parameters[:2]) if len(spec.parameters) >= 2 else None)
    if axes is not None:
        files.append(stability_map(table, (axes[0], axes[1]), out / "fig_stability_map.png"))
    return files
