"""run_task's event summary and warnings, its control period, and the steady-force prediction for every depth sign."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.control import ControlOutput, Measurement
from mic_pin.core.trajectory import PointToPoint
from mic_pin.exceptions import InvalidInputError, RunWarning
from mic_pin.scenarios import DEFAULT_CONTROL_PERIOD, CooperativeTask, run_task, two_panda_wall_task
from mic_pin.sim import Wall

KP = 400.0  # default_gains' translational k_p [N/m]
KW = 4 * 1e5  # four corners of the front face, 1e5 N/m each


@pytest.fixture(scope="module")
def task() -> CooperativeTask:
    return two_panda_wall_task()


def _ending(task: CooperativeTask, depth: float) -> CooperativeTask:
    """The task with a reference ending ``depth`` [m] beyond the wall (negative: short of it)."""
    x0 = task.initial_state.object_pose
    wall = task.scene.walls[0]
    front = float(wall.penetration((x0.translation + np.array([0.1, 0.0, 0.0]))[None, :])[0])  # < 0: the gap
    goal = pin.SE3(x0.rotation, x0.translation + (depth - front) * -wall.normal)
    return replace(task, trajectory=PointToPoint(x0, goal, 1.0))


@pytest.mark.parametrize("depth", [0.08, 0.02, 0.0])
def test_prediction_is_kp_in_series_with_the_wall(task: CooperativeTask, depth: float) -> None:
    p = _ending(task, depth).steady_force_prediction("mic")
    assert p.depth == pytest.approx(depth, abs=1e-12)
    assert p.force == pytest.approx(KP * KW / (KP + KW) * depth, abs=1e-9)
    assert p.force is not None and p.force >= 0.0 and p.reason == ""
    q = _ending(task, depth).steady_force_prediction("impedance")  # two EE springs in parallel
    assert q.force == pytest.approx(2 * KP * KW / (2 * KP + KW) * depth, abs=1e-9)


def test_a_reference_short_of_the_wall_predicts_none(task: CooperativeTask) -> None:
    p = _ending(task, -0.03).steady_force_prediction("mic")
    assert p.force is None and p.depth == pytest.approx(-0.03)
    assert "30.0 mm before wall 0" in p.reason and "never reaches" in p.reason
    assert _ending(task, -0.03).predicted_steady_force("oic") is None


def test_a_wall_the_reference_never_reaches_predicts_none(task: CooperativeTask) -> None:
    """The issue's case: the wall is elsewhere (1 m ahead), the task still says wall_depth = 0.08."""
    scene = task.scene
    old = scene.walls
    try:
        scene.walls = [Wall.at_x(float(task.initial_state.object_pose.translation[0]) + 1.0)]
        t = replace(task)
        assert t.wall_depth == 0.08
        assert t.predicted_steady_force("mic") is None
        assert "never reaches" in t.steady_force_prediction("mic").reason
    finally:
        scene.walls = old


def test_no_walls_predicts_none_with_the_reason(task: CooperativeTask) -> None:
    scene = task.scene
    old = scene.walls
    try:
        scene.walls = []
        p = replace(task).steady_force_prediction("mic")
        assert p == (None, None, "no walls")
    finally:
        scene.walls = old


# ---------------------------------------------------------------------------------------------- run_task
class Torques:
    """Constant joint torques on both Pandas [N m]."""

    def __init__(self, tau: float) -> None:
        self.tau = [np.full(7, float(tau)), np.full(7, float(tau))]

    def reset(self) -> None:
        """Nothing to forget."""

    def compute(self, m: Measurement) -> ControlOutput:
        """The torques."""
        return ControlOutput(tau=[t.copy() for t in self.tau])


def test_run_task_summarises_and_warns_saturation(task: CooperativeTask) -> None:
    """100 N m on every joint: beyond the Pandas' 87 / 12 N m efforts on all 14, reported once each at t = 0."""
    with pytest.warns(RunWarning, match="torque_saturation: 14 event"):
        run = run_task(task, Torques(100.0), duration=0.003, warm_start=False)
    s = run.events["torque_saturation"]
    assert s.count == 14 and s.first_time == 0.0 and "beyond its limit" in s.first_message
    assert run.prediction is None  # a controller instance: no impedance prediction


def test_run_task_warn_false_is_silent(task: CooperativeTask) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        run = run_task(task, Torques(100.0), duration=0.003, warm_start=False, warn=False)
    assert run.events["torque_saturation"].count == 14


def test_a_finer_dt_keeps_the_default_control_period(task: CooperativeTask) -> None:
    run = run_task(task, Torques(0.0), duration=0.004, dt=2.5e-4, warm_start=False)
    sim = run.result.metadata["simulation"]
    assert sim["control_period"] == DEFAULT_CONTROL_PERIOD and sim["substeps"] == 4
    assert run.result["t"][1] == pytest.approx(1e-3)


def test_a_dt_that_does_not_divide_the_control_period_raises(task: CooperativeTask) -> None:
    with pytest.raises(InvalidInputError, match="control_period"):
        run_task(task, Torques(0.0), duration=0.004, dt=3e-4)
    run = run_task(task, Torques(0.0), duration=0.004, dt=3e-4, control_period=9e-4, warm_start=False)
    assert run.result.metadata["simulation"]["control_period"] == pytest.approx(9e-4)
