"""Contact-force estimators (Appendix A) recover a known contact force on a synthetic rigid-body motion."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.control import Measurement
from mic_pin.core.estimation import (
    CommandedAccelerationEstimator,
    ContactForceEstimator,
    ContactForceOracle,
    DesiredAccelerationEstimator,
    PoseDifferenceEstimator,
    VelocityDifferenceEstimator,
    make_estimator,
)
from mic_pin.core.payload import ObjectModel, Payload
from mic_pin.exceptions import InvalidInputError, NonFiniteError

PAYLOAD = Payload(mass=2.0, inertia=np.array([[0.2, 0.01, 0.0], [0.01, 0.35, 0.02], [0.0, 0.02, 0.3]]))
AXIS = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])


def _motion(t: float) -> tuple[pin.SE3, np.ndarray, np.ndarray]:
    """An analytic motion: p(t) polynomial, rotation about a fixed axis with angle 0.4 t + 0.3 t^2."""
    p = np.array([0.1 * t + 0.2 * t**2, -0.3 * t**3, 0.5 * np.sin(t)])
    v = np.array([0.1 + 0.4 * t, -0.9 * t**2, 0.5 * np.cos(t)])
    a = np.array([0.4, -1.8 * t, -0.5 * np.sin(t)])
    th, thd, thdd = 0.4 * t + 0.3 * t**2, 0.4 + 0.6 * t, 0.6
    return (pin.SE3(pin.exp3(th * AXIS), p), np.concatenate([v, thd * AXIS]), np.concatenate([a, thdd * AXIS]))


def _contact(t: float) -> np.ndarray:
    return np.array([-5.0 * t, 2.0, 1.0 - t, 0.3, -0.2 * t, 0.1])


def _run(estimator: ContactForceEstimator, coordinates: str, dt: float = 1e-3, t_end: float = 0.3) -> float:
    """Largest |F_c_hat - F_c| (physical wrench) once histories are filled; the EE wrench closes (A.1)."""
    obj = ObjectModel(PAYLOAD, coordinates=coordinates)  # type: ignore[arg-type]
    truth = ObjectModel(PAYLOAD, coordinates="angular")
    worst = 0.0
    for k, t in enumerate(np.arange(0.0, t_end, dt)):
        pose, twist, acc = _motion(t)
        truth.update(pose, twist)
        total = truth.M @ acc + truth.F_omega  # = F_c + F_o + G F_e
        ee = total - _contact(t) - truth.F_o
        obj.update(pose, twist)
        xdd = obj.error(pose.translation, pose.rotation, twist, acc).xdd_des  # exact acceleration, coordinates
        meas = Measurement(t=t, q=[], v=[], object_pose=pose, object_twist=twist, wrist_wrenches=[])
        est = estimator.estimate(t, obj, ee, xdd, meas)
        estimator.observe_command(xdd)
        if k >= 3:
            worst = max(worst, float(np.max(np.abs(obj.from_generalized(est) - _contact(t)))))
    return worst


@pytest.mark.parametrize("coordinates", ["angular", "euler"])
def test_exact_accelerations_recover_the_contact_force(coordinates: str) -> None:
    assert _run(DesiredAccelerationEstimator(), coordinates) < 1e-10
    assert _run(ContactForceOracle(lambda m: _contact(m.t)), coordinates) < 1e-12
    # the last command lags one tick: O(dt) error
    assert _run(CommandedAccelerationEstimator(), coordinates) < 2e-2


@pytest.mark.parametrize("coordinates", ["angular", "euler"])
def test_finite_differences_recover_the_contact_force(coordinates: str) -> None:
    # backward differences are first-order accurate: error ~ M x_ddd dt / 2 (here ~ mN)
    err_v = _run(VelocityDifferenceEstimator(), coordinates)
    err_p = _run(PoseDifferenceEstimator(), coordinates)
    assert err_v < 5e-3, err_v
    assert err_p < 1e-2, err_p
    # and they converge with the step
    assert _run(VelocityDifferenceEstimator(), coordinates, dt=1e-4) < 0.2 * err_v


def test_reset_forgets_history() -> None:
    est = VelocityDifferenceEstimator()
    _run(est, "angular", t_end=0.01)
    est.reset()
    obj = ObjectModel(PAYLOAD)
    pose, twist, _ = _motion(0.0)
    obj.update(pose, twist)
    est.estimate(0.0, obj, np.zeros(6), np.zeros(6))
    assert est.last_acceleration is not None
    np.testing.assert_allclose(est.last_acceleration, 0.0)  # first sample after reset: no difference yet


def test_filter_smooths_a_step() -> None:
    est = DesiredAccelerationEstimator(filter_time_constant=0.01)
    obj = ObjectModel(PAYLOAD, gravity=np.zeros(3))
    obj.update(pin.SE3.Identity(), np.zeros(6))
    est.estimate(0.0, obj, np.zeros(6), np.zeros(6))
    out = est.estimate(0.001, obj, -np.ones(6), np.zeros(6))  # a unit step in the contact force
    np.testing.assert_allclose(out, np.ones(6) * 0.001 / 0.011)


def test_unknown_estimator_name_raises() -> None:
    with pytest.raises(InvalidInputError, match="unknown estimator"):
        make_estimator("kalman")


def test_negative_filter_constant_raises() -> None:
    with pytest.raises(InvalidInputError, match="filter_time_constant"):
        VelocityDifferenceEstimator(filter_time_constant=-1.0)


def test_oracle_bad_output_raises() -> None:
    obj = ObjectModel(PAYLOAD)
    obj.update(pin.SE3.Identity(), np.zeros(6))
    meas = Measurement(t=0.0, q=[], v=[], object_pose=pin.SE3.Identity(), object_twist=np.zeros(6), wrist_wrenches=[])
    with pytest.raises(NonFiniteError, match="oracle"):
        ContactForceOracle(lambda m: np.full(6, np.nan)).estimate(0.0, obj, np.zeros(6), np.zeros(6), meas)
