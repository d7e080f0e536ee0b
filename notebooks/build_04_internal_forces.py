"""Write ``notebooks/04_internal_forces.ipynb`` from the cell sources below, without outputs.

Run ``.venv/bin/python notebooks/build_04_internal_forces.py`` after editing a cell here (the shared first cell,
``PREAMBLE``, the cell helpers and the notebook writer ``build`` come from ``build_notebooks.py``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import nbformat

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from build_notebooks import PREAMBLE, build, code, md  # noqa: E402

CELLS = [
    md(r"""
# 4 · Internal forces: holding a box by friction, min-norm vs the friction-cone QP

Two Pandas hold a 2.5 kg box between their hands, pressing on its ±y faces, and push it into a wall. Real hands
would hold it **by friction**: a hand's force $f$ must stay inside its friction cone, and a soft pad's torque about
the normal $n$ is bounded too (soft-finger contact, normal $n$ pointing into the box):

$$ \|f - (n^\top f)\,n\| \le \mu\, n^\top f, \qquad |n^\top \tau| \le \gamma\, n^\top f . $$

MIC (the paper's (20)) asks for end-effector wrenches $F_e = G^\# w + (1 - G^\# G) F_{int}$ that deliver the
object wrench $w$; with $F_{int} = 0$ this is the minimum-norm split. Held from the sides, the minimum-norm split
**squeezes nothing**: each hand carries half the weight as a purely tangential force, so $f_n = 0$ and the
friction margin $\mu f_n - \|f_t\|$ is negative: a real grasp would drop the box.

`FrictionQPSolver` (in `mic_pin.internal_forces`) plugs the internal-force QP into MIC's `internal_force_solver`
hook: it chooses the internal part $(1 - G^\# G) F_{int}$ so that $G F_e = w$ holds exactly, every contact sits
inside an *inscribed* friction pyramid with a margin $\delta$, and the normal forces stay within
$[f_{min}, f_{max}]$, as close as possible to a preferred squeeze.

The plant (`mic_pin.sim`) keeps the grasps **rigid and bilateral** (nothing can slip), so both runs complete; what we
record is the margin each true wrist wrench *would* have inside its friction cone.
"""),
    code(PREAMBLE),
    md(r"""
## The contacts and their cones

Each hand is a `SoftFingerContact` with $\mu = 0.6$ and $\gamma = 0.02$ m. The QP does not use the round cone: it
uses a pyramid of $k = 8$ faces **inscribed** in it, each face pulled in by $\delta$ [N]; any force the QP accepts
has a true-cone margin of at least $\delta$. Below, the cross-section of the cone at $f_n = 50$ N (the
squeeze the QP is asked to prefer), with the weight each hand must carry.
"""),
    code(r"""
from mic_pin.apps.friction_demo import FrictionDemoSettings, friction_contacts, friction_task, run_friction_demo

settings = (FrictionDemoSettings.fast(with_geometry=True) if FAST else FrictionDemoSettings(with_geometry=True))
contacts = friction_contacts(settings)
c = contacts[0]
print(c)
print(f"pyramid: mu cos(pi/k) = {c.mu_effective:.4f} (true mu = {c.mu}), margin delta = {c.margin} N, "
      f"normal force in [{c.f_min}, {c.f_max}] N")

fn = settings.squeeze
theta = np.linspace(0, 2 * np.pi, 400)
k = c.facets
# face j has its outward normal at angle 2 pi j / k (t1 = +x): d_j . f_t <= mu cos(pi/k) f_n - delta, a regular k-gon
# whose vertices (at angles 2 pi (j + 1/2) / k) lie at radius (mu cos(pi/k) f_n - delta) / cos(pi/k)
phi = 2 * np.pi * (np.arange(k + 1) + 0.5) / k
ring = np.column_stack([np.cos(phi), np.sin(phi)])
weight_half = 0.5 * settings.box_mass * 9.81
fig, ax = plt.subplots(figsize=(5.5, 5.5))
ax.plot(c.mu * fn * np.cos(theta), c.mu * fn * np.sin(theta), "k", label=f"true cone at f_n = {fn:g} N")
ax.plot(*(c.mu * fn * ring).T, "b:", label="inscribed pyramid (delta = 0)")
ax.plot(*((c.mu_effective * fn - c.margin) / np.cos(np.pi / k) * ring).T, "b",
        label=f"pyramid with delta = {c.margin:g} N")
ax.plot([0], [0], "r+", ms=14, mew=2, label="min-norm's cone: f_n = 0, a point")
ax.plot([0], [weight_half], "ro", label="min-norm hand force (outside its cone)")
ax.plot([0], [weight_half], "b^", ms=11, mfc="none", label=f"QP hand force (f_n = {fn:g} N: inside)")
ax.set_aspect("equal")
ax.set_xlabel("tangential force along +x (push direction) [N]")
ax.set_ylabel("tangential force along +z (up) [N]")
ax.legend(fontsize=8, loc="lower right")
ax.set_title("tangential plane of one hand")
show(fig)
"""),
    md(r"""
Both splits give the hand the same tangential force (it carries half the weight: 12.3 N upwards on the box); they
differ in the normal force. The min-norm split has $f_n = 0$: its cone has shrunk to a point and the force lies
outside it. The QP adds a
squeeze, which is internal ($G$ maps it to zero), so the object wrench is unchanged.

## One tick: min-norm vs QP on the static hold

The required object wrench while holding still is the weight compensation $w = (0, 0, m g, 0, 0, 0)$. The same
request goes to MIC's default solver and to the QP.
"""),
    code(r"""
from controllers.base import InternalForceRequest, MinimumNormSolver
from mic_pin.internal_forces import FrictionQPSolver, friction_margins

task = friction_task(settings)
ctl = task.make_controller("mic")
pose = task.initial_state.object_pose
ctl.object_model.update(pose, np.zeros(6))
for arm, q, v in zip(ctl.arms, task.initial_state.q, task.initial_state.v):
    arm.update(np.asarray(q), np.asarray(v))
gm = ctl.grasp_map.update(pose)
w = np.array([0.0, 0.0, settings.box_mass * 9.81, 0.0, 0.0, 0.0])
request = InternalForceRequest(wrench=w, grasp=gm, f_int=None, arms=ctl.arms, object_model=ctl.object_model,
                               measurement=None)
qp = FrictionQPSolver(contacts, squeeze=settings.squeeze)
for name, solver in (("min-norm (20)", MinimumNormSolver()), ("friction QP", qp)):
    f_e = solver.solve(request)
    world = gm.from_components(f_e)  # (2, 6) world-aligned hand wrenches at the grasp points
    m = friction_margins(list(world), contacts, rotation=pose.rotation)
    print(f"{name:14}  |G F_e - w| = {np.linalg.norm(gm.G @ f_e - w):.1e}   hand forces [N]: "
          f"{np.round(world[0, :3], 2)}, {np.round(world[1, :3], 2)}")
    print(f"{'':14}  normal forces {np.round(m.normal_force, 2)} N, friction margins {np.round(m.tangential, 2)} N")
print("QP:", qp.last.reason, f"({qp.last.solver}, {1e6 * qp.stats.solve_times[-1]:.0f} us, first call sets OSQP up)")
"""),
    md(r"""
## The task, twice

The box starts 10 cm from a wall ($k_w = 2\cdot10^4$ N/m and 50 N s/m per corner); a 1.5 s minimum-jerk reference
ends 8 cm beyond it, so the box hits the wall (≈ 0.2 m/s) and then pushes on it. MIC runs once with the QP
(squeeze 50 N, $f_{min} = 20$ N, $f_{max} = 200$ N, $\delta = 5$ N) and once with the minimum-norm split. At every
tick the **true** wrist wrenches are written in each contact's frame and their margins recorded
(`mic_pin.apps.friction_demo.margin_series`). `FAST` mode runs 1.2 s (through the impact) with Euler steps.
"""),
    code(r"""
res = run_friction_demo(settings, out=OUT / "friction")
for v, label in (("qp", "MIC + friction QP"), ("min_norm", "MIC min-norm")):
    m = res.metrics[v]
    negative = np.round(100 * np.array(m["negative_margin_fraction"]), 1)
    print(f"{label:18} min friction margin per hand {np.round(m['min_margin'], 2)} N at t = "
          f"{m['min_margin_time']:.3f} s, ticks with a negative margin {negative} %")
    print(f"{'':18} min torsional margin {np.round(m['min_torsional_margin'], 3)} N m, normal force "
          f"{np.round(m['normal_force_min'], 1)} .. {np.round(m['normal_force_max'], 1)} N, "
          f"wall force peak {m['contact_force_peak']:.0f} N")
q = res.metrics["qp"]
print(f"QP: {q['qp_calls']} ticks, found {q['qp_found']}, fallback {q['qp_fallback']}; median "
      f"{q['qp_solve_time_median_us']:.0f} us per tick (adapter + persistent OSQP); planned min margin "
      f"{np.round(q['planned_min_margin'], 2)} N")
print("written:", [str(p) for p in res.files])
"""),
    code(r"""
from mic_pin.apps.friction_demo import friction_figure

show(friction_figure(res))
"""),
    md(r"""
**What the figure shows.** With the QP (blue) both hands keep a positive margin all the time. Before the impact the
margin is $\mu \cdot 50 - mg/2 \approx 17.7$ N; the impact (dotted line) takes it down to about 3 N for a few
milliseconds, then it settles around 10 N while the hands push the box on the wall (the push is tangential to the
hands). The QP keeps the *planned* margin above $\delta = 5$ N at every tick (it raises the squeeze when the push
grows); the true margin dips below $\delta$ at the impact because the plan is one tick behind the impact (the
contact-force estimate lags) and the arms' own inertia loads the hands during the deceleration. That is what
$\delta$ is for. With the minimum-norm split (red) the normal force is zero up to the dynamic transients: the margin
is $-mg/2 = -12.3$ N throughout and drops to about $-43$ N at the impact.

## How much margin $\delta$ the impact needs

The same QP run with three margins (and, for $\delta = 0$, no minimum normal force and a 20 N squeeze): the true
margin's minimum, at the impact, sits a few newtons below the planned one, so $\delta = 0$ lets the hands slip
for a few milliseconds.
"""),
    code(r"""
from dataclasses import replace

rows = []
for delta, f_min, squeeze in ((0.0, 0.0, 20.0), (5.0, 20.0, 50.0), (10.0, 20.0, 50.0)):
    r = run_friction_demo(replace(settings, margin=delta, f_min=f_min, squeeze=squeeze, with_geometry=False),
                          variants=("qp",))
    m = r.metrics["qp"]
    rows.append((delta, min(m["planned_min_margin"]), min(m["min_margin"]), m["min_margin_time"]))
    print(f"delta = {delta:4.1f} N (f_min {f_min:4.1f} N, squeeze {squeeze:4.1f} N): planned min margin "
          f"{rows[-1][1]:6.2f} N, true min margin {rows[-1][2]:6.2f} N at t = {rows[-1][3]:.3f} s")
fig, ax = plt.subplots(figsize=(6, 3.5))
d = np.array(rows)
ax.plot(d[:, 0], d[:, 1], "o-", label="planned (QP) minimum")
ax.plot(d[:, 0], d[:, 2], "s-", label="true minimum (at the impact)")
ax.axhline(0.0, color="k", lw=0.8)
ax.set_xlabel("pyramid margin delta [N]")
ax.set_ylabel("min friction margin [N]")
ax.legend()
ax.grid(alpha=0.3)
show(fig)
"""),
    md(r"""
With the default demo's much harder wall ($10^5$ N/m, 200 N s/m per corner, 0.33 m/s) the impact pushes about
150 N tangentially through each hand within a couple of milliseconds; no squeeze the QP plans from the previous
tick's estimate covers that transient (see `docs/internal_forces.md`).

## Playback

The QP run in Meshcat (offline page). Blue arrows: the force each hand applies on the box (note the squeeze along
the grasp axis); red: the wall's force.
"""),
    code(r"""
from mic_pin.viz import Replay

replay = Replay.from_result(res.runs["qp"].run.result, task.scene.robots, task.scene.payload, arrow_scale=0.004,
                            title="Two Pandas hold a box by friction (MIC + friction QP)")
replay.save(OUT / "friction_qp.html")
print(f"animation: {replay.duration:.3f} s, written to {OUT / 'friction_qp.html'}")
replay.show(height=460)
"""),
    md(r"""
**Summary.** The minimum-norm split of MIC's object wrench never squeezes: a box held from the sides by friction
would slip from the first instant. Plugging the friction-cone QP into MIC's `internal_force_solver` hook keeps the
same object wrench (to rounding) and adds just the squeeze the cones need: every friction margin stays positive
through the whole task, the impact included, at a median cost of well under a millisecond per tick.
"""),
]

NAME = "04_internal_forces.ipynb"

if __name__ == "__main__":
    nbformat.write(build(NAME, CELLS), HERE / NAME)  # the same metadata and stable cell ids as notebooks 01-03
    print("wrote", HERE / NAME)
