"""Model inputs typed (issue 12, item 7): grasps, payloads, gains and the validation helpers reject what is not a
real, finite, well-formed value with a mic_pin exception, and huge finite values never become inf silently."""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from controllers import ImpedanceGains
from mic_pin.core.grasp import Grasp
from mic_pin.core.measurement_check import check_pose
from mic_pin.core.payload import Box, Payload
from mic_pin.exceptions import InvalidInputError, MicPinError, NonFiniteError, NotPositiveDefiniteError
from mic_pin.validation import as_matrix, as_real, as_spd, as_vector


def _pose(R: Any, p: Any = (0.0, 0.0, 0.0)) -> pin.SE3:
    out = pin.SE3.Identity()
    out.rotation = np.asarray(R, dtype=float)
    out.translation = np.asarray(p, dtype=float)
    return out


@pytest.mark.parametrize(
    ("kwargs", "exc", "text"),
    [
        ({"arm": "x"}, InvalidInputError, "Grasp.arm"),
        ({"arm": 1.5}, InvalidInputError, "Grasp.arm"),
        ({"arm": -1}, InvalidInputError, "Grasp.arm"),
        ({"arm": True}, InvalidInputError, "Grasp.arm"),
        ({"arm": 0, "placement": _pose(np.eye(3), [np.nan, 0.0, 0.0])}, NonFiniteError, "Grasp.placement"),
        ({"arm": 0, "placement": _pose(2.0 * np.eye(3))}, InvalidInputError, "orthonormal"),  # det 8
        ({"arm": 0, "placement": _pose(np.diag([1.0, 1.0, -1.0]))}, InvalidInputError, "orthonormal"),
        ({"arm": 0, "placement": "x"}, InvalidInputError, "placement"),
        ({"arm": 0, "kind": "compliant", "stiffness": "abc"}, InvalidInputError, "Grasp.stiffness"),
        ({"arm": 0, "kind": "compliant", "stiffness": [1.0, 2.0, 3.0 + 1j]}, InvalidInputError, "Grasp.stiffness"),
        ({"arm": 0, "free_length": [[0.0], [1.0, 2.0]]}, InvalidInputError, "Grasp.free_length"),
    ],
)
def test_grasp_rejects_bad_inputs(kwargs: dict[str, Any], exc: type[Exception], text: str) -> None:
    with pytest.raises(exc, match=text.replace(".", r"\.")):
        Grasp(**kwargs)


def test_grasp_accepts_integer_like_arms_and_proper_rotations() -> None:
    g = Grasp(np.int64(1), pin.SE3(pin.exp3(np.array([0.3, -0.2, 0.1])), np.ones(3)))  # type: ignore[arg-type]
    assert g.arm == 1
    assert check_pose(g.placement, "p") is g.placement


@pytest.mark.parametrize(
    ("build", "exc"),
    [
        (lambda: Payload(1.0, "abc"), InvalidInputError),  # type: ignore[arg-type]
        (lambda: Payload("abc", 1.0), MicPinError),  # type: ignore[arg-type]
        (lambda: Payload(1.0, [1.0, 2.0 + 1j, 3.0]), InvalidInputError),  # type: ignore[arg-type]
        (lambda: Payload(1.0, np.full((3, 3), 1e308)), NotPositiveDefiniteError),  # no inf: typed
        (lambda: Box("abc"), InvalidInputError),  # type: ignore[arg-type]
        (lambda: ImpedanceGains(np.eye(6), np.eye(6), "abc"), InvalidInputError),
        (lambda: ImpedanceGains(np.eye(6), np.eye(6), [[1.0], [1.0, 2.0]]), InvalidInputError),
        (lambda: ImpedanceGains(1e-300 * np.eye(6), np.eye(6), 1.7e308 * np.eye(6)), InvalidInputError),
    ],
)
def test_models_reject_bad_inputs_with_mic_pin_errors(build: Any, exc: type[Exception]) -> None:
    with pytest.raises(exc):
        build()


def test_as_spd_handles_the_whole_float_range() -> None:
    """Entries up to the largest float: the symmetric part never overflows; a huge SPD matrix stays finite."""
    big = np.diag([1.7e308, 1.0, 2.0])
    out = as_spd(big, 3, "K")
    assert np.all(np.isfinite(out)) and out[0, 0] == 1.7e308
    assert np.all(np.isfinite(Payload(1.0, big).inertia))
    with pytest.raises(NotPositiveDefiniteError):
        as_spd(np.full((6, 6), 1e308), 6, "K")  # rank 1 (and eigenvalues beyond the float range)
    a = np.random.default_rng(3).normal(size=(4, 4))
    spd = a @ a.T + np.eye(4)
    assert np.array_equal(as_spd(spd, 4, "K"), 0.5 * (spd + spd.T))  # the same numbers as before


@pytest.mark.parametrize("bad", [None, "abc", b"ab", [1.0, "x"], [[1.0], [2.0, 3.0]], [1j, 0.0], [True, False]])
def test_validation_helpers_type_their_errors(bad: Any) -> None:
    for fn in (lambda: as_vector(bad, None, "x"), lambda: as_matrix(bad, (2, 2), "x"), lambda: as_real(bad, "x")):
        with pytest.raises(InvalidInputError, match="x"):
            fn()
