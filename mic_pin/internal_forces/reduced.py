"""The internal-force QP with its equality rows eliminated: a null-space basis cached per grasp layout.

The equality rows ``A_E y = b_E`` (the grasp rows ``G`` in the object frame and the contacts' own equalities, such
as a soft finger's zero tangential torques) are eliminated with an orthonormal basis ``N`` of their null space and
the minimum-norm particular solution ``y_p = A_E^+ b_E``: every ``y = y_p + N z`` satisfies them, and the QP
becomes one in ``z`` with the inequality rows only::

    min_z  1/2 z^T (N^T P N) z + (N^T P (y_p - r))^T z
    s.t.   l_I - A_I y_p <= (A_I N) z <= u_I - A_I y_p

(``P`` the cost Hessian, ``r`` the reference, for a cost ``1/2 (y - r)^T P (y - r)``). The inequality rows'
multipliers are those of the full QP; the equality rows' multipliers, the least-squares ones, are not needed: the
full stationarity residual with them is ``N`` times the reduced one, so both have the same 2-norm.

``A_E`` changes only with the grasp map: in the object frame it is constant for grasps fixed on the object, so the
basis (an SVD), the pseudo-inverse and every product with the constant rows are computed once and reused while the
grasp rows stay within the change tolerance of those they were computed for
(:func:`~mic_pin.internal_forces.settings.change_tolerance`); they are computed when the same grasp rows are seen on
two consecutive calls, so grasp points that move at every tick never pay for a basis used once (the full problem is
solved then). Each tick then costs a few small matrix-vector products around a solve in ``n - rank(A_E)``
unknowns. The reduction applies only when ``A_E`` has full row rank and the inequality rows' bounds are constant
(no torque rows); otherwise :meth:`EqualityReduction.prepare` says so and the caller solves the full problem.

The data depend on the grasp rows only, never on the problems solved before (beyond rounding: the basis may be
that of rows within the change tolerance of this tick's); every reduced point is KKT-tested against the full rows,
so the answer is the problem's optimum to the test's tolerances whatever came before.
"""

from __future__ import annotations

import math

import numpy as np

from mic_pin.internal_forces.layout import QPLayout
from mic_pin.internal_forces.settings import array_max, change_tolerance

__all__ = ["RANK_TOL", "EqualityReduction"]

#: Singular values of ``A_E`` below ``RANK_TOL`` times the largest count as zero (rank deficient: no reduction)
RANK_TOL = 1e-10


class EqualityReduction:
    """The reduced QP's data for the current grasp rows, rebuilt when they change.

    Per tick, :meth:`data` gives ``y_p``, the reduced rows' bounds and the reduced gradient at once: all three are
    affine in the G rows' right-hand side ``b_G`` and the reference, so they are one product with a stacked matrix
    kept with the basis.

    Args:
        layout: The problem's structure (no torque rows: the inequality rows' bounds must be constant).
        A: The full constraint matrix ``[G; C]`` in the object frame, written by the owner every tick (the G rows
            change, the contact rows are constant); read, never written.
        lo: Lower bounds of the rows of ``A`` (the G rows' entries change every tick, the others are constant).
        hi: Upper bounds of the rows of ``A``.
        P: The cost Hessian (n, n) in the object frame, constant.

    Attributes:
        N: Orthonormal null-space basis of the equality rows (n, n_z), or None before the first
            :meth:`prepare` or when they are rank deficient.
        H: The reduced Hessian ``N^T P N`` (n_z, n_z).
        AN: The inequality rows in the reduced unknowns, ``A_I N`` (m_I, n_z).
        ineq: Indices of the inequality rows in ``A``.
        sense: DAQP's row types of the reduced rows (all inequalities).
        upper: The reduced rows' upper bounds ``u_I - A_I y_p`` of the last :meth:`data` call.
        lower: The reduced rows' lower bounds ``l_I - A_I y_p`` of the last :meth:`data` call.
        builds: How many times the reduction was computed (a grasp-row change, or the first call).
    """

    def __init__(self, layout: QPLayout, A: np.ndarray, lo: np.ndarray, hi: np.ndarray, P: np.ndarray) -> None:
        self.layout = layout
        self.A, self.lo, self.hi, self.P = A, lo, hi, P
        k, n = layout.rows, layout.n
        eq = np.zeros(layout.m, dtype=bool)
        eq[layout.eq_rows] = True
        self.eq = np.asarray(layout.eq_rows, dtype=np.intp)
        self.ineq = np.flatnonzero(~eq)
        # the contact equalities: their rows and right-hand sides are constant (they follow the G rows in eq)
        self._c_eq = self.eq[self.eq >= k]
        self.N: np.ndarray | None = None
        self.H = np.zeros((0, 0))
        self.AN = np.zeros((0, 0))
        self._ref: np.ndarray | None = None  # the G rows the data were computed for
        self._tol = 0.0
        self._built = False
        self.builds = 0
        m_i = self.ineq.shape[0]
        self.sense = np.zeros(m_i, dtype=np.intc)
        #: the inequality rows' multipliers of ``y_u`` (zeros; never written)
        self.zero_multipliers = np.zeros(m_i)
        self.n_z = n_z = max(n - self.eq.shape[0], 0)
        # [y_p (n); f (n_z); upper (m_I); lower (m_I); y_u (n); u_I - A_I y_u (m_I); A_I y_u - l_I (m_I)]
        # = K [b_G; ref] + c (K_w: the b_G columns); y_u: the optimum of the equality rows alone
        rows = 2 * n + n_z + 4 * m_i
        self._out = np.zeros(rows)
        self._y_f = self._out[: n + n_z]
        self.y_p = self._out[:n]
        self.f = self._out[n : n + n_z]
        self.upper = self._out[n + n_z : n + n_z + m_i]
        self.lower = self._out[n + n_z + m_i : n + n_z + 2 * m_i]
        self.y_u = self._out[n + n_z + 2 * m_i : 2 * n + n_z + 2 * m_i]
        self.slack_u = self._out[2 * n + n_z + 2 * m_i :]
        self._K = np.zeros((rows, k + n))
        self._K_w = np.zeros((rows, k))
        self._c = np.zeros(rows)
        self.NtP = np.zeros((n_z, n))
        # [y; r] = M [z; lambda_I] + [y_p; f]: the point and the reduced stationarity residual in one product
        self._M = np.zeros((n + n_z, n_z + m_i))
        self._G_flat = A[:k].reshape(-1)  # (a view: A is C-ordered)

    def state(self) -> tuple[object, ...]:
        """The data and the grasp rows they hold for, for :meth:`set_state`.

        Every array in it is new at each build, never written in place.
        """
        data = (self.N, self.NtP, self.H, self.AN, self._K, self._K_w, self._c, self._M)
        return (self._ref, self._tol, self._built, *data)

    def set_state(self, state: tuple[object, ...]) -> None:
        """Back to a :meth:`state` (``builds`` keeps counting)."""
        (self._ref, self._tol, self._built, self.N, self.NtP, self.H, self.AN, self._K, self._K_w, self._c, self._M) = (
            state  # type: ignore[assignment]
        )

    def reset(self) -> None:
        """As constructed: no grasp rows seen, no data."""
        self._ref, self._built, self.N = None, False, None

    def prepare(self) -> bool:
        """Whether the reduction holds for the current ``A``; False: the caller solves the full problem.

        The data are computed for G rows seen on two consecutive calls (within the change tolerance): rows that
        change at every call (moving grasp points) never pay for a basis they would use once. False also when the
        equality rows are rank deficient or not finite.
        """
        ref = self._ref
        if ref is not None:
            d = self._G_flat - ref
            tol = self._tol
            if float(d @ d) <= tol * tol or float(array_max(abs(d))) <= tol:  # (NaN: changed)
                if not self._built:
                    self._build()
                return self.N is not None
        # new G rows (or the first call): remembered; the data when they are seen again
        gk = self._G_flat
        self._built = False
        self.N = None
        g2 = float(gk @ gk)
        if math.isfinite(g2):
            self._ref = gk.copy()
            self._tol = change_tolerance(gk)
        else:
            self._ref = None
        return False

    def _build(self) -> None:
        """The basis, the pseudo-inverse and the stacked matrix of :meth:`data` for the current G rows."""
        L = self.layout
        k, n = L.rows, L.n
        A = self.A
        self._built = True
        self.builds += 1
        self._ref = self._G_flat.copy()  # (the rows the data are computed for)
        A_E = A[self.eq]
        n_e = A_E.shape[0]
        if n_e >= n:
            return
        _, s, Vt = np.linalg.svd(A_E)
        if not s[-1] > RANK_TOL * max(1.0, float(s[0])):
            return  # (rank deficient: N stays None)
        N = np.ascontiguousarray(Vt[n_e:].T)
        pinv = np.linalg.pinv(A_E)  # (n, n_E): y_p = pinv b_E
        A_I = A[self.ineq]
        NtP = N.T @ self.P
        self.N = N
        self.H = np.ascontiguousarray(NtP @ N)
        self.AN = np.ascontiguousarray(A_I @ N)
        # y_p = P_G b_G + y_c (b_G: the G rows' right-hand side; y_c from the constant contact equalities)
        P_G = pinv[:, :k]
        y_c = pinv[:, k:] @ self.lo[self._c_eq]
        # (new arrays, never written in place: state() keeps references)
        hi_I, lo_I = self.hi[self.ineq], self.lo[self.ineq]
        K_yp = np.hstack([P_G, np.zeros((n, n))])  # (the columns: b_G, then ref)
        K_f = np.hstack([NtP @ P_G, -NtP])
        c_f = NtP @ y_c
        Hinv = np.linalg.inv(self.H)
        K_yu = K_yp - N @ (Hinv @ K_f)  # (y_u = y_p + N z_u, z_u = -H^-1 f)
        c_yu = y_c - N @ (Hinv @ c_f)
        a_c, a_u = A_I @ y_c, A_I @ c_yu
        self._K = np.vstack([K_yp, K_f, -A_I @ K_yp, -A_I @ K_yp, K_yu, -A_I @ K_yu, A_I @ K_yu])
        self._K_w = np.ascontiguousarray(self._K[:, :k])
        self._c = np.concatenate([y_c, c_f, hi_I - a_c, lo_I - a_c, c_yu, hi_I - a_u, a_u - lo_I])
        self.NtP = NtP
        self._M = np.zeros_like(self._M)
        self._M[:n, : self.n_z] = N
        self._M[n:, : self.n_z] = self.H
        self._M[n:, self.n_z :] = self.AN.T

    def data(self, b_G: np.ndarray, ref: np.ndarray | None) -> None:
        """Write ``y_p`` for the G rows' right-hand side ``b_G``, :attr:`f`, :attr:`upper`, :attr:`lower`, ``y_u``.

        ``y_p`` is the minimum-norm solution of the equality rows, :attr:`f` the reduced cost's gradient at
        ``z = 0``, ``N^T P (y_p - ref)`` (``ref`` None: a zero reference); ``y_u = y_p - N H^-1 f`` the optimum
        subject to the equality rows alone, and :attr:`slack_u` its inequality rows' slacks ``[u_I - A_I y_u;
        A_I y_u - l_I]`` (all >= 0: ``y_u`` satisfies them, so it is the QP's optimum). Valid after :meth:`prepare`
        returned True; the arrays are overwritten by the next call.
        """
        if ref is None:
            np.dot(self._K_w, b_G, out=self._out)
        else:
            np.dot(self._K, np.concatenate((b_G, ref)), out=self._out)
        self._out += self._c

    def data_stacked(self, v: np.ndarray) -> None:
        """:meth:`data` from ``v = [b_G; ref]`` (n + rows entries), already stacked by the caller."""
        np.dot(self._K, v, out=self._out)
        self._out += self._c

    def point(self, z: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """``[y; r]`` for the reduced solution ``z`` and the inequality rows' multipliers ``lam`` (a new array).

        ``y = y_p + N z`` (n entries) is the full point, ``r = H z + f + (A_I N)^T lam`` (n_z entries) the reduced
        stationarity residual (of the last :meth:`data` call's problem).
        """
        yr = self._M @ np.concatenate((z, lam))
        yr += self._y_f
        return yr
