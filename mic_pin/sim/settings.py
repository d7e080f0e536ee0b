"""Checks of the :class:`~mic_pin.sim.Simulator`'s numeric settings that plain positivity does not cover.

A setting the plant squares (``max_speed``, ``baumgarte``) must keep a finite square; the control period must be an
integer multiple of the physics step; the proximal solver's iteration cap must fit a C int.
"""

from __future__ import annotations

import math

from mic_pin.exceptions import InvalidInputError, NotPositiveError
from mic_pin.validation import as_positive

__all__ = ["MAX_SQUARED_SETTING", "iteration_cap", "squarable", "substeps_of"]

#: Largest value of a setting the plant squares: its square stays a finite float.
MAX_SQUARED_SETTING = 1e150


def squarable(value: object, name: str) -> float:
    """``value`` as a float in (0, :data:`MAX_SQUARED_SETTING`], else a typed error."""
    x = as_positive(value, name)
    if x > MAX_SQUARED_SETTING:
        raise InvalidInputError(
            f"{name} must be <= {MAX_SQUARED_SETTING:g} (the plant uses its square), got {x:g}", name=name, value=value
        )
    return x


def iteration_cap(value: object, name: str = "prox_max_iter") -> int:
    """``value`` as an int in [1, 2**31 - 1], else a typed error."""
    try:
        n = int(value)  # type: ignore[call-overload]
    except (TypeError, ValueError, OverflowError) as e:
        raise NotPositiveError(name, value) from e
    if n < 1:
        raise NotPositiveError(name, value)
    if n > 2**31 - 1:
        raise InvalidInputError(f"{name} must be <= 2**31 - 1, got {n}", name=name, value=value)
    return n


def substeps_of(dt: float, control_period: float) -> int:
    """The physics steps per control period (``control_period`` / ``dt``, an integer), else a typed error."""
    ratio = control_period / dt
    substeps = round(ratio) if math.isfinite(ratio) else 0
    if substeps < 1 or abs(ratio - substeps) > 1e-6 * max(1.0, ratio):
        raise InvalidInputError(
            f"control_period ({control_period:g} s) must be an integer multiple of dt ({dt:g} s)",
            name="control_period",
            value=control_period,
        )
    return substeps
