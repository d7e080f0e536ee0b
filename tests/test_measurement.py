"""The measurement contract (mic_pin.core.measurement_check) on every controller and both MIC paths: the
malformed-input matrix, memory layouts, the clock rule, transactional ticks and non-finite outputs."""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
import pytest

from mic_pin.core.measurement_check import MeasurementChecker
from mic_pin.exceptions import ControllerError, InvalidInputError, MicPinError, TimeStampError
from tests.robust_helpers import DT, HUGE, KINDS, MALFORMED, T0, World, malformed_tick, run, same, strided

BAD_AT = 3  # the malformed tick comes after three valid ones
AFTER = 3  # and is followed by three


@pytest.fixture(autouse=True)
def _jit_enabled(monkeypatch: pytest.MonkeyPatch) -> None:
    """The compiled path is under test: independent of a MIC_PIN_JIT=0 in the caller's environment."""
    monkeypatch.delenv("MIC_PIN_JIT", raising=False)


@functools.cache
def world() -> World:
    return World()


@functools.cache
def twin_outputs(kind: str) -> tuple[Any, ...]:
    """The valid ticks 0 .. BAD_AT + AFTER - 1 of a controller that never sees a bad one."""
    ctl = world().controller(kind)
    return tuple(ctl.compute(world().meas(k)) for k in range(BAD_AT + AFTER))


def _assert_transactional(kind: str, ctl: Any, first: list[Any]) -> None:
    """The ticks after the rejected one equal the twin's bit for bit (and so did those before it)."""
    twin = twin_outputs(kind)
    for k, out in enumerate(first):
        assert same(out, twin[k]), (kind, k)
    for k in range(BAD_AT, BAD_AT + AFTER):
        assert same(ctl.compute(world().meas(k)), twin[k]), (kind, "after", k)


@pytest.mark.parametrize("kind", KINDS)
def test_malformed_matrix(kind: str) -> None:
    """Each malformed measurement raises its typed error naming the field (and the arm) on every controller, and
    changes nothing: one controller sees every case between the same valid ticks."""
    w = world()
    ctl = w.controller(kind)
    first = [ctl.compute(w.meas(k)) for k in range(BAD_AT)]
    for name, edit, exc, text in MALFORMED:
        got = run(ctl, malformed_tick(w, BAD_AT, edit))
        assert isinstance(got, exc), (kind, name, got)
        assert text in str(got), (kind, name, str(got))
    _assert_transactional(kind, ctl, first)


@pytest.mark.parametrize("kind", KINDS)
def test_time_stamp_error_names_the_last_accepted_time(kind: str) -> None:
    w = world()
    ctl = w.controller(kind)
    for k in range(2):
        ctl.compute(w.meas(k))
    for t in (T0 + DT, T0, T0 + DT + 2.0, math.nan, math.inf):
        m = w.meas(2)
        m.t = t
        with pytest.raises(TimeStampError) as info:
            ctl.compute(m)
        assert info.value.last_time == T0 + DT
    ctl.reset()  # a new run may start anywhere
    ctl.compute(w.meas(0))


@pytest.mark.parametrize("kind", KINDS)
def test_non_finite_output_raises_naming_the_cause_and_changes_nothing(kind: str) -> None:
    """A NaN reference sample (the checker cannot see it) gives ControllerError naming it; later ticks unharmed."""
    w = world()
    ctl = w.controller(kind)
    first = [ctl.compute(w.meas(k)) for k in range(BAD_AT)]
    bad = malformed_tick(w, BAD_AT, lambda m: None)
    ctl.trajectory.bad.add(bad.t)
    with pytest.raises(ControllerError, match=r"trajectory.sample\(.*\) is not finite"):
        ctl.compute(bad)
    _assert_transactional(kind, ctl, first)


@pytest.mark.parametrize("kind", KINDS)
def test_huge_inputs_give_finite_torques_or_controller_error(kind: str) -> None:
    w = world()
    ctl = w.controller(kind)
    first = [ctl.compute(w.meas(k)) for k in range(BAD_AT)]
    for name, edit in HUGE:
        got = run(ctl, malformed_tick(w, BAD_AT, edit))
        if isinstance(got, Exception):
            assert isinstance(got, ControllerError), (kind, name, got)
            ctl.checker.last_time = T0 + (BAD_AT - 1) * DT  # (rejected: the clock did not move)
        else:
            assert all(np.all(np.isfinite(t)) for t in got.tau), (kind, name)
            assert all(np.all(np.isfinite(d)) for d in got.diagnostics.values()), (kind, name)
            ctl = w.controller(kind)  # accepted: its history moved, start a fresh one
            first = [ctl.compute(w.meas(k)) for k in range(BAD_AT)]
    _assert_transactional(kind, ctl, first)


def test_both_mic_paths_reject_alike() -> None:
    """The compiled and the Python MIC raise the same exception class, with the same message, on every case."""
    w = world()
    fast, ref = w.controller("mic_numba"), w.controller("mic_python")
    for k in range(BAD_AT):
        fast.compute(w.meas(k))
        ref.compute(w.meas(k))
    for name, edit, _, _ in MALFORMED:
        a, b = run(fast, malformed_tick(w, BAD_AT, edit)), run(ref, malformed_tick(w, BAD_AT, edit))
        assert type(a) is type(b), (name, a, b)
        assert str(a) == str(b), name


@pytest.mark.parametrize("kind", KINDS)
def test_any_memory_layout_gives_the_same_torques(kind: str) -> None:
    """Strided views, reversed-stride views, lists and tuples: the same output as contiguous arrays, bit for bit."""
    w = world()
    a, b = w.controller(kind), w.controller(kind)
    for k in range(3):
        assert same(a.compute(w.meas(k)), b.compute(strided(w.meas(k)))), k


def test_checker_rules_directly() -> None:
    ck = MeasurementChecker([2], [2], max_time_step=0.5)
    assert ck.time(1) == 1.0 and isinstance(ck.time(np.float32(0.25)), float)
    ck.accept(1.0)
    with pytest.raises(TimeStampError, match=r"max_time_step = 0\.5"):
        ck.time(1.6)
    assert ck.time(1.5) == 1.5
    ck.reset()
    assert ck.time(-3.0) == -3.0
    with pytest.raises(InvalidInputError, match="max_time_step"):
        MeasurementChecker([2], [2], max_time_step=0.0)
    with pytest.raises(InvalidInputError, match="max_time_step"):
        MeasurementChecker([2], [2], max_time_step="x")  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="not a Measurement"):
        ck.check(None)
    assert issubclass(TimeStampError, MicPinError) and issubclass(TimeStampError, ValueError)
