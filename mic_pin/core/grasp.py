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
from typing import Literal

import numpy as np
import pinocchio as pin

from mic_pin.core.measurement_check import check_pose
from mic_pin.exceptions import InvalidInputError
from mic_pin.validation import as_real, as_vector

__all__ = ["GRASP_KINDS", "Grasp", "GraspKind"]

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
