"""The persistent path: :class:`InternalForceQP`, the internal-force QP solved at every control tick.

One OSQP workspace (:class:`~mic_pin.internal_forces.osqp_workspace.OSQPWorkspace`), warm-started, on the
wrenches expressed in the object frame; before it, the previous tick's active set
(:class:`~mic_pin.internal_forces.active_set.ActiveSetSolver`); after it, the exact KKT point on OSQP's active
set, else the exact chain of :mod:`~mic_pin.internal_forces.certify` (exact solvers, Farkas certificate, LP phase
1). The maths is in :mod:`mic_pin.internal_forces.problem`.
"""

from __future__ import annotations

import math
import operator
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from mic_pin.exceptions import InvalidInputError, NonFiniteError, SolverError
from mic_pin.internal_forces.active_set import EXACT, ActiveSetSolver
from mic_pin.internal_forces.assembled import AssembledQP
from mic_pin.internal_forces.certify import STAT_TOL, daqp_solve
from mic_pin.internal_forces.contacts import Contact, check_contacts, rotation_matrix
from mic_pin.internal_forces.layout import QPLayout, check_w_G
from mic_pin.internal_forces.osqp_workspace import OSQPSolution, OSQPWorkspace
from mic_pin.internal_forces.reduced import EqualityReduction
from mic_pin.internal_forces.result import PERSISTENT_SOLVER, InternalForceResult, object_frame_result
from mic_pin.internal_forces.settings import (
    BIG,
    EQ_SKIP,
    FEAS_TOL,
    MAX_INPUT,
    PERSISTENT_SETTINGS,
    array_max,
    check_magnitude,
)
from mic_pin.internal_forces.torque_limits import TorqueLimit
from mic_pin.validation import as_vector

__all__ = ["DAQP_EXACT", "EQUALITY_OPTIMUM", "MILD_CHANGES", "SKIP_AFTER", "SKIP_RUN", "InternalForceQP"]

DAQP_EXACT = "solved (DAQP, KKT-verified)"  # status of a tick solved by DAQP before OSQP (``exact_first``)
#: status of a tick on which DAQP's problem needed no solve: the optimum subject to the equality rows alone satisfies
#: every other row (KKT-verified)
EQUALITY_OPTIMUM = "solved (equality-constrained optimum, KKT-verified)"
#: ``exact_first="auto"``: the previous active set is corrected (one step) only when that changes at most this many
#: rows; a larger change goes to DAQP at once
MILD_CHANGES = 2
#: ``exact_first="auto"``: after this many consecutive ticks on which the previous active set failed, it is tried
#: only on every ``SKIP_RUN + 1``-th tick (the others go to DAQP at once): problems unrelated to the last one
SKIP_AFTER = 3
SKIP_RUN = 3


def _diagonal_blocks(M: np.ndarray, b: int, count: int) -> np.ndarray:
    """A writable ``(count, b, b)`` view of the first ``count`` diagonal ``b x b`` blocks of the C-ordered ``M``."""
    step = M.strides[0] + M.strides[1]
    return np.lib.stride_tricks.as_strided(M, (count, b, b), (b * step, M.strides[0], M.strides[1]), writeable=True)


class _Tick:
    """One tick's data, in the object frame where it rotates (the rows themselves are in the workspace's ``A``).

    One instance per :class:`InternalForceQP`, overwritten at every tick (no allocation in the control loop).
    """

    __slots__ = ("Gm", "P", "Px", "Qinv", "R", "ref", "ref_l", "scale", "wl", "wv")
    wv: np.ndarray  # w (world)
    scale: float  # wrench_scale(w)
    Gm: np.ndarray  # G (world)
    R: np.ndarray | None  # the object rotation
    wl: np.ndarray  # the right-hand side of the object-frame G rows
    ref: np.ndarray  # F_int (world; zeros when not given)
    ref_l: np.ndarray | None  # F_int in the object frame, or None
    Qinv: np.ndarray  # Q^-1 in the object frame
    Px: np.ndarray | None  # P's values for OSQP when they change with R (Q not rotation invariant), else None
    P: np.ndarray  # the cost Hessian in the object frame


class InternalForceQP:
    """The internal-force QP with a persistent, warm-started OSQP workspace, for use at every control tick.

    The sparsity pattern is fixed at construction (contacts, task rows, joints per arm). OSQP works on the wrenches
    expressed in the OBJECT frame (each contact's block rotated by R^T, R the ``rotation`` passed to :meth:`solve`):
    there the friction rows are constant and, for grasps fixed on the object, so is the rotated grasp matrix, so a
    tick usually only updates OSQP's vectors (``update(q=, l=, u=)``: no refactorisation); the matrix values
    (``Ax``) are pushed only when they changed (moving grasp points, torque-limit Jacobians). OSQP starts from the
    previous solution (warm start) with a loose ADMM tolerance and polishes it. The answer is then the exact KKT
    point on the active set of OSQP's point (dependent rows dropped, at most 4 primal-dual corrections), accepted
    only when it passes the full KKT test (the G rows to 1e-11, the other rows to 1e-9, multipliers of the right
    signs): it depends on OSQP only through the active set, not on OSQP's iterate, so the same problem gets the
    same answer whatever the workspace solved before. Otherwise (OSQP stopped, polishing failed, a degenerate set,
    an OSQP error) the exact chain decides (:meth:`AssembledQP.finish
    <mic_pin.internal_forces.assembled.AssembledQP.finish>`): OSQP's primal-infeasibility certificate when it
    holds (INFEASIBLE), else the exact solvers (SOLVED, KKT-verified), else the LP phase 1 (INFEASIBLE, or
    BUDGET_EXHAUSTED with the best feasible point). Same problem, result and fallback as
    :func:`solve_internal_forces`.

    **Active-set reuse** (``reuse_active_set=True``, the default): after an accepted OSQP solution its active set is
    kept (equality rows, and the inequality rows with a nonzero multiplier, at their lower or upper bound), and the
    next tick first evaluates the equality-constrained QP on it (:class:`~mic_pin.internal_forces.active_set.
    ActiveSetSolver`). While the constraint matrix is unchanged (the usual case in the object frame) the
    factorisation is kept and a tick costs two small matrix-vector products; when it changes (torque-limit
    Jacobians, moving grasp points) the system is solved afresh (Cholesky, LAPACK ``dposv``). The point is accepted
    only when it satisfies the KKT conditions of the full QP, so it IS the QP's unique optimum (the one OSQP +
    polishing converges to). When the active set has changed (a violated row, or a multiplier of the wrong sign),
    what follows depends on ``exact_first`` (below); the tick goes to OSQP as above, warm-started from the last
    solution, only when that gives no certified point. Not used when Q is not invariant under the rotation (P then
    changes every tick). :attr:`reused_ticks` and :attr:`corrected_ticks` count the ticks solved by the previous
    set and by its corrections (statuses ``"solved (previous active set)"`` and ``"solved (active set
    corrected)"``, ``iterations`` 0: no OSQP call).

    **When the previous active set fails** (``exact_first``): ``"auto"`` (the default) makes one primal-dual
    correction when the set changed by at most :data:`MILD_CHANGES` rows (violated rows plus multipliers of the
    wrong sign) and the corrected set needs no dependent row dropped (a cached set is evaluated on its
    factorisation), and otherwise solves the tick with the exact dual active-set solver DAQP from scratch (status
    ``"solved (DAQP, KKT-verified)"``: its point accepted when it passes the KKT test with DAQP's multipliers,
    stationarity 1e-8, rows as above, multipliers' signs; else the exact KKT point of its active set). DAQP solves
    the problem with its equality rows eliminated when that applies (:class:`~mic_pin.internal_forces.reduced.
    EqualityReduction`: a null-space basis kept while the object-frame grasp rows do not change; no torque rows,
    equality rows of full rank), its point tested against every row of the full problem; there, when the optimum
    subject to the equality rows alone satisfies every other row and passes the same KKT test, it is the answer
    without a DAQP call (status :data:`EQUALITY_OPTIMUM`); after
    :data:`SKIP_AFTER` consecutive ticks on which the previous set failed (problems unrelated to the last one) it
    is tried only on every ``SKIP_RUN + 1``-th tick, the others going to DAQP at once. With no previous set (the
    first tick, after a reset or a tick the exact chain decided) OSQP runs, as before. ``True``: DAQP whenever
    the previous set fails, no corrections (also with ``reuse_active_set=False``: DAQP at every tick). ``False``:
    up to 4 corrections, then OSQP (the behaviour before 0.2.0). Every path is KKT-certified: the verdict and the
    solution (to rounding) do not depend on the option nor on what the workspace solved before. OSQP stays the
    backend: with ``reuse_active_set=False`` and ``"auto"`` it runs at every tick, and it runs whenever DAQP is not
    installed or gives no certified point.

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
        reuse_active_set: Try the previous active set before OSQP (see above); False: OSQP at every tick (DAQP with
            ``exact_first=True``).
        exact_first: ``"auto"`` (default), True or False: what follows a failed previous active set (see above).

    Attributes:
        last_osqp_time: Wall time [s] of the last tick's OSQP calls (data update and solve; 0 for a reused active
            set), the rest being Python / numpy.

    Raises:
        InvalidInputError: bad contacts, rows, torque_dofs, weight or exact_first.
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
        exact_first: bool | str = "auto",
    ) -> None:
        cs = check_contacts(contacts)
        if rows is None:
            rows = 3 if cs[0].planar else 6
        if isinstance(rows, bool) or not isinstance(rows, int | np.integer) or rows < 1:
            raise InvalidInputError(f"rows must be a positive integer, got {rows!r}", name="rows", value=rows)
        dofs = [0] * len(cs) if torque_dofs is None else [0 if d is None else int(d) for d in torque_dofs]
        if any(d < 0 for d in dofs):
            raise InvalidInputError(f"torque_dofs must be >= 0, got {dofs}", name="torque_dofs", value=dofs)
        self._layout = L = QPLayout(cs, int(rows), weight, dofs)
        opts = dict(PERSISTENT_SETTINGS)
        opts.update(settings or {})
        opts.pop("raise_error", None)
        b = L.block
        self._nb = L.n // b
        # rows of w that rotate with the object: (f, n) spatial, (f_x, f_y) planar (n_z does not)
        self._row_rot = (L.rows == 6 and not L.planar) or (L.rows == 3 and L.planar)
        self._RrowT = np.eye(L.rows)  # R_row^T: the rotation of w's rotating rows to the object frame
        # blockdiag(R, ..., R) (n x n): the per-block rotations as one product; its diagonal blocks as one view
        self._BR = np.zeros((L.n, L.n))
        self._BR_blocks = _diagonal_blocks(self._BR, b, self._nb)
        self._RrowT_blocks = _diagonal_blocks(self._RrowT, b, 1 if L.planar else 2) if self._row_rot else None
        # spatial rows and at least two blocks: R_row^T = blockdiag(R^T, R^T) is the transpose of B_R's leading
        # 6 x 6 block (a view: nothing to write per tick)
        self._RrowT_of_BR = self._BR[:6, :6].T if self._row_rot and not L.planar and self._nb >= 2 else None
        self._Gc = np.zeros((L.rows, L.n))
        # [w_l; ref_l]: the object-frame G rows' right-hand side and reference, stacked (the reduced DAQP tick's
        # input in one product)
        self._wr = np.zeros(L.rows + L.n)
        self._wl = self._wr[: L.rows]
        self._ref_l = self._wr[L.rows :]
        # is Q invariant under the per-block rotations? (every b x b block a multiple of I_b)
        Qb = L.Q.reshape(self._nb, b, self._nb, b).transpose(0, 2, 1, 3)
        self._Q_invariant = bool(np.array_equal(Qb, Qb[:, :, :1, :1] * np.eye(b)))
        self._A = np.zeros((L.m, L.n))
        self._A[L.rows : L.rows + L.m_c] = L.C_local
        self._A_G = self._A.reshape(-1)[: L.rows * L.n]  # (the G rows, flat: a view)
        # the bounds as views of one buffer [lo, hi], so the active bounds are one gather
        self._lohi = np.zeros(2 * L.m)
        self._lo = self._lohi[: L.m]
        self._hi = self._lohi[L.m :]
        self._lohi_G = self._lohi.reshape(2, L.m)[:, : L.rows]  # (the G rows' lo and hi: a (2, rows) view)
        self._lo[L.rows : L.rows + L.m_c] = L.c_lo
        self._hi[L.rows : L.rows + L.m_c] = L.c_hi
        for rs in L.torque_row_slices:
            self._lo[rs], self._hi[rs] = -BIG, BIG
        is_eq = np.zeros(L.m, dtype=bool)
        is_eq[L.eq_rows] = True
        self._zeros = np.zeros(L.n)
        self._no_limits: list[TorqueLimit | None] = [None] * len(cs)
        self._retries = 0
        #: ticks that called OSQP
        self.osqp_calls = 0
        #: ticks that called DAQP before OSQP (``exact_first`` "auto" or True)
        self.daqp_calls = 0
        self.last_osqp_time = 0.0
        self._reuse = bool(reuse_active_set)
        self._P_norm = max(1.0, float(abs(L.Q).max()))
        self._Q_identity = bool(np.array_equal(L.Q, np.eye(L.n)))
        self._osqp = OSQPWorkspace(L, self._Q_invariant, self._lo, self._hi, opts)
        self._sets = ActiveSetSolver(L, self._A, self._lohi, is_eq)
        self._sets.rotation_blocks = self._BR
        if not (isinstance(exact_first, bool) or exact_first == "auto"):
            raise InvalidInputError(
                f"exact_first must be True, False or 'auto', got {exact_first!r}", name="exact_first", value=exact_first
            )
        self._exact_first: bool | str = exact_first
        if exact_first is True:
            self._sets.correction_steps = 0
        elif exact_first == "auto":  # one cheap correction for a small change of the set, else DAQP
            self._sets.correction_steps = 1
            self._sets.mild_changes = MILD_CHANGES
        # DAQP before OSQP when the previous active set does not give the answer ("auto": with active-set reuse only)
        self._daqp_first = exact_first is True or (exact_first == "auto" and self._reuse)
        # DAQP's row types (equalities 5), valid while no torque rows (their bounds change per tick)
        self._sense = np.where(is_eq, 5, 0).astype(np.intc)
        self._rows_buf = np.zeros((3, L.m))  # (the DAQP check's A y, lo - A y, A y - hi)
        self._r_buf = np.zeros(L.n)
        self._skips = self._exact_first == "auto"
        self._misses = 0  # consecutive ticks the previous active set failed on
        self._skipped = 0  # consecutive ticks it was not tried on
        self._tick = _Tick()
        # DAQP on the QP with its equality rows eliminated (a null-space basis kept while the G rows do not change);
        # not with torque rows (their bounds change every tick)
        self._reduction = None if L.has_torque else EqualityReduction(L, self._A, self._lo, self._hi, L.Q)
        eq_list = L.eq_rows.tolist()
        #: the equality rows' entries of a list, as a tuple
        self._eq_rows_of = operator.itemgetter(*eq_list) if len(eq_list) > 1 else lambda v: (v[eq_list[0]],)
        in_list = [] if self._reduction is None else self._reduction.ineq.tolist()
        #: the inequality rows' entries of a list, as a tuple (with the reduction only)
        self._ineq_rows_of = (
            operator.itemgetter(*in_list) if len(in_list) > 1 else lambda v: tuple(v[i] for i in in_list)
        )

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
        """How many ticks so far went to the exact chain (OSQP gave no certified point)."""
        return self._retries

    @property
    def reused_ticks(self) -> int:
        """How many ticks so far were solved by the previous active set (no OSQP call)."""
        return self._sets.reused

    @property
    def corrected_ticks(self) -> int:
        """How many ticks so far were solved by active-set corrections of the previous active set (no OSQP call)."""
        return self._sets.corrections

    def snapshot(self) -> tuple[Any, ...]:
        """The state the next tick's answer depends on, for :meth:`restore` (a transactional control tick).

        The answer depends on OSQP only through the active set it identifies (:meth:`solve`), so OSQP's own
        iterate is not part of it.
        """
        red = None if self._reduction is None else self._reduction.state()
        return (self._sets.snapshot(), self._retries, self._misses, self._skipped, red)

    def restore(self, state: tuple[Any, ...]) -> None:
        """Back to a :meth:`snapshot`: the next tick is answered as if the ticks since had not happened."""
        sets, self._retries, self._misses, self._skipped, red = state
        self._sets.restore(sets)
        if self._reduction is not None and red is not None:
            self._reduction.set_state(red)

    def reset(self) -> None:
        """Drop the workspace and the active-set cache (the next :meth:`solve` sets OSQP up afresh, cold)."""
        self._osqp.reset()
        self._sets.reset()
        if self._reduction is not None:
            self._reduction.reset()
        self._misses = self._skipped = 0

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
        t = self._load(w, G, rotation, F_int, torque_limits)
        # finiteness of w, G, R and F_int: checked on the rows they produce, before anything reaches OSQP or the
        # active-set cache; a reused active set needs no check (NaN / inf in its rows or bounds fail its KKT test)
        if self._reuse and t.Px is None:  # the previous active set or its corrections (no OSQP call)
            sets = self._sets
            if self._skips and self._misses >= SKIP_AFTER and self._skipped < SKIP_RUN and sets.has_set:
                # unrelated problems of late: straight to DAQP. The matrix is compared with the cache's when the
                # previous set is next tried; until then no cached factorisation is used (matrix_checked False)
                self._skipped += 1
                sets.matrix_checked = False
                self._check_finite(w, G, rotation, t.wl, F_int, t.ref_l)
            else:
                changed = sets.matrix_changed()
                if changed:  # the matrix changed: every factorisation is stale
                    self._check_finite(w, G, rotation, t.wl, F_int, t.ref_l)
                    sets.rebase()
                sets.matrix_checked = True
                self._skipped = 0
                Qinv = None if self._Q_identity else t.Qinv
                fast = sets.previous(changed, Qinv, t.ref_l, t.wv, t.Gm, t.R, t0, t.scale)
                if fast is not None:
                    self._misses = 0
                    self.last_osqp_time = 0.0
                    return fast
                self._misses += 1
                if not changed:  # (the G rows equal the checked ones: only w, R and F_int's rows are left to check)
                    self._check_finite(w, G, rotation, t.wl, F_int, t.ref_l, sets.checked_rows_max)
        else:
            self._check_finite(w, G, rotation, t.wl, F_int, t.ref_l)
        # DAQP before OSQP ("auto": only when a previous set failed; the first tick, or one after the exact chain,
        # sets OSQP up as before)
        if self._daqp_first and t.Px is None and (self._exact_first is True or self._sets.has_set):
            exact = self._daqp_tick(t, t0)
            if exact is not None:
                self.last_osqp_time = 0.0
                return exact
        return self._osqp_tick(t, t0)

    def _daqp_tick(self, t: _Tick, t0: float) -> InternalForceResult | None:
        """DAQP's answer when it passes the KKT test with its own multipliers, else the exact point of its active set.

        DAQP solves from scratch (no warm start), so its answer depends on the problem only. It solves the reduced
        problem (:class:`~mic_pin.internal_forces.reduced.EqualityReduction`: the equality rows eliminated) when the
        reduction applies (no torque rows, equality rows of full rank), else the full one. None: OSQP must run.
        """
        red = self._reduction
        if red is not None and red.prepare():
            return self._reduced_daqp_tick(red, t, t0)
        ident = self._Q_identity
        q = self._zeros if t.ref_l is None else -t.ref_l if ident else -(t.P @ t.ref_l)
        L = self._layout
        got = daqp_solve(t.P, q, self._A, self._lo, self._hi, None if L.has_torque else self._sense)
        if got is None:
            return None
        self.daqp_calls += 1
        y, lam = got
        scale = t.scale
        A, (ax, lo_ax, ax_hi), r = self._A, self._rows_buf, self._r_buf
        np.dot(A, y, out=ax)
        np.subtract(self._lo, ax, out=lo_ax)
        np.subtract(ax, self._hi, out=ax_hi)
        d = np.maximum(lo_ax, ax_hi)
        k = L.rows
        np.dot(lam, A, out=r)
        r += y if ident else t.P @ y
        r += q
        ty, tx = 1e-7 * scale, -1e-6 * scale
        viol = max(0.0, float(array_max(d[k:])))
        if (
            float(array_max(d[L.eq_rows])) <= EQ_SKIP * scale
            and viol <= FEAS_TOL * scale
            and float(array_max(abs(r))) <= STAT_TOL * self._P_norm * max(scale, math.sqrt(float(y @ y)))
            # (no multiplier above ty at a row 1e-6 below its bound: lam > ty at an upper bound, lam < -ty at a lower)
            and not np.count_nonzero((abs(lam) > ty) & (np.where(lam > 0.0, ax_hi, lo_ax) < tx))
        ):
            if self._reuse:
                self._sets.learn(lam, lazy=True)  # (found when the next tick tries it: not while DAQP goes first)
            x = None if t.R is None else self._BR @ y
            dk = d[:k]
            g_res = math.sqrt(float(dk @ dk))  # (g_residual)
            return object_frame_result(L, y, t.R, t.Gm, t.wv, scale, g_res, viol, DAQP_EXACT, t0, 0, x=x)
        return self._exact_on(y, lam, True, t.wv, t.Gm, t.R, t.ref_l, t.Qinv, 0, t0, self._reuse, DAQP_EXACT)

    def _reduced_daqp_tick(self, red: EqualityReduction, t: _Tick, t0: float) -> InternalForceResult | None:
        """:meth:`_daqp_tick` on the reduced problem, its point tested against the full QP's rows.

        The KKT test is the full one: every row of ``A`` evaluated at ``y = y_p + N z`` (the equality rows to
        1e-11, the other rows to 1e-6, relative), the multipliers' signs as in :meth:`_daqp_tick`, and the
        stationarity residual in the reduced unknowns, whose 2-norm is that of the full residual with the
        least-squares equality multipliers (the test bounds the 2-norm, so it is at least as strict as a bound on
        the largest entry).
        """
        L = self._layout
        n, k = L.n, L.rows
        if t.ref_l is None:
            red.data(t.wl, None)
        elif t.wl is self._wl and t.ref_l is self._ref_l:  # ([w_l; ref_l] already stacked in one buffer)
            red.data_stacked(self._wr)
        else:
            red.data(t.wl, t.ref_l)
        if min(red.slack_u.tolist()) >= 0.0:  # (the equality rows' own optimum satisfies the others: no DAQP call)
            res = self._equality_optimum(red, t, t0)
            if res is not None:
                return res
        got = daqp_solve(red.H, red.f, red.AN, red.lower, red.upper, red.sense, finite=False)
        if got is None:
            return None
        z, lam_i = got
        yr = red.point(z, lam_i)
        yrl = yr.tolist()  # (small reductions in Python)
        y_norm = math.hypot(*yrl[:n])
        if not math.isfinite(y_norm):  # (then so are z and A y, the entries of A being below MAX_INPUT: no NaN)
            return None  # (as daqp_solve does for a non-finite point)
        self.daqp_calls += 1
        y = yr[:n]
        scale = t.scale
        A, (ax, lo_ax, ax_hi) = self._A, self._rows_buf
        np.dot(A, y, out=ax)
        np.subtract(self._lo, ax, out=lo_ax)
        np.subtract(ax, self._hi, out=ax_hi)
        dl = np.maximum(lo_ax, ax_hi).tolist()  # (the rows' violations)
        viol = max(0.0, max(dl[k:]))
        if (
            max(self._eq_rows_of(dl)) <= EQ_SKIP * scale
            and viol <= FEAS_TOL * scale
            and math.hypot(*yrl[n:]) <= STAT_TOL * self._P_norm * max(scale, y_norm)
            and self._signs_ok(lam_i, red.ineq, lo_ax, ax_hi, scale)
        ):
            if self._reuse:
                self._sets.learn(lam_i, lazy=True, rows=red.ineq)
            x = None if t.R is None else self._BR @ y
            g_res = math.hypot(*dl[:k])  # (g_residual)
            return object_frame_result(L, y, t.R, t.Gm, t.wv, scale, g_res, viol, DAQP_EXACT, t0, 0, x=x)
        lam = np.zeros(L.m)
        lam[red.ineq] = lam_i
        return self._exact_on(y, lam, True, t.wv, t.Gm, t.R, t.ref_l, t.Qinv, 0, t0, self._reuse, DAQP_EXACT)

    def _equality_optimum(self, red: EqualityReduction, t: _Tick, t0: float) -> InternalForceResult | None:
        """The optimum subject to the equality rows alone, ``y_u``, when it passes the full KKT test, else None.

        With no inequality row violated (tested on every row of ``A``: the inequality rows to 0, the equality rows
        to 1e-11 relative) and the stationarity residual ``N^T P (y_u - ref)`` (the full one's 2-norm, as in
        :meth:`_reduced_daqp_tick`) below its tolerance, ``y_u`` is a KKT point with zero inequality multipliers:
        the QP's unique optimum. Its active set (the equality rows) is kept.
        """
        L = self._layout
        k = L.rows
        y = red.y_u.copy()
        scale = t.scale
        A, (ax, lo_ax, ax_hi) = self._A, self._rows_buf
        np.dot(A, y, out=ax)
        np.subtract(self._lo, ax, out=lo_ax)
        np.subtract(ax, self._hi, out=ax_hi)
        dl = np.maximum(lo_ax, ax_hi).tolist()
        r = red.NtP @ (y if t.ref_l is None else y - t.ref_l)
        y_norm = math.hypot(*y.tolist())
        if not (
            max(self._ineq_rows_of(dl)) <= 0.0
            and max(self._eq_rows_of(dl)) <= EQ_SKIP * scale
            and math.hypot(*r.tolist()) <= STAT_TOL * self._P_norm * max(scale, y_norm)  # (False for NaN)
        ):
            return None
        if self._reuse:
            self._sets.learn(red.zero_multipliers, lazy=True, rows=red.ineq)
        x = None if t.R is None else self._BR @ y
        viol = max(0.0, max(dl[k:]))
        g_res = math.hypot(*dl[:k])  # (g_residual)
        return object_frame_result(L, y, t.R, t.Gm, t.wv, scale, g_res, viol, EQUALITY_OPTIMUM, t0, 0, x=x)

    @staticmethod
    def _signs_ok(lam_i: np.ndarray, rows: np.ndarray, lo_ax: np.ndarray, ax_hi: np.ndarray, scale: float) -> bool:
        """No multiplier above ``1e-7 scale`` at a row more than ``1e-6 scale`` inside the bound it points to.

        ``lam_i``: the multipliers of the rows ``rows`` (> 0: upper bound, < 0: lower); ``lo_ax``, ``ax_hi``: every
        row's ``lo - A y`` and ``A y - hi``. Only the nonzero multipliers are looked at (DAQP's active rows).
        """
        ty, tx = 1e-7 * scale, -1e-6 * scale
        for i in lam_i.nonzero()[0].tolist():
            v = float(lam_i[i])
            if abs(v) > ty and float(ax_hi[rows[i]] if v > 0.0 else lo_ax[rows[i]]) < tx:
                return False
        return True

    def _load(
        self, w: Any, G: Any, rotation: Any, F_int: Any, torque_limits: Sequence[TorqueLimit | None] | None
    ) -> _Tick:
        """Write this tick's rows into ``A``, ``lo``, ``hi`` (object frame); return its data (the reused record)."""
        L = self._layout
        k, n, b = L.rows, L.n, L.block
        # shapes here; finiteness of w, G and R at once later, on the rows they produce
        wv = w if type(w) is np.ndarray and w.dtype == np.float64 else np.asarray(w, dtype=float)
        Gm = G if type(G) is np.ndarray and G.dtype == np.float64 else np.asarray(G, dtype=float)
        if wv.shape != (k,) or Gm.shape != (k, n):
            wv, Gm = check_w_G(w, G, k, n)
        wlst = wv.tolist()  # (small reductions in Python: no numpy reduction in the tick)
        w_max = max(map(abs, wlst))
        if not (w_max < MAX_INPUT and math.isfinite(sum(wlst))):  # (NaN, inf: the sum; the precise error first)
            check_w_G(w, G, k, n)
            check_magnitude("w", wv)
        R = rotation
        if R is not None:
            if not (type(R) is np.ndarray and R.shape == (b, b) and R.dtype == np.float64):
                R = rotation_matrix(rotation, L.planar)
            self._BR_blocks[...] = R
        tls = L.check_torque_limits(torque_limits, fixed=True) if torque_limits is not None else self._no_limits
        wl = self._equality_rows(wv, Gm, R)
        if L.has_torque:
            self._torque_rows(tls, R)
        ref, ref_l = (self._zeros, None) if F_int is None else self._reference(F_int, R)
        Qinv, Px, P = L.Qinv, None, L.Q
        if not self._Q_invariant and R is not None:
            BR = self._BR  # (blockdiag(R, ..., R): _load wrote it)
            P = BR.T @ L.Q @ BR
            Qinv = BR.T @ L.Qinv @ BR
            Px = self._osqp.P_values(P)
        t = self._tick
        t.wv, t.Gm, t.R, t.wl, t.ref, t.ref_l, t.Qinv, t.Px, t.P = wv, Gm, R, wl, ref, ref_l, Qinv, Px, P
        t.scale = max(1.0, w_max)  # (wrench_scale(w))
        return t

    def _equality_rows(self, wv: np.ndarray, Gm: np.ndarray, R: np.ndarray | None) -> np.ndarray:
        """The rows of G x = w, in the object frame: ``R_row^T G B_R y = R_row^T w``; returns their right-hand side."""
        L = self._layout
        A, k = self._A, L.rows
        if R is None:
            A[:k] = Gm
            wl = wv
        else:  # (the block rotations are in self._BR: _load wrote them)
            if self._RrowT_blocks is not None:  # (R_row^T: its blocks R^T)
                RrowT = self._RrowT_of_BR
                if RrowT is None:
                    self._RrowT_blocks[...] = R.T
                    RrowT = self._RrowT
                np.dot(RrowT, np.dot(Gm, self._BR, out=self._Gc), out=A[:k])
                wl = np.dot(RrowT, wv, out=self._wl)
            else:
                np.dot(Gm, self._BR, out=A[:k])
                wl = wv
        self._lohi_G[...] = wl  # (lo[:k] and hi[:k] at once)
        return wl

    def _torque_rows(self, tls: Sequence[TorqueLimit | None], R: np.ndarray | None) -> None:
        L = self._layout
        A, lo, hi = self._A, self._lo, self._hi
        for i, (rs, cs) in enumerate(zip(L.torque_row_slices, L.cols)):
            if rs.stop == rs.start:
                continue
            tl = tls[i]
            if tl is None:
                A[rs, cs] = 0.0
                lo[rs], hi[rs] = -BIG, BIG
                continue
            jt = tl.for_contact(L.contacts[i], i)
            if R is not None:
                jt = (jt.reshape(jt.shape[0], -1, L.block) @ R).reshape(jt.shape)
            A[rs, cs] = jt
            lo[rs], hi[rs] = tl.bounds()

    def _reference(self, F_int: Any, R: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """``F_int`` as a float vector and its object-frame value; finiteness checked later."""
        n = self._layout.n
        ok = type(F_int) is np.ndarray and F_int.shape == (n,) and F_int.dtype == np.float64
        ref = F_int if ok else as_vector(F_int, n, "F_int")
        # |ref|_2 < MAX_INPUT bounds every entry (also false for NaN / inf, and on overflow): the precise check then
        if not float(ref @ ref) < MAX_INPUT * MAX_INPUT:
            as_vector(F_int, n, "F_int")
            check_magnitude("F_int", ref)
        return ref, (ref if R is None else np.dot(ref, self._BR, out=self._ref_l))  # (to_frame: blocks times R)

    def _check_finite(
        self,
        w: Any,
        G: Any,
        rotation: Any,
        wl: np.ndarray,
        F_int: Any,
        ref_l: np.ndarray | None,
        rows_max: float | None = None,
    ) -> None:
        """Raise (with the culprit named) when the G rows of A, ``wl`` or ``ref_l`` are not finite.

        The culprit is one of w, G, the rotation or F_int; the G rows are zeroed first (the workspace stays usable).
        ``rows_max``: a bound on ``|A[:rows]|`` already known (the G rows unchanged since they were checked), or None.
        """
        L = self._layout
        k = L.rows
        if rows_max is not None and rows_max < MAX_INPUT:
            g_max = rows_max
        else:
            gk = self._A_G
            g2 = float(gk @ gk)  # (|A[:k]|_F < MAX_INPUT bounds every entry; NaN, inf, overflow: the entries then)
            g_max = math.sqrt(g2) if g2 < MAX_INPUT * MAX_INPUT else float(array_max(abs(gk)))
        if wl is self._wl and ref_l is self._ref_l:  # (both in one buffer)
            vs = sum(self._wr.tolist())
        else:
            vs = sum(wl.tolist()) + (0.0 if ref_l is None else sum(ref_l.tolist()))
        if math.isfinite(g_max + vs):
            if g_max < MAX_INPUT:
                return
            self._lo[:k] = self._hi[:k] = 0.0
            self._A[:k] = 0.0
            check_w_G(w, G, k, L.n)  # (G's magnitude)
            raise InvalidInputError(
                f"the QP's G rows (G and the rotation) have entries of magnitude >= {MAX_INPUT:g}", name="G"
            )
        self._lo[:k] = self._hi[:k] = 0.0
        self._A[:k] = 0.0
        check_w_G(w, G, k, L.n)
        rotation_matrix(rotation, L.planar)
        if F_int is not None:
            as_vector(F_int, L.n, "F_int")
        raise NonFiniteError("w, G and rotation (their product overflows)", None)

    # -- the previous active set --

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
        status: str = EXACT,
    ) -> InternalForceResult | None:
        """The exact KKT point on the active set of OSQP's solution, when it passes the full KKT test.

        Dependent rows dropped, after at most 4 active-set corrections: a robust replacement for a polished point
        that fails the test (degenerate active sets) or for a failed polish.
        """
        key = self._sets.key(ydual, None if polished else y)
        return self._sets.corrected(key, None, None, w, G, R, ref_l, Qinv, t0, learn, status, iterations)

    # -- OSQP --

    def _osqp_tick(self, t: _Tick, t0: float) -> InternalForceResult:
        """This tick solved by OSQP (warm-started), its point certified, or the exact chain.

        An OSQP error (``osqp.OSQPException`` and the like) drops the workspace (the next tick sets it up afresh,
        as a fresh instance would) and the tick goes to the exact chain.
        """
        q = self._zeros if t.ref_l is None else -(t.P @ t.ref_l)
        Ax = self._osqp.A_values(self._A)
        t1 = time.perf_counter()
        self.osqp_calls += 1
        try:
            updated = self._osqp.send(q, q is self._zeros, Ax, t.Px)
            warm = self._sets.take_warm_start()
            if updated and warm is not None:  # from the last (reused active set) solution
                self._osqp.warm_start(*warm)
            sol = self._osqp.run()
        except SolverError:
            raise
        except Exception as e:  # (the backend's own exceptions: a typed result, never an escape)
            self.last_osqp_time = time.perf_counter() - t1
            self._osqp.reset()
            self._sets.reset()
            sol = OSQPSolution(None, None, f"error: {type(e).__name__}: {e}", 0, False, False)
            return self._general_path(t, sol, q, False, t0)
        self.last_osqp_time = time.perf_counter() - t1
        learn = self._reuse and t.Px is None
        if sol.x is not None and sol.y is not None:
            res = self._certified(t, sol, q, learn, t0)
            if res is not None:
                return res
        return self._general_path(t, sol, q, learn, t0)

    def _certified(
        self, t: _Tick, sol: OSQPSolution, q: np.ndarray, learn: bool, t0: float
    ) -> InternalForceResult | None:
        """The exact KKT point on the active set of OSQP's point, when it passes the full KKT test, else None.

        The returned point depends on OSQP only through the active set it identifies (not on its iterate), so the
        same problem gets the same answer whatever the workspace solved before.
        """
        assert sol.x is not None and sol.y is not None
        return self._exact_on(sol.x, sol.y, sol.polished, t.wv, t.Gm, t.R, t.ref_l, t.Qinv, sol.iterations, t0, learn)

    def _general_path(self, t: _Tick, sol: OSQPSolution, q: np.ndarray, learn: bool, t0: float) -> InternalForceResult:
        """OSQP gave no certified point: the exact chain (:meth:`AssembledQP.finish`) decides."""
        L = self._layout
        self._retries += 1
        a = AssembledQP.in_frame(L, t.wv, t.Gm, t.ref, self._A, self._lo, self._hi, t.R, t.Qinv)
        why = f"osqp: status {sol.status!r} without a KKT-certified point; "
        cands = [sol.x] if sol.x is not None and bool(np.all(np.isfinite(sol.x))) else []
        result, lam = a.finish(t.P, q, cands, why, PERSISTENT_SOLVER, sol.status, t0, sol.iterations, sol.certificate)
        self._sets.forget()
        y = a.to_frame(result.F_e)
        if self._osqp.solver is not None:  # the next OSQP solve starts from this tick's answer
            try:
                self._osqp.warm_start(y, np.zeros(L.m) if lam is None else lam)
            except Exception:
                self._osqp.reset()
        if learn and lam is not None:
            self._sets.learn(lam)
        return result
