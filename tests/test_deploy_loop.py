"""The fixed-rate deployment loop on a virtual clock: deadlines, latency accounting, the watchdog, the fake robot."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.control import ControlOutput, Measurement
from mic_pin.deploy import FakeRobot, FixedRateLoop, RobotInterface, Watchdog
from mic_pin.exceptions import ControllerError, InvalidInputError, NonFiniteError, NotPositiveError, TimeStampError

T = 1e-3


class VirtualClock:
    """Time advances by `tick` per reading (a spin costs something) and by whatever is slept."""

    def __init__(self, tick: float = 1e-6) -> None:
        self.now, self.tick = 0.0, tick

    def clock(self) -> float:
        self.now += self.tick
        return self.now

    def sleep(self, dt: float) -> None:
        self.now += max(0.0, dt)


class StubRobot:
    """Stamps t = k T; sleeps `delays[k]` in read; records writes."""

    def __init__(self, clock: VirtualClock, delays: dict[int, float] | None = None) -> None:
        self.clock, self.delays, self.k = clock, delays or {}, 0
        self.written: list[np.ndarray] = []

    def read(self) -> Measurement:
        self.clock.sleep(self.delays.get(self.k, 0.0))
        m = Measurement(self.k * T, [np.zeros(2)], [np.zeros(2)], pin.SE3.Identity(), np.zeros(6), [np.zeros(6)])
        self.k += 1
        return m

    def write(self, tau: Sequence[np.ndarray]) -> None:
        self.written.append(np.concatenate(tau))


class StubController:
    """tau = (1 + t, 2); raises ControllerError on the ticks in `errors`, rejects repeated stamps."""

    def __init__(self, errors: set[int] | range = frozenset()) -> None:  # type: ignore[assignment]
        self.errors, self.k, self.last = errors, 0, -1.0

    def reset(self) -> None:
        self.k, self.last = 0, -1.0

    def compute(self, m: Measurement) -> ControlOutput:
        k = self.k
        self.k += 1
        if k in self.errors:
            raise ControllerError(f"tick {k} fails")
        if m.t <= self.last:
            raise TimeStampError("repeated", m.t, self.last)
        if not np.all(np.isfinite(m.wrist_wrenches[0])):
            raise NonFiniteError("wrist_wrenches[0]")
        self.last = m.t
        return ControlOutput(tau=[np.array([1.0 + m.t, 2.0])])


def _loop(robot: RobotInterface, ctl: object, clock: VirtualClock, **kw: object) -> FixedRateLoop:
    return FixedRateLoop(ctl, robot, T, clock=clock.clock, sleep=clock.sleep, **kw)  # type: ignore[arg-type]


def test_late_tick_is_counted_and_the_last_safe_torque_held() -> None:
    clock = VirtualClock()
    robot = StubRobot(clock, delays={5: 1.5 * T, 9: 0.3 * T})
    res = _loop(robot, StubController(), clock).run(12)
    assert res.stats.ticks == 12 and res.stats.deadline_misses == 1
    assert list(np.nonzero(res.status)[0]) == [5]
    np.testing.assert_array_equal(res.commands[5], res.commands[4])  # held
    np.testing.assert_allclose(res.commands[6], [1.0 + 6 * T, 2.0])  # control resumes
    assert res.latency[5] == pytest.approx(1.5 * T, abs=2e-5)
    assert res.latency[9] == pytest.approx(0.3 * T, abs=2e-5)
    assert res.jitter[6] == pytest.approx(0.5 * T, abs=2e-5)  # tick 6 starts when tick 5 ends
    assert res.stats.latency_max == pytest.approx(1.5 * T, abs=2e-5)
    assert res.stats.jitter_median < 1e-5 and res.stats.latency_median < 1e-5
    assert [e.kind for e in res.events] == ["deadline_miss"]
    assert len(robot.written) == 12
    assert res.stats.skipped == 0
    # an overrun by more than a period: the missed release is skipped, the next tick realigned on the grid
    clock3 = VirtualClock()
    res3 = _loop(StubRobot(clock3, {5: 2.5 * T}), StubController(), clock3).run(8)
    assert res3.stats.skipped == 1 and res3.jitter[6] == pytest.approx(0.5 * T, abs=2e-5)
    clock4 = VirtualClock()
    res4 = _loop(StubRobot(clock4, {5: 2.5 * T}), StubController(), clock4, skip_missed=False).run(8)
    assert res4.stats.skipped == 0 and res4.jitter[6] == pytest.approx(1.5 * T, abs=2e-5)
    # late policy "use": the late command is written, the miss still counted
    clock2 = VirtualClock()
    res2 = _loop(StubRobot(clock2, {5: 1.5 * T}), StubController(), clock2, watchdog=Watchdog(late="use")).run(8)
    assert res2.stats.deadline_misses == 1
    np.testing.assert_allclose(res2.commands[5], [1.0 + 5 * T, 2.0])


class PacedRobot(StubRobot):
    """A driver whose blocking read returns when the next packet arrives (every T; packet 4 arrives 0.4 T late)."""

    def read(self) -> Measurement:
        arrival = (self.k + 1) * T + (0.4 * T if self.k == 4 else 0.0)
        self.clock.sleep(arrival - self.clock.now)
        return super().read()


def test_robot_pacing_counts_from_the_packet_arrival() -> None:
    clock = VirtualClock()
    res = _loop(PacedRobot(clock), StubController(), clock, pacing="robot").run(8)
    assert res.stats.deadline_misses == 0 and res.stats.skipped == 0
    assert res.jitter[4] == pytest.approx(0.4 * T, abs=1e-5) and res.jitter[5] == pytest.approx(-0.4 * T, abs=1e-5)
    assert np.all(res.latency < 1e-5)  # compute and write only: the wait for the packet is not latency
    with pytest.raises(InvalidInputError, match="pacing"):
        _loop(PacedRobot(clock), StubController(), clock, pacing="driver")


def test_ramp_watchdog_on_controller_errors_then_recovery() -> None:
    clock = VirtualClock()
    wd = Watchdog(mode="ramp", ramp_time=4 * T)
    res = _loop(StubRobot(clock), StubController(errors=range(10, 15)), clock, watchdog=wd).run(18)
    safe = res.commands[9]
    for j, s in enumerate([0.75, 0.5, 0.25, 0.0, 0.0]):
        np.testing.assert_allclose(res.commands[10 + j], s * safe)
    np.testing.assert_allclose(res.commands[15], [1.0 + 15 * T, 2.0])
    assert res.stats.controller_errors == 5
    assert [e.kind for e in res.events] == ["controller_error"] * 5
    assert not res.stopped


def test_watchdog_stops_after_max_faults_and_zero_torque_before_any_safe_one() -> None:
    clock = VirtualClock()
    res = _loop(StubRobot(clock), StubController(errors=range(3, 100)), clock, watchdog=Watchdog(max_faults=5)).run(50)
    assert res.stopped and res.stats.ticks == 8
    assert res.events[-1].kind == "watchdog_stop"
    np.testing.assert_array_equal(res.commands[7], res.commands[2])
    clock2 = VirtualClock()
    res2 = _loop(StubRobot(clock2), StubController(errors={0}), clock2).run(2)
    np.testing.assert_array_equal(res2.commands[0], [0.0, 0.0])


def test_fake_robot_faults_are_each_rejected_and_control_continues() -> None:
    """OIC on the two-Panda task behind a fake driver: every dropped or corrupt packet is rejected, nothing else."""
    from mic_pin.scenarios.wall_tasks import two_panda_wall_task

    task = two_panda_wall_task()
    clock = VirtualClock()
    sim = task.simulator(dt=T, integrator="euler")
    robot = FakeRobot(
        sim,
        task.initial_state,
        latency=50e-6,
        jitter=20e-6,
        drop=0.05,
        corrupt=0.03,
        stalls={40: 1.5 * T},
        seed=3,
        sleep=clock.sleep,
    )
    res = _loop(robot, task.make_controller("oic"), clock).run(150)
    assert robot.dropped > 0 and robot.corrupted > 0
    assert res.stats.rejected == robot.dropped + robot.corrupted
    assert res.stats.deadline_misses == 1 and res.status[40] == 3
    assert robot.writes == 150 and np.all(np.isfinite(res.commands))
    kinds = {e.kind for e in res.events}
    assert kinds == {"measurement_rejected", "deadline_miss"}
    assert sim.state().t == pytest.approx(150 * T)


def test_real_clock_runs_the_requested_ticks() -> None:
    """On the real clock (no timing asserted: the machine is shared): the ticks run and are recorded."""
    clock = VirtualClock()
    res = FixedRateLoop(StubController(), StubRobot(clock), T).run(20)
    assert res.stats.ticks == 20 and res.latency.shape == (20,) and np.all(res.latency >= 0)
    assert np.all(res.jitter >= 0)


def test_loop_bad_input() -> None:
    clock = VirtualClock()
    robot, ctl = StubRobot(clock), StubController()
    with pytest.raises(InvalidInputError, match="mode"):
        Watchdog(mode="stop")  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="late"):
        Watchdog(late="drop")  # type: ignore[arg-type]
    with pytest.raises(NotPositiveError):
        Watchdog(ramp_time=0.0)
    with pytest.raises(InvalidInputError, match="max_faults"):
        Watchdog(max_faults=-1)
    with pytest.raises(NotPositiveError):
        FixedRateLoop(ctl, robot, 0.0)
    with pytest.raises(NotPositiveError):
        FixedRateLoop(ctl, robot, T, deadline=-1.0)
    with pytest.raises(InvalidInputError, match="spin"):
        FixedRateLoop(ctl, robot, T, spin=-1.0)
    with pytest.raises(InvalidInputError, match="controller"):
        FixedRateLoop(object(), robot, T)  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="robot"):
        FixedRateLoop(ctl, object(), T)  # type: ignore[arg-type]
    with pytest.raises(NotPositiveError):
        FixedRateLoop(ctl, robot, T).run(0)


def test_fake_robot_bad_input() -> None:
    from mic_pin.scenarios.wall_tasks import two_panda_wall_task

    sim = two_panda_wall_task().simulator()
    with pytest.raises(InvalidInputError, match="drop"):
        FakeRobot(sim, drop=1.5)
    with pytest.raises(InvalidInputError, match="latency"):
        FakeRobot(sim, latency=-1.0)
    with pytest.raises(InvalidInputError, match="corrupt"):
        FakeRobot(sim, corrupt=-0.1)
