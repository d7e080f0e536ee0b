r"""Frame conversions for measurements: wrenches, twists and quaternions between the conventions users meet.

mic-pin's controllers take wrenches and twists **linear first** and, unless stated, **world-aligned at a point**
(Pinocchio's ``LOCAL_WORLD_ALIGNED``, LWA): a wrench (f, n) [N, N m] about a point with world axes, a twist
(v, ω) [m/s, rad/s] of a point with world axes. Drivers, F/T sensors and other simulators report something else:

- **LOCAL**: the quantity at the frame origin, in the frame's own axes (an F/T sensor's reading; MuJoCo's
  ``mj_objectVelocity(..., flg_local=1)``).
- **WORLD**: Pinocchio's spatial quantity: at the world origin, world axes (``pin.ReferenceFrame.WORLD``).
- **MuJoCo's free joint** ``qvel``: linear velocity of the body origin in world axes, angular velocity in the
  body's local axes; ``mj_objectVelocity`` and ``cfrc_ext`` put the **rotation first**; MuJoCo's quaternions are
  (w, x, y, z), Pinocchio's ``coeffs()`` and :class:`mic_pin.sim.SimResult` store (x, y, z, w).

For a frame with placement :math:`{}^oM_f = (R, p)` in the world:

.. math::
    \text{twist: } v_{LWA} = R v_L, \; \omega_{LWA} = R \omega_L, \qquad
    v_{W} = v_{LWA} - \omega \times p \;(\text{velocity of the point at the world origin}), \\
    \text{wrench: } f_{LWA} = R f_L, \; n_{LWA} = R n_L, \qquad n_{W} = n_{LWA} + p \times f
    \;(\text{moment about the world origin}).

These are Pinocchio's ``Motion.se3Action`` / ``Force.se3Action`` (the dual action), written as plain numpy on
(6,) or (k, 6) arrays; the tests check them against Pinocchio. No function here needs MuJoCo.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
import pinocchio as pin

from mic_pin.core.measurement_check import check_pose
from mic_pin.exceptions import InvalidInputError, NonFiniteError, ShapeError
from mic_pin.validation import as_real, as_vector

__all__ = [
    "FRAME_CONVENTIONS",
    "FrameConvention",
    "convert_twist",
    "convert_wrench",
    "pose_from_position_quaternion",
    "pose_to_position_quaternion",
    "quat_wxyz_to_xyzw",
    "quat_xyzw_to_wxyz",
    "rotate_wrench",
    "transform_wrench",
    "twist_from_mj_object_velocity",
    "twist_from_mujoco_freejoint",
    "twist_to_mujoco_freejoint",
    "wrench_from_rotation_first",
]

#: A frame convention of a twist or a wrench (see the module docstring).
FrameConvention = Literal["LOCAL", "LOCAL_WORLD_ALIGNED", "WORLD"]
FRAME_CONVENTIONS: tuple[str, ...] = ("LOCAL", "LOCAL_WORLD_ALIGNED", "WORLD")
QuaternionOrder = Literal["wxyz", "xyzw"]


def _six(value: Any, name: str) -> np.ndarray:
    """(6,) or (k, 6) finite float array (a copy)."""
    arr = np.array(as_real(value, name), dtype=float)
    if arr.ndim not in (1, 2) or arr.shape[-1] != 6:
        raise ShapeError(name, (6,), tuple(arr.shape))
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(name, arr)
    return arr


def _rotation(value: Any, name: str) -> np.ndarray:
    """A rotation matrix from a (3, 3) array or the rotation of an SE3 (checked orthonormal, det +1)."""
    if isinstance(value, pin.SE3):
        return np.array(check_pose(value, name).rotation)
    R = np.array(as_real(value, name), dtype=float)
    if R.shape != (3, 3):
        raise ShapeError(name, (3, 3), tuple(R.shape))
    return np.array(check_pose(pin.SE3(R, np.zeros(3)), name).rotation)


def _convention(value: Any, name: str) -> str:
    if isinstance(value, pin.ReferenceFrame):
        value = str(value).rsplit(".", 1)[-1]
    if value not in FRAME_CONVENTIONS:
        raise InvalidInputError(
            f"{name}: unknown frame convention {value!r}; valid: {', '.join(FRAME_CONVENTIONS)}",
            name=name,
            value=value,
        )
    return str(value)


def rotate_wrench(wrench: Any, rotation: Any) -> np.ndarray:
    r"""A wrench (or twist) (a, b) re-expressed in rotated axes, about the same point: (R a, R b).

    Args:
        wrench: (6,) or (k, 6), linear then angular (either a wrench [N, N m] or a twist [m/s, rad/s]).
        rotation: R (3, 3) or an SE3 (its rotation), mapping the source axes to the target axes.

    Returns:
        A new array of the same shape.

    Raises:
        ShapeError: not (6,)/(k, 6), or R not (3, 3).
        NonFiniteError: NaN or inf entries.
        InvalidInputError: R not a rotation (tolerance of :func:`mic_pin.core.measurement_check.check_pose`).
    """
    w = _six(wrench, "wrench")
    R = _rotation(rotation, "rotation")
    out = np.empty_like(w)
    out[..., :3] = w[..., :3] @ R.T
    out[..., 3:] = w[..., 3:] @ R.T
    return out


def transform_wrench(wrench: Any, placement: pin.SE3) -> np.ndarray:
    r"""The dual action of ``placement`` = :math:`{}^aM_b` on a wrench of frame b: the wrench in frame a.

    The wrench is about b's origin in b's axes; the result is about a's origin in a's axes (Pinocchio's
    ``Force.se3Action``):

    .. math:: f_a = R f_b, \qquad n_a = R n_b + p \times R f_b

    Args:
        wrench: (6,) or (k, 6) (f, n) [N, N m] in frame b.
        placement: :math:`{}^aM_b`, frame b in frame a.

    Returns:
        A new array of the same shape.
    """
    M = check_pose(placement, "placement")
    w = rotate_wrench(wrench, M.rotation)
    w[..., 3:] += np.cross(np.asarray(M.translation), w[..., :3])
    return w


def convert_wrench(wrench: Any, placement: pin.SE3, source: FrameConvention, target: FrameConvention) -> np.ndarray:
    """A wrench of a frame with world placement ``placement`` from one convention to another.

    Args:
        wrench: (6,) or (k, 6) (f, n) [N, N m] in the ``source`` convention.
        placement: The frame in the world, :math:`{}^oM_f`.
        source: ``"LOCAL"`` (about the frame origin, frame axes), ``"LOCAL_WORLD_ALIGNED"`` (about the frame
            origin, world axes) or ``"WORLD"`` (about the world origin, world axes); a ``pin.ReferenceFrame``
            is accepted too.
        target: Same choices.

    Returns:
        The wrench in the ``target`` convention (a new array).

    Raises:
        InvalidInputError: unknown convention or a placement that is not an SE3 with a rotation.
    """
    src, tgt = _convention(source, "source"), _convention(target, "target")
    M = check_pose(placement, "placement")
    w = _six(wrench, "wrench")
    p = np.asarray(M.translation)
    if src == "LOCAL":  # -> LWA
        w = rotate_wrench(w, M.rotation)
    elif src == "WORLD":
        w[..., 3:] -= np.cross(p, w[..., :3])
    if tgt == "LOCAL":
        return rotate_wrench(w, M.rotation.T)
    if tgt == "WORLD":
        w[..., 3:] += np.cross(p, w[..., :3])
    return w


def convert_twist(twist: Any, placement: pin.SE3, source: FrameConvention, target: FrameConvention) -> np.ndarray:
    r"""A twist (v, ω) of a frame with world placement ``placement`` from one convention to another.

    ``LOCAL``: velocity of the frame origin and ω in the frame's axes; ``LOCAL_WORLD_ALIGNED``: the same in world
    axes; ``WORLD``: Pinocchio's spatial velocity, :math:`v_W = v_{LWA} - \omega \times p` (the velocity of the
    body point at the world origin). As ``pin.getFrameVelocity(..., reference_frame)``.

    Args:
        twist: (6,) or (k, 6) [m/s, rad/s] in the ``source`` convention.
        placement: The frame in the world.
        source: ``"LOCAL"``, ``"LOCAL_WORLD_ALIGNED"`` or ``"WORLD"`` (or a ``pin.ReferenceFrame``).
        target: Same choices.

    Returns:
        The twist in the ``target`` convention (a new array).
    """
    src, tgt = _convention(source, "source"), _convention(target, "target")
    M = check_pose(placement, "placement")
    x = _six(twist, "twist")
    p = np.asarray(M.translation)
    if src == "LOCAL":
        x = rotate_wrench(x, M.rotation)
    elif src == "WORLD":
        x[..., :3] += np.cross(x[..., 3:], p)
    if tgt == "LOCAL":
        return rotate_wrench(x, M.rotation.T)
    if tgt == "WORLD":
        x[..., :3] -= np.cross(x[..., 3:], p)
    return x


def wrench_from_rotation_first(
    torque_force: Any, about: Any | None = None, point: Any | None = None, rotation: Any | None = None
) -> np.ndarray:
    r"""A rotation-first 6-vector (n, f) (MuJoCo's ``cfrc_ext``, ``cfrc_int``, ``mj_contactForce`` order) as (f, n).

    Optionally rotated to world axes (``rotation``: the axes it is written in, e.g. a contact frame) and moved
    from the point it is about (``about``, e.g. the body's subtree CoM ``data.subtree_com[root]``) to ``point``
    (e.g. an EE origin): :math:`n_{point} = n_{about} + (p_{about} - p_{point}) \times f`.

    Args:
        torque_force: (6,) or (k, 6) [N m, N].
        about: The point the moment is about [m] (world), or None to leave the moment where it is.
        point: The target point [m] (world); needs ``about``.
        rotation: R (3, 3) from the 6-vector's axes to world axes, or None when already world-aligned.

    Returns:
        (f, n) [N, N m], world-aligned (a new array).

    Raises:
        InvalidInputError: ``point`` given without ``about``.
    """
    nf = _six(torque_force, "torque_force")
    w = np.concatenate([nf[..., 3:], nf[..., :3]], axis=-1)
    if rotation is not None:
        w = rotate_wrench(w, rotation)
    if point is not None:
        if about is None:
            raise InvalidInputError("wrench_from_rotation_first: point needs about", name="about")
        d = as_vector(about, 3, "about") - as_vector(point, 3, "point")
        w[..., 3:] += np.cross(d, w[..., :3])
    return w


def twist_from_mujoco_freejoint(qvel: Any, rotation: Any, com_offset: Any | None = None) -> np.ndarray:
    r"""MuJoCo free-joint velocity (v world, ω local) -> the LWA twist (v, ω world) of the body origin or its CoM.

    .. math:: \omega = R\,\omega_{local}, \qquad v_G = v + \omega \times R\,c

    Args:
        qvel: The joint's 6 velocities ``data.qvel[dof:dof+6]``: linear velocity of the body frame origin in world
            axes [m/s], angular velocity in the body's axes [rad/s].
        rotation: The body's rotation R (3, 3) (e.g. from ``data.xquat`` via :func:`pose_from_position_quaternion`)
            or an SE3.
        com_offset: The CoM in the body frame [m] (``model.body_ipos``), or None for the body origin (mic-pin's
            object frame is its CoM, so a body built with its frame at the CoM needs none).

    Returns:
        (v, ω) [m/s, rad/s], world-aligned at the body origin (or at the CoM).
    """
    x = as_vector(qvel, 6, "qvel")
    R = _rotation(rotation, "rotation")
    w = R @ x[3:]
    v = x[:3].copy()
    if com_offset is not None:
        v += np.cross(w, R @ as_vector(com_offset, 3, "com_offset"))
    return np.concatenate([v, w])


def twist_to_mujoco_freejoint(twist: Any, rotation: Any) -> np.ndarray:
    """The inverse of :func:`twist_from_mujoco_freejoint` (body origin): LWA (v, ω) -> qvel (v world, ω local).

    Args:
        twist: (v, ω) [m/s, rad/s] world-aligned at the body origin.
        rotation: The body's rotation R (3, 3) or an SE3.
    """
    x = as_vector(twist, 6, "twist")
    R = _rotation(rotation, "rotation")
    return np.concatenate([x[:3], R.T @ x[3:]])


def twist_from_mj_object_velocity(res: Any, rotation: Any | None = None) -> np.ndarray:
    """``mj_objectVelocity``'s (ω, v) at the object's frame origin -> (v, ω) world-aligned.

    Args:
        res: Its 6-vector, rotation first [rad/s, m/s].
        rotation: None when it was called with ``flg_local=0`` (world axes); the object's rotation R (3, 3) or an
            SE3 when called with ``flg_local=1`` (local axes).

    Returns:
        (v, ω) [m/s, rad/s], world-aligned at the object's frame origin.
    """
    x = as_vector(res, 6, "res")
    out = np.concatenate([x[3:], x[:3]])
    return out if rotation is None else rotate_wrench(out, rotation)


def quat_wxyz_to_xyzw(quat: Any) -> np.ndarray:
    """(w, x, y, z) (MuJoCo, Eigen's constructor) -> (x, y, z, w) (Pinocchio's ``coeffs()``); (4,) or (k, 4)."""
    q = _quat(quat)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def quat_xyzw_to_wxyz(quat: Any) -> np.ndarray:
    """(x, y, z, w) -> (w, x, y, z); (4,) or (k, 4)."""
    q = _quat(quat)
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def _quat(quat: Any) -> np.ndarray:
    q = np.array(as_real(quat, "quat"), dtype=float)
    if q.ndim not in (1, 2) or q.shape[-1] != 4:
        raise ShapeError("quat", (4,), tuple(q.shape))
    if not np.all(np.isfinite(q)):
        raise NonFiniteError("quat", q)
    return q


def pose_from_position_quaternion(position: Any, quat: Any, order: QuaternionOrder = "xyzw") -> pin.SE3:
    """An SE3 from a position [m] and a unit quaternion in the given order (normalised first).

    Args:
        position: (3,) [m].
        quat: (4,), ``order`` ``"xyzw"`` (Pinocchio, SimResult's ``object_quaternion``) or ``"wxyz"`` (MuJoCo's
            ``xquat`` / ``qpos``).
        order: The quaternion's component order.

    Raises:
        InvalidInputError: unknown order or a quaternion of norm below 1e-9.
    """
    if order not in ("xyzw", "wxyz"):
        raise InvalidInputError(f"unknown quaternion order {order!r}; valid: 'xyzw', 'wxyz'", name="order", value=order)
    q = _quat(quat)
    if q.ndim != 1:
        raise ShapeError("quat", (4,), tuple(q.shape))
    xyzw = q if order == "xyzw" else quat_wxyz_to_xyzw(q)
    norm = float(np.linalg.norm(xyzw))
    if norm < 1e-9:
        raise InvalidInputError(f"quaternion of norm {norm:g} is not a rotation", name="quat", value=quat)
    x, y, z, w = xyzw / norm
    return pin.SE3(pin.Quaternion(w, x, y, z).toRotationMatrix(), as_vector(position, 3, "position"))


def pose_to_position_quaternion(pose: pin.SE3, order: QuaternionOrder = "xyzw") -> tuple[np.ndarray, np.ndarray]:
    """(position [m], unit quaternion in ``order``) of an SE3 (the inverse of :func:`pose_from_position_quaternion`)."""
    if order not in ("xyzw", "wxyz"):
        raise InvalidInputError(f"unknown quaternion order {order!r}; valid: 'xyzw', 'wxyz'", name="order", value=order)
    M = check_pose(pose, "pose")
    xyzw = np.array(pin.Quaternion(M.rotation).coeffs(), dtype=float)
    return np.array(M.translation), (xyzw if order == "xyzw" else quat_xyzw_to_wxyz(xyzw))
