"""Run-time events: what happened during a run that a user would want to know, as structured records.

Controllers report events with their tick (:attr:`mic_pin.core.control.ControlOutput.events`: a friction QP that
fell back, a warm start that did not converge); the plant adds its own (torque saturation, a joint limit reached,
a contact lost) and keeps them all in :attr:`mic_pin.sim.SimResult.events`. :func:`summarise_events` condenses a
run's events per kind (count, first time, first message) for ``run_task`` and the CLI reports;
:func:`warn_events` emits one :class:`~mic_pin.exceptions.RunWarning` per kind.

An event is data, not an error: a run with events still completes. Failures raise (see :mod:`mic_pin.exceptions`).
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass
from typing import Any, Final

from mic_pin.exceptions import InvalidInputError, RunWarning

__all__ = [
    "EVENT_KINDS",
    "EventSummary",
    "RunEvent",
    "event_from_dict",
    "summarise_events",
    "warn_events",
]

#: The kinds of event the library records, with what each means. Components may only emit these kinds.
EVENT_KINDS: Final[Mapping[str, str]] = {
    "torque_saturation": "a commanded joint torque exceeded the actuator's limit and was clipped",
    "joint_limit": "a joint reached its position limit",
    "velocity_limit": "a joint velocity exceeded its limit",
    "qp_fallback": "the internal-force QP gave no verified solution; the tick used its fallback",
    "warm_start_not_converged": "the initial-state (warm start) iteration stopped before converging",
    "unreachable_reference": "the reference left the arms' conservative reach",
    "contact_lost": "a contact (wall) that was touched lost contact",
    "measurement_rejected": "a measurement was rejected by the controller's contract",
    "controller_error": "the controller raised ControllerError on a tick (the deployment loop's watchdog acted)",
    "deadline_miss": "a control tick of the deployment loop finished after its deadline",
    "watchdog_stop": "the deployment loop's watchdog stopped the loop after too many consecutive faults",
}


@dataclass(frozen=True)
class RunEvent:
    """One event of a run.

    Attributes:
        time: Simulation (or controller) time of the event [s].
        kind: One of :data:`EVENT_KINDS`.
        message: What happened, for a human (names the arm, joint or contact).
        arm: Index of the arm concerned, or None when the event is not an arm's.
        value: The quantity that triggered it, when one does (e.g. the torque [N m] or the joint angle [rad]).
    """

    time: float
    kind: str
    message: str
    arm: int | None = None
    value: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in EVENT_KINDS:
            raise InvalidInputError(
                f"unknown event kind {self.kind!r}; valid kinds: {sorted(EVENT_KINDS)}",
                name="kind",
                value=self.kind,
            )

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable dict (the inverse of :func:`event_from_dict`)."""
        return asdict(self)


def event_from_dict(d: Mapping[str, Any]) -> RunEvent:
    """Rebuild a :class:`RunEvent` from :meth:`RunEvent.to_dict`'s output."""
    return RunEvent(
        time=float(d["time"]),
        kind=str(d["kind"]),
        message=str(d["message"]),
        arm=None if d.get("arm") is None else int(d["arm"]),
        value=None if d.get("value") is None else float(d["value"]),
    )


@dataclass(frozen=True)
class EventSummary:
    """All events of one kind in a run.

    Attributes:
        kind: The event kind (one of :data:`EVENT_KINDS`).
        count: How many events of this kind.
        first_time: Time of the first one [s].
        first_message: The first one's message.
    """

    kind: str
    count: int
    first_time: float
    first_message: str

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable dict."""
        return asdict(self)


def summarise_events(events: Iterable[RunEvent]) -> dict[str, EventSummary]:
    """Per kind, the count, first time and first message; kinds in order of first occurrence."""
    out: dict[str, EventSummary] = {}
    for e in events:
        s = out.get(e.kind)
        if s is None:
            out[e.kind] = EventSummary(e.kind, 1, e.time, e.message)
        else:
            first = (e.time, e.message) if e.time < s.first_time else (s.first_time, s.first_message)
            out[e.kind] = EventSummary(e.kind, s.count + 1, first[0], first[1])
    return out


def warn_events(events: Iterable[RunEvent], *, stacklevel: int = 2) -> dict[str, EventSummary]:
    """Emit one :class:`~mic_pin.exceptions.RunWarning` per event kind and return the summary."""
    summary = summarise_events(events)
    for s in summary.values():
        warnings.warn(
            f"{s.kind}: {s.count} event(s), first at t = {s.first_time:.6g} s: {s.first_message}",
            RunWarning,
            stacklevel=stacklevel + 1,
        )
    return summary
