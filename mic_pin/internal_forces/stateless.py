"""The stateless path: :func:`solve_internal_forces` solves a built problem with any installed qpsolvers backend."""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import qpsolvers

from mic_pin.exceptions import InvalidInputError, SolverError
from mic_pin.internal_forces.certify import QPVerdict, kkt_check
from mic_pin.internal_forces.contacts import Contact
from mic_pin.internal_forces.problem import InternalForceProblem, build_internal_force_problem
from mic_pin.internal_forces.result import InternalForceResult
from mic_pin.internal_forces.settings import DEFAULT_SETTINGS
from mic_pin.internal_forces.torque_limits import TorqueLimit

__all__ = ["solve_internal_forces"]


def _check_solver(solver: str) -> None:
    if solver not in qpsolvers.available_solvers:
        raise SolverError(
            f"QP solver {solver!r} is not installed; installed qpsolvers backends: "
            f"{', '.join(sorted(qpsolvers.available_solvers))}",
            solver=solver,
            available=qpsolvers.available_solvers,
        )


def _problem_for(
    problem: InternalForceProblem | None,
    solver: str,
    w: Any,
    G: Any,
    contacts: Sequence[Contact] | None,
    rotation: Any,
    weight: Any,
    F_int: Any,
    torque_limits: Sequence[TorqueLimit | None] | None,
) -> InternalForceProblem:
    """The given problem (CSC for a sparse backend), or one built from the inputs."""
    inputs_given = any(v is not None for v in (w, G, contacts))
    if problem is None:
        if w is None or G is None or contacts is None:
            raise InvalidInputError("solve_internal_forces needs a problem, or w, G and contacts", name="problem")
        return build_internal_force_problem(
            w,
            G,
            contacts,
            rotation=rotation,
            weight=weight,
            F_int=F_int,
            torque_limits=torque_limits,
            sparse=solver not in qpsolvers.dense_solvers,
        )
    if inputs_given:
        raise InvalidInputError("give either a problem or its inputs (w, G, contacts), not both", name="problem")
    if not isinstance(problem, InternalForceProblem):
        raise InvalidInputError(
            "problem must come from build_internal_force_problem (an InternalForceProblem), got "
            f"{type(problem).__name__}",
            name="problem",
            value=problem,
        )
    if not problem.sparse and solver not in qpsolvers.dense_solvers:
        return problem.as_sparse()
    return problem


def solve_internal_forces(
    problem: InternalForceProblem | None = None,
    solver: str = "osqp",
    *,
    w: Any = None,
    G: Any = None,
    contacts: Sequence[Contact] | None = None,
    rotation: Any = None,
    weight: Any = None,
    F_int: Any = None,
    torque_limits: Sequence[TorqueLimit | None] | None = None,
    settings: Mapping[str, Any] | None = None,
) -> InternalForceResult:
    """Solve the internal-force QP with a qpsolvers backend; never returns NaN.

    Pass either a ``problem`` from :func:`build_internal_force_problem`, or its inputs (``w``, ``G``, ``contacts``
    and the optional ``rotation``, ``weight``, ``F_int``, ``torque_limits``: see there).

    Args:
        problem: A built problem, or None to build one from the keyword inputs.
        solver: Any of ``qpsolvers.available_solvers`` (default ``"osqp"``).
        w: Object wrench [N, N m] (with ``G`` and ``contacts``, instead of ``problem``).
        G: Grasp matrix.
        contacts: The contact models, in G's column order.
        rotation: Rotation mapping the contacts' normals to the world, or None.
        weight: Cost weight Q (default identity).
        F_int: Reference internal force (default 0) [N, N m].
        torque_limits: One :class:`TorqueLimit` (or None) per contact.
        settings: Backend settings, overriding :data:`DEFAULT_SETTINGS` for that backend.

    Returns:
        The result: the QP solution when ``found`` (the backend's point, KKT-verified); otherwise the backend's
        failure goes to :func:`~mic_pin.internal_forces.certify.resolve` (exact solvers, LP phase 1), whose verdict
        (SOLVED, certified INFEASIBLE, BUDGET_EXHAUSTED) the result carries. Backend errors (quadprog's
        "constraints are inconsistent", ``osqp.OSQPException``) never escape.

    Raises:
        SolverError: ``solver`` is not an installed backend (lists the installed ones).
        InvalidInputError: both or neither of ``problem`` and the inputs given; plus the errors of
            :func:`build_internal_force_problem`.
    """
    t0 = time.perf_counter()
    _check_solver(solver)
    problem = _problem_for(problem, solver, w, G, contacts, rotation, weight, F_int, torque_limits)
    opts = dict(DEFAULT_SETTINGS.get(solver, {}))
    opts.update(settings or {})
    x: np.ndarray | None = None
    status, ok, iterations = "", False, -1
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sol = qpsolvers.solve_problem(problem, solver=solver, **opts)
        x = None if sol.x is None else np.asarray(sol.x, dtype=float)
        ok = bool(sol.found)
        info = sol.extras.get("info") if isinstance(sol.extras, dict) else None
        status = str(getattr(info, "status", "found" if ok else "not found"))
        iterations = int(getattr(info, "iter", -1))
    except Exception as e:  # (any backend failure, e.g. osqp.OSQPException: the exact chain decides)
        status = f"error: {type(e).__name__}: {e}"
    a = problem.assembled
    P, q = a.layout.Q, -(a.layout.Q @ a.ref)
    xa, ax, eq_res, viol, why = a.accept(x) if ok else (None, a.lo, 0.0, 0.0, f"status {status!r}")
    if xa is not None:
        kkt = kkt_check(P, q, a.A, a.lo, a.hi, xa, a.scale)[0]
        if kkt.ok:
            return a.result(xa, ax, eq_res, viol, "", solver, status, t0, iterations, QPVerdict.SOLVED, solver)
        why = f"KKT test failed (stationarity {kkt.stationarity:.3g})"
    cands = [x] if x is not None and np.all(np.isfinite(x)) else []
    return a.finish(P, q, cands, f"{solver}: {why}; ", solver, status, t0, iterations)[0]
