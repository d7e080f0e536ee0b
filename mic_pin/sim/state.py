"""The plant state (per-arm joints, object pose and twist) and its conversion to the combined model's (q, v).

:class:`State` is what users hand to :meth:`mic_pin.sim.Simulator.run` and get back from it;
:func:`state_vectors` and :func:`state_of` translate between it and the combined Pinocchio model of
:mod:`mic_pin.sim.model` (object joint: free-flyer or planar, velocity in the object frame).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from mic_pin.exceptions import InvalidInputError, ShapeError
from mic_pin.sim.model import PlantModel
from mic_pin.validation import as_vector

__all__ = ["State", "object_twist", "state_of", "state_vectors"]


@dataclass
class State:
    """A full plant state.

    Attributes:
        q: Per arm, joint positions [rad].
        v: Per arm, joint velocities [rad/s].
        object_pose: Object CoM frame in the world.
        object_twist: (v_G, ω) [m/s, rad/s], world-aligned at the CoM.
        t: Time [s].
        actuator: Actuator filter state (2, n_joints) (y, ẏ) or None (at rest, zero torque).
    """

    q: list[np.ndarray]
    v: list[np.ndarray]
    object_pose: pin.SE3
    object_twist: np.ndarray = field(default_factory=lambda: np.zeros(6))
    t: float = 0.0
    actuator: np.ndarray | None = None

    def copy(self) -> State:
        """A deep copy."""
        return State(
            q=[x.copy() for x in self.q],
            v=[x.copy() for x in self.v],
            object_pose=self.object_pose.copy(),
            object_twist=np.array(self.object_twist, dtype=float),
            t=float(self.t),
            actuator=None if self.actuator is None else np.array(self.actuator),
        )

    def as_dict(self) -> dict[str, Any]:
        """JSON-serialisable form."""
        return {
            "t": self.t,
            "q": [x.tolist() for x in self.q],
            "v": [x.tolist() for x in self.v],
            "object_pose": pin.SE3ToXYZQUAT(self.object_pose).tolist(),
            "object_twist": np.asarray(self.object_twist).tolist(),
        }


def state_vectors(plant: PlantModel, plane_height: float, state: State) -> tuple[np.ndarray, np.ndarray]:
    """The combined model's (q, v) for a :class:`State`.

    Args:
        plant: The combined model.
        plane_height: z [m] of the plane of motion (planar scenes).
        state: The state.

    Raises:
        ShapeError: wrong number of arms or joint-vector sizes.
        InvalidInputError: a non-planar object pose in a planar scene.
    """
    if not isinstance(state, State):
        raise InvalidInputError("expected a mic_pin.sim.State", name="state", value=state)
    n = len(plant.arms)
    if len(state.q) != n or len(state.v) != n:
        raise ShapeError("State.q / State.v (arms)", (n,), (len(state.q), len(state.v)))
    q = np.zeros(plant.model.nq)
    v = np.zeros(plant.model.nv)
    for i, a in enumerate(plant.arms):
        q[a.q_index] = as_vector(state.q[i], a.nq, f"State.q[{i}]")
        v[a.v_index] = as_vector(state.v[i], a.nv, f"State.v[{i}]")
    M = state.object_pose
    if not isinstance(M, pin.SE3):
        raise InvalidInputError("State.object_pose must be a pinocchio.SE3", name="object_pose", value=M)
    tw = as_vector(state.object_twist, 6, "State.object_twist")
    R = M.rotation
    p = plant
    if p.planar:
        h = plane_height
        if abs(M.translation[2] - h) > 1e-9 or abs(R[2, 2] - 1.0) > 1e-9:
            raise InvalidInputError(
                f"planar scene: the object pose must lie in the plane z = {h} with its z axis up, got {M}",
                name="object_pose",
                value=M,
            )
        th = math.atan2(R[1, 0], R[0, 0])
        q[p.object_iq : p.object_iq + 4] = [M.translation[0], M.translation[1], math.cos(th), math.sin(th)]
        vl = R.T @ tw[:3]
        v[p.object_iv : p.object_iv + 3] = [vl[0], vl[1], tw[5]]
    else:
        q[p.object_iq : p.object_iq + 7] = pin.SE3ToXYZQUAT(M)
        v[p.object_iv : p.object_iv + 3] = R.T @ tw[:3]
        v[p.object_iv + 3 : p.object_iv + 6] = R.T @ tw[3:]
    return q, v


def state_of(plant: PlantModel, q: np.ndarray, v: np.ndarray, t: float, actuator: np.ndarray | None) -> State:
    """The :class:`State` (copies) of the combined model's (q, v) at time ``t`` [s] (kinematics on ``plant.data``).

    Args:
        plant: The combined model.
        q: Combined configuration.
        v: Combined velocity.
        t: Time [s].
        actuator: The actuator filter state (see :attr:`State.actuator`).
    """
    pin.forwardKinematics(plant.model, plant.data, q)
    oMo = plant.data.oMi[plant.object_joint_id].copy()
    return State(
        q=[q[a.q_index].copy() for a in plant.arms],
        v=[v[a.v_index].copy() for a in plant.arms],
        object_pose=oMo,
        object_twist=object_twist(plant, oMo.rotation, v),
        t=float(t),
        actuator=actuator,
    )


def object_twist(plant: PlantModel, R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Object (v_G, ω) [m/s, rad/s] world-aligned at the CoM from the combined velocity ``v`` (rotation ``R``)."""
    vo = v[plant.object_v_index]
    if plant.planar:
        lin = R[:, :2] @ vo[:2]
        return np.array([lin[0], lin[1], 0.0, 0.0, 0.0, vo[2]])
    return np.concatenate([R @ vo[:3], R @ vo[3:]])
