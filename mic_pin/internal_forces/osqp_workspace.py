"""The persistent path's OSQP workspace: fixed sparsity pattern, data updates, warm start, solve.

Calls go to the OSQP extension object when it is available (it avoids the Python wrapper's per-call overhead),
else to the ``osqp.OSQP`` wrapper.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np
import qpsolvers
import scipy.sparse as sp

from mic_pin.exceptions import SolverError
from mic_pin.internal_forces.layout import QPLayout
from mic_pin.internal_forces.settings import array_max, change_tolerance

__all__ = ["OSQPSolution", "OSQPWorkspace"]


class OSQPSolution(NamedTuple):
    """One OSQP solve.

    Attributes:
        x: Primal point (object frame), None unless OSQP reports solved or solved inaccurate.
        y: Multipliers (polished or ADMM's), None as ``x``.
        status: OSQP's status string.
        iterations: ADMM iterations.
        polished: Solved and polished.
        solved: Reported solved (False: only a KKT-certified exact point may come of it).
        certificate: OSQP's primal-infeasibility certificate when it reports the problem primal infeasible.
    """

    x: np.ndarray | None
    y: np.ndarray | None
    status: str
    iterations: int
    polished: bool
    solved: bool
    certificate: np.ndarray | None = None


class OSQPWorkspace:
    """An ``osqp.OSQP`` workspace for the QP of a layout: P and A patterns fixed, values updated per tick.

    Args:
        layout: The problem's structure (A's pattern is its mask).
        Q_invariant: Whether Q is invariant under the per-block rotations (P then is Q's upper triangle; otherwise
            the dense upper triangle, its values sent every tick).
        lo: The (m,) lower bounds, read at every setup and update (a view the caller updates in place).
        hi: The (m,) upper bounds, the same way.
        settings: OSQP settings.
    """

    def __init__(
        self, layout: QPLayout, Q_invariant: bool, lo: np.ndarray, hi: np.ndarray, settings: Mapping[str, Any]
    ) -> None:
        L = layout
        self.settings = dict(settings)
        self.lo, self.hi = lo, hi
        # CSC order of the structural nonzeros: column-major flat indices into the C-order ravel of (m, n) A
        cols, rows_ = np.nonzero(L.mask.T)
        self.flat = rows_ * L.n + cols
        self.A_pattern = sp.csc_matrix((np.ones(cols.shape[0]), (rows_, cols)), shape=(L.m, L.n))
        self.A_pattern.sort_indices()
        self.P_flat: np.ndarray | None
        if Q_invariant:
            P = sp.csc_matrix(sp.triu(sp.csc_matrix(L.Q)))
            self.P_flat = None
        else:  # P = B^T Q B changes with the rotation: dense upper triangle
            iu, ju = np.triu_indices(L.n)
            order = np.lexsort((iu, ju))  # CSC: by column, then row
            iu, ju = iu[order], ju[order]
            P = sp.csc_matrix((np.ones(iu.shape[0]), (iu, ju)), shape=(L.n, L.n))
            P.sort_indices()
            P.data = L.Q[iu, ju].copy()
            self.P_flat = iu * L.n + ju
        self.P = P
        self.solver: Any = None
        self._ext: Any = None
        self._solved = 1
        self._inaccurate = 2
        self._prim_inf = 3
        self._Ax_sent: np.ndarray | None = None
        self._Ax_tol = 0.0
        self._q_zero = False

    def reset(self) -> None:
        """Drop the workspace (the next :meth:`send` sets OSQP up afresh)."""
        self.solver = None
        self._ext = None
        self._Ax_sent = None

    def A_values(self, A: np.ndarray) -> np.ndarray:
        """The values of A's structural nonzeros, in CSC order."""
        return A.ravel()[self.flat]

    def P_values(self, P: np.ndarray) -> np.ndarray:
        """The values of P's upper triangle, in CSC order (Q not rotation invariant only)."""
        assert self.P_flat is not None
        return P.ravel()[self.P_flat]

    def send(self, q: np.ndarray, q_zero: bool, Ax: np.ndarray, Px: np.ndarray | None) -> bool:
        """Set OSQP up with this data, or update it (``q_zero``: ``q`` is zero); True when it was an update."""
        if self.solver is None:
            self._setup(q, q_zero, Ax, Px)
            return False
        self._update(q, q_zero, Ax, Px)
        return True

    def _setup(self, q: np.ndarray, q_zero: bool, Ax: np.ndarray, Px: np.ndarray | None) -> None:
        import osqp

        solver = osqp.OSQP()
        A = self.A_pattern.copy()
        A.data = Ax.copy()
        P = self.P.copy()
        if Px is not None:
            P.data = Px.copy()
        try:
            solver.setup(P, q, A, self.lo.copy(), self.hi.copy(), verbose=False, **self.settings)
        except (TypeError, ValueError, AttributeError) as e:
            raise SolverError(f"OSQP setup failed: {e}", solver="osqp", available=qpsolvers.available_solvers) from e
        self.solver = solver
        ext = getattr(solver, "_solver", None)
        fast = all(hasattr(ext, a) for a in ("update_data_vec", "update_data_mat", "solve", "solution", "info"))
        self._ext = ext if fast else None
        self._solved = int(osqp.SolverStatus.OSQP_SOLVED)
        self._inaccurate = int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
        self._prim_inf = int(osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE)
        self._q_zero = q_zero
        self._Ax_sent = Ax.copy()
        self._Ax_tol = change_tolerance(Ax)

    def _update(self, q: np.ndarray, q_zero: bool, Ax: np.ndarray, Px: np.ndarray | None) -> None:
        sent = self._Ax_sent
        push_A = sent is None or float(array_max(abs(Ax - sent))) > self._Ax_tol
        q_new = None if (q_zero and self._q_zero) else q
        self._q_zero = q_zero
        if self._ext is not None:
            self._ext.update_data_vec(q=q_new, l=self.lo, u=self.hi)
            if push_A or Px is not None:
                self._ext.update_data_mat(P_x=Px, P_i=None, A_x=Ax if push_A else None, A_i=None)
        else:
            kw: dict[str, Any] = {"q": q, "l": self.lo, "u": self.hi}
            if push_A:
                kw["Ax"] = Ax
            if Px is not None:
                kw["Px"] = Px
            self.solver.update(**kw)
        if push_A:
            self._Ax_sent = Ax.copy()
            self._Ax_tol = change_tolerance(Ax)

    def warm_start(self, x: np.ndarray, y: np.ndarray) -> None:
        """Start the next solve from ``(x, y)``."""
        self.solver.warm_start(x=x, y=y)

    def run(self) -> OSQPSolution:
        """Solve (see :class:`OSQPSolution`)."""
        if self._ext is not None:
            self._ext.solve()
            info, sol = self._ext.info, self._ext.solution
        else:
            res = self.solver.solve(raise_error=False)
            info, sol = res.info, res
        val = int(info.status_val)
        solved = val == self._solved
        ok = solved or val == self._inaccurate
        polished = solved and int(info.status_polish) == 1
        # the extension hands out fresh arrays (copies of its buffers); the wrapper's results may be views
        x = (sol.x if self._ext is not None else np.array(sol.x, dtype=float)) if ok else None
        y = (sol.y if self._ext is not None else np.array(sol.y, dtype=float)) if ok else None
        cert = None
        if val == self._prim_inf:
            cert = np.array(sol.prim_inf_cert, dtype=float)
        return OSQPSolution(x, y, str(info.status), int(info.iter), polished, solved, cert)
