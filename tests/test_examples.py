"""The examples/ scripts: built, solved and run (briefly, a virtual clock where timing matters) by the test suite."""

from __future__ import annotations

import re
import runpy
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.scenarios import CooperativeTask, run_task

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_deploy_fake_robot_example(capsys: pytest.CaptureFixture[str]) -> None:
    main = runpy.run_path(str(EXAMPLES / "deploy_fake_robot.py"))["main"]
    assert main(["--ticks", "300", "--controller", "oic", "--virtual"]) == 0
    out = capsys.readouterr().out
    rejected = int(re.search(r"(\d+) rejected", out).group(1))  # type: ignore[union-attr]
    dropped, corrupt = (int(x) for x in re.search(r"(\d+) dropped and (\d+) corrupt", out).groups())  # type: ignore[union-attr]
    assert rejected == dropped + corrupt > 0  # every bad packet rejected, no good one
    assert "1 deadline misses" in out and "0 controller errors" in out  # the stall at tick 100
    assert "after 0.300 s of plant time" in out


def test_five_arm_example_is_short_solved_by_ik_and_tracks_with_mic(tmp_path: Path) -> None:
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
    # The plant applies the URDFs' joint damping and friction (the xArm7 declares 10 N m s/rad and 1 N m) that no
    # controller models: millimetre tracking, not the micrometres of a frictionless plant.
    assert run.metrics.completed and run.metrics.object_error_rms < 3e-3
    assert [a.task for a in run.controller.arms] == ["full"] * 5  # type: ignore[union-attr]
    html = ns["replay_from_result"](run.result, ns["robots"], ns["bar"], tmp_path / "five_arms.html")
    assert 0 < html.stat().st_size <= 8e6  # the replay a user gets from the example: small by default
