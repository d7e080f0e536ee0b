"""The active-set solver of the persistent QP: exact KKT points on a guessed active set, tested and corrected.

Along a control trajectory the set of active constraints rarely changes between ticks. :class:`ActiveSetSolver`
keeps the active set of the last accepted solution and, at the next tick, evaluates the equality-constrained QP on
it (:class:`ActiveSet`):

.. math::

    y = r - Q^{-1} A_a^T \\lambda, \\qquad \\lambda = (A_a Q^{-1} A_a^T)^{-1} (A_a r - b_a)

(``r`` the object-frame reference internal force, ``b_a`` the active bounds, ``A_a`` their rows). The point is
accepted only when it satisfies the KKT conditions of the full QP (:meth:`ActiveSetSolver.accept`); otherwise up
to 4 primal-dual active-set corrections follow (:meth:`ActiveSetSolver.corrected`). The same corrections turn an
OSQP point into the exact KKT point of its active set.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.linalg import lapack

from mic_pin.internal_forces.layout import QPLayout
from mic_pin.internal_forces.result import InternalForceResult, object_frame_result
from mic_pin.internal_forces.settings import EQ_SKIP, array_max, array_min, change_tolerance, wrench_scale

__all__ = ["CORRECTED", "EXACT", "REUSED", "ActiveSet", "ActiveSetSolver"]

REUSED = "solved (previous active set)"  # status of a tick solved by the previous active set
CORRECTED = "solved (active set corrected)"  # ... by active-set corrections of the previous one
EXACT = "solved (exact on OSQP's active set)"  # ... by the exact KKT point on the active set of OSQP's point


_SET_FIELDS = ("X", "_Aa", "_Y", "degenerate", "gather", "rows", "sign", "signed")


def sign_table(is_eq: np.ndarray) -> np.ndarray:
    """The multiplier sign of each index into ``[lo, hi]``: -1 at a lower bound, +1 at an upper one, 0 (equality)."""
    return np.concatenate([np.where(is_eq, 0.0, -1.0), np.where(is_eq, 0.0, 1.0)])


class ActiveSet:
    """The equality-constrained QP on one active set: its rows, and (computed on first use) its solution map.

    For the current constraint matrix the factorised solution is ``[y; lambda] = X b_a + Y r``, with
    ``b_a = [lo, hi][gather]`` the active bounds and ``r`` the reference internal force.

    With ``M = A_a Q^-1 A_a^T`` (Cholesky, LAPACK ``dposv``), ``S1 = M^-1 A_a Q^-1`` and ``S2 = M^-1``:
    ``y = S1^T b_a + (1 - S1^T A_a) r`` and ``lambda = -S2 b_a + S2 A_a r``.

    Degenerate active sets (rows that are, or nearly are, linearly dependent, e.g. two pyramid faces meeting on a
    symmetric load, or a rank-deficient G): the rows are ordered by priority (equalities first, then by decreasing
    multiplier), and the first row whose Cholesky pivot is (nearly) zero (pivot ratio above 1e5, i.e. cond(M) >=
    1e10 at least) is dropped until M is well conditioned. A dropped row is then only checked for feasibility (its
    multiplier being zero), which keeps the KKT test complete; when nothing can be dropped the set is marked
    ``degenerate`` and never used.

    Args:
        key: The set: row indices into ``[lo, hi]`` (an upper bound ``m`` above its row), as ``np.intp`` bytes.
        is_eq: Which of the ``m`` rows are equalities.
        m: Number of rows.
        signs: The multiplier sign of each index into ``[lo, hi]`` (``sign_table(is_eq)``; derived when None).
    """

    __slots__ = (
        "X",
        "_Aa",
        "_Y",
        "_gather0",
        "_is_eq",
        "_m",
        "_signs",
        "degenerate",
        "gather",
        "key",
        "rows",
        "sign",
        "signed",
    )
    X: np.ndarray | None
    _Aa: np.ndarray | None
    _Y: np.ndarray | None
    _gather0: np.ndarray
    _is_eq: np.ndarray
    _m: int
    _signs: np.ndarray
    degenerate: bool
    gather: np.ndarray
    key: bytes
    rows: np.ndarray
    sign: np.ndarray
    signed: bool

    def __init__(self, key: bytes, is_eq: np.ndarray, m: int, signs: np.ndarray | None = None) -> None:
        self.key, self._is_eq, self._m = key, is_eq, m
        self._signs = sign_table(is_eq) if signs is None else signs
        self._gather0 = np.frombuffer(key, dtype=np.intp).copy()
        self._set_rows(self._gather0)
        self.invalidate()

    def state(self) -> tuple[Any, ...]:
        """Every mutable field, for :meth:`set_state` (the arrays are replaced, never written in place)."""
        return tuple(getattr(self, a) for a in _SET_FIELDS)

    def set_state(self, state: tuple[Any, ...]) -> None:
        """Back to a :meth:`state`."""
        for a, v in zip(_SET_FIELDS, state):
            setattr(self, a, v)

    def invalidate(self) -> None:
        """Forget the factorisation (the constraint matrix changed).

        Rows dropped as dependent stay dropped (they remain checked for feasibility, and the active-set corrections
        add them back when they are violated).
        """
        self.X = self._Aa = self._Y = None
        self.degenerate = False

    def _set_rows(self, gather: np.ndarray) -> None:
        m = self._m
        self.gather = gather
        self.rows = gather % m
        self.sign = self._signs[gather]
        self.signed = bool(self.sign.any())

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
        self,
        A: np.ndarray,
        Qinv: np.ndarray | None,
        rhs: Callable[[np.ndarray, np.ndarray], np.ndarray],
        max_drops: int | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """``(A_a, A_a Q^-1, M^-1 rhs(A_a, A_a Q^-1))``, dropping dependent rows.

        None (and ``degenerate``) when no rows are left; None (not ``degenerate``) when more than ``max_drops``
        rows would have to be dropped.
        """
        for drops in range(self._gather0.shape[0]):
            Aa = A[self.rows]
            AQ = Aa if Qinv is None else Aa @ Qinv  # (None: Q = identity)
            c, out, info = lapack.dposv(AQ @ Aa.T, rhs(Aa, AQ))
            j = self._bad_row(c, int(info), out)
            if j == -1:
                return Aa, AQ, out
            if j == -2:
                break
            if max_drops is not None and drops >= max_drops:
                return None
            self._set_rows(np.delete(self.gather, j))
        self.degenerate = True
        return None

    def factor(self, A: np.ndarray, Qinv: np.ndarray | None) -> bool:
        """Factorise for the rows of ``A``; False (and ``degenerate``) when that is not possible."""
        got = self._solve(A, Qinv, lambda _, AQ: np.concatenate((AQ, np.eye(AQ.shape[0])), axis=1))
        if got is None:
            return False
        Aa, _, S = got
        n = Aa.shape[1]
        self._Aa = Aa
        X = np.empty((n + S.shape[0], S.shape[0]))
        X[:n] = S[:, :n].T
        np.negative(S[:, n:], out=X[n:])
        self.X = X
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
        self,
        A: np.ndarray,
        Qinv: np.ndarray | None,
        lohi: np.ndarray,
        ref: np.ndarray | None,
        max_drops: int | None = None,
    ) -> np.ndarray | None:
        """``[y; lambda]`` solved afresh for this matrix; None (and ``degenerate``) when that is not possible.

        No factorisation is kept: for a matrix that changes every tick. None (not ``degenerate``) when more than
        ``max_drops`` dependent rows would have to be dropped.
        """

        def rhs(Aa: np.ndarray, AQ: np.ndarray) -> np.ndarray:
            b = lohi[self.gather]
            return -b if ref is None else Aa @ ref - b

        got = self._solve(A, Qinv, rhs, max_drops)
        if got is None:
            return None
        _, AQ, lam = got
        y = -(lam @ AQ) if ref is None else ref - lam @ AQ
        return np.concatenate([y, lam])


class ActiveSetSolver:
    """Active sets of the persistent QP: the previous tick's set, its corrections, the KKT test, a cache.

    It works on the persistent path's object-frame rows ``lo <= A y <= hi``, shared (not copied) with it: ``A`` and
    ``lohi = [lo, hi]`` are updated in place at every tick.

    A point ``[y; lambda]`` of an active set is accepted (:meth:`accept`) only when it satisfies the KKT conditions
    of the full QP: stationarity (by construction), the G rows to 1e-11 (relative, as after the projection), every
    other row within 1e-9 (relative; dropped rows included), and every active inequality's multiplier of the right
    sign (>= 0 at an upper bound, <= 0 at a lower one, within 1e-9 relative). The QP is strictly convex, so such a
    point IS its unique optimum.

    Args:
        layout: The problem's structure.
        A: The (m, n) object-frame constraint matrix.
        lohi: The (2 m,) bounds ``[lo, hi]``.
        is_eq: Which of the m rows are equalities.

    Attributes:
        current: The active set of the last accepted solution (None: none kept).
        last: ``(y, multipliers, their rows)`` of the last point accepted here.
        warm_pending: OSQP's own iterate is older than :attr:`last` (start its next solve from it).
        reused: Ticks solved by the previous active set.
        corrections: Ticks solved by corrections of the previous active set.
    """

    def __init__(self, layout: QPLayout, A: np.ndarray, lohi: np.ndarray, is_eq: np.ndarray) -> None:
        self.layout = layout
        self.A, self.lohi, self.is_eq = A, lohi, is_eq
        self.lo, self.hi = lohi[: layout.m], lohi[layout.m :]
        self._signs = sign_table(is_eq)
        # the rows of A that change from tick to tick: G's, and the torque rows (the contact rows are constant)
        c_end = layout.rows + layout.m_c
        self._varying = (slice(0, layout.rows),) + ((slice(c_end, layout.m),) if c_end < layout.m else ())
        self._ineq = ~is_eq
        self._eq_rows = np.asarray(layout.eq_rows, dtype=np.intp)
        # ``A y`` of the point the last :meth:`accept` call tested (reused by :meth:`_step` on the same point)
        self._ax = np.zeros(layout.m)
        self._d = self._ax  # (its row violations)
        #: ``blockdiag(R, ..., R)`` for the rotation ``R`` of the tick being solved (the owner writes it before
        #: calling with that ``R``), or None: the accepted point is rotated to the world block by block
        self.rotation_blocks: np.ndarray | None = None
        self.cache: dict[bytes, ActiveSet] = {}
        self._current: ActiveSet | None = None
        # multipliers (and the G rows' bounds, for the threshold) whose set becomes current when next needed
        # (learn(lazy=True))
        self._pending: tuple[np.ndarray, float, np.ndarray | None] | None = None
        self.last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.warm_pending = False
        self.reused = 0
        self.corrections = 0
        #: active-set corrections tried after the previous set failed, before the next solver
        self.correction_steps = 4
        #: when set, the previous set is corrected only when its first correction changes at most this many rows
        #: and its solve drops no dependent row (else the next solver runs at once: the correction would cost more)
        self.mild_changes: int | None = None
        # the matrix the cache was built for
        self._A_ref: np.ndarray | None = None
        self._A_ref_tol = 0.0
        #: a bound on the G rows of ``A`` while :meth:`matrix_changed` is False: those of the matrix kept by
        #: :meth:`rebase` (checked by the owner) plus the change tolerance (inf before the first rebase)
        self.checked_rows_max = math.inf
        #: the owner compared ``A`` with the cache's matrix this tick (:meth:`matrix_changed`, then :meth:`rebase`
        #: when it changed): only then are cached factorisations used by :meth:`corrected`
        self.matrix_checked = False

    @property
    def current(self) -> ActiveSet | None:
        """The active set of the last accepted solution (None: none kept)."""
        if self._pending is not None:
            ydual, thr, rows = self._pending
            self._pending = None
            if rows is not None:  # (multipliers of these rows only: the others' are zero)
                full = np.zeros(self.layout.m)
                full[rows] = ydual
                ydual = full
            self._current = self._get(self._key(ydual, thr))
        return self._current

    @current.setter
    def current(self, s: ActiveSet | None) -> None:
        self._pending = None
        self._current = s

    @property
    def has_set(self) -> bool:
        """Whether a set is kept (:attr:`current` not None), without finding a pending one."""
        return self._current is not None or self._pending is not None

    def reset(self) -> None:
        """Drop the cache, the current set and the last point."""
        self._A_ref = None
        self.checked_rows_max = math.inf
        self.cache.clear()
        self.current = None
        self.last = None
        self.warm_pending = False

    def snapshot(self) -> tuple[Any, ...]:
        """This solver's state (the current set's fields, the cache, the last point, the counters)."""
        cur = self._current
        return (
            cur,
            None if cur is None else cur.state(),
            self._pending,
            dict(self.cache),
            self.last,
            self.warm_pending,
            self.reused,
            self.corrections,
            self._A_ref,
            self._A_ref_tol,
            self.checked_rows_max,
        )

    def restore(self, state: tuple[Any, ...]) -> None:
        """Back to a :meth:`snapshot` (the cached sets other than the current one are never modified in place)."""
        cur, cur_state, pending, cache, self.last, self.warm_pending, self.reused, self.corrections = state[:8]
        A_ref, tol, rmax = state[8:]
        self.current = cur
        self._pending = pending
        if cur is not None:
            cur.set_state(cur_state)
        self.cache = cache
        self._A_ref, self._A_ref_tol, self.checked_rows_max = A_ref, tol, rmax

    def forget(self) -> None:
        """No active set to try at the next tick (the tick went to the general path)."""
        self.current = None
        self.last = None

    def matrix_changed(self) -> bool:
        """Whether ``A`` differs from the matrix the cached factorisations were built for.

        Changed: by more than the change tolerance in some entry. Only the rows that can change are compared (the
        G rows and the torque rows: the contact rows are constant in the object frame); a 2-norm within the
        tolerance settles it at once (it bounds every entry), otherwise the entries are compared.
        """
        ref_a = self._A_ref
        if ref_a is None:
            return True
        tol = self._A_ref_tol
        for rows in self._varying:
            d = self.A[rows].reshape(-1) - ref_a[rows].reshape(-1)
            if not float(d @ d) <= tol * tol and not float(array_max(abs(d))) <= tol:  # (NaN: changed)
                return True
        return False

    def rebase(self) -> None:
        """Every factorisation is stale: keep the new matrix, clear the cache but keep the current set (refactored)."""
        if self._A_ref is None:
            self._A_ref_tol = change_tolerance(self.A)
        self._A_ref = self.A.copy()  # (a new array, never written in place: snapshot() keeps a reference)
        k = self.layout.rows
        self.checked_rows_max = float(array_max(abs(self._A_ref[:k]), axis=None)) + self._A_ref_tol
        self.cache.clear()
        if self.current is not None:
            self.current.invalidate()
            self.cache[self.current.key] = self.current

    def take_warm_start(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(y, y_dual)`` of :attr:`last` when OSQP should start from it (once), else None."""
        pending, self.warm_pending = self.warm_pending, False
        if not pending or self.last is None:
            return None
        y_last, lam, act = self.last
        ydual_last = np.zeros(self.layout.m)
        ydual_last[act] = lam
        return y_last, ydual_last

    def previous(
        self,
        changed: bool,
        Qinv: np.ndarray | None,
        ref_l: np.ndarray | None,
        w: np.ndarray,
        G: np.ndarray,
        R: np.ndarray | None,
        t0: float,
        scale: float | None = None,
    ) -> InternalForceResult | None:
        """This tick solved on the previous active set, or by corrections of it; None: the next solver must run.

        Args:
            changed: ``A`` changed since the last tick (solve afresh instead of using the factorisation).
            Qinv: Q^-1 in the object frame (None: Q = identity).
            ref_l: Object-frame reference internal force, or None.
            w: Object wrench [N, N m].
            G: Grasp matrix (world-aligned).
            R: The object rotation, or None.
            t0: ``time.perf_counter()`` at the start of the call [s].
            scale: :func:`~mic_pin.internal_forces.settings.wrench_scale` of ``w`` (computed when None).
        """
        if scale is None:
            scale = wrench_scale(w)
        s = self.current
        if s is None or s.degenerate:
            return None
        sol = None
        if changed:
            sol = s.direct(self.A, Qinv, self.lohi, ref_l)
        elif s.X is not None or s.factor(self.A, Qinv):
            assert s.X is not None
            sol = s.X @ self.lohi[s.gather]
            if ref_l is not None:
                sol += s.Y @ ref_l
        if sol is None:
            return None
        fast = self.accept(s, sol, w, G, R, t0, REUSED, 0, scale)
        if fast is not None:
            self.reused += 1
            return fast
        # the active set changed: correct it (exact, KKT-tested) before the next solver
        if not self.correction_steps:
            return None
        mild = self.mild_changes
        if mild is not None:  # a quick count first: rows violated, multipliers of the wrong sign (the set's changes)
            L, tol = self.layout, 1e-9 * scale
            changes = int(np.count_nonzero(self._d[L.rows :] > tol))
            if s.signed:
                changes += int(np.count_nonzero(sol[L.n :] * s.sign < -tol))
            if changes > mild:
                return None
        fast = self.corrected(
            None,
            s,
            sol,
            w,
            G,
            R,
            ref_l,
            Qinv,
            t0,
            True,
            CORRECTED,
            steps=self.correction_steps,
            max_changes=mild,
            max_drops=None if mild is None else 0,
            scale=scale,
        )
        if fast is not None:
            self.corrections += 1
        return fast

    def key(self, ydual: np.ndarray, y: np.ndarray | None = None) -> bytes:
        """The active set of multipliers ``ydual``.

        Equality rows, then the active inequality rows in index order (so that the key, and the exact point solved
        on it, depend on the set only, not on the multipliers' values: the same answer whatever OSQP's iterate),
        each as its index into ``[lo, hi]`` (upper bound when the multiplier is positive). Active: a multiplier
        above 1e-9 (relative) for polished multipliers (``y`` None); for ADMM's (``y`` its primal point), OSQP's
        own polishing guess ``A y - lo < -y_dual`` (lower) or ``hi - A y < y_dual`` (upper).
        """
        if y is None:
            return self._key(ydual, self._threshold())
        ax = self.A @ y
        return self._key(ydual, None, (ax - self.lo < -ydual) | (self.hi - ax < ydual))

    def _threshold(self) -> float:
        """The activity threshold of polished multipliers: 1e-9 relative to the object-frame G rows' bounds."""
        return 1e-9 * wrench_scale(self.lo[: self.layout.rows])

    def _key(self, ydual: np.ndarray, thr: float | None, on: np.ndarray | None = None) -> bytes:
        """:meth:`key` from the multipliers above ``thr`` in magnitude (or the rows ``on``)."""
        m = self.layout.m
        if on is None:
            assert thr is not None
            on = abs(ydual) > thr
        on &= self._ineq
        ineq = on.nonzero()[0]  # (index order: the key depends on the set only, not on y_dual)
        ineq += m * (ydual[ineq] > 0)  # (an upper bound: its index into [lo, hi] is m above the row)
        return np.concatenate((self._eq_rows, ineq)).astype(np.intp, copy=False).tobytes()

    def learn(self, ydual: np.ndarray, lazy: bool = False, rows: np.ndarray | None = None) -> None:
        """Keep the active set of an accepted solution from its multipliers ``ydual`` (polished or exact).

        ``lazy``: the set is found when :attr:`current` is next read (the same set: its threshold is taken now),
        not at once; ``ydual`` must not be modified. ``rows`` (with ``lazy`` only): ``ydual`` holds the multipliers
        of these rows of ``A``, the others' being zero.
        """
        if lazy:  # (the threshold of now, from the G rows' bounds: the one key() would use)
            thr = 1e-9 * max(1.0, max(map(abs, self.lo[: self.layout.rows].tolist())))  # (_threshold, in Python)
            self._current, self._pending = None, (ydual, thr, rows)
        else:
            self.current = self._get(self.key(ydual))

    def _get(self, key: bytes) -> ActiveSet:
        entry = self.cache.get(key)
        if entry is None:
            if len(self.cache) >= 32:
                self.cache.clear()
            entry = self.cache[key] = ActiveSet(key, self.is_eq, self.layout.m, self._signs)
        return entry

    def corrected(
        self,
        key: bytes | None,
        s: ActiveSet | None,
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
        max_changes: int | None = None,
        max_drops: int | None = None,
        scale: float | None = None,
    ) -> InternalForceResult | None:
        """Primal-dual active-set steps from the set ``key`` (or the rejected KKT point ``sol`` of the set ``s``).

        Drop the rows whose multiplier has the wrong sign and add the violated rows at the violated bound (ahead of
        the kept ones, so that a kept row is dropped when the set becomes dependent), solve exactly
        (:meth:`ActiveSet.direct`) and test (:meth:`accept`), at most ``steps`` corrections. Only a point that
        passes the full KKT test is returned (``learn``: its set becomes :attr:`current`); None otherwise (cycling,
        infeasible, degenerate, or beyond the budget: a correction changing more than ``max_changes`` rows, a solve
        dropping more than ``max_drops`` dependent rows).

        With ``learn`` (the matrix was checked this tick: :meth:`matrix_changed`, :meth:`rebase`), a set already
        cached with its factorisation is evaluated on it (no new solve).
        """
        if scale is None:
            scale = wrench_scale(w)
        tol = 1e-9 * scale
        for step in range(steps + 1):
            if s is None or sol is None:
                assert key is not None
                cached = self.cache.get(key) if learn and self.matrix_checked else None
                if cached is not None and cached.X is not None and not cached.degenerate:
                    s = cached
                    sol = cached.X @ self.lohi[cached.gather]
                    if ref_l is not None:
                        sol += cached.Y @ ref_l
                else:
                    s = ActiveSet(key, self.is_eq, self.layout.m, self._signs)
                    sol = s.direct(self.A, Qinv, self.lohi, ref_l, max_drops)
                    if sol is None:
                        return None
                res = self.accept(s, sol, w, G, R, t0, status, iterations, scale)
                if res is not None:
                    if learn:
                        self.current = self.cache[s.key] = s
                    return res
            if step == steps:
                break
            new = self._step(s, sol, tol, max_changes)
            if new is None:
                return None
            key, s, sol = new.tobytes(), None, None
        return None

    def _step(self, s: ActiveSet, sol: np.ndarray, tol: float, max_changes: int | None = None) -> np.ndarray | None:
        """The next active set after the rejected point ``sol`` of ``s``; None when it is ``s`` again.

        Also None when it would drop and add more than ``max_changes`` rows.
        """
        m, n = self.layout.m, self.layout.n
        ax = self._ax  # (A y of this point: accept() tested it last)
        keep = s.gather[~(sol[n:] * s.sign < -tol)]  # (equality rows have sign 0: always kept)
        member = np.zeros(m, dtype=bool)
        member[keep % m] = True
        over, under = ax - self.hi, self.lo - ax
        add_hi = np.flatnonzero(~member & (over > tol))
        add_lo = np.flatnonzero(~member & (under > tol) & (over <= tol))
        add = np.concatenate([add_hi + m, add_lo])
        if max_changes is not None and s.gather.shape[0] - keep.shape[0] + add.shape[0] > max_changes:
            return None
        add = add[np.argsort(-np.concatenate([over[add_hi], under[add_lo]]), kind="stable")]
        eq = self.is_eq[keep % m]
        new = np.concatenate([keep[eq], add, keep[~eq]]).astype(np.intp)
        return None if np.array_equal(new, s.gather) else new

    def accept(
        self,
        s: ActiveSet,
        sol: np.ndarray,
        w: np.ndarray,
        G: np.ndarray,
        R: np.ndarray | None,
        t0: float,
        status: str,
        iterations: int = 0,
        scale: float | None = None,
    ) -> InternalForceResult | None:
        """The result for ``sol = [y; lambda]``, the KKT point of ``s``, when it passes the KKT test; None otherwise.

        ``scale``: :func:`~mic_pin.internal_forces.settings.wrench_scale` of ``w`` (computed when None).
        """
        L = self.layout
        k, n = L.rows, L.n
        y = sol[:n]
        ax = self._ax
        np.dot(self.A, y, out=ax)
        d = self._d = np.maximum(self.lo - ax, ax - self.hi)
        if scale is None:
            scale = wrench_scale(w)
        dk = d[:k]
        eq_res = math.sqrt(float(dk @ dk))  # (g_residual: >= the largest G-row residual)
        viol = float(array_max(d[k:]))
        if not (eq_res <= EQ_SKIP * scale and viol <= 1e-9 * scale):  # (also catches NaN)
            return None
        if s.signed and not float(array_min(sol[n:] * s.sign)) >= -1e-9 * scale:
            return None
        self.warm_pending = True  # OSQP's own iterate is older (or wrong): start its next solve from this point
        self.last = (y, sol[n:], s.rows)
        BR = self.rotation_blocks
        x = None if R is None or BR is None else BR @ y
        return object_frame_result(L, y, R, G, w, scale, eq_res, max(0.0, viol), status, t0, iterations, x=x)
