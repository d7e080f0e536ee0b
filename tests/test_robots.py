"""Robots: example-robot-data found, arms loaded by name or path, base placement, prefix, errors."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core import robots as robots_mod
from mic_pin.core.robots import (
    ROBOTS,
    Robot,
    ee_frame_candidates,
    example_robot_data_share,
    load_robot,
    project_urdf_dir,
    scaled_copy,
    wrap_into_limits,
)
from mic_pin.exceptions import (
    EndEffectorFrameError,
    InvalidInputError,
    NotPositiveError,
    RobotLoadError,
    ShapeError,
    UnknownFrameError,
    UnknownRobotError,
)


@pytest.fixture(scope="module")
def ur5() -> Robot:
    return load_robot("ur5", with_geometry=False)


def random_q(model: pin.Model, rng: np.random.Generator) -> np.ndarray:
    lo = np.maximum(model.lowerPositionLimit, -np.pi)
    hi = np.minimum(model.upperPositionLimit, np.pi)
    assert model.nq == model.nv  # revolute arms; the seeded rng, not Pinocchio's global generator
    return lo + (hi - lo) * rng.random(model.nq)


def ee_pose(robot: Robot, q: np.ndarray) -> pin.SE3:
    d = robot.model.createData()
    pin.framesForwardKinematics(robot.model, d, q)
    return d.oMf[robot.ee_frame_id].copy()


def test_example_robot_data_share_is_found() -> None:
    share = example_robot_data_share()
    assert (share / "example-robot-data" / "robots" / "panda_description" / "urdf" / "panda.urdf").is_file()
    assert (share / "example-robot-data" / "package.xml").is_file()


def test_share_env_override(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("EXAMPLE_ROBOT_DATA_SHARE", str(tmp_path))
    example_robot_data_share.cache_clear()
    try:
        assert example_robot_data_share() == tmp_path
    finally:
        monkeypatch.delenv("EXAMPLE_ROBOT_DATA_SHARE")
        example_robot_data_share.cache_clear()


def test_missing_example_robot_data_raises(monkeypatch: pytest.MonkeyPatch) -> None:
    def missing(name: str) -> importlib.metadata.Distribution:
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.delenv("EXAMPLE_ROBOT_DATA_SHARE", raising=False)
    monkeypatch.setattr(robots_mod.importlib.metadata, "distribution", missing)
    example_robot_data_share.cache_clear()
    try:
        with pytest.raises(RobotLoadError, match="example-robot-data is not installed"):
            example_robot_data_share()
    finally:
        example_robot_data_share.cache_clear()


def test_example_robot_data_without_files_raises(monkeypatch: pytest.MonkeyPatch) -> None:
    class Empty:
        version = "6.0.0"
        files: tuple[str, ...] = ()

    monkeypatch.delenv("EXAMPLE_ROBOT_DATA_SHARE", raising=False)
    monkeypatch.setattr(robots_mod.importlib.metadata, "distribution", lambda name: Empty())
    example_robot_data_share.cache_clear()
    try:
        with pytest.raises(RobotLoadError, match=r"example-robot-data 6\.0\.0 is installed but its package\.xml"):
            example_robot_data_share()
    finally:
        example_robot_data_share.cache_clear()


def test_panda_loads_with_meshes_and_locked_fingers() -> None:
    panda = load_robot("panda")
    assert (panda.nq, panda.nv) == (7, 7)
    assert panda.ee_frame == "panda_hand_tcp"
    assert panda.visual_model is not None and panda.visual_model.ngeoms > 0
    assert panda.collision_model is not None and panda.collision_model.ngeoms > 0
    assert all(Path(o.meshPath).is_file() for o in panda.visual_model.geometryObjects if o.meshPath)
    assert not panda.model.existJointName("panda_finger_joint1")
    # SRDF "default" pose, not the neutral one; inside the joint limits
    assert np.abs(panda.q0).max() > 0.5
    assert np.all(panda.q0 >= panda.model.lowerPositionLimit) and np.all(panda.q0 <= panda.model.upperPositionLimit)
    np.testing.assert_allclose(panda.torque_limits, [87, 87, 87, 87, 12, 12, 12])


@pytest.mark.parametrize(
    ("name", "nv"), [("ur3", 6), ("ur5", 6), ("ur10", 6), ("planar_arm_1", 2), ("planar_arm_2", 2)]
)
def test_registry_robots_load(name: str, nv: int) -> None:
    robot = load_robot(name, with_geometry=False)
    assert robot.nv == nv and robot.q0.shape == (robot.nq,)
    assert robot.ee_frame == ROBOTS[name].ee_frame and robot.ee_frame in robot.frame_names()
    assert robot.visual_model is None and robot.collision_model is None


def test_load_by_urdf_path_and_custom_ee_frame() -> None:
    path = project_urdf_dir() / "planar_arm_2.urdf"
    robot = load_robot(path, ee_frame="link2")
    assert robot.name == "planar_arm_2" and robot.ee_frame == "link2"
    assert robot.urdf_path == path and robot.visual_model is not None and robot.visual_model.ngeoms == 2
    np.testing.assert_allclose(ee_pose(robot, np.zeros(2)).translation, [1.0, 0.0, 0.0], atol=1e-12)


def test_base_placement_moves_ee_by_base_transform(ur5: Robot, rng: np.random.Generator) -> None:
    base = pin.SE3(pin.rpy.rpyToMatrix(0.3, -0.2, 1.1), np.array([0.5, -0.4, 0.2]))
    moved = load_robot("ur5", base=base, with_geometry=True)
    assert moved.base == base
    for _ in range(3):
        q = random_q(ur5.model, rng)
        assert (base * ee_pose(ur5, q)).isApprox(ee_pose(moved, q), 1e-12)
    # the geometry follows: the base mesh sits at base * (its identity-base placement)
    ref = load_robot("ur5", with_geometry=True)
    assert moved.visual_model is not None and ref.visual_model is not None
    o_ref = ref.visual_model.geometryObjects[0]
    o_mov = moved.visual_model.geometryObjects[0]
    assert o_ref.parentJoint == 0
    assert (base * o_ref.placement).isApprox(o_mov.placement, 1e-12)


def test_prefix_renames_all_frames_joints_and_geometries() -> None:
    plain = load_robot("planar_arm_1")
    left = load_robot("planar_arm_1", prefix="left_")
    assert left.ee_frame == "left_ee" and left.prefix == "left_" and left.model.name == "left_planar_arm_1"
    assert left.frame_names()[0] == "universe"
    assert left.frame_names()[1:] == ["left_" + n for n in plain.frame_names()[1:]]
    assert list(left.model.names)[1:] == ["left_" + n for n in list(plain.model.names)[1:]]
    assert left.visual_model is not None and plain.visual_model is not None
    assert [o.name for o in left.visual_model.geometryObjects] == [
        "left_" + o.name for o in plain.visual_model.geometryObjects
    ]
    assert left.ee_frame_id == plain.ee_frame_id


def test_two_prefixed_copies_compose_in_one_model() -> None:
    a = load_robot("planar_arm_1", prefix="a_", with_geometry=False)
    b = load_robot("planar_arm_2", prefix="b_", base=pin.SE3(np.eye(3), np.array([1.2, 0.0, 0.0])), with_geometry=False)
    both = pin.appendModel(a.model, b.model, 0, pin.SE3.Identity())
    assert both.nq == 4 and both.existFrame("a_ee") and both.existFrame("b_ee")
    d = both.createData()
    pin.framesForwardKinematics(both, d, np.zeros(4))
    np.testing.assert_allclose(d.oMf[both.getFrameId("b_ee")].translation, [3.2, 0.0, 0.0], atol=1e-12)


def test_scaled_copy_scales_inertia_only(ur5: Robot, rng: np.random.Generator) -> None:
    scale = np.linspace(0.5, 1.5, ur5.model.njoints - 1)
    wrong = scaled_copy(ur5, scale)
    assert wrong.model is not ur5.model
    for j in range(1, ur5.model.njoints):
        assert wrong.model.inertias[j].mass == pytest.approx(scale[j - 1] * ur5.model.inertias[j].mass)
        np.testing.assert_array_equal(wrong.model.inertias[j].lever, ur5.model.inertias[j].lever)
    q = random_q(ur5.model, rng)
    assert ee_pose(wrong, q).isApprox(ee_pose(ur5, q), 1e-14)
    assert ur5.model.inertias[1].mass == pytest.approx(3.7)  # the original is untouched


def test_scaled_copy_bad_size_raises(ur5: Robot) -> None:
    with pytest.raises(ShapeError, match=r"mass_scale must have shape \(6,\)"):
        scaled_copy(ur5, [1.0, 2.0])


def test_scaled_copy_non_positive_raises(ur5: Robot) -> None:
    with pytest.raises(NotPositiveError, match="mass_scale must be > 0"):
        scaled_copy(ur5, 0.0)


def test_unknown_robot_raises_and_lists_valid() -> None:
    with pytest.raises(
        UnknownRobotError, match="unknown robot 'pandaa'; valid: arm3, arm6, iiwa, kinova, panda, planar_arm_1"
    ) as e:
        load_robot("pandaa")
    assert "ur5" in e.value.valid


def test_unknown_ee_frame_raises_and_lists_valid() -> None:
    with pytest.raises(UnknownFrameError, match=r"unknown frame 'hand'; valid: .*panda_hand_tcp") as e:
        load_robot("panda", ee_frame="hand", with_geometry=False)
    assert "panda_link8" in e.value.valid


def test_unknown_locked_joint_raises() -> None:
    with pytest.raises(UnknownFrameError, match=r"unknown joint 'finger'; valid: .*panda_finger_joint1"):
        load_robot("panda", locked_joints=["finger"], with_geometry=False)


def test_missing_urdf_file_raises(tmp_path: Path) -> None:
    with pytest.raises(RobotLoadError, match="URDF file not found"):
        load_robot(tmp_path / "nope.urdf")


def test_missing_registry_urdf_is_reported_as_missing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture[str]
) -> None:
    """A registry robot whose file is gone: RobotLoadError naming the path, and no urdfdom messages on stderr."""
    monkeypatch.setenv("MIC_PIN_URDF_DIR", str(tmp_path))
    for geometry in (True, False):
        with pytest.raises(RobotLoadError, match="URDF file not found") as e:
            load_robot("planar_arm_1", with_geometry=geometry)
        assert str(tmp_path / "planar_arm_1.urdf") in str(e.value) and "MIC_PIN_URDF_DIR" in str(e.value)
    captured = capfd.readouterr()
    assert captured.err == "" and captured.out == ""


def test_unparsable_urdf_raises(tmp_path: Path) -> None:
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'/><joint name='j' type='revolute'><parent link='a'/></joint>")
    with pytest.raises(RobotLoadError, match="could not load URDF"):
        load_robot(bad, with_geometry=False)


def test_bad_base_type_raises() -> None:
    with pytest.raises(RobotLoadError, match=r"base must be a pinocchio\.SE3"):
        load_robot("planar_arm_1", base=np.eye(4))


# ---------------------------------------------------------------------------------------------- the catalogue
_CATALOGUE_NV = {
    "panda": 7,
    "ur3": 6,
    "ur5": 6,
    "ur10": 6,
    "kinova": 6,
    "xarm7": 7,
    "iiwa": 7,
    "z1": 6,
    "so101": 5,
    "arm3": 3,
    "arm6": 6,
    "planar_arm_1": 2,
    "planar_arm_2": 2,
}


def test_catalogue_is_listed_here() -> None:
    assert set(ROBOTS) == set(_CATALOGUE_NV)


def _sample(model: pin.Model, rng: np.random.Generator) -> np.ndarray:
    lo = np.maximum(model.lowerPositionLimit, -np.pi)
    hi = np.minimum(model.upperPositionLimit, np.pi)
    v = np.zeros(model.nv)
    q = pin.neutral(model)
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nq == 1:
            q[jm.idx_q] = lo[jm.idx_q] + (hi[jm.idx_q] - lo[jm.idx_q]) * rng.random()
        else:
            v[jm.idx_v] = rng.uniform(-np.pi, np.pi)
    return pin.integrate(model, q, v)


@pytest.mark.parametrize("name", sorted(_CATALOGUE_NV))
def test_catalogue_robot_frames_reference_and_approach_axis(name: str, rng: np.random.Generator) -> None:
    """Each entry: its DOF, q0 inside the limits and away from singularities, and its approach axis by FK.

    The approach axis (EE frame) points from the wrist to the tool: either it is the last joint's axis (a roll
    wrist) and the EE lies ahead of the previous joint along it, or (arm3, the planar arms) the EE lies along it from
    the last joint's origin.
    """
    robot = load_robot(name, with_geometry=False)
    m = robot.model
    assert robot.nv == _CATALOGUE_NV[name] and robot.q0.shape == (robot.nq,)
    assert np.all(robot.q0 >= m.lowerPositionLimit - 1e-12) and np.all(robot.q0 <= m.upperPositionLimit + 1e-12)
    assert robot.tcp_frame == robot.ee_frame == ROBOTS[name].ee_frame
    assert np.linalg.norm(robot.approach_axis) == pytest.approx(1.0)
    d = m.createData()
    J = pin.computeFrameJacobian(m, d, robot.q0, robot.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)
    assert np.linalg.svd(J, compute_uv=False)[min(5, robot.nv - 1)] > 0.05  # q0 is not singular
    j = m.frames[robot.ee_frame_id].parentJoint
    assert robot.tcp_joint == m.names[j]
    axis_local = {"X": [1.0, 0, 0], "Y": [0, 1.0, 0], "Z": [0, 0, 1.0]}[m.joints[j].shortname()[-1]]
    for q in [robot.q0, *(_sample(m, rng) for _ in range(3))]:
        pin.framesForwardKinematics(m, d, q)
        oMe = d.oMf[robot.ee_frame_id]
        a = oMe.rotation @ robot.approach_axis
        roll = abs(float(a @ (d.oMi[j].rotation @ np.array(axis_local)))) > 1 - 1e-9
        if roll:
            assert float(a @ (oMe.translation - d.oMi[m.parents[j]].translation)) > 0.05
        else:
            w = oMe.translation - d.oMi[j].translation
            assert float(a @ w) == pytest.approx(np.linalg.norm(w), rel=1e-9) and np.linalg.norm(w) > 0.05


def test_iiwa_without_pybullet_data_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    """The iiwa's URDF comes with pybullet's data: without it, RobotLoadError says which extra to install."""
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda n, *a: None if n == "pybullet_data" else real(n, *a))
    with pytest.raises(RobotLoadError, match=r"mic-pin\[iiwa\]"):
        load_robot("iiwa", with_geometry=False)


def test_iiwa_loads_bullets_lbr_with_its_limits_and_damping() -> None:
    """The URDF's limits reach the model: 300 N m, 10 rad/s, +-2.967 rad (joint 1), damping 0.5 N m s/rad."""
    iiwa = load_robot("iiwa")
    m = iiwa.model
    np.testing.assert_array_equal(m.effortLimit, np.full(7, 300.0))
    np.testing.assert_array_equal(m.velocityLimit, np.full(7, 10.0))
    np.testing.assert_allclose(m.upperPositionLimit[0], 2.96705972839)
    np.testing.assert_array_equal(m.damping, np.full(7, 0.5))
    assert iiwa.visual_model is not None and len(iiwa.visual_model.geometryObjects) == 8  # meshes resolved
    assert sum(i.mass for i in m.inertias) == pytest.approx(4 + 4 + 3 + 2.7 + 1.7 + 1.8 + 0.3)


def test_locked_joints_and_tcp_are_public() -> None:
    panda = load_robot("panda", with_geometry=False, prefix="p_")
    assert set(panda.locked_joints) == {"panda_finger_joint1", "panda_finger_joint2"}
    np.testing.assert_allclose(panda.locked_joints["panda_finger_joint1"], [0.001])  # the SRDF's default
    # the TCP sits 0.1034 m beyond the hand (0.107 m from joint 7), rotated -45 deg about z
    tcp = panda.tcp_placement
    np.testing.assert_allclose(tcp.translation, [0.0, 0.0, 0.107 + 0.1034], atol=1e-12)
    np.testing.assert_allclose(tcp.rotation, pin.utils.rotate("z", -np.pi / 4), atol=1e-12)
    assert panda.tcp_frame == "p_panda_hand_tcp" and panda.tcp_joint == "p_panda_joint7"
    assert load_robot("ur5", with_geometry=False).locked_joints == {}


def test_kinova_continuous_joints_and_srdf_pose() -> None:
    """The Jaco's continuous joints take (cos, sin) pairs; its SRDF "arm_up" joint 3 (-pi/2) is wrapped by 2 pi."""
    kinova = load_robot("kinova", with_geometry=False)
    assert kinova.nq == 9 and kinova.nv == 6
    j3 = kinova.model.joints[kinova.model.getJointId("j2s6s200_joint_3")]
    assert kinova.q0[j3.idx_q] == pytest.approx(-1.5707 + 2 * np.pi)
    j1 = kinova.model.joints[kinova.model.getJointId("j2s6s200_joint_1")]
    np.testing.assert_allclose(kinova.q0[j1.idx_q : j1.idx_q + 2], [np.cos(1.5707), np.sin(1.5707)], atol=1e-12)


def test_wrap_into_limits_moves_by_whole_turns_only(ur5: Robot) -> None:
    kinova = load_robot("kinova", with_geometry=False)
    m = kinova.model
    i = m.joints[m.getJointId("j2s6s200_joint_2")].idx_q  # limits (0.82, 5.46)
    q = kinova.q0.copy()
    q[i] = -3.0
    assert wrap_into_limits(m, q)[i] == pytest.approx(-3.0 + 2 * np.pi)
    q[i] = 0.5  # no whole turn brings 0.5 into (0.82, 5.46): left as it is
    assert wrap_into_limits(m, q)[i] == 0.5


def test_urdf_by_path_without_ee_frame_names_the_candidates() -> None:
    """A Kinova by path: its last frame is a finger tip; the error lists the leaf frames instead of guessing."""
    path = (
        example_robot_data_share() / "example-robot-data" / "robots" / "kinova_description" / "robots" / "kinova.urdf"
    )
    with pytest.raises(EndEffectorFrameError, match=r"ee_frame=\.\.\.\); candidates: .*j2s6s200_end_effector") as e:
        load_robot(path, with_geometry=False)
    assert "j2s6s200_end_effector" in e.value.candidates and e.value.urdf == path
    assert "j2s6s200_link_finger_tip_2" in e.value.candidates  # the frame a silent default would have used
    robot = load_robot(path, ee_frame="j2s6s200_end_effector", with_geometry=False)
    assert robot.ee_frame == "j2s6s200_end_effector"
    assert ee_frame_candidates(robot.model) == e.value.candidates


def test_frame_shared_by_a_link_and_its_joint_resolves_to_the_link() -> None:
    z1 = load_robot("z1", with_geometry=False)
    f = z1.model.frames[z1.ee_frame_id]
    assert f.name == "gripperStator" and f.type == pin.FrameType.BODY


def test_bad_approach_axis_raises() -> None:
    with pytest.raises(InvalidInputError, match="approach_axis must be a non-zero 3-vector"):
        load_robot("ur5", with_geometry=False, approach_axis=(0.0, 0.0, 0.0))
    r = load_robot("ur5", with_geometry=False, approach_axis=(0.0, 2.0, 0.0))
    np.testing.assert_allclose(r.approach_axis, [0.0, 1.0, 0.0])
