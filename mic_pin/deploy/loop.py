r"""A fixed-rate control loop for deployment: any controller, any robot driver, deadline and latency statistics.

:class:`FixedRateLoop` runs ``controller.compute(robot.read())`` then ``robot.write(tau)`` once per ``period`` (e.g.
1 kHz) on a :func:`time.perf_counter` schedule: tick k is released at :math:`t_0 + k T`; the loop sleeps until
``spin`` seconds before the release and busy-waits the rest (``time.sleep`` alone overshoots by tens of microseconds
to milliseconds on a loaded desktop kernel). A tick that overruns by more than a period makes the loop skip the
releases it missed (``skip_missed``) rather than run late ticks back to back. Per tick it records the **wake-up
jitter** (actual start minus release), the **latency** (the command written, minus the release) and whether the tick
missed its **deadline** (its command written later than ``deadline`` seconds after the release, default one period).

The **watchdog** acts on a faulty tick:

- a *rejected* measurement (the controller raised a :class:`~mic_pin.exceptions.InvalidInputError`: a NaN from
  the driver, a repeated or backward time stamp from a dropped packet; the read itself raising one counts too):
  event ``measurement_rejected``;
- a *controller error* (:class:`~mic_pin.exceptions.ControllerError`: the law would be non-finite): event
  ``controller_error``;
- a *late* tick (deadline missed; event ``deadline_miss``) when ``Watchdog.late == "hold"``.

On a fault it writes, instead of a new command, the last safe torque (the last command of a good, on-time tick):
held (``mode="hold"``) or ramped linearly to zero over ``ramp_time`` of consecutive faults (``mode="ramp"``, for
drivers that compensate gravity themselves, as Franka's torque interface does; with a driver that does not, zero
torque drops the arms). A good tick resumes normal control (the controllers' ticks are transactions: a rejected
tick changed no controller state). After ``max_faults`` consecutive faults the loop stops (event
``watchdog_stop``; :attr:`LoopResult.stopped`), leaving the driver's own safety to take over.

Only :class:`~mic_pin.exceptions.MicPinError` subclasses above are handled; any other exception from the driver or
the controller propagates (a bug, not a fault).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal, NamedTuple, Protocol, runtime_checkable

import numpy as np

from mic_pin.core.control import Controller, Measurement
from mic_pin.core.events import RunEvent
from mic_pin.exceptions import ControllerError, InvalidInputError, NotPositiveError
from mic_pin.validation import as_positive

__all__ = ["TICK_STATUS", "FixedRateLoop", "LoopResult", "LoopStats", "RobotInterface", "Watchdog"]

#: Per-tick status codes of :attr:`LoopResult.status`.
TICK_STATUS: dict[int, str] = {0: "ok", 1: "measurement_rejected", 2: "controller_error", 3: "deadline_miss"}


@runtime_checkable
class RobotInterface(Protocol):
    """What the loop needs from a robot driver (or a simulator standing in for one)."""

    def read(self) -> Measurement:
        """The latest measurement (blocking until it arrives, as a driver's receive)."""
        ...

    def write(self, tau: Sequence[np.ndarray]) -> None:
        """Send per-arm joint torques [N m]."""
        ...


@dataclass(frozen=True)
class Watchdog:
    """What the loop writes on a faulty tick (see the module docstring).

    Attributes:
        mode: ``"hold"`` the last safe torque, or ``"ramp"`` it linearly to zero.
        ramp_time: Ramp mode: time of consecutive faults to reach zero [s] (> 0).
        max_faults: Consecutive faults after which the loop stops (0: never).
        late: ``"hold"``: a late tick counts as a fault (its command, computed from an old measurement, is
            replaced by the watchdog's); ``"use"``: write it anyway (the miss is still counted).

    Raises:
        InvalidInputError: unknown mode or late policy, a negative ``max_faults``.
        NotPositiveError: ``ramp_time`` <= 0.
    """

    mode: Literal["hold", "ramp"] = "hold"
    ramp_time: float = 0.05
    max_faults: int = 100
    late: Literal["hold", "use"] = "hold"

    def __post_init__(self) -> None:
        if self.mode not in ("hold", "ramp"):
            raise InvalidInputError(f"Watchdog.mode must be 'hold' or 'ramp', got {self.mode!r}", name="mode")
        if self.late not in ("hold", "use"):
            raise InvalidInputError(f"Watchdog.late must be 'hold' or 'use', got {self.late!r}", name="late")
        object.__setattr__(self, "ramp_time", as_positive(self.ramp_time, "Watchdog.ramp_time"))
        if int(self.max_faults) < 0:
            raise InvalidInputError("Watchdog.max_faults must be >= 0", name="max_faults", value=self.max_faults)

    def scale(self, faults: int, period: float) -> float:
        """The factor on the last safe torque after ``faults`` consecutive faulty ticks (1 in hold mode)."""
        if self.mode == "hold":
            return 1.0
        return max(0.0, 1.0 - faults * period / self.ramp_time)


class LoopStats(NamedTuple):
    """Timing and fault counts of a run (times in seconds).

    Attributes:
        ticks: Ticks run.
        deadline_misses: Ticks whose command was written after the deadline.
        rejected: Ticks with a rejected measurement.
        controller_errors: Ticks whose controller raised ControllerError.
        skipped: Releases skipped after overruns (``skip_missed``).
        latency_median: Median of (command written - release) [s].
        latency_p99: Its 99th percentile [s].
        latency_max: Its maximum [s].
        jitter_median: Median of (tick start - release) [s] (see :attr:`LoopResult.jitter`).
        jitter_p99: Its 99th percentile [s].
        jitter_max: Its maximum [s].
    """

    ticks: int
    deadline_misses: int
    rejected: int
    controller_errors: int
    skipped: int
    latency_median: float
    latency_p99: float
    latency_max: float
    jitter_median: float
    jitter_p99: float
    jitter_max: float

    def summary(self) -> str:
        """One line for a human, times in microseconds."""
        us = 1e6
        return (
            f"{self.ticks} ticks: latency median {self.latency_median * us:.0f} us, "
            f"p99 {self.latency_p99 * us:.0f} us, max {self.latency_max * us:.0f} us; "
            f"wake-up jitter median {self.jitter_median * us:.0f} us, "
            f"p99 {self.jitter_p99 * us:.0f} us; {self.deadline_misses} deadline misses, {self.rejected} rejected, "
            f"{self.controller_errors} controller errors, {self.skipped} releases skipped"
        )


@dataclass
class LoopResult:
    """What a :meth:`FixedRateLoop.run` did.

    Attributes:
        stats: The :class:`LoopStats`.
        latency: Per tick, command written - release [s].
        jitter: Per tick, start - release [s] (``pacing="robot"``: packet inter-arrival time - period).
        status: Per tick, a :data:`TICK_STATUS` code.
        commands: Per tick, the stacked torque written [N m] (rows of NaN where nothing was written).
        events: The run's events (loop time since the first release [s]).
        stopped: Whether the watchdog stopped the loop early.
    """

    stats: LoopStats
    latency: np.ndarray
    jitter: np.ndarray
    status: np.ndarray
    commands: np.ndarray
    events: list[RunEvent] = field(default_factory=list)
    stopped: bool = False


def _percentile(x: np.ndarray, q: float) -> float:
    return float(np.percentile(x, q)) if x.size else math.nan


class FixedRateLoop:
    """A fixed-rate loop around a controller and a robot interface (see the module docstring).

    Args:
        controller: Anything with ``reset()`` and ``compute(Measurement) -> ControlOutput``.
        robot: A :class:`RobotInterface`.
        period: Control period [s] (1e-3 for 1 kHz).
        watchdog: The fault policy.
        deadline: Seconds after the release by which the command must be written (default: ``period``).
        spin: Busy-wait this long before each release instead of sleeping [s] (>= 0).
        skip_missed: After an overrun past the next release by more than a period, skip the missed releases
            (realign on the period grid; counted in :attr:`LoopStats.skipped`) instead of running late ticks back
            to back.
        pacing: ``"clock"``: the loop keeps its own schedule (a driver whose read returns the latest state at once,
            e.g. ur_rtde's receive interface); ``"robot"``: the driver's blocking read paces it (libfranka's
            ``readOnce``): a tick starts when its packet arrives, the latency and the deadline count from there,
            and the jitter is the packets' inter-arrival time minus the period.
        clock: Monotonic clock [s] (default :func:`time.perf_counter`; tests pass a virtual one).
        sleep: Sleep function [s] (default :func:`time.sleep`).

    Raises:
        NotPositiveError: non-positive period or deadline.
        InvalidInputError: a negative spin, a controller or robot without the needed methods.
    """

    def __init__(
        self,
        controller: Controller,
        robot: RobotInterface,
        period: float = 1e-3,
        *,
        watchdog: Watchdog | None = None,
        deadline: float | None = None,
        spin: float = 2e-4,
        skip_missed: bool = True,
        pacing: Literal["clock", "robot"] = "clock",
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if not isinstance(controller, Controller):
            raise InvalidInputError("controller must have reset() and compute()", name="controller", value=controller)
        if not isinstance(robot, RobotInterface):
            raise InvalidInputError("robot must have read() and write(tau)", name="robot", value=robot)
        self.controller = controller
        self.robot = robot
        self.period = as_positive(period, "period")
        self.deadline = self.period if deadline is None else as_positive(deadline, "deadline")
        if not (spin >= 0 and math.isfinite(spin)):
            raise InvalidInputError(f"spin must be finite and >= 0, got {spin}", name="spin", value=spin)
        self.spin = float(spin)
        self.skip_missed = bool(skip_missed)
        if pacing not in ("clock", "robot"):
            raise InvalidInputError(f"pacing must be 'clock' or 'robot', got {pacing!r}", name="pacing", value=pacing)
        self.pacing = pacing
        self.watchdog = watchdog or Watchdog()
        self._clock, self._sleep = clock, sleep

    def _wait_until(self, release: float) -> float:
        """Sleep, then spin, until ``release``; returns the start time."""
        clock = self._clock
        now = clock()
        if release - now > self.spin:
            self._sleep(release - now - self.spin)
        now = clock()
        while now < release:
            now = clock()
        return now

    def run(self, n_ticks: int, *, reset: bool = True) -> LoopResult:
        """Run ``n_ticks`` ticks (or until the watchdog stops the loop).

        Args:
            n_ticks: Number of ticks (>= 1).
            reset: Call ``controller.reset()`` first.

        Raises:
            NotPositiveError: ``n_ticks`` < 1.
        """
        if int(n_ticks) < 1:
            raise NotPositiveError("n_ticks", n_ticks)
        n = int(n_ticks)
        if reset:
            self.controller.reset()
        lat, jit = np.full(n, math.nan), np.full(n, math.nan)
        status = np.zeros(n, dtype=np.int8)
        rows: list[np.ndarray | None] = [None] * n
        events: list[RunEvent] = []
        safe: list[np.ndarray] | None = None
        faults, stopped, k, skipped = 0, False, 0, 0
        wd, T = self.watchdog, self.period
        t0 = self._clock() + T  # the first release, one period ahead
        release = t0 - T
        for k in range(n):
            if self.pacing == "clock":
                release, missed = self._next_release(release + T)
                skipped += missed
                jit[k] = self._wait_until(release) - release
                m, code, msg = self._read()
            else:  # the driver's blocking read paces the loop: a tick starts when its packet arrives
                m, code, msg = self._read()
                arrival = self._clock()
                jit[k] = 0.0 if k == 0 else arrival - release - T
                release = arrival
                t0 = release if k == 0 else t0
            tau: list[np.ndarray] | None = None
            if m is not None:
                tau, code, msg = self._compute(m)
            if tau is not None and self._clock() - release > self.deadline:
                code, msg = 3, "computed late"
                tau = tau if wd.late == "use" else None
            if code:
                status[k] = code
                events.append(RunEvent(release - t0, TICK_STATUS[code], f"tick {k}: {msg}"))
            if tau is None:
                faults += 1
                tau = self._fallback(safe, faults, m)
            else:
                faults, safe = 0, tau
            if tau is not None:
                self.robot.write(tau)
                rows[k] = np.concatenate([np.asarray(x, dtype=float).reshape(-1) for x in tau])
            lat[k] = self._clock() - release
            if status[k] == 0 and lat[k] > self.deadline:  # the write itself made it late
                status[k] = 3
                events.append(RunEvent(release - t0, "deadline_miss", f"tick {k}: written late"))
            if wd.max_faults and faults >= wd.max_faults:
                events.append(RunEvent(release - t0, "watchdog_stop", f"{faults} consecutive faults at tick {k}"))
                stopped = True
                break
        used = k + 1
        return self._result(lat[:used], jit[:used], status[:used], rows[:used], events, stopped, skipped)

    def _next_release(self, release: float) -> tuple[float, int]:
        """The release of the next tick and the releases skipped (an overrun past it by more than a period)."""
        now = self._clock()
        if self.skip_missed and now > release + self.period:
            missed = math.floor((now - release) / self.period)
            return release + missed * self.period, missed
        return release, 0

    def _read(self) -> tuple[Measurement | None, int, str]:
        """The robot's measurement, or None with status 1 when the read raised an InvalidInputError."""
        try:
            return self.robot.read(), 0, ""
        except InvalidInputError as e:
            return None, 1, f"read: {type(e).__name__}: {e}"

    def _compute(self, m: Measurement) -> tuple[list[np.ndarray] | None, int, str]:
        """The controller's torques, or None with the status code (1 rejected, 2 controller error) and why."""
        try:
            tau = list(self.controller.compute(m).tau)
        except InvalidInputError as e:
            return None, 1, f"{type(e).__name__}: {e}"
        except ControllerError as e:
            return None, 2, str(e)
        if not all(np.all(np.isfinite(np.asarray(x, dtype=float))) for x in tau):
            return None, 2, f"non-finite torque from {type(self.controller).__name__}"
        return tau, 0, ""

    def _fallback(self, safe: list[np.ndarray] | None, faults: int, m: Measurement | None) -> list[np.ndarray] | None:
        """The watchdog's torque: the last safe one (scaled); zeros before any; None if nothing is known."""
        if safe is None:
            if m is None or not isinstance(getattr(m, "v", None), list):
                return None
            return [np.zeros(np.size(v)) for v in m.v]
        s = self.watchdog.scale(faults, self.period)
        return [s * np.asarray(x, dtype=float) for x in safe]

    @staticmethod
    def _result(
        lat: np.ndarray,
        jit: np.ndarray,
        status: np.ndarray,
        rows: list[np.ndarray | None],
        events: list[RunEvent],
        stopped: bool,
        skipped: int,
    ) -> LoopResult:
        width = max((r.size for r in rows if r is not None), default=0)
        cmds = np.full((len(rows), width), math.nan)
        for i, r in enumerate(rows):
            if r is not None and r.size == width:
                cmds[i] = r
        stats = LoopStats(
            ticks=int(lat.size),
            deadline_misses=int(np.sum(status == 3)),
            rejected=int(np.sum(status == 1)),
            controller_errors=int(np.sum(status == 2)),
            skipped=skipped,
            latency_median=_percentile(lat, 50),
            latency_p99=_percentile(lat, 99),
            latency_max=float(np.max(lat)) if lat.size else math.nan,
            jitter_median=_percentile(jit, 50),
            jitter_p99=_percentile(jit, 99),
            jitter_max=float(np.max(jit)) if jit.size else math.nan,
        )
        return LoopResult(stats, lat, jit, status, cmds, events, stopped)
