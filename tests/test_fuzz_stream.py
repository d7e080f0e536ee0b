"""A long stream of random measurements through every controller and both MIC paths, as a 1 kHz loop sees them.

Where :mod:`tests.test_fuzz_controllers` shrinks single mutations with hypothesis, this feeds each controller one
seeded stream: mostly valid random states (joint states anywhere, singular arms included, wrenches up to 1e4 N),
the rest malformed (the same mutation space: an entry set to NaN/inf/huge, a shape, a type, a memory layout, the
object pose, the time stamp, wrenches scaled up to 1e300). Beside each controller runs a twin that sees only the
measurements the controller accepted. Properties, per measurement:

- a returned tick has finite torques and diagnostics; a raised error is a ``mic_pin.exceptions`` error;
- every accepted tick equals the twin's bit for bit (so no rejected tick changed any state);
- the compiled and the Python MIC accept and reject the same measurements, with the same exception class.

The bound: ``MIC_PIN_FUZZ_STREAM`` measurements per controller (default 300); ``MIC_PIN_FUZZ=long`` runs 100,000
and prints the counts (the issue's long run); ``MIC_PIN_FUZZ_KINDS=oic,oic_python`` streams only those kinds.
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from mic_pin.core.control import Measurement
from mic_pin.exceptions import MicPinError
from tests.robust_helpers import DT, KINDS, T0, World, run, same
from tests.test_fuzz_controllers import FIELDS, mutate

LONG = os.environ.get("MIC_PIN_FUZZ", "").strip().lower() == "long"
N = 100_000 if LONG else int(os.environ.get("MIC_PIN_FUZZ_STREAM", "300"))
PAIRS = (
    ("mic_numba", "mic_python"),
    ("mic_numba:commanded", "mic_python:commanded"),
    ("mic_numba:pose_difference", "mic_python:pose_difference"),
    ("mic_compliant", "mic_compliant_python"),
    ("oic", "oic_python"),
    ("oic_two_phase", "oic_two_phase_python"),
    ("impedance", "impedance_python"),
)
#: ``MIC_PIN_FUZZ_KINDS`` (comma-separated, default all): stream only these kinds (a long run of a few controllers)
ONLY = tuple(k for k in os.environ.get("MIC_PIN_FUZZ_KINDS", "").split(",") if k)
RUN_KINDS = tuple(k for k in KINDS if not ONLY or k in ONLY)
P_VALID = 0.7  # share of valid random measurements in the stream
_SPECIAL = (math.nan, math.inf, -math.inf, 1e300, -1e308, 1e154, 1e-320, 0.0)
_BAD_TYPES = ("none", "str", "complex", "bool", "objects", "ragged", "ints", "list", "tuple")


def _float(g: np.random.Generator) -> float:
    r = g.random()
    if r < 0.4:
        return float(_SPECIAL[g.integers(len(_SPECIAL))])
    if r < 0.7:
        return float(g.uniform(-10.0, 10.0))
    return float(np.sign(g.normal()) * 10.0 ** g.uniform(-300.0, 300.0))


def draw_mutation(g: np.random.Generator) -> tuple[str, Any]:
    """A (kind, payload) mutation in the space of :func:`tests.test_fuzz_controllers.mutations`, drawn by numpy."""
    if g.random() < P_VALID:
        return "valid", int(g.integers(2**31))
    kind = str(g.choice(["entry", "shape", "type", "layout", "pose", "time", "scale"]))
    field, arm = str(g.choice(FIELDS)), int(g.integers(2))
    if kind == "entry":
        return kind, (field, arm, int(g.integers(7)), _float(g))
    if kind == "shape":
        return kind, (field, arm, tuple(int(x) for x in g.integers(0, 9, size=g.integers(0, 4))))
    if kind == "type":
        return kind, (field, arm, str(g.choice(_BAD_TYPES)))
    if kind == "pose":
        how = str(g.choice(["translation", "rotation_entry", "scale", "random_matrix", "array", "valid"]))
        return kind, (how, _float(g), int(g.integers(9)), int(g.integers(2**31)))
    if kind == "time":
        r = g.random()
        arg: Any = (
            _float(g) if r < 0.5 else float(g.uniform(-2.0, 2.0)) if r < 0.9 else [None, "0.3", 1j][g.integers(3)]
        )
        return kind, arg
    if kind == "scale":
        return kind, 10.0 ** int(g.integers(0, 309))
    return kind, None


@functools.cache
def _world() -> World:
    return World(seed=23)


def stream(kind: str, n: int, seed: int) -> dict[str, Any]:
    """Feed ``n`` measurements to a fresh controller of ``kind`` and its twin; the counts and the outcome list."""
    w = _world()
    ctl, twin = w.controller(kind), w.controller(kind)
    g = np.random.default_rng(seed)
    last = T0
    outcomes: list[str] = []
    counts = {"seen": 0, "rejected": 0, "nonfinite_returned": 0, "foreign_errors": 0, "twin_mismatch": 0}

    def make(i: int, mutation: tuple[str, Any], t_last: float) -> Measurement:
        m = w.meas(2 + i % 997)
        m.t = t_last + 0.5 * DT
        return mutate(m, mutation, t_last)

    for i in range(n):
        mutation = draw_mutation(g)
        out = run(ctl, make(i, mutation, last))
        counts["seen"] += 1
        if isinstance(out, Exception):
            counts["rejected"] += 1
            outcomes.append(type(out).__name__)
            if not isinstance(out, MicPinError):
                counts["foreign_errors"] += 1
                raise AssertionError((kind, i, mutation, repr(out))) from out
            continue
        outcomes.append("accepted")
        if not (
            all(np.all(np.isfinite(t)) for t in out.tau)
            and all(np.all(np.isfinite(d)) for d in out.diagnostics.values())
        ):
            counts["nonfinite_returned"] += 1
            raise AssertionError((kind, i, mutation, "non-finite output"))
        if not same(out, twin.compute(make(i, mutation, last))):
            counts["twin_mismatch"] += 1
            raise AssertionError((kind, i, mutation, "differs from the twin that never saw the rejected ticks"))
        m_t = make(i, mutation, last).t
        last = float(m_t)
    return {"counts": counts, "outcomes": outcomes}


@functools.cache
def _results() -> dict[str, dict[str, Any]]:
    return {kind: stream(kind, N, seed=2026) for kind in RUN_KINDS}


@pytest.mark.parametrize("kind", RUN_KINDS)
def test_stream_finite_typed_and_transactional(kind: str) -> None:
    c = _results()[kind]["counts"]
    assert c["seen"] == N
    assert c["nonfinite_returned"] == 0 and c["foreign_errors"] == 0 and c["twin_mismatch"] == 0
    assert 0 < c["rejected"] < N  # the stream mixes both


@pytest.mark.parametrize(("a", "b"), [p for p in PAIRS if p[0] in RUN_KINDS and p[1] in RUN_KINDS])
def test_stream_paths_agree(a: str, b: str) -> None:
    oa, ob = _results()[a]["outcomes"], _results()[b]["outcomes"]
    diff = [i for i, (x, y) in enumerate(zip(oa, ob)) if x != y]
    assert not diff, (a, b, len(diff), [(i, oa[i], ob[i]) for i in diff[:5]])


def test_stream_counts_are_reported(capsys: pytest.CaptureFixture[str]) -> None:
    """(Runs last in file order: prints how many measurements each controller saw and rejected.)"""
    res = _results()
    summary: dict[str, Callable[..., Any] | Any] = {k: v["counts"] for k, v in res.items()}
    with capsys.disabled():
        print(f"\nfuzz stream, {N} measurements per controller:")
        for k, c in summary.items():
            print(f"  {k:28s} {c}")
    assert all(v["counts"]["seen"] == N for v in res.values())
