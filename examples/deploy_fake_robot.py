"""MIC in the deployment loop against a fake robot: latency, jitter, dropped and corrupt packets, a stall.

Run: ``python examples/deploy_fake_robot.py [--ticks N] [--controller mic|oic|impedance] [--virtual]``.

The fake robot is mic-pin's own plant (the two-Panda wall task) behind a driver-like ``read()`` / ``write(tau)``
(:class:`mic_pin.deploy.FakeRobot`): each read waits 100 us plus half-normal jitter (scale 50 us), 2 % of the
packets are dropped (the last measurement comes again, its stamp repeated), 1 % carry a NaN, and tick 100 stalls
for 1.5 ms. :class:`mic_pin.deploy.FixedRateLoop` runs the controller at 1 kHz; its watchdog holds the last safe
torque on each rejected or late tick. ``--virtual`` runs on a virtual clock (reproducible timing, as the tests do);
by default the real clock is used and the printed latencies are this machine's.

To drive a real robot, replace FakeRobot by a class with the same two methods around your driver (see
docs/deploy.md); nothing here talks to hardware.
"""

from __future__ import annotations

import argparse

import numpy as np

from mic_pin.core.events import summarise_events
from mic_pin.deploy import FakeRobot, FixedRateLoop, Watchdog
from mic_pin.scenarios.task import CONTROLLER_KINDS
from mic_pin.scenarios.wall_tasks import two_panda_wall_task


class VirtualClock:
    """A clock that advances 1 us per reading and by whatever is slept."""

    def __init__(self) -> None:
        self.now = 0.0

    def clock(self) -> float:
        """The time [s]."""
        self.now += 1e-6
        return self.now

    def sleep(self, dt: float) -> None:
        """Advance by ``dt`` [s]."""
        self.now += max(0.0, dt)


def main(argv: list[str] | None = None) -> int:
    """Run the loop and print its statistics, events and the object's final position."""
    p = argparse.ArgumentParser(description="MIC in the deployment loop against a fake robot")
    p.add_argument("--ticks", type=int, default=2000, help="control ticks (1 ms each)")
    p.add_argument("--controller", choices=CONTROLLER_KINDS, default="mic")
    p.add_argument("--virtual", action="store_true", help="use a virtual clock (reproducible timing)")
    args = p.parse_args(argv)

    task = two_panda_wall_task()
    period = 1e-3
    vc = VirtualClock() if args.virtual else None
    sleep_kw = {"sleep": vc.sleep} if vc else {}
    robot = FakeRobot(
        task.simulator(dt=period, integrator="euler"),
        task.initial_state,
        latency=100e-6,
        jitter=50e-6,
        drop=0.02,
        corrupt=0.01,
        stalls={100: 1.5e-3},
        seed=16,
        **sleep_kw,
    )
    controller = task.make_controller(args.controller)
    warm = getattr(controller, "warm_up", None)
    if callable(warm):
        warm()
    clock_kw = {"clock": vc.clock, "sleep": vc.sleep} if vc else {}
    loop = FixedRateLoop(controller, robot, period, watchdog=Watchdog(mode="hold", max_faults=0), **clock_kw)  # type: ignore[arg-type]
    res = loop.run(args.ticks)
    print(res.stats.summary())
    print(f"fake robot: {robot.dropped} dropped and {robot.corrupted} corrupt packets served")
    for s in summarise_events(res.events).values():
        print(f"  {s.kind}: {s.count} (first at {s.first_time * 1e3:.1f} ms: {s.first_message})")
    st = robot.sim.state()
    print(f"object at {np.round(st.object_pose.translation, 4).tolist()} m after {st.t:.3f} s of plant time")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
