"""The plant's check of a controller's answer, and the error that ends a run whose controller failed.

:class:`CommandCheck` turns one :class:`~mic_pin.core.control.ControlOutput` per tick into the stacked torque
command the actuators hold. The fast path is one concatenation, a dtype test, a shape test and a finite sum; only a
failing output is examined arm by arm for a precise error.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from mic_pin.core.control import ControlOutput
from mic_pin.exceptions import ControllerError, ControllerFailureError, InvalidInputError, ShapeError

__all__ = ["CommandCheck", "controller_failure"]

_REAL_KINDS = "fiu"  # float, signed and unsigned integers (no complex, bool, string or object arrays)
_add_reduce = np.add.reduce  # ndarray.sum without its Python wrapper (the same pairwise sum)
_concatenate = np.concatenate


class CommandCheck:
    """Turns a controller's output into the stacked command [N m] (arms in order), or raises naming the fault.

    Args:
        nv_arms: Per arm, the number of joints.
    """

    def __init__(self, nv_arms: Sequence[int]) -> None:
        self.nv_arms = [int(n) for n in nv_arms]
        self.n_tau = sum(self.nv_arms)
        self._shape = (self.n_tau,)
        self._n_arms = len(self.nv_arms)

    def __call__(self, out: ControlOutput) -> np.ndarray:
        """The stacked command of ``out`` (float, shape (Σ nv_i,)).

        Raises:
            InvalidInputError: not a ControlOutput, or torques that are not real numbers.
            ShapeError: the wrong number of arms or of joints for an arm.
            ControllerError: non-finite torques (or finite ones whose sum overflows).
        """
        try:
            tau = out.tau
            raw = _concatenate(tau) if len(tau) else np.zeros(0)
        except (AttributeError, TypeError, ValueError):
            raw = None
        if raw is None or raw.dtype.kind not in _REAL_KINDS or raw.shape != self._shape or len(tau) != self._n_arms:
            self._explain(out)
        assert raw is not None
        cmd = raw.astype(float, copy=False)
        # NaN or inf anywhere makes the sum non-finite (so does overflow); a finite sum of squares (cheaper than the
        # sum) rules both out, so the sum is taken only when it is not
        if not math.isfinite(cmd.dot(cmd)) and not math.isfinite(_add_reduce(cmd)):
            raise ControllerError(f"the controller returned non-finite torques {cmd}", value=cmd)
        return cmd

    def _explain(self, out: object) -> None:
        """Raise the precise error for an output the fast path refused."""
        if not isinstance(out, ControlOutput):
            raise InvalidInputError(
                f"controller.compute must return a ControlOutput, got {type(out).__name__}",
                name="controller",
                value=out,
            )
        tau = out.tau
        if isinstance(tau, (str, bytes)) or not hasattr(tau, "__len__") or not hasattr(tau, "__getitem__"):
            raise InvalidInputError(
                f"ControlOutput.tau must be a list of per-arm torque vectors, got {type(tau).__name__}",
                name="ControlOutput.tau",
                value=tau,
            )
        if len(tau) != self._n_arms:
            raise ShapeError("ControlOutput.tau (arms)", (self._n_arms,), (len(tau),))
        for i, nv in enumerate(self.nv_arms):
            name = f"ControlOutput.tau[{i}]"
            try:
                arr = np.asarray(tau[i])
            except (TypeError, ValueError) as e:  # ragged nested sequences
                raise InvalidInputError(f"{name} must be a real vector, got {tau[i]!r}", name=name, value=tau[i]) from e
            if arr.dtype.kind not in _REAL_KINDS:
                raise InvalidInputError(
                    f"{name} must hold real numbers, got dtype {arr.dtype}", name=name, value=tau[i]
                )
            if arr.shape != (nv,):
                raise ShapeError(name, (nv,), arr.shape)
        raise ShapeError("ControlOutput.tau", self._shape, (-1,))  # pragma: no cover - one of the above holds


def controller_failure(cause: Exception, t: float, call: str) -> ControllerFailureError:
    """The error ending a run whose controller failed in ``call`` at time ``t`` [s] (raise it ``from cause``)."""
    return ControllerFailureError(f"the controller failed in {call}: {type(cause).__name__}: {cause}", time=t)
