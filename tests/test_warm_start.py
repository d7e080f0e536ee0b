"""The public warm start (mic_pin.core.warm_start) on an analytic fixed point, and the plant's use of it."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.control import ControlOutput, Measurement
from mic_pin.core.warm_start import stack_torques, warm_start
from mic_pin.exceptions import InvalidInputError, NotPositiveError


class _Linear:
    """tau = a + k * (measured wrench x); the 'plant' measures x = c * applied tau: fixed point a / (1 - k c)."""

    def __init__(self, a: float, k: float) -> None:
        self.a, self.k, self.resets = a, k, 0

    def reset(self) -> None:
        self.resets += 1

    def compute(self, m: Measurement) -> ControlOutput:
        return ControlOutput(tau=[np.array([self.a + self.k * m.wrist_wrenches[0][0]])])


def _plant(c: float) -> tuple[list[float], object, object]:
    applied = [0.0]

    def measure() -> Measurement:
        w = np.array([c * applied[0], 0, 0, 0, 0, 0])
        return Measurement(0.0, [np.zeros(1)], [np.zeros(1)], pin.SE3.Identity(), np.zeros(6), [w])

    def apply(tau: np.ndarray) -> None:
        applied[0] = float(tau[0])

    return applied, measure, apply


def test_warm_start_finds_the_analytic_fixed_point() -> None:
    a, k, c = 2.0, 0.5, -0.8  # contraction |k c| = 0.4
    ctl = _Linear(a, k)
    applied, measure, apply = _plant(c)
    ws = warm_start(ctl, measure, apply, np.zeros(1))  # type: ignore[arg-type]
    assert ws.converged
    assert ws.command[0] == pytest.approx(a / (1 - k * c), rel=1e-9)
    assert applied[0] == ws.command[0]
    assert ctl.resets == ws.iterations
    # the error shrinks by |k c| per iteration: about log(1e-9 / a*) / log(0.4) iterations
    assert abs(ws.iterations - math.log(1e-9) / math.log(0.4)) <= 3
    capped = warm_start(_Linear(a, k), *_plant(c)[1:], np.zeros(1), max_iter=2)  # type: ignore[arg-type]
    assert capped.iterations == 2 and not capped.converged and capped.last_change > 0


def test_stack_torques() -> None:
    out = ControlOutput(tau=[np.array([1.0, 2.0]), np.array([[3.0]])])
    np.testing.assert_array_equal(stack_torques(out), [1.0, 2.0, 3.0])


def test_warm_start_bad_input() -> None:
    _, measure, apply = _plant(0.1)
    with pytest.raises(NotPositiveError, match="max_iter"):
        warm_start(_Linear(1, 0), measure, apply, np.zeros(1), max_iter=0)  # type: ignore[arg-type]
    with pytest.raises(NotPositiveError, match="rtol"):
        warm_start(_Linear(1, 0), measure, apply, np.zeros(1), rtol=0.0)  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="finite"):
        warm_start(_Linear(1, 0), measure, apply, np.array([np.nan]))  # type: ignore[arg-type]


def test_simulator_warm_start_removes_the_phantom_first_tick() -> None:
    """The plant's warm start is this function: the first tick's command is the fixed point, no spike."""
    from mic_pin.scenarios.task import run_task
    from mic_pin.scenarios.wall_tasks import two_panda_wall_task

    task = two_panda_wall_task(duration=0.01)
    # the unfiltered estimator shows the phantom whole (the library's default low-pass only spreads it over 50 ms)
    cold = run_task(task, "oic", warm_start=False, estimator="commanded").result
    warm = run_task(task, "oic", warm_start=True, estimator="commanded").result
    info = warm.metadata["simulation"]["warm_start"]
    assert info["iterations"] >= 2 and info["last_change"] < 1e-6
    # warm: the first change of command is the motion's own (as the next one); cold: a spike
    jump = [float(np.max(np.abs(r["tau_cmd0"][1] - r["tau_cmd0"][0]))) for r in (cold, warm)]
    after = float(np.max(np.abs(warm["tau_cmd0"][2] - warm["tau_cmd0"][1])))
    assert jump[1] < 0.05 * jump[0] and jump[1] < 1.5 * after
