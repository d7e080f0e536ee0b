"""The internal-force QP: EE wrenches that deliver the object wrench exactly and keep every contact from slipping.

Unknowns: the stacked EE wrenches :math:`F_e` (the wrench each EE applies ON the object, world-aligned at its
contact point, in the grasp matrix's column layout, one block per contact). Given the object wrench :math:`w`
(6,) or planar (3,) that MIC requires, the grasp matrix :math:`G` and a reference internal force
:math:`F_{int}` (default 0):

.. math::

    \\min_{F_e} \\tfrac12 \\|F_e - F_{int}\\|_Q^2 \\quad \\text{s.t.} \\quad G F_e = w,\\;
    \\text{each contact in its inscribed friction pyramid},\\; f_{min} \\le n^T f \\le f_{max},\\;
    |J_i^T F_{e,i} + \\tau_{0,i}| \\le \\tau_{max,i}.

On the affine set :math:`G F_e = w` this cost equals the internal-force cost
:math:`\\|(1 - G^\\# G)(F_e - F_{int})\\|_Q^2` up to a constant, with the Q-weighted pseudo-inverse
:math:`G^\\# = Q^{-1} G^T (G Q^{-1} G^T)^{-1}`. So, when no inequality is active, the QP returns exactly the MIC
formula :math:`F_e = G^\\# w + (1 - G^\\# G) F_{int}` (the min-norm :math:`G^\\# w` for :math:`F_{int} = 0`);
otherwise the closest feasible wrenches to it in the Q metric.

Result, never NaN: when the problem is infeasible (friction too low for w, bounds or torque limits in conflict),
or the backend fails, :class:`InternalForceResult` carries the **fallback** :math:`G^\\# w + (1 - G^\\# G)
F_{int}` (least squares when G is rank deficient), flagged ``found=False, fallback=True``, with the reason.

Two paths:

- :func:`build_internal_force_problem` -> :class:`InternalForceProblem` (a ``qpsolvers.Problem``), solved by
  :func:`solve_internal_forces` with any installed qpsolvers backend (OSQP by default);
- :class:`InternalForceQP`: a persistent ``osqp.OSQP`` workspace with a fixed sparsity pattern, posed in the
  object frame (constant friction rows and, for grasps fixed on the object, constant rotated G), updated with new
  vectors (and matrix values only when they change) and warm-started at every control tick; by default it first
  tries the previous tick's active set (an exact, KKT-verified solve; OSQP only when the active set changed).

Both accept a solution the same way: it is projected (Q metric) onto the equality constraints when its residual
exceeds 1e-11 (relative to max(1, |w|)), then checked against every constraint (1e-6 relative) before being
accepted; otherwise the fallback is returned. The persistent path also certifies optimality (stationarity and the
multipliers' signs, see :class:`InternalForceQP`), since it runs OSQP at a loose tolerance.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import qpsolvers
import scipy.sparse as sp
from scipy.linalg import lapack

from mic_pin.exceptions import InvalidInputError, NonFiniteError, ShapeError, SolverError
from mic_pin.internal_forces.contacts import (
    Contact,
    FrictionMargins,
    check_contacts,
    contact_columns,
    rotation_matrix,
)
from mic_pin.validation import as_matrix, as_spd, as_vector

__all__ = [
    "DEFAULT_SETTINGS",
    "PERSISTENT_SETTINGS",
    "InternalForceProblem",
    "InternalForceQP",
    "InternalForceResult",
    "TorqueLimit",
    "build_internal_force_problem",
    "solve_internal_forces",
]

#: Backend settings used unless overridden (tight enough for the 1e-8 equality and the constraint checks).
DEFAULT_SETTINGS: dict[str, dict[str, Any]] = {
    "osqp": {"eps_abs": 1e-7, "eps_rel": 1e-7, "polishing": True, "max_iter": 4000, "raise_error": False},
    "proxqp": {"eps_abs": 1e-9, "eps_rel": 0.0},
    "clarabel": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10},
}

#: OSQP settings of :class:`InternalForceQP` (looser ADMM tolerance: polishing gives the accurate solution).
PERSISTENT_SETTINGS: dict[str, Any] = {
    "eps_abs": 1e-3,
    "eps_rel": 1e-3,
    "polishing": True,
    "max_iter": 4000,
    "check_termination": 5,
    "alpha": 1.0,
}

_REUSED = "solved (previous active set)"  # status of a tick solved by the previous active set
_CORRECTED = "solved (active set corrected)"  # ... by active-set corrections of the previous one
_EQ_SKIP = 1e-11  # relative equality residual below which no projection is made
_EQ_TOL = 1e-10  # relative equality residual accepted (after the projection it is at rounding level)
_FEAS_TOL = 1e-6  # relative inequality violation accepted
_BIG = 1e30  # OSQP_INFTY: bounds beyond are infinite


@dataclass(frozen=True, eq=False)
class TorqueLimit:
    """Joint-torque limits of the arm holding one contact: ``|J^T F_e,i + offset| <= tau_max``.

    Attributes:
        jacobian_T: (nv, dim) map from the contact's wrench coordinates (its grasp-matrix columns) to joint
            torques [N m per N, N m per N m]: the transpose of the arm's EE Jacobian (LOCAL_WORLD_ALIGNED, at the
            contact point: shift it there first if the EE frame origin is elsewhere) restricted to the contact's
            wrench basis. A (nv, 6) full ``J^T`` is accepted for a
            3-D point contact (its force columns, the first three, are used).
        offset: (nv,) torques the arm needs anyway [N m] (e.g. ``J^T Q_m`` plus bias terms of the MIC law).
        tau_max: (nv,) or scalar joint-torque limits [N m], > 0.

    Raises:
        ShapeError, NonFiniteError, InvalidInputError: bad shapes, non-finite entries, tau_max <= 0.
    """

    jacobian_T: np.ndarray
    offset: np.ndarray
    tau_max: np.ndarray | float

    def __post_init__(self) -> None:
        jt = np.asarray(self.jacobian_T, dtype=float)
        if jt.ndim != 2:
            raise ShapeError("TorqueLimit.jacobian_T", (-1, -1), tuple(jt.shape))
        nv = jt.shape[0]
        jt = as_matrix(jt, jt.shape, "TorqueLimit.jacobian_T")
        off = as_vector(self.offset, nv, "TorqueLimit.offset")
        tmax = as_vector(
            np.broadcast_to(np.asarray(self.tau_max, dtype=float), (nv,))
            if np.ndim(self.tau_max) == 0
            else self.tau_max,
            nv,
            "TorqueLimit.tau_max",
        )
        if np.any(tmax <= 0):
            raise InvalidInputError(f"TorqueLimit.tau_max must be > 0 [N m], got {tmax}", name="tau_max", value=tmax)
        object.__setattr__(self, "jacobian_T", jt)
        object.__setattr__(self, "offset", off)
        object.__setattr__(self, "tau_max", tmax)

    @property
    def nv(self) -> int:
        """Number of joints."""
        return int(self.jacobian_T.shape[0])

    def for_contact(self, contact: Contact, index: int) -> np.ndarray:
        """``jacobian_T`` restricted to the contact's columns (validated)."""
        jt = self.jacobian_T
        if jt.shape[1] == contact.dim:
            return jt
        if jt.shape[1] == 6 and contact.dim == 3:
            return jt[:, :3]
        raise ShapeError(f"torque_limits[{index}].jacobian_T", (self.nv, contact.dim), tuple(jt.shape))


@dataclass(frozen=True, eq=False)
class InternalForceResult:
    """EE wrenches chosen by the internal-force QP (or the documented fallback). Never NaN.

    Attributes:
        wrenches: Per contact, the wrench the EE applies on the object, world-aligned at the contact point
            [N, N m] (shape (dim_i,)); for a 3-D point contact the force only.
        F_e: The same, stacked ((sum dim_i,)).
        found: The QP was solved and its solution satisfies every constraint (within tolerance).
        fallback: ``F_e`` is the fallback ``G# w + (1 - G# G) F_int_ref`` (the min-norm ``G# w`` for
            ``F_int_ref = 0``), used because the QP was infeasible or the backend failed.
        reason: ``"optimal"`` when found; otherwise why (backend status, violated constraint families).
        equality_residual: ``||G F_e - w||_2`` (Euclidean norm, so frame independent; >= every component)
            [N, N m].
        constraint_violation: Largest violation by ``F_e`` of the other rows (friction pyramid, normal bounds,
            torsion, zero tangential torques, torque limits; >= 0) [N, N m].
        friction_margins: Margins inside the TRUE cones (see :class:`FrictionMargins`). Results of
            :class:`InternalForceQP` compute them on first access (from the solution they keep), not in the tick.
        solver: Backend name (``"osqp (persistent)"`` for :class:`InternalForceQP`).
        status: The backend's own status string; :class:`InternalForceQP` also reports ``"solved (previous active
            set)"``, ``"solved (active set corrected)"`` (no OSQP call) and ``"solved (exact on OSQP's active
            set)"`` (OSQP's point replaced by the exact KKT point of its active set).
        solve_time: Wall time of the whole call (checks, assembly, solve, post-processing) [s].
        iterations: Backend iterations (OSQP; 0 when no OSQP call was made), or -1 when not reported.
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
        """Internal part of ``F_e``: ``F_e - G# w`` (Q-weighted pseudo-inverse), in the null space of G (computed on
        first access).
        """
        if self._grasp is None:
            return np.zeros_like(self.F_e)
        G, Qinv, w, scale = self._grasp
        return self.F_e - _min_norm(G, Qinv, w, scale)


def _new_result(**fields: Any) -> InternalForceResult:
    """An :class:`InternalForceResult` without the frozen dataclass's per-field ``object.__setattr__`` (about 3 us
    per control tick): every field must be given.
    """
    result = object.__new__(InternalForceResult)
    result.__dict__.update(fields)
    return result


# --------------------------------------------------------------------------------------------------------------
# Shared structure: the rows of every constraint, the checks, the fallback


class _Layout:
    """Fixed structure of the problem: contacts, columns, constraint rows (local frame) and torque rows."""

    def __init__(self, contacts: Sequence[Contact], rows: int, weight: Any, torque_dofs: Sequence[int]) -> None:
        self.contacts = check_contacts(contacts)
        self.planar = self.contacts[0].planar
        self.block = 2 if self.planar else 3
        self.cols = contact_columns(self.contacts)
        self.n = sum(c.dim for c in self.contacts)
        self.rows = int(rows)
        Q = as_spd(np.eye(self.n) if weight is None else weight, self.n, "weight")
        self.Q = Q
        self.Qinv = np.linalg.inv(Q)
        # contact rows, local frame
        blocks, lo, hi, self.contact_row_slices = [], [], [], []
        start = 0
        for c, s in zip(self.contacts, self.cols):
            C, l_, h_ = c.local_rows()
            full = np.zeros((C.shape[0], self.n))
            full[:, s] = C
            blocks.append(full)
            lo.append(l_)
            hi.append(h_)
            self.contact_row_slices.append(slice(start, start + C.shape[0]))
            start += C.shape[0]
        self.C_local = np.vstack(blocks)
        self.c_lo = np.maximum(np.concatenate(lo), -_BIG)
        self.c_hi = np.minimum(np.concatenate(hi), _BIG)
        self.m_c = self.C_local.shape[0]
        self.torque_dofs = tuple(int(d) for d in torque_dofs)
        if len(self.torque_dofs) != len(self.contacts):
            raise ShapeError("torque_dofs (one per contact)", (len(self.contacts),), (len(self.torque_dofs),))
        self.torque_row_slices = []
        start = self.rows + self.m_c
        for d in self.torque_dofs:
            self.torque_row_slices.append(slice(start, start + d))
            start += d
        self.m = start
        self.has_torque = start > self.rows + self.m_c
        # equality rows: G and the contact equalities (soft fingers' zero tangential torques)
        c_eq = np.flatnonzero(self.c_lo == self.c_hi) + self.rows
        self.eq_rows = np.concatenate([np.arange(self.rows), c_eq])
        # the fixed structural pattern of the stacked matrix [G; C; T]
        mask = np.zeros((self.m, self.n), dtype=bool)
        mask[: self.rows] = True
        for rs, cols in zip(self.contact_row_slices, self.cols):
            mask[self.rows + rs.start : self.rows + rs.stop, cols] = True
        for rs, cols in zip(self.torque_row_slices, self.cols):
            mask[rs, cols] = True
        self.mask = mask
        # margins: index arrays
        self.normals_local = np.array([c.normal for c in self.contacts])
        self.force_index = np.array([np.arange(s.start, s.start + self.block) for s in self.cols])
        self.mu = np.array([c.mu for c in self.contacts])
        self.soft = tuple(i for i, c in enumerate(self.contacts) if c.torsional)
        self.soft_arr = np.array(self.soft, dtype=int)
        self.torque_index = np.array(
            [np.arange(self.cols[i].start + 3, self.cols[i].start + 6) for i in self.soft], dtype=int
        ).reshape(len(self.soft), 3)
        self.gamma = np.array([getattr(self.contacts[i], "gamma", 0.0) for i in self.soft])
        # rows of A giving n^T f (each contact's row after its pyramid faces) and -gamma n^T f + n^T tau (soft)
        faces = [2 if c.planar else c.facets for c in self.contacts]
        self.normal_rows = np.array([self.rows + rs.start + k for rs, k in zip(self.contact_row_slices, faces)])
        self.torsion_rows = self.normal_rows[self.soft_arr] + 1
        sel = np.zeros((len(self.contacts) + len(self.soft), self.n))
        for i, s in enumerate(self.cols):
            sel[i, s.start : s.start + self.block] = 1.0
        for k, i in enumerate(self.soft):
            sel[len(self.contacts) + k, self.cols[i].start + 3 : self.cols[i].stop] = 1.0
        self.square_sum = sel
        self._empty = np.zeros(0)

    def contact_rows(self, R: np.ndarray | None) -> np.ndarray:
        """Contact rows in the world: each 2- or 3-column block of the local rows times R^T."""
        if R is None:
            return self.C_local
        b = self.block
        return (self.C_local.reshape(self.m_c, self.n // b, b) @ R.T).reshape(self.m_c, self.n)

    def normals(self, R: np.ndarray | None) -> np.ndarray:
        return self.normals_local if R is None else self.normals_local @ R.T

    def margins(self, x: np.ndarray, ax: np.ndarray) -> FrictionMargins:
        """:func:`friction_margins` of the stacked wrenches ``x`` from ``ax = A x`` (its normal and torsion rows give
        n^T f and n^T tau; ||f_t||^2 = ||f||^2 - f_n^2).
        """
        sq = self.square_sum @ (x * x)
        fn = ax[self.normal_rows]
        nc = fn.shape[0]
        tang = self.mu * fn - np.sqrt(np.maximum(sq[:nc] - fn * fn, 0.0))
        if self.soft:
            fs = fn[self.soft_arr]
            tn = ax[self.torsion_rows] + self.gamma * fs
            tors = self.gamma * fs - np.abs(tn)
            tilt = np.sqrt(np.maximum(sq[nc:] - tn * tn, 0.0))
        else:
            tors = tilt = self._empty
        return FrictionMargins(fn, tang, tors, tilt, self.soft)

    def margins_local(self, y: np.ndarray) -> FrictionMargins:
        """:meth:`margins` of wrenches ``y`` expressed in the object frame (each block R^T times the world block): the
        margins are frame invariant, and there the contact rows are the constant local ones.
        """
        ax = np.zeros(self.m)
        ax[self.rows : self.rows + self.m_c] = self.C_local @ y
        return self.margins(y, ax)

    def check_torque_limits(
        self, torque_limits: Sequence[TorqueLimit | None] | None, fixed: bool
    ) -> list[TorqueLimit | None]:
        if torque_limits is None:
            return [None] * len(self.contacts)
        tls = list(torque_limits)
        if len(tls) != len(self.contacts):
            raise ShapeError("torque_limits (one entry or None per contact)", (len(self.contacts),), (len(tls),))
        for i, (tl, c) in enumerate(zip(tls, self.contacts)):
            if tl is None:
                continue
            if not isinstance(tl, TorqueLimit):
                raise InvalidInputError(
                    f"torque_limits[{i}] must be a TorqueLimit or None, got {type(tl).__name__}",
                    name="torque_limits",
                    value=tl,
                )
            tl.for_contact(c, i)
            if fixed and tl.nv != self.torque_dofs[i]:
                raise ShapeError(
                    f"torque_limits[{i}] joints (torque_dofs[{i}] given at construction)",
                    (self.torque_dofs[i],),
                    (tl.nv,),
                )
        return tls


def _check_w_G(w: Any, G: Any, rows: int | None, n: int) -> tuple[np.ndarray, np.ndarray]:
    """W and G as float arrays of matching shapes, finite (fast when they already are)."""
    wv = np.asarray(w, dtype=float)
    Gm = np.asarray(G, dtype=float)
    if (
        wv.ndim == 1
        and (rows is None or wv.shape[0] == rows)
        and Gm.shape == (wv.shape[0], n)
        and np.isfinite(wv.sum() + Gm.sum())
    ):
        return wv, Gm
    wv = as_vector(w, rows, "w")
    return wv, as_matrix(G, (wv.shape[0], n), "G")


def _min_norm(G: np.ndarray, Qinv: np.ndarray, rhs: np.ndarray, scale: float) -> np.ndarray:
    """Q-weighted least-norm x with G x = rhs (least squares in the range of G when G is rank deficient)."""
    QG = Qinv @ G.T
    M = G @ QG
    try:
        x = QG @ np.linalg.solve(M, rhs)
        if np.all(np.isfinite(x)) and float(np.max(np.abs(G @ x - rhs), initial=0.0)) <= 1e-10 * scale:
            return np.asarray(x)
    except np.linalg.LinAlgError:
        pass
    lam = np.linalg.lstsq(M, rhs, rcond=1e-12)[0]
    return np.asarray(QG @ lam)


class _Assembled:
    """One instance of the problem: the stacked constraints ``lo <= A y <= hi`` and the data.

    The unknowns y are the stacked wrenches in the world (plain path), or in the object frame (``frame_R`` = the
    object rotation R, persistent path: each 2- or 3-block of y is R^T times the world block, which makes the
    contact rows and, for grasps fixed on the object, the equality rows constant).
    """

    __slots__ = ("A", "G", "Qinv", "ax_hi", "frame_R", "hi", "layout", "lo", "lo_ax", "ref", "scale", "w")

    def __init__(
        self,
        layout: _Layout,
        w: np.ndarray,
        G: np.ndarray,
        R: np.ndarray | None,
        ref: np.ndarray,
        tls: Sequence[TorqueLimit | None],
    ) -> None:
        self.layout, self.w, self.G, self.ref = layout, w, G, ref
        self.scale = max(1.0, float(abs(w).max()))
        self.frame_R: np.ndarray | None = None
        self.Qinv = layout.Qinv
        L = layout
        c0, c1 = L.rows, L.rows + L.m_c
        A, lo, hi = np.zeros((L.m, L.n)), np.zeros(L.m), np.zeros(L.m)
        lo[c0:c1] = L.c_lo
        hi[c0:c1] = L.c_hi
        A[:c0] = G
        A[c0:c1] = L.contact_rows(R)
        lo[:c0] = w
        hi[:c0] = w
        for i, (rs, cs) in enumerate(zip(L.torque_row_slices, L.cols)):
            tl = tls[i]
            if rs.stop > rs.start and tl is not None:
                A[rs, cs] = tl.for_contact(L.contacts[i], i)
                lo[rs] = -tl.tau_max - tl.offset
                hi[rs] = tl.tau_max - tl.offset
            elif rs.stop > rs.start:
                lo[rs], hi[rs] = -_BIG, _BIG
        self.A, self.lo, self.hi = A, lo, hi

    @classmethod
    def in_frame(
        cls,
        layout: _Layout,
        w: np.ndarray,
        G: np.ndarray,
        ref: np.ndarray,
        A: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        frame_R: np.ndarray | None,
        Qinv: np.ndarray,
    ) -> _Assembled:
        """An instance from already assembled (object-frame) rows."""
        self = cls.__new__(cls)
        self.layout, self.w, self.G, self.ref, self.A, self.lo, self.hi = layout, w, G, ref, A, lo, hi
        self.frame_R, self.Qinv = frame_R, Qinv
        self.scale = max(1.0, float(abs(w).max()))
        return self

    def to_world(self, y: np.ndarray) -> np.ndarray:
        R = self.frame_R
        if R is None:
            return y
        return (y.reshape(-1, R.shape[0]) @ R.T).reshape(-1)

    def to_frame(self, x: np.ndarray) -> np.ndarray:
        R = self.frame_R
        if R is None:
            return x
        return (x.reshape(-1, R.shape[0]) @ R).reshape(-1)

    def check(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
        """Project y (Q metric) onto the equality rows when needed; return it, ``A y``, the residual of the G rows and
        the largest violation of the other rows.
        """
        L = self.layout
        A = self.A
        ax = A @ y
        lo_ax, ax_hi = self.lo - ax, ax - self.hi
        d = np.maximum(lo_ax, ax_hi)  # |A y - b| on equality rows, violation (> 0) elsewhere
        eq = L.eq_rows
        if d[eq].max() > _EQ_SKIP * self.scale:  # (False for NaN)
            r = self.lo[eq] - ax[eq]
            y = y + _min_norm(A[eq], self.Qinv, r, self.scale)
            ax = A @ y
            lo_ax, ax_hi = self.lo - ax, ax - self.hi
            d = np.maximum(lo_ax, ax_hi)
        self.lo_ax, self.ax_hi = lo_ax, ax_hi
        k = L.rows
        dk = d[:k]
        return y, ax, math.sqrt(float(dk @ dk)), max(0.0, float(d[k:].max()))

    def accept(self, y: np.ndarray | None) -> tuple[np.ndarray | None, np.ndarray, float, float, str]:
        """The checked solution (None when rejected), ``A y``, its residuals, and the rejection reason."""
        if y is None or y.shape != (self.layout.n,):
            return None, self.lo, 0.0, 0.0, "no solution"
        y, ax, eq_res, viol = self.check(y)  # NaN in y -> NaN residuals -> rejected below
        if eq_res <= _EQ_TOL * self.scale and viol <= _FEAS_TOL * self.scale:
            return y, ax, eq_res, viol, ""
        return (
            None,
            ax,
            eq_res,
            viol,
            (f"solution outside the constraints (equality residual {eq_res:.3g}, violation {viol:.3g})"),
        )

    def result(
        self,
        y: np.ndarray | None,
        ax: np.ndarray,
        eq_res: float,
        viol: float,
        reason: str,
        solver: str,
        status: str,
        t0: float,
        iterations: int = -1,
    ) -> InternalForceResult:
        """The result for an accepted ``y`` (with ``ax = A y``), or the fallback (``y`` None) with the reason."""
        L = self.layout
        found = y is not None
        if y is None:
            x = _min_norm(self.G, L.Qinv, self.w - self.G @ self.ref, self.scale) + self.ref
            y = self.to_frame(x)
            ax = self.A @ y
            eq_res, viol = self._residuals(ax)
            reason = f"{reason}; fallback G# w + (1 - G# G) F_int" + self._violations(ax)
        else:
            x = self.to_world(y)
        return _new_result(
            wrenches=tuple(x[s] for s in L.cols),
            F_e=x,
            found=found,
            fallback=not found,
            reason="optimal" if found else reason,
            equality_residual=eq_res,
            constraint_violation=viol,
            friction_margins=L.margins(y, ax),
            solver=solver,
            status=status,
            solve_time=time.perf_counter() - t0,
            iterations=iterations,
            _grasp=(self.G, L.Qinv, self.w, self.scale),
        )

    def _residuals(self, ax: np.ndarray) -> tuple[float, float]:
        """Equality residual on G and largest violation of the other rows, from ``ax = A x``."""
        k = self.layout.rows
        d = np.maximum(self.lo - ax, ax - self.hi)
        dk = d[:k]
        return math.sqrt(float(dk @ dk)), max(0.0, float(d[k:].max()))

    def _violations(self, ax: np.ndarray) -> str:
        """Which constraint families a point violates (from ``ax = A x``), for the fallback's reason."""
        L = self.layout
        tol = _FEAS_TOL * self.scale
        bad = (ax < self.lo - tol) | (ax > self.hi + tol)
        parts = []
        if np.any(bad[: L.rows]):
            parts.append("the object wrench w (not in the range of G)")
        cone = [i for i, rs in enumerate(L.contact_row_slices) if np.any(bad[L.rows + rs.start : L.rows + rs.stop])]
        if cone:
            parts.append(f"friction / normal-force constraints of contacts {cone}")
        arms = [i for i, rs in enumerate(L.torque_row_slices) if np.any(bad[rs])]
        if arms:
            parts.append(f"torque limits of arms {arms}")
        return " (which violates " + "; ".join(parts) + ")" if parts else " (which satisfies every constraint)"


# --------------------------------------------------------------------------------------------------------------
# Plain path: a qpsolvers.Problem


class InternalForceProblem(qpsolvers.Problem):
    """A ``qpsolvers.Problem`` (minimise 1/2 x^T P x + q^T x s.t. G x <= h, A x = b) for the internal-force QP,
    carrying what :func:`solve_internal_forces` needs to check the solution and build the result.

    Note that the qpsolvers attribute ``G`` is the inequality matrix; the grasp matrix is :attr:`grasp_matrix`.

    Attributes:
        w: The object wrench [N, N m].
        grasp_matrix: The grasp matrix.
        contacts: The contacts.
        F_int_ref: The reference internal force of the cost.
    """

    def __init__(self, assembled: _Assembled, sparse: bool) -> None:
        a = assembled
        L = a.layout
        A, lo, hi = a.A, a.lo, a.hi
        eq = lo == hi
        eq[: L.rows] = False
        # equality rows: G (reduced to its range when rank deficient) and the contact equalities
        Gr, wr = a.G, a.w
        sv = np.linalg.svd(a.G, compute_uv=False)
        rank = int(np.sum(sv > 1e-10 * max(1.0, float(sv[0]))))
        if rank < L.rows:
            U = np.linalg.svd(a.G)[0][:, :rank]
            Gr, wr = U.T @ a.G, U.T @ a.w
        A_eq = np.vstack([Gr, A[eq]])
        b_eq = np.concatenate([wr, lo[eq]])
        ineq = ~(lo == hi)
        ineq[: L.rows] = False
        up = ineq & (hi < _BIG)
        down = ineq & (lo > -_BIG)
        G_in = np.vstack([A[up], -A[down]])
        h_in = np.concatenate([hi[up], -lo[down]])
        P = L.Q
        q = -(L.Q @ a.ref)
        if sparse:
            super().__init__(sp.csc_matrix(P), q, sp.csc_matrix(G_in), h_in, sp.csc_matrix(A_eq), b_eq)
        else:
            super().__init__(P, q, G_in, h_in, A_eq, b_eq)
        self.assembled = a
        self.grasp_matrix_rank = rank
        self.sparse = sparse

    @property
    def w(self) -> np.ndarray:
        """The object wrench [N, N m]."""
        return self.assembled.w

    @property
    def grasp_matrix(self) -> np.ndarray:
        """The grasp matrix."""
        return self.assembled.G

    @property
    def contacts(self) -> tuple[Contact, ...]:
        """The contacts."""
        return self.assembled.layout.contacts

    @property
    def F_int_ref(self) -> np.ndarray:
        """The reference internal force of the cost."""
        return self.assembled.ref


def build_internal_force_problem(
    w: Any,
    G: Any,
    contacts: Sequence[Contact],
    *,
    rotation: Any = None,
    weight: Any = None,
    F_int: Any = None,
    torque_limits: Sequence[TorqueLimit | None] | None = None,
    sparse: bool = False,
) -> InternalForceProblem:
    """Build the internal-force QP as a ``qpsolvers.Problem`` (see the module docstring for the maths).

    Args:
        w: Object wrench MIC requires, (rows,) = G's rows: (6,) spatial (f, n) or (3,) planar (f_x, f_y, n_z),
            world-aligned [N, N m] (at the point G's moments refer to, usually the CoM).
        G: Grasp matrix (rows, sum of contact dims): block i is ``[[I, 0], [[r_i]x, I]] B_i`` with B_i the
            contact's wrench basis (point contact: [I3; 0], soft finger: I6; planar analogues), r_i the contact
            point relative to the reference point, world-aligned [m].
        contacts: One contact model per grasp, in G's column order.
        rotation: Rotation mapping the contacts' normals to the world (object rotation), (3, 3); planar (2, 2) or
            an angle [rad]; None when the normals are world-aligned.
        weight: Q, the cost weight: SPD (n, n), a (n,) diagonal or a scalar (default identity); also the weight of
            the pseudo-inverse G#.
        F_int: Reference internal force (n,) (default 0): the wrenches the cost pulls towards; only its
            null-space part matters (e.g. :func:`squeeze_reference` for a preferred squeeze).
        torque_limits: One :class:`TorqueLimit` (or None) per contact: the limits of the arm holding it.
        sparse: Build CSC matrices (for sparse backends: osqp, clarabel) instead of dense arrays.

    Returns:
        The problem (``x`` = stacked EE wrenches).

    Raises:
        ShapeError: w, G, weight, F_int or torque limits of the wrong shape. NonFiniteError: NaN / inf inputs.
        InvalidInputError: bad contacts. NotPositiveDefiniteError: a weight that is not SPD.
    """
    cs = check_contacts(contacts)
    layout = _Layout(
        cs,
        np.atleast_1d(np.asarray(w)).shape[0],
        weight,
        [0 if tl is None else tl.nv for tl in (torque_limits or [None] * len(cs))],
    )
    wv, Gm = _check_w_G(w, G, None, layout.n)
    tls = layout.check_torque_limits(torque_limits, fixed=False)
    R = rotation_matrix(rotation, layout.planar)
    ref = np.zeros(layout.n) if F_int is None else as_vector(F_int, layout.n, "F_int")
    return InternalForceProblem(_Assembled(layout, wv, Gm, R, ref, tls), sparse)


def _check_solver(solver: str) -> None:
    if solver not in qpsolvers.available_solvers:
        raise SolverError(
            f"QP solver {solver!r} is not installed; installed qpsolvers backends: "
            f"{', '.join(sorted(qpsolvers.available_solvers))}",
            solver=solver,
            available=qpsolvers.available_solvers,
        )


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
        settings: Backend settings, overriding :data:`DEFAULT_SETTINGS` for that backend.

    Returns:
        The result: the QP solution when ``found``; otherwise the fallback with the reason (backend errors such as
        quadprog's "constraints are inconsistent" become a fallback, not an exception).

    Raises:
        SolverError: ``solver`` is not an installed backend (lists the installed ones).
        InvalidInputError: both or neither of ``problem`` and the inputs given; plus the errors of
            :func:`build_internal_force_problem`.
    """
    t0 = time.perf_counter()
    _check_solver(solver)
    inputs_given = any(v is not None for v in (w, G, contacts))
    if problem is None:
        if w is None or G is None or contacts is None:
            raise InvalidInputError("solve_internal_forces needs a problem, or w, G and contacts", name="problem")
        problem = build_internal_force_problem(
            w,
            G,
            contacts,
            rotation=rotation,
            weight=weight,
            F_int=F_int,
            torque_limits=torque_limits,
            sparse=solver not in qpsolvers.dense_solvers,
        )
    elif inputs_given:
        raise InvalidInputError("give either a problem or its inputs (w, G, contacts), not both", name="problem")
    elif not isinstance(problem, InternalForceProblem):
        raise InvalidInputError(
            "problem must come from build_internal_force_problem (an InternalForceProblem), got "
            f"{type(problem).__name__}",
            name="problem",
            value=problem,
        )
    elif not problem.sparse and solver not in qpsolvers.dense_solvers:
        problem = _as_sparse(problem)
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
    except (ValueError, ArithmeticError, RuntimeError, qpsolvers.QPError) as e:
        status = f"error: {e}"
    a = problem.assembled
    xa, ax, eq_res, viol, why = a.accept(x) if ok else (None, a.lo, 0.0, 0.0, f"status {status!r}")
    return a.result(xa, ax, eq_res, viol, f"{solver}: {why}", solver, status, t0, iterations)


def _as_sparse(problem: InternalForceProblem) -> InternalForceProblem:
    new = InternalForceProblem.__new__(InternalForceProblem)
    new.__dict__.update(problem.__dict__)
    new.P = sp.csc_matrix(problem.P)
    new.G = None if problem.G is None else sp.csc_matrix(problem.G)
    new.A = None if problem.A is None else sp.csc_matrix(problem.A)
    new.sparse = True
    return new


# --------------------------------------------------------------------------------------------------------------
# Fast path: a persistent OSQP workspace


class _ActiveSet:
    """The equality-constrained QP on one active set (see :class:`InternalForceQP`): its rows, and (for the current
    constraint matrix, computed on first use) the factorised solution ``[y; lambda] = X b_a + Y r``, with
    ``b_a = [lo, hi][gather]`` the active bounds and ``r`` the reference internal force.

    With ``M = A_a Q^-1 A_a^T`` (Cholesky, LAPACK ``dposv``), ``S1 = M^-1 A_a Q^-1`` and ``S2 = M^-1``:
    ``y = S1^T b_a + (1 - S1^T A_a) r`` and ``lambda = -S2 b_a + S2 A_a r``.

    Degenerate active sets (rows that are, or nearly are, linearly dependent, e.g. two pyramid faces meeting on a
    symmetric load, or a rank-deficient G): the rows are ordered by priority (equalities first, then by decreasing
    multiplier), and the first row whose Cholesky pivot is (nearly) zero (pivot ratio above 1e5, i.e. cond(M) >=
    1e10 at least) is dropped until M is well conditioned. A dropped row is then only checked for feasibility (its
    multiplier being zero), which keeps the KKT test complete; when nothing can be dropped the set is marked
    ``degenerate`` and never used.
    """

    __slots__ = ("X", "_Aa", "_Y", "_gather0", "_is_eq", "_m", "degenerate", "gather", "key", "rows", "sign", "signed")
    X: np.ndarray | None
    _Aa: np.ndarray | None
    _Y: np.ndarray | None
    _gather0: np.ndarray
    _is_eq: np.ndarray
    _m: int
    degenerate: bool
    gather: np.ndarray
    key: bytes
    rows: np.ndarray
    sign: np.ndarray
    signed: bool

    def __init__(self, key: bytes, is_eq: np.ndarray, m: int) -> None:
        self.key, self._is_eq, self._m = key, is_eq, m
        self._gather0 = np.frombuffer(key, dtype=np.intp).copy()
        self._set_rows(self._gather0)
        self.invalidate()

    def invalidate(self) -> None:
        """Forget the factorisation (the constraint matrix changed). Rows dropped as dependent stay dropped (they
        remain checked for feasibility, and the active-set corrections add them back when they are violated).
        """
        self.X = self._Aa = self._Y = None
        self.degenerate = False

    def _set_rows(self, gather: np.ndarray) -> None:
        m = self._m
        self.gather = gather
        self.rows = gather % m
        self.sign = np.where(self._is_eq[self.rows], 0.0, np.where(gather >= m, 1.0, -1.0))
        self.signed = bool(np.any(self.sign != 0.0))

    def _bad_row(self, c: np.ndarray, info: int, out: np.ndarray) -> int:
        """-1: the factorisation is good; otherwise the row to drop (-2: none can be)."""
        if info < 0 or (info == 0 and not math.isfinite(float(out.sum()))):
            return -2
        if info > 0:  # the leading minor of that order is not positive definite
            j = info - 1
        else:
            piv = c.diagonal()  # (positive: the factorisation succeeded)
            if piv.max() <= 1e5 * piv.min():
                return -1
            j = int(np.argmin(piv))
        return j if self.rows.shape[0] > 1 else -2

    def _solve(
        self, A: np.ndarray, Qinv: np.ndarray | None, rhs: Callable[[np.ndarray, np.ndarray], np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """``(A_a, A_a Q^-1, M^-1 rhs(A_a, A_a Q^-1))``, dropping dependent rows; None (and ``degenerate``) if none
        left.
        """
        for _ in range(self._gather0.shape[0]):
            Aa = A[self.rows]
            AQ = Aa if Qinv is None else Aa @ Qinv  # (None: Q = identity)
            c, out, info = lapack.dposv(AQ @ Aa.T, rhs(Aa, AQ))
            j = self._bad_row(c, int(info), out)
            if j == -1:
                return Aa, AQ, out
            if j == -2:
                break
            self._set_rows(np.delete(self.gather, j))
        self.degenerate = True
        return None

    def factor(self, A: np.ndarray, Qinv: np.ndarray | None) -> bool:
        """Factorise for the rows of ``A``; False (and ``degenerate``) when that is not possible."""
        got = self._solve(A, Qinv, lambda _, AQ: np.hstack([AQ, np.eye(AQ.shape[0])]))
        if got is None:
            return False
        Aa, _, S = got
        n = Aa.shape[1]
        self._Aa = Aa
        self.X = np.vstack([S[:, :n].T, -S[:, n:]])
        return True

    @property
    def Y(self) -> np.ndarray:
        """The reference's map (computed on first use: only with a reference internal force)."""
        if self._Y is None:
            assert self.X is not None and self._Aa is not None
            n = self._Aa.shape[1]
            Y = -(self.X @ self._Aa)
            Y[:n] += np.eye(n)
            self._Y = Y
        return self._Y

    def direct(
        self, A: np.ndarray, Qinv: np.ndarray | None, lohi: np.ndarray, ref: np.ndarray | None
    ) -> np.ndarray | None:
        """``[y; lambda]`` solved afresh for this matrix (no factorisation kept: for a matrix that changes every
        tick); None (and ``degenerate``) when that is not possible.
        """

        def rhs(Aa: np.ndarray, AQ: np.ndarray) -> np.ndarray:
            b = lohi[self.gather]
            return -b if ref is None else Aa @ ref - b

        got = self._solve(A, Qinv, rhs)
        if got is None:
            return None
        _, AQ, lam = got
        y = -(lam @ AQ) if ref is None else ref - lam @ AQ
        return np.concatenate([y, lam])


class InternalForceQP:
    """The internal-force QP with a persistent, warm-started OSQP workspace, for use at every control tick.

    The sparsity pattern is fixed at construction (contacts, task rows, joints per arm). OSQP works on the wrenches
    expressed in the OBJECT frame (each contact's block rotated by R^T, R the ``rotation`` passed to :meth:`solve`):
    there the friction rows are constant and, for grasps fixed on the object, so is the rotated grasp matrix, so a
    tick usually only updates OSQP's vectors (``update(q=, l=, u=)``: no refactorisation); the matrix values
    (``Ax``) are pushed only when they changed (moving grasp points, torque-limit Jacobians). OSQP starts from the
    previous solution (warm start) with a loose ADMM tolerance and polishes it. A polished point is accepted when it
    is a KKT point of the QP: stationarity ``|P y + q + A^T y_dual| <= 1e-8 max(1, |Q|) max(|w|, |y|)``, the G rows
    to 1e-11 and the other rows to 1e-6 (relative), and multipliers of the right signs (> 0 only at an upper bound,
    < 0 only at a lower one). Otherwise (polishing failed, landed on a degenerate active set, or OSQP reports
    "solved inaccurate") the exact KKT point on OSQP's active set is tried (as for the active-set reuse below:
    dependent rows dropped, full KKT test); then one re-solve with tolerances tightened to 1e-9 (its point again
    certified, or, as a last resort, accepted when OSQP reports it solved and it is feasible after the equality
    projection); then the fallback. Same problem, result and fallback as :func:`solve_internal_forces`.

    **Active-set reuse** (``reuse_active_set=True``, the default): along a control trajectory the set of active
    constraints rarely changes between ticks. After an accepted OSQP solution its active set is kept (equality
    rows, and the inequality rows with a nonzero multiplier, at their lower or upper bound), and the next tick first
    evaluates the equality-constrained QP on it:

    .. math::

        y = r - Q^{-1} A_a^T \\lambda, \\qquad \\lambda = (A_a Q^{-1} A_a^T)^{-1} (A_a r - b_a)

    (``r`` the object-frame reference internal force, ``b_a`` the active bounds, ``A_a`` their rows). While the
    constraint matrix is unchanged (the usual case in the object frame) the factorisation is kept and a tick costs
    two small matrix-vector products; when it changes (torque-limit Jacobians, moving grasp points) the system is
    solved afresh (Cholesky, LAPACK ``dposv``). Rows that are (nearly) dependent are dropped (see
    :class:`_ActiveSet`). The point is accepted only when it satisfies the KKT conditions of the full QP:
    stationarity (by construction), the G rows to 1e-11 (relative, as after the projection), every other row within
    1e-9 (relative; dropped rows included), and every active inequality's multiplier of the right sign (>= 0 at an
    upper bound, <= 0 at a lower one, within 1e-9 relative). The QP is strictly convex, so such a point IS its
    unique optimum (the one OSQP + polishing converges to). When the active set has changed (a violated row, or a
    multiplier of the wrong sign), up to 4 primal-dual active-set corrections follow (drop the wrong-sign rows, add
    the violated ones, solve exactly, test again); only when these fail does the tick go to OSQP as above,
    warm-started from the last solution. Not used when Q is not invariant under the rotation (P then changes every
    tick). :attr:`reused_ticks` and :attr:`corrected_ticks` count the ticks solved these two ways (statuses
    ``"solved (previous active set)"`` and ``"solved (active set corrected)"``, ``iterations`` 0: no OSQP call).

    Per tick, only the shapes of ``w`` and ``G`` (and the rotation's type) are inspected and their finiteness is
    checked once, on the rows they produce; the full validation (with a precise error) runs only when that fails.
    The contacts, weight and torque-row structure are validated once, here. Friction margins are computed on first
    access of :attr:`InternalForceResult.friction_margins` (not in the control tick).

    Args:
        contacts: The contact models, in the grasp matrix's column order.
        rows: Task rows of G and w (default 6 spatial, 3 planar).
        weight: Cost weight Q (see :func:`build_internal_force_problem`); fixed.
        torque_dofs: Joints of the arm holding each contact whose torque limits may be passed to :meth:`solve`
            (0 or None: never limited); fixes the torque rows.
        settings: OSQP settings overriding :data:`PERSISTENT_SETTINGS`.
        reuse_active_set: Try the previous active set before OSQP (see above); False: OSQP at every tick.

    Raises:
        InvalidInputError: bad contacts, rows, torque_dofs or weight.
    """

    def __init__(
        self,
        contacts: Sequence[Contact],
        rows: int | None = None,
        *,
        weight: Any = None,
        torque_dofs: Sequence[int | None] | None = None,
        settings: Mapping[str, Any] | None = None,
        reuse_active_set: bool = True,
    ) -> None:
        cs = check_contacts(contacts)
        if rows is None:
            rows = 3 if cs[0].planar else 6
        if isinstance(rows, bool) or not isinstance(rows, int | np.integer) or rows < 1:
            raise InvalidInputError(f"rows must be a positive integer, got {rows!r}", name="rows", value=rows)
        dofs = [0] * len(cs) if torque_dofs is None else [0 if d is None else int(d) for d in torque_dofs]
        if any(d < 0 for d in dofs):
            raise InvalidInputError(f"torque_dofs must be >= 0, got {dofs}", name="torque_dofs", value=dofs)
        self._layout = _Layout(cs, int(rows), weight, dofs)
        L = self._layout
        self._settings = dict(PERSISTENT_SETTINGS)
        self._settings.update(settings or {})
        self._settings.pop("raise_error", None)
        b = L.block
        self._nb = L.n // b
        # rows of w that rotate with the object: (f, n) spatial, (f_x, f_y) planar (n_z does not)
        self._row_rot = (L.rows == 6 and not L.planar) or (L.rows == 3 and L.planar)
        self._Rrow = np.eye(L.rows)
        # is Q invariant under the per-block rotations? (every b x b block a multiple of I_b)
        Qb = L.Q.reshape(self._nb, b, self._nb, b).transpose(0, 2, 1, 3)
        self._Q_invariant = bool(np.array_equal(Qb, Qb[:, :, :1, :1] * np.eye(b)))
        # CSC order of the structural nonzeros: column-major flat indices into the C-order ravel of (m, n) A
        cols, rows_ = np.nonzero(L.mask.T)
        self._flat = rows_ * L.n + cols
        self._A_pattern = sp.csc_matrix((np.ones(cols.shape[0]), (rows_, cols)), shape=(L.m, L.n))
        self._A_pattern.sort_indices()
        if self._Q_invariant:
            P = sp.csc_matrix(sp.triu(sp.csc_matrix(L.Q)))
            self._P_flat = None
        else:  # P = B^T Q B changes with the rotation: dense upper triangle
            iu, ju = np.triu_indices(L.n)
            order = np.lexsort((iu, ju))  # CSC: by column, then row
            iu, ju = iu[order], ju[order]
            P = sp.csc_matrix((np.ones(iu.shape[0]), (iu, ju)), shape=(L.n, L.n))
            P.sort_indices()
            P.data = L.Q[iu, ju].copy()
            self._P_flat = iu * L.n + ju
        self._P = P
        self._A = np.zeros((L.m, L.n))
        self._A[L.rows : L.rows + L.m_c] = L.C_local
        # the bounds as views of one buffer [lo, hi], so the active bounds are one gather
        self._lohi = np.zeros(2 * L.m)
        self._lo = self._lohi[: L.m]
        self._hi = self._lohi[L.m :]
        self._lo[L.rows : L.rows + L.m_c] = L.c_lo
        self._hi[L.rows : L.rows + L.m_c] = L.c_hi
        for rs in L.torque_row_slices:
            self._lo[rs], self._hi[rs] = -_BIG, _BIG
        self._is_eq = np.zeros(L.m, dtype=bool)
        self._is_eq[L.eq_rows] = True
        self._Ax_sent: np.ndarray | None = None
        self._Ax_tol = 0.0
        self._q_zero = False
        self._zeros = np.zeros(L.n)
        self._no_limits: list[TorqueLimit | None] = [None] * len(cs)
        self._solver: Any = None
        self._ext: Any = None
        self._solved = 1
        self._inaccurate = 2
        self._retries = 0
        #: Wall time [s] of the last tick's OSQP calls (data update and solve; 0 for a reused active set), the rest
        #: being Python / numpy.
        self.last_osqp_time = 0.0
        # active-set reuse: the matrix the cache was built for, the cache, the current entry, the last solution
        self._reuse = bool(reuse_active_set)
        self._A_ref: np.ndarray | None = None
        self._A_ref_tol = 0.0
        self._as_cache: dict[bytes, _ActiveSet] = {}
        self._as: _ActiveSet | None = None
        # (y, multipliers, their rows) of the last tick solved by a reused active set
        self._last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._warm_pending = False
        self._reused = 0
        self._corrections = 0
        self._P_norm = max(1.0, float(abs(L.Q).max()))
        self._Q_identity = bool(np.array_equal(L.Q, np.eye(L.n)))

    @property
    def contacts(self) -> tuple[Contact, ...]:
        """The contacts."""
        return self._layout.contacts

    @property
    def n_variables(self) -> int:
        """Number of unknowns (stacked wrench coordinates)."""
        return self._layout.n

    @property
    def n_constraints(self) -> int:
        """Rows of OSQP's constraint matrix (equalities, contact rows, torque rows)."""
        return self._layout.m

    @property
    def retries(self) -> int:
        """How many ticks so far needed the tightened re-solve."""
        return self._retries

    @property
    def reused_ticks(self) -> int:
        """How many ticks so far were solved by the previous active set (no OSQP call)."""
        return self._reused

    @property
    def corrected_ticks(self) -> int:
        """How many ticks so far were solved by active-set corrections of the previous active set (no OSQP call)."""
        return self._corrections

    def reset(self) -> None:
        """Drop the workspace and the active-set cache (the next :meth:`solve` sets OSQP up afresh, cold)."""
        self._solver = None
        self._ext = None
        self._Ax_sent = None
        self._A_ref = None
        self._as_cache.clear()
        self._as = None
        self._last = None
        self._warm_pending = False

    def solve(
        self,
        w: Any,
        G: Any,
        *,
        rotation: Any = None,
        F_int: Any = None,
        torque_limits: Sequence[TorqueLimit | None] | None = None,
    ) -> InternalForceResult:
        """Solve for this tick (arguments as :func:`build_internal_force_problem`); never returns NaN.

        Raises:
            ShapeError, NonFiniteError, InvalidInputError: bad inputs (torque limits must match ``torque_dofs``).
            SolverError: OSQP rejected the settings at the first setup.
        """
        t0 = time.perf_counter()
        L = self._layout
        A, lo, hi, k, n, b = self._A, self._lo, self._hi, L.rows, L.n, L.block
        # shapes here; finiteness of w, G and R at once below, on the rows they produce
        wv, Gm = np.asarray(w, dtype=float), np.asarray(G, dtype=float)
        if wv.shape != (k,) or Gm.shape != (k, n):
            wv, Gm = _check_w_G(w, G, k, n)
        R = rotation
        if R is not None and not (type(R) is np.ndarray and R.shape == (b, b) and R.dtype == np.float64):
            R = rotation_matrix(rotation, L.planar)
        tls = L.check_torque_limits(torque_limits, fixed=True) if torque_limits is not None else self._no_limits
        # the rows of G x = w, in the object frame: R_row^T G B_R y = R_row^T w
        if R is None:
            A[:k] = Gm
            wl = wv
        else:
            Gc = (Gm.reshape(k, self._nb, b) @ R).reshape(k, n)
            if self._row_rot:
                Rr = self._Rrow
                Rr[:b, :b] = R
                if not L.planar:
                    Rr[3:, 3:] = R
                A[:k] = Rr.T @ Gc
                wl = Rr.T @ wv
            else:
                A[:k] = Gc
                wl = wv
        lo[:k] = wl
        hi[:k] = wl
        if L.has_torque:
            self._torque_rows(tls, R)
        Qinv = L.Qinv
        Px = None
        if F_int is None:
            ref, ref_l = self._zeros, None
        else:  # (finiteness: checked with w and G below)
            ok = type(F_int) is np.ndarray and F_int.shape == (n,) and F_int.dtype == np.float64
            ref = F_int if ok else as_vector(F_int, n, "F_int")
            ref_l = ref if R is None else (ref.reshape(-1, b) @ R).reshape(-1)
        if not self._Q_invariant and R is not None:
            BR = np.kron(np.eye(self._nb), R)
            P_obj = BR.T @ L.Q @ BR
            Qinv = BR.T @ L.Qinv @ BR
            Px = P_obj.ravel()[self._P_flat]
        # finiteness of w, G, R and F_int: checked on the rows they produce, before anything reaches OSQP or the
        # active-set cache; a reused active set needs no check (NaN / inf in its rows or bounds fail its KKT test)
        if self._reuse and Px is None:
            ref_a = self._A_ref
            changed = ref_a is None or not float(abs(A - ref_a).max()) <= self._A_ref_tol
            Qa = None if self._Q_identity else Qinv
            if changed:  # the matrix changed: every factorisation is stale
                self._check_finite(w, G, rotation, wl, F_int, ref_l)
                if ref_a is None:
                    self._A_ref = A.copy()
                    self._A_ref_tol = 1e-12 * (1.0 + float(abs(A).max()))
                else:
                    np.copyto(ref_a, A)
                self._as_cache.clear()
                if self._as is not None:
                    self._as.invalidate()
                    self._as_cache[self._as.key] = self._as
            s = self._as
            if s is not None and not s.degenerate:
                sol = None
                if changed:
                    sol = s.direct(A, Qa, self._lohi, ref_l)
                elif s.X is not None or s.factor(A, Qa):
                    assert s.X is not None
                    sol = s.X @ self._lohi[s.gather]
                    if ref_l is not None:
                        sol += s.Y @ ref_l
                if sol is not None:
                    fast = self._reuse_tick(s, sol, wv, Gm, R, t0)
                    if fast is None:  # the active set changed: correct it (exact, KKT-tested) before OSQP
                        fast = self._corrected(None, s, sol, wv, Gm, R, ref_l, Qa, t0, True, _CORRECTED)
                    if fast is not None:
                        return fast
        # OSQP
        self._check_finite(w, G, rotation, wl, F_int, ref_l)
        if ref_l is None:
            q = self._zeros
        else:
            q = -(L.Q @ ref_l) if Px is None else -(P_obj @ ref_l)
        Ax = A.ravel()[self._flat]
        t1 = time.perf_counter()
        if self._solver is None:
            self._setup(q, Ax, Px)
        else:
            self._update(q, Ax, Px)
            if self._warm_pending and self._last is not None:  # from the last (reused active set) solution
                y_last, lam, act = self._last
                ydual_last = np.zeros(L.m)
                ydual_last[act] = lam
                self._solver.warm_start(x=y_last, y=ydual_last)
        self._warm_pending = False
        y, ydual, status, iterations, polished, solved = self._run()
        self.last_osqp_time = time.perf_counter() - t1
        learn = self._reuse and Px is None
        P = L.Q if Px is None else P_obj  # the cost Hessian in the object frame
        scale = max(1.0, float(abs(wv).max()))
        if y is not None and ydual is not None:
            if polished and self._stationary(P, q, y, ydual, scale):
                fast = self._fast_finish(wv, Gm, R, y, ydual, status, iterations, t0, scale)
                if fast is not None:
                    if learn:
                        self._learn(ydual)
                    return fast
            exact = self._exact_on(y, ydual, polished, wv, Gm, R, ref_l, Qinv, iterations, t0, learn)
            if exact is not None:
                return exact
        # the general path: projection onto the equalities, the tightened re-solve, the fallback
        a = _Assembled.in_frame(L, wv, Gm, ref, A, lo, hi, R, Qinv)
        ya, ax, eq_res, viol, why = (
            a.accept(y) if y is not None and solved else (None, lo, 0.0, 0.0, f"status {status!r}")
        )
        if y is not None and (ya is None or not polished or not self._kkt_ok(y, ydual, a, P, q)):
            self._retries += 1
            self._tighten(True)
            try:
                y, ydual, status, more, polished, solved = self._run()
            finally:
                self._tighten(False)
            iterations += more
            ya, ax, eq_res, viol, why = (
                a.accept(y) if y is not None and solved else (None, lo, 0.0, 0.0, f"status {status!r}")
            )
            if (
                y is not None
                and ydual is not None
                and (ya is None or not polished or not self._kkt_ok(y, ydual, a, P, q))
            ):
                exact = self._exact_on(y, ydual, polished, wv, Gm, R, ref_l, Qinv, iterations, t0, learn)
                if exact is not None:
                    return exact
            # last resort: the tightened (1e-9) ADMM point, accepted when solved and feasible (as checked above)
        result = a.result(ya, ax, eq_res, viol, f"osqp: {why}", "osqp (persistent)", status, t0, iterations)
        self._as = None
        self._last = None
        if ya is None:  # do not warm-start the next tick from an infeasibility certificate
            self._solver.warm_start(x=a.to_frame(result.F_e), y=np.zeros(L.m))
        elif learn and polished and y is not None and ydual is not None and self._kkt_ok(y, ydual, a, P, q):
            self._learn(ydual)
        return result

    def _check_finite(
        self, w: Any, G: Any, rotation: Any, wl: np.ndarray, F_int: Any, ref_l: np.ndarray | None
    ) -> None:
        """Raise (with the culprit named) when the G rows of A, ``wl`` or ``ref_l`` (so w, G, the rotation or F_int)
        are not finite.
        """
        L = self._layout
        k = L.rows
        if math.isfinite(float(self._A[:k].sum()) + float(wl.sum()) + (0.0 if ref_l is None else float(ref_l.sum()))):
            return
        self._lo[:k] = self._hi[:k] = 0.0
        self._A[:k] = 0.0
        _check_w_G(w, G, k, L.n)
        rotation_matrix(rotation, L.planar)
        if F_int is not None:
            as_vector(F_int, L.n, "F_int")
        raise NonFiniteError("w, G and rotation (their product overflows)", None)

    # -- active-set reuse --

    def _key(self, ydual: np.ndarray, y: np.ndarray | None = None) -> bytes:
        """The active set of multipliers ``ydual``: equality rows, then the active inequality rows by decreasing
        multiplier magnitude (the priority for dropping dependent rows), each as its index into ``[lo, hi]`` (upper
        bound when the multiplier is positive). Active: a multiplier above 1e-9 (relative) for polished
        multipliers (``y`` None); for ADMM's (``y`` its primal point), OSQP's own polishing guess
        ``A y - lo < -y_dual`` (lower) or ``hi - A y < y_dual`` (upper).
        """
        scale = max(1.0, float(abs(self._lo[: self._layout.rows]).max()))
        m = self._layout.m
        mag = np.abs(ydual)
        if y is None:
            on = mag > 1e-9 * scale
        else:
            ax = self._A @ y
            on = (ax - self._lo < -ydual) | (self._hi - ax < ydual)
        ineq = np.flatnonzero(~self._is_eq & on)
        ineq = ineq[np.argsort(-mag[ineq], kind="stable")]
        rows = np.concatenate([self._layout.eq_rows, ineq])
        upper = (ydual[rows] > 0) & ~self._is_eq[rows]
        return (rows + m * upper).astype(np.intp).tobytes()

    def _learn(self, ydual: np.ndarray) -> None:
        """Keep the active set of an accepted solution from its multipliers ``ydual``."""
        self._as = self._active_set(self._key(ydual))

    def _exact_on(
        self,
        y: np.ndarray,
        ydual: np.ndarray,
        polished: bool,
        w: np.ndarray,
        G: np.ndarray,
        R: np.ndarray | None,
        ref_l: np.ndarray | None,
        Qinv: np.ndarray,
        iterations: int,
        t0: float,
        learn: bool,
    ) -> InternalForceResult | None:
        """The exact KKT point on the active set of OSQP's solution (dependent rows dropped), when it passes the full
        KKT test, after at most 4 active-set corrections (:meth:`_corrected`): a robust replacement for a polished
        point that fails it (degenerate active sets) or for a failed polish.
        """
        key = self._key(ydual, None if polished else y)
        return self._corrected(
            key, None, None, w, G, R, ref_l, Qinv, t0, learn, "solved (exact on OSQP's active set)", iterations
        )

    def _corrected(
        self,
        key: bytes | None,
        s: _ActiveSet | None,
        sol: np.ndarray | None,
        w: np.ndarray,
        G: np.ndarray,
        R: np.ndarray | None,
        ref_l: np.ndarray | None,
        Qinv: np.ndarray | None,
        t0: float,
        learn: bool,
        status: str,
        iterations: int = 0,
        steps: int = 4,
    ) -> InternalForceResult | None:
        """Primal-dual active-set steps: starting from the set ``key`` (or the rejected KKT point ``sol`` of the set
        ``s``), drop the rows whose multiplier has the wrong sign and add the violated rows at the violated bound
        (ahead of the kept ones, so that a kept row is dropped when the set becomes dependent), solve exactly
        (:meth:`_ActiveSet.direct`) and test (:meth:`_reuse_tick`), at most ``steps`` corrections. Only a point that
        passes the full KKT test is returned; None otherwise (cycling, infeasible, degenerate).
        """
        m, n = self._layout.m, self._layout.n
        tol = 1e-9 * max(1.0, float(abs(w).max()))
        for step in range(steps + 1):
            if s is None or sol is None:
                assert key is not None
                s = _ActiveSet(key, self._is_eq, m)
                sol = s.direct(self._A, Qinv, self._lohi, ref_l)
                if sol is None:
                    return None
                res = self._reuse_tick(s, sol, w, G, R, t0, status=status, iterations=iterations)
                if res is not None:
                    if learn:
                        self._as = self._as_cache[s.key] = s
                    return res
            if step == steps:
                break
            ax = self._A @ sol[:n]
            keep = s.gather[~(sol[n:] * s.sign < -tol)]  # (equality rows have sign 0: always kept)
            member = np.zeros(m, dtype=bool)
            member[keep % m] = True
            over, under = ax - self._hi, self._lo - ax
            add_hi = np.flatnonzero(~member & (over > tol))
            add_lo = np.flatnonzero(~member & (under > tol) & (over <= tol))
            add = np.concatenate([add_hi + m, add_lo])
            add = add[np.argsort(-np.concatenate([over[add_hi], under[add_lo]]), kind="stable")]
            eq = self._is_eq[keep % m]
            new = np.concatenate([keep[eq], add, keep[~eq]]).astype(np.intp)
            if np.array_equal(new, s.gather):
                return None
            key, s, sol = new.tobytes(), None, None
        return None

    def _stationary(self, P: np.ndarray, q: np.ndarray, y: np.ndarray, ydual: np.ndarray, scale: float) -> bool:
        """Stationarity of OSQP's point: ``|P y + q + A^T y_dual|_inf <= 1e-8 max(1, |P|) max(|w|, |y|_2)``."""
        r = ydual @ self._A
        r += y if self._Q_identity and P is self._layout.Q else P @ y
        if q is not self._zeros:
            r += q
        return bool(float(abs(r).max()) <= 1e-8 * self._P_norm * max(scale, math.sqrt(float(y @ y))))

    def _active_set(self, key: bytes) -> _ActiveSet:
        entry = self._as_cache.get(key)
        if entry is None:
            if len(self._as_cache) >= 32:
                self._as_cache.clear()
            entry = self._as_cache[key] = _ActiveSet(key, self._is_eq, self._layout.m)
        return entry

    def _reuse_tick(
        self,
        s: _ActiveSet,
        sol: np.ndarray,
        w: np.ndarray,
        G: np.ndarray,
        R: np.ndarray | None,
        t0: float,
        status: str = _REUSED,
        iterations: int = 0,
    ) -> InternalForceResult | None:
        """The result for ``sol = [y; lambda]``, the KKT point of the previous active set ``s``, when it satisfies
        every KKT condition of this tick's QP (see the class docstring); None otherwise.
        """
        L = self._layout
        k, n = L.rows, L.n
        y = sol[:n]
        ax = self._A @ y
        d = np.maximum(self._lo - ax, ax - self._hi)
        scale = max(1.0, float(abs(w).max()))
        dk = d[:k]
        eq_res = math.sqrt(float(dk @ dk))  # (>= the largest G-row residual)
        viol = float(d[k:].max())
        if not (eq_res <= _EQ_SKIP * scale and viol <= 1e-9 * scale):  # (also catches NaN)
            return None
        if s.signed and not float((sol[n:] * s.sign).min()) >= -1e-9 * scale:
            return None
        x = y if R is None else (y.reshape(-1, R.shape[0]) @ R.T).reshape(-1)
        if status is _REUSED:
            self._reused += 1
            self.last_osqp_time = 0.0
        elif status is _CORRECTED:
            self._corrections += 1
            self.last_osqp_time = 0.0
        self._warm_pending = True  # OSQP's own iterate is older (or wrong): start its next solve from this point
        self._last = (y, sol[n:], s.rows)
        return _new_result(
            wrenches=tuple(map(x.__getitem__, L.cols)),
            F_e=x,
            found=True,
            fallback=False,
            reason="optimal",
            equality_residual=eq_res,
            constraint_violation=max(0.0, viol),
            solver="osqp (persistent)",
            status=status,
            solve_time=time.perf_counter() - t0,
            iterations=iterations,
            _grasp=(G, L.Qinv, w, scale),
            _margin_src=(L, y),
        )

    def _fast_finish(
        self,
        w: np.ndarray,
        G: np.ndarray,
        R: np.ndarray | None,
        y: np.ndarray,
        ydual: np.ndarray,
        status: str,
        iterations: int,
        t0: float,
        scale: float,
    ) -> InternalForceResult | None:
        """The result of a polished OSQP point that needs no projection and passes every check, with a minimum of
        numpy calls; None sends the tick to the general path (projection, re-solve, fallback).
        """
        L = self._layout
        k = L.rows
        ax = self._A @ y
        lo_ax, ax_hi = self._lo - ax, ax - self._hi
        d = np.maximum(lo_ax, ax_hi)
        if not d[L.eq_rows].max() <= _EQ_SKIP * scale:  # (also catches NaN)
            return None
        viol = max(0.0, float(d[k:].max()))
        if viol > _FEAS_TOL * scale:
            return None
        ty, tx = 1e-7 * scale, -1e-6 * scale
        if (((ydual > ty) & (ax_hi < tx)) | ((ydual < -ty) & (lo_ax < tx))).any():
            return None
        x = y if R is None else (y.reshape(-1, R.shape[0]) @ R.T).reshape(-1)
        dk = d[:k]  # the object-frame rows of G x = w: same Euclidean norm as in the world
        eq_res = math.sqrt(float(dk @ dk))
        return _new_result(
            wrenches=tuple(map(x.__getitem__, L.cols)),
            F_e=x,
            found=True,
            fallback=False,
            reason="optimal",
            equality_residual=eq_res,
            constraint_violation=viol,
            solver="osqp (persistent)",
            status=status,
            solve_time=time.perf_counter() - t0,
            iterations=iterations,
            _grasp=(G, L.Qinv, w, scale),
            _margin_src=(L, y),
        )

    def _torque_rows(self, tls: Sequence[TorqueLimit | None], R: np.ndarray | None) -> None:
        L = self._layout
        A, lo, hi = self._A, self._lo, self._hi
        for i, (rs, cs) in enumerate(zip(L.torque_row_slices, L.cols)):
            if rs.stop == rs.start:
                continue
            tl = tls[i]
            if tl is None:
                A[rs, cs] = 0.0
                lo[rs], hi[rs] = -_BIG, _BIG
                continue
            jt = tl.for_contact(L.contacts[i], i)
            if R is not None:
                jt = (jt.reshape(jt.shape[0], -1, L.block) @ R).reshape(jt.shape)
            A[rs, cs] = jt
            lo[rs] = -tl.tau_max - tl.offset
            hi[rs] = tl.tau_max - tl.offset

    def _kkt_ok(
        self, y: np.ndarray, ydual: np.ndarray | None, a: _Assembled | None, P: np.ndarray, q: np.ndarray
    ) -> bool:
        """OSQP's point ``y`` is optimal, not only feasible: stationarity (:meth:`_stationary`, on the point before
        any equality projection, which keeps it with changed equality multipliers) and the multipliers' signs
        match the active bounds (y > 0 only at an upper bound, y < 0 at a lower one; from ``a``'s last check, when
        given).
        """
        if ydual is None:
            return False
        scale = max(1.0, float(abs(self._lo[: self._layout.rows]).max()))
        if not self._stationary(P, q, y, ydual, scale):
            return False
        if a is None:
            return True
        ty, tx = 1e-7 * a.scale, -1e-6 * a.scale
        bad = ((ydual > ty) & (a.ax_hi < tx)) | ((ydual < -ty) & (a.lo_ax < tx))
        return not bool(bad.any())

    # -- OSQP plumbing: the extension object when available (avoids the Python wrapper's per-call overhead) --

    def _setup(self, q: np.ndarray, Ax: np.ndarray, Px: np.ndarray | None) -> None:
        import osqp

        solver = osqp.OSQP()
        A = self._A_pattern.copy()
        A.data = Ax.copy()
        P = self._P.copy()
        if Px is not None:
            P.data = Px.copy()
        try:
            solver.setup(P, q, A, self._lo.copy(), self._hi.copy(), verbose=False, **self._settings)
        except (TypeError, ValueError, AttributeError) as e:
            raise SolverError(f"OSQP setup failed: {e}", solver="osqp", available=qpsolvers.available_solvers) from e
        self._solver = solver
        ext = getattr(solver, "_solver", None)
        fast = all(hasattr(ext, a) for a in ("update_data_vec", "update_data_mat", "solve", "solution", "info"))
        self._ext = ext if fast else None
        self._solved = int(osqp.SolverStatus.OSQP_SOLVED)
        self._inaccurate = int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
        self._q_zero = q is self._zeros
        self._Ax_sent = Ax.copy()
        self._Ax_tol = 1e-12 * (1.0 + float(abs(Ax).max()))

    def _update(self, q: np.ndarray, Ax: np.ndarray, Px: np.ndarray | None) -> bool:
        sent = self._Ax_sent
        push_A = sent is None or float(abs(Ax - sent).max()) > self._Ax_tol
        q_new = None if (q is self._zeros and self._q_zero) else q
        self._q_zero = q is self._zeros
        if self._ext is not None:
            self._ext.update_data_vec(q=q_new, l=self._lo, u=self._hi)
            if push_A or Px is not None:
                self._ext.update_data_mat(P_x=Px, P_i=None, A_x=Ax if push_A else None, A_i=None)
        else:
            kw: dict[str, Any] = {"q": q, "l": self._lo, "u": self._hi}
            if push_A:
                kw["Ax"] = Ax
            if Px is not None:
                kw["Px"] = Px
            self._solver.update(**kw)
        if push_A:
            self._Ax_sent = Ax.copy()
            self._Ax_tol = 1e-12 * (1.0 + float(abs(Ax).max()))
        return push_A

    def _run(self) -> tuple[np.ndarray | None, np.ndarray | None, str, int, bool, bool]:
        """``(x, y, status, iterations, polished, solved)``: x and y (multipliers, polished or ADMM's) None unless
        OSQP reports solved or solved inaccurate (``solved`` False: only a KKT-certified exact point may come of
        it).
        """
        if self._ext is not None:
            self._ext.solve()
            info, sol = self._ext.info, self._ext.solution
        else:
            res = self._solver.solve(raise_error=False)
            info, sol = res.info, res
        val = int(info.status_val)
        solved = val == self._solved
        ok = solved or val == self._inaccurate
        polished = solved and int(info.status_polish) == 1
        # the extension hands out fresh arrays (copies of its buffers); the wrapper's results may be views
        x = (sol.x if self._ext is not None else np.array(sol.x, dtype=float)) if ok else None
        y = (sol.y if self._ext is not None else np.array(sol.y, dtype=float)) if ok else None
        return x, y, str(info.status), int(info.iter), polished, solved

    def _tighten(self, tight: bool) -> None:
        if tight:
            self._solver.update_settings(eps_abs=1e-9, eps_rel=1e-9)
        else:
            self._solver.update_settings(
                eps_abs=self._settings.get("eps_abs", 1e-3), eps_rel=self._settings.get("eps_rel", 1e-3)
            )
