"""The MuJoCo plant (mic_pin.mujoco) against mic-pin's own on the two-Panda box task.

Raw dynamics (mass matrix, bias forces, unconstrained accelerations, EE Jacobians and frames) agree to round-off;
the wrist wrenches obey the object's Newton-Euler equation; closed-loop MIC runs agree within 1e-6 m on the object
position in free motion (both plants at 0.1 ms, RK4; 1 s by default, 2 s with ``MIC_PIN_MUJOCO_LONG=1``) and within
1 % on the steady wall force.
"""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.control import ControlOutput, Measurement
from mic_pin.core.grasp import Grasp, GraspKind
from mic_pin.core.trajectory import PointToPoint
from mic_pin.exceptions import (
    ConstraintViolationError,
    ControllerFailureError,
    DivergenceError,
    InvalidInputError,
    NotPositiveError,
    ShapeError,
)
from mic_pin.mujoco import MujocoSimulator, WeldSettings, build_mujoco_model
from mic_pin.scenarios import (
    CooperativeTask,
    TaskRun,
    example2_scene,
    run_task,
    two_panda_box_scene,
    two_panda_wall_task,
)
from mic_pin.scenarios.scenes import SceneSetup
from mic_pin.sim import JointLaw, Scene, SimResult, Simulator, State
from mic_pin.sim.state import state_vectors
from mic_pin.viz import replay_from_result
from tests.sim_helpers import JointPD


@pytest.fixture(scope="module")
def setup() -> SceneSetup:
    return two_panda_box_scene()


def _random_state(setup: SceneSetup, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A random (q, v) of the combined model: arms moved off the grasp, the object turned and moving."""
    mm = build_mujoco_model(setup.scene)
    q, v = state_vectors(mm.plant, 0.0, setup.state)
    q[:14] += rng.normal(scale=0.3, size=14)
    quat = pin.Quaternion(rng.normal(size=4)).normalized()
    q[17:21] = quat.coeffs()
    v[:] = rng.normal(size=v.size)
    return q, v


def test_raw_dynamics_agree_to_round_off(setup: SceneSetup, rng: np.random.Generator) -> None:
    mm = build_mujoco_model(setup.scene)
    m, d = mm.model, mm.data
    pm, pd = mm.plant.model, mm.plant.data
    for _ in range(3):
        q, v = _random_state(setup, rng)
        mm.set_state(q, v)
        d.eq_active[:] = 0  # unconstrained: the tree's own dynamics
        mujoco.mj_forward(m, d)
        M = pin.crba(pm, pd, q)
        M = np.triu(M) + np.triu(M, 1).T
        M_mj = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M_mj)
        # arms: the same coordinates; object: m I and the body inertia in both parametrisations
        np.testing.assert_allclose(M_mj, M, rtol=0, atol=1e-13 * np.abs(M).max())
        nle = pin.nonLinearEffects(pm, pd, q, v)
        np.testing.assert_allclose(d.qfrc_bias[:14], nle[:14], rtol=0, atol=1e-13 * np.abs(nle).max())
        a = pin.aba(pm, pd, q, v, np.zeros(pm.nv))
        R = d.xmat[mm.object_body].reshape(3, 3)
        # MuJoCo's free joint accelerates the CoM in world axes: p'' = R (v'_local + ω × v_local)
        np.testing.assert_allclose(d.qacc[:14], a[:14], rtol=0, atol=1e-12 * np.abs(a).max())
        np.testing.assert_allclose(d.qacc[14:17], R @ (a[14:17] + np.cross(v[17:20], v[14:17])), atol=1e-12)
        np.testing.assert_allclose(d.qacc[17:20], a[17:20], atol=1e-12)
        pin.computeJointJacobians(pm, pd, q)
        pin.updateFramePlacements(pm, pd)
        for i, arm in enumerate(mm.plant.arms):
            J = pin.getFrameJacobian(pm, pd, arm.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)
            jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
            mujoco.mj_jacSite(m, d, jp, jr, mm.ee_sites[i])
            np.testing.assert_allclose(jp[:, :14], J[:3, :14], atol=1e-14)
            np.testing.assert_allclose(jr[:, :14], J[3:, :14], atol=1e-14)
            oMe = pd.oMf[arm.ee_frame_id]
            np.testing.assert_allclose(d.site_xpos[mm.ee_sites[i]], oMe.translation, atol=1e-14)
            np.testing.assert_allclose(d.site_xmat[mm.ee_sites[i]].reshape(3, 3), oMe.rotation, atol=1e-14)


def test_state_conversion_quaternion_order_and_free_joint_velocity(setup: SceneSetup, rng: np.random.Generator) -> None:
    mm = build_mujoco_model(setup.scene)
    q, v = _random_state(setup, rng)
    qpos, qvel = mm.to_mujoco(q, v)
    x, y, z, w = q[17:21]
    np.testing.assert_array_equal(qpos[17:21], [w, x, y, z])  # MuJoCo (w, x, y, z), Pinocchio (x, y, z, w)
    mm.set_state(q, v)
    mujoco.mj_kinematics(mm.model, mm.data)
    oMo = pin.XYZQUATToSE3(q[14:21])
    np.testing.assert_allclose(mm.data.xmat[mm.object_body].reshape(3, 3), oMo.rotation, atol=1e-15)
    np.testing.assert_allclose(qvel[14:17], oMo.rotation @ v[14:17], atol=1e-15)  # CoM velocity, world axes
    np.testing.assert_array_equal(qvel[17:20], v[17:20])  # angular velocity in object axes in both
    q2, v2 = mm.from_mujoco(qpos, qvel)
    np.testing.assert_allclose(q2, q, atol=1e-15)
    np.testing.assert_allclose(v2, v, atol=1e-15)


def test_wrist_wrenches_obey_the_objects_newton_euler(setup: SceneSetup, rng: np.random.Generator) -> None:
    sim = MujocoSimulator(setup.scene, dt=1e-4)
    sim.reset(setup.state)
    sim.step(rng.normal(scale=2.0, size=14), n=20)  # moving, off the static solution
    mm = sim.mj
    mujoco.mj_forward(mm.model, mm.data)
    reading = sim.wrist_reading()
    d = mm.data
    R = d.xmat[mm.object_body].reshape(3, 3)
    p_G = d.xpos[mm.object_body]
    f_sum, n_sum = np.zeros(3), np.zeros(3)
    for i, W in reading.wrenches.items():
        p_E = d.site_xpos[mm.ee_sites[i]]
        f_sum += W[:3]
        n_sum += W[3:] + np.cross(p_E - p_G, W[:3])  # moved from the EE origin to the CoM
    payload = setup.scene.payload
    I_w = R @ payload.inertia @ R.T
    w = R @ d.qvel[17:20]
    dw = R @ d.qacc[17:20]
    np.testing.assert_allclose(f_sum + payload.mass * setup.scene.gravity, payload.mass * d.qacc[14:17], atol=1e-9)
    np.testing.assert_allclose(n_sum, I_w @ dw + np.cross(w, I_w @ w), atol=1e-9)


def _free_task(setup: SceneSetup, duration: float) -> CooperativeTask:
    """MIC moves the box 5 cm forward, 3 cm sideways, 4 cm up and turns it 0.1 rad in 1 s: the wall stays 5 cm away."""
    x0 = setup.state.object_pose
    goal = pin.SE3(pin.utils.rotate("z", 0.1) @ x0.rotation, x0.translation + np.array([0.05, 0.03, 0.04]))
    traj = PointToPoint(x0, goal, 1.0)
    return CooperativeTask(
        name="free", scene=setup.scene, initial_state=setup.state, trajectory=traj, duration=duration
    )


#: Free-motion run length [s]: the 1 s move by default, ``MIC_PIN_MUJOCO_LONG=1`` for the full 2 s (move + hold).
FREE_DURATION = 2.0 if os.environ.get("MIC_PIN_MUJOCO_LONG", "") not in ("", "0") else 1.0


@pytest.fixture(scope="module")
def free_runs(setup: SceneSetup) -> dict[str, TaskRun]:
    task = _free_task(setup, FREE_DURATION)
    return {p: run_task(task, "mic", dt=1e-4, control_period=1e-3, plant=p) for p in ("pinocchio", "mujoco")}


@pytest.mark.slow
def test_free_motion_agrees_within_a_micrometre(free_runs: dict[str, TaskRun]) -> None:
    a, b = free_runs["pinocchio"].result, free_runs["mujoco"].result
    assert np.abs(a["contact_force"]).max() == 0.0  # free motion: no wall contact
    np.testing.assert_array_equal(a["t"], b["t"])
    err = np.abs(a["object_position"] - b["object_position"]).max()
    assert err < 1e-6
    travel = np.abs(a["object_position"][-1] - a["object_position"][0]).max()
    assert travel > 0.04  # the box did move
    np.testing.assert_allclose(b["object_quaternion"], a["object_quaternion"], atol=1e-6)
    for i in range(2):  # the weld's soft constraint: forces within 1e-4 of the weight-scale wrenches
        np.testing.assert_allclose(b[f"wrist_wrench{i}"], a[f"wrist_wrench{i}"], atol=5e-3)


@pytest.mark.slow
def test_mujoco_run_has_the_series_and_metrics_of_mic_pins(free_runs: dict[str, TaskRun], tmp_path: Path) -> None:
    a, b = free_runs["pinocchio"], free_runs["mujoco"]
    assert set(b.result.keys()) == set(a.result.keys())
    for k in a.result.keys():
        assert b.result[k].shape == a.result[k].shape, k
    assert b.metrics.completed and b.metrics.stable == a.metrics.stable
    assert b.result.metadata["simulation"]["plant"] == "mujoco"
    wa, wb = a.result.metadata["simulation"]["warm_start"], b.result.metadata["simulation"]["warm_start"]
    assert set(wb) == set(wa) == {"iterations", "last_change", "converged", "settled"}  # one warm start, one record
    assert wb["iterations"] == wa["iterations"] and wb["settled"] and wb["converged"] == wa["converged"]
    assert b.metrics.warm_start_converged is True
    path = b.result.save(tmp_path / "run.npz")
    back = SimResult.load(path)
    np.testing.assert_array_equal(back["object_position"], b.result["object_position"])
    scene = b.task.scene
    page = replay_from_result(b.result, scene.robots, scene.payload, tmp_path / "replay.html", visual=False, fps=10)
    assert page.stat().st_size > 0


@pytest.mark.slow
def test_wall_push_agrees_steady_force_and_impact() -> None:
    """The shipped wall task at 1 ms: steady force within 1 % with either interaction mode; with the walls evaluated
    at every RK4 stage (the default, as mic-pin's plant) the whole run, impact included, within 2e-6 m."""
    task = two_panda_wall_task()
    ref = run_task(task, "mic", dt=1e-3)
    runs = {
        mode: run_task(task, "mic", dt=1e-3, plant="mujoco", simulator_options={"interaction": mode})
        for mode in ("stage", "step")
    }
    fa = ref.metrics.contact_force_steady
    assert fa > 20.0  # pushing: k_p d = 32 N in series with the wall
    for run in runs.values():
        assert abs(run.metrics.contact_force_steady - fa) < 0.01 * fa
    a, b = ref.result, runs["stage"].result
    assert np.abs(a["object_position"] - b["object_position"]).max() < 2e-6
    peak = np.abs(a["contact_force"][:, 0]).max()
    assert peak > 100.0  # the impact
    assert abs(np.abs(b["contact_force"][:, 0]).max() - peak) < 1e-3 * peak


def test_staged_walls_follow_each_simulators_own_data() -> None:
    """The one process-wide passive callback serves every simulator: interleaved steps equal a lone run's."""
    setup = two_panda_box_scene(wall_gap=-0.002)  # the box starts 2 mm inside the wall: the penalty pushes it back
    lone = MujocoSimulator(setup.scene, dt=1e-3)
    lone.reset(setup.state)
    lone.step(n=10)
    a, b = MujocoSimulator(setup.scene, dt=1e-3), MujocoSimulator(setup.scene, dt=1e-3, interaction="step")
    a.reset(setup.state)
    b.reset(setup.state)
    for _ in range(10):
        a.step()
        b.step()
    np.testing.assert_array_equal(a.mj.data.qpos, lone.mj.data.qpos)
    moved = lone.state().object_pose.translation[0] - setup.state.object_pose.translation[0]
    assert moved < -1e-5  # pushed out along the wall normal (-x)


def test_staged_callback_is_removed_after_stepping(setup: SceneSetup) -> None:
    """MuJoCo calls an installed passive callback on a compiling model's data too: it must not outlive a step."""
    calls = []

    def mine(m: mujoco.MjModel, d: mujoco.MjData) -> None:
        calls.append(1)

    sim = MujocoSimulator(setup.scene, dt=1e-3)
    sim.reset(setup.state)
    other = MujocoSimulator(setup.scene, dt=1e-3, interaction="step")
    other.reset(setup.state)
    mujoco.set_mjcb_passive(mine)
    try:
        with pytest.raises(ValueError):  # a foreign Python callback breaks MuJoCo's compiler (this is why)
            build_mujoco_model(setup.scene)
        sim.step(n=2)
        assert mujoco.get_mjcb_passive() is mine  # the previous callback restored
        n_before = len(calls)
        other.step(n=1)  # not a staged simulator's data: passed on to the previous callback
        assert len(calls) > n_before
    finally:
        mujoco.set_mjcb_passive(None)
    build_mujoco_model(setup.scene)  # compiles with no callback installed


def test_unknown_interaction_mode_is_refused(setup: SceneSetup) -> None:
    with pytest.raises(InvalidInputError, match="unknown interaction 'implicit'"):
        MujocoSimulator(setup.scene, interaction="implicit")


def test_warm_start_removes_the_phantom_contact(setup: SceneSetup) -> None:
    """Without a warm start the first tick sees the limp arms' wrenches, with it MIC's own (as mic-pin's plant)."""
    task = _free_task(setup, 0.002)
    first = {}
    for warm in (False, True):
        for plant in ("pinocchio", "mujoco"):
            run = run_task(task, "mic", dt=1e-3, plant=plant, warm_start=warm)
            first[plant, warm] = run.result["wrist_wrench0"][0]
    np.testing.assert_allclose(first["mujoco", True], first["pinocchio", True], atol=2e-3)
    # limp arms pull hard on the welds at t = 0, before MuJoCo's soft constraint has built its residual: 1 %
    limp = np.linalg.norm(first["pinocchio", False])
    assert np.linalg.norm(first["mujoco", False] - first["pinocchio", False]) < 0.01 * limp
    # with MIC holding the box, each hand carries half its weight (mass 1 kg): f_z = 4.905 N
    assert first["pinocchio", True][2] == pytest.approx(0.5 * 9.81, abs=1e-3)
    assert first["mujoco", True][2] == pytest.approx(0.5 * 9.81, abs=1e-3)
    assert abs(first["mujoco", False][2] - 0.5 * 9.81) > 0.5


def test_zero_torque_run_and_state(setup: SceneSetup) -> None:
    sim = MujocoSimulator(setup.scene, dt=1e-3)
    res = sim.run(None, 0.01, setup.state)
    assert res["object_position"].shape == (11, 3)
    assert res["object_position"][-1, 2] < res["object_position"][0, 2]  # limp arms: the box sinks
    st = sim.state()
    assert isinstance(st, State)
    np.testing.assert_allclose(st.object_pose.translation, res["object_position"][-1], atol=1e-12)


@pytest.mark.parametrize("kind", ["pivot", "compliant"])
def test_pivot_and_compliant_grasps_agree(setup: SceneSetup, kind: GraspKind) -> None:
    """Arm 1's grasp a pivot (MuJoCo connect) or a spring (mic-pin's law as a generalised force): 0.2 s under a
    joint PD, both plants at 0.1 ms, RK4."""
    base = setup.scene
    g1 = base.grasps[1]
    spring = {"stiffness": np.full(6, 2e3), "damping": np.full(6, 50.0)} if kind == "compliant" else {}
    grasps = [base.grasps[0], Grasp(arm=1, placement=g1.placement, kind=kind, **spring)]
    scene = Scene(arms=base.robots, payload=base.payload, grasps=grasps, walls=base.walls, gravity=base.gravity)
    pd = JointPD(setup.state.q, kp=300.0, kd=30.0)
    # the grasps alone: without the joint law (its stiff limit spring, met by the PD's swing, excites the soft
    # welds' ringing beyond 1 %); the free-motion and wall tests run both plants with it
    law = JointLaw(limits=False, friction=False)
    runs = [
        plant(scene, dt=1e-4, control_period=1e-3, integrator="rk4", joint_law=law).run(pd, 0.2, setup.state)
        for plant in (Simulator, MujocoSimulator)
    ]
    a, b = (r["object_position"] for r in runs)
    assert np.abs(a[-1] - a[0]).max() > 1e-3  # the box moved
    assert np.abs(a - b).max() < 1e-6
    for i in range(2):
        scale = np.abs(runs[0][f"wrist_wrench{i}"]).max()
        # the soft constraint rings at its own frequency (time constant 2 dt): within 1 % of the largest wrench
        np.testing.assert_allclose(runs[1][f"wrist_wrench{i}"], runs[0][f"wrist_wrench{i}"], atol=1e-2 * scale)


class _Raises:
    def reset(self) -> None:
        pass

    def compute(self, m: Measurement) -> ControlOutput:
        raise RuntimeError("boom")


def test_a_failing_controller_ends_the_run_with_its_partial_record(setup: SceneSetup) -> None:
    with pytest.raises(ControllerFailureError) as info:
        MujocoSimulator(setup.scene).run(_Raises(), 0.01, setup.state)
    assert isinstance(info.value.__cause__, RuntimeError)
    assert info.value.result is not None and info.value.last_state is not None


def test_a_broken_grasp_stops_the_run(setup: SceneSetup) -> None:
    sim = MujocoSimulator(setup.scene, dt=1e-3, constraint_tolerance=1e-9)
    with pytest.raises(ConstraintViolationError) as info:
        sim.run(None, 0.05, setup.state)  # limp arms: the soft welds stretch beyond 1 nm
    assert info.value.time > 0.0
    assert info.value.result["t"].shape[0] >= 1


def test_a_runaway_state_stops_the_run(setup: SceneSetup) -> None:
    sim = MujocoSimulator(setup.scene, dt=1e-3, max_speed=1e-3)
    with pytest.raises(DivergenceError, match="max_speed"):
        sim.run(None, 0.05, setup.state)  # the limp arms exceed 1 mm/s within a few ticks


def test_energy_series_matches_mic_pins_and_is_conserved(setup: SceneSetup) -> None:
    a = Simulator(setup.scene, dt=1e-3, integrator="rk4", record_energy=True).run(None, 0.002, setup.state)
    b = MujocoSimulator(setup.scene, dt=1e-3, record_energy=True).run(None, 0.002, setup.state)
    assert a["energy"][0] == pytest.approx(b["energy"][0], abs=1e-12)  # kinetic zero, gravity of the same bodies
    # limp arms fall (potential energy into kinetic); no damping: both plants conserve the total (RK4, 1 ms)
    assert np.abs(np.diff(b["object_position"][:, 2])).max() > 0
    assert abs(a["energy"][-1] - a["energy"][0]) < 1e-5
    assert abs(b["energy"][-1] - b["energy"][0]) < 1e-5


def test_a_wrong_size_actuator_state_is_refused(setup: SceneSetup) -> None:
    state = setup.state.copy()
    state.actuator = np.zeros((2, 13))
    with pytest.raises(ShapeError, match=r"State\.actuator"):
        MujocoSimulator(setup.scene).reset(state)


def test_unknown_plant_is_refused(setup: SceneSetup) -> None:
    with pytest.raises(InvalidInputError, match="unknown plant 'bullet'"):
        run_task(_free_task(setup, 0.01), "mic", plant="bullet")


def test_planar_scene_is_refused() -> None:
    with pytest.raises(InvalidInputError, match="3-D scenes only"):
        MujocoSimulator(example2_scene().scene)


def test_rk2_has_no_mujoco_counterpart(setup: SceneSetup) -> None:
    with pytest.raises(InvalidInputError, match="unknown MuJoCo integrator 'rk2'"):
        MujocoSimulator(setup.scene, integrator="rk2")


def test_weld_impedance_outside_mujocos_range_is_refused() -> None:
    with pytest.raises(InvalidInputError, match="impedance"):
        WeldSettings(impedance=1.0)


def test_weld_time_constant_must_be_positive() -> None:
    with pytest.raises(NotPositiveError):
        WeldSettings(timeconst=0.0)


def test_run_needs_an_initial_state(setup: SceneSetup) -> None:
    with pytest.raises(InvalidInputError, match="no initial state"):
        MujocoSimulator(setup.scene).run(None, 0.01)


def test_weld_settings_reach_the_model(setup: SceneSetup) -> None:
    mm = build_mujoco_model(setup.scene, dt=2e-4, weld=WeldSettings(dampratio=0.7))
    np.testing.assert_allclose(mm.model.eq_solref, [[4e-4, 0.7]] * 2)
    np.testing.assert_allclose(mm.model.eq_solimp[:, :2], 0.9999)
