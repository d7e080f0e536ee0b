"""The contract between the plant and every controller: measurements in, joint torques out.

A controller sees only its own models and a :class:`Measurement`; it never reads the simulator. The simulator
(:mod:`mic_pin.sim`) produces measurements and applies :attr:`ControlOutput.tau`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
import pinocchio as pin

from mic_pin.core.events import RunEvent

__all__ = ["ControlOutput", "Controller", "Measurement"]


@dataclass
class Measurement:
    """What the sensors report at one control tick.

    Attributes:
        t: Time [s].
        q: Per arm, joint positions [rad] (shape (nq_i,)).
        v: Per arm, joint velocities [rad/s] (shape (nv_i,)).
        object_pose: Object CoM frame in the world.
        object_twist: Object twist (v_G, omega) [m/s, rad/s], world-aligned at the CoM (LOCAL_WORLD_ALIGNED).
        wrist_wrenches: Per arm, the wrench (f, n) [N, N m] that the end-effector applies on the object,
            world-aligned, at the EE frame origin.
    """

    t: float
    q: list[np.ndarray]
    v: list[np.ndarray]
    object_pose: pin.SE3
    object_twist: np.ndarray
    wrist_wrenches: list[np.ndarray]


@dataclass
class ControlOutput:
    """A controller's answer at one tick.

    Attributes:
        tau: Per arm, commanded joint torques [N m] (shape (nv_i,)).
        diagnostics: Named arrays recorded by the simulator as ``ctrl/<name>`` (errors, estimates, ...).
        events: What happened at this tick that a user should know (e.g. a QP fallback); the simulator keeps
            them in :attr:`mic_pin.sim.SimResult.events`.
    """

    tau: list[np.ndarray]
    diagnostics: dict[str, np.ndarray] = field(default_factory=dict)
    events: tuple[RunEvent, ...] = ()


@runtime_checkable
class Controller(Protocol):
    """Anything with ``reset()`` and ``compute(measurement) -> ControlOutput``."""

    def reset(self) -> None:
        """Forget internal state (filters, finite-difference histories)."""

    def compute(self, measurement: Measurement) -> ControlOutput:
        """Joint torques for this tick."""
        ...
