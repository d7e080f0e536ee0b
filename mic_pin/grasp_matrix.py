"""The grasp matrix G (13c) by grasp type, its weighted pseudo-inverse G# (18) and the null-space projector.

The end-effector wrenches F_e stack, grasp after grasp, the *components* each grasp can transmit, in that grasp's
frame: six (f, n) for a rigid grasp (or a compliant one with rotational stiffness), three forces for a pivot
(or a force-only compliant grasp). With the wrench basis B_i (:attr:`mic_pin.grasp.Grasp.wrench_basis`), the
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
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pinocchio as pin

from mic_pin.exceptions import InvalidInputError, RankDeficientGraspError
from mic_pin.grasp import Grasp
from mic_pin.payload import OBJECT_TASKS, TASK_ROWS, ObjectTask
from mic_pin.validation import as_spd

__all__ = ["GraspMap", "GraspMatrix", "RankPolicy", "grasp_matrix"]

RankPolicy = Literal["raise", "flag"]

_AXIS_NAMES = ("x", "y", "z", "rx", "ry", "rz")


def _grasp_components(grasp: Grasp, task: str) -> np.ndarray:
    """Indices (into the grasp-frame 6-vector (f, n)) of the components the grasp transmits for this task."""
    if task == "full":
        return np.arange(6) if grasp.transmits_torque else np.arange(3)
    return np.array([0, 1, 5]) if grasp.transmits_torque else np.array([0, 1])


@dataclass
class GraspMatrix:
    """G at one object pose, with its weighted pseudo-inverse applied by Cholesky solves.

    Attributes:
        G: The grasp matrix, shape (m, k) with m the object task rows (6 or 3) and k the stacked grasp components.
        slices: Per grasp, its columns of G (and entries of F_e).
        bases: Per grasp, the world-aligned wrench basis at the grasp point: (6, k_i) matrix R_i B_i, so that the
            wrench grasp i applies on the object is ``bases[i] @ F_e[slices[i]]`` (f, n) at the grasp point.
        lever_arms: Per grasp, r_i from the CoM to the grasp point, world frame [m], (3,).
        W_inv: Inverse task weighting W^-1, (k, k).
        rank: Numerical rank of G W^-1/2.
        singular_values: Singular values of G W^-1/2 (computed only when rank deficient, else None).
        rank_deficient: True when rank < m (only possible with ``on_rank_deficient="flag"``).
        uncontrollable: Columns spanning the object-wrench directions G cannot produce (m, m - rank); empty when
            full rank. Row names are :attr:`row_names`.
        row_names: Names of the task rows ("x", "y", "z", "rx", "ry", "rz" or the planar subset).
    """

    G: np.ndarray
    slices: list[slice]
    bases: list[np.ndarray]
    lever_arms: list[np.ndarray]
    W_inv: np.ndarray
    rank: int
    rank_deficient: bool
    uncontrollable: np.ndarray
    row_names: tuple[str, ...]
    singular_values: np.ndarray | None = None
    _chol: np.ndarray | None = field(default=None, repr=False)
    _pinv: np.ndarray | None = field(default=None, repr=False)

    @property
    def rows(self) -> int:
        """Number of object task rows m."""
        return int(self.G.shape[0])

    @property
    def cols(self) -> int:
        """Number of stacked grasp components k."""
        return int(self.G.shape[1])

    def solve(self, wrench: np.ndarray) -> np.ndarray:
        """G# w: the weighted minimum-norm F_e with G F_e = w (least squares when rank deficient).

        Args:
            wrench: Object wrench in the task rows and coordinates of G, (m,).
        """
        if self._chol is not None:
            L = self._chol
            y = np.linalg.solve(L.T, np.linalg.solve(L, wrench))
            return self.W_inv @ (self.G.T @ y)
        return self.pinv @ wrench

    @property
    def pinv(self) -> np.ndarray:
        """G# (18), (k, m). Computed once on first use."""
        if self._pinv is None:
            if self._chol is not None:
                L = self._chol
                A = self.G @ self.W_inv
                self._pinv = np.linalg.solve(L.T, np.linalg.solve(L, A)).T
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
        return f - self.solve(self.G @ f)

    def wrench_on_object(self, f_e: np.ndarray) -> np.ndarray:
        """G F_e: the total object wrench (task rows, G's coordinates)."""
        return self.G @ f_e

    def grasp_wrenches(self, f_e: np.ndarray) -> list[np.ndarray]:
        """Per grasp, the wrench (f, n) [N, N m] it applies on the object at its grasp point, world-aligned."""
        return [B @ f_e[s] for B, s in zip(self.bases, self.slices)]


def _world_basis(grasp: Grasp, R_obj: np.ndarray, comps: np.ndarray, task: str) -> np.ndarray:
    R = R_obj @ grasp.placement.rotation
    B6 = np.zeros((6, 6))
    B6[:3, :3] = R
    B6[3:, 3:] = R
    if task == "planar":
        # in-plane components of the grasp frame (its z axis is the plane normal): f_x, f_y, n_z
        B6 = np.zeros((6, 6))
        c, s = R[0, 0], R[1, 0]
        B6[:2, :2] = np.array([[c, -s], [s, c]])
        B6[5, 5] = 1.0
    return B6[:, comps]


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
            raise InvalidInputError(f"unknown object task {task!r}; valid: {', '.join(OBJECT_TASKS)}",
                                    name="task", value=task)
        if on_rank_deficient not in ("raise", "flag"):
            raise InvalidInputError("on_rank_deficient must be 'raise' or 'flag'", name="on_rank_deficient",
                                    value=on_rank_deficient)
        grasps = list(grasps)
        if not grasps or not all(isinstance(g, Grasp) for g in grasps):
            raise InvalidInputError("grasps must be a non-empty sequence of mic_pin.grasp.Grasp", name="grasps",
                                    value=grasps)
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
        self._p_body = [np.asarray(g.placement.translation, dtype=float).copy() for g in grasps]

    def update(self, object_pose: pin.SE3, S: np.ndarray | None = None) -> GraspMatrix:
        """G at ``object_pose`` (CoM frame in the world).

        Args:
            object_pose: Object CoM frame in the world.
            S: Euler-rate Jacobian (world); when given, the angular rows are premultiplied by S^T.

        Raises:
            RankDeficientGraspError: G has rank < m and ``on_rank_deficient == "raise"``.
        """
        R = object_pose.rotation
        G = np.zeros((self.m, self.k))
        bases: list[np.ndarray] = []
        levers: list[np.ndarray] = []
        planar = self.task == "planar"
        for g, comps, sl, pb in zip(self.grasps, self.components, self.slices, self._p_body):
            r = R @ pb
            B = _world_basis(g, R, comps, self.task)
            bases.append(B)
            levers.append(r)
            f = B[:3]
            n = B[3:] + np.array([r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]])
            if S is not None:
                n = S.T @ n
            if planar:
                G[0, sl] = f[0]
                G[1, sl] = f[1]
                G[2, sl] = n[2]
            else:
                G[:3, sl] = f
                G[3:, sl] = n
        return self._finish(G, bases, levers)

    def _finish(self, G: np.ndarray, bases: list[np.ndarray], levers: list[np.ndarray]) -> GraspMatrix:
        A = G @ G.T if self._unit_weights else G @ self.W_inv @ G.T
        scale = max(float(np.max(np.diag(A))), 1e-300)
        chol: np.ndarray | None
        try:
            chol = np.linalg.cholesky(A)
            ok = float(np.min(np.diag(chol))) ** 2 > self.rank_tol * scale
        except np.linalg.LinAlgError:
            chol, ok = None, False
        if ok:
            return GraspMatrix(G=G, slices=self.slices, bases=bases, lever_arms=levers, W_inv=self.W_inv,
                               rank=self.m, rank_deficient=False, uncontrollable=np.zeros((self.m, 0)),
                               row_names=self.row_names, _chol=chol)
        Wh = np.linalg.cholesky(self.W_inv)
        U, sv, _ = np.linalg.svd(G @ Wh)
        sv_full = np.zeros(self.m)
        sv_full[: sv.shape[0]] = sv
        tol = np.sqrt(self.rank_tol) * max(float(sv_full[0]), 1e-300)
        rank = int(np.sum(sv_full > tol))
        unc = U[:, rank:]
        if self.on_rank_deficient == "raise":
            raise RankDeficientGraspError(rank, self.m, _describe(unc, self.row_names), singular_values=sv_full)
        return GraspMatrix(G=G, slices=self.slices, bases=bases, lever_arms=levers, W_inv=self.W_inv, rank=rank,
                           rank_deficient=True, uncontrollable=unc, row_names=self.row_names,
                           singular_values=sv_full, _chol=None)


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
        >>> gm = grasp_matrix([Grasp(0, pin.SE3(np.eye(3), np.array([0, -0.2, 0]))),
        ...                    Grasp(1, pin.SE3(np.eye(3), np.array([0, 0.2, 0])))], pin.SE3.Identity())
        >>> gm.G.shape
        (6, 12)
    """
    return GraspMap(grasps, task=task, weights=weights, on_rank_deficient=on_rank_deficient).update(object_pose, S)
