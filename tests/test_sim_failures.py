"""A failing controller ends a run with ControllerFailureError and its partial record; settings that overflow."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.control import ControlOutput, Measurement
from mic_pin.exceptions import (
    ControllerError,
    ControllerFailureError,
    InvalidInputError,
    NotPositiveError,
    ShapeError,
    SimulationError,
)
from mic_pin.scenarios import run_task, two_panda_wall_task
from mic_pin.scenarios.scenes import example2_scene
from mic_pin.sim import SimResult, Simulator, State, solve_grasp_configuration
from tests.sim_helpers import JointPD

GOOD_TICKS = 5  # the controller fails on the tick after these
DT = 1e-3


@pytest.fixture(scope="module")
def ex2():  # type: ignore[no-untyped-def]
    setup = example2_scene()
    target = solve_grasp_configuration(
        setup.scene, pin.SE3(np.eye(3), np.array([1.0, 0.5, 0.0])), q_guess=setup.state.q
    )
    return setup, target


class _FailsLater(JointPD):
    """A joint PD that, from tick GOOD_TICKS on, returns ``bad()`` (or raises what ``bad`` raises)."""

    def __init__(self, target: State, bad: Callable[[], Any]) -> None:
        super().__init__(target.q, 50.0, 5.0)
        self.bad = bad

    def compute(self, m: Measurement) -> ControlOutput:
        out = super().compute(m)
        return self.bad() if self.calls > GOOD_TICKS else out


def _raise(exc: Exception) -> Callable[[], Any]:
    def bad() -> Any:
        raise exc

    return bad


def _out(tau: Any, diagnostics: Any = None) -> Callable[[], Any]:
    return lambda: ControlOutput(tau=tau, diagnostics={} if diagnostics is None else diagnostics)


_Z = np.zeros(2)
CASES: dict[str, tuple[Callable[[], Any], type[Exception], str]] = {
    "raises RuntimeError": (_raise(RuntimeError("driver lost")), RuntimeError, "driver lost"),
    "raises ControllerError": (_raise(ControllerError("no torque")), ControllerError, "no torque"),
    "returns no ControlOutput": (lambda: [_Z, _Z], InvalidInputError, "must return a ControlOutput"),
    "tau None": (_out(None), InvalidInputError, "ControlOutput.tau must be a list"),
    "tau a string": (_out("ab"), InvalidInputError, "ControlOutput.tau must be a list"),
    "one arm missing": (_out([_Z]), ShapeError, r"ControlOutput.tau \(arms\)"),
    "three arms": (_out([_Z, _Z, _Z]), ShapeError, r"ControlOutput.tau \(arms\)"),
    "wrong length": (_out([_Z, np.zeros(3)]), ShapeError, r"ControlOutput.tau\[1\] must have shape \(2,\)"),
    "column vectors": (_out([np.zeros((2, 1))] * 2), ShapeError, r"ControlOutput.tau\[0\]"),
    "ragged": (_out([[0.0, [1.0]], _Z]), InvalidInputError, r"ControlOutput.tau\[0\] must be a real vector"),
    "strings": (_out([np.array(["1", "2"]), _Z]), InvalidInputError, r"tau\[0\] must hold real numbers"),
    "complex": (_out([_Z + 1j, _Z]), InvalidInputError, r"tau\[0\] must hold real numbers"),
    "NaN torque": (_out([_Z, np.array([np.nan, 0.0])]), ControllerError, "non-finite torques"),
    "inf torque": (_out([np.array([0.0, -np.inf]), _Z]), ControllerError, "non-finite torques"),
    "diagnostics None": (lambda: ControlOutput([_Z, _Z], None), AttributeError, "no attribute 'items'"),  # type: ignore[arg-type]
    "diagnostic a string": (_out([_Z, _Z], {"error": "abc"}), ValueError, "could not convert"),
    "diagnostic reshaped": (_out([_Z, _Z], {"error": np.zeros(7)}), ShapeError, r"diagnostics\['error'\]"),
    "NaN diagnostic": (
        _out([_Z, _Z], {"error": np.array([0.0, np.nan, 0.0, 0.0]), "t": np.array(0.0)}),
        ControllerError,
        "diagnostic 'error' is not finite",
    ),
    "inf diagnostic": (_out([_Z, _Z], {"error": np.zeros(4), "t": np.array(np.inf)}), ControllerError, "'t' is not"),
    "NaN in a new diagnostic": (
        _out([_Z, _Z], {"error": np.zeros(4), "t": np.array(0.0), "extra": np.array([np.nan])}),
        ControllerError,
        "diagnostic 'extra' is not finite",
    ),
    "NaN diagnostic, another missing": (
        _out([_Z, _Z], {"error": np.full(4, -np.inf)}),
        ControllerError,
        "diagnostic 'error' is not finite",
    ),
}


@pytest.fixture(scope="module")
def reference_run(ex2) -> SimResult:  # type: ignore[no-untyped-def]
    """The same run with a controller that never fails."""
    setup, target = ex2
    return Simulator(setup.scene, dt=DT).run(JointPD(target.q, 50.0, 5.0), 0.02, setup.state)


@pytest.mark.parametrize("case", list(CASES))
def test_controller_failure_keeps_the_partial_record(ex2, reference_run: SimResult, case: str) -> None:  # type: ignore[no-untyped-def]
    """Every kind of controller failure: ControllerFailureError, cause kept, every good tick recorded unchanged."""
    setup, target = ex2
    bad, cause, match = CASES[case]
    with pytest.raises(ControllerFailureError, match=match) as info:
        Simulator(setup.scene, dt=DT).run(_FailsLater(target, bad), 0.02, setup.state)
    err = info.value
    assert isinstance(err, SimulationError)
    assert type(err.__cause__) is cause
    assert err.time == pytest.approx(GOOD_TICKS * DT, abs=1e-15)
    part = err.result
    assert isinstance(part, SimResult) and not part.completed
    assert "ControllerFailureError" in part.metadata["error"] and part.metadata["stopped_at"] == err.time
    assert len(part.t) == GOOD_TICKS and part.t[-1] == pytest.approx((GOOD_TICKS - 1) * DT, abs=1e-15)
    for name in part.keys():  # the good ticks exactly as in a run that never failed
        np.testing.assert_array_equal(part[name], reference_run[name][:GOOD_TICKS], err_msg=name)
    assert isinstance(err.last_state, State) and err.last_state.t == pytest.approx(err.time, abs=1e-15)


def test_a_huge_finite_torque_is_a_controller_failure(ex2) -> None:  # type: ignore[no-untyped-def]
    """Finite torques whose sum overflows are refused like non-finite ones (the sum is the fast check)."""
    setup, target = ex2
    bad = _out([np.full(2, 1e308), np.full(2, 1e308)])
    with pytest.warns(RuntimeWarning, match="overflow"), pytest.raises(ControllerFailureError) as info:
        Simulator(setup.scene, dt=DT).run(_FailsLater(target, bad), 0.02, setup.state)
    assert isinstance(info.value.__cause__, ControllerError) and len(info.value.result.t) == GOOD_TICKS


class _BadReset(JointPD):
    def reset(self) -> None:
        raise RuntimeError("cannot reset")


class _RaisesAlways(JointPD):
    def compute(self, m: Measurement) -> ControlOutput:
        raise ControllerError("nothing to command")


def test_reset_and_warm_start_failures_are_controller_failures(ex2) -> None:  # type: ignore[no-untyped-def]
    """A failing reset() or a failure in the warm start: ControllerFailureError at the start time, 0 ticks kept."""
    setup, target = ex2
    sim = Simulator(setup.scene, dt=DT)
    with pytest.raises(ControllerFailureError, match="failed in reset: RuntimeError: cannot reset") as info:
        sim.run(_BadReset(target.q, 1.0, 1.0), 0.01, setup.state)
    assert isinstance(info.value.__cause__, RuntimeError) and info.value.time == 0.0
    assert len(info.value.result.t) == 0
    with pytest.raises(ControllerFailureError, match="failed in warm start: compute") as info:
        sim.run(_RaisesAlways(target.q, 1.0, 1.0), 0.01, setup.state, warm_start=True)
    assert isinstance(info.value.__cause__, ControllerError) and info.value.time == 0.0
    assert len(info.value.result.t) == 0 and info.value.result.metadata["completed"] is False


def test_not_a_controller_is_an_input_error(ex2) -> None:  # type: ignore[no-untyped-def]
    setup, _ = ex2
    with pytest.raises(InvalidInputError, match=r"controller must have reset\(\) and compute"):
        Simulator(setup.scene).run("mic", 0.01, setup.state)  # type: ignore[arg-type]


class _Dies:
    """Zero torque (any arms), then ControllerError from tick GOOD_TICKS on."""

    def __init__(self) -> None:
        self.calls = 0

    def reset(self) -> None:
        self.calls = 0

    def compute(self, m: Measurement) -> ControlOutput:
        self.calls += 1
        if self.calls > GOOD_TICKS:
            raise ControllerError("estimator lost")
        return ControlOutput(tau=[np.zeros(v.shape[0]) for v in m.v])


def test_run_task_returns_a_failed_run_with_its_reason() -> None:
    """run_task keeps a controller failure as an incomplete run with the reason, like a divergence."""
    task = two_panda_wall_task(box_mass=2.5, depth=0.08, wall_gap=0.1, move_time=1.0, duration=2.0)
    r = run_task(task, _Dies(), duration=0.02, integrator="euler", warm_start=False)
    assert not r.metrics.completed and not r.metrics.stable and not r.result.completed
    assert r.metrics.error is not None and "ControllerFailureError" in r.metrics.error
    assert "ControllerError: estimator lost" in r.metrics.error
    assert len(r.result.t) == GOOD_TICKS and r.result.t[-1] == pytest.approx((GOOD_TICKS - 1) * 1e-3)


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"max_speed": 1e200}, InvalidInputError, "max_speed must be <= 1e"),
        ({"baumgarte": 1e200}, InvalidInputError, "baumgarte must be <= 1e"),
        ({"prox_max_iter": 1e300}, InvalidInputError, "prox_max_iter must be <= 2"),
        ({"prox_max_iter": float("inf")}, NotPositiveError, "prox_max_iter"),
        ({"prox_max_iter": "abc"}, NotPositiveError, "prox_max_iter"),
        ({"dt": 1e-300, "control_period": 1e300}, InvalidInputError, "integer multiple of dt"),
    ],
)
def test_settings_that_would_overflow_are_refused(
    ex2: Any, kwargs: dict[str, Any], exc: type[Exception], match: str
) -> None:
    setup, _ = ex2
    with pytest.raises(exc, match=match):
        Simulator(setup.scene, **kwargs)


def test_largest_settings_still_run_and_an_infinite_tick_count_is_refused(ex2) -> None:  # type: ignore[no-untyped-def]
    setup, _ = ex2
    res = Simulator(setup.scene, max_speed=1e150).run(None, 0.005, setup.state)
    assert res.completed and len(res.t) == 6
    with pytest.raises(InvalidInputError, match="ticks is not finite"):
        Simulator(setup.scene, dt=1e-300).run(None, 1e10, setup.state)


class _ChangingDiagnostics(JointPD):
    """Drops the diagnostic ``t`` after two ticks and adds ``extra`` from the fourth on."""

    def compute(self, m: Measurement) -> ControlOutput:
        out = super().compute(m)
        if self.calls > 2:
            del out.diagnostics["t"]
        if self.calls > 3:
            out.diagnostics["extra"] = np.array([1.0, float(self.calls)])
        return out


def test_diagnostics_that_come_and_go_are_nan_where_absent(ex2) -> None:  # type: ignore[no-untyped-def]
    """A diagnostic missing at a tick, or first given later, is recorded as NaN at the ticks without it."""
    setup, target = ex2
    res = Simulator(setup.scene, dt=DT).run(_ChangingDiagnostics(target.q, 50.0, 5.0), 0.005, setup.state)
    np.testing.assert_array_equal(res["ctrl/t"][:2], res.t[:2])
    assert np.all(np.isnan(res["ctrl/t"][2:]))
    assert res["ctrl/extra"].shape == (6, 2) and np.all(np.isnan(res["ctrl/extra"][:3]))
    np.testing.assert_array_equal(res["ctrl/extra"][3:], [[1.0, 4.0], [1.0, 5.0], [1.0, 6.0]])
    assert np.all(np.isfinite(res["ctrl/error"])) and res["ctrl/error"].shape == (6, 4)
