"""The plant's own run-time events, detected at every control tick: one event per *entry* into a condition.

:class:`PlantWatch` looks at each tick's state and command and appends a :class:`~mic_pin.core.events.RunEvent`
when a condition starts (not while it lasts; it must end before it is reported again):

- ``torque_saturation``: a joint's command exceeds its actuator's torque limit (the actuators clip it);
- ``joint_limit``: a joint is at or beyond a URDF position limit (the plant's limit law then pushes back,
  :mod:`mic_pin.sim.limits`);
- ``velocity_limit``: a joint's speed exceeds its URDF velocity limit (reported, not enforced);
- ``contact_lost``: a wall that was touching the object at the previous tick no longer is.

:func:`warm_start_event` makes the ``warm_start_not_converged`` event of :meth:`mic_pin.sim.Simulator.run`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from mic_pin.core.events import RunEvent
from mic_pin.sim.forces import Interaction
from mic_pin.sim.kernels import checked_call, entry_point, watch_flags
from mic_pin.sim.limits import JointTable

if TYPE_CHECKING:
    from mic_pin.core.robots import Robot

__all__ = ["PlantWatch", "warm_start_event"]

_watch_flags = checked_call(watch_flags)  # (ahead of time where the types allow)


class PlantWatch:
    """Entry detection of the plant's conditions over a run (see the module docstring).

    Args:
        table: The arms' one-DOF joints (limits) of the combined model.
        torque_limits: The stacked per-joint torque limits of the actuators [N m] (inf: none).
        arm_of_torque: The arm of each stacked torque entry.
        joint_of_torque: A name for each stacked torque entry.
    """

    def __init__(
        self,
        table: JointTable,
        torque_limits: np.ndarray,
        arm_of_torque: np.ndarray,
        joint_of_torque: list[str],
    ) -> None:
        self.table = table
        self._tlim = np.asarray(torque_limits, dtype=float)
        self._tarm, self._tname = np.asarray(arm_of_torque, dtype=int), list(joint_of_torque)
        self._check_torque = bool(np.any(np.isfinite(self._tlim)))
        self._pi = np.flatnonzero(np.isfinite(table.lower) | np.isfinite(table.upper))
        self._vi = np.flatnonzero(np.isfinite(table.velocity))
        self._pq, self._lo, self._up = _index(table.iq[self._pi]), table.lower[self._pi], table.upper[self._pi]
        self._vv, self._vmax = _index(table.iv[self._vi]), table.velocity[self._vi]
        # the compiled first look (watch_flags): which conditions hold anywhere
        self._k_q = np.asarray(table.iq[self._pi], dtype=np.int64)
        self._k_v = np.asarray(table.iv[self._vi], dtype=np.int64)
        self._k_bounds = np.ascontiguousarray(np.stack([self._lo, self._up], axis=1).reshape(-1, 2), dtype=float)
        self._k_tlim = self._tlim if self._check_torque else np.zeros(0)
        self._k_vmax = np.ascontiguousarray(self._vmax, dtype=float)
        self.reset()

    @classmethod
    def of(cls, table: JointTable, torque_limits: np.ndarray, robots: Sequence[Robot]) -> PlantWatch:
        """The watch of a scene's arms (``robots`` in order; their joints' torques stacked as the actuators')."""
        arm = [i for i, r in enumerate(robots) for _ in range(r.nv)]
        models = [r.model for r in robots]
        names = [str(m.names[j]) for m in models for j in range(1, m.njoints) for _ in range(m.nvs[j])]
        return cls(table, torque_limits, np.array(arm, dtype=int), names)

    def reset(self) -> None:
        """Forget the conditions (start of a run)."""
        self._sat: np.ndarray | None = None  # None: the condition holds nowhere
        self._at: np.ndarray | None = None
        self._fast: np.ndarray | None = None
        self._touching = False

    def check(
        self, t: float, q: np.ndarray, v: np.ndarray, cmd: np.ndarray, frc: Interaction, out: list[RunEvent]
    ) -> None:
        """Append to ``out`` the events of the conditions that start at this tick (time ``t`` [s])."""
        self._check(t, q, v, cmd, frc, out, _watch_flags)

    def owned_check(self) -> Callable[[float, np.ndarray, np.ndarray, np.ndarray, Interaction, list[RunEvent]], None]:
        """:meth:`check` for the simulator's own vectors: the compiled first look at its entry point.

        The same events, without the type check of every kernel call (:func:`mic_pin.sim.kernels.entry_point`):
        q, v and the command must be C-contiguous float64 vectors (the simulator's state and its checked command
        are), which the closure does not check.
        """
        z = np.zeros(1)
        kernel = entry_point(watch_flags, z, self._k_tlim, z, self._k_q, self._k_bounds, z, self._k_v, self._k_vmax)
        check = self._check

        def owned(
            t: float, q: np.ndarray, v: np.ndarray, cmd: np.ndarray, frc: Interaction, out: list[RunEvent]
        ) -> None:
            check(t, q, v, cmd, frc, out, kernel)

        return owned

    def _check(
        self,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        cmd: np.ndarray,
        frc: Interaction,
        out: list[RunEvent],
        kernel: Callable[..., int],
    ) -> None:
        """:meth:`check` with the compiled first look ``kernel`` (type-checked or at its entry point)."""
        flags = kernel(cmd, self._k_tlim, q, self._k_q, self._k_bounds, v, self._k_v, self._k_vmax)
        if self._check_torque and (self._sat is not None or flags & 1):
            self._sat = _entered(np.abs(cmd) - self._tlim, self._sat, t, out, self._torque_event, cmd)
        if self._pi.size and (self._at is not None or flags & 2):
            x = q[self._pq]
            excess = np.maximum(x - self._up, self._lo - x)
            self._at = _entered(excess, self._at, t, out, self._limit_event, x, True)
        if self._vi.size and (self._fast is not None or flags & 4):
            xd = v[self._vv]
            self._fast = _entered(np.abs(xd) - self._vmax, self._fast, t, out, self._speed_event, xd)
        touching = frc.points.shape[0] > 0  # a wall acts on a contact point behind it
        if self._touching and not touching:
            out.append(RunEvent(t, "contact_lost", "the object lost contact with the walls it was touching"))
        self._touching = touching

    def _torque_event(self, t: float, i: int, tau: float) -> RunEvent:
        arm = int(self._tarm[i])
        return RunEvent(
            t,
            "torque_saturation",
            f"arm {arm} joint {self._tname[i]}: command {tau:.4g} N m beyond its limit ±{self._tlim[i]:.4g} N m",
            arm=arm,
            value=tau,
        )

    def _limit_event(self, t: float, k: int, x: float) -> RunEvent:
        tb = self.table
        i = int(self._pi[k])
        side, lim = ("upper", tb.upper[i]) if x >= tb.upper[i] else ("lower", tb.lower[i])
        arm = int(tb.arm[i])
        return RunEvent(
            t,
            "joint_limit",
            f"arm {arm} joint {tb.name[i]} at {x:.6g} reached its {side} limit {lim:.6g}",
            arm=arm,
            value=x,
        )

    def _speed_event(self, t: float, k: int, xd: float) -> RunEvent:
        tb = self.table
        i = int(self._vi[k])
        arm = int(tb.arm[i])
        return RunEvent(
            t,
            "velocity_limit",
            f"arm {arm} joint {tb.name[i]} speed {abs(xd):.6g} beyond its limit {tb.velocity[i]:.6g}",
            arm=arm,
            value=xd,
        )


def warm_start_event(t: float, iterations: int, last_change: float) -> RunEvent:
    """The event of a warm start that stopped at its iteration cap (``last_change`` [N m])."""
    return RunEvent(
        t,
        "warm_start_not_converged",
        f"the warm start stopped after {iterations} iterations with a last change of {last_change:.3g} N m: "
        "the first ticks start from an unconverged torque",
        value=float(last_change),
    )


def _index(idx: np.ndarray) -> slice | np.ndarray:
    """``idx`` as a slice when it is a contiguous ascending range (cheaper to index with), else itself."""
    if idx.size and bool(np.all(np.diff(idx) == 1)):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


def _entered(
    excess: np.ndarray,
    before: np.ndarray | None,
    t: float,
    out: list[RunEvent],
    make: Callable[[float, int, float], RunEvent],
    x: np.ndarray,
    inclusive: bool = False,
) -> np.ndarray | None:
    """Where the condition ``excess > 0`` (``>= 0`` if ``inclusive``) holds now (None: nowhere).

    An event ``make(t, i, x[i])`` for every i where it holds now and did not ``before``.
    """
    top = max(excess.tolist())  # a Python max: numpy's reductions cost more on a few entries
    if top < 0.0 or (top == 0.0 and not inclusive):
        return None
    now = excess >= 0.0 if inclusive else excess > 0.0
    new = now if before is None else now & ~before
    if new.any():
        out.extend(make(t, int(i), float(x[i])) for i in np.flatnonzero(new))
    return now
