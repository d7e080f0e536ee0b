"""The examples/ scripts: built, solved and run (briefly) by the test suite."""

from __future__ import annotations

import runpy
from pathlib import Path

import numpy as np
import pinocchio as pin

from mic_pin.scenarios import CooperativeTask, run_task

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_five_arm_example_is_short_solved_by_ik_and_tracks_with_mic() -> None:
    path = EXAMPLES / "five_arms.py"
    assert len(path.read_text().splitlines()) < 40
    ns = runpy.run_path(str(path), run_name="five_arms_example")  # builds the scene and solves the IK
    task = ns["task"]
    assert isinstance(task, CooperativeTask) and task.n_arms == 5
    names = {r.name for r in task.scene.robots}
    assert len(names) >= 3 and "arm6" in names
    assert any(r.urdf_path is not None and r.urdf_path.parent.name == "urdf" for r in task.scene.robots)
    for robot, g, q in zip(task.scene.robots, task.scene.grasps, task.initial_state.q):
        d = robot.model.createData()
        pin.framesForwardKinematics(robot.model, d, q)
        target = task.initial_state.object_pose * g.placement
        assert np.linalg.norm(pin.log6(target.inverse() * d.oMf[robot.ee_frame_id]).vector) < 1e-8
    run = run_task(task, "mic", duration=0.3, integrator="euler")
    assert run.metrics.completed and run.metrics.object_error_rms < 1e-4
    assert [a.task for a in run.controller.arms] == ["full"] * 5  # type: ignore[union-attr]
