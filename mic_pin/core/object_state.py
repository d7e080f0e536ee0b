r"""The object's pose and twist from the arms' kinematics and the grasps (a real robot does not measure the object).

With **rigid** grasps the EE frame of arm i is welded to its grasp frame, :math:`{}^oM_{e_i} = {}^oM_o\,{}^oM_{g_i}`
(``Grasp.placement`` is :math:`{}^oM_{g_i}`, the grasp frame in the object's CoM frame), so each arm alone gives
the object pose :math:`{}^oM_o^{(i)} = {}^oM_{e_i}\,({}^oM_{g_i})^{-1}` and its twist at the CoM,
:math:`\omega = \omega_{e_i}`, :math:`v_G = v_{e_i} + \omega \times (p_G - p_{e_i})` (world-aligned). Several arms
are **fused**: the pose by the weighted mean on SE3 (:func:`mean_se3`: the fixed point of
:math:`M \leftarrow M \exp_6(\sum_i w_i \log_6(M^{-1} M_i) / \sum_i w_i)`, the Karcher mean of the left-invariant
metric, started at the first arm's estimate), the twists by their weighted average. The spread of the per-arm
estimates about the mean is reported (a slipping grasp or a wrong grasp placement shows there).

With **pivot** grasps only the grasp points are known: :math:`p_{e_i} = p_G + R c_i`. The position follows from
the points given the rotation (``rotation=...``, e.g. from a marker or an IMU):
:math:`p_G = \frac{1}{n}\sum_i (p_{e_i} - R c_i)`; without it, from three or more non-collinear points by the
Kabsch fit. The twist is the least-squares (minimum-norm) solution of :math:`v_{e_i} = v_G + \omega \times R c_i`
(with two pivots the spin about their line is not observable and is returned as zero).

Compliant grasps do not fix the object to the EE: their object state must be measured.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin

from mic_pin.core.grasp import Grasp
from mic_pin.core.measurement_check import check_pose
from mic_pin.core.robots import Robot
from mic_pin.exceptions import InvalidInputError, ShapeError, SingularityError
from mic_pin.validation import as_vector

__all__ = [
    "EEState",
    "ObjectState",
    "ee_states",
    "mean_se3",
    "object_state_from_arms",
    "object_state_from_ee",
]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class EEState(NamedTuple):
    """One end-effector's placement and twist.

    Attributes:
        placement: EE frame in the world.
        twist: (v, ω) [m/s, rad/s] of the EE origin, world-aligned (LWA).
    """

    placement: pin.SE3
    twist: np.ndarray


class ObjectState(NamedTuple):
    """The object state inferred from the arms.

    Attributes:
        pose: The object CoM frame in the world.
        twist: (v_G, ω) [m/s, rad/s], world-aligned at the CoM (the controllers' ``object_twist``).
        position_spread: Largest distance of one arm's position estimate from the fused one [m] (0 for one arm).
        rotation_spread: Largest angle of one arm's orientation estimate from the fused one [rad] (0 for pivots).
    """

    pose: pin.SE3
    twist: np.ndarray
    position_spread: float
    rotation_spread: float


def ee_states(robots: Sequence[Robot], q: Sequence[Any], v: Sequence[Any]) -> list[EEState]:
    """Per arm, the EE placement and LWA twist by forward kinematics (one ``pin.Data`` per call).

    Args:
        robots: The arms (their base placements apply; ``ee_frame_id`` is the EE frame, e.g. the TCP).
        q: Per arm, joint positions [rad].
        v: Per arm, joint velocities [rad/s].

    Raises:
        ShapeError: wrong number of arms or vector sizes.
        NonFiniteError: NaN or inf entries.
    """
    if not (len(q) == len(v) == len(robots)):
        raise ShapeError("q / v (one per arm)", (len(robots),), (len(q), len(v)))
    out = []
    for i, robot in enumerate(robots):
        qi = as_vector(q[i], robot.model.nq, f"q[{i}]")
        vi = as_vector(v[i], robot.model.nv, f"v[{i}]")
        data = robot.model.createData()
        pin.forwardKinematics(robot.model, data, qi, vi)
        M = pin.updateFramePlacement(robot.model, data, robot.ee_frame_id)
        tw = pin.getFrameVelocity(robot.model, data, robot.ee_frame_id, _LWA).vector
        out.append(EEState(pin.SE3(M), np.array(tw)))
    return out


def mean_se3(
    poses: Sequence[pin.SE3],
    weights: Sequence[float] | np.ndarray | None = None,
    *,
    tol: float = 1e-12,
    max_iter: int = 50,
) -> pin.SE3:
    r"""The weighted mean of poses on SE3 (Karcher mean: :math:`\sum_i w_i \log_6(M^{-1} M_i) = 0`).

    Args:
        poses: The poses (at least one).
        weights: Non-negative weights with a positive sum (default: equal).
        tol: Stop when the update's norm is below this.
        max_iter: Iteration cap.

    Raises:
        InvalidInputError: no poses, or weights of the wrong length, negative or summing to zero.
    """
    if len(poses) == 0:
        raise InvalidInputError("mean_se3 needs at least one pose", name="poses", value=poses)
    w = _weights(weights, len(poses))
    M = pin.SE3(check_pose(poses[0], "poses[0]"))
    for _ in range(max_iter):
        step = np.zeros(6)
        for wi, P in zip(w, poses):
            step += wi * pin.log6(M.actInv(check_pose(P, "poses"))).vector
        M = M * pin.exp6(step)
        if float(np.linalg.norm(step)) < tol:
            break
    return M


def _weights(weights: Sequence[float] | np.ndarray | None, n: int) -> np.ndarray:
    if weights is None:
        return np.full(n, 1.0 / n)
    w = as_vector(weights, n, "weights")
    if np.any(w < 0) or float(w.sum()) <= 0:
        raise InvalidInputError(f"weights must be >= 0 with a positive sum, got {w}", name="weights", value=w)
    return w / w.sum()


def object_state_from_ee(
    ees: Sequence[EEState],
    grasps: Sequence[Grasp],
    *,
    weights: Sequence[float] | np.ndarray | None = None,
    rotation: Any | None = None,
) -> ObjectState:
    """The object pose and CoM twist from the EE states and the grasps (see the module docstring).

    Rigid grasps are used when there are any (fused by :func:`mean_se3`); otherwise the pivots.

    Args:
        ees: Per arm (in the order of ``grasps[i].arm``), its EE placement and LWA twist.
        grasps: The grasps (placements in the object's CoM frame).
        weights: Per grasp, the weight of its estimate (default: equal).
        rotation: Pivots only: the object rotation (3, 3) when known; otherwise three or more pivots fix it.

    Raises:
        InvalidInputError: a compliant grasp (its object state must be measured), a grasp naming an arm not in
            ``ees``, or bad weights.
        SingularityError: pivots without ``rotation`` whose points do not fix the rotation (fewer than three or
            collinear).
    """
    if len(grasps) == 0:
        raise InvalidInputError("object_state_from_ee needs at least one grasp", name="grasps")
    for g in grasps:
        if g.kind == "compliant":
            raise InvalidInputError(
                f"grasp of arm {g.arm} is compliant: the EE does not fix the object; measure its state",
                name="grasps",
                value=g.kind,
            )
        if g.arm >= len(ees):
            raise InvalidInputError(f"grasp names arm {g.arm}, only {len(ees)} EE states given", name="grasps")
    w = _weights(weights, len(grasps))
    rigid = [i for i, g in enumerate(grasps) if g.kind == "rigid"]
    if rigid:
        return _from_rigid([grasps[i] for i in rigid], ees, w[rigid] / w[rigid].sum())
    return _from_pivots(grasps, ees, w, rotation)


def _from_rigid(grasps: Sequence[Grasp], ees: Sequence[EEState], w: np.ndarray) -> ObjectState:
    estimates = [check_pose(ees[g.arm].placement, f"ees[{g.arm}].placement") * g.placement.inverse() for g in grasps]
    M = mean_se3(estimates, w)
    p = np.asarray(M.translation)
    twist = np.zeros(6)
    for wi, g in zip(w, grasps):
        e = ees[g.arm]
        tw = as_vector(e.twist, 6, f"ees[{g.arm}].twist")
        omega = tw[3:]
        twist += wi * np.concatenate([tw[:3] + np.cross(omega, p - e.placement.translation), omega])
    dp = max(float(np.linalg.norm(E.translation - p)) for E in estimates)
    dr = max(float(np.linalg.norm(pin.log3(M.rotation.T @ E.rotation))) for E in estimates)
    return ObjectState(M, twist, dp, dr)


def _from_pivots(grasps: Sequence[Grasp], ees: Sequence[EEState], w: np.ndarray, rotation: Any | None) -> ObjectState:
    pts = np.array([np.asarray(check_pose(ees[g.arm].placement, "ees").translation) for g in grasps])
    body = np.array([np.asarray(g.placement.translation) for g in grasps])
    if rotation is not None:
        R = np.array(check_pose(pin.SE3(np.asarray(rotation, dtype=float), np.zeros(3)), "rotation").rotation)
    else:
        R = _kabsch(body, pts, w)
    p = w @ (pts - body @ R.T)
    levers = body @ R.T
    # v_ei = v_G + ω × r_i = v_G - [r_i]x ω, stacked, least squares (minimum norm), weighted by sqrt(w_i)
    A = np.zeros((3 * len(grasps), 6))
    b = np.zeros(3 * len(grasps))
    for k, (g, r) in enumerate(zip(grasps, levers)):
        s = np.sqrt(w[k])
        A[3 * k : 3 * k + 3, :3] = s * np.eye(3)
        A[3 * k : 3 * k + 3, 3:] = -s * pin.skew(r)
        b[3 * k : 3 * k + 3] = s * as_vector(ees[g.arm].twist, 6, f"ees[{g.arm}].twist")[:3]
    twist = np.linalg.lstsq(A, b, rcond=1e-10)[0]
    dp = max(float(np.linalg.norm(x - p)) for x in pts - levers)
    return ObjectState(pin.SE3(R, p), twist, dp, 0.0)


def _kabsch(body: np.ndarray, pts: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The rotation R minimising Σ w_i ||(p_i - p̄) - R (c_i - c̄)||² (weighted Kabsch)."""
    if body.shape[0] < 3:
        raise SingularityError(
            f"{body.shape[0]} pivot(s) do not fix the object rotation: pass rotation=... (e.g. from a marker)"
        )
    cb, cp = w @ body, w @ pts
    H = ((body - cb) * w[:, None]).T @ (pts - cp)
    U, S, Vt = np.linalg.svd(H)
    if S[1] < 1e-9 * max(S[0], 1e-300):
        raise SingularityError("collinear pivots do not fix the object rotation: pass rotation=...")
    D = np.diag([1.0, 1.0, float(np.sign(np.linalg.det(Vt.T @ U.T)))])
    return np.asarray(Vt.T @ D @ U.T)


def object_state_from_arms(
    robots: Sequence[Robot],
    q: Sequence[Any],
    v: Sequence[Any],
    grasps: Sequence[Grasp],
    *,
    weights: Sequence[float] | np.ndarray | None = None,
    rotation: Any | None = None,
) -> ObjectState:
    """:func:`object_state_from_ee` on the arms' forward kinematics (:func:`ee_states`)."""
    return object_state_from_ee(ee_states(robots, q, v), grasps, weights=weights, rotation=rotation)
