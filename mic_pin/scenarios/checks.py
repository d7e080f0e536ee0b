r"""Scene checks: what a task's scene, initial state and reference must satisfy to give a run worth trusting.

:func:`check_scene` runs every check and returns the issues found (:class:`SceneIssue`); :func:`enforce` raises
:class:`~mic_pin.exceptions.SceneCheckError` for the issues of severity "error" and emits a
:class:`~mic_pin.exceptions.SceneWarning` for each warning. :class:`~mic_pin.scenarios.CooperativeTask` runs both at
construction (``checks="strict"``; ``"warn"`` turns errors into warnings, ``"off"`` skips the checks).

=========================  ========  ==================================================================================
check                      severity  fails when (tolerances: :class:`CheckTolerances`)
=========================  ========  ==================================================================================
``object_in_wall``         error     a contact point of the object is behind a wall by more than ``wall`` at t = 0
``arm_in_wall``            warning   a joint origin or the EE of an arm is behind a wall by more than ``wall`` at t = 0
                                     (the plant does not collide arms with walls: the run would pass through)
``grasp_off_surface``      warning   a grasp origin lies inside the object's box or cylinder deeper than ``surface``
``reference_offset``       warning   the reference at the start is more than ``position`` / ``rotation`` from the
                                     object's initial pose (the run starts with a step)
``reference_out_of_reach`` error     along the reference (``samples`` times over the duration) a grasp point is
                                     farther from its arm's first joint than the arm's reach (the sum of its link
                                     lengths to the EE: conservative, never a false alarm)
``torque_cannot_hold``     error     an arm's torque limit is below the gravity torque of its own links at t = 0
``torque_cannot_hold``     warning   below the gravity torque of its links plus its minimum-norm share of the
                                     object's weight (another share of the load might fit)
=========================  ========  ==================================================================================
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Final, Literal

import numpy as np
import pinocchio as pin

from mic_pin.core.events import RunEvent
from mic_pin.core.payload import Box, Cylinder
from mic_pin.core.trajectory import sample_poses
from mic_pin.exceptions import InvalidInputError, SceneCheckError, SceneWarning
from mic_pin.sim.scene import points_in_world
from mic_pin.validation import as_positive

if TYPE_CHECKING:
    from mic_pin.core.robots import Robot
    from mic_pin.core.trajectory import Trajectory
    from mic_pin.sim import Scene, State

__all__ = [
    "CHECK_MODES",
    "SCENE_CHECKS",
    "CheckMode",
    "CheckTolerances",
    "SceneIssue",
    "check_scene",
    "enforce",
    "reach_events",
]

Severity = Literal["error", "warning"]
CheckMode = Literal["strict", "warn", "off"]
#: ``"strict"``: errors raise, warnings warn; ``"warn"``: everything warns; ``"off"``: no checks.
CHECK_MODES: Final[tuple[str, ...]] = ("strict", "warn", "off")

#: The checks and what each looks at (severities in the module docstring's table).
SCENE_CHECKS: Final[Mapping[str, str]] = {
    "object_in_wall": "the object starts inside a wall",
    "arm_in_wall": "an arm starts inside a wall",
    "grasp_off_surface": "a grasp point lies inside the object, off its surface",
    "reference_offset": "the reference does not start at the object's pose",
    "reference_out_of_reach": "the reference takes a grasp point beyond its arm's reach",
    "torque_cannot_hold": "the torque limits cannot hold the static load",
}


@dataclass(frozen=True)
class SceneIssue:
    """One failed scene check.

    Attributes:
        check: One of :data:`SCENE_CHECKS`.
        severity: ``"error"`` or ``"warning"``.
        message: What is wrong and what would be right.
        arm: The arm concerned, or None.
        value: The offending quantity (depth [m], distance [m], torque [N m], ...), or None.
    """

    check: str
    severity: Severity
    message: str
    arm: int | None = None
    value: float | None = None


@dataclass(frozen=True)
class CheckTolerances:
    """The tolerances of the scene checks.

    Attributes:
        wall: Depth behind a wall that counts as inside it [m].
        surface: Depth inside the object beyond which a grasp point is off its surface [m].
        position: Start offset of the reference from the object's position [m].
        rotation: ... and from its orientation [rad].
        samples: Reference samples over the duration for the reach check.

    Raises:
        NotPositiveError: a tolerance that is not > 0.
    """

    wall: float = 1e-3
    surface: float = 5e-3
    position: float = 5e-3
    rotation: float = 0.05
    samples: int = 50

    def __post_init__(self) -> None:
        for name in ("wall", "surface", "position", "rotation", "samples"):
            as_positive(getattr(self, name), f"CheckTolerances.{name}")


def check_scene(
    scene: Scene,
    state: State,
    trajectory: Trajectory,
    duration: float,
    tolerances: CheckTolerances | None = None,
) -> list[SceneIssue]:
    """Every scene check (see the module docstring's table) on a scene, its initial state and the reference.

    Args:
        scene: The plant.
        state: The initial state.
        trajectory: The object reference (``sample(t)``).
        duration: The run length [s] (the reach check samples the reference over it).
        tolerances: The tolerances (default :class:`CheckTolerances`).

    Returns:
        The failed checks, errors first.
    """
    tol = tolerances or CheckTolerances()
    frames = [_arm_frames(r, q) for r, q in zip(scene.robots, state.q)]
    issues = [
        *_walls(scene, state, frames, tol.wall),
        *_grasps_on_surface(scene, tol.surface),
        *_reference_start(state, trajectory, tol),
        *_reach(scene, state, trajectory, duration, tol.samples),
        *_static_load(scene, state),
    ]
    return sorted(issues, key=lambda i: i.severity != "error")


def enforce(issues: Iterable[SceneIssue], mode: CheckMode | str = "strict", *, stacklevel: int = 2) -> None:
    """Raise for the errors among ``issues`` (mode ``"strict"``) and warn for the rest.

    Raises:
        SceneCheckError: an issue of severity "error" in mode ``"strict"`` (every error in its ``issues``).
        InvalidInputError: an unknown ``mode``.
    """
    if mode not in CHECK_MODES:
        raise InvalidInputError(f"unknown check mode {mode!r}; valid: {', '.join(CHECK_MODES)}", name="checks")
    issues = list(issues)
    if mode == "off":
        return
    errors = [i for i in issues if i.severity == "error"] if mode == "strict" else []
    if errors:
        lines = "; ".join(f"{i.check}: {i.message}" for i in errors)
        raise SceneCheckError(
            f"the scene fails {len(errors)} check(s): {lines} (checks='warn' to run it anyway)", issues=errors
        )
    for i in issues:
        warnings.warn(f"{i.check}: {i.message}", SceneWarning, stacklevel=stacklevel + 1)


# ---------------------------------------------------------------------------------------------------- the checks
def _arm_frames(robot: Robot, q: np.ndarray) -> tuple[pin.Data, np.ndarray]:
    """The arm's data after a kinematics pass at ``q`` and its joint origins and EE position, (n, 3) [m]."""
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.asarray(q, dtype=float))
    pts = [data.oMi[j].translation.copy() for j in range(1, model.njoints)]
    pts.append(data.oMf[robot.ee_frame_id].translation.copy())
    return data, np.array(pts)


def _walls(scene: Scene, state: State, frames: Sequence[tuple[pin.Data, np.ndarray]], tol: float) -> list[SceneIssue]:
    out: list[SceneIssue] = []
    cp = np.asarray(scene.contact_points, dtype=float).reshape(-1, 3)
    for k, w in enumerate(scene.walls):
        if cp.shape[0]:
            d = float(w.penetration(points_in_world(state.object_pose, cp)).max())
            if d > tol:
                out.append(
                    SceneIssue(
                        "object_in_wall",
                        "error",
                        f"the object starts {1e3 * d:.1f} mm inside wall {k} (the penalty would throw it out); "
                        f"move the object or the wall so that it starts at most {1e3 * tol:g} mm deep",
                        value=d,
                    )
                )
        for i, (_, pts) in enumerate(frames):
            d = float(w.penetration(pts).max())
            if d > tol:
                out.append(
                    SceneIssue(
                        "arm_in_wall",
                        "warning",
                        f"arm {i} starts {1e3 * d:.1f} mm inside wall {k} (the plant does not collide arms with "
                        "walls); move its base or the wall",
                        arm=i,
                        value=d,
                    )
                )
    return out


def _depth_inside(x: np.ndarray, shape: object) -> float | None:
    """How deep [m] the object-frame point ``x`` lies inside the shape (<= 0: on or outside), None: no shape."""
    if isinstance(shape, Box):
        return float(np.min(0.5 * shape.size - np.abs(x)))
    if isinstance(shape, Cylinder):
        return float(min(shape.radius - np.hypot(x[0], x[1]), 0.5 * shape.length - abs(x[2])))
    return None


def _grasps_on_surface(scene: Scene, tol: float) -> list[SceneIssue]:
    out: list[SceneIssue] = []
    for g in scene.grasps:
        d = _depth_inside(g.placement.translation, scene.payload.shape)
        if d is not None and d > tol:
            out.append(
                SceneIssue(
                    "grasp_off_surface",
                    "warning",
                    f"grasp {g.arm}'s origin {np.round(g.placement.translation, 4).tolist()} m lies {1e3 * d:.1f} mm "
                    f"inside the object (tolerance {1e3 * tol:g} mm): put it on a face",
                    arm=int(g.arm),
                    value=d,
                )
            )
    return out


def _reference_start(state: State, trajectory: Trajectory, tol: CheckTolerances) -> list[SceneIssue]:
    ref = trajectory.sample(float(state.t))
    pose = state.object_pose
    dp = float(np.linalg.norm(np.asarray(ref.position) - pose.translation))
    dr = float(np.linalg.norm(pin.log3(pose.rotation.T @ np.asarray(ref.rotation))))
    if dp <= tol.position and dr <= tol.rotation:
        return []
    return [
        SceneIssue(
            "reference_offset",
            "warning",
            f"the reference starts {1e3 * dp:.1f} mm and {np.degrees(dr):.2f} deg from the object's initial pose "
            f"(tolerance {1e3 * tol.position:g} mm, {np.degrees(tol.rotation):.2g} deg): the run starts with a step; "
            "start the reference at the initial object pose",
            value=dp,
        )
    ]


def _reach_of(robot: Robot) -> tuple[np.ndarray, float]:
    """The arm's first joint origin (world [m]) and an upper bound of its EE's distance from it [m]."""
    model = robot.model
    fid = robot.ee_frame_id
    jid = int(model.frames[fid].parentJoint)
    chain = list(model.supports[jid])[1:]  # the joints from the base to the EE's parent
    if not chain:
        return robot.base.translation.copy(), float(np.linalg.norm(model.frames[fid].placement.translation))
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    base = data.oMi[chain[0]].translation.copy()
    reach = float(np.linalg.norm(model.frames[fid].placement.translation))
    for j in chain[1:]:
        reach += float(np.linalg.norm(model.jointPlacements[j].translation))
    for j in chain:
        if model.joints[j].shortname().startswith("JointModelP"):  # prismatic: its stroke adds to the reach
            i = int(model.idx_qs[j])
            reach += float(max(abs(model.lowerPositionLimit[i]), abs(model.upperPositionLimit[i])))
    return base, reach


def _reach(scene: Scene, state: State, trajectory: Trajectory, duration: float, n: int) -> list[SceneIssue]:
    out: list[SceneIssue] = []
    times = float(state.t) + np.linspace(0.0, float(duration), int(n))
    refs = [trajectory.sample(float(t)).pose for t in times]
    for g in scene.grasps:
        base, reach = _reach_of(scene.robots[g.arm])
        dist = np.array([np.linalg.norm((p * g.placement).translation - base) for p in refs])
        k = int(np.argmax(dist))
        if dist[k] > reach * (1 + 1e-9):
            out.append(
                SceneIssue(
                    "reference_out_of_reach",
                    "error",
                    f"at t = {times[k]:.3g} s the reference puts grasp {g.arm} {dist[k]:.3f} m from its arm's first "
                    f"joint; the arm reaches at most {reach:.3f} m: bring the reference (or the base) closer",
                    arm=int(g.arm),
                    value=float(dist[k] - reach),
                )
            )
    return out


def reach_events(
    scene: Scene,
    trajectory: Trajectory,
    times: np.ndarray,
    *,
    references: tuple[np.ndarray, np.ndarray] | None = None,
) -> list[RunEvent]:
    """``unreachable_reference`` events of a run: per grasp, the first time the reference leaves its arm's reach.

    The same conservative bound as the construction check (``reference_out_of_reach``), at the run's times: a grasp
    whose reference point is farther from its arm's first joint than the sum of the arm's link offsets gets one event
    (at the first such time, with the excess distance [m] as its value); a run built with ``checks="off"`` or
    ``"warn"`` still says so.

    Args:
        scene: The scene.
        trajectory: The object reference.
        times: The run's tick times [s].
        references: The reference's positions (T, 3) and rotations (T, 3, 3) at ``times``
            (:func:`mic_pin.core.trajectory.sample_poses`), if already sampled.
    """
    out: list[RunEvent] = []
    t = np.asarray(times, dtype=float).reshape(-1)
    if t.size == 0 or not scene.grasps:
        return out
    p_ref, R_ref = sample_poses(trajectory, t) if references is None else references
    R_ref = np.asarray(R_ref, dtype=float)
    for g in scene.grasps:
        base, reach = _reach_of(scene.robots[g.arm])
        # (pose * placement) at every tick: R_ref r as one product of the stacked rows
        points = p_ref + (R_ref.reshape(-1, 3) @ np.asarray(g.placement.translation, dtype=float)).reshape(-1, 3)
        dist = np.linalg.norm(points - base, axis=1)
        beyond = np.flatnonzero(dist > reach * (1 + 1e-9))
        if beyond.size:
            k = int(beyond[0])
            out.append(
                RunEvent(
                    float(t[k]),
                    "unreachable_reference",
                    f"the reference puts grasp {g.arm} {dist[k]:.3f} m from its arm's first joint, beyond its "
                    f"reach of {reach:.3f} m",
                    arm=int(g.arm),
                    value=float(dist[k] - reach),
                )
            )
    return out


def _static_load(scene: Scene, state: State) -> list[SceneIssue]:
    """Own gravity torques (error) and those with the minimum-norm share of the object's weight (warning)."""
    robots, grasps = scene.robots, list(scene.grasps)
    if not robots or not np.any(scene.gravity):
        return []
    pose = state.object_pose
    p_G = pose.translation
    # G λ = -W_gravity: the wrenches (f, n) the EEs apply at the grasp origins, world-aligned, moved to the CoM
    cols, parts = [], []
    for g in grasps:
        B = g.wrench_basis
        R = pose.rotation @ g.placement.rotation
        r = (pose * g.placement).translation - p_G
        Ad = np.block([[np.eye(3), np.zeros((3, 3))], [pin.skew(r), np.eye(3)]])
        blk = np.block([[R, np.zeros((3, 3))], [np.zeros((3, 3)), R]]) @ B
        cols.append(Ad @ blk)
        parts.append(blk)
    W = -np.concatenate([scene.payload.mass * scene.gravity, np.zeros(3)])
    lam = np.linalg.lstsq(np.hstack(cols), W, rcond=None)[0]
    out: list[SceneIssue] = []
    k = 0
    for g, blk in zip(grasps, parts):
        i = int(g.arm)
        robot = robots[i]
        m = blk.shape[1]
        w = blk @ lam[k : k + m]
        k += m
        out.extend(_arm_load(i, robot, np.asarray(state.q[i], dtype=float), w, scene.torque_limits(i), scene.gravity))
    return out


def _arm_load(
    i: int, robot: Robot, q: np.ndarray, w: np.ndarray, limit: np.ndarray, gravity: np.ndarray
) -> list[SceneIssue]:
    model = robot.model.copy()
    model.gravity = pin.Motion(np.asarray(gravity, dtype=float), np.zeros(3))
    data = model.createData()
    g = pin.computeGeneralizedGravity(model, data, q)
    pin.computeJointJacobians(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    J = pin.getFrameJacobian(model, data, robot.ee_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    names = [str(model.names[j]) for j in range(1, model.njoints) for _ in range(model.nvs[j])]
    cases: list[tuple[np.ndarray, Severity, str]] = [
        (g, "error", "its own links"),
        (g + J.T @ w, "warning", "its links and its share"),
    ]
    for tau, severity, what in cases:
        ratio = np.abs(tau) / limit
        j = int(np.argmax(ratio))
        if ratio[j] > 1.0:
            share = (
                " (minimum-norm share of the object's weight; another share might fit)" if severity == "warning" else ""
            )
            return [
                SceneIssue(
                    "torque_cannot_hold",
                    severity,
                    f"arm {i} joint {names[j]} needs {abs(tau[j]):.3g} N m to hold {what} at t = 0{share}, its limit "
                    f"is {limit[j]:.3g} N m: raise the limit or change the configuration",
                    arm=i,
                    value=float(abs(tau[j])),
                )
            ]
    return []
