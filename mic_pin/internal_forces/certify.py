"""Verdicts you can trust: KKT certificates, an exact solver and an LP phase 1 for the internal-force QP.

Every path of the QP (stateless and persistent) ends here when its first solver (OSQP by default) does not
return a point that passes the KKT test. :func:`resolve` then

1. solves the problem exactly with the installed active-set / interior-point backends (``daqp``, ``quadprog``,
   ``clarabel``, ``proxqp``, in this order) and accepts the first point that passes :func:`kkt_check`;
2. otherwise (and unless the first solver's primal-infeasibility certificate was verified, :func:`farkas_check`)
   runs an LP phase 1 (scipy's HiGHS, :func:`phase1`): the largest common slack ``t`` of the inequality
   rows subject to the equality rows. ``t < -FEAS_TOL max(1, |w|)`` (or an infeasible LP) certifies the QP
   infeasible; otherwise the problem is feasible and the verdict is ``budget_exhausted`` with the best feasible
   point known (the lowest-cost feasible candidate, else the phase-1 point).

The problem is ``min 1/2 y^T P y + q^T y  s.t.  lo <= A y <= hi`` (rows with ``lo = hi`` are equalities), in
whatever frame the caller assembled it. :func:`kkt_check` certifies a point without trusting the backend's
multipliers: it finds the multipliers of the active rows by non-negative least squares (sign-constrained:
``lambda >= 0`` at an upper bound, ``<= 0`` at a lower one, free on equalities), so degenerate active sets are
handled, and reports the four residuals:

.. math::

    r_{stat} = \\|P y + q + A_a^T \\lambda\\|_\\infty, \\quad r_{prim} = \\max(lo - A y, A y - hi, 0), \\quad
    r_{dual} = \\max(-\\lambda_i s_i), \\quad r_{comp} = \\max |\\lambda_i| (\\text{slack}_i),

with :math:`s_i = +1` at an upper bound, :math:`-1` at a lower one. Tolerances (relative to
``scale = max(1, |w|_inf)``): equality rows ``EQ_TOL``, inequality rows ``FEAS_TOL``, stationarity
``STAT_TOL max(1, |P|) max(scale, |y|)``, rows within ``ACTIVE_TOL scale`` of a bound count as active.
"""

from __future__ import annotations

import enum
import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import qpsolvers
from scipy.optimize import linprog, nnls

from mic_pin.internal_forces.settings import BIG, EQ_TOL, FEAS_TOL

try:  # (a core dependency; without it the exact chain starts at quadprog)
    import daqp as _daqp
except ImportError:  # pragma: no cover
    _daqp = None

__all__ = [
    "ACTIVE_TOL",
    "EXACT_SOLVERS",
    "FARKAS_RADIUS",
    "STAT_TOL",
    "KKTResiduals",
    "Phase1",
    "QPVerdict",
    "Resolution",
    "daqp_solve",
    "farkas_check",
    "kkt_check",
    "phase1",
    "resolve",
]

STAT_TOL = 1e-8  # relative stationarity residual accepted
ACTIVE_TOL = 1e-9  # relative distance to a bound below which a row counts as active
#: Backends tried, in order, by :func:`resolve` (those installed).
EXACT_SOLVERS = ("daqp", "quadprog", "clarabel", "proxqp")
_EXACT_SETTINGS: dict[str, dict[str, Any]] = {
    "clarabel": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10},
    "proxqp": {},
}


class QPVerdict(str, enum.Enum):
    """What the internal-force QP concluded.

    Attributes:
        SOLVED: The returned wrenches are feasible and optimal (KKT residuals within the documented tolerances).
        INFEASIBLE: Certified infeasible (an LP phase 1, HiGHS); the fallback ``G# w + (1 - G# G) F_int`` is
            returned.
        BUDGET_EXHAUSTED: The problem is feasible (phase 1) but no solver returned a certified optimum; the best
            feasible point known is returned (``reason`` says why).
    """

    SOLVED = "solved"
    INFEASIBLE = "infeasible"
    BUDGET_EXHAUSTED = "budget_exhausted"


@dataclass(frozen=True)
class KKTResiduals:
    """The KKT residuals of a point (see the module docstring); absolute values [N, N m].

    Attributes:
        stationarity: ``|P y + q + A_a^T lambda|_inf``.
        equality: Largest residual of the equality rows.
        primal: Largest violation of the inequality rows (>= 0).
        dual: Largest wrong-sign multiplier (>= 0; 0 by construction of the sign-constrained fit).
        complementarity: Largest ``|lambda_i| * slack_i``.
        ok: All within the tolerances.
    """

    stationarity: float
    equality: float
    primal: float
    dual: float
    complementarity: float
    ok: bool


@dataclass(frozen=True)
class Phase1:
    """The LP phase 1: the largest common slack of the inequality rows subject to the equality rows.

    Attributes:
        feasible: ``slack >= -FEAS_TOL scale`` (None when the LP itself failed: no certificate).
        slack: The largest common slack ``t`` [N, N m] (``-inf`` for inconsistent equality rows).
        y: The phase-1 point (None when infeasible or failed).
        status: HiGHS's message.
    """

    feasible: bool | None
    slack: float
    y: np.ndarray | None
    status: str


@dataclass(frozen=True)
class Resolution:
    """The outcome of :func:`resolve`.

    Attributes:
        verdict: The verdict.
        y: The certified optimum (SOLVED), the best feasible point (BUDGET_EXHAUSTED) or None (INFEASIBLE).
        multipliers: ``(m,)`` multipliers of the optimum (OSQP's sign convention), else None.
        certificate: How the verdict was reached (solver, phase-1 slack).
        kkt: The KKT residuals of the returned point, when one was checked.
    """

    verdict: QPVerdict
    y: np.ndarray | None
    multipliers: np.ndarray | None
    certificate: str
    kkt: KKTResiduals | None


def kkt_check(
    P: np.ndarray, q: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray, y: np.ndarray, scale: float
) -> tuple[KKTResiduals, np.ndarray]:
    """The KKT residuals of ``y`` and its multipliers ``(m,)`` (see the module docstring).

    Args:
        P: Cost Hessian (n, n).
        q: Cost gradient at 0 (n,).
        A: Rows (m, n).
        lo: Lower bounds (m,).
        hi: Upper bounds (m,).
        y: The point (n,).
        scale: ``max(1, |w|_inf)`` [N, N m].
    """
    m = A.shape[0]
    if not np.all(np.isfinite(y)):
        inf = float("inf")
        return KKTResiduals(inf, inf, inf, inf, inf, False), np.zeros(m)
    ax = A @ y
    eq = lo == hi
    d = np.maximum(lo - ax, ax - hi)
    eq_res = float(np.max(np.abs(d[eq]), initial=0.0))
    primal = max(0.0, float(np.max(d[~eq], initial=0.0)))
    act = ACTIVE_TOL * scale
    up = ~eq & (hi < BIG) & (hi - ax <= act)
    down = ~eq & (lo > -BIG) & (ax - lo <= act) & ~up
    g = P @ y + q
    idx_eq, idx_up, idx_dn = np.flatnonzero(eq), np.flatnonzero(up), np.flatnonzero(down)
    # lambda = [eq+ - eq-, up, -down] with every coefficient >= 0: min |g + B mu| by NNLS
    B = np.hstack([A[idx_eq].T, -A[idx_eq].T, A[idx_up].T, -A[idx_dn].T])
    lam = np.zeros(m)
    if B.shape[1]:
        try:
            mu, _ = nnls(B, -g, maxiter=50 * B.shape[1])
        except RuntimeError:  # NNLS did not converge: no certificate
            inf = float("inf")
            return KKTResiduals(inf, eq_res, primal, 0.0, inf, False), lam
        ne, nu = idx_eq.shape[0], idx_up.shape[0]
        lam[idx_eq] = mu[:ne] - mu[ne : 2 * ne]
        lam[idx_up] = mu[2 * ne : 2 * ne + nu]
        lam[idx_dn] = -mu[2 * ne + nu :]
        r = g + B @ mu
    else:
        r = g
    stat = float(np.max(np.abs(r), initial=0.0))
    slack = np.where(up, hi - ax, np.where(down, ax - lo, 0.0))
    comp = float(np.max(np.abs(lam) * np.abs(slack), initial=0.0))
    p_norm = max(1.0, float(np.max(np.abs(P))))
    ok = (
        eq_res <= EQ_TOL * scale
        and primal <= FEAS_TOL * scale
        and stat <= STAT_TOL * p_norm * max(scale, float(np.linalg.norm(y)))
    )
    return KKTResiduals(stat, eq_res, primal, 0.0, comp, bool(ok)), lam


#: A verified Farkas certificate proves that no feasible point has ``|y|_1`` below this multiple of ``max(1, |w|)``.
FARKAS_RADIUS = 1e6


def farkas_check(A: np.ndarray, lo: np.ndarray, hi: np.ndarray, delta: np.ndarray | None, scale: float) -> float:
    """Verify a primal-infeasibility certificate (OSQP's ``prim_inf_cert``); returns its radius (0: not verified).

    For ``delta`` (normalised to ``|delta|_inf = 1``, entries below 1e-12 dropped) with ``r = |A^T delta|_inf`` and
    ``sigma = hi^T max(delta, 0) + lo^T min(delta, 0) < 0``, every ``y`` with ``lo <= A y <= hi`` has
    ``-r |y|_1 <= delta^T A y <= sigma``, so no feasible point has ``|y|_1 < -sigma / r``: that radius is returned
    when it is at least :data:`FARKAS_RADIUS` ``scale`` (else 0.0). ``delta`` is also tried projected onto the
    null space of ``A^T`` within its support (signs kept), which removes ADMM's residual.
    """
    if delta is None or delta.shape != lo.shape or not np.all(np.isfinite(delta)):
        return 0.0
    mag = float(np.max(np.abs(delta), initial=0.0))
    if mag == 0.0:
        return 0.0
    d = delta / mag
    d[np.abs(d) < 1e-12] = 0.0
    best = _farkas_radius(A, lo, hi, d)
    # refined: d projected onto the null space of A^T within its support (OSQP's certificate is ADMM-accurate)
    S = np.flatnonzero(d)
    dS = d[S] - A[S] @ np.linalg.lstsq(A[S], d[S], rcond=None)[0]
    dS[np.sign(dS) != np.sign(d[S])] = 0.0
    if np.any(dS):
        ref = np.zeros_like(d)
        ref[S] = dS / float(np.max(np.abs(dS)))
        best = max(best, _farkas_radius(A, lo, hi, ref))
    return best if best >= FARKAS_RADIUS * scale else 0.0


def _farkas_radius(A: np.ndarray, lo: np.ndarray, hi: np.ndarray, d: np.ndarray) -> float:
    """``-sigma / r`` of a candidate certificate ``d`` (0.0 when it certifies nothing)."""
    pos, neg = d > 0.0, d < 0.0
    if np.any(pos & (hi >= BIG)) or np.any(neg & (lo <= -BIG)):
        return 0.0
    sigma = float(hi[pos] @ d[pos] + lo[neg] @ d[neg])
    if not sigma < 0.0:
        return 0.0
    r = float(np.max(np.abs(d @ A), initial=0.0))
    return float("inf") if r == 0.0 else -sigma / r


def phase1(A: np.ndarray, lo: np.ndarray, hi: np.ndarray, scale: float) -> Phase1:
    """The LP phase 1 by scipy's HiGHS: ``max t`` s.t. the equality rows and ``lo + t <= A y <= hi - t``.

    ``t`` is capped at ``scale`` (the LP stays bounded); HiGHS's own feasibility tolerance is 1e-7 (absolute).
    """
    n = A.shape[1]
    eq = lo == hi
    up = ~eq & (hi < BIG)
    dn = ~eq & (lo > -BIG)
    A_ub = np.vstack(
        [np.hstack([A[up], np.ones((int(up.sum()), 1))]), np.hstack([-A[dn], np.ones((int(dn.sum()), 1))])]
    )
    b_ub = np.concatenate([hi[up], -lo[dn]])
    A_eq = np.hstack([A[eq], np.zeros((int(eq.sum()), 1))])
    c = np.zeros(n + 1)
    c[-1] = -1.0
    bounds = [(None, None)] * n + [(None, scale)]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = linprog(
                c,
                A_ub=A_ub if A_ub.shape[0] else None,
                b_ub=b_ub if A_ub.shape[0] else None,
                A_eq=A_eq if A_eq.shape[0] else None,
                b_eq=lo[eq] if A_eq.shape[0] else None,
                bounds=bounds,
                method="highs",
            )
    except (ValueError, RuntimeError, ArithmeticError) as e:
        return Phase1(None, float("nan"), None, f"HiGHS error: {e}")
    if res.status == 2:
        return Phase1(False, float("-inf"), None, str(res.message))
    if res.status != 0 or res.x is None:
        return Phase1(None, float("nan"), None, str(res.message))
    t = float(res.x[-1])
    feasible = t >= -FEAS_TOL * scale
    return Phase1(feasible, t, np.asarray(res.x[:n], dtype=float) if feasible else None, str(res.message))


def daqp_solve(
    P: np.ndarray,
    q: np.ndarray,
    A: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    sense: np.ndarray | None = None,
    finite: bool = True,
) -> tuple[np.ndarray, np.ndarray] | None:
    """DAQP (dual active set, exact) on the two-sided rows directly: ``(y, multipliers)`` or None.

    The multipliers follow OSQP's sign convention (> 0 at an upper bound, < 0 at a lower one). None when daqp is not
    installed, fails or reports no solution (dependent equality rows among them: :func:`resolve` then retries
    through qpsolvers with the equalities reduced).

    Args:
        P: Cost Hessian (n, n).
        q: Cost gradient at 0 (n,).
        A: Rows (m, n).
        lo: Lower bounds (m,).
        hi: Upper bounds (m,).
        sense: DAQP's row types (``np.intc``: 5 for the rows with ``lo == hi``, else 0) when the caller has them,
            its bounds then already within ``[-BIG, BIG]`` (the persistent path: no per-call preparation); None:
            both derived here.
        finite: None also when ``y`` is not finite; False: the caller checks ``y``'s finiteness itself.
    """
    if _daqp is None:
        return None
    if sense is None:
        sense = np.where(lo == hi, 5, 0).astype(np.intc)
        lo, hi = np.maximum(lo, -BIG), np.minimum(hi, BIG)
    try:
        x, _, flag, info = _daqp.solve(P, q, A, hi, lo, sense)
    except Exception:  # (any failure of the extension: no answer)
        return None
    # (finite: the sum of finite entries of this size cannot overflow; NaN and inf make it non-finite)
    if flag <= 0 or x is None or (finite and not math.isfinite(float(x.sum()))):
        return None
    return np.asarray(x, dtype=float), np.asarray(info["lam"], dtype=float)


def _dense_problem(P: np.ndarray, q: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> qpsolvers.Problem:
    """The problem for a qpsolvers backend: equality rows reduced to their range (dependent rows dropped)."""
    eq = lo == hi
    A_eq, b_eq = A[eq], lo[eq]
    if A_eq.shape[0]:
        U, s, _ = np.linalg.svd(A_eq, full_matrices=False)
        r = int(np.sum(s > 1e-10 * max(1.0, float(s[0]))))
        if r < A_eq.shape[0]:
            A_eq, b_eq = U[:, :r].T @ A_eq, U[:, :r].T @ b_eq
    up = ~eq & (hi < BIG)
    dn = ~eq & (lo > -BIG)
    G_in = np.vstack([A[up], -A[dn]])
    h_in = np.concatenate([hi[up], -lo[dn]])
    return qpsolvers.Problem(P, q, G_in, h_in, A_eq if A_eq.shape[0] else None, b_eq if A_eq.shape[0] else None)


def _cost(P: np.ndarray, q: np.ndarray, y: np.ndarray) -> float:
    return float(0.5 * y @ P @ y + q @ y)


def _exact(
    P: np.ndarray,
    q: np.ndarray,
    A: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    scale: float,
    accept: Any,
    feasible: list[np.ndarray],
    tried: list[str],
    why: str,
) -> Resolution | None:
    """DAQP on the rows, then the qpsolvers backends of :data:`EXACT_SOLVERS`: the first KKT-verified point.

    Feasible points that fail the KKT test are appended to ``feasible``, each failure to ``tried``.
    """
    candidates: list[tuple[str, Any]] = [("daqp", lambda: daqp_solve(P, q, A, lo, hi))]
    candidates += [(n, n) for n in EXACT_SOLVERS if n in qpsolvers.available_solvers]
    for name, how in candidates:
        if callable(how):
            got = how()
            x = None if got is None else got[0]
        else:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    sol = qpsolvers.solve_problem(
                        _dense_problem(P, q, A, lo, hi), solver=how, **_EXACT_SETTINGS.get(how, {})
                    )
            except Exception as e:  # (any backend failure is a failed attempt, recorded)
                tried.append(f"{name}: error {type(e).__name__}")
                continue
            x = np.asarray(sol.x, dtype=float) if sol.x is not None and sol.found else None
        if x is None:
            tried.append(f"{name}: not found")
            continue
        ya = accept(x)
        if ya is None:
            tried.append(f"{name}: outside the constraints")
            continue
        kkt, lam = kkt_check(P, q, A, lo, hi, ya, scale)
        if kkt.ok:
            return Resolution(QPVerdict.SOLVED, ya, lam, f"{why}{name} (KKT-verified)", kkt)
        feasible.append(ya)
        tried.append(f"{name}: KKT test failed (stationarity {kkt.stationarity:.3g})")
    return None


def resolve(
    P: np.ndarray,
    q: np.ndarray,
    A: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    scale: float,
    project: object,
    candidates: list[np.ndarray] | None = None,
    why: str = "",
    farkas: np.ndarray | None = None,
) -> Resolution:
    """The exact solvers, then the LP phase 1 (see the module docstring).

    Args:
        P: Cost Hessian (n, n), in the frame of the unknowns.
        q: Cost gradient at 0 (n,).
        A: Rows (m, n).
        lo: Lower bounds (m,).
        hi: Upper bounds (m,).
        scale: ``max(1, |w|_inf)`` [N, N m].
        project: ``y -> y'`` or None: the caller's equality projection and feasibility check (``AssembledQP``'s
            ``accept``: a callable returning the projected point or None).
        candidates: Points already found (e.g. OSQP's), kept as the best feasible point when they are feasible.
        why: Why the first solver failed (prefixed to the certificate).
        farkas: The first solver's primal-infeasibility certificate, if it gave one (verified first: when it holds,
            the verdict is INFEASIBLE at once).
    """
    radius = farkas_check(A, lo, hi, farkas, scale) if farkas is not None else 0.0
    if radius > 0.0:
        return Resolution(
            QPVerdict.INFEASIBLE,
            None,
            None,
            f"{why}infeasible: primal-infeasibility certificate verified (no feasible point with |F|_1 < {radius:.3g})",
            None,
        )
    accept = project if callable(project) else (lambda y: y)
    feasible: list[np.ndarray] = []
    for y0 in candidates or []:
        ya = accept(y0)
        if ya is not None:
            feasible.append(ya)
    tried: list[str] = []
    solved = _exact(P, q, A, lo, hi, scale, accept, feasible, tried, why)
    if solved is not None:
        return solved
    p1 = phase1(A, lo, hi, scale)
    attempts = "; ".join(tried) if tried else "no exact solver installed"
    if p1.feasible is False:
        return Resolution(
            QPVerdict.INFEASIBLE,
            None,
            None,
            f"{why}infeasible: HiGHS phase 1, largest common slack {p1.slack:.6g} < -{FEAS_TOL:g} max(1, |w|)",
            None,
        )
    if p1.y is not None:
        ya = accept(p1.y)
        if ya is not None:
            feasible.append(ya)
    best = min(feasible, key=lambda y: _cost(P, q, y)) if feasible else None
    best_kkt = kkt_check(P, q, A, lo, hi, best, scale)[0] if best is not None else None
    if p1.feasible is None:
        cert = f"{why}{attempts}; no phase-1 certificate ({p1.status})"
    else:
        cert = f"{why}{attempts}; feasible (HiGHS phase 1 slack {p1.slack:.6g})"
    return Resolution(QPVerdict.BUDGET_EXHAUSTED, best, None, cert, best_kkt)
