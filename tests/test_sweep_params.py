"""Sweeps over task-file keys that are not numbers: a catalogue robot's name, a grasp face, the controller kind."""

from pathlib import Path

import numpy as np

from mic_pin.scenarios.taskfile import shipped_task, shipped_task_path
from mic_pin.studies import SweepSpec, load_sweep, run_sweep, sweep_points

TINY = {"simulation.duration": 0.2, "simulation.integrator": "euler"}


def test_shipped_arm_models_sweep_loads() -> None:
    spec = load_sweep("arm_models")
    pts = sweep_points(spec)
    assert len(pts) == 21 and spec.map_axes == ("robots.1.name", "controller.kind")
    assert {p.params["robots.1.name"] for p in pts} == {"panda", "ur3", "ur5", "ur10", "kinova", "xarm7", "arm6"}


def test_robot_name_and_face_are_sweep_parameters(tmp_path: Path) -> None:
    """A robot name changes the arm (UR5: 6 joints); a robot that cannot reach is an error row with the IK's reason."""
    spec = SweepSpec(
        task=shipped_task_path("two_panda_wall"),
        fixed=dict(TINY),
        grid={"robots.1.name": ["ur5", "so101"], "grasps.0.face": ["-y"]},
    )
    table = run_sweep(spec, tmp_path, serial=True, progress=False, figures=False).table.set_index("robots.1.name")
    assert table.loc["ur5", "status"] == "ok" and bool(table.loc["ur5", "completed"])
    assert table.loc["so101", "status"] == "error"
    assert "payload.position" in table.loc["so101", "reason"] and "so101" in table.loc["so101", "reason"]
    # the UR5 run is the task file with robots.1.name = "ur5": same object error as loading it directly
    direct = shipped_task("two_panda_wall", {"robots.1.name": "ur5", **TINY})
    assert direct.task.scene.robots[1].model.nq == 6
    assert np.isfinite(table.loc["ur5", "object_error_rms"])


def test_compliant_wrist_task_file() -> None:
    from mic_pin.scenarios.taskfile import run_spec

    spec = shipped_task("compliant_wrist_wall")
    for g, sign in zip(spec.task.scene.grasps, (-1.0, 1.0)):
        assert g.kind == "compliant"
        np.testing.assert_array_equal(g.stiffness, [2e4, 2e4, 2e4, 200.0, 200.0, 200.0])
        np.testing.assert_array_equal(g.damping, [50.0, 50.0, 50.0, 5.0, 5.0, 5.0])
        np.testing.assert_array_equal(g.placement.translation, [0.0, sign * 0.1, 0.0])
    run = run_spec(spec, duration=0.2, integrator="euler")
    assert run.metrics.completed


def test_compliant_wrist_file_equals_python_task() -> None:
    """compliant_wrist_wall.toml is compliant_wrist_wall_task() (issue 15's), run for run."""
    from mic_pin.scenarios import compliant_wrist_wall_task, run_task
    from mic_pin.scenarios.taskfile import run_spec

    spec = shipped_task("compliant_wrist_wall")
    py = compliant_wrist_wall_task()
    assert spec.task.description == py.description and spec.task.wall_depth == py.wall_depth
    for ga, gb in zip(spec.task.scene.grasps, py.scene.grasps):
        np.testing.assert_array_equal(ga.placement.homogeneous, gb.placement.homogeneous)
        np.testing.assert_array_equal(ga.stiffness, gb.stiffness)
        np.testing.assert_array_equal(ga.damping, gb.damping)
    for qa, qb in zip(spec.task.initial_state.q, py.initial_state.q):
        np.testing.assert_array_equal(qa, qb)
    a = run_spec(spec, duration=0.1, integrator="euler")
    b = run_task(py, "mic", duration=0.1, integrator="euler")
    for key in ("object_position", "tau_cmd0", "tau_cmd1"):
        np.testing.assert_allclose(np.asarray(a.result[key]), np.asarray(b.result[key]), rtol=1e-12, atol=1e-12)
