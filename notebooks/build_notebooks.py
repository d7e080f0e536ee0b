"""Write the notebooks of this folder (01-03) from the cell sources below, without outputs.

Run ``.venv/bin/python notebooks/build_notebooks.py`` after editing a cell here; the committed ``.ipynb`` files are
what users open (``tests/test_notebooks.py`` executes every ``notebooks/*.ipynb`` and checks that none carries
outputs). Each notebook reads ``MIC_PIN_FAST`` (``1``: shorter runs, as the test suite does).
"""

from __future__ import annotations

import sys
from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).resolve().parent

# Shared first code cell: the fast switch and two display helpers (a figure shown once, an offline page embedded).
PREAMBLE = '''\
%matplotlib inline
import os
from pathlib import Path

FAST = os.environ.get("MIC_PIN_FAST", "").strip().lower() not in ("", "0", "false", "no")
OUT = Path("out", "notebooks")  # files this notebook writes (relative to the working directory)
OUT.mkdir(parents=True, exist_ok=True)

import numpy as np
import matplotlib.pyplot as plt
from IPython.display import HTML, Image, display


def show(fig):
    """Show a matplotlib figure once (whatever backend a library switched to) and free it."""
    display(fig)
    plt.close(fig)


def embed(page, height=480):
    """Embed a self-contained HTML page (an offline Meshcat replay) in an iframe: still shows without a kernel."""
    from html import escape

    return HTML(f'<div style="width: 100%; height: {height}px"><iframe srcdoc="{escape(page, quote=True)}" '
                'style="width: 100%; height: 100%; border: none"></iframe></div>')


print("FAST mode" if FAST else "full mode", "- files go to", OUT)'''


def md(text: str) -> nbformat.NotebookNode:
    return new_markdown_cell(text.strip("\n"))


def code(text: str) -> nbformat.NotebookNode:
    return new_code_cell(text.strip("\n"))


# ---------------------------------------------------------------------------------------------------------------
NB1 = [
    md(r"""
# 1 · The linear benchmark: MIC vs OIC on a three-mass chain (the paper's Example 1, Figs. 4–6)

Moosavian & Papadopoulos compare two ways of making a manipulated object behave like a target impedance
$m_{des}\,\ddot e + k_d\,\dot e + k_p\,e + f_c = 0$ (errors $e = x_{des} - x$, $f_c$ the environment's force on
the object):

* **OIC** (object impedance control) imposes the impedance on the **object** only;
* **MIC** (multiple impedance control) imposes the **same** impedance on the object **and on every manipulator
  part** (here: every mass of the chain).

Their benchmark is a chain $m_1 - k_1, b_1 - m_2 - k_2, b_2 - m_3$ on one axis: $m_1 = 100$ kg is driven by the
force $F_1$, $m_3 = 10$ kg is the object, and an obstacle (a spring $k_w = 10^5$ N/m) waits at $x_w = 0.7$ m. The
actuator is a Butterworth filter (30 rad/s) followed by a ±80 N limit.

This notebook tells the story in three steps: **stability over the object stiffness $k_2$** (root loci, Fig. 4),
**time responses** with $k_p = 100$ N/m (Fig. 5: the OIC keeps bouncing on the obstacle, the MIC settles) and with
$k_p = 1000$ N/m (Fig. 6, where the ±80 N limit decides everything), then a **playback** of both chains.
The code is `mic_pin.linear` (independent of Pinocchio); the reading of the paper behind every choice, with all the
numbers, is in `docs/reproduction_example1.md`.
"""),
    code(PREAMBLE),
    code('''
from mic_pin.linear import (PAPER_CHAIN, PAPER_X0, ImpedanceGains, closed_loop, controllability_det,
                            controllability_det_formula, make_law, root_locus, sum_of_roots_formula,
                            unstable_k2_intervals)
from mic_pin.linear.simulate import Actuator, oscillation, simulate
from mic_pin.apps.paper.example1 import example1_figure, run_metrics

plant = PAPER_CHAIN            # Appendix B: masses [kg], springs [N/m], dampers [N s/m], free lengths [m], obstacle
gains = ImpedanceGains()       # m_des = 100 kg, k_d = 700 N s/m, k_p = 100 N/m
print(plant)
print(gains)
print("initial state (x1, x2, x3 [m], velocities [m/s]):", PAPER_X0)
det, det30 = controllability_det(plant), controllability_det_formula(plant)
print(f"controllability determinant: numerical {det:.10e}, the paper's (30) {det30:.10e}, "
      f"relative difference {abs(det / det30 - 1):.1e}")'''),
    md(r"""
## Stability over the object stiffness (Fig. 4)

Both laws are linear in the state, so the closed loop (exact masses, no actuator filter, no limit) is a sixth-order
linear system, free or in contact (the obstacle spring engaged). Sweeping the object's stiffness $k_2$ over
$[10^2, 10^6]$ N/m gives the root loci below, for a damped ($b_2 = 100$ N s/m) and an undamped ($b_2 = 0$) object.
Black crosses: the nominal $k_2 = 2\cdot10^4$ N/m; red line: the imaginary axis (poles to its right are unstable).
"""),
    code('''
B2 = {"b2 = 100": 100.0, "b2 = 0": 0.0}
LAWS, PHASES = ("mic", "oic"), {"free": False, "contact": True}
k2 = np.geomspace(1e2, 1e6, 80 if FAST else 400)

fig, axes = plt.subplots(2, 4, figsize=(16, 7), layout="constrained")
for i, (b2_name, b2) in enumerate(B2.items()):
    p = plant.with_(b2=b2)
    for j, (law, (phase, contact)) in enumerate((l, ph) for l in LAWS for ph in PHASES.items()):
        ax = axes[i, j]
        rl = root_locus(law, p, gains, contact, k2)
        sc = ax.scatter(rl.poles.real.ravel(), rl.poles.imag.ravel(), s=3,
                        c=np.repeat(np.log10(rl.k2), rl.poles.shape[1]), cmap="viridis")
        nominal = closed_loop(make_law(law, p, gains), p, contact).poles
        ax.plot(nominal.real, nominal.imag, "kx", ms=7)
        ax.axvline(0.0, color="r", lw=0.8)
        ax.set_title(f"{law.upper()}, {phase}, {b2_name}", fontsize=10)
        ax.set_xlabel("Re s [1/s]")
        ax.grid(alpha=0.3)
    axes[i, 0].set_ylabel("Im s [rad/s]")
fig.colorbar(sc, ax=axes, label="log10 k2 [N/m]")
show(fig)'''),
    md(r"""
The poles that matter are the slow ones near the imaginary axis. The table lists, per case, the largest real part
at the nominal $k_2$ and the $k_2$ intervals (within the sweep) where some pole has a positive real part, next to
the sum of the roots against the paper's closed forms (33)–(34).
"""),
    code('''
n_search = 80 if FAST else 400
print(f"{'law':4} {'phase':8} {'b2':9} {'max Re (nominal) [1/s]':>23} {'sum of roots':>13} {'(33)/(34)':>10}"
      "   unstable k2 intervals [N/m]")
for b2_name, b2 in B2.items():
    p = plant.with_(b2=b2)
    for law in LAWS:
        for phase, contact in PHASES.items():
            poles = closed_loop(make_law(law, p, gains), p, contact).poles
            bad = unstable_k2_intervals(law, p, gains, contact, (1e2, 1e6), n=n_search)
            text = ", ".join(f"[{lo:.4g}, {hi:.4g}]" for lo, hi in bad) or "none"
            print(f"{law:4} {phase:8} {b2_name:9} {poles.real.max():23.3f} {poles.sum().real:13.2f} "
                  f"{sum_of_roots_formula(law, p, p, gains):10.2f}   {text}")'''),
    md(r"""
What to read from it: with a damped object both laws are stable at the nominal stiffness, free and in contact
("parameters chosen so that stability is ensured in both phases"). With $b_2 = 0$ the OIC is unstable at the nominal
$k_2$ in both phases while the MIC stays stable: imposing the impedance on every part damps the internal mode that
the OIC leaves alone. Over the whole sweep, the paper's claims hold only in part (the OIC loses stability in free
motion for $k_2$ between about $4\cdot10^4$ and $1.8\cdot10^5$ N/m even with $b_2 = 100$; the MIC has a very weakly
unstable pair for $b_2 = 0$, in contact, at low $k_2$): see §5.8 of the reproduction note.

## Time responses with $k_p = 100$ N/m (Fig. 5)

Now the nonlinear simulation: 10 s of RK4, the obstacle engaged only when $x_3 > x_w$, the Butterworth filter and
the ±80 N limit on the applied force. The reference approaches $x_w + 0.1$ m exponentially, so the object must
press on the obstacle. (FAST mode uses a 5× coarser step; the curves do not change visibly.)
"""),
    code('''
DT = 5e-4 if FAST else 1e-4   # [s] RK4 step (the CLI's --fast uses the same)
T_END = 10.0                  # [s]


def run_pair(kp, actuator=None):
    """Both laws on the paper's chain with stiffness kp [N/m]; returns {"mic": ChainRun, "oic": ChainRun}."""
    g = ImpedanceGains(kp=kp)
    return {law: simulate(make_law(law, plant, g), plant, actuator=actuator, t_end=T_END, dt=DT) for law in LAWS}


def metrics_table(runs):
    keys = ("t_contact", "limit_cycle", "e3_amplitude_last_2s", "contact_force_mean_last_2s", "peak_applied_force")
    print(f"{'':5}" + "".join(f"{k:>28}" for k in keys))
    for law, r in runs.items():
        m = run_metrics(r)
        print(f"{law:5}" + "".join(f"{m[k]!s:>28}" if isinstance(m[k], bool) else f"{m[k]:28.5g}" for k in keys))


runs100 = run_pair(100.0)
show(example1_figure(runs100, 100.0, "k_p = 100 N/m: MIC (left) vs OIC (right)"))  # Fig. 5 layout
metrics_table(runs100)'''),
    md(r"""
Both chains reach the obstacle at about 3.1 s (the paper: "≈ 3.0 s"). Zoom on the last seconds: the OIC's object
keeps bouncing (the contact force returns to zero every cycle: a persistent impact), the MIC's settles against the
obstacle at the force the impedance predicts ($\approx -30$ N). `limit_cycle` above is the criterion of
`mic_pin.linear.simulate.oscillation` on the detrended $x_3$ (amplitude, decay ratio and zero crossings over the last
2 s).
"""),
    code('''
fig, axes = plt.subplots(1, 2, figsize=(12, 3.2), sharey=True)
for ax, law in zip(axes, LAWS):
    r = runs100[law]
    last = r.t >= 6.0
    ax.plot(r.t[last], r.contact_force[last], lw=0.8)
    osc = oscillation(r)
    ax.set_title(f"{law.upper()}: contact force, t > 6 s (x3 amplitude {osc.amplitude_last:.2g} m, "
                 f"limit cycle: {osc.limit_cycle})", fontsize=9)
    ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3)
axes[0].set_ylabel("f_c [N]")
show(fig)'''),
    md(r"""
## A stiffer impedance, $k_p = 1000$ N/m (Fig. 6)

For $k_p = 1000$ N/m the paper reports that the OIC's oscillation gets worse (a limit cycle of larger amplitude)
while the MIC still gives a good, if less damped, response. With the ±80 N limit in place that is not what happens:
the steady force this impedance asks for (about 283 N for the MIC, 297 N for the OIC) is far beyond 80 N, so the
limit binds for good, both laws end up applying the same constant 80 N, and neither keeps oscillating. Without the
limit (the Butterworth filter kept) the paper's description comes back: the OIC's limit cycle is about ten times
the one at $k_p = 100$ and the MIC converges (§6 of the reproduction note). Both cases:
"""),
    code('''
runs1000 = run_pair(1000.0)
show(example1_figure(runs1000, 1000.0, "k_p = 1000 N/m with the ±80 N limit"))
metrics_table(runs1000)
runs1000_free = run_pair(1000.0, actuator=Actuator(f_max=None))
show(example1_figure(runs1000_free, 1000.0, "k_p = 1000 N/m, Butterworth filter only (no force limit)"))
metrics_table(runs1000_free)'''),
    md(r"""
## Playback

The two chains of the $k_p = 100$ N/m runs side by side in Meshcat (MIC in front, OIC behind; the grey plate is the
obstacle at $x_w$; the red bar above each row grows from the obstacle with the contact force, 5 mm per newton).
The page is self-contained (three.js inlined, no server), so it keeps working in a saved notebook; it is also
written to `out/notebooks/example1_replay.html`. Open *Controls › Animations* in the viewer to scrub. The OIC's
bounce is only half a millimetre: watch its force bar flicker rather than the blocks.
"""),
    code('''
from mic_pin.apps.paper.example1 import replay_example1

page = replay_example1(runs100, OUT / "example1_replay.html",
                       title="Example 1, k_p = 100 N/m: MIC (front) vs OIC (back)")
print(f"replay page: {len(page) / 1e6:.2f} MB, {T_END:g} s")
embed(page)'''),
    md(r"""
**Summary.** On this benchmark the MIC's extra impedances (one per part) buy stability margin: with a soft, damped
object it settles in contact where the OIC keeps impacting, and with an undamped object it stays stable where the
OIC does not. Next: `02_example2_rcc.ipynb` takes the MIC to two planar arms on Pinocchio; the command line
`mic-pin paper example1 --kp 100 --out DIR` and `mic-pin paper rootlocus --out DIR` write these figures and their
metrics as files.
"""),
]

# ---------------------------------------------------------------------------------------------------------------
NB2 = [
    md(r"""
# 2 · Two planar arms with a remote-centre compliance (the paper's Example 2, Fig. 8)

Two planar 2R arms hold a 3 kg object ($I_G = 0.5$ kg m²) by pivots 0.3 m either side of its centre; the second arm
holds it through an **RCC** (remote-centre compliance: a spring-damper, $k_e = 2\cdot10^4$ N/m,
$b_e = 500$ N s/m per axis). Under **MIC** the object follows $x_{G,des} = 1 - e^{-t}$ m, $y_{G,des} = 0.5$ m,
$\theta_{des} = \theta_0$ into a wall at $x_w = 1.2$ m, met by the object's right grasp point. The reference ends
0.1 m beyond the wall, so the impedance predicts a steady contact force $F_c = -k_p\,e_x = -100 \cdot 0.1 = -10$ N.
The controller does not measure the contact force: it **estimates** it from the object's motion and the wrist
forces (the paper's Appendix A; (A.3) here).

The plant is Pinocchio's constrained dynamics (`mic_pin.sim`, pivots as point constraints, the RCC as a force
element), the controller `controllers.MIC`; the reproduction note with all numbers is
`docs/reproduction_example2.md`. FAST mode simulates 3 s at a 0.5 ms step instead of the paper's 15 s at 0.1 ms.
"""),
    code(PREAMBLE),
    code('''
from mic_pin.apps.paper.example2 import PAPER, initial_state_check, plot_example2, run_example2

check = initial_state_check()
for key, value in check.items():
    if isinstance(value, float):
        print(f"{key}: {value:.4g}")
print("used:", {k: np.round(v, 4).tolist() for k, v in check["used"].items()})'''),
    md(r"""
The printed initial joint angles put the two end-effectors about 0.71 m apart, not the 0.6 m the grasp points are
apart: an RCC stretched by 0.11 m would start with a 2.2 kN force. We keep arm 1's printed angles, place the object
on its grasp and solve arm 2 by inverse kinematics with the RCC at rest (the numbers above).

## The run
"""),
    code('''
DURATION, DT = (3.0, 5e-4) if FAST else (PAPER.duration, 1e-4)
run = run_example2(DURATION, dt=DT, estimator="velocity_difference", progress=not FAST)
m = run.metrics
print(f"simulated {DURATION:g} s in {run.wall_time:.1f} s of wall time")
print(f"first contact       {m.t_contact:.3f} s      (paper: about {PAPER.t_contact:g} s)")
print(f"final error x       {m.final_error['x']:.4f} m     (paper: {PAPER.final_error_x:g} m)")
print(f"steady force x      {m.contact_force_steady['x']:.3f} N    "
      f"(paper: -k_p e_x = {PAPER.contact_force_steady_x:g} N)" + ("   [FAST: not yet steady]" if FAST else ""))
print(f"-k_p e_x (window)   {m.minus_kp_ex_steady:.3f} N")
print(f"estimate error      {m.estimate_error_max_after_impact:.3g} N once the impact is 0.2 s old, "
      f"{m.estimate_error_max_impact:.3g} N during it")
print(f"torque limits hit   {m.torque_saturated}")'''),
    md(r"""
## Fig. 8

Top: the object's position and velocity errors ($x$, $y$, $\theta$); middle: both arms' joint torques (faint:
commanded, clipped for the plot; solid: applied, within the ±100 N m limits); bottom: the contact force with its
estimate, and the estimation error. The red line marks the first contact.
"""),
    code('''
fig8 = plot_example2(run, OUT / "fig8.png")
display(Image(filename=str(fig8)))
tc = m.t_contact
zoom = plot_example2(run, OUT / "fig8_zoom.png",
                     window=(max(0.0, tc - 0.1), min(float(run.signals.t[-1]), tc + 0.7)))
display(Image(filename=str(zoom)))'''),
    md(r"""
Read it like this: the object moves freely until the impact at about 1.1 s, then rests on the wall while $x_{des}$
keeps creeping towards 1 m, so $e_x$ grows to 0.1 m and the contact force to $-k_p e_x = -10$ N. $f_{c,y}$ stays
zero (a frictionless wall) and $e_y$ converges smoothly. The estimate is exact to a few hundredths of a newton once
the impact is 0.2 s old; while the impact lasts (a spike of a few hundred newtons within milliseconds) it is off by
a few newtons.

## How good is the contact-force estimate?

Appendix A allows two estimates of the object's acceleration: (A.3) differentiates the measured velocity once,
(A.4) differentiates the pose twice. The same run with (A.4):
"""),
    code('''
other = run_example2(DURATION, dt=DT, estimator="pose_difference", progress=not FAST)
fig, ax = plt.subplots(figsize=(10, 3.5))
for r, label in ((run, "(A.3) velocity difference"), (other, "(A.4) pose second difference")):
    s = r.signals
    ax.plot(s.t, np.linalg.norm(s.estimate_error[:, :2], axis=1), lw=0.9, label=label)
ax.set_yscale("log")
ax.set_ylim(1e-4, None)
ax.axvline(tc, color="r", lw=0.6)
ax.set_xlabel("t [s]")
ax.set_ylabel("|F_c estimate - F_c| [N]")
ax.legend()
ax.grid(alpha=0.3, which="both")
show(fig)
for r in (run, other):
    print(r.settings.estimator, f"max error after the impact: {r.metrics.estimate_error_max_after_impact:.3g} N")'''),
    md(r"""
## Playback

The run in Meshcat: both arms, the object, the wall, and force arrows (blue: the wrist forces each arm applies on
the object; red: the wall's force at the contact point; 5 mm per newton). Offline page, embedded below and written to
`out/notebooks/example2_replay.html` (`Replay(..., live=True)` would draw on a live Meshcat server instead).
"""),
    code('''
from mic_pin.viz import Replay

scene = run.setup.scene
replay = Replay.from_result(run.result, scene.robots, scene.payload, arrow_scale=0.005,
                            title="Example 2 under MIC (A.3 estimate)")
replay.save(OUT / "example2_replay.html")
print(f"animation: {replay.duration:.3f} s, {len(replay.data.times)} keyframes")
replay.show(height=420)'''),
    md(r"""
**Summary.** With the MIC on a Pinocchio plant the paper's Example 2 numbers come back: contact at about 1.09 s,
a final $x$ error of 0.1 m and a steady force of −10 N, with a contact force estimated (not measured) that is exact
once the impact is over. The command `mic-pin paper example2 --out DIR` writes the same figures, `metrics.json` and
`replay.html`. Next: `03_two_pandas_wall.ipynb`, the same idea on two 7-DOF Pandas, against the OIC and per-arm
impedance.
"""),
]

# ---------------------------------------------------------------------------------------------------------------
NB3 = [
    md(r"""
# 3 · Two Pandas carry a box into a wall: MIC vs OIC vs per-arm impedance

Two Franka Pandas (loaded from `example-robot-data`'s URDF on Pinocchio) hold a 2.5 kg box with rigid grasps. A 1 s
minimum-jerk reference moves the box towards a wall 10 cm ahead and ends 8 cm **beyond** it, so the box must hit
the wall and then push on it. Three controllers get the same gains
($M_{des} = 5$ kg, $k_d = 200$ N s/m, $k_p = 400$ N/m on translation; a tenth of that on rotation):

* **MIC**: one impedance imposed on the object **and** on both end-effectors (their references follow from the
  grasps), with models of the object and of the arms;
* **OIC**: the impedance on the object only, wrenches distributed to the arms;
* **per-arm impedance**: each arm runs its own impedance towards its grasp point, with no object model at all.

What to look for: how closely each tracks the reference before the impact, how hard it hits, which steady force it
settles at ($k_p d$ in series with the wall for MIC and OIC; **two** springs in parallel, $2 k_p d$, for per-arm
impedance), and how much the arms squeeze the box (internal force). The plant is Pinocchio's constrained dynamics
(`mic_pin.sim`); the task and metrics come from `mic_pin.scenarios`, as in `mic-pin demo`. FAST mode simulates 0.8 s
(just past the impact) with Euler steps instead of 2 s with RK4.
"""),
    code(PREAMBLE),
    code('''
from mic_pin.scenarios import CONTROLLER_KINDS, run_task, two_panda_wall_task

DURATION, INTEGRATOR = (0.8, "euler") if FAST else (2.0, "rk4")
task = two_panda_wall_task(box_mass=2.5, depth=0.08, duration=DURATION, with_geometry=True)
print(task.description)
for kind in CONTROLLER_KINDS:
    print(f"predicted steady contact force, {kind:9}: {task.predicted_steady_force(kind):6.2f} N")'''),
    md("## The three runs"),
    code('''
NAMES = {"mic": "MIC", "oic": "OIC", "impedance": "per-arm impedance"}
runs = {kind: run_task(task, kind, integrator=INTEGRATOR, progress=not FAST) for kind in CONTROLLER_KINDS}

rows = [("stable", "", 1), ("object_error_rms_free", "mm", 1e3), ("object_error_final", "mm", 1e3),
        ("ee_error_rms_free", "mm", 1e3), ("t_contact", "s", 1), ("contact_force_peak", "N", 1),
        ("contact_force_steady", "N", 1), ("contact_force_predicted", "N", 1), ("internal_force_peak", "N", 1),
        ("internal_force_steady", "N", 1), ("torque_saturated", "", 1), ("wall_time", "s", 1)]
print(f"{'':28}" + "".join(f"{NAMES[k]:>20}" for k in runs))
for key, unit, scale in rows:
    cells = []
    for r in runs.values():
        v = getattr(r.metrics, key)
        cells.append(f"{v!s:>20}" if isinstance(v, bool) or v is None else f"{v * scale:20.4g}")
    print(f"{key + (f' [{unit}]' if unit else ''):28}" + "".join(cells))'''),
    md(r"""
`contact_force_steady` is the mean normal force over the last 0.3 s; in full mode it sits on its prediction for
MIC and OIC, and near twice as high for per-arm impedance, whose two end-effector springs act in parallel on the
box. (In FAST mode the run stops 0.8 s in, before the force has settled: compare with the full run.) Before the
impact MIC and OIC track to a fraction of a millimetre and nearly coincide: with rigid grasps and exact models the
MIC's end-effector impedances are the rigid image of the object's. Per-arm impedance, with no model of the box,
carries its weight only through the stretch of its springs and lags by centimetres.

## Time series
"""),
    code('''
COLORS = {"mic": "tab:blue", "oic": "tab:orange", "impedance": "tab:green"}
fig, axes = plt.subplots(4, 1, figsize=(10, 10), sharex=True)
for kind, r in runs.items():
    s = r.series
    kw = dict(color=COLORS[kind], lw=2.0 if kind == "mic" else 1.2, ls="--" if kind == "oic" else "-",
              label=NAMES[kind])
    axes[0].plot(s.t, 1e3 * np.linalg.norm(s.object_error, axis=1), **kw)
    axes[1].plot(s.t, 1e3 * s.ee_error.max(axis=1), **kw)
    axes[2].plot(s.t, s.contact_normal, **kw)
    axes[3].plot(s.t, s.internal_force, **kw)
    if r.metrics.contact_force_predicted is not None:
        axes[2].axhline(r.metrics.contact_force_predicted, color=COLORS[kind], ls=":", lw=1)
for ax, label in zip(axes, ("object position error [mm]", "worst EE position error [mm]",
                            "normal contact force [N]\\n(dotted: predicted steady)", "internal force [N]")):
    ax.set_ylabel(label)
    ax.grid(alpha=0.3)
tcs = [r.metrics.t_contact for r in runs.values() if r.metrics.t_contact is not None]
for ax in axes:
    if tcs:
        ax.axvline(min(tcs), color="0.5", ls="--", lw=0.8)
axes[0].legend()
axes[-1].set_xlabel("t [s]")
fig.suptitle("Two Pandas, 2.5 kg box into a wall (dashed: first contact)")
fig.tight_layout()
show(fig)'''),
    md(r"""
The internal force is the part of the measured wrist wrenches in the null space of the grasp map,
$(1 - G^\# G) F_e$, moved to the grasp points: the squeeze that does not move the box. Per-arm impedance has no
notion of it, so whatever its two springs disagree about ends up squeezing the box.

## When the controller's model of the box is wrong

MIC and OIC use a model of the object (per-arm impedance does not). Below, both believe the box weighs 1.3 times
its true mass (and inertia); the sag this causes before the impact and the steady force after it show how much each
leans on its model.
"""),
    code('''
scale = 1.3
wrong = {kind: run_task(task, kind, integrator=INTEGRATOR, object_mass_scale=scale) for kind in ("mic", "oic")}
fig, axes = plt.subplots(1, 2, figsize=(12, 3.5))
for kind, r in wrong.items():
    for rr, ls, lab in ((runs[kind], "-", "exact model"), (r, "--", f"mass x{scale:g}")):
        axes[0].plot(rr.series.t, 1e3 * rr.series.object_error[:, 2], color=COLORS[kind], ls=ls,
                     label=f"{NAMES[kind]}, {lab}")
        axes[1].plot(rr.series.t, rr.series.contact_normal, color=COLORS[kind], ls=ls)
axes[0].set_ylabel("vertical object error z_ref - z [mm]")
axes[1].set_ylabel("normal contact force [N]")
for ax in axes:
    ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3)
axes[0].legend(fontsize=8)
fig.tight_layout()
show(fig)
for kind, r in wrong.items():
    print(f"{NAMES[kind]:4} x{scale:g}: stable {r.metrics.stable}, object error (free) "
          f"{1e3 * r.metrics.object_error_rms_free:.2f} mm, steady force {r.metrics.contact_force_steady:.2f} N")
g = float(-task.scene.gravity[2])
print(f"expected sag from the mass error: (scale - 1) m g / k_p = "
      f"{1e3 * (scale - 1) * task.scene.payload.mass * g / task.gains.k_p[2, 2]:.1f} mm")'''),
    md(r"""
The wrong model shows in free motion (the feedforward over-compensates the weight, so the box rides high by about
$(s - 1)\,m g / k_p$ until the impedance's spring balances it) but not in the steady contact force, which only the
impedance and the wall set.
"""),
    md(r"""
## Playback

The MIC run in Meshcat (collision meshes keep the page light: about 1.6 MB for two Pandas). Blue arrows: the force
each hand applies on the box; red: the wall's force at the contact points. Offline page, embedded below and written to
`out/notebooks/two_pandas_mic.html`; the per-arm impedance run follows for comparison.
"""),
    code('''
from mic_pin.viz import Replay

robots, payload = task.scene.robots, task.scene.payload
replays = {}
for kind in ("mic", "impedance"):
    replays[kind] = Replay.from_result(runs[kind].result, robots, payload, arrow_scale=0.004,
                                       title=f"Two Pandas, box into a wall: {NAMES[kind]}")
    replays[kind].save(OUT / f"two_pandas_{kind}.html")
print(f"animations: {replays['mic'].duration:.3f} s")
replays["mic"].show(height=460)'''),
    code('replays["impedance"].show(height=460)'),
    md(r"""
## n arms: the same task with three Pandas

Nothing above is specific to two arms: `three_panda_wall_task` puts a third Panda behind the box, its hand on the
top face, and the same three controllers run unchanged (FAST mode runs only the MIC).
"""),
    code('''
from mic_pin.scenarios import three_panda_wall_task

task3 = three_panda_wall_task(box_mass=3.0, duration=DURATION)
kinds3 = ("mic",) if FAST else CONTROLLER_KINDS
runs3 = {kind: run_task(task3, kind, integrator=INTEGRATOR) for kind in kinds3}
for kind, r in runs3.items():
    mm = r.metrics
    print(f"{NAMES[kind]:18} stable {mm.stable!s:5}  object error (free) {1e3 * mm.object_error_rms_free:6.2f} mm  "
          f"steady force {mm.contact_force_steady:6.2f} N (predicted {mm.contact_force_predicted:.2f} N)")'''),
    md(r"""
## Compliant wrists: where MIC and OIC part

With rigid grasps MIC's end-effector impedances are the rigid image of the object's, so MIC and OIC give the same
numbers above. The paper's argument is about **flexibility between the arms and the object** (Example 1's springs,
Example 2's remote-centre compliance): OIC commands the object's acceleration and has no feedback of the
end-effectors' motion, so a spring between hand and box rings on; MIC's end-effector impedance damps it.
`compliant_wrist_wall_task` holds the box through a compliant wrist in each hand (Example 2's RCC stiffness,
2e4 N/m, lightly damped: 50 N s/m) and pushes it into the same wall. `TaskMetrics.stable` now also requires that
the run does not chatter (`chatter_reasons` names the failed tests: contact lost in the steady window, contact
present less than 99 % of it, force peak-to-peak beyond 10 % of the prediction). FAST mode runs 1.2 s with Euler.
"""),
    code('''
from mic_pin.apps.compliant_demo import steady_oscillation
from mic_pin.scenarios import compliant_wrist_wall_task

task_c = compliant_wrist_wall_task(duration=1.2 if FAST else 2.0)
runs_c = {kind: run_task(task_c, kind, integrator=INTEGRATOR) for kind in CONTROLLER_KINDS}
for kind, r in runs_c.items():
    mm, osc = r.metrics, steady_oscillation(r)
    print(f"{NAMES[kind]:18} stable {mm.stable!s:5} chatter {','.join(mm.chatter_reasons) or '-':45} "
          f"steady force {mm.contact_force_steady:6.2f} N, p-p {osc['contact_force_ptp']:6.2f} N, "
          f"object error p-p {1e3 * osc['object_error_ptp']:.3f} mm")
fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
for kind, r in runs_c.items():
    axes[0].plot(r.series.t, r.series.contact_normal, color=COLORS[kind], label=NAMES[kind], lw=1.0)
    axes[1].plot(r.series.t, 1e3 * np.linalg.norm(r.series.object_error, axis=1), color=COLORS[kind], lw=1.0)
axes[0].set_ylim(0, 150)
axes[0].set_ylabel("normal contact force [N]")
axes[1].set_ylabel("object position error [mm]")
axes[1].set_xlabel("t [s]")
for ax in axes:
    ax.grid(alpha=0.3)
axes[0].legend()
fig.suptitle("Compliant wrists (2e4 N/m, 50 N s/m): OIC keeps bouncing, MIC settles")
fig.tight_layout()
show(fig)'''),
    md(r"""
## Stiff walls

Real walls are 1e6-1e8 N/m. The raw contact-force estimate (A.3) carries the contact's fast modes back into the
command a control period late, and the loop chatters; the library's default estimator low-passes it (50 ms,
`mic_pin.core.estimation.DEFAULT_FILTER_TIME_CONSTANT`). `mic-pin stiffness` maps stiffness x damping x estimator
for MIC and OIC; here one wall (FAST: 1e6 N/m; full: 1e7 N/m), raw against default.
"""),
    code('''
from mic_pin.studies.stability_map import DEFAULT_ESTIMATORS, run_map_point

k_wall = 1e6 if FAST else 1e7
for est in (DEFAULT_ESTIMATORS[0], DEFAULT_ESTIMATORS[-1]):
    pt = run_map_point("mic", k_wall, 200.0, est)
    print(f"MIC, {est.label:26} wall {k_wall:.0e} N/m: stable {pt.stable!s:5} steady {pt.contact_force_steady:6.2f} N "
          f"(predicted {pt.contact_force_predicted:.2f}), p-p {pt.contact_force_spread:7.2f} N, "
          f"losses {pt.contact_losses} ({pt.contact_losses_steady} in the steady window)")'''),
    md(r"""
**Summary.** On two (or three) Pandas the MIC tracks the object and every end-effector with one impedance, hits the
wall and settles at the force that impedance predicts; the OIC does the same on the object alone, and per-arm
impedance, with no object model, doubles the stiffness it presents to the wall. Through compliant wrists the OIC
keeps bouncing where the MIC settles, as in the paper's Example 1. `mic-pin demo --out DIR` (`make demo`) writes
these comparisons as figures, `metrics.json` and `replay.html`; `mic-pin stiffness` the stability map.
"""),
]

NOTEBOOKS = {
    "01_linear_benchmark.ipynb": NB1,
    "02_example2_rcc.ipynb": NB2,
    "03_two_pandas_wall.ipynb": NB3,
}


def build(name: str, cells: list[nbformat.NotebookNode]) -> nbformat.NotebookNode:
    nb = new_notebook(cells=cells)
    nb.metadata["kernelspec"] = {"display_name": "Python 3", "language": "python", "name": "python3"}
    nb.metadata["language_info"] = {"name": "python"}
    for k, cell in enumerate(nb.cells):  # stable ids: regenerating gives the same file
        cell["id"] = f"{name[:2]}-{k:02d}"
    nbformat.validate(nb)
    return nb


def main() -> int:
    for name, cells in NOTEBOOKS.items():
        nbformat.write(build(name, cells), HERE / name)
        print("wrote", HERE / name)
    return 0


if __name__ == "__main__":
    sys.exit(main())
