"""The recorder's controller diagnostics: the one-concatenation path and the per-name path store the same values."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from mic_pin.exceptions import ControllerError, ShapeError
from mic_pin.sim import Simulator
from mic_pin.sim.recorder import Recorder
from tests.sim_helpers import planar_closed_chain


@pytest.fixture(scope="module")
def plant():  # type: ignore[no-untyped-def]
    scene, _ = planar_closed_chain()
    return Simulator(scene, dt=1e-3).plant


def _recorder(plant, n: int = 4) -> Recorder:  # type: ignore[no-untyped-def]
    return Recorder(n, plant, 0, False)


def test_vector_diagnostics_in_any_form_record_the_same_values(plant) -> None:  # type: ignore[no-untyped-def]
    """float64 vectors (the one-call path), float32, integers, lists and tuples (the per-name path): same rows."""
    rng = np.random.default_rng(0)
    a, b = rng.standard_normal(6), rng.standard_normal(1)
    forms: list[dict[str, Any]] = [
        {"a": a, "b": b},
        {"a": a.astype(np.float32), "b": b},
        {"a": a.tolist(), "b": tuple(b.tolist())},
        {"a": a, "b": np.array([3], dtype=np.int64)},
    ]
    rec = _recorder(plant, len(forms))
    for k, d in enumerate(forms):
        rec.diagnostics(k, d)
    assert rec._shapes == [(6,), (1,)]  # the one-call path is on for this layout
    s = rec.series(len(forms))
    np.testing.assert_array_equal(s["ctrl/a"][0], a)
    np.testing.assert_array_equal(s["ctrl/a"][1], a.astype(np.float32).astype(float))
    np.testing.assert_array_equal(s["ctrl/a"][2], a)
    np.testing.assert_array_equal(s["ctrl/b"][:3, 0], [b[0], b[0], b[0]])
    assert s["ctrl/b"][3, 0] == 3.0


def test_a_vector_diagnostic_of_the_same_total_size_but_another_split_is_refused(plant) -> None:  # type: ignore[no-untyped-def]
    """(6,) + (1,) then (5,) + (2,): the concatenation alone would fit the row; the shape check refuses it."""
    rec = _recorder(plant)
    rec.diagnostics(0, {"a": np.zeros(6), "b": np.zeros(1)})
    with pytest.raises(ShapeError, match=r"diagnostics\['a'\]"):
        rec.diagnostics(1, {"a": np.zeros(5), "b": np.zeros(2)})


def test_matrix_and_scalar_diagnostics_take_the_per_name_path(plant) -> None:  # type: ignore[no-untyped-def]
    """A (2, 3) diagnostic or a 0-d one turns the one-call path off; the values are recorded all the same."""
    rec = _recorder(plant)
    m = np.arange(6.0).reshape(2, 3)
    first: dict[str, Any] = {"m": m, "s": np.float64(2.5)}
    second: dict[str, Any] = {"m": 2 * m, "s": 1.0}
    rec.diagnostics(0, first)
    rec.diagnostics(1, second)
    assert rec._shapes is None
    s = rec.series(2)
    np.testing.assert_array_equal(s["ctrl/m"][1], 2 * m)
    assert s["ctrl/s"].tolist() == [2.5, 1.0]


def test_a_non_finite_vector_diagnostic_is_named(plant) -> None:  # type: ignore[no-untyped-def]
    rec = _recorder(plant)
    rec.diagnostics(0, {"a": np.zeros(6), "b": np.zeros(1)})
    with pytest.raises(ControllerError, match="'b'"):
        rec.diagnostics(1, {"a": np.zeros(6), "b": np.array([np.inf])})
