"""Small matplotlib helpers (Agg backend, imported lazily) for the paper's and the demo's time-series figures."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mic_pin.exceptions import InvalidInputError, ShapeError

__all__ = ["save_figure", "time_series_figure"]


def pyplot() -> Any:
    """``matplotlib.pyplot``, imported on first use, without touching the user's backend.

    matplotlib picks a headless backend by itself where there is no display, so library code that only saves
    figures needs no ``matplotlib.use("Agg")`` (which would stop a notebook's inline figures from showing).
    """
    import matplotlib.pyplot as plt

    return plt


def time_series_figure(
    t: np.ndarray,
    panels: Sequence[Mapping[str, np.ndarray]],
    *,
    ylabels: Sequence[str] | None = None,
    title: str = "",
    xlabel: str = "t [s]",
    width: float = 7.0,
    panel_height: float = 2.2,
) -> Any:
    """One figure with stacked panels sharing the time axis; each panel plots its ``label -> series`` curves.

    Args:
        t: Time [s], shape (T,).
        panels: One mapping per panel, label -> values of shape (T,) (or (T, k): one curve per column, labelled
            ``label[j]``).
        ylabels: One y-axis label per panel (with units), or None.
        title: Figure title.
        xlabel: Label of the shared x axis.
        width: Figure width [in].
        panel_height: Height per panel [in].

    Returns:
        The matplotlib ``Figure``.

    Raises:
        InvalidInputError: no panels, or ``ylabels`` of the wrong length.
        ShapeError: a series does not have T rows.
    """
    plt = pyplot()
    tt = np.asarray(t, dtype=float)
    if not panels:
        raise InvalidInputError("time_series_figure needs at least one panel", name="panels")
    if ylabels is not None and len(ylabels) != len(panels):
        raise InvalidInputError(f"ylabels needs {len(panels)} entries, got {len(ylabels)}", name="ylabels")
    fig, axes = plt.subplots(len(panels), 1, sharex=True, figsize=(width, panel_height * len(panels)), squeeze=False)
    for a, (ax, panel) in enumerate(zip(axes[:, 0], panels)):
        for label, values in panel.items():
            v = np.asarray(values, dtype=float)
            if v.shape[0] != tt.shape[0]:
                raise ShapeError(f"panel {a} series {label!r}", (tt.shape[0], *v.shape[1:]), tuple(v.shape))
            if v.ndim == 1:
                ax.plot(tt, v, label=label)
            else:
                for j in range(v.shape[1]):
                    ax.plot(tt, v[:, j], label=f"{label}[{j}]")
        if ylabels is not None:
            ax.set_ylabel(ylabels[a])
        ax.grid(True, alpha=0.3)
        if panel:
            ax.legend(loc="best", fontsize="small")
    axes[-1, 0].set_xlabel(xlabel)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def save_figure(fig: Any, path: str | os.PathLike[str], dpi: int = 120, close: bool = True) -> Path:
    """Save ``fig`` as PNG (folders created) and close it; returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=dpi)
    if close:
        pyplot().close(fig)
    return p
