"""A :class:`~mic_pin.core.control.Measurement` from what a real robot reports: joints and raw F/T readings.

A real cell measures joint positions and velocities and, per arm, a wrist F/T reading at its sensor frame. The
controllers need more: the object pose and twist (world-aligned at the CoM) and the wrench each EE applies on the
object (world-aligned, about the EE origin). :class:`MeasurementBuilder` fills them in from the arms' kinematics
and the grasps (:mod:`mic_pin.core.object_state`) and from each arm's :class:`~mic_pin.core.ft_sensor.FTSensor`
(tool weight and bias compensated). An externally measured object state (motion capture) can be passed instead.

Example:
    >>> builder = MeasurementBuilder(robots, grasps, sensors=[FTSensor(tool_mass=0.7), FTSensor(tool_mass=0.7)])
    >>> m = builder.build(t, q, v, readings=[r0, r1])  # doctest: +SKIP
    >>> controller.compute(m)  # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from mic_pin.core.control import Measurement
from mic_pin.core.ft_sensor import FTSensor
from mic_pin.core.grasp import Grasp
from mic_pin.core.object_state import EEState, ObjectState, ee_states, object_state_from_ee
from mic_pin.core.robots import Robot
from mic_pin.exceptions import InvalidInputError, ShapeError
from mic_pin.validation import as_vector

__all__ = ["MeasurementBuilder"]


class MeasurementBuilder:
    """Builds controller measurements from joint states, F/T readings and (optionally) a measured object state.

    Args:
        robots: The arms (base placements folded in; ``ee_frame_id`` the EE frame the grasps refer to).
        grasps: The grasps, one per arm.
        sensors: Per arm, its :class:`FTSensor` or None when that arm's wrench is given already converted.
        weights: Per grasp, the weight of its object-pose estimate (:func:`mic_pin.core.object_state.mean_se3`).

    Attributes:
        last_object_state: The :class:`ObjectState` of the last :meth:`build` (its spreads flag a slipping grasp).
        last_ee_states: The EE states of the last :meth:`build`.

    Raises:
        InvalidInputError: numbers of robots, grasps and sensors that differ.
    """

    def __init__(
        self,
        robots: Sequence[Robot],
        grasps: Sequence[Grasp],
        sensors: Sequence[FTSensor | None] | None = None,
        *,
        weights: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        n = len(robots)
        sensors = [None] * n if sensors is None else list(sensors)
        if len(grasps) != n or len(sensors) != n:
            raise InvalidInputError(
                f"MeasurementBuilder: {n} robots, {len(grasps)} grasps, {len(sensors)} sensors; give one per arm",
                name="grasps",
            )
        self.robots = list(robots)
        self.grasps = list(grasps)
        self.sensors: list[FTSensor | None] = sensors
        self.weights = weights
        self.last_object_state: ObjectState | None = None
        self.last_ee_states: list[EEState] = []

    def build(
        self,
        t: float,
        q: Sequence[Any],
        v: Sequence[Any],
        *,
        readings: Sequence[Any] | None = None,
        wrist_wrenches: Sequence[Any] | None = None,
        object_pose: pin.SE3 | None = None,
        object_twist: Any | None = None,
        object_rotation: Any | None = None,
    ) -> Measurement:
        """One measurement.

        Args:
            t: Time stamp [s].
            q: Per arm, joint positions [rad].
            v: Per arm, joint velocities [rad/s].
            readings: Per arm, the raw F/T reading (sensor frame) for arms with a sensor (None entries elsewhere).
            wrist_wrenches: Per arm, the wrench on the object already world-aligned about the EE origin, for arms
                without a sensor (None entries elsewhere).
            object_pose: A measured object CoM pose; default: from the kinematics and grasps.
            object_twist: A measured object twist (LWA at the CoM); default: from the kinematics and grasps.
            object_rotation: Pivot grasps only: the object rotation when known (see
                :func:`mic_pin.core.object_state.object_state_from_ee`).

        Raises:
            InvalidInputError: an arm with neither a sensor reading nor a wrench.
            ShapeError / NonFiniteError: bad vectors.
        """
        n = len(self.robots)
        ees = ee_states(self.robots, q, v)
        self.last_ee_states = ees
        if object_pose is None or object_twist is None:
            state = object_state_from_ee(ees, self.grasps, weights=self.weights, rotation=object_rotation)
            self.last_object_state = state
            pose = state.pose if object_pose is None else object_pose
            twist = state.twist if object_twist is None else as_vector(object_twist, 6, "object_twist")
        else:
            pose, twist = object_pose, as_vector(object_twist, 6, "object_twist")
        for name, seq in (("readings", readings), ("wrist_wrenches", wrist_wrenches)):
            if seq is not None and len(seq) != n:
                raise ShapeError(name, (n,), (len(seq),))
        wrenches = []
        for i in range(n):
            sensor = self.sensors[i]
            r = None if readings is None else readings[i]
            w = None if wrist_wrenches is None else wrist_wrenches[i]
            if sensor is not None and r is not None:
                wrenches.append(sensor.wrist_wrench(r, ees[i].placement))
            elif w is not None:
                wrenches.append(as_vector(w, 6, f"wrist_wrenches[{i}]").copy())
            else:
                raise InvalidInputError(
                    f"arm {i}: give a sensor reading (with a sensor) or its wrist wrench", name=f"readings[{i}]"
                )
        return Measurement(
            t=float(t),
            q=[as_vector(x, r.model.nq, "q").copy() for x, r in zip(q, self.robots)],
            v=[as_vector(x, r.model.nv, "v").copy() for x, r in zip(v, self.robots)],
            object_pose=pose,
            object_twist=np.array(twist, dtype=float),
            wrist_wrenches=wrenches,
        )
