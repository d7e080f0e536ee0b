"""The scores' stacked computations against their per-tick Pinocchio references (rotations, log3, EE positions)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.grasp_matrix import GraspMap
from mic_pin.core.robots import Robot
from mic_pin.core.wrenches import shift_wrench
from mic_pin.scenarios import metrics
from mic_pin.scenarios.metrics import ee_positions, task_series
from mic_pin.scenarios.task import CooperativeTask, run_task
from mic_pin.scenarios.wall_tasks import two_panda_wall_task
from mic_pin.sim import SimResult

EPS = float(np.finfo(float).eps)


def _axes(rng: np.random.Generator, k: int) -> np.ndarray:
    a = rng.normal(size=(k, 3))
    return a / np.linalg.norm(a, axis=1, keepdims=True)


def test_rotation_array_is_pinocchios_normalised_quaternion(rng: np.random.Generator) -> None:
    """Unnormalised quaternions (x, y, z, w) of every scale, and the zero quaternion (left as it is: identity)."""
    quat = rng.normal(size=(3000, 4)) * 10.0 ** rng.uniform(-3.0, 3.0, size=(3000, 1))
    quat[:5] = np.array([[0, 0, 0, 1], [0, 0, 0, -1], [1, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 2]], dtype=float)
    got = metrics._rotation_array(quat)
    want = np.array([pin.Quaternion(w, x, y, z).normalized().toRotationMatrix() for x, y, z, w in quat])
    # Eigen's operations in Eigen's order (equal bit for bit on the builds measured; allowed a unit of round-off)
    np.testing.assert_allclose(got, want, rtol=0.0, atol=4 * EPS)
    assert got.shape == (3000, 3, 3) and metrics._rotation_array(np.zeros((0, 4))).shape == (0, 3, 3)


def _log3_bound(theta: float) -> float:
    """Round-off bound against pin.log3 at angle theta (the conditioning of theta / sin(theta) near pi)."""
    s = math.sin(theta)
    return 8.0 * EPS * (1.0 + 1.0 / max(s * s, 1e-300))


def test_log3_array_is_pin_log3_from_zero_to_pi(rng: np.random.Generator) -> None:
    """Random rotations, angles next to 0 (the Taylor branch) and next to pi (the explicit branch), pi itself, the
    identity, and rotations off orthonormality by round-off and by 1e-9 (renormalised as Pinocchio does)."""
    k = 6000
    thetas = np.concatenate(
        [
            rng.uniform(0.0, np.pi, k),
            10.0 ** rng.uniform(-16.0, -2.0, k),
            np.pi - 10.0 ** rng.uniform(-12.0, -1.0, k),
            np.full(200, np.pi),
            np.zeros(10),
        ]
    )
    axes = _axes(rng, thetas.size)
    R = np.array([pin.exp3(th * ax) for th, ax in zip(thetas, axes)])
    R[:2000] += 1e-9 * rng.normal(size=(2000, 3, 3))
    got = metrics._log3_array(R)
    want = np.array([pin.log3(r) for r in R])
    for g, w in zip(got, want):
        theta = float(np.linalg.norm(w))
        assert float(np.abs(g - w).max()) <= _log3_bound(theta) * max(theta, 1.0), (g, w)
    # away from pi the same to a few units of round-off
    far = np.linalg.norm(want, axis=1) < 3.0
    np.testing.assert_allclose(got[far], want[far], rtol=0.0, atol=8 * EPS)
    np.testing.assert_array_equal(metrics._log3_array(np.eye(3)[None]), np.zeros((1, 3)))
    assert metrics._log3_array(np.zeros((0, 3, 3))).shape == (0, 3)


def _per_tick_ee(result: SimResult, robots: Sequence[Robot]) -> list[np.ndarray]:
    """The reference: one forwardKinematics and updateFramePlacement per tick, the placement's translation."""
    out = []
    for i, robot in enumerate(robots):
        data = robot.model.createData()
        q = np.asarray(result[f"q{i}"], dtype=float)
        pts = np.zeros((q.shape[0], 3))
        for k in range(q.shape[0]):
            pin.forwardKinematics(robot.model, data, q[k])
            pts[k] = pin.updateFramePlacement(robot.model, data, robot.ee_frame_id).translation
        out.append(pts)
    return out


@pytest.fixture(scope="module")
def short_run() -> tuple[CooperativeTask, SimResult]:
    task = two_panda_wall_task(duration=0.2)
    return task, run_task(task, "mic", warn=False).result


def test_ee_positions_are_the_per_tick_forward_kinematics(
    rng: np.random.Generator, short_run: tuple[CooperativeTask, SimResult], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Bit for bit (the same Pinocchio calls), at random configurations, and without a live view of the data."""
    task, _ = short_run
    robots = list(task.scene.robots)
    series = {}
    for i, robot in enumerate(robots):
        lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
        series[f"q{i}"] = rng.uniform(lo, hi, size=(300, robot.model.nq))
    result = SimResult(series=series, metadata={})
    want = _per_tick_ee(result, robots)
    for got, ref in zip(ee_positions(result, robots), want):
        np.testing.assert_array_equal(got, ref)
    # a Pinocchio whose frame placements are copies, not views: the placements returned at every tick
    monkeypatch.setattr(metrics, "_placement_view", lambda data, frame: np.array(data.oMf[frame].translation))
    for got, ref in zip(ee_positions(result, robots), want):
        np.testing.assert_array_equal(got, ref)
    empty = SimResult(series={f"q{i}": np.zeros((0, r.model.nq)) for i, r in enumerate(robots)}, metadata={})
    assert all(p.shape == (0, 3) for p in ee_positions(empty, robots))


def test_task_series_is_the_per_tick_evaluation(short_run: tuple[CooperativeTask, SimResult]) -> None:
    """A recorded run's series against the per-tick formulas (sample, pin.Quaternion, pin.log3, forward kinematics)."""
    task, result = short_run
    s = task_series(task, result)
    t = np.asarray(result["t"])
    quat = np.asarray(result["object_quaternion"])
    refs = [task.trajectory.sample(float(tk)) for tk in t]
    rots = [pin.Quaternion(q[3], q[0], q[1], q[2]).normalized().toRotationMatrix() for q in quat]
    np.testing.assert_array_equal(s.object_error, [r.position for r in refs] - np.asarray(result["object_position"]))
    e_rot = np.array([pin.log3(r.rotation @ R.T) for r, R in zip(refs, rots)])
    np.testing.assert_allclose(s.object_rotation_error, e_rot, rtol=0.0, atol=8 * EPS)
    ee = _per_tick_ee(result, list(task.scene.robots))
    for i, g in enumerate(task.scene.grasps):
        off = metrics.ee_offset(g).translation
        want = [np.linalg.norm(r.position + r.rotation @ off - p) for r, p in zip(refs, ee[i])]
        np.testing.assert_allclose(s.ee_error[:, i], want, rtol=1e-12, atol=1e-15)
    # the internal forces from the grasp map tick by tick (GraspMap.update, shift_wrench and project)
    gmap = GraspMap(list(task.scene.grasps))
    pos = np.asarray(result["object_position"])
    f_int, n_int = [], []
    for k in range(t.shape[0]):
        gm = gmap.update(pin.SE3(rots[k], pos[k]))
        comps = []
        for i in range(task.n_arms):
            w = shift_wrench(np.asarray(result[f"wrist_wrench{i}"])[k], ee[i][k], pos[k] + gm.levers[i])
            comps.append(gm.bases[i].T @ w)
        x = gm.project(np.concatenate(comps))
        f_int.append(np.linalg.norm(np.concatenate([x[sl][:3] for sl in gmap.slices])))  # each grasp's force rows
        n_int.append(np.linalg.norm(np.concatenate([x[sl][3:] for sl in gmap.slices])))
    scale = max(float(np.max(np.abs(np.asarray(result[f"wrist_wrench{i}"])))) for i in range(task.n_arms))
    assert scale > 1.0 and max(f_int) > 1e-6
    np.testing.assert_allclose(s.internal_force, f_int, rtol=0.0, atol=1e-12 * scale)
    np.testing.assert_allclose(s.internal_moment, n_int, rtol=0.0, atol=1e-12 * scale)
