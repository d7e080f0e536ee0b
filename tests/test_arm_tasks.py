"""Per-arm task rows from the grasp and the arm's joints: hand-written 3-DOF and 6-DOF arms, mixed scenes."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from controllers import MIC, PostureTask
from mic_pin.core.arm import Arm, grasp_task, grasp_tasks
from mic_pin.core.estimation import make_estimator
from mic_pin.core.grasp import Grasp, GraspKind, face_grasp
from mic_pin.core.payload import Payload
from mic_pin.core.robots import load_robot
from mic_pin.core.trajectory import PointToPoint
from mic_pin.exceptions import ArmTaskError
from mic_pin.scenarios import CooperativeTask, run_task
from mic_pin.sim import Scene, solve_grasp_configuration

PAYLOAD = Payload.box(1.0, (0.2, 0.2, 0.2))
X0 = pin.SE3(np.eye(3), np.array([0.35, 0.0, 0.45]))
GOAL = pin.SE3(pin.utils.rotate("z", 0.2), np.array([0.40, 0.0, 0.50]))
BASES = [
    pin.SE3(pin.utils.rotate("z", np.pi / 2), np.array([0.35, -0.55, 0.0])),
    pin.SE3(pin.utils.rotate("z", -np.pi / 2), np.array([0.35, 0.55, 0.0])),
    pin.SE3(np.eye(3), np.array([-0.2, 0.0, 0.0])),
]


def _task(kinds: list[str], third_rigid: bool, duration: float = 0.6) -> CooperativeTask:
    arms = [load_robot(k, base=b, prefix=f"arm{i}_", with_geometry=False) for i, (k, b) in enumerate(zip(kinds, BASES))]
    faces = ["-y", "+y", "-x"][: len(arms)]
    kinds_g: list[GraspKind] = ["pivot", "pivot", "rigid" if third_rigid else "pivot"]
    grasps = [
        face_grasp(i, PAYLOAD, f, kind=k, approach_axis=a) for i, (f, k, a) in enumerate(zip(faces, kinds_g, arms))
    ]
    scene = Scene(arms=arms, payload=PAYLOAD, grasps=grasps)
    state = solve_grasp_configuration(scene, X0)
    return CooperativeTask("arms", scene, state, PointToPoint(X0, GOAL, 0.5), duration=duration)


def test_rows_follow_the_grasp() -> None:
    ur5 = load_robot("ur5", with_geometry=False)
    assert grasp_task(ur5, Grasp(0, kind="rigid")) == "full"
    assert grasp_task(ur5, Grasp(0, kind="pivot")) == "position"
    assert grasp_task(ur5, Grasp(0, kind="compliant", stiffness=np.full(3, 1e4))) == "position"
    assert grasp_task(ur5, Grasp(0, kind="compliant", stiffness=np.array([1e4] * 3 + [10.0] * 3))) == "full"
    assert grasp_task(ur5, Grasp(0, kind="rigid"), planar=True) == "planar"
    planar = load_robot("planar_arm_1", with_geometry=False)
    assert grasp_task(planar, Grasp(0, kind="pivot"), planar=True) == "planar_position"
    arm3 = load_robot("arm3", with_geometry=False)
    assert grasp_tasks([arm3, ur5], [Grasp(1, kind="rigid"), Grasp(0, kind="pivot")]) == ["position", "full"]


def test_rigid_grasp_on_a_3dof_arm_raises_naming_the_arm_and_the_fix() -> None:
    arm3 = load_robot("arm3", with_geometry=False)
    with pytest.raises(
        ArmTaskError, match=r"arm 2 \(arm3\) has 3 joints but its rigid grasp needs 6 task rows .*pivot"
    ) as e:
        grasp_task(arm3, Grasp(2, kind="rigid"))
    assert (e.value.arm, e.value.robot, e.value.joints, e.value.rows) == (2, "arm3", 3, 6)


def test_pivot_on_a_2dof_arm_in_3d_raises() -> None:
    planar = load_robot("planar_arm_1", with_geometry=False)
    with pytest.raises(ArmTaskError, match=r"has 2 joints but its pivot grasp needs 3 task rows .*planar scene"):
        grasp_task(planar, Grasp(0, kind="pivot"))


def test_make_controller_refuses_a_rigid_grasp_on_a_3dof_arm() -> None:
    scene = Scene(
        arms=[load_robot("arm3", prefix="a_", with_geometry=False)],
        payload=PAYLOAD,
        grasps=[Grasp(0, pin.SE3(np.eye(3), np.array([-0.1, 0.0, 0.0])), kind="rigid")],
    )
    bad = CooperativeTask("bad", scene, _one_arm_state(scene), PointToPoint(X0, GOAL, 0.5))
    with pytest.raises(ArmTaskError, match=r"arm 0 \(arm3\)"):
        bad.make_controller("mic")


def _one_arm_state(scene: Scene):  # type: ignore[no-untyped-def]
    from mic_pin.sim import State

    r = scene.robots[0]
    return State(q=[r.q0], v=[np.zeros(r.nv)], object_pose=X0, object_twist=np.zeros(6))


@pytest.fixture(scope="module")
def three_pivots() -> CooperativeTask:
    return _task(["arm3", "arm3", "arm3"], third_rigid=False)


def test_three_3dof_arms_on_pivots_track_with_mic(three_pivots: CooperativeTask) -> None:
    """make_controller gives each arm its position rows: the same law as Arm(task="position") built by hand."""
    run = run_task(three_pivots, "mic", integrator="euler")
    assert run.controller is not None and [a.task for a in run.controller.arms] == ["position"] * 3  # type: ignore[attr-defined]
    assert run.metrics.completed and run.metrics.object_error_final < 2e-4
    assert run.metrics.object_rotation_error_final < 5e-4
    t = three_pivots
    by_hand = MIC(
        [Arm(r, task="position") for r in t.scene.robots],
        Payload(t.scene.payload.mass, t.scene.payload.inertia, t.scene.payload.shape, t.scene.payload.name),
        list(t.scene.grasps),
        t.trajectory,
        t.gains,
        estimator=make_estimator(None),  # make_controller's default (low-passed)
        posture=[PostureTask(q0=np.array(q), kp=t.posture_kp, kd=t.posture_kd) for q in t.initial_state.q],
        gravity=t.scene.gravity,
    )
    ref = run_task(t, by_hand, integrator="euler")
    np.testing.assert_allclose(run.result["object_position"], ref.result["object_position"], atol=1e-12)


def test_two_pivots_leave_a_rotation_uncontrollable_for_the_object_level_laws() -> None:
    """Two pivots cannot turn the object about the line through them: MIC says so (rank 5, 'ry'), with the arms on
    their position rows."""
    t = _task(["arm3", "arm3"], third_rigid=False, duration=0.3)
    mic = run_task(t, "mic", integrator="euler")
    assert not mic.metrics.completed and mic.metrics.error is not None
    assert "RankDeficientGraspError" in mic.metrics.error and "'ry'" in mic.metrics.error
    assert [a.task for a in mic.controller.arms] == ["position"] * 2  # type: ignore[union-attr]


def test_mixed_3dof_pivots_and_a_6dof_rigid_grasp_track_with_mic_and_oic() -> None:
    t = _task(["arm3", "arm3", "arm6"], third_rigid=True)
    for kind in ("mic", "oic"):
        run = run_task(t, kind, integrator="euler")
        assert [a.task for a in run.controller.arms] == ["position", "position", "full"]  # type: ignore[union-attr]
        assert run.metrics.completed and run.metrics.object_error_final < 2e-4, kind
