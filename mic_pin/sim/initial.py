"""Closed-chain initial configurations: place every arm's EE on its grasp frame for a given object pose.

Damped least-squares inverse kinematics on each arm's own Pinocchio model, from a guess:

.. math:: \\Delta q = J^T (J J^T + \\lambda^2 I)^{-1} e

with e the task error of the grasp kind: rigid grasps match the full frame (6 rows: ``log6`` in the EE frame;
planar scenes keep x, y, θ_z), pivot grasps the position (3 rows; planar: x, y), compliant grasps the position of
the grasp frame shifted by ``free_length`` (the spring at rest), plus the orientation when the grasp has a
rotational stiffness. Joint limits are respected by clamping.

:func:`consistent_velocities` then gives joint velocities whose EE motion matches the object's twist at each grasp
(least squares), so a run starts on the constraint manifold in velocity too.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from mic_pin.core.grasp import Grasp
from mic_pin.core.robots import Robot
from mic_pin.exceptions import InvalidInputError
from mic_pin.sim.scene import Scene
from mic_pin.sim.state import State
from mic_pin.validation import as_vector

__all__ = ["InitialConfigurationError", "consistent_velocities", "grasp_target", "solve_grasp_configuration"]


class InitialConfigurationError(InvalidInputError):
    """No arm configuration reaches the grasp frame (out of reach, or the guess is too far).

    Attributes:
        arm: The arm index.
        residual: The remaining task error norm.
    """

    def __init__(self, message: str, arm: int, residual: float) -> None:
        super().__init__(message, name=f"arm{arm}", value=residual)
        self.arm = arm
        self.residual = residual


def grasp_target(grasp: Grasp, object_pose: pin.SE3) -> pin.SE3:
    """Where the EE frame must be for ``grasp`` at ``object_pose`` (compliant: shifted by ``free_length``)."""
    oMt = object_pose * grasp.placement
    if grasp.kind == "compliant":
        oMt = oMt * pin.SE3(np.eye(3), grasp.free_length)
    return oMt


def _rows(grasp: Grasp, planar: bool) -> tuple[bool, list[int]]:
    full = grasp.kind == "rigid" or (grasp.kind == "compliant" and bool(np.any(grasp.stiffness[3:] > 0)))
    if full:
        return True, [0, 1, 5] if planar else list(range(6))
    return False, [0, 1] if planar else [0, 1, 2]


def _ik_arm(
    robot: Robot, grasp: Grasp, oMt: pin.SE3, q0: np.ndarray, planar: bool, tol: float, max_iter: int, damping: float
) -> tuple[np.ndarray, float]:
    model = robot.model
    data = model.createData()
    fid = robot.ee_frame_id
    full, rows = _rows(grasp, planar)
    lo = np.asarray(model.lowerPositionLimit, dtype=float)
    hi = np.asarray(model.upperPositionLimit, dtype=float)
    bounded = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
    q = q0.copy()
    err_norm = np.inf
    for _ in range(max_iter):
        pin.framesForwardKinematics(model, data, q)
        oMe = data.oMf[fid]
        if full:
            err = pin.log6(oMe.actInv(oMt)).vector
            J = pin.computeFrameJacobian(model, data, q, fid, pin.ReferenceFrame.LOCAL)
        else:
            err = np.concatenate([oMt.translation - oMe.translation, np.zeros(3)])
            J = pin.computeFrameJacobian(model, data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        e = err[rows]
        Js = J[rows]
        err_norm = float(np.linalg.norm(e))
        if err_norm < tol:
            break
        dq = Js.T @ np.linalg.solve(Js @ Js.T + damping**2 * np.eye(len(rows)), e)
        step = float(np.linalg.norm(dq))
        if step > 0.5:
            dq *= 0.5 / step
        q = pin.integrate(model, q, dq)
        q = np.where(bounded, np.clip(q, lo, hi), q)
    return q, err_norm


def solve_grasp_configuration(
    scene: Scene,
    object_pose: pin.SE3,
    q_guess: Sequence[np.ndarray] | None = None,
    object_twist: np.ndarray | None = None,
    *,
    tol: float = 1e-10,
    max_iter: int = 500,
    damping: float = 1e-4,
) -> State:
    """Joint configurations that close every grasp at ``object_pose``; velocities from :func:`consistent_velocities`.

    Args:
        scene: The scene (its robots and grasps).
        object_pose: Object CoM frame in the world.
        q_guess: Per arm a starting configuration [rad] (default: each robot's ``q0``). The solution found is
            the one the DLS iteration reaches from it (choose the elbow with the guess).
        object_twist: (v_G, ω) [m/s, rad/s] world-aligned at the CoM (default zero).
        tol: Task error norm to reach [m, rad].
        max_iter: Iteration cap per arm.
        damping: λ of the damped least squares.

    Returns:
        A :class:`~mic_pin.sim.state.State` at t = 0.

    Raises:
        InitialConfigurationError: an arm does not reach its grasp frame within ``tol`` (names the arm).
        ShapeError: a guess of the wrong size.
    """
    if not isinstance(object_pose, pin.SE3):
        raise InvalidInputError("object_pose must be a pinocchio.SE3", name="object_pose", value=object_pose)
    n = scene.n_arms
    if q_guess is not None and len(q_guess) != n:
        raise InvalidInputError(
            f"q_guess needs one configuration per arm ({n}), got {len(q_guess)}", name="q_guess", value=len(q_guess)
        )
    qs: list[np.ndarray] = []
    for g in scene.grasps:
        r = scene.robots[g.arm]
        q0 = r.q0 if q_guess is None else as_vector(q_guess[g.arm], r.nq, f"q_guess[{g.arm}]")
        q, res = _ik_arm(
            r, g, grasp_target(g, object_pose), np.asarray(q0, dtype=float), scene.planar, tol, max_iter, damping
        )
        if not res < max(tol * 10.0, 1e-9):
            raise InitialConfigurationError(
                f"arm {g.arm} ({r.name}) cannot reach its {g.kind} grasp frame: residual {res:.3g} after {max_iter} "
                f"iterations (out of reach, or try another q_guess)",
                arm=g.arm,
                residual=res,
            )
        qs.append(q)
    twist = np.zeros(6) if object_twist is None else as_vector(object_twist, 6, "object_twist")
    state = State(q=qs, v=[np.zeros(r.nv) for r in scene.robots], object_pose=object_pose.copy(), object_twist=twist)
    return consistent_velocities(scene, state)


def consistent_velocities(scene: Scene, state: State) -> State:
    """A copy of ``state`` whose joint velocities move each EE with the object at its grasp (least squares).

    Rigid grasps match the grasp frame's twist (planar: v_x, v_y, ω_z), pivot and compliant grasps the velocity
    of the point at the EE origin (the spring neither stretches nor compresses).
    """
    out = state.copy()
    M = state.object_pose
    tw = as_vector(state.object_twist, 6, "object_twist")
    v_G, w = tw[:3], tw[3:]
    for g in scene.grasps:
        r = scene.robots[g.arm]
        data = r.model.createData()
        q = np.asarray(state.q[g.arm], dtype=float)
        J = pin.computeFrameJacobian(r.model, data, q, r.ee_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        pin.framesForwardKinematics(r.model, data, q)
        p_e = data.oMf[r.ee_frame_id].translation
        target = np.concatenate([v_G + np.cross(w, p_e - M.translation), w])
        full, rows = _rows(g, scene.planar)
        if not full:
            rows = [0, 1] if scene.planar else [0, 1, 2]
        sol, *_ = np.linalg.lstsq(J[rows], target[rows], rcond=None)
        out.v[g.arm] = sol
    return out
