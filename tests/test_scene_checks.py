"""Scene checks at construction (mic_pin.scenarios.checks): each bad scene of issue 14 gets its check.

The bad scenes are variations of the two-Panda wall task (box 0.2 m, 2.5 kg, front face 0.1 m from the wall).
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.grasp import Grasp
from mic_pin.core.trajectory import PointToPoint
from mic_pin.exceptions import InvalidInputError, NotPositiveError, RunWarning, SceneCheckError, SceneWarning
from mic_pin.scenarios import CooperativeTask, two_panda_wall_task
from mic_pin.scenarios.checks import SCENE_CHECKS, CheckTolerances, check_scene, enforce, reach_events
from mic_pin.sim import Actuator, Scene, Wall, solve_grasp_configuration


@pytest.fixture(scope="module")
def task() -> CooperativeTask:
    return two_panda_wall_task()


def _shifted(pose: pin.SE3, d: tuple[float, float, float]) -> pin.SE3:
    return pin.SE3(pose.rotation.copy(), pose.translation + np.array(d))


def _checks(t: CooperativeTask) -> dict[str, str]:
    return {i.check: i.severity for i in t.check()}


def test_the_shipped_task_passes(task: CooperativeTask) -> None:
    assert task.check() == []


def test_object_inside_a_wall_raises(task: CooperativeTask) -> None:
    x = task.initial_state.object_pose.translation[0]
    wall = Wall.at_x(x + 0.05)  # the box front is at x + 0.1: 5 cm inside
    scene = task.scene
    old = scene.walls
    try:
        scene.walls = [wall]
        with pytest.raises(SceneCheckError, match="object_in_wall") as e:
            replace(task)
        assert e.value.issues[0].check == "object_in_wall"
        assert e.value.issues[0].value == pytest.approx(0.05, abs=1e-9)
    finally:
        scene.walls = old


def test_reference_off_the_object_warns(task: CooperativeTask) -> None:
    x0 = task.initial_state.object_pose
    traj = PointToPoint(_shifted(x0, (0.0, 0.0, 0.2)), _shifted(x0, (0.1, 0.0, 0.2)), 1.0)
    with pytest.warns(SceneWarning, match="reference_offset.*200.0 mm"):
        replace(task, trajectory=traj)


def test_reference_out_of_reach_raises(task: CooperativeTask) -> None:
    x0 = task.initial_state.object_pose
    traj = PointToPoint(x0, _shifted(x0, (0.0, 0.0, 1.5)), 1.0)
    with pytest.raises(SceneCheckError, match="reference_out_of_reach"):
        replace(task, trajectory=traj, wall_depth=None)


def test_reach_bound_is_the_panda_link_sum(task: CooperativeTask) -> None:
    """Panda: the chain's link lengths to the hand's TCP add up to more than its 0.855 m data-sheet reach."""
    x0 = task.initial_state.object_pose
    issues = check_scene(task.scene, task.initial_state, PointToPoint(x0, _shifted(x0, (0.0, 0.0, 0.6)), 1.0), 2.0)
    assert issues == []  # 0.6 m up is within reach


def test_a_two_newton_metre_limit_raises(task: CooperativeTask) -> None:
    scene = task.scene
    old = scene.actuators
    try:
        scene.actuators = [Actuator(torque_limit=2.0)] * 2
        with pytest.raises(SceneCheckError, match="torque_cannot_hold") as e:
            replace(task)
        assert {i.arm for i in e.value.issues} == {0, 1}
        assert all(i.value is not None and i.value > 2.0 for i in e.value.issues)
    finally:
        scene.actuators = old


def test_a_limit_that_holds_the_arm_but_not_the_box_warns(task: CooperativeTask) -> None:
    """A limit between the arms' own gravity torques and those with the box's share: a warning."""
    scene = task.scene
    old = scene.actuators
    hold = check_scene(scene, task.initial_state, task.trajectory, 0.1)
    assert hold == []
    try:
        # find the arms' own gravity torque and the loaded one on their most loaded joint
        scene.actuators = [Actuator(torque_limit=1e-3)] * 2
        own = max(i.value or 0.0 for i in check_scene(scene, task.initial_state, task.trajectory, 0.1))
        scene.actuators = [Actuator(torque_limit=own * 1.01)] * 2
        issues = [
            i for i in check_scene(scene, task.initial_state, task.trajectory, 0.1) if i.check == "torque_cannot_hold"
        ]
        assert issues and all(i.severity == "warning" for i in issues)
    finally:
        scene.actuators = old


def test_grasp_inside_the_box_warns(task: CooperativeTask) -> None:
    s = task.scene
    grasps = [Grasp(g.arm, pin.SE3(g.placement.rotation, 0.5 * g.placement.translation), g.kind) for g in s.grasps]
    scene = Scene(arms=s.robots, payload=s.payload, grasps=grasps, walls=s.walls, actuators=s.actuators)
    state = solve_grasp_configuration(scene, task.initial_state.object_pose, q_guess=task.initial_state.q)
    with pytest.warns(SceneWarning, match="grasp_off_surface.*50.0 mm inside"):
        replace(task, scene=scene, initial_state=state)


def test_arm_inside_a_wall_warns(task: CooperativeTask) -> None:
    x = task.initial_state.object_pose.translation[0]
    # a wall just behind the box (normal +x): the arms' bases at x = 0 are behind it, the box is not
    wall = Wall(point=np.array([x - 0.15, 0.0, 0.0]), normal=np.array([1.0, 0.0, 0.0]))
    scene = task.scene
    old = scene.walls
    try:
        scene.walls = [*old, wall]
        issues = {i.check for i in check_scene(scene, task.initial_state, task.trajectory, 0.1)}
        assert issues == {"arm_in_wall"}
    finally:
        scene.walls = old


def test_warn_mode_turns_errors_into_warnings(task: CooperativeTask) -> None:
    x0 = task.initial_state.object_pose
    traj = PointToPoint(x0, _shifted(x0, (0.0, 0.0, 1.5)), 1.0)
    with pytest.warns(SceneWarning, match="reference_out_of_reach"):
        replace(task, trajectory=traj, checks="warn")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        replace(task, trajectory=traj, checks="off")


def test_unknown_check_mode_raises(task: CooperativeTask) -> None:
    with pytest.raises(InvalidInputError, match="strict"):
        replace(task, checks="loose")
    with pytest.raises(InvalidInputError, match="strict"):
        enforce([], "loose")


def test_tolerances_must_be_positive() -> None:
    with pytest.raises(NotPositiveError):
        CheckTolerances(wall=0.0)


def test_every_check_is_described() -> None:
    assert set(SCENE_CHECKS) == {
        "object_in_wall",
        "arm_in_wall",
        "grasp_off_surface",
        "reference_offset",
        "reference_out_of_reach",
        "torque_cannot_hold",
    }


def test_reach_events_mark_the_first_time_each_grasp_leaves_its_reach(task: CooperativeTask) -> None:
    x0 = task.initial_state.object_pose
    traj = PointToPoint(x0, _shifted(x0, (0.0, 0.0, 1.5)), 1.0)
    t = np.linspace(0.0, 1.0, 1001)
    events = reach_events(task.scene, traj, t)
    assert sorted(e.arm or 0 for e in events) == [0, 1]  # both grasps, one event each
    for e in events:
        assert e.kind == "unreachable_reference" and e.value is not None and 0.0 < e.value < 1e-2
        # the event is the first tick beyond the bound: the tick before is still within it
        before = reach_events(task.scene, traj, t[t < e.time])
        assert all(b.arm != e.arm for b in before)
    assert reach_events(task.scene, task.trajectory, t) == []  # the shipped reference stays within reach


def test_run_task_records_unreachable_reference_events(task: CooperativeTask) -> None:
    from mic_pin.scenarios import run_task

    x0 = task.initial_state.object_pose
    bad = replace(task, trajectory=PointToPoint(x0, _shifted(x0, (0.0, 0.0, 1.5)), 0.1), checks="off")
    with pytest.warns(RunWarning, match="unreachable_reference"):
        run = run_task(bad, "mic", duration=0.12, integrator="euler")
    assert run.events["unreachable_reference"].count == 2
    assert run.events["unreachable_reference"].first_time <= 0.1
