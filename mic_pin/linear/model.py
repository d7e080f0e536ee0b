"""The paper's Example 1 plant: a three-mass chain pushed by one force (Fig. 2, eq. 27-30, Appendix B).

Masses m1 (manipulator), m2 (end-effector) and m3 (object) on a line, positions x1 < x2 < x3 [m] measured in one
world frame, positive to the right. Spring-damper (k1, b1) with free length l1 joins m1 and m2; (k2, b2) with free
length l2 joins m2 and m3 (the flexible object/grasp). The actuator force F1 [N] acts on m1; the obstacle is a
one-sided spring k_w at x_w that acts on m3 only when x3 > x_w (B.19). Equations of motion (27), with the dots the
text extraction lost restored and the contact force written f_c:

.. math::

    m_1\\ddot x_1 + b_1(\\dot x_1 - \\dot x_2) + k_1(x_1 - x_2 + l_1) = F_1

    m_2\\ddot x_2 + b_1(\\dot x_2 - \\dot x_1) + b_2(\\dot x_2 - \\dot x_3) + k_1(x_2 - x_1 - l_1)
        + k_2(x_2 - x_3 + l_2) = 0

    m_3\\ddot x_3 + b_2(\\dot x_3 - \\dot x_2) + k_2(x_3 - x_2 - l_2) = f_o + f_c,
    \\qquad f_c = k_w (x_w - x_3) \\text{ if } x_3 > x_w \\text{ else } 0

Sign convention: a spring pulls its two ends together when stretched beyond its free length; f_c is the force the
obstacle applies on the object, so it is <= 0 (pushes to the left). State (28):
x = (x1, x2, x3, x1dot, x2dot, x3dot), input u = F1.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from fractions import Fraction

import numpy as np

from mic_pin.exceptions import InvalidInputError, NonFiniteError
from mic_pin.validation import as_positive

__all__ = [
    "PAPER_CHAIN",
    "PAPER_X0",
    "ChainParams",
    "StateSpace",
    "chain_state_space",
    "controllability_det",
    "controllability_det_exact",
    "controllability_det_formula",
    "controllability_matrix",
    "free_lengths_from_initial_state",
]


def _non_negative(value: float, name: str) -> float:
    x = float(value)
    if not np.isfinite(x):
        raise NonFiniteError(name, value)
    if x < 0.0:
        raise InvalidInputError(f"{name} must be >= 0, got {value!r}", name=name, value=value)
    return x


@dataclass(frozen=True)
class ChainParams:
    """True physical parameters of the three-mass chain (Appendix B).

    Attributes:
        m1: Manipulator mass [kg] (> 0).
        m2: End-effector mass [kg] (> 0).
        m3: Object mass [kg] (> 0).
        k1: Manipulator stiffness [N/m] (> 0).
        k2: Object (grasp) stiffness [N/m] (> 0).
        b1: Manipulator damping [N s/m] (>= 0).
        b2: Object damping [N s/m] (>= 0).
        l1: Free length of spring k1 [m] (>= 0).
        l2: Free length of spring k2 [m] (>= 0).
        kw: Obstacle stiffness [N/m] (>= 0).
        xw: Obstacle position [m].
    """

    m1: float = 100.0
    m2: float = 20.0
    m3: float = 10.0
    k1: float = 2.6e5
    k2: float = 2.0e4
    b1: float = 325.0
    b2: float = 100.0
    l1: float = 0.1
    l2: float = 0.11
    kw: float = 1.0e5
    xw: float = 0.7

    def __post_init__(self) -> None:
        for name in ("m1", "m2", "m3", "k1", "k2"):
            object.__setattr__(self, name, as_positive(getattr(self, name), name))
        for name in ("b1", "b2", "l1", "l2", "kw"):
            object.__setattr__(self, name, _non_negative(getattr(self, name), name))
        xw = float(self.xw)
        if not np.isfinite(xw):
            raise NonFiniteError("xw", self.xw)
        object.__setattr__(self, "xw", xw)

    @property
    def masses(self) -> np.ndarray:
        """(m1, m2, m3) [kg]."""
        return np.array([self.m1, self.m2, self.m3])

    @property
    def total_mass(self) -> float:
        """m1 + m2 + m3 [kg]."""
        return self.m1 + self.m2 + self.m3

    def with_(self, **changes: float) -> ChainParams:
        """A copy with some parameters changed (validated again)."""
        return replace(self, **changes)

    def contact_force(self, x3: float) -> float:
        """Obstacle force on the object (B.19) [N]: ``kw (xw - x3)`` when ``x3 > xw``, else 0 (always <= 0)."""
        return self.kw * (self.xw - x3) if x3 > self.xw else 0.0


PAPER_X0 = (-0.2, -0.1, 0.01, 0.0, 0.0, 0.0)
"""Initial state (B.20): (x1, x2, x3) [m], (x1dot, x2dot, x3dot) [m/s]."""


def free_lengths_from_initial_state(x0: tuple[float, ...] = PAPER_X0) -> tuple[float, float]:
    """Free lengths (l1, l2) [m] that make both springs unstretched at ``x0`` (the paper's assumption after B.20)."""
    return float(x0[1] - x0[0]), float(x0[2] - x0[1])


PAPER_CHAIN = ChainParams()
"""Appendix B parameters: m = (100, 20, 10) kg, k1 = 2.6e5 N/m, b1 = 325, k2 = 2e4, b2 = 100, kw = 1e5, xw = 0.7;
free lengths (0.1, 0.11) m from (B.20) with unstretched springs."""


@dataclass(frozen=True)
class StateSpace:
    """Open-loop linear model (28) ``xdot = A x + b u + w`` of the chain (deviation coordinates, f_o = 0).

    Attributes:
        A: (6, 6) state matrix [SI].
        b: (6,) input vector [1/kg] (u = F1 [N]).
        w: (6,) constant term [m/s^2] from the free lengths and, in contact, the obstacle position.
        contact: Whether the obstacle spring k_w is engaged (x3 > xw).
    """

    A: np.ndarray
    b: np.ndarray
    w: np.ndarray
    contact: bool


def _chain_matrices(p: ChainParams, contact: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    kw = p.kw if contact else 0.0
    M = np.diag(p.masses)
    K = np.array([[p.k1, -p.k1, 0.0], [-p.k1, p.k1 + p.k2, -p.k2], [0.0, -p.k2, p.k2 + kw]])
    B = np.array([[p.b1, -p.b1, 0.0], [-p.b1, p.b1 + p.b2, -p.b2], [0.0, -p.b2, p.b2]])
    # constant generalised forces: free lengths and obstacle position
    f0 = np.array([-p.k1 * p.l1, p.k1 * p.l1 - p.k2 * p.l2, p.k2 * p.l2 + kw * p.xw])
    return M, K, B, f0


def chain_state_space(p: ChainParams, contact: bool = False) -> StateSpace:
    """The chain (27) as the state-space model (28), free (``contact=False``) or pressed on the obstacle.

    Args:
        p: True chain parameters.
        contact: Engage the obstacle spring ``kw`` on m3 (linear model of the contact phase).

    Returns:
        The :class:`StateSpace` with ``A = [[0, I], [-M^-1 K, -M^-1 B]]``, ``b = (0, 0, 0, 1/m1, 0, 0)``.
    """
    M, K, B, f0 = _chain_matrices(p, contact)
    Minv = np.diag(1.0 / np.diag(M))
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Minv @ K, -Minv @ B]])
    b = np.array([0.0, 0.0, 0.0, 1.0 / p.m1, 0.0, 0.0])
    w = np.concatenate([np.zeros(3), Minv @ f0])
    return StateSpace(A=A, b=b, w=w, contact=contact)


def controllability_matrix(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The controllability matrix (29) ``[b, A b, ..., A^(n-1) b]``."""
    A = np.asarray(A, dtype=float)
    col = np.asarray(b, dtype=float).reshape(-1)
    cols = [col]
    for _ in range(A.shape[0] - 1):
        col = A @ col
        cols.append(col)
    return np.column_stack(cols)


def controllability_det(p: ChainParams, contact: bool = False) -> float:
    """Numerical determinant of the controllability matrix (29) [SI units kg^-6 ... as in (30)]."""
    ss = chain_state_space(p, contact)
    return float(np.linalg.det(controllability_matrix(ss.A, ss.b)))


def controllability_det_formula(p: ChainParams) -> float:
    """The paper's closed form (30) of det(C), free motion.

    .. math::

        |C| = \\frac{k_1^2 k_2^2 (k_1^2 m_2 m_3 + (k_2 b_1^2 - k_1 b_1 b_2)(m_2 + m_3))}{m_1^6 m_2^5 m_3^3}
    """
    num = p.k1**2 * p.k2**2 * (p.k1**2 * p.m2 * p.m3 + (p.k2 * p.b1**2 - p.k1 * p.b1 * p.b2) * (p.m2 + p.m3))
    return float(num / (p.m1**6 * p.m2**5 * p.m3**3))


def _det_fraction(mat: list[list[Fraction]]) -> Fraction:
    """Exact determinant by fraction-valued Gaussian elimination."""
    a = [row[:] for row in mat]
    n = len(a)
    det = Fraction(1)
    for c in range(n):
        piv = next((r for r in range(c, n) if a[r][c] != 0), None)
        if piv is None:
            return Fraction(0)
        if piv != c:
            a[c], a[piv] = a[piv], a[c]
            det = -det
        det *= a[c][c]
        for r in range(c + 1, n):
            f = a[r][c] / a[c][c]
            if f:
                a[r] = [x - f * y for x, y in zip(a[r], a[c])]
    return det


def controllability_det_exact(
    m: tuple[Fraction | int, Fraction | int, Fraction | int],
    k: tuple[Fraction | int, Fraction | int],
    b: tuple[Fraction | int, Fraction | int],
    kw: Fraction | int = 0,
) -> Fraction:
    """Exact det(C) of (29) for rational parameters (m1, m2, m3), (k1, k2), (b1, b2), obstacle kw (0: free)."""
    m1, m2, m3 = (Fraction(v) for v in m)
    k1, k2 = (Fraction(v) for v in k)
    b1, b2 = (Fraction(v) for v in b)
    kwf = Fraction(kw)
    minv = [1 / m1, 1 / m2, 1 / m3]
    K = [[k1, -k1, Fraction(0)], [-k1, k1 + k2, -k2], [Fraction(0), -k2, k2 + kwf]]
    B = [[b1, -b1, Fraction(0)], [-b1, b1 + b2, -b2], [Fraction(0), -b2, b2]]
    z = Fraction(0)
    A = [[z] * 6 for _ in range(6)]
    for i in range(3):
        A[i][i + 3] = Fraction(1)
        for j in range(3):
            A[i + 3][j] = -minv[i] * K[i][j]
            A[i + 3][j + 3] = -minv[i] * B[i][j]
    col = [z, z, z, minv[0], z, z]
    cols = [col]
    for _ in range(5):
        col = [sum((A[r][c] * col[c] for c in range(6)), z) for r in range(6)]
        cols.append(col)
    mat = [[cols[c][r] for c in range(6)] for r in range(6)]
    return _det_fraction(mat)
