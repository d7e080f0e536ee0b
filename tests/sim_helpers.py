"""Shared scenes and controllers for the simulator tests (tests/test_sim_*.py)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from mic_pin.core.control import ControlOutput, Measurement
from mic_pin.core.grasp import Grasp
from mic_pin.core.payload import Payload
from mic_pin.sim import ArmSpec, Scene, State, solve_grasp_configuration

BASE2 = pin.SE3(np.eye(3), np.array([1.2, 0.0, 0.0]))


class JointPD:
    """tau = kp (q_des - q) - kd v per arm (measurements only)."""

    def __init__(self, q_des: list[np.ndarray], kp: float, kd: float) -> None:
        self.q_des = [np.asarray(q, dtype=float) for q in q_des]
        self.kp, self.kd = kp, kd
        self.calls = 0

    def reset(self) -> None:
        self.calls = 0

    def compute(self, m: Measurement) -> ControlOutput:
        self.calls += 1
        tau = [self.kp * (qd - q) - self.kd * v for qd, q, v in zip(self.q_des, m.q, m.v)]
        return ControlOutput(
            tau=tau,
            diagnostics={"error": np.concatenate([qd - q for qd, q in zip(self.q_des, m.q)]), "t": np.array(m.t)},
        )


def planar_closed_chain(kind2: str = "pivot", twist: np.ndarray | None = None) -> tuple[Scene, State]:
    """Example 2's arms and object, both grasps pivots (or arm 2 compliant), no gravity, moving initial state."""
    g1 = Grasp(0, pin.SE3(np.eye(3), np.array([-0.3, 0.0, 0.0])), "pivot")
    if kind2 == "compliant":
        g2 = Grasp(1, pin.SE3(np.eye(3), np.array([0.3, 0.0, 0.0])), "compliant", stiffness=np.array([2e4, 2e4, 2e4]))
    else:
        g2 = Grasp(1, pin.SE3(np.eye(3), np.array([0.3, 0.0, 0.0])), "pivot")
    scene = Scene(
        arms=[ArmSpec("planar_arm_1"), ArmSpec("planar_arm_2", base=BASE2)],
        payload=Payload(3.0, np.diag([0.5, 0.5, 0.5])),
        grasps=[g1, g2],
        gravity=np.zeros(3),
        planar=True,
    )
    tw = np.array([0.3, -0.2, 0.0, 0.0, 0.0, 0.5]) if twist is None else twist
    state = solve_grasp_configuration(
        scene,
        pin.SE3(pin.utils.rotate("z", 0.1), np.array([0.6, 0.9, 0.0])),
        q_guess=[np.array([2.0, -2.0]), np.array([1.2, 2.0])],
        object_twist=tw,
    )
    return scene, state
