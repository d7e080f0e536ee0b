"""Linear analysis of Example 1: closed loops, transfer functions, stability and root loci.

Transfer functions vs (B.9)-(B.14), rigid limit (31), Routh-Hurwitz (32), sums of roots (33)-(34) and root loci over
the object stiffness k2 (Fig. 4).

Every closed loop is built from the law's own code (:meth:`~mic_pin.linear.laws.ChainLaw.affine_gains`) and the
plant's state space (28), so the analysis and the simulation cannot drift apart. In the contact phase the obstacle
is the linear spring ``f_c = k_w (x_w - x3)`` (B.19 with x3 > x_w), fed both to the plant and, exactly, to the law.

Polynomials are numpy coefficient arrays, highest power first. Transfer functions are scaled like the paper's:
the denominator's leading coefficient is ``m_des m1 m2 m3``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mic_pin.exceptions import InvalidInputError
from mic_pin.linear.laws import ChainLaw, ImpedanceGains, make_law
from mic_pin.linear.model import ChainParams, chain_state_space

__all__ = [
    "ClosedLoop",
    "CoefficientComparison",
    "RootLocus",
    "TransferFunction",
    "closed_loop",
    "compare_polynomials",
    "derived_tf",
    "printed_tf",
    "rigid_limit_tf",
    "rigid_limit_tf_printed",
    "root_locus",
    "routh_first_column",
    "routh_hurwitz_stable",
    "steady_contact_force",
    "sum_of_roots_formula",
    "transfer_function",
    "unstable_k2_intervals",
]


@dataclass(frozen=True)
class ClosedLoop:
    """Closed loop ``xdot = A x + B (r, r', r'') + w``, output ``x3 = c x``.

    Attributes:
        A: (6, 6) closed-loop state matrix.
        B: (6, 3) reference input matrix (columns: r [m], r' [m/s], r'' [m/s^2]).
        c: (6,) output row selecting x3.
        w: (6,) constant term (free lengths, obstacle position).
        contact: Whether the obstacle spring is engaged.
    """

    A: np.ndarray
    B: np.ndarray
    c: np.ndarray
    w: np.ndarray
    contact: bool

    @property
    def poles(self) -> np.ndarray:
        """Closed-loop poles [1/s], sorted by real part (descending)."""
        ev = np.linalg.eigvals(self.A)
        return ev[np.argsort(-ev.real, kind="stable")]

    def equilibrium(self, r: float) -> np.ndarray:
        """Equilibrium state for a constant reference r [m] (r' = r'' = 0): solves ``A x + B (r,0,0) + w = 0``."""
        return np.asarray(np.linalg.solve(self.A, -(self.B[:, 0] * r + self.w)))


@dataclass(frozen=True)
class TransferFunction:
    """``G(s) = x3(s) / x3,des(s) = num(s) / den(s)`` (coefficients highest power first, paper scaling)."""

    num: np.ndarray
    den: np.ndarray

    def __call__(self, s: complex | np.ndarray) -> np.ndarray:
        """G evaluated at (complex) s."""
        return np.asarray(np.polyval(self.num, s) / np.polyval(self.den, s))


@dataclass(frozen=True)
class CoefficientComparison:
    """One coefficient of a polynomial: ours (from the state space) against the paper's printed formula.

    Attributes:
        power: Power of s.
        ours: Our coefficient.
        printed: The printed formula's value.
        rel_error: ``|ours - printed| / max(|ours|, |printed|)`` (0 when both vanish).
    """

    power: int
    ours: float
    printed: float
    rel_error: float


@dataclass(frozen=True)
class RootLocus:
    """Closed-loop poles over a sweep of the object stiffness.

    Attributes:
        k2: (n,) stiffness values [N/m].
        poles: (n, 6) poles [1/s].
        max_real: (n,) largest real part [1/s] (> 0: unstable).
    """

    k2: np.ndarray
    poles: np.ndarray
    max_real: np.ndarray


def closed_loop(law: ChainLaw, plant: ChainParams, contact: bool = False) -> ClosedLoop:
    """The closed loop of ``law`` on the true ``plant`` (no actuator filter, no saturation), free or in contact."""
    ss = chain_state_space(plant, contact)
    gx, gr, gc, g0 = law.affine_gains()
    A = ss.A + np.outer(ss.b, gx)
    w = ss.w + ss.b * g0
    if contact:  # the law sees f_c = kw (xw - x3) exactly
        fc_row = np.zeros(6)
        fc_row[2] = -plant.kw
        A = A + gc * np.outer(ss.b, fc_row)
        w = w + ss.b * gc * plant.kw * plant.xw
    B = np.outer(ss.b, gr)
    c = np.zeros(6)
    c[2] = 1.0
    return ClosedLoop(A=A, B=B, c=c, w=w, contact=contact)


def _trim(p: np.ndarray, rtol: float = 1e-12) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    scale = float(np.max(np.abs(p))) if p.size else 0.0
    nz = np.nonzero(np.abs(p) > rtol * scale)[0]
    return p[nz[0] :] if nz.size else np.zeros(1)


def transfer_function(cl: ClosedLoop, scale: float = 1.0) -> TransferFunction:
    """``x3 / x3,des`` of a closed loop, with the three reference channels combined as ``r (1, s, s^2)``.

    Args:
        cl: The closed loop.
        scale: Leading coefficient given to the denominator (the paper uses ``m_des m1 m2 m3``).
    """
    from scipy.signal import ss2tf

    C = cl.c.reshape(1, 6)
    num = np.zeros(1)
    den = np.poly(cl.A)
    for k in range(3):
        nk, dk = ss2tf(cl.A, cl.B, C, np.zeros((1, 3)), input=k)
        nk = np.asarray(nk[0]) * den[0] / dk[0]
        num = np.polyadd(num, np.polymul(nk, np.r_[1.0, np.zeros(k)]))
    scale_den = scale / den[0]
    # ss2tf's numerator is computed as poly(A - B C) - poly(A): clean the round-off in the vanishing high powers
    return TransferFunction(num=_trim(num * scale_den, rtol=1e-10), den=den * scale_den)


def printed_tf(
    law: str, plant: ChainParams, model: ChainParams, gains: ImpedanceGains, contact: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's printed (B.10)-(B.11) (``law="mic"``) or (B.13)-(B.14) (``"oic"``), transcribed as printed.

    Args:
        law: ``"mic"`` or ``"oic"``.
        plant: True parameters (m_i, k_i, b_i, k_w).
        model: The controller's model; only its masses (m̂_i) enter.
        gains: m_des, k_d, k_p.
        contact: Include k_w (in contact) or set it to 0 (free motion).

    Returns:
        (Num, D, N) with ``Den = D + k2 N`` (B.8); coefficient arrays, highest power first.
    """
    m1, m2, m3 = plant.m1, plant.m2, plant.m3
    h1, h2, h3 = model.m1, model.m2, model.m3
    k1, k2, b1, b2 = plant.k1, plant.k2, plant.b1, plant.b2
    kw = plant.kw if contact else 0.0
    md, kd, kp = gains.m_des, gains.kd, gains.kp
    M = m1 + m2 + m3
    H = h1 + h2 + h3
    num = np.polymul(np.polymul([md, kd, kp], [H]), np.polymul([b1, k1], [b2, k2]))  # (B.10a) = (B.13a)
    if law == "mic":
        D = np.array(
            [
                md * m1 * m2 * m3,
                h1 * m2 * m3 * kd + md * (m1 + m2) * m3 * b1 + md * (m2 + m3) * m1 * b2,
                md * (m1 + m2) * m3 * k1
                + md * M * b1 * b2
                + h2 * m3 * b1 * kd
                + h1 * (m2 * b2 + m3 * (b1 + b2)) * kd
                + h1 * m2 * m3 * kp
                + md * m1 * m2 * kw,
                h1 * (m2 + m3) * b2 * kp
                + m3 * (h1 + h2) * (b1 * kp + k1 * kd)
                + H * b1 * b2 * kd
                + md * M * k1 * b2
                + md * m1 * (b1 + b2) * kw
                + (md * b1 + h1 * kp) * m2 * kw,
                H * b2 * (b1 * kp + k1 * kd)
                + m3 * (h1 + h2) * k1 * kp
                + (h1 + h2) * b1 * kd * kw
                + md * (m1 + m2) * k1 * kw
                + M * b1 * b2 * kw
                + h1 * (b2 * kd + m2 * kp) * kw,
                H * b2 * k1 * kp
                + (h1 + h2) * k1 * kd * kw
                + h1 * (b1 + b2) * kp * kw
                + M * k1 * b2 * kw
                + h2 * kp * b1 * kw,
                (h1 + h2) * k1 * kp * kw,
            ]
        )  # (B.11a)
        N = np.array(
            [
                md * (m2 + m3) * m1,
                h1 * (m2 + m3) * kd + md * M * b1,
                H * b1 * kd + md * M * k1 + md * m1 * kw,
                H * b1 * kp + H * k1 * kd + (m1 + m2) * b1 * kw + h1 * kw * kd,
                H * k1 * kp + h1 * kw * kp + M * kw * k1,
            ]
        )  # (B.11b)
    elif law == "oic":
        N = np.array(
            [
                md * (m2 + m3) * m1,
                md * M * b1,
                H * b1 * kd + md * M * k1 + md * m1 * kw,
                H * b1 * kp + H * k1 * kd + M * b1 * kw,
                H * k1 * kp + M * kw * k1,
            ]
        )  # (B.14a)
        D = np.array(
            [
                md * m1 * m2 * m3,
                md * (m1 + m2) * m3 * b1 + md * (m2 + m3) * m1 * b2,
                md * (m1 + m2) * m3 * k1 + md * M * b1 * b2 + md * m1 * m2 * kw,
                H * b1 * b2 * kd + md * M * k1 * b2 + md * m1 * (b1 + b2) * kw + md * b1 * m2 * kw,
                H * b2 * (b1 * kp + k1 * kd) + M * b1 * b2 * kw + md * (m1 + m2) * k1 * kw,
                H * b2 * k1 * kp + M * k1 * b2 * kw,
                0.0,
            ]
        )  # (B.14b)
    else:
        raise InvalidInputError(f"law must be 'mic' or 'oic', got {law!r}", name="law", value=law)
    return num, D, N


def derived_tf(
    law: str, plant: ChainParams, model: ChainParams, gains: ImpedanceGains, contact: bool
) -> TransferFunction:
    """Our closed form of G_MIC / G_OIC (derived by hand from (27), (B.2), (B.7); checked against the state space).

    With ``Z(s) = M s^2 + B s + K`` the chain's dynamic stiffness (``k_w`` added on m3 in contact), ``Δ_c = det Z``,
    ``Y = adj Z``, ``E = m_des s^2 + k_d s + k_p``, ``M̂ = m̂1 + m̂2 + m̂3`` and ``Y31 = (b1 s + k1)(b2 s + k2)``:

    .. math::

        G = \\frac{\\hat M E\\, Y_{31}}{Den}, \\quad
        Den_{MIC} = m_{des}Δ_c + (k_d s + k_p)(\\hat m_1 Y_{11} + \\hat m_2 Y_{21} + \\hat m_3 Y_{31})
                    + (\\hat M - m_{des}) k_w Y_{31},

        Den_{OIC} = m_{des}Δ_c + (\\hat M (k_d s + k_p + k_w) - m_{des} k_w) Y_{31}.
    """
    kw = plant.kw if contact else 0.0
    m1, m2, m3, k1, k2, b1, b2 = plant.m1, plant.m2, plant.m3, plant.k1, plant.k2, plant.b1, plant.b2
    md, kd, kp = gains.m_des, gains.kd, gains.kp
    H = model.m1 + model.m2 + model.m3
    z11 = np.array([m1, b1, k1])
    z22 = np.array([m2, b1 + b2, k1 + k2])
    z33 = np.array([m3, b2, k2 + kw])
    c1 = np.array([b1, k1])
    c2 = np.array([b2, k2])
    pm = np.polymul
    delta = np.polysub(pm(z11, np.polysub(pm(z22, z33), pm(c2, c2))), pm(pm(c1, c1), z33))
    y11 = np.polysub(pm(z22, z33), pm(c2, c2))
    y21 = pm(c1, z33)
    y31 = pm(c1, c2)
    E = np.array([md, kd, kp])
    if law == "mic":
        s_m = np.polyadd(np.polyadd(model.m1 * y11, model.m2 * y21), model.m3 * y31)
        den = np.polyadd(np.polyadd(md * delta, pm([kd, kp], s_m)), (H - md) * kw * y31)
    elif law == "oic":
        den = np.polyadd(md * delta, pm([H * kd, H * (kp + kw) - md * kw], y31))
    else:
        raise InvalidInputError(f"law must be 'mic' or 'oic', got {law!r}", name="law", value=law)
    return TransferFunction(num=H * pm(E, y31), den=den)


def compare_polynomials(ours: np.ndarray, printed: np.ndarray) -> list[CoefficientComparison]:
    """Coefficient-by-coefficient comparison (both highest power first; the shorter is zero-padded)."""
    n = max(len(ours), len(printed))
    a = np.r_[np.zeros(n - len(ours)), ours]
    b = np.r_[np.zeros(n - len(printed)), printed]
    out = []
    for i in range(n):
        scale = max(abs(a[i]), abs(b[i]))
        rel = abs(a[i] - b[i]) / scale if scale > 0 else 0.0
        out.append(CoefficientComparison(power=n - 1 - i, ours=float(a[i]), printed=float(b[i]), rel_error=rel))
    return out


def rigid_limit_tf(plant: ChainParams, model: ChainParams, gains: ImpedanceGains, contact: bool) -> TransferFunction:
    """Our rigid limit (k1, k2 -> inf) of both laws.

    With M = sum m_i and M̂ = sum m̂_i,

    .. math::

        G(s) = \\frac{\\hat M (m_{des}s^2 + k_d s + k_p)}{m_{des} M s^2 + \\hat M (k_d s + k_p + k_w)}

    (rigid body ``M x'' = F1 + f_c`` with either law, which both reduce to ``F1 = M̂ x_cmd'' - f_c``).
    """
    kw = plant.kw if contact else 0.0
    Mt, H = plant.total_mass, model.m1 + model.m2 + model.m3
    md, kd, kp = gains.m_des, gains.kd, gains.kp
    return TransferFunction(num=H * np.array([md, kd, kp]), den=np.array([md * Mt, H * kd, H * (kp + kw)]))


def rigid_limit_tf_printed(
    plant: ChainParams, model: ChainParams, gains: ImpedanceGains, contact: bool
) -> TransferFunction:
    """The paper's (31): ``(m_des s^2 + k_d s + k_p) M̂ / ((m_des s^2 + k_w) M + (k_d s + k_p) M̂)``."""
    kw = plant.kw if contact else 0.0
    Mt, H = plant.total_mass, model.m1 + model.m2 + model.m3
    md, kd, kp = gains.m_des, gains.kd, gains.kp
    return TransferFunction(num=H * np.array([md, kd, kp]), den=np.array([md * Mt, H * kd, H * kp + kw * Mt]))


def routh_first_column(coeffs: Sequence[float] | np.ndarray) -> np.ndarray:
    """First column of the Routh array of a polynomial (highest power first).

    A zero pivot is kept as 0 (the row is not completed): such a polynomial has roots on or right of the imaginary
    axis, or needs the epsilon method; :func:`routh_hurwitz_stable` reports it as not stable.
    """
    p = np.asarray(coeffs, dtype=float)
    p = _trim(p, rtol=0.0)
    n = len(p)
    rows = [p[0::2].copy(), p[1::2].copy()]
    width = len(rows[0])
    rows = [np.r_[r, np.zeros(width - len(r))] for r in rows]
    first = [rows[0][0], rows[1][0]] if n > 1 else [rows[0][0]]
    for _ in range(n - 2):
        a, b = rows[-2], rows[-1]
        if b[0] == 0.0:
            first.append(0.0)
            break
        new = np.zeros(width)
        for j in range(width - 1):
            new[j] = (b[0] * a[j + 1] - a[0] * b[j + 1]) / b[0]
        rows.append(new)
        first.append(new[0])
    return np.asarray(first[:n])


def routh_hurwitz_stable(coeffs: Sequence[float] | np.ndarray) -> bool:
    """True when every root of the polynomial has a negative real part (Routh-Hurwitz: first column one sign)."""
    col = routh_first_column(coeffs)
    return bool(np.all(col > 0.0) or np.all(col < 0.0))


def sum_of_roots_formula(law: str, plant: ChainParams, model: ChainParams, gains: ImpedanceGains) -> float:
    """The paper's (33) (``"mic"``) or (34) (``"oic"``): the sum of the six closed-loop poles [1/s]."""
    m1, m2, m3, b1, b2 = plant.m1, plant.m2, plant.m3, plant.b1, plant.b2
    md, kd = gains.m_des, gains.kd
    passive = (m1 + m2) * m3 * b1 + (m2 + m3) * m1 * b2
    if law == "mic":
        return -(model.m1 * m2 * m3 * kd + md * passive) / (md * m1 * m2 * m3)
    if law == "oic":
        return -passive / (m1 * m2 * m3)
    raise InvalidInputError(f"law must be 'mic' or 'oic', got {law!r}", name="law", value=law)


def root_locus(
    law: str, plant: ChainParams, gains: ImpedanceGains, contact: bool, k2_values: Sequence[float] | np.ndarray
) -> RootLocus:
    """Closed-loop poles over k2 with exact masses (the controller's model is the plant, k2 included)."""
    k2 = np.asarray(k2_values, dtype=float)
    poles = np.empty((k2.size, 6), dtype=complex)
    for i, k in enumerate(k2):
        p = plant.with_(k2=float(k))
        poles[i] = closed_loop(make_law(law, p, gains), p, contact).poles
    return RootLocus(k2=k2, poles=poles, max_real=poles.real.max(axis=1))


def _max_real(law: str, plant: ChainParams, gains: ImpedanceGains, contact: bool, k2: float) -> float:
    p = plant.with_(k2=k2)
    return float(closed_loop(make_law(law, p, gains), p, contact).poles.real.max())


def unstable_k2_intervals(
    law: str,
    plant: ChainParams,
    gains: ImpedanceGains,
    contact: bool,
    k2_range: tuple[float, float] = (1e2, 1e6),
    n: int = 400,
    tol: float = 1e-9,
) -> list[list[float]]:
    """Intervals ``[low, high]`` of k2 [N/m] within ``k2_range`` where some pole has real part > ``tol`` [1/s].

    A log-spaced sweep of ``n`` points finds the sign changes of the largest real part; each boundary is refined by
    bisection (in log k2) to a relative width of 1e-6.
    """
    lo, hi = k2_range
    if not (0.0 < lo < hi):
        raise InvalidInputError(f"k2_range must satisfy 0 < low < high, got {k2_range!r}", name="k2_range")
    grid = np.geomspace(lo, hi, n)
    unstable = np.array([_max_real(law, plant, gains, contact, float(k)) > tol for k in grid])

    def refine(a: float, b: float) -> float:  # unstable(a) != unstable(b)
        ua = _max_real(law, plant, gains, contact, a) > tol
        while b / a > 1.0 + 1e-6:
            mid = float(np.sqrt(a * b))
            if (_max_real(law, plant, gains, contact, mid) > tol) == ua:
                a = mid
            else:
                b = mid
        return float(np.sqrt(a * b))

    intervals: list[list[float]] = []
    start: float | None = float(grid[0]) if unstable[0] else None
    for i in range(1, n):
        if unstable[i] and not unstable[i - 1]:
            start = refine(float(grid[i - 1]), float(grid[i]))
        elif unstable[i - 1] and not unstable[i]:
            assert start is not None
            intervals.append([start, refine(float(grid[i - 1]), float(grid[i]))])
            start = None
    if start is not None:
        intervals.append([start, float(grid[-1])])
    return intervals


def steady_contact_force(
    law: str, plant: ChainParams, model: ChainParams, gains: ImpedanceGains, r: float = 1.0
) -> float:
    """Closed-form equilibrium contact force [N] (<= 0) in contact for a constant reference r [m].

    At rest ``F1 = -f_c`` (sum of (27)), the springs carry ``f_c`` (``x3 - x2 - l2 = f_c / k2``,
    ``x2 - x1 - l1 = f_c / k1``) and ``f_c = k_w (x_w - x3)``. With ``e3 = r - x3``, ``e2 = e3 + f_c/k2``,
    ``e1 = e2 + f_c/k1``:

    - OIC: ``M̂ (k_p e3 + f_c) / m_des - f_c = -f_c`` gives ``k_p e3 + f_c = 0``, so
      ``f_c = k_p k_w (x_w - r) / (k_p + k_w)``.
    - MIC: ``sum m̂_i (k_p e_i + f_c) = 0``, i.e.
      ``k_p (M̂ e3 + (m̂1 + m̂2) f_c / k2 + m̂1 f_c / k1) + M̂ f_c = 0``.

    The controller's springs must equal the plant's here only through the true deflections (the law's own k̂, b̂
    cancel).
    """
    kp, kw = gains.kp, plant.kw
    h1, h2, h3 = model.m1, model.m2, model.m3
    H = h1 + h2 + h3
    if law == "oic":
        return kp * kw * (plant.xw - r) / (kp + kw)
    if law == "mic":
        # e3 = f_c / kw + r - xw; substitute: f_c [kp (H/kw + (h1+h2)/k2 + h1/k1) + H] = -kp H (r - xw)
        coef = kp * (H / kw + (h1 + h2) / plant.k2 + h1 / plant.k1) + H
        return -kp * H * (r - plant.xw) / coef
    raise InvalidInputError(f"law must be 'mic' or 'oic', got {law!r}", name="law", value=law)
