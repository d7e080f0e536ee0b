"""Joint-torque limits of the arm holding one contact: the optional torque rows of the internal-force QP."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mic_pin.exceptions import InvalidInputError, ShapeError
from mic_pin.internal_forces.contacts import Contact
from mic_pin.validation import as_matrix, as_vector

__all__ = ["TorqueLimit"]


@dataclass(frozen=True, eq=False)
class TorqueLimit:
    """Joint-torque limits of the arm holding one contact: ``|J^T F_e,i + offset| <= tau_max``.

    Attributes:
        jacobian_T: (nv, dim) map from the contact's wrench coordinates (its grasp-matrix columns) to joint
            torques [N m per N, N m per N m]: the transpose of the arm's EE Jacobian (LOCAL_WORLD_ALIGNED, at the
            contact point: shift it there first if the EE frame origin is elsewhere) restricted to the contact's
            wrench basis. A (nv, 6) full ``J^T`` is accepted for a
            3-D point contact (its force columns, the first three, are used).
        offset: (nv,) torques the arm needs anyway [N m] (e.g. ``J^T Q_m`` plus bias terms of the MIC law).
        tau_max: (nv,) or scalar joint-torque limits [N m], > 0.

    Raises:
        ShapeError, NonFiniteError, InvalidInputError: bad shapes, non-finite entries, tau_max <= 0.
    """

    jacobian_T: np.ndarray
    offset: np.ndarray
    tau_max: np.ndarray | float

    def __post_init__(self) -> None:
        jt = np.asarray(self.jacobian_T, dtype=float)
        if jt.ndim != 2:
            raise ShapeError("TorqueLimit.jacobian_T", (-1, -1), tuple(jt.shape))
        nv = jt.shape[0]
        jt = as_matrix(jt, jt.shape, "TorqueLimit.jacobian_T")
        off = as_vector(self.offset, nv, "TorqueLimit.offset")
        tmax = as_vector(
            np.broadcast_to(np.asarray(self.tau_max, dtype=float), (nv,))
            if np.ndim(self.tau_max) == 0
            else self.tau_max,
            nv,
            "TorqueLimit.tau_max",
        )
        if np.any(tmax <= 0):
            raise InvalidInputError(f"TorqueLimit.tau_max must be > 0 [N m], got {tmax}", name="tau_max", value=tmax)
        object.__setattr__(self, "jacobian_T", jt)
        object.__setattr__(self, "offset", off)
        object.__setattr__(self, "tau_max", tmax)

    @property
    def nv(self) -> int:
        """Number of joints."""
        return int(self.jacobian_T.shape[0])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The bounds of the row ``J^T F_e,i``: ``(-tau_max - offset, tau_max - offset)`` [N m]."""
        return -self.tau_max - self.offset, self.tau_max - self.offset

    def for_contact(self, contact: Contact, index: int) -> np.ndarray:
        """``jacobian_T`` restricted to the contact's columns (validated)."""
        jt = self.jacobian_T
        if jt.shape[1] == contact.dim:
            return jt
        if jt.shape[1] == 6 and contact.dim == 3:
            return jt[:, :3]
        raise ShapeError(f"torque_limits[{index}].jacobian_T", (self.nv, contact.dim), tuple(jt.shape))
