"""mic_pin.core.frames against Pinocchio's identities (se3Action, dual action, getFrameVelocity, free flyer)."""

from __future__ import annotations

import zlib

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core import frames
from mic_pin.core.robots import load_robot
from mic_pin.core.wrenches import shift_wrench
from mic_pin.exceptions import InvalidInputError, NonFiniteError, ShapeError

RNG = np.random.default_rng(16)
CONV = ("LOCAL", "LOCAL_WORLD_ALIGNED", "WORLD")


def _rand_pose(rng: np.random.Generator) -> pin.SE3:
    return pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3))


def _pin_wrench(w_local: np.ndarray, M: pin.SE3, conv: str) -> np.ndarray:
    """A LOCAL wrench of frame M in convention conv, by Pinocchio's dual action."""
    f = pin.Force(w_local)
    if conv == "LOCAL":
        return f.vector.copy()
    if conv == "WORLD":
        return f.se3Action(M).vector.copy()
    return f.se3Action(pin.SE3(M.rotation, np.zeros(3))).vector.copy()


def _pin_twist(x_local: np.ndarray, M: pin.SE3, conv: str) -> np.ndarray:
    m = pin.Motion(x_local)
    if conv == "LOCAL":
        return m.vector.copy()
    if conv == "WORLD":
        return m.se3Action(M).vector.copy()
    return m.se3Action(pin.SE3(M.rotation, np.zeros(3))).vector.copy()


@pytest.mark.parametrize("src", CONV)
@pytest.mark.parametrize("tgt", CONV)
def test_convert_wrench_and_twist_match_pinocchio(src: str, tgt: str) -> None:
    rng = np.random.default_rng(zlib.crc32(f"{src}>{tgt}".encode()))  # (stable across processes: str hash is salted)
    for _ in range(5):
        M = _rand_pose(rng)
        w, x = rng.normal(size=6), rng.normal(size=6)
        got_w = frames.convert_wrench(_pin_wrench(w, M, src), M, src, tgt)  # type: ignore[arg-type]
        got_x = frames.convert_twist(_pin_twist(x, M, src), M, src, tgt)  # type: ignore[arg-type]
        np.testing.assert_allclose(got_w, _pin_wrench(w, M, tgt), atol=1e-12)
        np.testing.assert_allclose(got_x, _pin_twist(x, M, tgt), atol=1e-12)
        # the power of a wrench on a twist does not depend on the convention (duality)
        assert got_w @ got_x == pytest.approx(w @ x, abs=1e-12)


def test_convert_accepts_stacked_rows_and_reference_frames() -> None:
    M = _rand_pose(RNG)
    W = RNG.normal(size=(4, 6))
    stacked = frames.convert_wrench(W, M, pin.ReferenceFrame.LOCAL, pin.ReferenceFrame.WORLD)
    for k in range(4):
        np.testing.assert_allclose(stacked[k], pin.Force(W[k]).se3Action(M).vector, atol=1e-12)


def test_convert_twist_matches_get_frame_velocity_on_a_panda() -> None:
    robot = load_robot("panda", base=pin.SE3(pin.utils.rotate("z", 0.4), np.array([0.1, -0.4, 0.2])))
    model, data = robot.model, robot.model.createData()
    q = pin.randomConfiguration(model)
    v = np.random.default_rng(3).normal(size=model.nv)
    pin.forwardKinematics(model, data, q, v)
    M = pin.updateFramePlacement(model, data, robot.ee_frame_id)
    rf = pin.ReferenceFrame
    vel = {c: pin.getFrameVelocity(model, data, robot.ee_frame_id, getattr(rf, c)).vector for c in CONV}
    for src in CONV:
        for tgt in CONV:
            np.testing.assert_allclose(frames.convert_twist(vel[src], M, src, tgt), vel[tgt], atol=1e-12)  # type: ignore[arg-type]


def test_transform_and_rotate_wrench_are_the_dual_action() -> None:
    M = _rand_pose(RNG)
    w = RNG.normal(size=6)
    np.testing.assert_allclose(frames.transform_wrench(w, M), pin.Force(w).se3Action(M).vector, atol=1e-12)
    np.testing.assert_allclose(
        frames.transform_wrench(w, M.inverse()), pin.Force(w).se3ActionInverse(M).vector, atol=1e-12
    )
    R = M.rotation
    np.testing.assert_allclose(
        frames.rotate_wrench(w, R), pin.Force(w).se3Action(pin.SE3(R, np.zeros(3))).vector, atol=1e-12
    )
    # the result is a new array
    assert frames.rotate_wrench(w, np.eye(3)) is not w


def test_mujoco_freejoint_layout_against_a_pinocchio_free_flyer() -> None:
    """Pinocchio's free-flyer velocity is LOCAL; MuJoCo's qvel is (v world, omega local) of the body origin."""
    rng = np.random.default_rng(5)
    M = _rand_pose(rng)
    v_ff = rng.normal(size=6)  # LOCAL twist of the body frame
    R = M.rotation
    qvel = np.concatenate([R @ v_ff[:3], v_ff[3:]])
    lwa = frames.convert_twist(v_ff, M, "LOCAL", "LOCAL_WORLD_ALIGNED")
    np.testing.assert_allclose(frames.twist_from_mujoco_freejoint(qvel, R), lwa, atol=1e-12)
    np.testing.assert_allclose(frames.twist_to_mujoco_freejoint(lwa, M), qvel, atol=1e-12)
    # at a CoM offset c in the body: the twist of the frame M * (I, c)
    c = rng.normal(size=3)
    Mc = M * pin.SE3(np.eye(3), c)
    v_c = pin.Motion(v_ff).se3ActionInverse(pin.SE3(np.eye(3), c)).vector  # LOCAL twist of the CoM frame
    expected = frames.convert_twist(v_c, Mc, "LOCAL", "LOCAL_WORLD_ALIGNED")
    np.testing.assert_allclose(frames.twist_from_mujoco_freejoint(qvel, R, com_offset=c), expected, atol=1e-12)


def test_mj_object_velocity_layout() -> None:
    M = _rand_pose(RNG)
    x = RNG.normal(size=6)  # LOCAL (v, omega)
    lwa = frames.convert_twist(x, M, "LOCAL", "LOCAL_WORLD_ALIGNED")
    local_rot_first = np.concatenate([x[3:], x[:3]])
    world_rot_first = np.concatenate([lwa[3:], lwa[:3]])
    np.testing.assert_allclose(frames.twist_from_mj_object_velocity(local_rot_first, M.rotation), lwa, atol=1e-12)
    np.testing.assert_allclose(frames.twist_from_mj_object_velocity(world_rot_first), lwa, atol=1e-12)


def test_wrench_from_rotation_first_swaps_rotates_and_shifts() -> None:
    w = RNG.normal(size=6)
    nf = np.concatenate([w[3:], w[:3]])
    np.testing.assert_allclose(frames.wrench_from_rotation_first(nf), w)
    a, b = RNG.normal(size=3), RNG.normal(size=3)
    np.testing.assert_allclose(
        frames.wrench_from_rotation_first(nf, about=a, point=b), shift_wrench(w, a, b), atol=1e-12
    )
    R = pin.exp3(RNG.normal(size=3))
    np.testing.assert_allclose(
        frames.wrench_from_rotation_first(nf, rotation=R), frames.rotate_wrench(w, R), atol=1e-12
    )
    with pytest.raises(InvalidInputError, match="needs about"):
        frames.wrench_from_rotation_first(nf, point=b)


def test_quaternion_orders_and_poses() -> None:
    M = _rand_pose(RNG)
    xyzw = pin.Quaternion(M.rotation).coeffs().copy()
    wxyz = frames.quat_xyzw_to_wxyz(xyzw)
    assert wxyz[0] == xyzw[3]
    np.testing.assert_array_equal(frames.quat_wxyz_to_xyzw(wxyz), xyzw)
    Q = RNG.normal(size=(3, 4))
    np.testing.assert_array_equal(frames.quat_wxyz_to_xyzw(frames.quat_xyzw_to_wxyz(Q)), Q)
    for order, q in (("xyzw", xyzw), ("wxyz", wxyz)):
        P = frames.pose_from_position_quaternion(M.translation, 3.0 * q, order)  # type: ignore[arg-type]
        assert P.isApprox(M, 1e-12)
        p, qq = frames.pose_to_position_quaternion(M, order)  # type: ignore[arg-type]
        np.testing.assert_allclose(p, M.translation)
        assert abs(abs(qq @ q) - 1.0) < 1e-12
    assert frames.pose_from_position_quaternion(M.translation, xyzw).isApprox(
        pin.XYZQUATToSE3(np.concatenate([M.translation, xyzw])), 1e-12
    )


def test_frames_bad_input() -> None:
    M = _rand_pose(RNG)
    with pytest.raises(InvalidInputError, match="unknown frame convention"):
        frames.convert_twist(np.zeros(6), M, "BODY", "WORLD")  # type: ignore[arg-type]
    with pytest.raises(ShapeError):
        frames.convert_wrench(np.zeros(5), M, "LOCAL", "WORLD")
    with pytest.raises(NonFiniteError):
        frames.rotate_wrench(np.array([np.nan, 0, 0, 0, 0, 0]), np.eye(3))
    with pytest.raises(InvalidInputError, match="rotation"):
        frames.rotate_wrench(np.zeros(6), 2.0 * np.eye(3))
    with pytest.raises(ShapeError):
        frames.rotate_wrench(np.zeros(6), np.eye(2))
    with pytest.raises(InvalidInputError, match="SE3"):
        frames.transform_wrench(np.zeros(6), np.eye(4))
    with pytest.raises(InvalidInputError, match="norm"):
        frames.pose_from_position_quaternion(np.zeros(3), np.zeros(4))
    with pytest.raises(InvalidInputError, match="quaternion order"):
        frames.pose_from_position_quaternion(np.zeros(3), np.array([0, 0, 0, 1.0]), "zyxw")  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="quaternion order"):
        frames.pose_to_position_quaternion(M, "zyxw")  # type: ignore[arg-type]
    with pytest.raises(ShapeError):
        frames.quat_wxyz_to_xyzw(np.zeros(3))
    with pytest.raises(NonFiniteError):
        frames.quat_xyzw_to_wxyz(np.array([np.inf, 0, 0, 1.0]))
    with pytest.raises(ShapeError):
        frames.pose_from_position_quaternion(np.zeros(3), np.zeros((2, 4)))
