"""Task-file keys: catalogue robots and URDF paths, payload shapes, face grasps, planar gains, Example 2 as a file."""

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.grasp import face_placement
from mic_pin.core.payload import Payload
from mic_pin.exceptions import InvalidInputError, TaskFileError
from mic_pin.scenarios.taskfile import apply_overrides, build_task, read_toml, run_spec, shipped_task, shipped_task_path

ROOT = Path(__file__).resolve().parents[1]


def _doc(**over: Any) -> dict[str, Any]:
    return apply_overrides(read_toml(shipped_task_path("two_panda_wall")), over)


def _build(doc: dict[str, Any]) -> Any:
    return build_task(doc, source=Path("f.toml"))


def test_face_grasps_equal_the_written_placements() -> None:
    spec = _build(_doc())
    R0 = np.column_stack([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    g0, g1 = spec.task.scene.grasps
    np.testing.assert_array_equal(g0.placement.rotation, R0)
    np.testing.assert_array_equal(g0.placement.translation, [0.0, -0.1, 0.0])
    np.testing.assert_array_equal(g1.placement.translation, [0.0, 0.1, 0.0])
    # the approach axis (z) points into the box along each face's inward normal
    np.testing.assert_allclose(g1.placement.rotation[:, 2], [0.0, -1.0, 0.0], atol=0, rtol=0)


def test_grasp_in_the_robot_table_with_an_offset() -> None:
    doc = _doc()
    grasps = doc.pop("grasps")
    doc["robots"][0]["grasp"] = {"face": "-y", "offset": [0.02, -0.03], "standoff": 0.0}
    doc["grasps"] = [grasps[1]]
    spec = _build(doc)
    box = Payload.box(2.5, (0.2, 0.2, 0.2))
    want = face_placement(box, "-y", offset=(0.02, -0.03))
    assert [g.arm for g in spec.task.scene.grasps] == [0, 1]
    np.testing.assert_allclose(spec.task.scene.grasps[0].placement.homogeneous, want.homogeneous, atol=1e-15)
    np.testing.assert_allclose(spec.task.scene.grasps[0].placement.translation, [0.02, -0.1, -0.03], atol=1e-15)


@pytest.mark.parametrize(
    ("over", "match"),
    [
        ({"grasps.0.face": "+w"}, r"f\.toml: grasps\.0\.face: '\+w' is not valid \(valid: \+x, -x, \+y, -y, \+z, -z\)"),
        ({"grasps.0.position": [0.0, -0.1, 0.0]}, r"grasps\.0\.position: the face gives the placement"),
        ({"grasps.0.offset": [0.5, 0.0]}, r"grasps\.0\.face: offset .* leaves the -y face"),
        ({"grasps.0.arm": 2}, r"grasps\.0\.arm: no robot 2 \(valid: 0\.\.1\)"),
        ({"robots.1.grasp": {"face": "+y"}}, r"grasps\.1\.arm: robot 1 already has a grasp"),
        ({"grasps.1": {"arm": 1, "position": [0.0, 0.1, 0.0], "standoff": 0.1}}, r"grasps\.1\.standoff: only with"),
        ({"payload.cylinder": {"radius": 0.1, "length": 0.2}}, r"payload\.cylinder: give exactly one shape"),
        ({"payload.inertia": [1.0, -1.0, 1.0]}, r"payload\.inertia"),
        ({"payload.inertia": [[1.0, 0.0], [0.0]]}, r"payload\.inertia: not a matrix.*valid: \[Ixx, Iyy, Izz\]"),
        ({"payload.box": None}, r"payload\.box: give exactly one shape \(valid: box, cylinder, bar\)"),
        ({"payload.bar": {"length": 0.6, "width": 0.05, "axis": "w"}, "payload.box": None}, r"payload\.bar\.axis"),
        ({"robots.0.name": "nope"}, r"robots\.0\.name: cannot load the robot.*valid: .*panda.*ur5"),
        ({"reference.kind": "exponential"}, r"reference\.goal: missing"),
    ],
)
def test_new_key_errors(over: dict[str, Any], match: str) -> None:
    doc = _doc(**over)
    if "payload.box" in over:
        del doc["payload"]["box"]
    with pytest.raises(TaskFileError, match=match):
        _build(doc)


def test_urdf_path_needs_ee_frame(tmp_path: Path) -> None:
    doc = _doc()
    doc["robots"][0] = {"urdf": str(ROOT / "urdf" / "arm6.urdf"), "base": doc["robots"][0]["base"]}
    with pytest.raises(TaskFileError, match=r"robots\.0\.ee_frame: required for a robot loaded by URDF path"):
        _build(doc)


def test_catalogue_robot_by_name_with_its_approach_axis() -> None:
    """A UR5 in place of arm 1: its face grasp follows the UR5's approach axis, so the IK closes the chain."""
    doc = _doc(**{"robots.1": {"name": "ur5", "base": {"position": [0.0, 0.55, 0.0]}}})
    spec = _build(doc)
    robot = spec.task.scene.robots[1]
    g = spec.task.scene.grasps[1]
    np.testing.assert_allclose(g.placement.rotation @ robot.approach_axis, [0.0, -1.0, 0.0], atol=1e-12)
    state = spec.task.initial_state
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, state.q[1])
    ee = data.oMf[robot.ee_frame_id]
    np.testing.assert_allclose(ee.translation, (state.object_pose * g.placement).translation, atol=1e-6)


def test_cylinder_bar_and_inertia_payloads() -> None:
    base = _doc()
    del base["payload"]["box"]
    cyl = apply_overrides(base, {"payload.cylinder": {"radius": 0.1, "length": 0.3}})
    cyl["grasps"] = [{"arm": 0, "face": "-y"}, {"arm": 1, "face": "+y"}]
    p = _build(cyl).task.scene.payload
    np.testing.assert_allclose(p.inertia, Payload.cylinder(2.5, 0.1, 0.3).inertia, rtol=1e-15)
    np.testing.assert_allclose(_build(cyl).task.scene.grasps[0].placement.translation, [0.0, -0.1, 0.0])
    bar = apply_overrides(base, {"payload.bar": {"length": 0.2, "width": 0.2, "axis": "y"}})
    np.testing.assert_allclose(
        _build(bar).task.scene.payload.inertia, Payload.box(2.5, (0.2, 0.2, 0.2)).inertia, rtol=1e-15
    )
    box = apply_overrides(base, {"payload.box": [0.2, 0.2, 0.2], "payload.inertia": [0.1, 0.2, 0.3]})
    np.testing.assert_array_equal(_build(box).task.scene.payload.inertia, np.diag([0.1, 0.2, 0.3]))


def test_planar_gains_need_three_rows() -> None:
    doc = read_toml(shipped_task_path("example2"))
    spec = build_task(doc)
    assert spec.task.gains.dim == 3
    np.testing.assert_array_equal(np.diag(spec.task.gains.k_p), [100.0, 100.0, 10.0])
    with pytest.raises(TaskFileError, match=r"gains\.k_p: must be 3 finite numbers"):
        build_task(apply_overrides(doc, {"gains.k_p": [1.0] * 6}))
    lin = apply_overrides(doc, {"gains": {"M_des": {"linear": 10.0, "angular": 1.0}, "k_p": [100.0, 100.0, 10.0]}})
    lin["gains"]["damping_ratio"] = 1.5
    g = build_task(lin).task.gains
    np.testing.assert_allclose(np.diag(g.k_d), 2 * 1.5 * np.sqrt([1000.0, 1000.0, 10.0]), rtol=1e-15)
    no_gains = dict(doc)
    no_gains.pop("gains")
    with pytest.raises(TaskFileError, match="planar scene has no default gains"):
        build_task(no_gains)


def test_cooperative_task_three_rows_only_when_planar() -> None:
    from controllers import ImpedanceGains
    from mic_pin.scenarios import CooperativeTask

    spec = shipped_task("two_panda_wall")
    three = ImpedanceGains(M_des=np.eye(3), k_d=np.eye(3), k_p=np.eye(3))
    t = spec.task
    with pytest.raises(InvalidInputError, match=r"or 3 \(x, y, theta_z\) in a planar scene"):
        CooperativeTask(name="x", scene=t.scene, initial_state=t.initial_state, trajectory=t.trajectory, gains=three)


def test_example2_file_equals_the_paper_run() -> None:
    """The shipped example2.toml runs bit for bit as mic_pin.apps.paper.example2 (planar MIC, (A.3), RCC)."""
    from mic_pin.apps.paper.example2 import run_example2

    a = run_spec(shipped_task("example2"), duration=0.2)
    b = run_example2(0.2, progress=False)
    for key in ("t", "object_position", "object_quaternion", "tau_cmd0", "tau_cmd1", "q0", "q1", "ctrl/F_c_hat"):
        np.testing.assert_array_equal(np.asarray(a.result[key]), np.asarray(b.result[key]), err_msg=key)
    assert a.metrics.completed


def test_planar_gain_ratios_warn() -> None:
    from mic_pin.exceptions import GainWarning
    from mic_pin.scenarios.gains import check_gains

    assert check_gains([10.0, 10.0, 1.0], [300.0, 300.0, 30.0], [100.0, 100.0, 10.0], warn=False).rigid_image
    with pytest.warns(GainWarning, match=r"linear \[10\.0, 10\.0\], angular \[20\.0\]"):
        check = check_gains([10.0, 10.0, 1.0], [300.0, 300.0, 30.0], [100.0, 100.0, 20.0])
    assert not check.rigid_image


@pytest.mark.parametrize("kind", ["oic", "impedance"])
def test_planar_task_under_every_controller(kind: str) -> None:
    run = run_spec(shipped_task("example2", {"controller.kind": kind}), duration=0.1)
    assert run.metrics.completed
    for i in range(2):
        assert np.all(np.isfinite(np.asarray(run.result[f"tau_cmd{i}"])))
    # the planar object task: the object stays in its plane (z, roll, pitch untouched by the law)
    np.testing.assert_allclose(np.asarray(run.result["object_position"])[:, 2], 0.0, atol=1e-12)


def test_face_grasp_toward_turns_the_side_axis() -> None:
    spec = _build(_doc(**{"grasps.0.toward": [0.0, 0.0, 1.0]}))
    R = spec.task.scene.grasps[0].placement.rotation
    np.testing.assert_allclose(R[:, 0], [0.0, 0.0, 1.0], atol=1e-15)  # the Panda's x axis along the object's +z
    np.testing.assert_allclose(R[:, 2], [0.0, 1.0, 0.0], atol=1e-15)  # its approach axis z still into the -y face


def test_scene_checks_key() -> None:
    from mic_pin.exceptions import SceneWarning

    doc = read_toml(shipped_task_path("example2"))
    with pytest.warns(SceneWarning, match="reference_offset"):
        build_task(doc)
    with warnings.catch_warnings():
        warnings.simplefilter("error", SceneWarning)
        build_task(apply_overrides(doc, {"scene.checks": "off"}))
    with pytest.raises(TaskFileError, match=r"scene\.checks: 'loose' is not valid \(valid: strict, warn, off\)"):
        build_task(apply_overrides(doc, {"scene.checks": "loose"}), source=Path("f.toml"))
    # the object starting inside the wall is an error under strict checks, named at scene.checks
    inside = apply_overrides(_doc(), {"walls.0.point": [0.5, 0.0, 0.0]})
    with pytest.raises(TaskFileError, match=r"f\.toml: scene\.checks: .*wall"):
        _build(inside)
