"""A fake robot for the deployment loop: mic-pin's own plant behind a driver-like read/write, with faults.

:class:`FakeRobot` wraps a :class:`mic_pin.sim.Simulator` as a :class:`~mic_pin.deploy.loop.RobotInterface`:
``read()`` returns the plant's measurement at its current state (the sensor timing of
:meth:`mic_pin.sim.Simulator.run`: wrist wrenches under the torque held until the tick), after a communication
delay (``latency`` plus half-normal ``jitter``, slept with the loop's sleep function); ``write(tau)`` holds the
torque and advances the plant by one control period (lock-step: the plant's time follows the ticks, not the wall
clock, so a run is reproducible). Faults, drawn from a seeded generator:

- a **dropped packet** (probability ``drop``): ``read()`` returns the previous measurement again (its stamp
  repeats, which the controllers' clock rule rejects);
- a **corrupt packet** (probability ``corrupt``): a NaN in one wrist wrench;
- a **stall** at given tick indices (``stalls``: {tick: seconds}): an extra delay, e.g. longer than a period.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace

import numpy as np

from mic_pin.core.control import Measurement
from mic_pin.exceptions import InvalidInputError
from mic_pin.sim import Simulator, State

__all__ = ["FakeRobot"]


class FakeRobot:
    """mic-pin's plant as a robot driver with latency, jitter, dropped and corrupt packets (see the module doc).

    Args:
        simulator: The plant (its control period is the tick's plant time).
        state: Initial state (default: the simulator's current one).
        latency: Mean read delay [s] (>= 0).
        jitter: Scale of the half-normal extra delay [s] (>= 0).
        drop: Probability of a dropped packet per read.
        corrupt: Probability of a NaN wrist wrench per read.
        stalls: Extra delays [s] at given read indices.
        seed: Seed of the fault generator.
        sleep: How delays are spent (default :func:`time.sleep`; tests pass a virtual clock's).

    Attributes:
        reads: Reads made.
        writes: Writes made.
        dropped: Dropped packets served.
        corrupted: Corrupt packets served.

    Raises:
        InvalidInputError: negative delays or probabilities outside [0, 1].
    """

    def __init__(
        self,
        simulator: Simulator,
        state: State | None = None,
        *,
        latency: float = 0.0,
        jitter: float = 0.0,
        drop: float = 0.0,
        corrupt: float = 0.0,
        stalls: Mapping[int, float] | None = None,
        seed: int = 0,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        for name, val, hi in (("latency", latency, np.inf), ("jitter", jitter, np.inf), ("drop", drop, 1.0)):
            if not (0.0 <= float(val) <= hi):
                raise InvalidInputError(f"FakeRobot.{name} must be in [0, {hi}], got {val}", name=name, value=val)
        if not (0.0 <= float(corrupt) <= 1.0):
            raise InvalidInputError(f"FakeRobot.corrupt must be in [0, 1], got {corrupt}", name="corrupt")
        self.sim = simulator
        if state is not None:
            simulator.reset(state)
        self.latency, self.jitter, self.drop, self.corrupt = float(latency), float(jitter), float(drop), float(corrupt)
        self.stalls = dict(stalls or {})
        self.rng = np.random.default_rng(seed)
        self._sleep = sleep
        self._nv = [r.model.nv for r in simulator.scene.robots]
        self._last: Measurement | None = None
        self.reads = self.writes = self.dropped = self.corrupted = 0

    def _measure(self) -> Measurement:
        st = self.sim.state()
        ev = self.sim.evaluate()
        return Measurement(
            t=float(st.t),
            q=[np.array(x) for x in st.q],
            v=[np.array(x) for x in st.v],
            object_pose=st.object_pose,
            object_twist=np.array(st.object_twist),
            wrist_wrenches=[np.array(w) for w in ev.wrist_wrenches],
        )

    def read(self) -> Measurement:
        """The measurement after the delay; a repeated one (dropped) or a NaN wrench (corrupt) by chance."""
        k = self.reads
        self.reads += 1
        delay = self.latency + self.jitter * abs(float(self.rng.standard_normal())) + self.stalls.get(k, 0.0)
        u_drop, u_bad = self.rng.random(2)
        if delay > 0:
            self._sleep(delay)
        if self._last is not None and u_drop < self.drop:
            self.dropped += 1
            return self._last
        m = self._measure()
        self._last = m
        if u_bad < self.corrupt:
            self.corrupted += 1
            bad = [w.copy() for w in m.wrist_wrenches]
            bad[0][0] = np.nan
            return replace(m, wrist_wrenches=bad)
        return m

    def write(self, tau: Sequence[np.ndarray]) -> None:
        """Hold ``tau`` (per arm [N m]) for one control period of the plant."""
        self.writes += 1
        cmd = np.concatenate([np.asarray(x, dtype=float).reshape(-1) for x in tau])
        self.sim.step(cmd, n=self.sim.substeps)
