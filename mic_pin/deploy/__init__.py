"""Deployment: a fixed-rate loop around any controller and a robot driver, with a watchdog and timing statistics.

- :mod:`~mic_pin.deploy.loop`: :class:`FixedRateLoop`, the :class:`RobotInterface` protocol (``read()`` ->
  Measurement, ``write(tau)``), :class:`Watchdog`, :class:`LoopResult` / :class:`LoopStats`;
- :mod:`~mic_pin.deploy.fake`: :class:`FakeRobot`, mic-pin's plant behind a driver-like interface with latency,
  jitter, dropped and corrupt packets.

It sits beside :mod:`mic_pin.scenarios` (above the controllers and the plant): the loop itself needs only
:mod:`mic_pin.core`; the fake robot wraps :mod:`mic_pin.sim`. ``docs/deploy.md`` describes how a real driver
(libfranka / franky, ur_rtde) would connect.
"""

from mic_pin.deploy.fake import FakeRobot
from mic_pin.deploy.loop import TICK_STATUS, FixedRateLoop, LoopResult, LoopStats, RobotInterface, Watchdog

__all__ = ["TICK_STATUS", "FakeRobot", "FixedRateLoop", "LoopResult", "LoopStats", "RobotInterface", "Watchdog"]
