r"""The warm start: the command a controller would already be applying when a run starts, as a fixed point.

A plant's first measurement is taken under the torque applied *before* the first command. Started from zero (the
arms limp on the object), the first wrist wrenches carry a phantom contact of about the object's weight and the
first command a torque spike that no running controller would produce. The warm start finds instead the command
:math:`\tau_0` the controller returns on the initial measurement taken **under** :math:`\tau_0`:

.. math:: \tau_0 = \mathrm{controller}(\mathrm{measure}(\tau_0))

by fixed-point iteration from an initial command: measure under the applied command, compute (the controller
reset after each evaluation, so every evaluation is a first tick), apply the result, until the command changes by
less than ``rtol * max(1, ||τ||)`` or ``max_iter`` evaluations. MIC and OIC converge in a few iterations; a per-arm
impedance much more slowly (it may end at the cap: :attr:`WarmStart.converged` says so).

Any plant can use it: :class:`mic_pin.sim.Simulator` (``run(..., warm_start=True)``) passes its constrained
dynamics as ``measure`` and its actuator reset as ``apply``; a MuJoCo plant would pass ``mj_forward`` and the
constraint forces. On a real robot the iteration needs the robot to hold each command (a static pose, the object
held): it is a simulation tool.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from mic_pin.core.control import Controller, ControlOutput, Measurement
from mic_pin.exceptions import InvalidInputError, NotPositiveError

__all__ = ["WarmStart", "stack_torques", "warm_start"]


class WarmStart(NamedTuple):
    """The result of :func:`warm_start`.

    Attributes:
        command: τ₀, the stacked joint torques [N m] over the arms (the last one applied).
        iterations: Controller evaluations made.
        last_change: ||τ_k - τ_{k-1}|| of the last iteration [N m].
        converged: Whether the last change was within the tolerance.
    """

    command: np.ndarray
    iterations: int
    last_change: float
    converged: bool


def stack_torques(output: ControlOutput) -> np.ndarray:
    """The per-arm torques of a :class:`ControlOutput` stacked into one float vector [N m]."""
    return np.concatenate([np.asarray(t, dtype=float).reshape(-1) for t in output.tau])


def warm_start(
    controller: Controller,
    measure: Callable[[], Measurement],
    apply: Callable[[np.ndarray], None],
    initial: np.ndarray,
    *,
    max_iter: int = 100,
    rtol: float = 1e-9,
    command: Callable[[ControlOutput], np.ndarray] = stack_torques,
) -> WarmStart:
    r"""Iterate :math:`\tau \leftarrow \mathrm{controller}(\mathrm{measure}())` with :math:`\tau` applied in between.

    Each iteration: ``measure()`` the initial state under the currently applied command, ``controller.compute``,
    ``controller.reset()``, ``apply(τ)``. The caller restores anything else ``measure`` may advance (a sensor noise
    sequence) and resets the controller before the run.

    Args:
        controller: Anything with ``reset()`` and ``compute(Measurement) -> ControlOutput``.
        measure: The measurement of the initial state under the applied command.
        apply: Makes ``τ`` (stacked [N m]) the applied command (e.g. actuators at rest at that output).
        initial: The command applied at the start (stacked [N m]; e.g. the held command, often zero).
        max_iter: Iteration cap (>= 1).
        rtol: Relative tolerance on the change of the command.
        command: Turns a :class:`ControlOutput` into the stacked command (default :func:`stack_torques`; a plant
            passes its own checks here).

    Returns:
        A :class:`WarmStart`.

    Raises:
        NotPositiveError: ``max_iter`` < 1 or ``rtol`` <= 0.
        InvalidInputError: a non-finite initial command.
        Exception: whatever ``measure``, ``controller.compute``, ``command`` or ``apply`` raise (unchanged).
    """
    if int(max_iter) < 1:
        raise NotPositiveError("max_iter", max_iter)
    if not (rtol > 0 and math.isfinite(rtol)):
        raise NotPositiveError("rtol", rtol)
    tau = np.array(initial, dtype=float)
    if not np.all(np.isfinite(tau)):
        raise InvalidInputError("warm_start: the initial command must be finite", name="initial", value=initial)
    change = math.inf
    it = 0
    while it < max_iter and change > rtol * max(1.0, float(np.linalg.norm(tau))):
        it += 1
        meas = measure()
        cmd = command(controller.compute(meas))
        controller.reset()
        change = float(np.linalg.norm(cmd - tau))
        apply(cmd)
        tau = np.array(cmd, dtype=float)
    return WarmStart(tau, it, change, change <= rtol * max(1.0, float(np.linalg.norm(tau))))
