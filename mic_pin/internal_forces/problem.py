"""The internal-force QP as data: :func:`build_internal_force_problem` returns a ``qpsolvers.Problem``.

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

Result, never NaN: when the problem is certified infeasible (friction too low for w, bounds or torque limits in
conflict), :class:`~mic_pin.internal_forces.result.InternalForceResult` carries the **fallback**
:math:`G^\\# w + (1 - G^\\# G) F_{int}` (least squares when G is rank deficient), flagged ``found=False,
fallback=True``, with the reason; when it is feasible but no solver returned a certified optimum
(``BUDGET_EXHAUSTED``), the best feasible point known.

Two paths:

- :func:`build_internal_force_problem` -> :class:`InternalForceProblem` (a ``qpsolvers.Problem``), solved by
  :func:`~mic_pin.internal_forces.stateless.solve_internal_forces` with any installed qpsolvers backend (OSQP by
  default);
- :class:`~mic_pin.internal_forces.persistent.InternalForceQP`: a persistent ``osqp.OSQP`` workspace with a fixed
  sparsity pattern, posed in the object frame (constant friction rows and, for grasps fixed on the object,
  constant rotated G), updated with new vectors (and matrix values only when they change) and warm-started at
  every control tick; by default it first tries the previous tick's active set (an exact, KKT-verified solve,
  :mod:`~mic_pin.internal_forces.active_set`; OSQP only when the active set changed).

Both accept a solution the same way (:class:`~mic_pin.internal_forces.assembled.AssembledQP`): it is projected
(Q metric) onto the equality constraints when its residual exceeds 1e-11 (relative to max(1, |w|)), checked against
every constraint (1e-6 relative) and certified optimal (KKT residuals, :mod:`~mic_pin.internal_forces.certify`);
a point that fails goes to the exact chain there (exact solvers, then an infeasibility certificate or an LP phase
1), whose verdict (:class:`~mic_pin.internal_forces.certify.QPVerdict`) the result carries.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import qpsolvers
import scipy.sparse as sp

from mic_pin.internal_forces.assembled import AssembledQP
from mic_pin.internal_forces.contacts import Contact, check_contacts, rotation_matrix
from mic_pin.internal_forces.layout import QPLayout, check_w_G
from mic_pin.internal_forces.settings import BIG, check_magnitude
from mic_pin.internal_forces.torque_limits import TorqueLimit
from mic_pin.validation import as_vector

__all__ = ["InternalForceProblem", "build_internal_force_problem"]


class InternalForceProblem(qpsolvers.Problem):
    """A ``qpsolvers.Problem`` (minimise 1/2 x^T P x + q^T x s.t. G x <= h, A x = b) for the internal-force QP.

    It carries what :func:`~mic_pin.internal_forces.stateless.solve_internal_forces` needs to check the solution
    and build the result. Note that the qpsolvers attribute ``G`` is the inequality matrix; the grasp matrix is
    :attr:`grasp_matrix`.

    Args:
        assembled: The stacked rows of the problem.
        sparse: Build CSC matrices instead of dense arrays.

    Attributes:
        w: The object wrench [N, N m].
        grasp_matrix: The grasp matrix.
        contacts: The contacts.
        F_int_ref: The reference internal force of the cost.
    """

    def __init__(self, assembled: AssembledQP, sparse: bool) -> None:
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
        up = ineq & (hi < BIG)
        down = ineq & (lo > -BIG)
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

    def as_sparse(self) -> InternalForceProblem:
        """The same problem with CSC matrices (for sparse backends)."""
        new = InternalForceProblem.__new__(InternalForceProblem)
        new.__dict__.update(self.__dict__)
        new.P = sp.csc_matrix(self.P)
        new.G = None if self.G is None else sp.csc_matrix(self.G)
        new.A = None if self.A is None else sp.csc_matrix(self.A)
        new.sparse = True
        return new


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
    layout = QPLayout(
        cs,
        np.atleast_1d(np.asarray(w)).shape[0],
        weight,
        [0 if tl is None else tl.nv for tl in (torque_limits or [None] * len(cs))],
    )
    wv, Gm = check_w_G(w, G, None, layout.n)
    tls = layout.check_torque_limits(torque_limits, fixed=False)
    R = rotation_matrix(rotation, layout.planar)
    ref = np.zeros(layout.n) if F_int is None else as_vector(F_int, layout.n, "F_int")
    check_magnitude("F_int", ref)
    return InternalForceProblem(AssembledQP(layout, wv, Gm, R, ref, tls), sparse)
