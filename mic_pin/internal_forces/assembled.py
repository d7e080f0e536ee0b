"""One instance of the internal-force QP, its acceptance checks and its fallback.

:class:`AssembledQP` stacks the rows ``lo <= A y <= hi`` for one ``(w, G, rotation, F_int, torque limits)`` and
decides on a candidate solution: projected (Q metric) onto the equality rows when its residual exceeds 1e-11
(relative to ``max(1, |w|)``), then checked against every row (1e-6 relative); accepted, or replaced by the
fallback ``G# w + (1 - G# G) F_int`` with the reason (which constraint families it violates).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mic_pin.internal_forces.certify import QPVerdict, resolve
from mic_pin.internal_forces.layout import QPLayout, g_residual, to_frame, to_world
from mic_pin.internal_forces.min_norm import min_norm
from mic_pin.internal_forces.result import InternalForceResult, new_result
from mic_pin.internal_forces.settings import BIG, EQ_SKIP, EQ_TOL, FEAS_TOL, wrench_scale
from mic_pin.internal_forces.torque_limits import TorqueLimit

__all__ = ["AssembledQP"]


class AssembledQP:
    """One instance of the problem: the stacked constraints ``lo <= A y <= hi`` and the data.

    The unknowns y are the stacked wrenches in the world (plain path), or in the object frame (``frame_R`` = the
    object rotation R, persistent path: each 2- or 3-block of y is R^T times the world block, which makes the
    contact rows and, for grasps fixed on the object, the equality rows constant).

    Args:
        layout: The problem's structure.
        w: Object wrench [N, N m].
        G: Grasp matrix (world-aligned).
        R: Rotation of the contact normals to the world, or None.
        ref: Reference internal force (world) [N, N m].
        tls: One torque limit or None per contact.
    """

    __slots__ = ("A", "G", "Qinv", "ax_hi", "frame_R", "hi", "layout", "lo", "lo_ax", "ref", "scale", "w")

    def __init__(
        self,
        layout: QPLayout,
        w: np.ndarray,
        G: np.ndarray,
        R: np.ndarray | None,
        ref: np.ndarray,
        tls: Sequence[TorqueLimit | None],
    ) -> None:
        self.layout, self.w, self.G, self.ref = layout, w, G, ref
        self.scale = wrench_scale(w)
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
                lo[rs], hi[rs] = tl.bounds()
            elif rs.stop > rs.start:
                lo[rs], hi[rs] = -BIG, BIG
        self.A, self.lo, self.hi = A, lo, hi

    @classmethod
    def in_frame(
        cls,
        layout: QPLayout,
        w: np.ndarray,
        G: np.ndarray,
        ref: np.ndarray,
        A: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        frame_R: np.ndarray | None,
        Qinv: np.ndarray,
    ) -> AssembledQP:
        """An instance from already assembled (object-frame) rows."""
        self = cls.__new__(cls)
        self.layout, self.w, self.G, self.ref, self.A, self.lo, self.hi = layout, w, G, ref, A, lo, hi
        self.frame_R, self.Qinv = frame_R, Qinv
        self.scale = wrench_scale(w)
        return self

    def to_world(self, y: np.ndarray) -> np.ndarray:
        """The unknowns ``y`` as world-aligned wrenches."""
        return to_world(y, self.frame_R)

    def to_frame(self, x: np.ndarray) -> np.ndarray:
        """World-aligned wrenches ``x`` as the unknowns."""
        return to_frame(x, self.frame_R)

    def check(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
        """Project y (Q metric) onto the equality rows when needed.

        Returns:
            The (projected) y, ``A y``, the residual of the G rows and the largest violation of the other rows.
        """
        L = self.layout
        A = self.A
        ax = A @ y
        lo_ax, ax_hi = self.lo - ax, ax - self.hi
        d = np.maximum(lo_ax, ax_hi)  # |A y - b| on equality rows, violation (> 0) elsewhere
        eq = L.eq_rows
        if d[eq].max() > EQ_SKIP * self.scale:  # (False for NaN)
            r = self.lo[eq] - ax[eq]
            y = y + min_norm(A[eq], self.Qinv, r, self.scale)
            ax = A @ y
            lo_ax, ax_hi = self.lo - ax, ax - self.hi
            d = np.maximum(lo_ax, ax_hi)
        self.lo_ax, self.ax_hi = lo_ax, ax_hi
        k = L.rows
        return y, ax, g_residual(d, k), max(0.0, float(d[k:].max()))

    def accept(self, y: np.ndarray | None) -> tuple[np.ndarray | None, np.ndarray, float, float, str]:
        """The checked solution (None when rejected), ``A y``, its residuals, and the rejection reason."""
        if y is None or y.shape != (self.layout.n,):
            return None, self.lo, 0.0, 0.0, "no solution"
        y, ax, eq_res, viol = self.check(y)  # NaN in y -> NaN residuals -> rejected below
        if eq_res <= EQ_TOL * self.scale and viol <= FEAS_TOL * self.scale:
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
        verdict: QPVerdict | None = None,
        certificate: str = "",
        best: np.ndarray | None = None,
    ) -> InternalForceResult:
        """The result for an accepted ``y`` (with ``ax = A y``), or the fallback (``y`` None) with the reason.

        The fallback is ``best`` (the best feasible point known, unknowns' frame) when given, else
        ``G# w + (1 - G# G) F_int``.
        """
        L = self.layout
        found = y is not None
        if y is None and best is not None:
            y = best
            x = self.to_world(y)
            ax = self.A @ y
            eq_res, viol = self._residuals(ax)
            reason = f"{reason}; fallback: the best feasible point known" + self._violations(ax)
        elif y is None:
            x = min_norm(self.G, L.Qinv, self.w - self.G @ self.ref, self.scale) + self.ref
            y = self.to_frame(x)
            ax = self.A @ y
            eq_res, viol = self._residuals(ax)
            reason = f"{reason}; fallback G# w + (1 - G# G) F_int" + self._violations(ax)
        else:
            x = self.to_world(y)
        return new_result(
            x,
            L.cols,
            found=found,
            reason="optimal" if found else reason,
            equality_residual=eq_res,
            constraint_violation=viol,
            friction_margins=L.margins(y, ax),
            solver=solver,
            status=status,
            t0=t0,
            iterations=iterations,
            grasp=(self.G, L.Qinv, self.w, self.scale),
            verdict=verdict,
            certificate=certificate,
        )

    def finish(
        self,
        P: np.ndarray,
        q: np.ndarray,
        candidates: list[np.ndarray],
        why: str,
        solver: str,
        status: str,
        t0: float,
        iterations: int = -1,
        farkas: np.ndarray | None = None,
    ) -> tuple[InternalForceResult, np.ndarray | None]:
        """The verdict of :func:`~mic_pin.internal_forces.certify.resolve` as a result, with the multipliers.

        For a problem whose first solver gave no certified point (``why`` says why): an exact solver, else the
        LP phase 1 (certified infeasible, or the best feasible point known); ``farkas``: the first solver's
        primal-infeasibility certificate (rows of ``A``), verified first.
        """

        def project(y: np.ndarray) -> np.ndarray | None:
            return self.accept(y)[0]

        res = resolve(P, q, self.A, self.lo, self.hi, self.scale, project, candidates, why, farkas)
        if res.verdict is QPVerdict.SOLVED:
            assert res.y is not None
            ya, ax, eq_res, viol, _ = self.accept(res.y)
            assert ya is not None
            return self.result(
                ya, ax, eq_res, viol, "", solver, status, t0, iterations, QPVerdict.SOLVED, res.certificate
            ), res.multipliers
        reason = f"{solver}: {res.verdict.value}: {res.certificate}"
        return self.result(
            None, self.lo, 0.0, 0.0, reason, solver, status, t0, iterations, res.verdict, res.certificate, res.y
        ), None

    def _residuals(self, ax: np.ndarray) -> tuple[float, float]:
        """Equality residual on G and largest violation of the other rows, from ``ax = A x``."""
        k = self.layout.rows
        d = np.maximum(self.lo - ax, ax - self.hi)
        return g_residual(d, k), max(0.0, float(d[k:].max()))

    def _violations(self, ax: np.ndarray) -> str:
        """Which constraint families a point violates (from ``ax = A x``), for the fallback's reason."""
        L = self.layout
        tol = FEAS_TOL * self.scale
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
