"""Actuator model: a 2nd-order Butterworth low-pass on the commanded torque (the paper's B.18) and saturation.

One :class:`ActuatorBank` serves all joints of all arms (vectorised). The filter

.. math:: \\ddot y = \\omega_0^2 (u - y) - \\sqrt 2\\, \\omega_0 \\dot y

is advanced *exactly* over each physics step for the zero-order-held input u (matrix exponential of the 2x2
system, computed once per joint). Order (per arm, :class:`~mic_pin.sim.scene.Actuator`):

- ``filter_then_saturate`` (default): applied = clip(y, ±limit), u = command.
- ``saturate_then_filter``: applied = y, u = clip(command, ±limit).

Without a filter the applied torque is clip(command, ±limit). The filter starts at rest (y = ẏ = 0), i.e. the
motors deliver no torque before the first command.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mic_pin.sim.scene import Actuator

__all__ = ["ActuatorBank", "butterworth2_step"]


def butterworth2_step(cutoff: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation (A_d (2x2), B_d (2,)) of the unit-gain 2nd-order Butterworth at ω0 = cutoff.

    State (y, ẏ); x_{k+1} = A_d x_k + B_d u_k.
    """
    from scipy.linalg import expm  # lazy: keep ``import mic_pin`` light

    w = float(cutoff)
    A = np.array([[0.0, 1.0], [-w * w, -np.sqrt(2.0) * w]])
    B = np.array([0.0, w * w])
    aug = np.zeros((3, 3))
    aug[:2, :2] = A * dt
    aug[:2, 2] = B * dt
    E = expm(aug)
    return E[:2, :2].copy(), E[:2, 2].copy()


class ActuatorBank:
    """All joints' actuators.

    Args:
        actuators: One :class:`~mic_pin.sim.scene.Actuator` per arm.
        limits: Per arm the torque limits [N m] (inf for none).
        dt: Physics step [s] (the filter is advanced once per step).
    """

    def __init__(self, actuators: Sequence[Actuator], limits: Sequence[np.ndarray], dt: float) -> None:
        self.limit = np.concatenate([np.asarray(lim, dtype=float) for lim in limits]) if len(limits) else np.zeros(0)
        n = self.limit.size
        self.filtered = np.zeros(n, dtype=bool)
        self.pre_sat = np.zeros(n, dtype=bool)  # saturate the command before the filter
        self.a11, self.a12, self.a21, self.a22 = (np.zeros(n) for _ in range(4))
        self.b1, self.b2 = np.zeros(n), np.zeros(n)
        i = 0
        for act, lim in zip(actuators, limits):
            m = np.size(lim)
            sl = slice(i, i + m)
            if act.cutoff is not None:
                Ad, Bd = butterworth2_step(float(act.cutoff), dt)
                self.filtered[sl] = True
                self.a11[sl], self.a12[sl], self.a21[sl], self.a22[sl] = Ad[0, 0], Ad[0, 1], Ad[1, 0], Ad[1, 1]
                self.b1[sl], self.b2[sl] = Bd
                self.pre_sat[sl] = act.order == "saturate_then_filter"
            i += m
        self.any_filter = bool(self.filtered.any())
        self.limited = bool(np.any(np.isfinite(self.limit)))
        self._neg = -self.limit
        self.y = np.zeros(n)
        self.yd = np.zeros(n)

    def reset(self, y: np.ndarray | None = None) -> None:
        """Filter at rest at output ``y`` (zeros by default)."""
        self.y = np.zeros_like(self.limit) if y is None else np.array(y, dtype=float)
        self.yd = np.zeros_like(self.limit)

    def output(self, command: np.ndarray) -> np.ndarray:
        """Torque delivered now [N m] for the held ``command`` (does not advance the filter)."""
        if not self.any_filter:
            return np.minimum(np.maximum(command, self._neg), self.limit) if self.limited else command.copy()
        out = np.where(self.filtered, self.y, command)
        return np.where(self.pre_sat, out, np.minimum(np.maximum(out, self._neg), self.limit))

    def advance(self, command: np.ndarray) -> None:
        """Advance the filter states by one physics step under the held ``command``."""
        if not self.any_filter:
            return
        u = np.where(self.pre_sat, np.clip(command, -self.limit, self.limit), command)
        y, yd = self.y, self.yd
        self.y = np.where(self.filtered, self.a11 * y + self.a12 * yd + self.b1 * u, 0.0)
        self.yd = np.where(self.filtered, self.a21 * y + self.a22 * yd + self.b2 * u, 0.0)

    def state(self) -> np.ndarray:
        """Filter state (y, ẏ) stacked, shape (2, n)."""
        return np.stack([self.y, self.yd])
