"""Gain helpers: k_d from a damping ratio, (32) and MIC's rigid-image ratios (analytic values)."""

import math
import warnings

import numpy as np
import pytest

from mic_pin.exceptions import GainWarning, InvalidInputError
from mic_pin.scenarios import default_gains
from mic_pin.scenarios.gains import (
    check_gains,
    damping_from_ratio,
    damping_ratio,
    impedance_gains,
    natural_frequency,
)


def test_damping_from_ratio_analytic() -> None:
    # k = 400 N/m, m = 5 kg: critical damping 2 sqrt(2000) = 89.44 N s/m
    kd = damping_from_ratio(400.0, 5.0, 1.0)
    assert kd.shape == (1,)
    assert kd[0] == pytest.approx(2.0 * math.sqrt(2000.0), rel=1e-15)
    kd = damping_from_ratio([400.0, 40.0], [5.0, 0.5], [0.5, 2.0])
    np.testing.assert_allclose(kd, [math.sqrt(2000.0), 4.0 * math.sqrt(20.0)], rtol=1e-15)


def test_ratio_and_frequency_invert_the_helper() -> None:
    kp, m = np.array([400.0, 400.0, 400.0, 40.0, 40.0, 40.0]), np.array([5.0, 5.0, 5.0, 0.5, 0.5, 0.5])
    kd = damping_from_ratio(kp, m, 0.7)
    np.testing.assert_allclose(damping_ratio(kd, kp, m), 0.7, rtol=1e-14)
    np.testing.assert_allclose(natural_frequency(kp, m), math.sqrt(80.0), rtol=1e-15)


def test_negative_inputs_rejected() -> None:
    with pytest.raises(InvalidInputError):
        damping_from_ratio(-1.0, 1.0)
    with pytest.raises(InvalidInputError):
        damping_from_ratio(1.0, 1.0, float("nan"))


def test_default_gains_pass_both_checks() -> None:
    g = default_gains()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        c = check_gains(g.M_des, g.k_d, g.k_p)
    assert c.ok and c.condition_32 and c.rigid_image and not c.problems
    np.testing.assert_allclose(c.damping_ratio, 200.0 / (2.0 * math.sqrt(2000.0)), rtol=1e-14)  # sqrt(5)


def test_broken_rigid_image_warns() -> None:
    m = [5.0, 5.0, 5.0, 0.5, 0.5, 0.5]
    kp = [400.0, 400.0, 400.0, 80.0, 80.0, 80.0]  # angular k_p / m = 160 vs linear 80
    kd = damping_from_ratio(kp, m, 1.0)
    with pytest.warns(GainWarning, match="rigid image"):
        c = check_gains(m, kd, kp)
    assert c.condition_32 and not c.rigid_image and not c.ok
    with pytest.raises(InvalidInputError, match="rigid image"):
        check_gains(m, kd, kp, strict=True)


def test_condition_32_warns() -> None:
    with pytest.warns(GainWarning, match=r"\(32\)"):
        c = check_gains([1.0, 1.0], [1.0, 0.0], [1.0, 1.0])
    assert not c.condition_32 and not c.rigid_image
    with pytest.raises(InvalidInputError):
        check_gains([1.0], [1.0, 2.0], [1.0])


def test_impedance_gains_builds_and_checks() -> None:
    g = impedance_gains([400.0] * 3 + [40.0] * 3, [5.0] * 3 + [0.5] * 3, zeta=1.0)
    np.testing.assert_allclose(np.diag(g.k_d)[:3], 2.0 * math.sqrt(2000.0), rtol=1e-15)
    np.testing.assert_allclose(np.diag(g.k_d)[3:], 2.0 * math.sqrt(20.0), rtol=1e-15)
    with pytest.warns(GainWarning):
        impedance_gains([400.0] * 6, [5.0] * 3 + [0.5] * 3)
