"""Object state from the arms' kinematics, the F/T sensor model and its calibration, the Measurement builder."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core import frames
from mic_pin.core.ft_sensor import STANDARD_GRAVITY, FTSensor, calibrate_ft_sensor
from mic_pin.core.grasp import Grasp
from mic_pin.core.measurement_builder import MeasurementBuilder
from mic_pin.core.object_state import EEState, ee_states, mean_se3, object_state_from_arms, object_state_from_ee
from mic_pin.core.robots import load_robot
from mic_pin.exceptions import InvalidInputError, ShapeError, SingularityError


def _pose(rng: np.random.Generator, scale: float = 1.0) -> pin.SE3:
    return pin.SE3(pin.exp3(scale * rng.normal(size=3)), scale * rng.normal(size=3))


def _ee_from_object(M: pin.SE3, twist: np.ndarray, grasps: list[Grasp]) -> list[EEState]:
    """EE states of rigidly held grasp frames for an object pose and LWA CoM twist."""
    out = []
    for g in grasps:
        E = M * g.placement
        v = twist[:3] + np.cross(twist[3:], E.translation - M.translation)
        out.append(EEState(E, np.concatenate([v, twist[3:]])))
    return out


def _grasps(rng: np.random.Generator, n: int, kind: str = "rigid") -> list[Grasp]:
    return [Grasp(i, _pose(rng, 0.3), kind) for i in range(n)]  # type: ignore[arg-type]


def test_rigid_one_and_several_arms_recover_the_object_exactly() -> None:
    rng = np.random.default_rng(1)
    M, tw = _pose(rng), rng.normal(size=6)
    for n in (1, 3):
        grasps = _grasps(rng, n)
        st = object_state_from_ee(_ee_from_object(M, tw, grasps), grasps)
        assert st.pose.isApprox(M, 1e-10)
        np.testing.assert_allclose(st.twist, tw, atol=1e-12)
        assert st.position_spread < 1e-10 and st.rotation_spread < 1e-10


def test_fused_pose_is_the_karcher_mean_and_reports_the_spread() -> None:
    rng = np.random.default_rng(2)
    M = _pose(rng)
    xi = 0.02 * rng.normal(size=6)
    # symmetric perturbations of two estimates: the mean is M itself
    mean = mean_se3([M * pin.exp6(xi), M * pin.exp6(-xi)])
    assert mean.isApprox(M, 1e-10)
    # three slipped grasps: the fused pose makes the weighted log6 residuals sum to zero
    grasps = _grasps(rng, 3)
    ees = _ee_from_object(M, np.zeros(6), grasps)
    ees[1] = EEState(ees[1].placement * pin.exp6(0.01 * rng.normal(size=6)), ees[1].twist)
    w = np.array([1.0, 2.0, 0.5])
    st = object_state_from_ee(ees, grasps, weights=w)
    est = [e.placement * g.placement.inverse() for e, g in zip(ees, grasps)]
    stationarity = sum(wi * pin.log6(st.pose.actInv(E)).vector for wi, E in zip(w, est))
    assert np.linalg.norm(stationarity) < 1e-10
    assert st.position_spread > 1e-4


def test_object_twist_from_panda_kinematics_matches_finite_differences() -> None:
    robots = [
        load_robot("panda", base=pin.SE3(np.eye(3), np.array([0.0, -0.4, 0.0]))),
        load_robot("panda", base=pin.SE3(np.eye(3), np.array([0.0, 0.4, 0.0]))),
    ]
    rng = np.random.default_rng(3)
    q = [pin.randomConfiguration(r.model) for r in robots]
    v = [rng.normal(size=r.model.nv) for r in robots]
    grasp = Grasp(0, pin.SE3(pin.utils.rotate("x", 0.5), np.array([0.0, 0.1, 0.05])))
    st = object_state_from_arms(robots[:1], q[:1], v[:1], [grasp])
    h = 1e-6
    plus = object_state_from_arms(robots[:1], [pin.integrate(robots[0].model, q[0], h * v[0])], v[:1], [grasp])
    minus = object_state_from_arms(robots[:1], [pin.integrate(robots[0].model, q[0], -h * v[0])], v[:1], [grasp])
    local = pin.log6(minus.pose.actInv(plus.pose)).vector / (2 * h)  # LOCAL twist of the object frame
    lwa = frames.convert_twist(local, st.pose, "LOCAL", "LOCAL_WORLD_ALIGNED")
    np.testing.assert_allclose(st.twist, lwa, atol=1e-6)
    # ee_states = Pinocchio's LWA frame velocity
    data = robots[1].model.createData()
    pin.forwardKinematics(robots[1].model, data, q[1], v[1])
    ref = pin.getFrameVelocity(robots[1].model, data, robots[1].ee_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    np.testing.assert_allclose(ee_states(robots, q, v)[1].twist, ref.vector, atol=1e-12)


def test_pivots_three_points_kabsch_and_two_points_with_rotation() -> None:
    rng = np.random.default_rng(4)
    M, tw = _pose(rng), rng.normal(size=6)
    grasps = [Grasp(i, pin.SE3(np.eye(3), c), "pivot") for i, c in enumerate(rng.normal(size=(3, 3)))]
    ees = _ee_from_object(M, tw, grasps)
    st = object_state_from_ee(ees, grasps)
    assert st.pose.isApprox(M, 1e-9)
    np.testing.assert_allclose(st.twist, tw, atol=1e-9)
    # two pivots, rotation known: position exact; planar motion (omega normal to the pivots' line) exact
    R = pin.utils.rotate("z", 0.3)
    M2 = pin.SE3(R, np.array([0.5, 0.8, 0.0]))
    g2 = [
        Grasp(0, pin.SE3(np.eye(3), np.array([-0.3, 0, 0])), "pivot"),
        Grasp(1, pin.SE3(np.eye(3), np.array([0.3, 0, 0])), "pivot"),
    ]
    tw2 = np.array([0.3, -0.2, 0.0, 0.0, 0.0, 0.5])
    st2 = object_state_from_ee(_ee_from_object(M2, tw2, g2), g2, rotation=R)
    np.testing.assert_allclose(st2.pose.translation, M2.translation, atol=1e-12)
    np.testing.assert_allclose(st2.twist, tw2, atol=1e-12)
    with pytest.raises(SingularityError, match="do not fix"):
        object_state_from_ee(_ee_from_object(M2, tw2, g2), g2)
    line = [Grasp(i, pin.SE3(np.eye(3), np.array([x, 0, 0])), "pivot") for i, x in enumerate((-0.3, 0.0, 0.3))]
    with pytest.raises(SingularityError, match="collinear"):
        object_state_from_ee(_ee_from_object(M2, tw2, line), line)


def test_object_state_bad_input() -> None:
    rng = np.random.default_rng(5)
    M = _pose(rng)
    g = [Grasp(0, pin.SE3.Identity(), "compliant", stiffness=np.array([1e3, 1e3, 1e3]))]
    with pytest.raises(InvalidInputError, match="compliant"):
        object_state_from_ee(_ee_from_object(M, np.zeros(6), g), g)
    with pytest.raises(InvalidInputError, match="arm 1"):
        object_state_from_ee(_ee_from_object(M, np.zeros(6), [Grasp(0)]), [Grasp(1)])
    with pytest.raises(InvalidInputError, match="at least one grasp"):
        object_state_from_ee([], [])
    with pytest.raises(InvalidInputError, match="weights"):
        object_state_from_ee(_ee_from_object(M, np.zeros(6), [Grasp(0)]), [Grasp(0)], weights=[-1.0])
    with pytest.raises(InvalidInputError, match="at least one pose"):
        mean_se3([])
    robots = [load_robot("planar_arm_1")]
    with pytest.raises(ShapeError):
        ee_states(robots, [np.zeros(2)], [])


# ---------------------------------------------------------------------------------------------------- F/T sensor
def _sensor(rng: np.random.Generator, sign: float = 1.0) -> FTSensor:
    return FTSensor(
        placement=_pose(rng, 0.1),
        tool_mass=0.73,
        tool_com=np.array([0.01, -0.02, 0.06]),
        bias=rng.normal(size=6),
        sign=sign,
    )


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_ft_sensor_round_trip_and_free_hanging_tool(sign: float) -> None:
    rng = np.random.default_rng(6)
    s = _sensor(rng, sign)
    oMe = _pose(rng)
    w = rng.normal(size=6)
    np.testing.assert_allclose(s.wrist_wrench(s.reading(w, oMe), oMe), w, atol=1e-12)
    # no contact: the bias-free reading is the tool's weight, the dual action of (m R^T g, 0) at the CoM
    r = s.reading(np.zeros(6), oMe) - s.bias
    oMs = s.sensor_placement(oMe)
    weight_at_com = pin.Force(np.concatenate([0.73 * oMs.rotation.T @ STANDARD_GRAVITY, np.zeros(3)]))
    expected = weight_at_com.se3Action(pin.SE3(np.eye(3), s.tool_com)).vector
    np.testing.assert_allclose(r, sign * expected, atol=1e-12)
    np.testing.assert_allclose(s.wrist_wrench(s.reading(np.zeros(6), oMe), oMe), 0.0, atol=1e-12)
    # in the world the weight points down with m g
    np.testing.assert_allclose(sign * oMs.rotation @ r[:3], 0.73 * STANDARD_GRAVITY, atol=1e-12)


def test_ft_calibration_recovers_mass_com_and_bias() -> None:
    rng = np.random.default_rng(7)
    truth = _sensor(rng)
    poses = [_pose(rng) for _ in range(6)]
    readings = np.array([truth.reading(np.zeros(6), P) for P in poses])
    rots = np.array([truth.sensor_placement(P).rotation for P in poses])
    cal = calibrate_ft_sensor(readings, rots, template=truth)
    assert cal.tool_mass == pytest.approx(0.73, abs=1e-12)
    np.testing.assert_allclose(cal.tool_com, truth.tool_com, atol=1e-12)
    np.testing.assert_allclose(cal.bias, truth.bias, atol=1e-12)
    assert cal.residual_rms < 1e-12
    oMe = _pose(rng)
    w = rng.normal(size=6)
    np.testing.assert_allclose(cal.sensor.wrist_wrench(truth.reading(w, oMe), oMe), w, atol=1e-10)
    # seeded noise of 0.05 N / 0.005 N m: the fit's residual is of that size and the mass within 2 %
    noisy = readings + np.concatenate([0.05 * rng.normal(size=(6, 3)), 0.005 * rng.normal(size=(6, 3))], axis=1)
    cal_n = calibrate_ft_sensor(noisy, rots, template=truth)
    assert cal_n.tool_mass == pytest.approx(0.73, rel=0.02)
    assert 1e-3 < cal_n.residual_rms < 0.05


def test_ft_calibration_bad_input() -> None:
    rng = np.random.default_rng(8)
    truth = _sensor(rng)
    P = [pin.SE3(pin.utils.rotate("z", a), np.zeros(3)) for a in (0.0, 1.0, 2.0)]  # gravity along z in all
    r = np.array([truth.reading(np.zeros(6), M) for M in P])
    rots = np.array([truth.sensor_placement(M).rotation for M in P])
    rots_z = np.array([M.rotation for M in P])
    r_z = np.array([FTSensor(tool_mass=0.5, tool_com=np.array([0, 0, 0.1])).reading(np.zeros(6), M) for M in P])
    with pytest.raises(SingularityError, match="do not fix"):
        calibrate_ft_sensor(r_z, rots_z)
    with pytest.raises(ShapeError):
        calibrate_ft_sensor(r[:, :5], rots)
    with pytest.raises(ShapeError):
        calibrate_ft_sensor(r, rots[:2])
    up = np.array([pin.utils.rotate("x", a) for a in (0.0, 1.5, 3.0)])
    lifted = np.array([np.concatenate([-0.5 * R.T @ STANDARD_GRAVITY, np.zeros(3)]) for R in up])
    lifted += np.array([[0, 0, 0, 0.001 * k, 0, 0] for k in range(3)])
    with pytest.raises(InvalidInputError, match="not positive"):
        calibrate_ft_sensor(
            lifted, np.array([pin.utils.rotate("x", a) @ pin.utils.rotate("y", a) for a in (0.0, 1.5, 3.0)])
        )
    with pytest.raises(InvalidInputError, match="tool_mass"):
        FTSensor(tool_mass=-1.0)
    with pytest.raises(InvalidInputError, match="sign"):
        FTSensor(sign=2.0)


# ---------------------------------------------------------------------------------------------------- builder
def test_measurement_builder_reproduces_the_plant_measurement() -> None:
    """From joint states and synthetic F/T readings alone, the builder gives the plant's own Measurement."""
    from mic_pin.scenarios.wall_tasks import two_panda_wall_task

    task = two_panda_wall_task()
    sim = task.simulator(dt=1e-3)
    sim.reset(task.initial_state)
    sim.step(np.concatenate([r.model.nv * [0.0] for r in task.scene.robots]) + 0.0, n=20)
    ev = sim.evaluate()
    st = sim.state()
    rng = np.random.default_rng(9)
    sensors = [_sensor(rng), _sensor(rng)]
    robots = task.scene.robots
    builder = MeasurementBuilder(robots, task.scene.grasps, sensors)
    ees = ee_states(robots, st.q, st.v)
    readings = [s.reading(w, e.placement) for s, w, e in zip(sensors, ev.wrist_wrenches, ees)]
    m = builder.build(st.t, st.q, st.v, readings=readings)
    assert m.object_pose.isApprox(st.object_pose, 1e-5)  # within the plant's grasp residual
    np.testing.assert_allclose(m.object_twist, st.object_twist, atol=1e-4)
    for got, want in zip(m.wrist_wrenches, ev.wrist_wrenches):
        np.testing.assert_allclose(got, want, atol=1e-9)
    assert builder.last_object_state is not None and builder.last_object_state.position_spread < 1e-5
    # given wrenches and a measured object state pass through
    m2 = builder.build(
        st.t, st.q, st.v, wrist_wrenches=ev.wrist_wrenches, object_pose=st.object_pose, object_twist=st.object_twist
    )
    assert m2.object_pose is st.object_pose
    np.testing.assert_array_equal(m2.wrist_wrenches[1], ev.wrist_wrenches[1])
    with pytest.raises(InvalidInputError, match="arm 0"):
        builder.build(st.t, st.q, st.v)
    with pytest.raises(ShapeError):
        builder.build(st.t, st.q, st.v, readings=readings[:1])
    with pytest.raises(InvalidInputError, match="one per arm"):
        MeasurementBuilder(robots, task.scene.grasps[:1])
