"""Face grasps: placements on boxes and cylinders, the approach axis into the object, checked by FK after IK."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.grasp import FACES, face_grasp, face_placement
from mic_pin.core.payload import Box, Cylinder, Payload
from mic_pin.core.robots import load_robot
from mic_pin.exceptions import InvalidInputError
from mic_pin.sim import Scene, solve_grasp_configuration

BOX = Box(np.array([0.4, 0.2, 0.1]))


@pytest.mark.parametrize("face", list(FACES))
@pytest.mark.parametrize("approach", [(0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0, -1.0, 0.0)])
def test_box_face_centre_and_approach_into_the_box(face: str, approach: tuple[float, float, float]) -> None:
    M = face_placement(BOX, face, approach_axis=approach)
    n = np.array(FACES[face])
    R = M.rotation
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(M.translation, 0.5 * BOX.size * n, atol=1e-15)  # the face centre
    np.testing.assert_allclose(R @ np.array(approach), -n, atol=1e-12)  # the approach axis points in


def test_defaults_reproduce_the_two_panda_scene_grasps() -> None:
    """The demo's hand-written rotations: side hands' x forward (+x), z into the box; the top hand's x forward."""
    from mic_pin.scenarios.scenes import panda_box_scene

    setup = panda_box_scene(third_base_x=0.0)
    shape = setup.scene.payload
    for g, face in zip(setup.scene.grasps, ("-y", "+y", "+z")):
        assert face_grasp(g.arm, shape, face).placement.isApprox(g.placement, 1e-12)


def test_side_axis_follows_toward() -> None:
    M = face_placement(BOX, "+x", side_axis=(0.0, 1.0, 0.0), toward=(0.0, 0.0, 1.0))
    np.testing.assert_allclose(M.rotation @ np.array([0.0, 1.0, 0.0]), [0.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(M.rotation @ np.array([0.0, 0.0, 1.0]), [-1.0, 0.0, 0.0], atol=1e-12)


def test_offset_and_standoff() -> None:
    M = face_placement(BOX, "+y", offset=(0.1, -0.02), standoff=0.01)  # tangents of +y: x, z
    np.testing.assert_allclose(M.translation, [0.1, 0.11, -0.02], atol=1e-15)


def test_cylinder_cap_and_side() -> None:
    cyl = Cylinder(0.05, 0.6)
    np.testing.assert_allclose(face_placement(cyl, "+z").translation, [0.0, 0.0, 0.3])
    np.testing.assert_allclose(face_placement(cyl, "-x", offset=(0.0, 0.2)).translation, [-0.05, 0.0, 0.2])
    payload = Payload.cylinder(1.0, 0.05, 0.6)
    assert face_grasp(1, payload, "+y", kind="pivot").placement.translation[1] == pytest.approx(0.05)


def test_compliant_face_grasp_passes_the_spring() -> None:
    g = face_grasp(0, BOX, "-x", kind="compliant", stiffness=(1e4, 1e4, 1e4))
    assert g.kind == "compliant" and g.stiffness[0] == 1e4


def test_unknown_face_raises() -> None:
    with pytest.raises(InvalidInputError, match=r"unknown face 'top'; valid: \+x, -x"):
        face_placement(BOX, "top")


def test_shape_missing_raises() -> None:
    with pytest.raises(InvalidInputError, match="needs a Box or Cylinder"):
        face_placement(Payload(1.0, np.eye(3)), "+x")


def test_toward_along_the_normal_raises() -> None:
    with pytest.raises(InvalidInputError, match=r"toward .* is parallel"):
        face_placement(BOX, "+x", toward=(1.0, 0.0, 0.0))


def test_side_axis_along_the_approach_raises() -> None:
    with pytest.raises(InvalidInputError, match=r"side_axis .* is parallel"):
        face_placement(BOX, "+x", side_axis=(0.0, 0.0, 2.0))


def test_offset_off_the_box_face_raises() -> None:
    with pytest.raises(InvalidInputError, match=r"leaves the \+y face"):
        face_placement(BOX, "+y", offset=(0.3, 0.0))


def test_offset_off_the_cylinder_side_raises() -> None:
    with pytest.raises(InvalidInputError, match="leaves the cylinder's side"):
        face_placement(Cylinder(0.05, 0.6), "+x", offset=(0.01, 0.0))


def test_offset_off_the_cylinder_cap_raises() -> None:
    with pytest.raises(InvalidInputError, match="leaves the cylinder's cap"):
        face_placement(Cylinder(0.05, 0.6), "+z", offset=(0.04, 0.04))


@pytest.mark.parametrize(("name", "face"), [("ur5", "-y"), ("kinova", "-y"), ("xarm7", "-y"), ("arm6", "-y")])
def test_ik_on_a_face_grasp_puts_the_approach_axis_into_the_face(name: str, face: str) -> None:
    """By FK after IK: the robot's documented approach axis, in the world, is the face's inward normal."""
    robot = load_robot(name, base=pin.SE3(pin.utils.rotate("z", np.pi / 2), np.array([0.0, -0.6, 0.0])), prefix="a_")
    payload = Payload.box(1.0, (0.2, 0.2, 0.2))
    grasp = face_grasp(0, payload, face, approach_axis=robot)
    pose = pin.SE3(pin.utils.rotate("z", 0.3), np.array([0.05, -0.1, 0.35]))
    scene = Scene(arms=[robot], payload=payload, grasps=[grasp])
    state = solve_grasp_configuration(scene, pose)
    d = robot.model.createData()
    pin.framesForwardKinematics(robot.model, d, state.q[0])
    oMe = d.oMf[robot.ee_frame_id]
    np.testing.assert_allclose(oMe.rotation @ robot.approach_axis, -(pose.rotation @ np.array(FACES[face])), atol=1e-8)
    np.testing.assert_allclose(oMe.translation, pose * np.array([0.0, -0.1, 0.0]), atol=1e-8)
