"""Contact against stiff walls: the chatter verdict, the filtered default estimators, a coarse stability map."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from controllers import PerArmImpedance
from mic_pin.core.arm import Arm
from mic_pin.core.control import Measurement
from mic_pin.core.estimation import (
    DEFAULT_FILTER_TIME_CONSTANT,
    CommandedAccelerationEstimator,
    VelocityDifferenceEstimator,
    make_estimator,
)
from mic_pin.core.events import RunEvent
from mic_pin.core.grasp import Grasp
from mic_pin.core.robots import load_robot
from mic_pin.core.trajectory import Hold
from mic_pin.exceptions import InvalidInputError, RunWarning
from mic_pin.scenarios import (
    ChatterThresholds,
    CooperativeTask,
    chatter_verdict,
    default_gains,
    evaluate_run,
    mixed_arm_bar_task,
    run_task,
    two_panda_wall_task,
    warm_start_event,
)
from mic_pin.sim import SimResult
from mic_pin.studies.stability_map import (
    DEFAULT_ESTIMATORS,
    MapPoint,
    boundary,
    map_table_markdown,
    plant_step,
    run_map_point,
)

DT = 1e-3
T = np.arange(0.0, 1.2, DT)
STEADY = T >= T[-1] - 0.3


def _verdict(fn: np.ndarray, predicted: float | None = 32.0) -> tuple[str, ...]:
    return chatter_verdict(fn > 1.0, STEADY, fn, predicted).reasons


def _settled(bounces: int = 0) -> np.ndarray:
    """Contact from 0.3 s, ``bounces`` openings of 5 ms right after it, then a constant 32 N."""
    fn = np.where(T >= 0.3, 32.0, 0.0)
    for b in range(bounces):
        k = round((0.31 + 0.01 * b) / DT)
        fn[k : k + 5] = 0.0
    return fn


def test_a_settled_contact_passes_every_test() -> None:
    assert _verdict(_settled()) == ()
    v = chatter_verdict(_settled() > 1.0, STEADY, _settled(), 32.0)
    assert v.losses == 0 and v.losses_steady == 0 and v.fraction == 1.0 and v.spread_ratio == 0.0


def test_the_impact_may_bounce_a_few_times() -> None:
    fn = _settled(bounces=20)
    v = chatter_verdict(fn > 1.0, STEADY, fn, 32.0)
    assert v.losses == 20 and v.reasons == ()


def test_a_chatter_fails_losses_fraction_and_spread() -> None:
    fn = _settled()
    on = (np.arange(T.size) // 3) % 2 == 0  # opens every 3 ms from the first contact on
    fn[T >= 0.3] *= on[T >= 0.3]
    fn[T >= 0.3] *= 3.0  # hitting at 96 N, 0 N between the hits
    reasons = _verdict(fn)
    assert set(reasons) == {"contact_losses", "steady_contact_losses", "contact_fraction", "force_spread"}


def test_a_steady_window_without_contact_after_a_contact_is_a_chatter() -> None:
    """The old verdict counted a window that starts without contact as kept: a bounce-off passed."""
    fn = np.where((T >= 0.3) & (T < 0.5), 32.0, 0.0)
    assert "contact_fraction" in _verdict(fn)


def test_a_ringing_force_fails_the_spread_relative_to_the_prediction() -> None:
    fn = _settled() + np.where(T >= 0.3, 4.0 * np.sin(2 * np.pi * 30.0 * T), 0.0)  # 8 N peak-to-peak on 32 N
    assert _verdict(fn) == ("force_spread",)
    assert _verdict(fn, predicted=None) == ("force_spread",)  # against the steady mean
    loose = ChatterThresholds(max_spread_ratio=0.3)
    assert chatter_verdict(fn > 1.0, STEADY, fn, 32.0, loose).reasons == ()


def test_a_run_that_never_touches_passes() -> None:
    v = chatter_verdict(np.zeros(T.size, dtype=bool), STEADY, np.zeros(T.size), 32.0)
    assert v.reasons == () and v.losses == 0


def test_the_default_estimator_is_low_passed_and_a_named_one_is_not() -> None:
    est = make_estimator(None)
    assert isinstance(est, VelocityDifferenceEstimator)
    assert est.filter_time_constant == DEFAULT_FILTER_TIME_CONSTANT > 0.0
    assert make_estimator("velocity_difference").filter_time_constant == 0.0  # the paper's examples name theirs
    assert make_estimator("commanded", filter_time_constant=0.02).filter_time_constant == 0.02
    assert make_estimator(None, filter_time_constant=0.0).filter_time_constant == 0.0
    task = two_panda_wall_task()
    mic, oic = task.make_controller("mic"), task.make_controller("oic")
    assert isinstance(mic.estimator, VelocityDifferenceEstimator)  # type: ignore[attr-defined]
    assert isinstance(oic.estimator, CommandedAccelerationEstimator)  # type: ignore[attr-defined]
    for c in (mic, oic):
        assert c.estimator.filter_time_constant == DEFAULT_FILTER_TIME_CONSTANT  # type: ignore[attr-defined]


def test_plant_step_resolves_the_contact_mode() -> None:
    assert plant_step(1e5, 2.5, 4, 1e-3) == pytest.approx(1e-3 / math.ceil(1e-3 * math.sqrt(4e5 / 2.5) / 0.3))
    dt = plant_step(1e7, 2.5, 4, 1e-3)
    assert 1e-3 / dt == round(1e-3 / dt)  # an integer number of steps per control period
    assert dt * math.sqrt(4e7 / 2.5) <= 0.3 < (1e-3 / (round(1e-3 / dt) - 1)) * math.sqrt(4e7 / 2.5)


def _point(k: float, stable: bool, est: str = "raw") -> MapPoint:
    return MapPoint("mic", k, 200.0, est, 0.0, 1e-3, 1e-4, stable, not stable, "" if stable else "force_spread",
                    32.0, 32.0, 0.0, 500.0, 3, 0, False, 0.0, 1.0)  # fmt: skip


def test_boundary_names_the_last_settled_stiffness() -> None:
    pts = [_point(1e5, True), _point(1e6, True), _point(1e7, False)]
    pts += [_point(k, True, "default") for k in (1e5, 1e6, 1e7)]
    lines = boundary(pts)
    assert lines[0].endswith("settles up to 1e+06 N/m, chatters from 1e+07 N/m")
    assert lines[1].endswith("settles at every stiffness (100000-1e+07 N/m)")
    table = map_table_markdown(pts)
    assert table.count("\n") == 2 + len(pts) and "| MIC | raw | 1 | 1e+07 |" in table


def test_the_map_compares_mic_and_oic_only() -> None:
    with pytest.raises(InvalidInputError, match="'mic' and 'oic'"):
        run_map_point("impedance", 1e6, 200.0, DEFAULT_ESTIMATORS[0])


@pytest.fixture(scope="module")
def coarse_map() -> dict[str, MapPoint]:
    """The coarse map: MIC against a 1e6 N/m, 200 N s/m wall, raw and default estimate (a few seconds each)."""
    raw, default = DEFAULT_ESTIMATORS[0], DEFAULT_ESTIMATORS[-1]
    return {e.label: run_map_point("mic", 1e6, 200.0, e) for e in (raw, default)}


def test_the_raw_estimate_chatters_against_a_stiff_wall(coarse_map: dict[str, MapPoint]) -> None:
    p = coarse_map[DEFAULT_ESTIMATORS[0].label]
    assert not p.stable and p.chatter
    assert p.contact_force_spread > 0.5 * p.contact_force_predicted


def test_the_default_estimate_settles_on_the_prediction(coarse_map: dict[str, MapPoint]) -> None:
    p = coarse_map[DEFAULT_ESTIMATORS[-1].label]
    assert p.stable and not p.chatter and p.contact_losses_steady == 0
    assert p.contact_force_steady == pytest.approx(p.contact_force_predicted, rel=1e-3)
    assert p.contact_force_spread < 0.01 * p.contact_force_predicted


# ---------------------------------------------------------------------------------------------- per-arm impedance
def _feedback_matrix(kind: str) -> tuple[np.ndarray, np.ndarray]:
    """F with tau(w) - tau(0) = J^T F w for a UR10 at home (square J), and the arm's Lambda M_d^-1."""
    robot = load_robot("ur10", with_geometry=False)
    arm = Arm(robot)
    q, v = robot.q0.copy(), np.zeros(robot.model.nv)
    arm.update(q, v)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    pose = data.oMf[robot.ee_frame_id].copy()
    gains = default_gains()
    ctl = PerArmImpedance([Arm(robot)], [Grasp(0)], Hold(pose), gains, apparent_inertia=kind)

    def tau(w: np.ndarray) -> np.ndarray:
        ctl.reset()
        return ctl.compute(Measurement(0.0, [q], [v], pose, np.zeros(6), [w])).tau[0]

    base = tau(np.zeros(6))
    cols = [tau(10.0 * e) - base for e in np.eye(6)]
    F = np.linalg.solve(arm.J.T, np.column_stack(cols)) / 10.0
    return F, arm.Lambda @ np.linalg.inv(gains.M_des)


def test_desired_inertia_shaping_feeds_the_wrist_force_back_with_a_gain_beyond_one() -> None:
    F, LMinv = _feedback_matrix("desired")
    np.testing.assert_allclose(F, np.eye(6) - LMinv, atol=1e-8)
    assert np.min(np.linalg.eigvals(F).real) < -1.0  # the UR10 is heavier than M_d: the loop amplifies


def test_bounded_inertia_keeps_the_wrist_force_gain_within_zero_and_one() -> None:
    F, _ = _feedback_matrix("bounded")
    ev = np.linalg.eigvals(F)
    assert np.all(np.abs(ev.imag) < 1e-9)
    assert np.all(ev.real > -1e-9) and np.all(ev.real < 1.0)
    assert np.min(ev.real) < 1e-6  # where the arm is heavier than M_d, its own inertia: no force feedback


def test_unknown_apparent_inertia() -> None:
    arm = Arm(load_robot("ur5", with_geometry=False))
    with pytest.raises(InvalidInputError, match="'bounded', 'desired'"):
        PerArmImpedance([arm], [Grasp(0)], Hold(pin.SE3.Identity()), default_gains(), apparent_inertia="natural")


@pytest.fixture(scope="module")
def bar_task() -> CooperativeTask:
    return mixed_arm_bar_task(duration=1.2)


def test_per_arm_impedance_holds_three_different_arms_by_default(bar_task: CooperativeTask) -> None:
    """Panda + UR5 + UR10 on a 0.9 m bar, 6 cm and 25 deg: stable with the wrist force (it diverged before)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", RunWarning)
        run = run_task(bar_task, "impedance")
    m = run.metrics
    assert m.completed and not m.torque_saturated and m.warm_start_converged is True
    assert m.internal_force_peak < 20.0  # N (1.2 kN before)
    assert m.object_rotation_error_final < 1e-3  # rad, of a 25 deg turn
    # no object model: the bar's weight sags on the three EE springs in parallel, m g / (3 k_p)
    assert run.series.object_error[-1, 2] == pytest.approx(2.0 * 9.81 / (3 * 400.0), rel=0.1)


def test_a_warm_start_that_does_not_converge_warns_and_flags_the_run(bar_task: CooperativeTask) -> None:
    with pytest.warns(RunWarning, match="warm_start_not_converged"):
        run = run_task(bar_task, "impedance", duration=0.01, apparent_inertia="desired")
    assert run.metrics.warm_start_converged is False
    event = warm_start_event(run.result)
    assert event is not None and event.kind == "warm_start_not_converged" and event.value is not None
    assert event.value > 1.0  # N m still changing after 100 iterations


def test_a_recorded_warm_start_event_is_not_warned_twice(bar_task: CooperativeTask) -> None:
    """A plant that records the event itself: run_task reads it and leaves the warning to the plant's events."""
    run = run_task(bar_task, "mic", duration=0.005)
    assert run.metrics.warm_start_converged is True
    e = RunEvent(0.0, "warm_start_not_converged", "from the plant", value=3.0)
    res = SimResult(series=run.result.series, metadata=run.result.metadata, events=[e])
    assert warm_start_event(res) is e
    assert evaluate_run(bar_task, res).warm_start_converged is False


def test_the_stiffness_command_writes_its_map(tmp_path: Path) -> None:
    """A one-wall map through the command's writer: figure, table, CSV and metrics (4 runs at 1e5 N/m)."""
    from mic_pin.apps.cli import FILES
    from mic_pin.apps.stiffness import run_stiffness

    m = run_stiffness(tmp_path, fast=True, progress=False, stiffnesses=(1e5,), dampings=(2000.0,))
    assert {p.name for p in tmp_path.iterdir()} == set(FILES["stiffness"])
    assert m["runs"] == 4 and m["stable"] == 4  # MIC, OIC x raw, default: a soft, damped wall settles
    assert all("settles at every stiffness" in line for line in m["boundary"])
    rows = (tmp_path / "stability_map.csv").read_text().splitlines()
    assert len(rows) == 5 and rows[0].startswith("controller,wall_stiffness")


def test_through_compliant_wrists_oic_keeps_bouncing_where_mic_stays_on_the_wall() -> None:
    """The paper's Example-1 claim on 3-D arms: lightly damped wrists, 1.2 s (the steady window 0.9-1.2 s)."""
    from mic_pin.scenarios import compliant_wrist_wall_task

    task = compliant_wrist_wall_task(duration=1.2)
    mic, oic = (run_task(task, kind).metrics for kind in ("mic", "oic"))
    assert mic.contact_fraction_steady == 1.0 and mic.contact_losses_steady == 0
    assert oic.chatter and "contact_fraction" in oic.chatter_reasons  # it leaves the wall every cycle
    assert oic.contact_fraction_steady < 0.9
    assert mic.contact_force_spread < 0.1 * oic.contact_force_spread
