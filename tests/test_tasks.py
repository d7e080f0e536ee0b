"""Cooperative tasks (mic_pin.scenarios): impedance predictions on real two-Panda runs, mismatch, metrics, errors."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from controllers import MIC, OIC, ImpedanceGains, PerArmImpedance
from mic_pin.core.control import ControlOutput, Measurement
from mic_pin.core.grasp import Grasp
from mic_pin.core.trajectory import Hold
from mic_pin.exceptions import InvalidInputError, NotPositiveError
from mic_pin.scenarios import (
    CooperativeTask,
    TaskRun,
    evaluate_run,
    internal_force_series,
    run_task,
    three_panda_wall_task,
    two_panda_wall_task,
    wall_push_goal,
)
from mic_pin.sim import SimResult

G_KP = 400.0


@pytest.fixture(scope="module")
def task() -> CooperativeTask:
    return two_panda_wall_task(box_mass=2.5, depth=0.08, wall_gap=0.1, move_time=1.0, duration=2.0)


@pytest.fixture(scope="module")
def runs(task: CooperativeTask) -> dict[str, TaskRun]:
    """MIC and per-arm impedance on the demo's two-Panda task (Euler steps, 1 kHz: ~2 s each)."""
    return {k: run_task(task, k, integrator="euler") for k in ("mic", "impedance")}


def test_factory_builds_each_controller_with_its_own_models(task: CooperativeTask) -> None:
    assert isinstance(task.make_controller("mic"), MIC)
    assert isinstance(task.make_controller("oic"), OIC)
    assert isinstance(task.make_controller("impedance"), PerArmImpedance)
    c = task.make_controller("mic", object_mass_scale=1.3)
    assert isinstance(c, MIC)
    assert c.object_model.payload.mass == pytest.approx(1.3 * task.scene.payload.mass)
    np.testing.assert_allclose(c.object_model.payload.inertia, 1.3 * task.scene.payload.inertia)
    assert task.scene.payload.mass == 2.5  # the plant keeps the truth
    a = task.make_controller("oic", arm_mass_scale=0.5)
    assert isinstance(a, OIC)
    m_true = sum(i.mass for i in list(task.scene.robots[0].model.inertias)[1:])  # moving bodies
    assert sum(i.mass for i in list(a.arms[0].model.inertias)[1:]) == pytest.approx(0.5 * m_true)


def test_mic_steady_contact_force_is_kp_times_depth_in_series_with_the_wall(
    runs: dict[str, TaskRun], task: CooperativeTask
) -> None:
    m = runs["mic"].metrics
    assert m.completed and m.stable
    assert m.t_contact is not None and 0.4 < m.t_contact < 0.7  # the 0.1 m gap closes about halfway
    # 4 corners of the front face touch, each 1e5 N/m: F = k_p K k_w / (k_p + K k_w) d
    expected = G_KP * 4e5 / (G_KP + 4e5) * 0.08
    assert task.predicted_steady_force("mic") == pytest.approx(expected, rel=1e-12)
    assert m.contact_force_steady == pytest.approx(expected, rel=2e-3)
    assert m.contact_force_spread < 0.5
    # the object stops where k_p e balances the force: e = d - F/(K k_w)
    assert m.object_error_final == pytest.approx(0.08 - expected / 4e5, rel=5e-3)
    assert m.contact_force_peak > 5 * expected  # an impact, not a soft landing


def test_per_arm_impedance_pushes_with_n_springs_in_parallel_and_sags(
    runs: dict[str, TaskRun], task: CooperativeTask
) -> None:
    m = runs["impedance"].metrics
    assert m.completed
    k = 2 * G_KP
    assert m.contact_force_steady == pytest.approx(k * 4e5 / (k + 4e5) * 0.08, rel=5e-3)
    # no object model: the weight is carried by the EE springs, the box sags towards m g / (n k_p)
    sag = runs["impedance"].series.object_error[-1, 2]
    assert 0.8 * 2.5 * 9.81 / k < sag < 1.05 * 2.5 * 9.81 / k


def test_mic_tracks_better_than_per_arm_impedance_in_free_motion(runs: dict[str, TaskRun]) -> None:
    mic, imp = runs["mic"].metrics, runs["impedance"].metrics
    assert mic.object_error_rms_free < 1e-3
    assert imp.object_error_rms_free > 5e-3
    assert mic.object_error_rms_free < 0.05 * imp.object_error_rms_free
    assert mic.ee_error_rms_free < 0.05 * imp.ee_error_rms_free


def test_nothing_is_nan(runs: dict[str, TaskRun]) -> None:
    for r in runs.values():
        for name, arr in r.result.series.items():
            assert np.all(np.isfinite(arr)), name
        for name, val in r.metrics.as_dict().items():
            if isinstance(val, float):
                assert np.isfinite(val), name


def test_stability_verdict_tolerates_noise_but_not_chatter_or_drift(
    runs: dict[str, TaskRun], task: CooperativeTask
) -> None:
    run = runs["mic"]
    assert evaluate_run(task, run.result, run.series).stable

    def with_contact(fc: np.ndarray) -> bool:
        series = dict(run.result.series)
        series["contact_force"] = fc
        res = SimResult(series=series, metadata=run.result.metadata)
        return evaluate_run(
            task, res, replace(run.series, contact_normal=fc[:, :3] @ task.scene.walls[0].normal)
        ).stable

    fc = np.array(run.result["contact_force"])
    rng = np.random.default_rng(7)
    noisy = fc.copy()
    noisy[:, 0] += rng.normal(0.0, 0.25, fc.shape[0])  # zero-mean ripple of 0.25 N on a 32 N contact
    assert with_contact(noisy)
    loud = fc.copy()
    loud[:, 0] += rng.normal(0.0, 2.0, fc.shape[0])  # 2 N: peak-to-peak beyond 10 % of the predicted force
    assert not with_contact(loud)
    chatter = fc.copy()
    chatter[-100::20] = 0.0  # the contact opens every 20 ms in the last 0.3 s
    assert not with_contact(chatter)
    drift = fc.copy()
    drift[-300:, 0] *= np.linspace(1.0, 1.3, 300)  # still pressing harder at the end
    assert not with_contact(drift)


def test_wrong_object_mass_makes_mic_sag_by_the_weight_error_over_kp() -> None:
    """Holding still with the model's mass 1.3x the truth: the estimator reads the weight error as a contact force
    (F_c_hat = F_c + (m_hat - m)(a - g)) and the impedance yields to it: e_z -> -(0.3 m g) / k_p."""
    base = two_panda_wall_task(box_mass=2.5)
    kp = 2000.0
    gains = ImpedanceGains(
        M_des=np.diag([5.0] * 3 + [0.5] * 3),
        k_d=np.diag([400.0] * 3 + [40.0] * 3),
        k_p=np.diag([kp] * 3 + [kp / 10] * 3),
    )
    hold = CooperativeTask(
        "hold", base.scene, base.initial_state, Hold(base.initial_state.object_pose), gains=gains, duration=1.2
    )
    sag = {}
    for s in (1.0, 1.3):
        r = run_task(hold, "mic", object_mass_scale=s, integrator="euler")
        assert r.metrics.completed and r.metrics.t_contact is None
        sag[s] = r.series.object_error[-1, 2]
    assert abs(sag[1.0]) < 1e-5
    assert sag[1.3] == pytest.approx(-0.3 * 2.5 * 9.81 / kp, rel=0.02)


def test_three_pandas_hold_the_box_on_its_reference() -> None:
    t3 = three_panda_wall_task(duration=0.3)
    assert t3.n_arms == 3
    r = run_task(t3, "mic", integrator="euler")
    assert r.metrics.completed
    assert r.metrics.object_error_rms < 1e-3 and r.metrics.ee_error_rms < 1e-3
    # the IK start closes all three rigid grasps
    for robot, g, q in zip(t3.scene.robots, t3.scene.grasps, t3.initial_state.q):
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, q)
        target = t3.initial_state.object_pose * g.placement
        assert np.linalg.norm(pin.log6(target.inverse() * data.oMf[robot.ee_frame_id]).vector) < 1e-8


def test_wall_push_goal_puts_the_leading_point_depth_beyond_the_wall(task: CooperativeTask) -> None:
    wall = task.scene.walls[0]
    pts = np.asarray(task.scene.contact_points)
    start = pin.SE3(pin.utils.rotate("z", 0.2), np.array([0.3, 0.1, 0.4]))
    goal = wall_push_goal(start, wall, pts, 0.05)
    world = goal.translation + pts @ goal.rotation.T
    assert np.max((wall.point - world) @ wall.normal) == pytest.approx(0.05, abs=1e-12)
    np.testing.assert_allclose(goal.rotation, start.rotation)
    with pytest.raises(InvalidInputError, match="contact points"):
        wall_push_goal(start, wall, np.zeros((0, 3)), 0.05)


def _fake_result(wrenches: list[np.ndarray], ee: list[np.ndarray]) -> SimResult:
    T = 2
    s = {
        "t": np.arange(T, dtype=float),
        "object_position": np.zeros((T, 3)),
        "object_quaternion": np.tile([0.0, 0.0, 0.0, 1.0], (T, 1)),
    }
    for i, w in enumerate(wrenches):
        s[f"wrist_wrench{i}"] = np.tile(w, (T, 1))
    return SimResult(series=s)


def test_internal_force_of_a_squeeze_and_of_a_shared_load() -> None:
    grasps = [
        Grasp(arm=0, placement=pin.SE3(np.eye(3), np.array([0.0, -0.1, 0.0]))),
        Grasp(arm=1, placement=pin.SE3(np.eye(3), np.array([0.0, 0.1, 0.0]))),
    ]
    ee = [np.tile([0.0, -0.1, 0.0], (2, 1)), np.tile([0.0, 0.1, 0.0], (2, 1))]
    s = 7.0
    squeeze = _fake_result([np.array([0.0, s, 0, 0, 0, 0]), np.array([0.0, -s, 0, 0, 0, 0])], ee)
    f, n = internal_force_series(grasps, squeeze, ee)
    np.testing.assert_allclose(f, np.sqrt(2) * s, rtol=1e-12)
    np.testing.assert_allclose(n, 0.0, atol=1e-12)
    shared = _fake_result([np.array([3.0, 0, 12.0, 0, 0, 0]), np.array([3.0, 0, 12.0, 0, 0, 0])], ee)
    f, n = internal_force_series(grasps, shared, ee)
    np.testing.assert_allclose(f, 0.0, atol=1e-12)
    np.testing.assert_allclose(n, 0.0, atol=1e-12)
    # a wrench measured at an EE origin 5 cm off its grasp point is moved there first: still a pure squeeze
    ee_off = [ee[0] + [0.0, 0.0, 0.05], ee[1] + [0.0, 0.0, 0.05]]
    f, n = internal_force_series(grasps, squeeze, ee_off)
    np.testing.assert_allclose(f, np.sqrt(2) * s, rtol=1e-12)


class _NaNController:
    def reset(self) -> None:
        pass

    def compute(self, measurement: Measurement) -> ControlOutput:
        return ControlOutput(tau=[np.full(q.shape[0], np.nan) for q in measurement.v])


def test_a_diverging_run_is_reported_not_raised(task: CooperativeTask) -> None:
    r = run_task(task, _NaNController(), duration=0.05, integrator="euler")
    assert not r.metrics.completed and not r.metrics.stable
    assert r.metrics.error is not None and "ControllerFailureError" in r.metrics.error
    assert "non-finite torques" in r.metrics.error and len(r.result.t) == 0  # failed in the warm start
    assert r.label == "_NaNController"


def test_unknown_controller_kind(task: CooperativeTask) -> None:
    with pytest.raises(InvalidInputError, match="unknown controller kind 'pid'"):
        task.make_controller("pid")


def test_non_positive_mass_scale(task: CooperativeTask) -> None:
    with pytest.raises(NotPositiveError, match="object_mass_scale"):
        task.make_controller("mic", object_mass_scale=0.0)


def test_trajectory_without_sample(task: CooperativeTask) -> None:
    with pytest.raises(InvalidInputError, match="sample"):
        CooperativeTask("bad", task.scene, task.initial_state, object())  # type: ignore[arg-type]


def test_gains_must_have_six_rows(task: CooperativeTask) -> None:
    g3 = ImpedanceGains(M_des=np.ones(3), k_d=np.ones(3), k_p=np.ones(3))
    with pytest.raises(InvalidInputError, match="6 rows"):
        CooperativeTask("bad", task.scene, task.initial_state, task.trajectory, gains=g3)


def test_initial_state_must_match_the_arms(task: CooperativeTask) -> None:
    st = task.initial_state.copy()
    st.q = st.q[:1]
    with pytest.raises(InvalidInputError, match="initial_state holds 1 arms"):
        CooperativeTask("bad", task.scene, st, task.trajectory)


@pytest.mark.parametrize("kind", ["mic", "impedance"])
def test_run_task_warm_starts_the_plant(task: CooperativeTask, kind: str) -> None:
    """By default the first tick measures the wrist wrenches of a running controller: nothing squeezes, and under
    MIC (which models the box) each hand carries m g / 2 up; ``warm_start=False`` shows the limp-arm start (an
    11 N internal force). Per-arm impedance with M_d itself (its default bound on the apparent inertia by the arm's
    own couples the sag into a 2 N squeeze at t = 0, a property of the law, not of the warm start)."""
    kw: dict[str, Any] = {"apparent_inertia": "desired"} if kind == "impedance" else {}
    warm = run_task(task, kind, duration=0.005, integrator="euler", **kw)
    cold = run_task(task, kind, duration=0.005, integrator="euler", warm_start=False, **kw)
    assert warm.result.metadata["simulation"]["warm_start"]["iterations"] >= 2
    assert cold.result.metadata["simulation"]["warm_start"] is None
    assert warm.series.internal_force[0] < 0.05 < 5.0 < cold.series.internal_force[0]
    if kind == "mic":
        half_weight = 0.5 * task.scene.payload.mass * 9.81
        for i in range(2):
            np.testing.assert_allclose(warm.result[f"wrist_wrench{i}"][0, 2], half_weight, rtol=1e-3)
