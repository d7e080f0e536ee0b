"""Closed-chain initial configurations: place every arm's EE on its grasp frame for a given object pose.

At a given object pose the closed chain splits into one inverse-kinematics problem per arm, solved by
:func:`mic_pin.core.ik.solve_arm_ik` (pink's differential IK with the joint limits as constraints, a reachability
check, seeded random restarts). The task rows follow the grasp kind: rigid grasps match the full frame (6 rows:
``log6`` in the EE frame; planar scenes keep x, y, θ_z), pivot grasps the position (3 rows; planar: x, y), compliant
grasps the position of the grasp frame shifted by ``free_length`` (the spring at rest), plus the orientation when
the grasp has a rotational stiffness. Every arm that fails is reported with its residual
(:class:`~mic_pin.exceptions.InitialConfigurationError`); a solution with a joint at its limit is reported too (a
:class:`~mic_pin.exceptions.SceneWarning`, and in :attr:`GraspIKSolution.arms`).

:func:`consistent_velocities` then gives joint velocities whose EE motion matches the object's twist at each grasp
(least squares), so a run starts on the constraint manifold in velocity too.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from mic_pin.core.grasp import Grasp
from mic_pin.core.ik import ArmIKResult, IKSettings, solve_arm_ik
from mic_pin.exceptions import InitialConfigurationError, InvalidInputError, SceneWarning
from mic_pin.sim.scene import Scene
from mic_pin.sim.state import State
from mic_pin.validation import as_vector

__all__ = [
    "GraspIKSolution",
    "InitialConfigurationError",
    "consistent_velocities",
    "grasp_ik_task",
    "grasp_target",
    "solve_grasp_configuration",
    "solve_grasp_ik",
]


class GraspIKSolution(NamedTuple):
    """The closed-chain IK of a scene at one object pose.

    Attributes:
        state: The state at t = 0 (velocities consistent with the object twist).
        arms: Per arm (by index) its :class:`~mic_pin.core.ik.ArmIKResult` (residual, joints at limits, attempts).
    """

    state: State
    arms: tuple[ArmIKResult, ...]


def grasp_target(grasp: Grasp, object_pose: pin.SE3) -> pin.SE3:
    """Where the EE frame must be for ``grasp`` at ``object_pose`` (compliant: shifted by ``free_length``)."""
    oMt = object_pose * grasp.placement
    if grasp.kind == "compliant":
        oMt = oMt * pin.SE3(np.eye(3), grasp.free_length)
    return oMt


def grasp_ik_task(grasp: Grasp, planar: bool) -> str:
    """The IK task of ``grasp``: ``"pose"`` where a torque passes, else ``"position"`` (``planar_`` when planar)."""
    task = "pose" if grasp.transmits_torque else "position"
    return f"planar_{task}" if planar else task


def _rows(grasp: Grasp, planar: bool) -> tuple[bool, list[int]]:
    full = grasp.transmits_torque
    if full:
        return True, [0, 1, 5] if planar else list(range(6))
    return False, [0, 1] if planar else [0, 1, 2]


def solve_grasp_ik(
    scene: Scene,
    object_pose: pin.SE3,
    q_guess: Sequence[np.ndarray] | None = None,
    object_twist: np.ndarray | None = None,
    *,
    settings: IKSettings | None = None,
) -> GraspIKSolution:
    """Closed-chain IK at ``object_pose`` with a per-arm report (see :func:`solve_grasp_configuration`).

    Raises:
        InitialConfigurationError: some arms do not reach their grasp frames (every one is named with its residual).
        InvalidInputError: ``object_pose`` not an SE3, a wrong number of guesses.
        ShapeError: a guess of the wrong size.
    """
    if not isinstance(object_pose, pin.SE3):
        raise InvalidInputError("object_pose must be a pinocchio.SE3", name="object_pose", value=object_pose)
    n = scene.n_arms
    if q_guess is not None and len(q_guess) != n:
        raise InvalidInputError(
            f"q_guess needs one configuration per arm ({n}), got {len(q_guess)}", name="q_guess", value=len(q_guess)
        )
    st = settings or IKSettings()
    results: dict[int, ArmIKResult] = {}
    failures: dict[int, float] = {}
    details: dict[int, str] = {}
    for g in scene.grasps:
        r = scene.robots[g.arm]
        q0 = r.q0 if q_guess is None else as_vector(q_guess[g.arm], r.nq, f"q_guess[{g.arm}]")
        res = solve_arm_ik(r, grasp_target(g, object_pose), grasp_ik_task(g, scene.planar), q0, st)
        results[g.arm] = res
        if not res.converged:
            failures[g.arm] = res.residual
            why = (
                f"out of reach: target {res.distance:.3f} m from its first joint, reach {res.reach:.3f} m"
                if not res.reachable
                else f"residual {res.residual:.3g} after {res.attempts} attempts"
                + (f", at limits: {', '.join(res.at_limits)}" if res.at_limits else "")
            )
            details[g.arm] = f"arm {g.arm} ({r.name}) cannot reach its {g.kind} grasp frame: {why}"
        elif res.at_limits:
            warnings.warn(
                f"arm {g.arm} ({r.name}): its grasp configuration has joints at their limits "
                f"({', '.join(res.at_limits)}); found in {res.attempts} attempts, none away from the limits",
                SceneWarning,
                stacklevel=3,
            )
    if failures:
        first = min(failures)
        raise InitialConfigurationError(
            "; ".join(details[a] for a in sorted(details)) + " (move the object or the bases, or give q_guess)",
            arm=first,
            residual=failures[first],
            failures=failures,
            details=details,
        )
    qs = [results[i].q for i in range(n)]
    twist = np.zeros(6) if object_twist is None else as_vector(object_twist, 6, "object_twist")
    state = State(q=qs, v=[np.zeros(r.nv) for r in scene.robots], object_pose=object_pose.copy(), object_twist=twist)
    return GraspIKSolution(consistent_velocities(scene, state), tuple(results[i] for i in range(n)))


def solve_grasp_configuration(
    scene: Scene,
    object_pose: pin.SE3,
    q_guess: Sequence[np.ndarray] | None = None,
    object_twist: np.ndarray | None = None,
    *,
    tol: float = 1e-10,
    max_iter: int = 300,
    damping: float = 1e-8,
    restarts: int = 30,
    seed: int = 0,
    settings: IKSettings | None = None,
) -> State:
    """Joint configurations that close every grasp at ``object_pose``; velocities from :func:`consistent_velocities`.

    Per arm: a reachability check, an attempt from the guess, then up to ``restarts`` seeded random starts within
    the joint limits (:func:`mic_pin.core.ik.solve_arm_ik`); the joint limits are constraints of every step, never a
    clamp. :func:`solve_grasp_ik` returns the per-arm report too.

    Args:
        scene: The scene (its robots and grasps).
        object_pose: Object CoM frame in the world.
        q_guess: Per arm a starting configuration [rad] (default: each robot's ``q0``). The solution is the one
            reached from it when that converges away from the joint limits (choose the elbow with the guess).
        object_twist: (v_G, ω) [m/s, rad/s] world-aligned at the CoM (default zero).
        tol: Task error norm to reach [m, rad].
        max_iter: Iteration cap per attempt.
        damping: Tikhonov weight of each IK step (the square of the former damped-least-squares λ: 1e-8 = (1e-4)²).
        restarts: Random restarts per arm after the guess.
        seed: Seed of the restarts.
        settings: All the IK settings at once (overrides ``tol``, ``max_iter``, ``damping``, ``restarts``, ``seed``).

    Returns:
        A :class:`~mic_pin.sim.state.State` at t = 0.

    Warns:
        SceneWarning: an arm's solution has a joint at its limit (no attempt found one away from the limits).

    Raises:
        InitialConfigurationError: some arms do not reach their grasp frames within ``tol``; names every failing
            arm with its residual (``failures``: arm -> residual).
        ShapeError: a guess of the wrong size.
    """
    st = settings or IKSettings(tol=tol, max_iter=max_iter, damping=damping, restarts=restarts, seed=seed)
    return solve_grasp_ik(scene, object_pose, q_guess, object_twist, settings=st).state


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
