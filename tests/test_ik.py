"""Closed-chain IK on pink: joint limits as constraints, restarts, reachability, every failing arm reported."""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.grasp import Grasp
from mic_pin.core.ik import IKSettings, chain_reach, joints_at_limits, solve_arm_ik
from mic_pin.core.payload import Payload
from mic_pin.core.robots import Robot, load_robot
from mic_pin.exceptions import InitialConfigurationError, InvalidInputError, SceneWarning, SolverError
from mic_pin.sim import Scene, solve_grasp_configuration, solve_grasp_ik


def _fk(robot: Robot, q: np.ndarray) -> pin.SE3:
    d = robot.model.createData()
    pin.framesForwardKinematics(robot.model, d, q)
    return d.oMf[robot.ee_frame_id].copy()


def _within_limits(robot: Robot, q: np.ndarray) -> bool:
    m = robot.model
    return bool(np.all(q >= m.lowerPositionLimit - 1e-12) and np.all(q <= m.upperPositionLimit + 1e-12))


#: A pose of the hand-written 6-DOF arm that the attempt from its default pose does not reach (seeded search).
_HARD_Q = np.array([-1.854, 0.987, 1.312, 0.402, 1.684, -1.765])


def test_restarts_solve_what_one_start_cannot() -> None:
    arm6 = load_robot("arm6", with_geometry=False)
    target = _fk(arm6, _HARD_Q)
    one = solve_arm_ik(arm6, target, settings=IKSettings(restarts=0))
    assert not one.converged and one.residual > 1e-2 and one.attempts == 1
    res = solve_arm_ik(arm6, target)
    assert res.converged and res.attempts > 1 and res.at_limits == ()
    assert np.linalg.norm(pin.log6(target.inverse() * _fk(arm6, res.q)).vector) < 1e-9
    assert _within_limits(arm6, res.q)
    again = solve_arm_ik(arm6, target)  # seeded: the same restarts, the same answer
    np.testing.assert_array_equal(again.q, res.q)
    assert not hasattr(arm6.model, "tangent")  # pink annotated its own copy of the model


def test_solution_at_a_joint_limit_is_reported() -> None:
    """arm3 has only solutions with |q3| = 2.6 (its limit) for this point: a SceneWarning names the joint."""
    arm3 = load_robot("arm3", prefix="arm0_", with_geometry=False)
    q_lim = np.array([0.5, -0.3, 2.6])
    p = _fk(arm3, q_lim).translation
    scene = Scene(arms=[arm3], payload=Payload.box(1.0, (0.1, 0.1, 0.1)), grasps=[_pivot_at_object_centre()])
    with pytest.warns(SceneWarning, match=r"arm 0 \(arm3\).*joints at their limits \(arm0_joint3\)"):
        sol = solve_grasp_ik(scene, pin.SE3(np.eye(3), p))
    r = sol.arms[0]
    assert r.converged and r.at_limits == ("arm0_joint3",)
    assert _within_limits(arm3, r.q)
    assert abs(abs(r.q[2]) - 2.6) < 1e-4
    np.testing.assert_allclose(_fk(arm3, r.q).translation, p, atol=1e-9)


def _pivot_at_object_centre(arm: int = 0) -> Grasp:
    return Grasp(arm=arm, placement=pin.SE3.Identity(), kind="pivot")


def test_target_inside_the_joint_limits_hole_fails_without_a_clamp() -> None:
    """A point 0.1 m from arm3's shoulder needs an elbow beyond its limit: no solution, never a clamped one."""
    arm3 = load_robot("arm3", with_geometry=False)
    shoulder = np.array([0.0, 0.0, 0.3])
    res = solve_arm_ik(arm3, pin.SE3(np.eye(3), shoulder + np.array([0.1, 0.0, 0.0])), "position")
    assert res.reachable and not res.converged
    # the closest the limits allow: |p| >= 2 * 0.4 * cos(2.6 / 2)
    assert res.residual == pytest.approx(0.8 * np.cos(1.3) - 0.1, abs=1e-4)
    assert _within_limits(arm3, res.q)
    assert "joint3" in res.at_limits  # the best attempt is blocked at the elbow limit, and says so


def test_every_failing_arm_is_reported_with_its_residual() -> None:
    arms = [
        load_robot("arm3", prefix=f"a{i}_", base=pin.SE3(np.eye(3), np.array([0.0, y, 0.0])), with_geometry=False)
        for i, y in enumerate((-0.5, 0.0, 3.0))
    ]
    payload = Payload.box(1.0, (0.2, 0.2, 0.2))
    grasps = [
        Grasp(0, pin.SE3(np.eye(3), np.array([0.0, -0.1, 0.0])), kind="pivot"),
        Grasp(1, pin.SE3(np.eye(3), np.array([0.0, 0.1, 0.0])), kind="pivot"),
        Grasp(2, pin.SE3(np.eye(3), np.array([0.1, 0.0, 0.0])), kind="pivot"),
    ]
    scene = Scene(arms=arms, payload=payload, grasps=grasps)
    pose = pin.SE3(np.eye(3), np.array([0.0, -0.4, 0.3]))  # arm 0's shoulder hole, arm 2 far out of reach
    with pytest.raises(InitialConfigurationError) as e:
        solve_grasp_configuration(scene, pose)
    err = e.value
    assert set(err.failures) == {0, 2} and err.arm == 0
    assert err.failures[2] == pytest.approx(np.linalg.norm([0.1, -3.4, 0.0]) - 0.8, abs=1e-9)
    assert "out of reach" in err.details[2] and "residual" in err.details[0]
    assert "arm 0 (arm3) cannot reach" in str(err) and "arm 2 (arm3) cannot reach" in str(err)


def test_reachability_check_spends_no_attempt() -> None:
    ur5 = load_robot("ur5", with_geometry=False)
    reach, origin = chain_reach(ur5)
    assert 0.85 < reach < 1.3 and origin[2] == pytest.approx(0.089159)  # an upper bound of the 0.85 m nominal
    far = pin.SE3(np.eye(3), origin + np.array([reach + 0.5, 0.0, 0.0]))
    res = solve_arm_ik(ur5, far)
    assert not res.reachable and res.attempts == 0 and res.residual == pytest.approx(0.5)


def test_reach_bounds_every_sampled_configuration(rng: np.random.Generator) -> None:
    for name in ("panda", "ur10", "kinova", "arm6"):
        robot = load_robot(name, with_geometry=False)
        reach, origin = chain_reach(robot)
        for _ in range(20):
            q = pin.randomConfiguration(
                robot.model,
                np.maximum(robot.model.lowerPositionLimit, -np.pi),
                np.minimum(robot.model.upperPositionLimit, np.pi),
            )
            assert np.linalg.norm(_fk(robot, q).translation - origin) <= reach + 1e-12


def test_kept_api_starts_are_those_of_the_damped_least_squares_it_replaces() -> None:
    """With no limit active each step is the former DLS step: Example 2's arm 2 (unique on its elbow branch) and the
    two-Panda start (redundant: the null-space drift of the iteration picks the solution) are the recorded ones."""
    from mic_pin.scenarios import example2_scene, two_panda_box_scene

    st = example2_scene().state
    np.testing.assert_allclose(st.q[1], [1.2043107748511974, 2.4680693076791473], atol=1e-12)
    q_left = two_panda_box_scene().state.q[0]
    recorded = [0.6048830238480343, -0.8388335119220234, -1.4460750364142807, -2.256273036502727]
    np.testing.assert_allclose(q_left[:4], recorded, atol=1e-6)


def test_joints_at_limits_lists_by_name() -> None:
    ur5 = load_robot("ur5", with_geometry=False)
    q = ur5.q0.copy()
    q[1] = ur5.model.upperPositionLimit[1]
    assert joints_at_limits(ur5, q) == ("shoulder_lift_joint",)
    assert joints_at_limits(ur5, ur5.q0) == ()


def test_bad_settings_raise() -> None:
    with pytest.raises(InvalidInputError, match=r"IKSettings.tol must be a finite number > 0"):
        IKSettings(tol=0.0)


def test_bad_limit_gain_raises() -> None:
    with pytest.raises(InvalidInputError, match=r"limit_gain must be in \(0, 1\]"):
        IKSettings(limit_gain=1.5)


def test_bad_restarts_raise() -> None:
    with pytest.raises(InvalidInputError, match=r"IKSettings.restarts must be an integer"):
        IKSettings(restarts=-1)


def test_bad_damping_raises() -> None:
    with pytest.raises(InvalidInputError, match=r"IKSettings.damping must be finite"):
        IKSettings(damping=float("nan"))


def test_unknown_task_raises() -> None:
    with pytest.raises(InvalidInputError, match=r"unknown IK task 'orientation'; valid: pose, position"):
        solve_arm_ik(load_robot("ur5", with_geometry=False), pin.SE3.Identity(), "orientation")


def test_target_not_se3_raises() -> None:
    with pytest.raises(InvalidInputError, match=r"target must be a pinocchio\.SE3"):
        solve_arm_ik(load_robot("ur5", with_geometry=False), np.eye(4))


def test_missing_solver_raises() -> None:
    with pytest.raises(SolverError, match="QP solver 'nope' is not installed"):
        solve_arm_ik(load_robot("ur5", with_geometry=False), pin.SE3.Identity(), settings=IKSettings(solver="nope"))


def test_no_warning_for_an_interior_solution() -> None:
    from mic_pin.scenarios.scenes import two_panda_box_scene

    with warnings.catch_warnings():
        warnings.simplefilter("error", SceneWarning)
        two_panda_box_scene()
