"""Backend settings of the internal-force QP and the tolerances its solutions are accepted with.

Every tolerance is relative to the scale of the object wrench, :func:`wrench_scale` = ``max(1, |w|_inf)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mic_pin.exceptions import InvalidInputError

__all__ = [
    "BIG",
    "DEFAULT_SETTINGS",
    "EQ_SKIP",
    "EQ_TOL",
    "FEAS_TOL",
    "MAX_INPUT",
    "PERSISTENT_SETTINGS",
    "array_max",
    "array_min",
    "change_tolerance",
    "check_magnitude",
    "wrench_scale",
]

#: Backend settings used unless overridden (tight enough for the 1e-8 equality and the constraint checks).
DEFAULT_SETTINGS: dict[str, dict[str, Any]] = {
    "osqp": {"eps_abs": 1e-7, "eps_rel": 1e-7, "polishing": True, "max_iter": 4000, "raise_error": False},
    "proxqp": {"eps_abs": 1e-9, "eps_rel": 0.0},
    "clarabel": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10},
}

#: OSQP settings of :class:`~mic_pin.internal_forces.persistent.InternalForceQP` (looser ADMM tolerance: polishing
#: gives the accurate solution).
PERSISTENT_SETTINGS: dict[str, Any] = {
    "eps_abs": 1e-3,
    "eps_rel": 1e-3,
    "polishing": True,
    "max_iter": 4000,
    "check_termination": 5,
    "alpha": 1.0,
}

EQ_SKIP = 1e-11  # relative equality residual below which no projection is made
EQ_TOL = 1e-10  # relative equality residual accepted (after the projection it is at rounding level)
FEAS_TOL = 1e-6  # relative inequality violation accepted
BIG = 1e30  # OSQP_INFTY: bounds beyond are infinite
#: Inputs (w, G, F_int, torque-limit data) with an entry of this magnitude or more are rejected: the relative
#: tolerances lose their meaning and OSQP reads 1e30 as infinity.
MAX_INPUT = 1e15


#: ``np.maximum.reduce``: what ``ndarray.max()`` calls, without its Python-level wrapper (called every tick).
array_max = np.maximum.reduce
#: ``np.minimum.reduce``, the same way for ``ndarray.min()``.
array_min = np.minimum.reduce


def wrench_scale(w: np.ndarray) -> float:
    """``max(1, |w|_inf)``: the scale the relative tolerances refer to [N, N m]."""
    return max(1.0, float(array_max(abs(w))))


def change_tolerance(a: np.ndarray) -> float:
    """``1e-12 (1 + |a|_inf)``: below this, a matrix differing from ``a`` counts as unchanged."""
    return 1e-12 * (1.0 + float(array_max(abs(a), axis=None)))


def check_magnitude(name: str, a: np.ndarray) -> None:
    """Raise InvalidInputError when a (finite) entry of ``a`` has magnitude >= :data:`MAX_INPUT`.

    Raises:
        InvalidInputError: names ``name``, the magnitude and the valid range.
    """
    mag = float(array_max(abs(a), axis=None)) if a.size else 0.0
    if mag >= MAX_INPUT:
        raise InvalidInputError(
            f"{name} has an entry of magnitude {mag:.3g}; valid: |entries| < {MAX_INPUT:g} [N, N m] (beyond, the "
            "QP's relative tolerances are meaningless and OSQP reads 1e30 as infinity)",
            name=name,
            value=mag,
        )
