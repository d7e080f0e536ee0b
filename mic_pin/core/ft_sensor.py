r"""A wrist force/torque sensor: its reading, the tool's weight and bias in it, and their calibration.

A 6-axis F/T sensor sits at a sensor frame S fixed to the arm's flange, at :math:`{}^eM_s` from the EE frame e
(``placement``). Between the sensor and the object is the tool (gripper, adapter) of mass :math:`m_t` with its CoM
at :math:`c_t` in S. The sensor reports, in S's axes about S's origin, the wrench the tool side exerts on it, plus
a constant bias b (offset drift, mounting preload). Quasi-statically (the tool's own inertia neglected: its
acceleration times its mass must be small against the forces of interest) the tool's balance gives

.. math::
    r = b + w_{grav} - w_{obj}, \qquad
    w_{grav} = \begin{pmatrix} m_t R_s^T g \\ c_t \times m_t R_s^T g \end{pmatrix}

with :math:`w_{obj}` the wrench the tool applies **on the object** (in S, about S's origin), :math:`R_s` the
sensor's world rotation and g the gravity [m/s²] in the world. :meth:`FTSensor.wrist_wrench` inverts this and
returns the controllers' quantity: the wrench on the object, world-aligned, about the EE origin.
Sensors that report the opposite sign (the wrench the sensor exerts on the tool) take ``sign=-1``.

:func:`calibrate_ft_sensor` finds :math:`m_t`, :math:`c_t` and b from readings in a few static poses without
contact (at least three orientations with gravity along distinct, non-parallel directions in S, e.g. the flange
turned by 90 degrees about two different axes): the force rows are linear in :math:`(m_t, b_f)`, the moment rows
in :math:`(m_t c_t, b_n)`; both are solved by linear least squares.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin

from mic_pin.core.measurement_check import check_pose
from mic_pin.exceptions import InvalidInputError, ShapeError, SingularityError
from mic_pin.validation import as_real, as_vector

__all__ = ["STANDARD_GRAVITY", "FTCalibration", "FTSensor", "calibrate_ft_sensor"]

#: Pinocchio's default gravity in the world [m/s²].
STANDARD_GRAVITY = np.array([0.0, 0.0, -9.81])


@dataclass(frozen=True)
class FTSensor:
    """A wrist F/T sensor at a frame fixed to the EE, with a tool between it and the object.

    Attributes:
        placement: The sensor frame in the EE frame, :math:`{}^eM_s`.
        tool_mass: The tool's mass m_t [kg] (>= 0).
        tool_com: The tool's CoM c_t in the sensor frame [m].
        bias: The reading's constant offset b, sensor frame (f, n) [N, N m].
        gravity: Gravity in the world [m/s²].
        sign: +1 when the sensor reports the wrench the tool exerts on it, -1 for the opposite convention.

    Raises:
        InvalidInputError: a placement that is not an SE3 with a rotation, a negative mass, a sign other than ±1.
        ShapeError / NonFiniteError: bad vectors.
    """

    placement: pin.SE3 = field(default_factory=pin.SE3.Identity)
    tool_mass: float = 0.0
    tool_com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    bias: np.ndarray = field(default_factory=lambda: np.zeros(6))
    gravity: np.ndarray = field(default_factory=lambda: STANDARD_GRAVITY.copy())
    sign: float = 1.0

    def __post_init__(self) -> None:
        check_pose(self.placement, "FTSensor.placement")
        m = float(as_vector(self.tool_mass, 1, "FTSensor.tool_mass")[0])
        if m < 0:
            raise InvalidInputError(f"FTSensor.tool_mass must be >= 0, got {m}", name="tool_mass", value=m)
        if self.sign not in (1, -1):
            raise InvalidInputError(f"FTSensor.sign must be +1 or -1, got {self.sign}", name="sign", value=self.sign)
        object.__setattr__(self, "tool_mass", m)
        object.__setattr__(self, "tool_com", as_vector(self.tool_com, 3, "FTSensor.tool_com"))
        object.__setattr__(self, "bias", as_vector(self.bias, 6, "FTSensor.bias"))
        object.__setattr__(self, "gravity", as_vector(self.gravity, 3, "FTSensor.gravity"))
        object.__setattr__(self, "sign", float(self.sign))

    def sensor_placement(self, ee_placement: pin.SE3) -> pin.SE3:
        """The sensor frame in the world, :math:`{}^oM_e\\,{}^eM_s`."""
        return check_pose(ee_placement, "ee_placement") * self.placement

    def tool_wrench(self, ee_placement: pin.SE3) -> np.ndarray:
        """The tool's weight as read by the sensor, :math:`w_{grav}` (sensor frame, about its origin) [N, N m]."""
        R = np.asarray(self.sensor_placement(ee_placement).rotation)
        f = self.tool_mass * (R.T @ self.gravity)
        return np.concatenate([f, np.cross(self.tool_com, f)])

    def reading(self, wrench_on_object: Any, ee_placement: pin.SE3) -> np.ndarray:
        """The raw reading r for a wrench on the object (the forward model; for simulation and tests).

        Args:
            wrench_on_object: (f, n) [N, N m] the tool applies on the object, world-aligned about the EE origin.
            ee_placement: The EE frame in the world.

        Returns:
            r (f, n) in the sensor frame about its origin [N, N m].
        """
        oMs = self.sensor_placement(ee_placement)
        w = as_vector(wrench_on_object, 6, "wrench_on_object")
        # world-aligned about the EE origin -> about the sensor origin, then into sensor axes
        n_s = w[3:] + np.cross(np.asarray(ee_placement.translation) - np.asarray(oMs.translation), w[:3])
        R = np.asarray(oMs.rotation)
        w_s = np.concatenate([R.T @ w[:3], R.T @ n_s])
        return self.sign * (self.tool_wrench(ee_placement) - w_s) + self.bias

    def wrist_wrench(self, reading: Any, ee_placement: pin.SE3) -> np.ndarray:
        r"""The wrench on the object, world-aligned about the EE origin, from a raw reading (compensated).

        .. math:: w_{obj} = w_{grav} - \text{sign}\,(r - b) \;\text{(sensor frame)}, \text{ then rotated by } R_s
            \text{ and moved from } p_s \text{ to } p_e

        Args:
            reading: r (f, n) [N, N m] in the sensor frame about its origin.
            ee_placement: The EE frame in the world (from the arm's kinematics).
        """
        r = as_vector(reading, 6, "reading")
        oMs = self.sensor_placement(ee_placement)
        w_s = self.tool_wrench(ee_placement) - self.sign * (r - self.bias)
        R = np.asarray(oMs.rotation)
        f, n = R @ w_s[:3], R @ w_s[3:]
        n = n + np.cross(np.asarray(oMs.translation) - np.asarray(ee_placement.translation), f)
        return np.concatenate([f, n])


class FTCalibration(NamedTuple):
    """The result of :func:`calibrate_ft_sensor`.

    Attributes:
        tool_mass: m_t [kg].
        tool_com: c_t in the sensor frame [m].
        bias: b (f, n) in the sensor frame [N, N m].
        residual_rms: RMS of the fit's residual over the readings' 6 rows [N or N m mixed].
        sensor: ``template`` (or a default :class:`FTSensor`) with these values.
    """

    tool_mass: float
    tool_com: np.ndarray
    bias: np.ndarray
    residual_rms: float
    sensor: FTSensor


def calibrate_ft_sensor(
    readings: Sequence[Any] | np.ndarray,
    sensor_rotations: Sequence[Any] | np.ndarray,
    *,
    gravity: Any = STANDARD_GRAVITY,
    template: FTSensor | None = None,
) -> FTCalibration:
    r"""Tool mass, CoM and bias from readings in static poses without contact (linear least squares).

    .. math::
        f_k = m_t R_k^T g + b_f, \qquad n_k = -[R_k^T g]_\times (m_t c_t) + b_n

    (with ``template.sign`` applied to the readings first).

    Args:
        readings: K readings (K, 6) [N, N m], sensor frame, no contact.
        sensor_rotations: K world rotations of the sensor frame (K, 3, 3) (e.g. ``sensor_placement(oMe).rotation``).
        gravity: Gravity in the world [m/s²].
        template: The sensor whose placement, gravity and sign the result keeps (default: identity placement).

    Raises:
        ShapeError: readings not (K, 6) or rotations not (K, 3, 3).
        SingularityError: the gravity directions in the sensor frame do not span enough to fix the unknowns (fewer
            than three distinct orientations, or all about one axis).
        InvalidInputError: a fitted tool mass <= 0 (the CoM is then undefined).
    """
    r = np.array(as_real(readings, "readings"), dtype=float)
    Rs = np.array(as_real(sensor_rotations, "sensor_rotations"), dtype=float)
    if r.ndim != 2 or r.shape[1] != 6:
        raise ShapeError("readings", (-1, 6), tuple(r.shape))
    if Rs.shape != (r.shape[0], 3, 3):
        raise ShapeError("sensor_rotations", (r.shape[0], 3, 3), tuple(Rs.shape))
    g = as_vector(gravity, 3, "gravity")
    sign = template.sign if template is not None else 1.0
    r = sign * r
    K = r.shape[0]
    gs = np.einsum("kji,j->ki", Rs, g)  # R_k^T g
    A_f = np.zeros((3 * K, 4))
    A_n = np.zeros((3 * K, 6))
    for k in range(K):
        A_f[3 * k : 3 * k + 3, 0] = gs[k]
        A_f[3 * k : 3 * k + 3, 1:] = np.eye(3)
        A_n[3 * k : 3 * k + 3, :3] = -pin.skew(gs[k])
        A_n[3 * k : 3 * k + 3, 3:] = np.eye(3)
    for name, A in (("force", A_f), ("moment", A_n)):
        if np.linalg.matrix_rank(A, tol=1e-9 * max(1.0, float(np.linalg.norm(g)))) < A.shape[1]:
            raise SingularityError(
                f"the {K} poses do not fix the tool's {name} unknowns: use at least three orientations with "
                "gravity along distinct, non-parallel directions in the sensor frame",
                value=gs,
            )
    xf, *_ = np.linalg.lstsq(A_f, r[:, :3].reshape(-1), rcond=None)
    xn, *_ = np.linalg.lstsq(A_n, r[:, 3:].reshape(-1), rcond=None)
    m = float(xf[0])
    if m <= 0:
        raise InvalidInputError(f"fitted tool mass {m:g} kg is not positive", name="tool_mass", value=m)
    com = xn[:3] / m
    bias = np.concatenate([xf[1:], xn[3:]]) * sign
    res = np.concatenate([A_f @ xf - r[:, :3].reshape(-1), A_n @ xn - r[:, 3:].reshape(-1)])
    base = template if template is not None else FTSensor(gravity=g)
    sensor = FTSensor(base.placement, m, com, bias, g, base.sign)
    return FTCalibration(m, com, bias, float(np.sqrt(np.mean(res**2))), sensor)
