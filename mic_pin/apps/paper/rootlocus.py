"""The paper's Fig. 4: root loci of MIC and OIC over the object stiffness k2, and the stability verdicts.

``mic-pin paper rootlocus --out DIR`` sweeps k2 over [1e2, 1e6] N/m (log-spaced) with exact masses and the
Appendix-B parameters (k_p = 100), for b2 = 100 and b2 = 0, in free motion and in contact (obstacle spring k_w
engaged), and writes

- ``fig_rootlocus_b2_100.png``, ``fig_rootlocus_b2_0.png``: MIC left, OIC right; contact top, free bottom; poles
  coloured by log10 k2, the nominal k2 = 2e4 marked with black crosses, the imaginary axis in red;
- ``metrics.json``: ``{law: {phase: {b2_key: {"sum_of_roots", "unstable_k2_intervals"}}}}`` for law in
  (mic, oic), phase in (free, contact), b2_key in (b2_100, b2_0), plus ``controllability_det`` (numerical, free
  motion, nominal parameters) and ``controllability_det_formula`` (the paper's (30));
- ``verdicts.json``: per law, phase and b2 at the nominal k2: the largest pole real part [1/s], the stability verdict
  from the eigenvalues and from the Routh-Hurwitz array of the closed-loop characteristic polynomial, and whether
  the whole k2 range is stable.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from mic_pin.apps._report import write_json
from mic_pin.linear import (
    PAPER_CHAIN,
    ImpedanceGains,
    RootLocus,
    closed_loop,
    controllability_det,
    controllability_det_formula,
    make_law,
    root_locus,
    routh_hurwitz_stable,
    unstable_k2_intervals,
)

__all__ = ["B2_VALUES", "K2_RANGE", "run_cli", "run_rootlocus"]

B2_VALUES = {"b2_100": 100.0, "b2_0": 0.0}
K2_RANGE = (1e2, 1e6)
LAWS = ("mic", "oic")
PHASES = {"free": False, "contact": True}


def run_rootlocus(
    fast: bool = False, progress: bool = True
) -> tuple[dict[str, Any], dict[tuple[str, str, str], RootLocus], dict[str, Any]]:
    """Compute the metrics, the loci and the verdicts: (metrics, {(law, phase, b2_key): RootLocus}, verdicts)."""
    from tqdm import tqdm

    gains = ImpedanceGains()
    n_locus, n_search = (60, 80) if fast else (400, 400)
    k2 = np.geomspace(*K2_RANGE, n_locus)
    metrics: dict[str, Any] = {law: {ph: {} for ph in PHASES} for law in LAWS}
    verdicts: dict[str, Any] = {law: {ph: {} for ph in PHASES} for law in LAWS}
    loci: dict[tuple[str, str, str], RootLocus] = {}
    combos = [(law, ph, bk) for law in LAWS for ph in PHASES for bk in B2_VALUES]
    for law, ph, bk in tqdm(combos, desc="root loci", file=sys.stderr, disable=not progress, leave=False):
        plant = PAPER_CHAIN.with_(b2=B2_VALUES[bk])
        contact = PHASES[ph]
        cl = closed_loop(make_law(law, plant, gains), plant, contact)
        poles = cl.poles
        intervals = unstable_k2_intervals(law, plant, gains, contact, K2_RANGE, n=n_search)
        metrics[law][ph][bk] = {"sum_of_roots": float(np.sum(poles).real), "unstable_k2_intervals": intervals}
        verdicts[law][ph][bk] = {
            "max_real_part_nominal": float(poles.real.max()),
            "stable_nominal_eigenvalues": bool(poles.real.max() < 0.0),
            "stable_nominal_routh_hurwitz": routh_hurwitz_stable(np.poly(cl.A).real),
            "stable_over_k2_range": not intervals,
        }
        loci[(law, ph, bk)] = root_locus(law, plant, gains, contact, k2)
    metrics["controllability_det"] = controllability_det(PAPER_CHAIN)
    metrics["controllability_det_formula"] = controllability_det_formula(PAPER_CHAIN)
    return metrics, loci, verdicts


def _plot(loci: dict[tuple[str, str, str], RootLocus], b2_key: str, path: Path) -> None:
    from mic_pin.viz.figures import pyplot

    plt = pyplot()

    gains = ImpedanceGains()
    fig, axes = plt.subplots(2, 2, figsize=(12, 8), layout="constrained")
    sc = None
    for j, law in enumerate(LAWS):
        for i, ph in enumerate(("contact", "free")):
            ax = axes[i, j]
            rl = loci[(law, ph, b2_key)]
            c = np.repeat(np.log10(rl.k2), rl.poles.shape[1])
            sc = ax.scatter(rl.poles.real.ravel(), rl.poles.imag.ravel(), c=c, s=4, cmap="viridis")
            plant = PAPER_CHAIN.with_(b2=B2_VALUES[b2_key])
            nominal = closed_loop(make_law(law, plant, gains), plant, PHASES[ph]).poles
            ax.plot(nominal.real, nominal.imag, "kx", ms=7, label="nominal k2 = 2e4")
            ax.axvline(0.0, color="r", lw=0.8)
            ax.set_title(
                f"{law.upper()}, {'in contact' if ph == 'contact' else 'no contact'}, b2 = {B2_VALUES[b2_key]:g}"
            )
            ax.set_xlabel("Re s [1/s]")
            ax.set_ylabel("Im s [rad/s]")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    if sc is not None:
        fig.colorbar(sc, ax=axes, label="log10 k2 [N/m]")
    fig.suptitle("Root loci over k2 in [1e2, 1e6] N/m (MIC left, OIC right; contact top, free bottom)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_cli(args: argparse.Namespace) -> dict[str, Any]:
    """Entry point of ``mic-pin paper rootlocus``: figures and ``metrics.json``; returns the metrics."""
    out = Path(args.out)
    metrics, loci, verdicts = run_rootlocus(
        fast=bool(getattr(args, "fast", False)), progress=not bool(getattr(args, "no_progress", False))
    )
    for bk in B2_VALUES:
        _plot(loci, bk, out / f"fig_rootlocus_{bk}.png")
    write_json(out / "verdicts.json", verdicts)
    write_json(out / "metrics.json", metrics)
    return metrics
