"""The typed result of the internal-force QP: the EE wrenches, the verdict (found / fallback / reason) and checks."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from mic_pin.internal_forces.certify import QPVerdict
from mic_pin.internal_forces.contacts import FrictionMargins
from mic_pin.internal_forces.layout import QPLayout, to_world
from mic_pin.internal_forces.min_norm import min_norm

__all__ = ["PERSISTENT_SOLVER", "InternalForceResult", "new_result", "object_frame_result"]

#: ``InternalForceResult.solver`` of the persistent path.
PERSISTENT_SOLVER = "osqp (persistent)"


@dataclass(frozen=True, eq=False)
class InternalForceResult:
    """EE wrenches chosen by the internal-force QP (or the documented fallback). Never NaN.

    Attributes:
        wrenches: Per contact, the wrench the EE applies on the object, world-aligned at the contact point
            [N, N m] (shape (dim_i,)); for a 3-D point contact the force only.
        F_e: The same, stacked ((sum dim_i,)).
        found: ``verdict`` is SOLVED: ``F_e`` is feasible and optimal, its KKT residuals within the documented
            tolerances (:mod:`mic_pin.internal_forces.certify`).
        fallback: Not found: ``F_e`` is the fallback, the best feasible point known when ``verdict`` is
            BUDGET_EXHAUSTED (or, with none known, as for INFEASIBLE) and ``G# w + (1 - G# G) F_int_ref`` (the
            min-norm ``G# w`` for ``F_int_ref = 0``) when the QP is certified INFEASIBLE.
        reason: ``"optimal"`` when found; otherwise why (backend status, violated constraint families).
        equality_residual: ``||G F_e - w||_2`` (Euclidean norm, so frame independent; >= every component)
            [N, N m].
        constraint_violation: Largest violation by ``F_e`` of the other rows (friction pyramid, normal bounds,
            torsion, zero tangential torques, torque limits; >= 0) [N, N m].
        friction_margins: Margins inside the TRUE cones (see :class:`FrictionMargins`). Results of
            :class:`~mic_pin.internal_forces.persistent.InternalForceQP` compute them on first access (from the
            solution they keep), not in the tick.
        solver: Backend name (``"osqp (persistent)"`` for the persistent path).
        status: The backend's own status string; the persistent path also reports ``"solved (previous active
            set)"``, ``"solved (active set corrected)"`` (no OSQP call) and ``"solved (exact on OSQP's active
            set)"`` (OSQP's point replaced by the exact KKT point of its active set).
        solve_time: Wall time of the whole call (checks, assembly, solve, post-processing) [s].
        iterations: Backend iterations (OSQP; 0 when no OSQP call was made), or -1 when not reported.
        verdict: :class:`~mic_pin.internal_forces.certify.QPVerdict`: SOLVED, INFEASIBLE (certified) or
            BUDGET_EXHAUSTED.
        certificate: How the verdict was reached: the solver whose point passed the KKT test, or the phase-1
            slack (empty for the first solver's own certified point).
    """

    wrenches: tuple[np.ndarray, ...]
    F_e: np.ndarray
    found: bool
    fallback: bool
    reason: str
    equality_residual: float
    constraint_violation: float
    friction_margins: FrictionMargins
    solver: str
    status: str
    solve_time: float
    iterations: int = -1
    verdict: QPVerdict = QPVerdict.SOLVED
    certificate: str = ""
    _grasp: tuple[np.ndarray, np.ndarray, np.ndarray, float] | None = field(default=None, repr=False, compare=False)

    def __getattr__(self, name: str) -> FrictionMargins:
        # only called for attributes not in the instance dict: the persistent path leaves ``friction_margins`` to be
        # computed on first access (from the object-frame solution it stores), out of the control tick
        src = self.__dict__.get("_margin_src")
        if name != "friction_margins" or src is None:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        margins: FrictionMargins = src[0].margins_local(src[1])
        self.__dict__["friction_margins"] = margins
        return margins

    @cached_property
    def F_int(self) -> np.ndarray:
        """Internal part of ``F_e``: ``F_e - G# w`` (Q-weighted pseudo-inverse), in the null space of G.

        Computed on first access.
        """
        if self._grasp is None:
            return np.zeros_like(self.F_e)
        G, Qinv, w, scale = self._grasp
        return self.F_e - min_norm(G, Qinv, w, scale)


def new_result(
    x: np.ndarray,
    cols: Sequence[slice],
    *,
    found: bool,
    reason: str,
    equality_residual: float,
    constraint_violation: float,
    solver: str,
    status: str,
    t0: float,
    iterations: int,
    grasp: tuple[np.ndarray, np.ndarray, np.ndarray, float],
    friction_margins: FrictionMargins | None = None,
    margin_src: tuple[Any, np.ndarray] | None = None,
    verdict: QPVerdict | None = None,
    certificate: str = "",
) -> InternalForceResult:
    """An :class:`InternalForceResult` for the stacked wrenches ``x``, built without the frozen dataclass's setters.

    The frozen dataclass's per-field ``object.__setattr__`` costs microseconds per control tick, so the fields are
    written into the instance dict at once.

    Args:
        x: Stacked world-aligned wrenches [N, N m]; ``cols`` splits them per contact.
        cols: Each contact's slice of ``x``.
        found: The QP's solution (``fallback`` is its negation).
        reason: The reason field.
        equality_residual: ``||G x - w||_2`` [N, N m].
        constraint_violation: Largest violation of the other rows [N, N m].
        solver: Backend name.
        status: Backend status.
        t0: ``time.perf_counter()`` at the start of the call (``solve_time`` is measured from it) [s].
        iterations: Backend iterations.
        grasp: ``(G, Q^-1, w, scale)``, for :attr:`InternalForceResult.F_int`.
        friction_margins: The margins, or None to compute them on first access from ``margin_src``.
        margin_src: ``(layout, y)``: the layout whose ``margins_local(y)`` gives the margins.
        verdict: The verdict (None: SOLVED when ``found``, else INFEASIBLE).
        certificate: How it was reached.
    """
    fields: dict[str, Any] = {
        "wrenches": tuple(map(x.__getitem__, cols)),
        "F_e": x,
        "found": found,
        "fallback": not found,
        "reason": reason,
        "equality_residual": equality_residual,
        "constraint_violation": constraint_violation,
        "solver": solver,
        "status": status,
        "solve_time": time.perf_counter() - t0,
        "iterations": iterations,
        "verdict": verdict if verdict is not None else (QPVerdict.SOLVED if found else QPVerdict.INFEASIBLE),
        "certificate": certificate,
        "_grasp": grasp,
    }
    if friction_margins is not None:
        fields["friction_margins"] = friction_margins
    if margin_src is not None:
        fields["_margin_src"] = margin_src
    result = object.__new__(InternalForceResult)
    result.__dict__.update(fields)
    return result


def object_frame_result(
    layout: QPLayout,
    y: np.ndarray,
    R: np.ndarray | None,
    G: np.ndarray,
    w: np.ndarray,
    scale: float,
    equality_residual: float,
    constraint_violation: float,
    status: str,
    t0: float,
    iterations: int,
    certificate: str = "",
    x: np.ndarray | None = None,
) -> InternalForceResult:
    """The persistent path's result for an accepted object-frame solution ``y`` (margins computed on first access).

    Args:
        layout: The problem's structure.
        y: Stacked object-frame wrenches (each block R^T times the world block) [N, N m].
        R: The object rotation, or None (``y`` is world-aligned).
        G: Grasp matrix (world-aligned).
        w: Object wrench [N, N m].
        scale: :func:`~mic_pin.internal_forces.settings.wrench_scale` of ``w``.
        equality_residual: ``||G x - w||_2`` [N, N m].
        constraint_violation: Largest violation of the other rows [N, N m].
        status: The status field.
        t0: ``time.perf_counter()`` at the start of the call [s].
        iterations: OSQP iterations (0 without an OSQP call).
        certificate: How the point was certified.
        x: ``y`` in the world (``to_world(y, R)``) when the caller has it.
    """
    # (new_result's fields, written at once: this runs at every control tick)
    if x is None:
        x = to_world(y, R)
    result = object.__new__(InternalForceResult)
    result.__dict__.update(
        {
            "wrenches": tuple(map(x.__getitem__, layout.cols)),
            "F_e": x,
            "found": True,
            "fallback": False,
            "reason": "optimal",
            "equality_residual": equality_residual,
            "constraint_violation": constraint_violation,
            "solver": PERSISTENT_SOLVER,
            "status": status,
            "solve_time": time.perf_counter() - t0,
            "iterations": iterations,
            "verdict": QPVerdict.SOLVED,
            "certificate": certificate,
            "_grasp": (G, layout.Qinv, w, scale),
            "_margin_src": (layout, y),
        }
    )
    return result
