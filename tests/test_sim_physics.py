"""Physics of the plant (mic_pin.sim): conservation, contacts, springs, free fall, a closed form, Newton–Euler."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.grasp import Grasp
from mic_pin.core.payload import Box, Payload
from mic_pin.core.robots import load_robot
from mic_pin.scenarios.scenes import example2_scene, two_panda_box_scene
from mic_pin.sim import ArmSpec, JointLaw, Scene, Simulator, State, Wall, solve_grasp_configuration
from tests.sim_helpers import JointPD, planar_closed_chain

G = 9.81


def _yaw(quat_xyzw: np.ndarray) -> np.ndarray:
    x, y, z, w = quat_xyzw.T
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


# ---------------------------------------------------------------------------------------------- conservation
@pytest.mark.parametrize(("integrator", "dt", "tol"), [("rk4", 1e-3, 1e-6), ("euler", 2e-4, 1e-4)])
def test_passive_closed_chain_conserves_energy_and_constraints(integrator: str, dt: float, tol: float) -> None:
    scene, state = planar_closed_chain()
    sim = Simulator(scene, dt=dt, control_period=1e-3, integrator=integrator, record_energy=True)  # type: ignore[arg-type]
    res = sim.run(None, 2.0, state)
    E = res["energy"]
    assert E[0] > 0.1  # it really moves
    assert np.abs(E - E[0]).max() / E[0] < tol
    assert res["constraint_residual"].max() < 1e-6
    # the motion is not trivial: the object travelled
    assert np.linalg.norm(res["object_position"][-1] - res["object_position"][0]) > 0.05


def test_passive_closed_chain_3d_rigid_conserves_energy() -> None:
    """Two Pandas welded to a box (CONTACT_6D on a free-flyer), no gravity, moving: energy and grasps hold."""
    setup = two_panda_box_scene(gravity=0.0)
    scene = setup.scene
    scene.walls = []
    state = solve_grasp_configuration(
        scene,
        setup.state.object_pose,
        q_guess=setup.state.q,
        object_twist=np.array([0.05, 0.02, -0.03, 0.1, -0.2, 0.15]),
    )
    # the Pandas' URDF joint damping dissipates energy: off here (its balance is tested in test_sim_limits.py)
    sim = Simulator(scene, dt=1e-3, integrator="rk4", record_energy=True, joint_law=JointLaw(friction=False))
    res = sim.run(None, 0.5, state)
    E = res["energy"]
    assert E[0] > 1e-3
    assert np.abs(E - E[0]).max() / E[0] < 1e-5
    assert res["constraint_residual"].max() < 1e-6


# ---------------------------------------------------------------------------------------------- contacts
def _free_object_scene(
    payload: Payload, walls: list[Wall], gravity: np.ndarray, planar: bool, contact_points: np.ndarray | None = None
) -> Scene:
    return Scene(
        arms=[], payload=payload, grasps=[], walls=walls, gravity=gravity, planar=planar, contact_points=contact_points
    )


def test_object_pushed_against_wall_settles_at_force_balance() -> None:
    """Planar object, a known push m*a along +x into a wall at x = 1.2: penetration = m a / k_w."""
    m, push, kw = 3.0, 2.0, 1e5
    scene = _free_object_scene(
        Payload(m, 0.5 * np.eye(3)),
        [Wall.at_x(1.2, stiffness=kw, damping=500.0)],
        np.array([push, 0.0, 0.0]),
        True,
        np.array([[0.3, 0.0, 0.0]]),
    )
    sim = Simulator(scene, dt=5e-4, integrator="rk4")
    res = sim.run(None, 0.5, State(q=[], v=[], object_pose=pin.SE3(np.eye(3), np.array([0.9, 0.5, 0.0]))))
    pen = res["object_position"][-1, 0] + 0.3 - 1.2
    assert pen == pytest.approx(m * push / kw, rel=1e-6)
    assert res["contact_force"][-1, 0] == pytest.approx(-m * push, rel=1e-6)
    np.testing.assert_allclose(res["contact_force_point0"][-1], [-m * push, 0.0, 0.0], atol=1e-6)
    assert abs(res["object_twist"][-1]).max() < 1e-6


def test_box_rests_on_floor_each_corner_carries_a_quarter() -> None:
    m, kw = 2.0, 1e5
    box = Payload.box(m, [0.2, 0.1, 0.1])
    floor = Wall(point=np.zeros(3), normal=np.array([0, 0, 1.0]), stiffness=kw, damping=300.0)
    scene = _free_object_scene(box, [floor], np.array([0.0, 0.0, -G]), False)
    sim = Simulator(scene, dt=2e-4, control_period=1e-3, integrator="rk4")
    res = sim.run(None, 0.3, State(q=[], v=[], object_pose=pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.05]))))
    assert res["object_position"][-1, 2] == pytest.approx(0.05 - m * G / (4 * kw), abs=1e-9)
    np.testing.assert_allclose(res["contact_force"][-1], [0, 0, m * G, 0, 0, 0], atol=1e-6)
    corners = box.shape.corners() if isinstance(box.shape, Box) else None
    assert corners is not None
    for k, c in enumerate(corners):
        expected = m * G / 4 if c[2] < 0 else 0.0
        assert res[f"contact_force_point{k}"][-1, 2] == pytest.approx(expected, abs=1e-6)


def test_box_sliding_on_floor_decelerates_at_mu_g() -> None:
    m, mu, v0 = 1.0, 0.4, 0.5
    box = Payload.box(m, [0.2, 0.2, 0.1])
    floor = Wall(
        point=np.zeros(3),
        normal=np.array([0, 0, 1.0]),
        stiffness=1e5,
        damping=300.0,
        friction=mu,
        friction_velocity=1e-4,
    )
    scene = _free_object_scene(box, [floor], np.array([0.0, 0.0, -G]), False)
    z0 = 0.05 - m * G / (4 * 1e5)
    sim = Simulator(scene, dt=2e-4, control_period=1e-3, integrator="rk4")
    res = sim.run(
        None,
        0.2,
        State(
            q=[],
            v=[],
            object_pose=pin.SE3(np.eye(3), np.array([0.0, 0.0, z0])),
            object_twist=np.array([v0, 0, 0, 0, 0, 0]),
        ),
    )
    vx = res["object_twist"][:, 0]
    t = res.t
    sl = (t > 0.02) & (t < 0.1)  # sliding phase (stops at v0 / (mu g) = 0.127 s)
    decel = -np.polyfit(t[sl], vx[sl], 1)[0]
    assert decel == pytest.approx(mu * G, rel=2e-3)
    fx = res["contact_force"][sl, 0]
    np.testing.assert_allclose(fx, -mu * m * G, rtol=2e-3)


def test_contact_forces_follow_the_penalty_law_point_by_point() -> None:
    """A tilted, spinning box pressed into two walls (a floor with friction and a damped side wall): each corner's
    force and the total wrench at the CoM match the documented law, evaluated here with NumPy from the pose."""
    rng = np.random.default_rng(7)
    box = Payload.box(1.0, [0.2, 0.3, 0.1])
    floor = Wall(
        point=np.zeros(3),
        normal=np.array([0, 0, 1.0]),
        stiffness=2e4,
        damping=150.0,
        friction=0.6,
        friction_velocity=1e-3,
    )
    side = Wall(point=np.array([0.12, 0.0, 0.0]), normal=np.array([-1.0, 0.2, 0.0]), stiffness=5e4, damping=80.0)
    scene = _free_object_scene(box, [floor, side], np.array([0.0, 0.0, -G]), False)
    pose = pin.SE3(pin.exp3(np.array([0.15, -0.1, 0.3])), np.array([0.02, 0.0, 0.04]))
    twist = rng.normal(size=6)
    sim = Simulator(scene)
    sim.reset(State(q=[], v=[], object_pose=pose, object_twist=twist))
    ev = sim.evaluate()
    r = scene.contact_points @ pose.rotation.T
    P = r + pose.translation
    Vp = twist[:3] + np.cross(twist[3:], r)
    F = np.zeros_like(P)
    for w in (floor, side):
        d = (w.point - P) @ w.normal
        vn = Vp @ w.normal
        fn = np.where(d > 0, np.maximum(w.stiffness * d - w.damping * vn, 0.0), 0.0)
        vt = Vp - np.outer(vn, w.normal)
        speed = np.sqrt((vt**2).sum(axis=1) + w.friction_velocity**2)
        F += np.outer(fn, w.normal) - (w.friction * fn / speed)[:, None] * vt
    assert np.count_nonzero(np.abs(F).sum(axis=1)) >= 3  # several corners in contact, on both walls
    assert np.abs(F[:, 0]).max() > 0 and np.abs(F[:, 2]).max() > 0
    np.testing.assert_allclose(ev.contact_points, F, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(
        ev.contact_force, np.concatenate([F.sum(axis=0), np.cross(r, F).sum(axis=0)]), rtol=1e-12, atol=1e-9
    )


# ---------------------------------------------------------------------------------------------- springs
def _one_planar_arm(grasp: Grasp) -> tuple[Scene, np.ndarray, pin.SE3]:
    """Example 2's arm 1 alone holding a 2 kg object by ``grasp`` (planar, no gravity): the scene, the arm's
    configuration q = (0.5, 0.8) rad and its EE pose there."""
    scene = Scene(
        arms=[ArmSpec("planar_arm_1")],
        payload=Payload(2.0, 0.3 * np.eye(3)),
        grasps=[grasp],
        gravity=np.zeros(3),
        planar=True,
    )
    robot = scene.robots[0]
    q = np.array([0.5, 0.8])
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return scene, q, data.oMf[robot.ee_frame_id].copy()


def test_compliant_grasp_reports_k_times_stretch() -> None:
    """Anisotropic RCC in a rotated grasp frame with a free length: wrench = R_g (K s + D ṡ), exactly."""
    K = np.array([1e3, 3e3, 5e3])
    D = np.array([20.0, 50.0, 10.0])
    l0 = np.array([0.01, -0.02, 0.0])
    gM = pin.SE3(pin.utils.rotate("z", 0.4), np.array([0.2, 0.0, 0.0]))
    grasp = Grasp(0, gM, "compliant", stiffness=K, damping=D, free_length=l0)
    scene, q, oMe = _one_planar_arm(grasp)
    p_e = oMe.translation
    R_o = pin.utils.rotate("z", 0.3)
    R_g = R_o @ gM.rotation
    s = np.array([0.004, -0.003, 0.0])
    p_g = p_e - R_g @ (s + l0)
    p_G = p_g - R_o @ gM.translation
    twist = np.array([0.1, -0.2, 0.0, 0.0, 0.0, 0.3])
    sim = Simulator(scene, dt=1e-4, control_period=1e-4)
    res = sim.run(None, 1e-4, State(q=[q], v=[np.zeros(2)], object_pose=pin.SE3(R_o, p_G), object_twist=twist))
    s_dot = R_g.T @ (np.zeros(3) - twist[:3] - np.cross(twist[3:], p_e - p_G))
    f = R_g @ (K * s + D * s_dot)
    np.testing.assert_allclose(res["wrist_wrench0"][0, :3], f, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(res["wrist_wrench0"][0, 3:], 0.0, atol=1e-12)
    # and the object feels it: m Δv_G / dt = f on the first (semi-implicit Euler) step, no other force
    ev_acc = (res["object_twist"][1, :2] - res["object_twist"][0, :2]) / 1e-4
    assert np.linalg.norm(ev_acc * 2.0 - f[:2]) < 2e-3 * np.linalg.norm(f)


def test_rotational_compliance_torque() -> None:
    """A rotational RCC stiffness: torque = k_r θ about z for a relative rotation θ (planar)."""
    kr = 40.0
    grasp = Grasp(
        0, pin.SE3(np.eye(3), np.array([0.2, 0.0, 0.0])), "compliant", stiffness=np.array([1e3, 1e3, 1e3, kr, kr, kr])
    )
    scene, q, oMe = _one_planar_arm(grasp)
    th = 0.05
    oMg = pin.SE3(oMe.rotation @ pin.utils.rotate("z", -th), oMe.translation)
    oMo = oMg * grasp.placement.inverse()
    sim = Simulator(scene, dt=1e-4)
    res = sim.run(None, 1e-4, State(q=[q], v=[np.zeros(2)], object_pose=oMo))
    np.testing.assert_allclose(res["wrist_wrench0"][0], [0, 0, 0, 0, 0, kr * th], atol=1e-9)


# ---------------------------------------------------------------------------------------------- free fall
@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_free_object_falls_at_g(integrator: str) -> None:
    scene = _free_object_scene(Payload.box(1.5, [0.1, 0.2, 0.3]), [], np.array([0.0, 0.0, -G]), False)
    dt = 1e-3
    sim = Simulator(scene, dt=dt, integrator=integrator)  # type: ignore[arg-type]
    w0 = np.array([0.0, 0.0, 0.0, 0.3, -0.2, 0.5])
    res = sim.run(
        None,
        0.5,
        State(
            q=[],
            v=[],
            object_pose=pin.SE3(pin.rpy.rpyToMatrix(0.1, 0.2, 0.3), np.array([0.0, 0.0, 2.0])),
            object_twist=w0,
        ),
    )
    t = res.t
    z_exact = 2.0 - 0.5 * G * t**2
    tol = 1e-9 if integrator == "rk4" else 0.5 * G * dt * t.max() * 1.01
    np.testing.assert_allclose(res["object_position"][:, 2], z_exact, atol=tol)
    # semi-implicit Euler integrates the spinning body's local velocity: O(dt) error in the world velocity
    np.testing.assert_allclose(res["object_twist"][:, 2], -G * t, atol=1e-9 if integrator == "rk4" else 2e-4)
    np.testing.assert_allclose(res["object_position"][:, :2], 0.0, atol=1e-9 if integrator == "rk4" else 5e-4)


def test_planar_object_falls_in_plane() -> None:
    g = np.array([0.0, -G, 0.0])
    scene = _free_object_scene(Payload(1.0, np.eye(3)), [], g, True)
    sim = Simulator(scene, dt=1e-3, integrator="rk4")
    res = sim.run(
        None,
        0.3,
        State(q=[], v=[], object_pose=pin.SE3(np.eye(3), np.zeros(3)), object_twist=np.array([0.5, 0, 0, 0, 0, 2.0])),
    )
    t = res.t
    np.testing.assert_allclose(res["object_position"][:, 1], -0.5 * G * t**2, atol=1e-9)
    np.testing.assert_allclose(res["object_position"][:, 0], 0.5 * t, atol=1e-9)
    np.testing.assert_allclose(_yaw(res["object_quaternion"]), 2.0 * t, atol=1e-9)


# ---------------------------------------------------------------------------------------------- closed form
_PIVOT_URDF = """<?xml version="1.0"?>
<robot name="pivot_post">
  <link name="base"/>
  <link name="post"><inertial><origin xyz="0 0 0"/><mass value="1.0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="ee"/>
  <joint name="j" type="revolute"><parent link="base"/><child link="post"/><origin xyz="0 0 0"/>
    <axis xyz="{axis}"/><limit effort="10" velocity="10" lower="-6.3" upper="6.3"/></joint>
  <joint name="ee_joint" type="fixed"><parent link="post"/><child link="ee"/><origin xyz="0 0 0"/></joint>
</robot>
"""


@pytest.mark.parametrize("planar", [True, False])
def test_compound_pendulum_period(tmp_path: Path, planar: bool) -> None:
    """The object hangs from a pivot fixed in space (a 1R 'post' whose EE lies on its axis): the large-amplitude
    compound pendulum period 4 sqrt(I_p / (m g l)) K(sin(θ0/2)) (complete elliptic integral)."""
    from scipy.special import ellipk

    urdf = tmp_path / "post.urdf"
    urdf.write_text(_PIVOT_URDF.format(axis="0 0 1" if planar else "0 1 0"))
    m, I, l, th0 = 3.0, 0.5, 0.3, 0.6
    robot = load_robot(urdf, ee_frame="ee", prefix="arm0_", with_geometry=False)
    if planar:  # swings in the xy plane, gravity -y, pivot at object point (0, l)
        up, rot_axis, gvec = np.array([0.0, l, 0.0]), "z", np.array([0.0, -G, 0.0])
    else:  # swings in the xz plane about y, gravity -z, pivot at object point (0, 0, l)
        up, rot_axis, gvec = np.array([0.0, 0.0, l]), "y", np.array([0.0, 0.0, -G])
    grasp = Grasp(0, pin.SE3(np.eye(3), up), "pivot")
    scene = Scene(arms=[robot], payload=Payload(m, I * np.eye(3)), grasps=[grasp], gravity=gvec, planar=planar)
    R0 = pin.utils.rotate(rot_axis, th0)
    state = State(q=[np.zeros(1)], v=[np.zeros(1)], object_pose=pin.SE3(R0, -R0 @ up))
    sim = Simulator(scene, dt=1e-3, integrator="rk4")
    res = sim.run(None, 2.0, state)
    quat = res["object_quaternion"]
    R = [pin.Quaternion(np.asarray(c)).toRotationMatrix() for c in quat]
    ax = 2 if planar else 1
    theta = np.array([pin.log3(r)[ax] for r in R])
    t = res.t
    crossings = [
        t[k] - theta[k] * (t[k + 1] - t[k]) / (theta[k + 1] - theta[k])
        for k in range(len(t) - 1)
        if theta[k] * theta[k + 1] < 0
    ]
    period = 2 * (crossings[1] - crossings[0])
    Ip = I + m * l * l
    expected = 4 * np.sqrt(Ip / (m * G * l)) * ellipk(np.sin(th0 / 2) ** 2)
    assert period == pytest.approx(expected, rel=1e-5)
    assert res["constraint_residual"].max() < 1e-8
    # the post does not turn (the pivot passes no torque about its axis)
    assert np.abs(res["q0"]).max() < 1e-8


# ---------------------------------------------------------------------------------------------- Newton–Euler
def _ee_positions(scene: Scene, q: list[np.ndarray]) -> list[np.ndarray]:
    out = []
    for r, qi in zip(scene.robots, q):
        d = r.model.createData()
        pin.framesForwardKinematics(r.model, d, qi)
        out.append(d.oMf[r.ee_frame_id].translation.copy())
    return out


def _newton_euler_residual(sim: Simulator) -> tuple[float, float, float]:
    ev = sim.evaluate()
    st = sim.state()
    m = sim.scene.payload.mass
    R = st.object_pose.rotation
    p_G = st.object_pose.translation
    Iw = R @ sim.scene.payload.inertia @ R.T
    w = st.object_twist[3:]
    p_e = _ee_positions(sim.scene, st.q)
    F = m * sim.scene.gravity + ev.contact_force[:3] + sum(W[:3] for W in ev.wrist_wrenches)
    N = ev.contact_force[3:] + sum(W[3:] + np.cross(pe - p_G, W[:3]) for W, pe in zip(ev.wrist_wrenches, p_e))
    lin = np.linalg.norm(m * ev.object_acceleration[:3] - F)
    ang = np.linalg.norm(Iw @ ev.object_acceleration[3:] + np.cross(w, Iw @ w) - N)
    scale = max([1.0] + [float(np.linalg.norm(W)) for W in ev.wrist_wrenches])
    return float(lin), float(ang), float(scale)


def test_wrist_wrenches_balance_object_newton_euler_planar() -> None:
    """Example 2 (pivot + RCC + wall) driven by a joint PD into the wall: m a_G = Σ f_i + f_c, I θ̈ = Σ moments."""
    setup = example2_scene()
    target = solve_grasp_configuration(
        setup.scene, pin.SE3(np.eye(3), np.array([1.0, 0.5, 0.0])), q_guess=setup.state.q
    )
    ctrl = JointPD(target.q, 300.0, 60.0)
    sim = Simulator(setup.scene, dt=1e-3)
    sim.reset(setup.state)
    touched = False
    for _ in range(6):
        sim.run(ctrl, 0.15)
        lin, ang, scale = _newton_euler_residual(sim)
        assert lin < 1e-7 * scale
        assert ang < 1e-7 * scale
        touched |= bool(abs(sim.evaluate().contact_force[0]) > 1.0)
    assert touched  # the run includes the wall contact


def test_wrist_wrenches_balance_object_newton_euler_3d_rigid() -> None:
    """Two Pandas, rigid grasps (6-D constraint torques), gravity, PD-driven: force and moment balance."""
    setup = two_panda_box_scene()
    goal = pin.SE3(pin.utils.rotate("z", 0.1), setup.state.object_pose.translation + np.array([0.03, 0.0, 0.05]))
    target = solve_grasp_configuration(setup.scene, goal, q_guess=setup.state.q)
    ctrl = JointPD(target.q, 400.0, 40.0)
    sim = Simulator(setup.scene, dt=1e-3)
    sim.reset(setup.state)
    for _ in range(3):
        sim.run(ctrl, 0.05)
        lin, ang, scale = _newton_euler_residual(sim)
        assert lin < 1e-7 * scale
        assert ang < 1e-7 * scale
    # the rigid grasps pass torques (squeeze and twist), so the angular check is not vacuous
    ev = sim.evaluate()
    assert max(np.linalg.norm(W[3:]) for W in ev.wrist_wrenches) > 1e-2


def test_recorded_wrist_wrenches_agree_with_recorded_motion() -> None:
    """The sensor series themselves: m Δv_G/Δt ≈ Σ recorded wrist forces + contact along a driven run.

    A Butterworth actuator filter makes the applied torque continuous, so the force the sensors read just before a
    tick is the one acting over the next step.
    """
    setup = example2_scene(cutoff=60.0)
    target = solve_grasp_configuration(
        setup.scene, pin.SE3(np.eye(3), np.array([1.0, 0.5, 0.0])), q_guess=setup.state.q
    )
    sim = Simulator(setup.scene, dt=5e-4, control_period=5e-4)
    res = sim.run(JointPD(target.q, 300.0, 60.0), 1.0, setup.state)
    m = setup.scene.payload.mass
    dt = 5e-4
    acc = np.diff(res["object_twist"][:, :2], axis=0) / dt
    F = res["wrist_wrench0"][:-1, :2] + res["wrist_wrench1"][:-1, :2] + res["contact_force"][:-1, :2]
    scale = np.abs(F).max()
    assert scale > 10.0
    assert np.abs(m * acc - F).max() < 0.02 * scale
