"""``mic-pin stiffness --out DIR``: the stability map of MIC and OIC against stiff walls.

Wall stiffness x wall damping x estimator (x control period), MIC vs OIC, on the two-Panda wall push
(:mod:`mic_pin.studies.stability_map`). Written to ``--out``: ``fig_stability_map.png`` (one panel per controller
and estimator: stiffness against damping, settled or chattering), ``stability_map.md`` (the table and the boundary
sentences), ``stability_map.csv`` and ``metrics.json``. ``--fast``: stiffness 1e5 and 1e7 N/m, damping 200 N s/m,
the raw and the default estimator.
"""

from __future__ import annotations

import argparse
import csv
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mic_pin.apps._report import write_json
from mic_pin.studies.stability_map import (
    DEFAULT_ESTIMATORS,
    MapPoint,
    boundary,
    map_table_markdown,
    stability_map,
)

__all__ = ["FULL_DAMPINGS", "FULL_STIFFNESSES", "map_figure", "run_cli", "run_stiffness"]

#: The full map's axes: per contact point [N/m] and [N s/m].
FULL_STIFFNESSES = (1e5, 1e6, 1e7)
FULL_DAMPINGS = (50.0, 200.0, 2000.0)


def run_cli(args: argparse.Namespace) -> dict[str, Any]:
    """Entry point of ``mic-pin stiffness`` (``args.out``, ``fast``, ``no_progress``, ``control_period``)."""
    periods = tuple(getattr(args, "control_period", None) or (1e-3,))
    metrics = run_stiffness(Path(args.out), fast=args.fast, progress=not args.no_progress, control_periods=periods)
    return {"runs": metrics["runs"], "stable": metrics["stable"], "boundary": metrics["boundary"]}


def run_stiffness(
    out: Path,
    *,
    fast: bool = False,
    progress: bool = True,
    stiffnesses: Sequence[float] | None = None,
    dampings: Sequence[float] | None = None,
    control_periods: Sequence[float] = (1e-3,),
) -> dict[str, Any]:
    """Run the map and write its files into ``out``; returns the content of ``metrics.json``."""
    out.mkdir(parents=True, exist_ok=True)
    ks = stiffnesses or ((1e5, 1e7) if fast else FULL_STIFFNESSES)
    bs = dampings or ((200.0,) if fast else FULL_DAMPINGS)
    ests = (DEFAULT_ESTIMATORS[0], DEFAULT_ESTIMATORS[-1]) if fast else DEFAULT_ESTIMATORS
    total = len(ks) * len(bs) * len(ests) * 2 * len(control_periods)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total, desc="stability map", unit="run")
    points = stability_map(ks, bs, ests, control_periods=control_periods, on_point=(bar.update if bar else None))
    if bar is not None:
        bar.close()
    lines = boundary(points)
    map_figure(points, out / "fig_stability_map.png")
    (out / "stability_map.md").write_text(
        "# Stability map: MIC and OIC against stiff walls\n\nProduced by `mic-pin stiffness"
        + (" --fast" if fast else "")
        + "`.\n\n"
        + "\n".join(f"- {s}" for s in lines)
        + "\n\n"
        + map_table_markdown(points),
        encoding="utf-8",
    )
    rows = [p.as_dict() for p in points]
    with (out / "stability_map.csv").open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    metrics = {
        "command": "mic-pin stiffness" + (" --fast" if fast else ""),
        "runs": len(points),
        "stable": sum(p.stable for p in points),
        "boundary": lines,
        "points": rows,
    }
    write_json(out / "metrics.json", metrics)
    return metrics


def map_figure(points: Sequence[MapPoint], path: Path) -> Path:
    """One panel per (controller, estimator): wall stiffness (log) against damping, o settled, x chattering.

    Control periods are drawn side by side within a stiffness (marker size shrinks with the period).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ctls = list(dict.fromkeys(p.controller for p in points))
    ests = list(dict.fromkeys(p.estimator for p in points))
    cps = sorted({p.control_period for p in points}, reverse=True)
    ks = sorted({p.wall_stiffness for p in points})
    bs = sorted({p.wall_damping for p in points})
    fig, axes = plt.subplots(
        len(ctls), len(ests), figsize=(3.6 * len(ests), 2.8 * len(ctls)), squeeze=False, sharex=True, sharey=True
    )
    for i, c in enumerate(ctls):
        for j, e in enumerate(ests):
            ax = axes[i][j]
            for p in points:
                if p.controller != c or p.estimator != e:
                    continue
                x = ks.index(p.wall_stiffness) + 0.15 * (cps.index(p.control_period) - 0.5 * (len(cps) - 1))
                y = bs.index(p.wall_damping)
                if p.stable:
                    ax.plot(x, y, "o", color="tab:green", ms=11 - 2 * cps.index(p.control_period))
                else:
                    ax.plot(x, y, "x", color="tab:red", ms=11 - 2 * cps.index(p.control_period), mew=2.5)
            ax.set_title(f"{c.upper()}, {e}", fontsize=9)
            ax.set_xticks(np.arange(len(ks)), [f"{k:.0e}" for k in ks])
            ax.set_yticks(np.arange(len(bs)), [f"{b:g}" for b in bs])
            ax.set_xlim(-0.5, len(ks) - 0.5)
            ax.set_ylim(-0.5, len(bs) - 0.5)
            ax.grid(alpha=0.3)
            if i == len(ctls) - 1:
                ax.set_xlabel("wall stiffness per point [N/m]")
            if j == 0:
                ax.set_ylabel("wall damping [N s/m]")
    periods = ", ".join(f"{1e3 * cp:g} ms" for cp in cps)
    fig.suptitle(f"two Pandas push a box into a wall: o settles, x chatters (control period {periods})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
