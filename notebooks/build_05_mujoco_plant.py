"""Write ``notebooks/05_mujoco_plant.ipynb`` from the cell sources below, without outputs.

Run ``.venv/bin/python notebooks/build_05_mujoco_plant.py`` after editing a cell here (the shared first cell,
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
# 5 · The same task on two plants: mic-pin's (Pinocchio) and MuJoCo

mic-pin's plant integrates Pinocchio's constrained dynamics with hard (Baumgarte-stabilised) grasp constraints.
`mic_pin.mujoco` builds a MuJoCo model of the same `Scene` (the same URDF-derived kinematic tree and inertias, the
box on a free joint, the rigid grasps as site-to-site **weld** constraints made as stiff as MuJoCo allows, the
walls as mic-pin's penalty law applied as generalised forces) and drives any mic-pin controller with the same
timing: zero-order hold over the control period, wrist wrenches measured under the torque held until the tick, the
same warm start. It returns a `SimResult` with the same series, so `evaluate_run`, the figures and the replays take
it unchanged. Install it with `pip install 'mic-pin[mujoco]'`; then `run_task(task, "mic", plant="mujoco")`.
"""),
    code(PREAMBLE),
    md(r"""
## Raw dynamics

At a random state with the grasps switched off, both models give the same mass matrix, bias forces and EE
Jacobians to round-off (MuJoCo's free joint uses the CoM velocity in world axes where Pinocchio's free-flyer uses
object axes: the object's linear block is $mI$ in both, its accelerations are converted).
"""),
    code(r"""
import mujoco
import pinocchio as pin

from mic_pin.mujoco import MujocoSimulator, build_mujoco_model
from mic_pin.scenarios import run_task, two_panda_wall_task
from mic_pin.sim.state import state_vectors

task = two_panda_wall_task()
mm = build_mujoco_model(task.scene)
rng = np.random.default_rng(5)
q, v = state_vectors(mm.plant, 0.0, task.initial_state)
q[:14] += rng.normal(scale=0.3, size=14)
v[:] = rng.normal(size=v.size)
mm.set_state(q, v)
mm.data.eq_active[:] = 0
mujoco.mj_forward(mm.model, mm.data)
M_mj = np.zeros((mm.model.nv, mm.model.nv))
mujoco.mj_fullM(mm.model, mm.data, M_mj)
M = pin.crba(mm.plant.model, mm.plant.data, q)
M = np.triu(M) + np.triu(M, 1).T
nle = pin.nonLinearEffects(mm.plant.model, mm.plant.data, q, v)
print(f"mass matrix: max |M_mujoco - M_pinocchio| = {np.abs(M_mj - M).max():.1e}")
print(f"arm bias forces: max difference = {np.abs(mm.data.qfrc_bias[:14] - nle[:14]).max():.1e} N m")
"""),
    md(r"""
## The wall task on both plants

Two Pandas push a 2.5 kg box 8 cm beyond a wall with MIC (1 ms physics step and control period, RK4 on both).
"""),
    code(r"""
duration = 1.5 if FAST else 2.0
runs = {plant: run_task(task, "mic", dt=1e-3, duration=duration, plant=plant) for plant in ("pinocchio", "mujoco")}
for plant, run in runs.items():
    m = run.metrics
    print(f"{plant:>9}: stable {m.stable}, steady contact force {m.contact_force_steady:7.3f} N, "
          f"wall time {m.wall_time:5.2f} s")
a, b = (runs[p].result for p in ("pinocchio", "mujoco"))
first = int(np.argmax(np.abs(a["contact_force"][:, 0]) > 0))  # the first tick in contact
dp = np.abs(a["object_position"] - b["object_position"]).max(axis=1)
print(f"object position: max difference {dp[:first].max():.1e} m before the contact (t < {a['t'][first]:.3f} s), "
      f"{dp.max():.1e} m over the run")
"""),
    code(r"""
fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7.5, 5.5))
for plant, style in (("pinocchio", "-"), ("mujoco", "--")):
    s = runs[plant].series
    axes[0].plot(s.t, s.contact_normal, style, label=plant)
    axes[1].plot(s.t, 1e3 * runs[plant].result["object_position"][:, 0], style, label=plant)
axes[0].set_ylabel("normal contact force [N]")
axes[1].set_ylabel("box x [mm]")
axes[1].set_xlabel("t [s]")
for ax in axes:
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
fig.suptitle("MIC pushing a box into a wall: mic-pin's plant and MuJoCo")
show(fig)
"""),
    md(r"""
The replays take the MuJoCo run as they take mic-pin's (offline Meshcat page; blue: the hands' forces on the box,
red: the wall's).
"""),
    code(r"""
from mic_pin.viz import Replay

replay = Replay.from_result(b, task.scene.robots, task.scene.payload, arrow_scale=0.004,
                            title="Two Pandas push a box into a wall (MuJoCo plant)")
replay.save(OUT / "mujoco_wall.html")
print(f"animation: {replay.duration:.3f} s, written to {OUT / 'mujoco_wall.html'}")
replay.show(height=460)
"""),
    md(r"""
**What differs.** MuJoCo's grasps are soft constraints (impedance 0.9999, time constant 2 dt, see
`mic_pin.mujoco.WeldSettings`): on a first tick with limp arms (no warm start) the wrist wrenches differ from the
hard constraints' by up to about 1 %, once the constraint residual has built up (a few time constants) they agree to
about 1e-4 of the load. The penalty walls are mic-pin's law held over each physics step in MuJoCo (re-evaluated at
every Runge–Kutta stage in mic-pin's plant): at a 1 ms step the impact differs (the 400 rad/s wall mode is coarsely
sampled) while the steady force is the same. At 0.1 ms the two plants agree within about 1e-7 m on the box's free
motion (`tests/test_mujoco_plant.py`).
"""),
]

NAME = "05_mujoco_plant.ipynb"

if __name__ == "__main__":
    nbformat.write(build(NAME, CELLS), HERE / NAME)  # the same metadata and stable cell ids as notebooks 01-04
    print("wrote", HERE / NAME)
