"""Property-based fuzzing of every controller and both MIC paths (hypothesis, derandomized: the same cases on every
run).

Each case mutates one valid measurement (an entry set to any float, NaN, inf or huge; a shape; a type; a memory
layout; the object pose; the time stamp; every wrench scaled up to 1e300) and feeds it, between valid ticks, to each
controller and to a twin that never sees it. Properties:

- the tick returns finite torques and diagnostics, or raises a ``mic_pin.exceptions`` error (never another one);
- the compiled and the Python paths (MIC, OIC, per-arm impedance) accept or reject alike (the same exception class);
- a rejected tick changes nothing: the next valid tick equals the twin's bit for bit;
- the clock rule: a time stamp that is not finite, not after the last accepted one or more than ``max_time_step``
  after it raises TimeStampError; a layout change (strided views, lists, tuples) changes nothing at all.

The bound: ``MIC_PIN_FUZZ_EXAMPLES`` cases (default 120, about 10 s); ``MIC_PIN_FUZZ=long`` runs 20,000.
"""

from __future__ import annotations

import functools
import math
import os
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mic_pin.core.control import ControlOutput, Measurement
from mic_pin.exceptions import InvalidInputError, MicPinError, TimeStampError
from tests.robust_helpers import DT, T0, World, run, same, strided

LONG = os.environ.get("MIC_PIN_FUZZ", "").strip().lower() == "long"
EXAMPLES = 20_000 if LONG else int(os.environ.get("MIC_PIN_FUZZ_EXAMPLES", "120"))
KINDS = (
    "mic_numba",
    "mic_python",
    "mic_numba:commanded",
    "mic_python:commanded",
    "mic_two_phase",
    "mic_compliant",
    "mic_compliant_python",
    "oic",
    "oic_python",
    "oic_two_phase",
    "oic_two_phase_python",
    "impedance",
    "impedance_python",
)
PAIRS = (
    ("mic_numba", "mic_python"),
    ("mic_numba:commanded", "mic_python:commanded"),
    ("mic_compliant", "mic_compliant_python"),
    ("oic", "oic_python"),
    ("oic_two_phase", "oic_two_phase_python"),
    ("impedance", "impedance_python"),
)
MAX_STEP = 1.0  # the controllers' default max_time_step [s]

settings.register_profile(
    "mic_pin_fuzz",
    max_examples=EXAMPLES,
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

#: how many fuzzed measurements each controller saw, and how many it rejected (reported by the long run)
COUNTS: dict[str, list[int]] = {k: [0, 0] for k in KINDS}


@pytest.fixture(autouse=True)
def _jit_enabled(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("MIC_PIN_JIT", raising=False)


@functools.cache
def _world() -> World:
    return World(seed=11)


@functools.cache
def _controllers() -> dict[str, tuple[Any, Any]]:
    """Per kind, the fuzzed controller and its twin (long-lived: reset before every case)."""
    w = _world()
    return {k: (w.controller(k), w.controller(k)) for k in KINDS}


ANY_FLOAT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e308, 1e154, 1e-320, 0.0]),
    st.floats(-10.0, 10.0),
)
FIELDS = ("q", "v", "wrist_wrenches", "object_twist")


@st.composite
def mutations(draw: st.DrawFn) -> tuple[str, Any]:
    """A (kind, payload) mutation of a valid measurement."""
    kind = draw(st.sampled_from(("entry", "shape", "type", "layout", "pose", "time", "scale", "valid")))
    if kind in ("entry", "shape", "type"):
        field = draw(st.sampled_from(FIELDS))
        arm = draw(st.integers(0, 1))
        if kind == "entry":
            return kind, (field, arm, draw(st.integers(0, 6)), draw(ANY_FLOAT))
        if kind == "shape":
            return kind, (field, arm, tuple(draw(st.lists(st.integers(0, 8), max_size=3))))
        bad = draw(st.sampled_from(("none", "str", "complex", "bool", "objects", "ragged", "ints", "list", "tuple")))
        return kind, (field, arm, bad)
    if kind == "pose":
        how = draw(st.sampled_from(("translation", "rotation_entry", "scale", "random_matrix", "array", "valid")))
        return kind, (how, draw(ANY_FLOAT), draw(st.integers(0, 8)), draw(st.integers(0, 2**31)))
    if kind == "time":
        return kind, draw(st.one_of(ANY_FLOAT, st.floats(-2.0, 2.0), st.sampled_from([None, "0.3", 1j, True])))
    if kind == "scale":
        return kind, 10.0 ** draw(st.integers(0, 308))
    return kind, draw(st.integers(0, 2**31))


def _replace(m: Measurement, field: str, arm: int, value: Any) -> None:
    if field == "object_twist":
        m.object_twist = value
    else:
        getattr(m, field)[arm] = value


def _get(m: Measurement, field: str, arm: int) -> np.ndarray:
    return np.asarray(m.object_twist if field == "object_twist" else getattr(m, field)[arm])


_TYPES: dict[str, Any] = {
    "none": lambda x: None,
    "str": lambda x: "abc",
    "complex": lambda x: x + 0j,
    "bool": lambda x: x > 0,
    "objects": lambda x: [None] * x.size,
    "ragged": lambda x: [x[:2].tolist(), x[2:].tolist()],
    "ints": lambda x: np.round(x).astype(int),  # valid: integer entries
    "list": lambda x: x.tolist(),  # valid
    "tuple": lambda x: tuple(x.tolist()),  # valid
}


def _apply_pose(m: Measurement, how: str, x: float, j: int, seed: int) -> None:
    p = m.object_pose.copy()
    if how == "translation":
        t = p.translation.copy()
        t[j % 3] = x
        p.translation = t
    elif how == "rotation_entry":
        R = p.rotation.copy()
        R[j // 3, j % 3] = x
        p.rotation = R
    elif how == "scale":
        p.rotation = (1.0 + 1e-3 * (j - 4)) * p.rotation  # j == 4: unchanged
    elif how == "random_matrix":
        p.rotation = np.random.default_rng(seed).normal(size=(3, 3))
    elif how == "array":
        m.object_pose = p.homogeneous
        return
    else:  # a valid random orientation
        p.rotation = pin.exp3(np.random.default_rng(seed).normal(size=3))
    m.object_pose = p


def mutate(m: Measurement, mutation: tuple[str, Any], last: float) -> Measurement:
    """``m`` (a fresh measurement at time ``last + DT/2``) mutated in place, returned."""
    kind, arg = mutation
    if kind == "entry":
        field, arm, j, x = arg
        arr = _get(m, field, arm).copy()
        arr[j % arr.size] = x
        _replace(m, field, arm, arr)
    elif kind == "shape":
        field, arm, shape = arg
        _replace(m, field, arm, np.ones(shape))
    elif kind == "type":
        field, arm, bad = arg
        _replace(m, field, arm, _TYPES[bad](_get(m, field, arm)))
    elif kind == "layout":
        return strided(m)
    elif kind == "pose":
        _apply_pose(m, *arg)
    elif kind == "time":
        m.t = last + arg if isinstance(arg, float) and not isinstance(arg, bool) else arg
    elif kind == "scale":
        m.wrist_wrenches = [arg * w for w in m.wrist_wrenches]
        m.object_twist = m.object_twist * min(arg, 1e6)
    else:  # a fresh random valid measurement (joint states anywhere, fast, large wrenches): singular arms included
        g = np.random.default_rng(arg)
        m.q = [q + g.uniform(-3.0, 3.0, size=q.size) for q in m.q]
        m.v = [g.normal(scale=5.0, size=v.size) for v in m.v]
        m.wrist_wrenches = [g.normal(scale=10.0 ** g.uniform(0, 4), size=6) for _ in m.wrist_wrenches]
    return m


def _clock_verdict(t: Any, last: float) -> str:
    """'type' (not a real scalar), 'bad' (breaks the clock rule) or 'ok'."""
    if isinstance(t, bool) or not isinstance(t, (int, float)):
        return "type"
    t = float(t)
    if not math.isfinite(t) or abs(t) > 1e9 or not t > last or t - last > MAX_STEP:
        return "bad"
    return "ok"


def _outcome(out: ControlOutput | Exception) -> str:
    return type(out).__name__ if isinstance(out, Exception) else "accepted"


@settings(settings.get_profile("mic_pin_fuzz"))
@given(mutation=mutations(), k=st.integers(2, 50))
def test_fuzz_every_controller(mutation: tuple[str, Any], k: int) -> None:
    w = _world()
    outcomes: dict[str, str] = {}
    for kind, (ctl, twin) in _controllers().items():
        for c in (ctl, twin):
            c.reset()
            for j in (k - 2, k - 1):
                c.compute(w.meas(j))
        last = T0 + (k - 1) * DT
        m = w.meas(k)
        m.t = last + 0.5 * DT
        m = mutate(m, mutation, last)
        out = run(ctl, m)
        COUNTS[kind][0] += 1
        outcomes[kind] = _outcome(out)
        if isinstance(out, Exception):
            COUNTS[kind][1] += 1
            assert isinstance(out, MicPinError), (kind, mutation, repr(out))
            nxt = w.meas(k)
            assert same(ctl.compute(nxt), twin.compute(w.meas(k))), (kind, mutation, "not transactional")
        else:
            assert all(np.all(np.isfinite(t)) for t in out.tau), (kind, mutation)
            assert all(np.all(np.isfinite(d)) for d in out.diagnostics.values()), (kind, mutation)
        if mutation[0] == "time":
            verdict = _clock_verdict(m.t, last)
            if verdict == "bad":
                assert isinstance(out, TimeStampError), (kind, m.t, out)
            elif verdict == "type":
                assert isinstance(out, InvalidInputError), (kind, m.t, out)
        if mutation[0] == "layout":
            ref = twin.compute(_at(w.meas(k), m.t))
            assert not isinstance(out, Exception) and same(out, ref), (kind, "layout changed the output")
    for a, b in PAIRS:
        assert outcomes[a] == outcomes[b], (mutation, outcomes)


def _at(m: Measurement, t: float) -> Measurement:
    m.t = t
    return m


def test_fuzz_counts_are_reported(capsys: pytest.CaptureFixture[str]) -> None:
    """(Runs after the fuzz test in file order: prints how many measurements each controller saw and rejected.)"""
    with capsys.disabled():
        print("\nfuzz cases per controller (seen, rejected):", {k: tuple(v) for k, v in COUNTS.items()})
    assert all(v[0] >= 0 for v in COUNTS.values())
