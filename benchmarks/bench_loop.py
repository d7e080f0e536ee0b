"""Latency and deadline statistics of the deployment loop (mic_pin.deploy.FixedRateLoop) on this machine.

Run: ``.venv/bin/python benchmarks/bench_loop.py [--ticks N] [--period S]`` (or ``mic-pin bench loop``).

Three cases, each ``--ticks`` ticks at ``--period`` (default 1 kHz), on the real clock (``time.perf_counter``,
sleep then spin the last 0.2 ms):

- ``loop only``: a controller returning constant torques and a robot returning one stored measurement: the
  scheduler's own wake-up jitter and overhead;
- ``MIC, stored measurement``: the compiled MIC tick of the two-Panda wall task (warmed up) on a robot that
  returns the task's initial measurement with a fresh stamp: the controller's share;
- ``MIC + FakeRobot``: the same MIC behind :class:`mic_pin.deploy.FakeRobot` (mic-pin's plant, one semi-implicit
  Euler step of 1 ms per tick, in lock-step): controller plus a simulated robot in one thread.

Per case it prints the latency (command written - release) median / p99 / max, the wake-up jitter median / p99 /
max, the deadline misses and the releases skipped after overruns (the watchdog never stops these runs). The
machine is shared: the percentiles move with the load; quote them with it.
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

_CHECKOUT = Path(__file__).resolve().parent.parent
if (_CHECKOUT / "mic_pin" / "__init__.py").is_file():  # a source checkout (from the wheel: mic_pin/benchmarks/)
    sys.path.insert(0, str(_CHECKOUT))

from mic_pin.core.control import ControlOutput, Measurement
from mic_pin.deploy import FakeRobot, FixedRateLoop, LoopStats, Watchdog
from mic_pin.scenarios.wall_tasks import two_panda_wall_task


class _Const:
    def __init__(self, nv: list[int]) -> None:
        self.tau = [np.zeros(n) for n in nv]

    def reset(self) -> None:
        pass

    def compute(self, m: Measurement) -> ControlOutput:
        return ControlOutput(tau=self.tau)


class _Stored:
    """Returns one measurement with a fresh stamp (t advances by the period)."""

    def __init__(self, m: Measurement, period: float) -> None:
        self.m, self.period, self.k = m, period, 0

    def read(self) -> Measurement:
        self.k += 1
        return replace(self.m, t=self.m.t + self.k * self.period)

    def write(self, tau: object) -> None:
        pass


def _row(name: str, s: LoopStats) -> str:
    us = 1e6
    return (
        f"{name:<26} {s.latency_median * us:8.1f} {s.latency_p99 * us:8.1f} {s.latency_max * us:9.1f} "
        f"{s.jitter_median * us:8.1f} {s.jitter_p99 * us:8.1f} {s.jitter_max * us:9.1f} {s.deadline_misses:7d} "
        f"{s.skipped:8d}"
    )


def main(argv: list[str] | None = None) -> int:
    """Run the three cases and print one table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ticks", type=int, default=5000, help="ticks per case")
    p.add_argument("--period", type=float, default=1e-3, help="control period [s]")
    args = p.parse_args(argv)
    task = two_panda_wall_task()
    nv = [r.model.nv for r in task.scene.robots]
    sim = task.simulator(dt=args.period, integrator="euler")
    fake = FakeRobot(sim, task.initial_state)
    m0 = fake.read()
    mic = task.make_controller("mic")
    warm = getattr(mic, "warm_up", None)
    if callable(warm):
        warm()
    cases = [
        ("loop only", _Const(nv), _Stored(m0, args.period)),
        ("MIC, stored measurement", mic, _Stored(m0, args.period)),
        ("MIC + FakeRobot", mic, FakeRobot(task.simulator(dt=args.period, integrator="euler"), task.initial_state)),
    ]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{args.ticks} ticks per case at {1 / args.period:.0f} Hz; load average {load:.1f} on {os.cpu_count()} cores")
    print(
        f"{'case':<26} {'lat med':>8} {'lat p99':>8} {'lat max':>9} {'jit med':>8} {'jit p99':>8} {'jit max':>9}"
        "  misses  skipped"
    )
    print(f"{'':<26} {'[us]':>8} {'[us]':>8} {'[us]':>9} {'[us]':>8} {'[us]':>8} {'[us]':>9}")
    for name, ctl, robot in cases:
        loop = FixedRateLoop(ctl, robot, args.period, watchdog=Watchdog(max_faults=0))  # type: ignore[arg-type]
        res = loop.run(args.ticks)
        print(_row(name, res.stats))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
