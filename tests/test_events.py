"""Run-time events: the record type, its summary, warnings and the round trip through SimResult files."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from mic_pin.core.control import ControlOutput, Measurement
from mic_pin.core.events import EVENT_KINDS, RunEvent, event_from_dict, summarise_events, warn_events
from mic_pin.exceptions import InvalidInputError, MicPinWarning, RunWarning
from mic_pin.sim import SimResult


def test_unknown_kind_is_rejected_with_the_valid_kinds() -> None:
    with pytest.raises(InvalidInputError, match="torque_saturation"):
        RunEvent(0.0, "saturated", "x")


def test_summary_counts_and_first_occurrence() -> None:
    ev = [
        RunEvent(0.3, "qp_fallback", "late"),
        RunEvent(0.1, "qp_fallback", "early", arm=None),
        RunEvent(0.2, "joint_limit", "arm 1 joint 4", arm=1, value=2.9),
    ]
    s = summarise_events(ev)
    assert list(s) == ["qp_fallback", "joint_limit"]
    assert s["qp_fallback"].count == 2
    assert s["qp_fallback"].first_time == 0.1
    assert s["qp_fallback"].first_message == "early"
    assert s["joint_limit"].count == 1


def test_round_trip_dict_and_file(tmp_path: Path) -> None:
    e = RunEvent(0.25, "joint_limit", "arm 0 joint 3 at its upper limit", arm=0, value=-0.0698)
    assert event_from_dict(e.to_dict()) == e
    res = SimResult(series={"t": np.arange(3.0)}, metadata={"completed": True}, events=[e])
    back = SimResult.load(res.save(tmp_path / "run"))
    assert back.events == [e]
    assert "events" not in back.metadata
    assert back.event_summary()["joint_limit"].count == 1


def test_warn_events_one_warning_per_kind() -> None:
    ev = [RunEvent(0.1 * i, "torque_saturation", f"arm 0 joint {i}", arm=0) for i in range(3)]
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        warn_events(ev)
    assert len(w) == 1
    assert issubclass(w[0].category, RunWarning) and issubclass(w[0].category, MicPinWarning)
    assert "3 event(s)" in str(w[0].message)


def test_every_kind_is_described() -> None:
    assert all(isinstance(v, str) and v for v in EVENT_KINDS.values())


def test_simulator_keeps_controller_events() -> None:
    from mic_pin.scenarios import scenes
    from mic_pin.sim import Simulator

    setup = scenes.two_panda_box_scene()
    sim = Simulator(setup.scene, dt=1e-3)
    sim.reset(setup.state)

    class Reporter:
        def __init__(self, nv: list[int]) -> None:
            self.nv = nv

        def reset(self) -> None:
            pass

        def compute(self, m: Measurement) -> ControlOutput:
            ev = (RunEvent(m.t, "qp_fallback", "test"),) if m.t > 0.0045 else ()
            return ControlOutput(tau=[np.zeros(n) for n in self.nv], events=ev)

    nv = [np.asarray(q).size for q in setup.state.v]
    res = sim.run(Reporter(nv), duration=0.01, warm_start=False)
    assert [round(e.time, 6) for e in res.events] == [0.005, 0.006, 0.007, 0.008, 0.009, 0.01]
    assert res.events[0].kind == "qp_fallback"
