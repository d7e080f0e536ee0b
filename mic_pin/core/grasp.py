"""Grasp descriptions: where and how an end-effector holds the object.

A grasp ties arm ``arm``'s end-effector frame to a grasp frame fixed on the object, given by ``placement``
(the grasp frame in the object's CoM body frame). Kinds:

- ``"rigid"``: the EE frame is welded to the grasp frame; a full wrench (f, n) passes.
- ``"pivot"``: a point joint at the grasp frame origin; force passes, no torque (the paper's Example 2).
- ``"compliant"``: a spring-damper between the EE frame and the grasp frame (the paper's Remote Centre
  Compliance): translational stiffness/damping and optional rotational ones; force (and torque, when the
  rotational stiffness is non-zero) passes. ``free_length`` is the spring's rest offset of the EE frame
  origin from the grasp frame origin, in the grasp frame [m].
"""

from __future__ import annotations

import operator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import pinocchio as pin

from mic_pin.core.measurement_check import check_pose
from mic_pin.exceptions import InvalidInputError
from mic_pin.validation import as_real, as_vector

if TYPE_CHECKING:
    from mic_pin.core.payload import Payload, Shape

__all__ = ["FACES", "GRASP_KINDS", "Grasp", "GraspKind", "face_grasp", "face_placement"]

GraspKind = Literal["rigid", "pivot", "compliant"]
GRASP_KINDS: tuple[str, ...] = ("rigid", "pivot", "compliant")


@dataclass(frozen=True)
class Grasp:
    """One arm's grasp on the object.

    Attributes:
        arm: Index of the arm in the scene.
        placement: Grasp frame in the object's CoM frame.
        kind: ``"rigid"``, ``"pivot"`` or ``"compliant"``.
        stiffness: Compliant only: (k_x, k_y, k_z) [N/m] or (k_x, k_y, k_z, k_rx, k_ry, k_rz)
            [N/m, N m/rad], in the grasp frame.
        damping: Compliant only: same layout [N s/m, N m s/rad].
        free_length: Compliant only: rest offset of the EE origin from the grasp origin, grasp frame [m].

    Raises:
        InvalidInputError: unknown kind, an arm that is not an integer >= 0, a placement that is not an SE3 with an
            orthonormal rotation (:func:`mic_pin.core.measurement_check.check_pose`), entries that are not real
            numbers, negative stiffness or damping, or a compliant grasp without stiffness.
        NonFiniteError: NaN or inf in the placement or the spring parameters.
    """

    arm: int
    placement: pin.SE3 = field(default_factory=pin.SE3.Identity)
    kind: GraspKind = "rigid"
    stiffness: np.ndarray = field(default_factory=lambda: np.zeros(6))
    damping: np.ndarray = field(default_factory=lambda: np.zeros(6))
    free_length: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        if self.kind not in GRASP_KINDS:
            raise InvalidInputError(
                f"unknown grasp kind {self.kind!r}; valid: {', '.join(GRASP_KINDS)}", name="kind", value=self.kind
            )
        if not isinstance(self.placement, pin.SE3):
            raise InvalidInputError("Grasp.placement must be a pinocchio.SE3", name="placement", value=self.placement)
        check_pose(self.placement, "Grasp.placement")
        try:
            arm = operator.index(self.arm)
        except TypeError as e:
            raise InvalidInputError(
                f"Grasp.arm must be an integer, got {self.arm!r}", name="arm", value=self.arm
            ) from e
        if arm < 0 or isinstance(self.arm, bool):
            raise InvalidInputError(f"Grasp.arm must be >= 0, got {self.arm}", name="arm", value=self.arm)
        k = _six(self.stiffness, "Grasp.stiffness")
        d = _six(self.damping, "Grasp.damping")
        object.__setattr__(self, "stiffness", k)
        object.__setattr__(self, "damping", d)
        object.__setattr__(self, "free_length", as_vector(self.free_length, 3, "Grasp.free_length"))
        if self.kind == "compliant" and not np.any(k[:3] > 0):
            raise InvalidInputError(
                "a compliant grasp needs a positive translational stiffness", name="stiffness", value=k
            )

    @property
    def transmits_torque(self) -> bool:
        """Whether a torque passes through the grasp."""
        return self.kind == "rigid" or (self.kind == "compliant" and bool(np.any(self.stiffness[3:] > 0)))

    @property
    def wrench_basis(self) -> np.ndarray:
        """B_i: columns span the wrenches (f, n) the grasp can transmit, in its frame: I6 or [I3; 0]."""
        return np.eye(6) if self.transmits_torque else np.vstack([np.eye(3), np.zeros((3, 3))])


def _six(value: object, name: str) -> np.ndarray:
    v = np.atleast_1d(as_real(value, name))
    if v.shape == (3,):
        v = np.concatenate([v, np.zeros(3)])
    v = as_vector(v, 6, name)
    if np.any(v < 0):
        raise InvalidInputError(f"{name} must be >= 0, got {v}", name=name, value=v)
    return v


#: The faces :func:`face_grasp` knows: the outward normal of each, in the object frame.
FACES: dict[str, tuple[float, float, float]] = {
    "+x": (1.0, 0.0, 0.0),
    "-x": (-1.0, 0.0, 0.0),
    "+y": (0.0, 1.0, 0.0),
    "-y": (0.0, -1.0, 0.0),
    "+z": (0.0, 0.0, 1.0),
    "-z": (0.0, 0.0, -1.0),
}


def _unit(v: Any, name: str) -> np.ndarray:
    a = as_vector(v, 3, name)
    n = float(np.linalg.norm(a))
    if n < 1e-9:
        raise InvalidInputError(f"{name} must be a non-zero 3-vector, got {a}", name=name, value=a)
    return a / n


def _perpendicular(v: np.ndarray, to: np.ndarray, name: str) -> np.ndarray:
    """``v`` made perpendicular to the unit vector ``to`` and normalised; fails when ``v`` is (nearly) parallel."""
    w = v - float(v @ to) * to
    n = float(np.linalg.norm(w))
    if n < 1e-6:
        raise InvalidInputError(f"{name} {v} is parallel to {to}: give a direction across it", name=name, value=v)
    return w / n


def _first_across(axis: np.ndarray) -> np.ndarray:
    """The first of +x, +y, +z not parallel to ``axis``, made perpendicular to it."""
    for e in np.eye(3):
        if abs(float(e @ axis)) < 1 - 1e-6:
            return _perpendicular(e, axis, "axis")
    raise AssertionError("unreachable")  # pragma: no cover


def face_placement(
    shape: Shape | Payload,
    face: str,
    *,
    approach_axis: Any = (0.0, 0.0, 1.0),
    side_axis: Any = None,
    toward: Any = None,
    offset: Any = (0.0, 0.0),
    standoff: float = 0.0,
) -> pin.SE3:
    """The grasp frame (object frame) that puts an EE on ``face``, its approach axis along the inward normal.

    The EE frame, welded to the returned frame, has its ``approach_axis`` (EE frame, e.g. ``robot.approach_axis``)
    pointing into the object along the face's inward normal, and its ``side_axis`` (EE frame, across the approach;
    default the first of its x, y, z axes across it) along ``toward`` (object frame, across the normal; default the
    first of the object's +x, +y, +z across it). The origin is the face centre (a box's face, a cylinder's cap or the
    point of its side at radius along ``face``), moved by ``offset`` (u, v) [m] along the face's two tangent axes
    (the object axes other than the normal, in x, y, z order) and ``standoff`` [m] out along the normal.

    Args:
        shape: A :class:`~mic_pin.core.payload.Box` or :class:`~mic_pin.core.payload.Cylinder` (axis z), or a
            payload with one.
        face: One of :data:`FACES` (``"+x"``, ..., ``"-z"``).
        approach_axis: The EE's approach axis, EE frame (a unit vector, or anything with ``approach_axis``).
        side_axis: An EE axis across the approach that ``toward`` fixes.
        toward: Object-frame direction for ``side_axis``.
        offset: Shift (u, v) [m] within the face.
        standoff: Shift [m] out of the face along its normal (0: on the surface).

    Raises:
        InvalidInputError: unknown face, no shape, a side axis or ``toward`` parallel to the approach or normal, a
            shift off a cylinder's curved side, or an offset beyond the face.
    """
    from mic_pin.core.payload import Box, Cylinder

    if face not in FACES:
        raise InvalidInputError(f"unknown face {face!r}; valid: {', '.join(FACES)}", name="face", value=face)
    geom = getattr(shape, "shape", shape)
    if not isinstance(geom, (Box, Cylinder)):
        raise InvalidInputError(
            "face_grasp needs a Box or Cylinder shape (or a payload with one)", name="shape", value=shape
        )
    n = np.array(FACES[face])
    k = int(np.flatnonzero(n)[0])
    tangents = [i for i in range(3) if i != k]
    uv = as_vector(offset, 2, "offset")
    if isinstance(geom, Box):
        half = 0.5 * geom.size
        if np.any(np.abs(uv) > half[tangents] + 1e-12):
            raise InvalidInputError(
                f"offset {uv} leaves the {face} face (half sizes {half[tangents]})", name="offset", value=uv
            )
        depth = half[k]
    else:
        if k == 2:
            depth = 0.5 * geom.length
            if float(np.linalg.norm(uv)) > geom.radius + 1e-12:
                raise InvalidInputError(
                    f"offset {uv} leaves the cylinder's cap (radius {geom.radius})", name="offset", value=uv
                )
        else:
            depth = geom.radius
            if abs(uv[0]) > 0 or abs(uv[1]) > 0.5 * geom.length + 1e-12:
                raise InvalidInputError(
                    f"offset {uv} leaves the cylinder's side: only a shift along its axis (v, |v| <= "
                    f"{0.5 * geom.length}) stays on it",
                    name="offset",
                    value=uv,
                )
    p = (depth + float(as_real(standoff, "standoff"))) * n
    p[tangents[0]] += uv[0]
    p[tangents[1]] += uv[1]
    a_ee = _unit(getattr(approach_axis, "approach_axis", approach_axis), "approach_axis")
    s_ee = (
        _first_across(a_ee) if side_axis is None else _perpendicular(_unit(side_axis, "side_axis"), a_ee, "side_axis")
    )
    t_obj = _first_across(n) if toward is None else _perpendicular(_unit(toward, "toward"), n, "toward")
    B_ee = np.column_stack([s_ee, a_ee, np.cross(s_ee, a_ee)])
    B_obj = np.column_stack([t_obj, -n, np.cross(t_obj, -n)])
    return pin.SE3(B_obj @ B_ee.T, p)


def face_grasp(
    arm: int,
    shape: Shape | Payload,
    face: str,
    *,
    approach_axis: Any = (0.0, 0.0, 1.0),
    side_axis: Any = None,
    toward: Any = None,
    offset: Any = (0.0, 0.0),
    standoff: float = 0.0,
    kind: GraspKind = "rigid",
    **spring: Any,
) -> Grasp:
    """Arm ``arm`` grasps ``face`` of the object, approaching along its EE's approach axis.

    The placement is :func:`face_placement`'s; ``kind`` and the compliant grasp's ``stiffness``, ``damping``,
    ``free_length`` (``spring``) are :class:`Grasp`'s.

    Example:
        >>> robot = load_robot("ur5")
        >>> g = face_grasp(0, Payload.box(1.0, (0.2, 0.2, 0.2)), "-y", approach_axis=robot.approach_axis)
        >>> g.placement.translation  # the centre of the -y face
        array([ 0. , -0.1,  0. ])
    """
    placement = face_placement(
        shape, face, approach_axis=approach_axis, side_axis=side_axis, toward=toward, offset=offset, standoff=standoff
    )
    return Grasp(arm=arm, placement=placement, kind=kind, **spring)
