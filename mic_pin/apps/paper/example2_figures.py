"""Fig. 8 of the paper's Example 2: object errors, joint torques, the contact force and its estimate.

:func:`plot_example2` draws a :class:`~mic_pin.apps.paper.example2.Example2Run` (``mic-pin paper example2`` writes
``fig8.png`` and ``fig8_zoom.png`` with it); :mod:`mic_pin.apps.paper.example2` re-exports it.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from mic_pin.apps.paper.example2 import Example2Run

__all__ = ["plot_example2"]


def plot_example2(
    run: Example2Run,
    path: Path,
    *,
    others: dict[str, Example2Run] | None = None,
    window: tuple[float, float] | None = None,
) -> Path:
    """Fig. 8's layout: object errors (top), joint torques (middle), contact force and its estimate (bottom).

    Top: object position and velocity errors; middle: both arms' joint torques; bottom: the contact force with its
    estimate and the estimation error (of every run in ``others`` too).

    Args:
        run: The main run.
        path: PNG file.
        others: Further runs (other estimators) whose estimation error is overlaid.
        window: Time window [s] to show (None: the whole run).
    """
    from mic_pin.apps.paper.example2 import ESTIMATOR_LABELS, PAPER
    from mic_pin.viz import save_figure
    from mic_pin.viz.figures import pyplot

    plt = pyplot()

    s = run.signals
    t = s.t
    sel = np.ones(t.size, bool) if window is None else (t >= window[0]) & (t <= window[1])
    tt = t[sel]
    fig, ax = plt.subplots(3, 2, figsize=(12, 9), sharex=True)
    names = ("x [m]", "y [m]", "θ [rad]")
    for j, nm in enumerate(names):
        ax[0, 0].plot(tt, s.e[sel, j], lw=1, label=f"e_{nm}")
        ax[0, 1].plot(tt, s.e_dot[sel, j], lw=1, label=f"ė_{nm.replace('[m]', '[m/s]').replace('[rad]', '[rad/s]')}")
    ax[0, 0].set_ylabel("object error x_des − x")
    ax[0, 1].set_ylabel("object velocity error")
    lim = run.settings.torque_limit
    for i in range(2):
        a = ax[1, i]
        for j in range(s.tau[i].shape[1]):
            c = f"C{j}"
            big = 2 * (lim or 1e9)
            a.plot(
                tt,
                np.clip(s.tau_cmd[i][sel, j], -big, big),
                lw=0.6,
                alpha=0.35,
                color=c,
                label=f"τ{i + 1}{j + 1} commanded (clipped at ±{big:g})",
            )
            a.plot(tt, s.tau[i][sel, j], lw=1, color=c, label=f"τ{i + 1}{j + 1} applied")
        if lim is not None:
            for sgn in (-1, 1):
                a.axhline(sgn * lim, color="k", ls="--", lw=0.6)
        a.set_ylabel(f"arm {i + 1} joint torques [N m]")
    ax[2, 0].plot(tt, s.contact_force[sel, 0], lw=1.2, label="f_c,x true")
    ax[2, 0].plot(tt, s.contact_estimate[sel, 0], lw=0.8, ls="--", label="f_c,x estimate")
    ax[2, 0].plot(tt, s.contact_force[sel, 1], lw=1.2, label="f_c,y true")
    ax[2, 0].plot(tt, s.contact_estimate[sel, 1], lw=0.8, ls="--", label="f_c,y estimate")
    ax[2, 0].axhline(-PAPER.k_p * 0.1, color="gray", ls=":", lw=0.8, label="−k_p·0.1 = −10 N")
    ax[2, 0].set_ylabel("contact force on the object [N]")
    runs = {run.settings.estimator: run, **(others or {})}
    for name, r in runs.items():
        rs = r.signals
        rsel = np.ones(rs.t.size, bool) if window is None else (rs.t >= window[0]) & (rs.t <= window[1])
        err = rs.estimate_error
        lab = ESTIMATOR_LABELS.get(name, name)
        ax[2, 1].plot(rs.t[rsel], err[rsel, 0], lw=0.9, label=f"x, {lab}")
        ax[2, 1].plot(rs.t[rsel], err[rsel, 1], lw=0.9, label=f"y, {lab}")
    ax[2, 1].set_ylabel("estimation error F̂_c − F_c [N]")
    # the first ticks have no difference history (estimate = -G F_e): keep them from setting the scale
    lo_t = 0.02 if window is None else window[0]
    ok = [
        r.signals.estimate_error[(r.signals.t >= lo_t) & ((r.signals.t <= window[1]) if window else True), :2]
        for r in runs.values()
    ]
    span_e = max(float(np.abs(o).max()) for o in ok if o.size) if any(o.size for o in ok) else 1.0
    ax[2, 1].set_ylim(-1.1 * span_e, 1.1 * span_e)
    tc = run.metrics.t_contact
    for a in ax.ravel():
        a.grid(alpha=0.3)
        a.legend(fontsize=6, loc="best")
        if tc is not None and (window is None or window[0] <= tc <= window[1]):
            a.axvline(tc, color="r", lw=0.5, alpha=0.5)
    if window is not None:
        # keep the estimation-error panel readable: the first ticks (no history yet) can dwarf the impact
        ax[2, 1].set_xlim(window)
    ax[2, 0].set_xlabel("t [s]")
    ax[2, 1].set_xlabel("t [s]")
    span = "" if window is None else f", t in [{window[0]:.2f}, {window[1]:.2f}] s"
    fig.suptitle(
        f"Example 2 under MIC ({ESTIMATOR_LABELS[run.settings.estimator]}; contact at "
        f"{'-' if tc is None else f'{tc:.3f}'} s, red line){span}"
    )
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)
