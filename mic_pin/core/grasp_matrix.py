"""The grasp matrix G (13c) by grasp type, its weighted pseudo-inverse G# (18) and the null-space projector.

The end-effector wrenches F_e stack, grasp after grasp, the *components* each grasp can transmit, in that grasp's
frame: six (f, n) for a rigid grasp (or a compliant one with rotational stiffness), three forces for a pivot
(or a force-only compliant grasp). With the wrench basis B_i (:attr:`mic_pin.core.grasp.Grasp.wrench_basis`), the
grasp frame's world rotation R_i and the lever arm r_i from the object CoM to the grasp point (world frame),

.. math::
    G_i = \\begin{bmatrix} 1 & 0 \\\\ [r_i]_\\times & 1 \\end{bmatrix}
          \\begin{bmatrix} R_i & 0 \\\\ 0 & R_i \\end{bmatrix} B_i,
    \\qquad G F_e = \\sum_i G_i F_e^{(i)} = (f, n_G)

is the total wrench at the CoM, world-aligned. In Euler coordinates the angular rows are premultiplied by S^T
(the generalised force on the Euler angles); planar tasks keep the rows (x, y, theta_z) and, per grasp, only the
in-plane components (rigid: f_x, f_y, n_z; pivot: f_x, f_y), assuming the grasp frame's z axis is the plane
normal.

.. math::
    G^\\# = W^{-1} G^T (G W^{-1} G^T)^{-1}, \\qquad P = 1 - G^\\# G

G# is evaluated by a Cholesky solve of G W^-1 G^T (never a pinv); P F_int is an internal wrench: G P = 0.

Fast path (unit weights, angular coordinates: what the controllers use). G G^T does not depend on the grasp
rotations and transforms with the object's rotation, G G^T = X A_b X^T with X = diag(R, R); so the whole
minimum-norm map from the object wrench to each grasp's world-aligned wrench, :meth:`GraspMatrix.solve_world`,
is one constant (6n, m) matrix in the object frame (from one Cholesky factorisation at construction) between two
rotations. G itself is then built only when asked for.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from typing import Literal, NamedTuple

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dpotrf as _dpotrf
from scipy.linalg.lapack import dpotrs as _dpotrs

from mic_pin.core.grasp import Grasp
from mic_pin.core.payload import OBJECT_TASKS, TASK_ROWS, ObjectTask
from mic_pin.exceptions import InvalidInputError, RankDeficientGraspError
from mic_pin.validation import as_spd

__all__ = ["GraspMap", "GraspMatrix", "ObjectFrameMaps", "RankPolicy", "cross_rows", "grasp_matrix"]

RankPolicy = Literal["raise", "flag"]

_AXIS_NAMES = ("x", "y", "z", "rx", "ry", "rz")


class ObjectFrameMaps(NamedTuple):
    """A :class:`GraspMap`'s constant maps in the object frame (per grasp (f_i, n_i) at its grasp point, object axes).

    The world-aligned wrenches follow by the object rotation R: w_i = diag(R, R) (w_b)_i.

    Attributes:
        points: (n, 3) grasp points in the object frame [m].
        rotations: (n, 3, 3) grasp-frame orientations in the object frame.
        components: (k, 6n) the per-grasp wrenches in object axes -> stacked grasp-frame components F_e.
        pinv: (6n, m) G# (18) of an object wrench in object axes (angular coordinates): the minimum-norm one, or
            with task weights W the weighted one, :math:`C^T W^{-1} G_c^T (G_c W^{-1} G_c^T)^{-1}` with
            :math:`G_c` the object-frame G on the stacked components and :math:`C` = ``components`` (both
            constant: G = diag(R, R) G_c); None for a rank-deficient grasp.
        internal: (6n, 6n) the projector 1 - G#_b G_b onto the internal wrenches (None with ``pinv``).
        internal_masked: ``internal`` applied after zeroing the torque entries of grasps that pass none (None with
            ``pinv``).
    """

    points: np.ndarray
    rotations: np.ndarray
    components: np.ndarray
    pinv: np.ndarray | None
    internal: np.ndarray | None
    internal_masked: np.ndarray | None


def _grasp_components(grasp: Grasp, task: str) -> np.ndarray:
    """Indices (into the grasp-frame 6-vector (f, n)) of the components the grasp transmits for this task."""
    if task == "full":
        return np.arange(6) if grasp.transmits_torque else np.arange(3)
    return np.array([0, 1, 5]) if grasp.transmits_torque else np.array([0, 1])


class GraspMatrix:
    """G at one object pose, with its weighted pseudo-inverse applied by Cholesky solves (never a pinv).

    Build it with :meth:`GraspMap.update`. With unit weights in angular coordinates (the controllers' default)
    G W^-1 G^T is formed in closed form from the lever arms (it does not depend on the grasp rotations) and G
    itself is only built when asked for (:attr:`G`).

    Attributes:
        slices: Per grasp, its entries of the stacked F_e (its columns of G).
        levers: (n, 3) lever arms r_i from the CoM to each grasp point, world frame [m].
        rotations: (n, 3, 3) world orientation of each grasp frame.
        S: The Euler-rate Jacobian premultiplying the angular rows (None in angular coordinates).
        W_inv: Inverse task weighting W^-1, (k, k).
        rank: Numerical rank of G W^-1/2 (= rows unless rank deficient).
        rank_deficient: True when rank < rows (only with ``on_rank_deficient="flag"``).
        uncontrollable: (rows, rows - rank) basis of the object-wrench directions G cannot produce (empty when full
            rank); row names are :attr:`row_names`.
        singular_values: Singular values of G W^-1/2 (computed only when rank deficient, else None).
        row_names: Names of the task rows ("x", "y", "z", "rx", "ry", "rz" or the planar subset).
    """

    def __init__(
        self,
        gmap: GraspMap,
        R: np.ndarray,
        S: np.ndarray | None,
        chol: np.ndarray | None,
        G: np.ndarray | None,
        rank: int,
        uncontrollable: np.ndarray,
        singular_values: np.ndarray | None,
    ) -> None:
        self._map = gmap
        self.slices = gmap.slices
        self.R = R
        self._levers: np.ndarray | None = None
        self._rotations: np.ndarray | None = None
        self.S = S
        self.W_inv = gmap.W_inv
        self.rank = rank
        self.rank_deficient = rank < gmap.m
        self.uncontrollable = uncontrollable
        self.singular_values = singular_values
        self.row_names = gmap.row_names
        self._chol = chol
        self._G = G
        self._pinv: np.ndarray | None = None
        self._fast = G is None

    # ---------------------------------------------------------------- the matrix
    @property
    def levers(self) -> np.ndarray:
        """(n, 3) lever arms r_i = R p_i from the CoM to the grasp points, world frame [m]."""
        if self._levers is None:
            self._levers = self._map.object_frame.points.dot(self.R.T)
        return self._levers

    @property
    def rotations(self) -> np.ndarray:
        """(n, 3, 3) world orientations of the grasp frames."""
        if self._rotations is None:
            self._rotations = np.matmul(self.R, self._map.object_frame.rotations)
        return self._rotations

    @property
    def G(self) -> np.ndarray:
        """The grasp matrix (rows, k): G F_e is the total object wrench (task rows, G's coordinates)."""
        if self._G is None:
            self._G = self._map.build(self.levers, self.rotations, self.S)
        return self._G

    @property
    def rows(self) -> int:
        """Number of object task rows m."""
        return self._map.m

    @property
    def cols(self) -> int:
        """Number of stacked grasp components k."""
        return self._map.k

    @property
    def bases(self) -> list[np.ndarray]:
        """Per grasp, the world-aligned wrench basis R_i B_i (6, k_i) at the grasp point."""
        out = []
        for i, comps in enumerate(self._map.components):
            B6 = np.zeros((6, 6))
            B6[:3, :3] = self.rotations[i]
            B6[3:, 3:] = self.rotations[i]
            out.append(B6[:, comps])
        return out

    # ---------------------------------------------------------------- components <-> world wrenches
    def to_components(self, world: np.ndarray) -> np.ndarray:
        """World-aligned wrenches at the grasp points (n, 6) -> stacked grasp-frame components F_e (k,)."""
        # R_i^T w_i = R_body_i^T (R^T w_i): the object rotation once, then a constant (k, 6n) block-diagonal map
        m = self._map
        w = world if isinstance(world, np.ndarray) else np.asarray(world, dtype=float)  # (the method reshape is cheap)
        return np.asarray(m.object_frame.components.dot(w.reshape(2 * m.n, 3).dot(self.R).reshape(-1)))

    def from_components(self, f_e: np.ndarray) -> np.ndarray:
        """Stacked components F_e (k,) -> world-aligned wrenches (f, n) at the grasp points, (n, 6)."""
        n = self.rotations.shape[0]
        loc = np.zeros(6 * n)
        loc[self._map.flat_index] = f_e
        w = np.matmul(self.rotations, loc.reshape(n, 2, 3).transpose(0, 2, 1))  # (n, 3, 2)
        return w.transpose(0, 2, 1).reshape(n, 6)

    def wrench_sum(self, world: np.ndarray) -> np.ndarray:
        """G F_e from world wrenches (n, 6) at the grasp points: the total (f, n_G) on G's rows and coordinates."""
        f = world[:, :3]
        tot = np.empty(6)
        tot[:3] = f.sum(axis=0)
        A = self.levers.T @ f  # sum_i r_i f_i^T: its antisymmetric part is sum_i r_i x f_i
        tot[3:] = world[:, 3:].sum(axis=0)
        tot[3] += A[1, 2] - A[2, 1]
        tot[4] += A[2, 0] - A[0, 2]
        tot[5] += A[0, 1] - A[1, 0]
        if self.S is not None:
            tot[3:] = self.S.T @ tot[3:]
        return tot[self._map.rows]

    # ---------------------------------------------------------------- the pseudo-inverse
    def solve_world(self, wrench: np.ndarray) -> np.ndarray:
        """G# w as world-aligned wrenches (f, n) at the grasp points, (n, 6) (the controllers' fast path).

        With unit weights in angular coordinates G G^T = X A_b X^T with X = diag(R, R) and A_b its (constant)
        object-frame value, so G# w is solved in the object frame with a Cholesky factor computed once.
        """
        if not self._fast or self._chol is None:
            return self.from_components(self.solve(wrench))
        m = self._map
        R = self.R
        if m.m == 6:
            w = wrench if isinstance(wrench, np.ndarray) else np.asarray(wrench, dtype=float)
            wb = w.reshape(2, 3).dot(R).reshape(6)  # X^T w (ndarray.dot and .reshape: less overhead than @, np.reshape)
        else:
            w6 = np.zeros(6)
            w6[m.rows] = wrench
            wb = (w6.reshape(2, 3) @ R).reshape(6)[m.rows]
        pinv_b = m.object_frame.pinv
        assert pinv_b is not None  # set whenever the object-frame factor exists
        out_b = pinv_b.dot(wb)
        return out_b.reshape(2 * m.n, 3).dot(R.T).reshape(m.n, 6)

    def internal_norm(self, world: np.ndarray) -> float:
        """Norm of the internal part W - G#(G W) of world-aligned grasp wrenches (n, 6) at the grasp points.

        Torque entries of grasps that pass no torque must be zero (a pivot cannot carry one).
        """
        m = self._map
        if self._fast and self._chol is not None and m.m == 6:
            wb = world.reshape(2 * m.n, 3).dot(self.R).reshape(-1)  # object axes: the norm is rotation invariant
            assert m.object_frame.internal is not None
            internal = m.object_frame.internal.dot(wb)
        else:
            internal = (world - self.solve_world(self.wrench_sum(world))).reshape(-1)
        return math.sqrt(float(internal.dot(internal)))

    def internal_norm_masked(self, world: np.ndarray) -> float:
        """:meth:`internal_norm` of ``world`` with the torque entries of grasps that pass no torque set to zero.

        On the fast path (unit weights, angular coordinates, full task) the mask is part of a constant object-frame
        matrix, so ``world`` is neither copied nor modified.
        """
        m = self._map
        if self._fast and self._chol is not None and m.m == 6:
            w = world if isinstance(world, np.ndarray) else np.asarray(world, dtype=float)
            wb = w.reshape(2 * m.n, 3).dot(self.R).reshape(-1)
            assert m.object_frame.internal_masked is not None
            internal = m.object_frame.internal_masked.dot(wb)
            return math.sqrt(float(internal.dot(internal)))
        W = np.array(world, dtype=float).reshape(m.n, 6)
        W[:, 3:] *= m.torque_mask
        return self.internal_norm(W)

    def solve(self, wrench: np.ndarray) -> np.ndarray:
        """G# w: the weighted minimum-norm F_e (k,) with G F_e = w (least squares when rank deficient).

        Args:
            wrench: Object wrench in the task rows and coordinates of G, (m,).
        """
        w = np.asarray(wrench, dtype=float)
        if self._chol is None:
            return self.pinv @ w
        if self._fast:
            return self.to_components(self.solve_world(w))
        y, _ = _dpotrs(self._chol, w, lower=1)
        return self.W_inv @ (self.G.T @ y)

    @property
    def pinv(self) -> np.ndarray:
        """G# (18), (k, m). Computed once on first use."""
        if self._pinv is None:
            if self._chol is not None:
                self._pinv = np.column_stack([self.solve(e) for e in np.eye(self.rows)])
            else:
                Wh = np.linalg.cholesky(self.W_inv)
                self._pinv = Wh @ np.linalg.pinv(self.G @ Wh)
        return self._pinv

    @property
    def projector(self) -> np.ndarray:
        """The null-space projector 1 - G# G, (k, k)."""
        return np.eye(self.cols) - self.pinv @ self.G

    def project(self, f_int: np.ndarray) -> np.ndarray:
        """(1 - G# G) F_int: the part of F_int that leaves the object wrench unchanged."""
        f = np.asarray(f_int, dtype=float)
        return f - self.solve(self.wrench_on_object(f))

    def wrench_on_object(self, f_e: np.ndarray) -> np.ndarray:
        """G F_e: the total object wrench (task rows, G's coordinates)."""
        if self._G is not None:
            return self._G @ f_e
        return self.wrench_sum(self.from_components(f_e))

    def grasp_wrenches(self, f_e: np.ndarray) -> list[np.ndarray]:
        """Per grasp, the wrench (f, n) [N, N m] it applies on the object at its grasp point, world-aligned."""
        return list(self.from_components(f_e))


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a_i x b_i of (n, 3) arrays, or a_i x b for one 3-vector b (cheaper than np.cross)."""
    if b.ndim == 1:
        return a @ pin.skew(b)  # (r x b)^T = -( [b]x r )^T = r^T [b]x
    out = np.empty(a.shape)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


class GraspMap:
    """Builds G for a fixed set of grasps at each object pose (preallocated; the controllers' fast path).

    Args:
        grasps: The grasps, in the order of the stacked F_e.
        task: Object task, ``"full"`` (6 rows) or ``"planar"`` (x, y, theta_z).
        weights: Task weighting W (18): a (k, k) SPD matrix, a k-vector (diagonal) or a scalar; identity when None.
        on_rank_deficient: ``"raise"`` (default) raises :class:`RankDeficientGraspError`; ``"flag"`` returns a
            result with ``rank_deficient=True`` whose :meth:`GraspMatrix.solve` is a least-squares solution.
        rank_tol: Relative tolerance on the Cholesky pivots of G W^-1 G^T (squared singular values).

    Raises:
        InvalidInputError: no grasps, unknown task or rank policy, bad weights.
        NotPositiveDefiniteError: W not SPD.
    """

    def __init__(
        self,
        grasps: Sequence[Grasp],
        task: ObjectTask = "full",
        weights: np.ndarray | float | None = None,
        on_rank_deficient: RankPolicy = "raise",
        rank_tol: float = 1e-10,
    ) -> None:
        if task not in OBJECT_TASKS:
            raise InvalidInputError(
                f"unknown object task {task!r}; valid: {', '.join(OBJECT_TASKS)}", name="task", value=task
            )
        if on_rank_deficient not in ("raise", "flag"):
            raise InvalidInputError(
                "on_rank_deficient must be 'raise' or 'flag'", name="on_rank_deficient", value=on_rank_deficient
            )
        grasps = list(grasps)
        if not grasps or not all(isinstance(g, Grasp) for g in grasps):
            raise InvalidInputError(
                "grasps must be a non-empty sequence of mic_pin.core.grasp.Grasp", name="grasps", value=grasps
            )
        self.grasps = grasps
        self.task: ObjectTask = task
        self.rows = TASK_ROWS[task]
        self.m = int(self.rows.shape[0])
        self.components = [_grasp_components(g, task) for g in grasps]
        sizes = [int(c.shape[0]) for c in self.components]
        starts = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        self.slices = [slice(int(a), int(b)) for a, b in itertools.pairwise(starts)]
        self.k = int(starts[-1])
        if weights is None:
            self.W_inv = np.eye(self.k)
            self._unit_weights = True
        else:
            W = as_spd(weights, self.k, "weights")
            self.W_inv = np.linalg.inv(W)
            self._unit_weights = bool(np.allclose(W, np.eye(self.k)))
        self.on_rank_deficient: RankPolicy = on_rank_deficient
        self.rank_tol = float(rank_tol)
        self.row_names = tuple(_AXIS_NAMES[i] for i in self.rows)
        P = np.array([np.asarray(g.placement.translation, dtype=float) for g in grasps])  # (n, 3)
        R_body = np.array([np.asarray(g.placement.rotation, dtype=float) for g in grasps])  # (n, 3, 3)
        #: entries of the flattened (n, 6) grasp-frame components that the stacked F_e keeps
        self.flat_index = np.concatenate([6 * i + c for i, c in enumerate(self.components)]).astype(np.intp)
        #: (n, 1): 1 where the grasp passes torque
        self.torque_mask = np.array([[1.0] if g.transmits_torque else [0.0] for g in grasps])
        self._n_torque = float(self.torque_mask.sum())
        self._nI = float(len(grasps)) * np.eye(3)
        self._I3 = np.eye(3)
        self._ix = np.ix_(self.rows, self.rows)
        self._no_dirs = np.zeros((self.m, 0))
        self.n = len(grasps)
        # G G^T in the object frame (unit weights): sum_i [[1, -[p_i]x], [[p_i]x, t_i 1 - [p_i]x^2]]; it transforms
        # as X A_b X^T with X = diag(R, R), so one Cholesky factor serves every pose.
        A6 = np.zeros((6, 6))
        A6[:3, :3] = self._nI
        K = pin.skew(P.sum(axis=0))
        A6[3:, :3] = K
        A6[:3, 3:] = -K
        A6[3:, 3:] = (self._n_torque + float(np.vdot(P, P))) * np.eye(3) - P.T @ P
        self._A_body = A6 if self.m == 6 else A6[self._ix]
        self._chol_body = self._factor(self._A_body) if self._unit_weights else None
        #: the constant object-frame maps (:class:`ObjectFrameMaps`; with task weights, their weighted G#)
        self.object_frame = _object_frame_maps(
            P,
            R_body,
            self.flat_index,
            self.torque_mask,
            self.rows,
            self._chol_body,
            None if self._unit_weights else (self.W_inv, self._factor),
        )

        self._fast_template: dict[str, object] = {}
        if self._chol_body is not None:
            self._fast_template = dict(
                GraspMatrix(self, np.eye(3), None, self._chol_body, None, self.m, self._no_dirs, None).__dict__
            )

    def update(self, object_pose: pin.SE3, S: np.ndarray | None = None) -> GraspMatrix:
        """G at ``object_pose`` (CoM frame in the world).

        Args:
            object_pose: Object CoM frame in the world.
            S: Euler-rate Jacobian (world); when given, the angular rows are premultiplied by S^T.

        Raises:
            RankDeficientGraspError: G has rank < m and ``on_rank_deficient == "raise"``.
        """
        R = object_pose.rotation
        if S is None and self._chol_body is not None:
            # the fast path's result differs from tick to tick only by R: fill a new instance from a template
            # (a dict update instead of __init__'s attribute stores; lazily set members are per instance)
            gm = object.__new__(GraspMatrix)
            d = gm.__dict__
            d.update(self._fast_template)
            d["R"] = R
            return gm
        levers = self.object_frame.points @ R.T
        rotations = np.matmul(R, self.object_frame.rotations)
        G = self.build(levers, rotations, S)
        if not (self._unit_weights and S is None):  # (unit weights, angular: the object-frame factor said singular)
            A = G @ G.T if self._unit_weights else G @ self.W_inv @ G.T
            chol = self._factor(A)
            if chol is not None:
                return GraspMatrix(self, R, S, chol, G, self.m, self._no_dirs, None)
        Wh = np.linalg.cholesky(self.W_inv)
        U, sv, _ = np.linalg.svd(G @ Wh)
        sv_full = np.zeros(self.m)
        sv_full[: sv.shape[0]] = sv
        tol = np.sqrt(self.rank_tol) * max(float(sv_full[0]), 1e-300)
        rank = int(np.sum(sv_full > tol))
        unc = U[:, rank:]
        if self.on_rank_deficient == "raise":
            raise RankDeficientGraspError(rank, self.m, _describe(unc, self.row_names), singular_values=sv_full)
        return GraspMatrix(self, R, S, None, G, rank, unc, sv_full)

    def _factor(self, A: np.ndarray) -> np.ndarray | None:
        """Lower Cholesky factor of A, or None when A is (numerically) singular."""
        L, info = _dpotrf(A, lower=1, clean=1)
        if info != 0:
            return None
        if float(L.diagonal().min()) ** 2 <= self.rank_tol * max(float(A.diagonal().max()), 1e-300):
            return None
        return L

    def build(self, levers: np.ndarray, rotations: np.ndarray, S: np.ndarray | None) -> np.ndarray:
        """The explicit G (rows, k) from the lever arms (n, 3) and grasp-frame rotations (n, 3, 3)."""
        G = np.zeros((self.m, self.k))
        planar = self.task == "planar"
        for i, (comps, sl) in enumerate(zip(self.components, self.slices)):
            B6 = np.zeros((6, 6))
            B6[:3, :3] = rotations[i]
            B6[3:, 3:] = rotations[i]
            B = B6[:, comps]
            f = B[:3]
            n = B[3:] + pin.skew(levers[i]) @ f
            if S is not None:
                n = S.T @ n
            if planar:
                G[0, sl] = f[0]
                G[1, sl] = f[1]
                G[2, sl] = n[2]
            else:
                G[:3, sl] = f
                G[3:, sl] = n
        return G


def _object_frame_maps(
    P: np.ndarray,
    R_body: np.ndarray,
    flat_index: np.ndarray,
    torque_mask: np.ndarray,
    rows: np.ndarray,
    chol: np.ndarray | None,
    weighted: tuple[np.ndarray, Callable[[np.ndarray], np.ndarray | None]] | None = None,
) -> ObjectFrameMaps:
    """The object-frame maps of grasps at points P (n, 3) with rotations R_body (n, 3, 3) (see :class:`GraspMap`).

    ``chol`` is the lower Cholesky factor of the object-frame G G^T (unit weights), or None; ``weighted`` is
    (W^-1, the map's Cholesky factorisation with its rank test) for task weights, else None. No pinv when neither
    gives a factor (a rank-deficient grasp).
    """
    n = P.shape[0]
    m = rows.shape[0]
    # world wrenches (n, 6) in object axes -> stacked grasp-frame components: blockdiag(R_body_i^T) rows kept
    BD = np.zeros((6 * n, 6 * n))
    for i, Rb in enumerate(R_body):
        BD[6 * i : 6 * i + 3, 6 * i : 6 * i + 3] = Rb.T
        BD[6 * i + 3 : 6 * i + 6, 6 * i + 3 : 6 * i + 6] = Rb.T
    components = BD[flat_index]
    Gb = np.zeros((6, 6 * n))  # G in the object-frame layout: per grasp (f_i, n_i) at its grasp point, object axes
    for i, p in enumerate(P):
        Gb[:3, 6 * i : 6 * i + 3] = np.eye(3)
        Gb[3:, 6 * i : 6 * i + 3] = pin.skew(p)
        Gb[3:, 6 * i + 3 : 6 * i + 6] = np.eye(3)
    colmask = np.repeat(np.column_stack([np.ones(n), torque_mask[:, 0]]).reshape(-1), 3)
    if chol is None and weighted is not None:  # G# = C^T W^-1 Gc^T (Gc W^-1 Gc^T)^-1 with Gc = Gb C^T
        W_inv, factor = weighted
        Gc = Gb[rows] @ components.T
        WGt = W_inv @ Gc.T
        L = factor(Gc @ WGt)
        if L is not None:
            Ainv, _ = _dpotrs(L, np.eye(m), lower=1)
            pinv_w = components.T @ (WGt @ Ainv)
            internal_w = np.eye(6 * n) - pinv_w @ Gb[rows]
            return ObjectFrameMaps(P, R_body, components, pinv_w, internal_w, internal_w * colmask)
    if chol is None:
        return ObjectFrameMaps(P, R_body, components, None, None, None)
    # the whole min-norm map in the object frame, w_b -> per-grasp wrenches (f, n) at the grasp points:
    # out_i = [[1, -[p_i]x], [0, t_i 1]] A_b^-1 w_b, stacked (6n, m); evaluated once by Cholesky solves
    Q = np.zeros((6 * n, 6))
    for i, p in enumerate(P):
        Q[6 * i : 6 * i + 3, :3] = np.eye(3)
        Q[6 * i : 6 * i + 3, 3:] = -pin.skew(p)
        Q[6 * i + 3 : 6 * i + 6, 3:] = torque_mask[i, 0] * np.eye(3)
    Q = Q[:, rows]
    Ainv, _ = _dpotrs(chol, np.eye(m), lower=1)
    pinv = Q @ Ainv
    # the projector onto the internal wrenches 1 - G#_b G_b (rotation invariant in norm), and the same after
    # zeroing the torque entries of grasps that pass none (columns scaled by the mask)
    internal = np.eye(6 * n) - pinv @ Gb[rows]
    return ObjectFrameMaps(P, R_body, components, pinv, internal, internal * colmask)


def _describe(unc: np.ndarray, names: tuple[str, ...]) -> list[str]:
    """Human-readable uncontrollable directions, e.g. ['rz'] or ['0.71 rx + 0.71 ry']."""
    out = []
    for col in unc.T:
        c = col / (np.max(np.abs(col)) or 1.0)
        if c[np.argmax(np.abs(c))] < 0:
            c = -c
        terms = [f"{v:.2g} {n}" if abs(v - 1.0) > 1e-9 else n for v, n in zip(c, names) if abs(v) > 1e-6]
        out.append(" + ".join(terms))
    return out


def grasp_matrix(
    grasps: Sequence[Grasp],
    object_pose: pin.SE3,
    task: ObjectTask = "full",
    S: np.ndarray | None = None,
    weights: np.ndarray | float | None = None,
    on_rank_deficient: RankPolicy = "raise",
) -> GraspMatrix:
    """G (13c) for ``grasps`` at ``object_pose``; one-shot form of :class:`GraspMap` (see there for arguments).

    Example:
        >>> gm = grasp_matrix(
        ...     [
        ...         Grasp(0, pin.SE3(np.eye(3), np.array([0, -0.2, 0]))),
        ...         Grasp(1, pin.SE3(np.eye(3), np.array([0, 0.2, 0]))),
        ...     ],
        ...     pin.SE3.Identity(),
        ... )
        >>> gm.G.shape
        (6, 12)
    """
    return GraspMap(grasps, task=task, weights=weights, on_rank_deficient=on_rank_deficient).update(object_pose, S)
