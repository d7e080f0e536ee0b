"""Cooperative tasks for n arms: a scene, an object reference and controller factories, run and scored in one call.

A :class:`CooperativeTask` bundles what every comparison needs: the plant (:class:`mic_pin.sim.Scene` and a
consistent initial :class:`mic_pin.sim.State`), the object reference (any ``sample(t) -> Reference``), the
impedance gains and a null-space posture. :meth:`CooperativeTask.make_controller` builds MIC, OIC or per-arm
impedance on the same task, each with *its own* models (optionally wrong: ``object_mass_scale``), and
:func:`run_task` simulates one of them and scores the run (:class:`TaskMetrics`).

Example (two Pandas carry a 2.5 kg box 8 cm beyond a wall; about 2 s of CPU):
    >>> from mic_pin.scenarios import run_task, two_panda_wall_task
    >>> task = two_panda_wall_task(box_mass=2.5, depth=0.08)
    >>> run = run_task(task, "mic")
    >>> round(run.metrics.contact_force_steady)  # k_p * 0.08 m, in series with the wall
    32

The metrics (units in brackets):

- object position error ``||p_ref - p||`` [m] (RMS over the run, RMS before the first contact, final) and
  orientation error ``||log3(R_ref R^T)||`` [rad];
- EE position error of each arm against its reference from the grasp constraints (25) [m] (worst arm);
- contact force: peak norm [N], steady normal force (mean over the last ``steady_window`` seconds) [N] and the
  impedance's prediction for it (:meth:`CooperativeTask.predicted_steady_force`);
- internal force: the null-space part (1 - G#G) F_e of the measured wrist wrenches, moved to the grasp points and
  written in grasp components; its force rows' norm [N] (two arms squeezing with ±s along their grasp axis give
  sqrt(2) s) and moment rows' norm [N m];
- stability: the run completed, the object came to rest (speed below ``rest_speed``) and the contact force settled
  over the steady window: a contact present at its start is never lost in it, and the mean normal force of its two
  halves differ by less than 5 % (or 1 N). (A drift or a chatter fails it; zero-mean sensor noise does not.)
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import pinocchio as pin

from mic_pin.core.control import Controller
from mic_pin.core.grasp import Grasp
from mic_pin.core.grasp_matrix import GraspMap
from mic_pin.core.payload import Payload
from mic_pin.core.trajectory import PointToPoint, Trajectory, ee_reference
from mic_pin.exceptions import InvalidInputError, SimulationError
from mic_pin.validation import as_positive

if TYPE_CHECKING:
    from controllers import ImpedanceGains
    from mic_pin.core.estimation import ContactForceEstimator
    from mic_pin.core.robots import Robot
    from mic_pin.scenarios.scenes import SceneSetup
    from mic_pin.sim import Scene, SimResult, Simulator, State, Wall
    from mic_pin.sim.simulator import Integrator

__all__ = [
    "CONTROLLER_KINDS",
    "ControllerKind",
    "CooperativeTask",
    "TaskMetrics",
    "TaskRun",
    "TaskSeries",
    "default_gains",
    "ee_positions",
    "evaluate_run",
    "internal_force_series",
    "run_task",
    "task_series",
    "three_panda_wall_task",
    "two_panda_wall_task",
    "wall_push_goal",
]

ControllerKind = Literal["mic", "oic", "impedance"]
CONTROLLER_KINDS: tuple[str, ...] = ("mic", "oic", "impedance")


def default_gains() -> ImpedanceGains:
    """The demo's object (and EE) impedance on the 6 full rows (x, y, z, rx, ry, rz).

    M_des = diag(5 kg, 0.5 kg m^2), k_d = diag(200 N s/m, 20 N m s/rad), k_p = diag(400 N/m, 40 N m/rad):
    the same ratios for both blocks (needed for the EE impedances to be the rigid image of the object's, see
    :mod:`controllers.mic`), natural frequency sqrt(80) = 8.9 rad/s, damping ratio 2.2.
    """
    from controllers import ImpedanceGains

    return ImpedanceGains(
        M_des=np.diag([5.0, 5.0, 5.0, 0.5, 0.5, 0.5]),
        k_d=np.diag([200.0, 200.0, 200.0, 20.0, 20.0, 20.0]),
        k_p=np.diag([400.0, 400.0, 400.0, 40.0, 40.0, 40.0]),
    )


@dataclass
class CooperativeTask:
    """n arms carrying one object along a reference: the plant and what every controller is given.

    Args:
        name: Label (figures, metrics).
        scene: The plant (arms, object, grasps, walls, gravity, actuators).
        initial_state: A state on the grasp constraints (e.g. from :func:`mic_pin.sim.solve_grasp_configuration`).
        trajectory: The object reference (CoM frame), ``sample(t) -> Reference``.
        gains: The impedance (M_des, k_d, k_p) on the 6 object rows; each EE uses the same (MIC, per-arm).
        duration: Default run length [s].
        posture_kp: Null-space posture stiffness [N m/rad] towards the initial configuration (redundant arms).
        posture_kd: Its damping [N m s/rad].
        wall_depth: How far [m] the reference ends beyond the wall (for :meth:`predicted_steady_force`), or None.
        description: One line for reports.

    Raises:
        InvalidInputError: a trajectory without ``sample``, gains of the wrong size, a wrong-size initial state.
    """

    name: str
    scene: Scene
    initial_state: State
    trajectory: Trajectory
    gains: ImpedanceGains = field(default_factory=default_gains)
    duration: float = 2.0
    posture_kp: float = 5.0
    posture_kd: float = 1.0
    wall_depth: float | None = None
    description: str = ""

    def __post_init__(self) -> None:
        if not callable(getattr(self.trajectory, "sample", None)):
            raise InvalidInputError(
                "CooperativeTask.trajectory must have sample(t) -> Reference", name="trajectory", value=self.trajectory
            )
        if self.gains.dim != 6:
            raise InvalidInputError(
                f"CooperativeTask.gains must have 6 rows (full object task), got {self.gains.dim}",
                name="gains",
                value=self.gains.dim,
            )
        n = self.scene.n_arms
        if len(self.initial_state.q) != n:
            raise InvalidInputError(
                f"initial_state holds {len(self.initial_state.q)} arms, the scene {n}",
                name="initial_state",
                value=len(self.initial_state.q),
            )
        self.duration = as_positive(self.duration, "CooperativeTask.duration")

    @property
    def n_arms(self) -> int:
        """Number of arms."""
        return self.scene.n_arms

    @property
    def wall(self) -> Wall | None:
        """The scene's first wall (None without walls)."""
        return self.scene.walls[0] if self.scene.walls else None

    # ------------------------------------------------------------------------------------------------------------
    def make_controller(
        self,
        kind: ControllerKind | str,
        *,
        object_mass_scale: float = 1.0,
        arm_mass_scale: float = 1.0,
        estimator: str | ContactForceEstimator | None = None,
        **kwargs: Any,
    ) -> Controller:
        """A fresh controller of ``kind`` on this task, with its own (possibly wrong) models.

        Args:
            kind: ``"mic"`` (:class:`controllers.MIC`), ``"oic"`` (:class:`controllers.OIC`) or ``"impedance"``
                (:class:`controllers.PerArmImpedance`).
            object_mass_scale: The controller believes the object's mass and inertia are this factor times the
                truth (> 0); per-arm impedance has no object model and ignores it.
            arm_mass_scale: Same for every link of every arm (:meth:`mic_pin.core.arm.Arm.with_mass_scale`).
            estimator: Contact-force estimator (name or instance, see :func:`mic_pin.core.estimation.make_estimator`)
                for MIC / OIC; default: MIC ``"velocity_difference"`` (A.3), OIC ``"commanded"`` (A.2).
            **kwargs: Passed to the controller's constructor (e.g. ``internal_force``, ``weights``).

        Raises:
            InvalidInputError: unknown ``kind``.
            NotPositiveError: a non-positive mass scale.
        """
        from controllers import MIC, OIC, PerArmImpedance, PostureTask
        from mic_pin.core.arm import Arm

        if kind not in CONTROLLER_KINDS:
            raise InvalidInputError(
                f"unknown controller kind {kind!r}; valid: {', '.join(CONTROLLER_KINDS)}", name="kind", value=kind
            )
        s_obj = as_positive(object_mass_scale, "object_mass_scale")
        s_arm = as_positive(arm_mass_scale, "arm_mass_scale")
        arms = [Arm(r, task="full") for r in self.scene.robots]
        if s_arm != 1.0:
            arms = [a.with_mass_scale(s_arm) for a in arms]
        posture = [
            PostureTask(q0=np.array(q, dtype=float), kp=self.posture_kp, kd=self.posture_kd)
            for q in self.initial_state.q
        ]
        grasps = list(self.scene.grasps)
        if kind == "impedance":
            return PerArmImpedance(arms, grasps, self.trajectory, self.gains, posture=posture, **kwargs)
        true = self.scene.payload
        model = Payload(mass=true.mass * s_obj, inertia=true.inertia * s_obj, shape=true.shape, name=true.name)
        common: dict[str, Any] = {"posture": posture, "gravity": self.scene.gravity, **kwargs}
        if kind == "mic":
            return MIC(
                arms, model, grasps, self.trajectory, self.gains, estimator=estimator or "velocity_difference", **common
            )
        return OIC(arms, model, grasps, self.trajectory, self.gains, estimator=estimator or "commanded", **common)

    def simulator(
        self, dt: float = 1e-3, control_period: float | None = None, integrator: Integrator = "rk4", **kwargs: Any
    ) -> Simulator:
        """A :class:`mic_pin.sim.Simulator` of this task's scene (physics step ``dt`` [s], control period [s])."""
        from mic_pin.sim import Simulator

        return Simulator(self.scene, dt=dt, control_period=control_period, integrator=integrator, **kwargs)

    def predicted_steady_force(self, kind: ControllerKind | str) -> float | None:
        """The steady normal contact force [N] the impedance predicts at the end of the reference.

        With the reference ``wall_depth`` beyond the wall, the object's stiffness k_p along the wall normal in
        series with the wall (stiffness k_w per touching contact point, K of them):

        .. math:: F = \\frac{k\\, K k_w}{k + K k_w}\\, d, \\qquad k = k_p \\ \\text{(MIC, OIC)}, \\quad
                  k = n\\, k_p \\ \\text{(per-arm impedance: n EE springs in parallel)}

        None without a wall or ``wall_depth``. The touching points are those on the object's leading face.
        """
        wall = self.wall
        if wall is None or self.wall_depth is None:
            return None
        n_hat = wall.normal
        kp = float(n_hat @ self.gains.k_p[:3, :3] @ n_hat)
        if kind == "impedance":
            kp *= self.n_arms
        K = self._leading_points()
        kw = K * wall.stiffness
        return kp * kw / (kp + kw) * float(self.wall_depth)

    def _leading_points(self) -> int:
        wall = self.wall
        assert wall is not None
        pts = np.asarray(self.scene.contact_points, dtype=float).reshape(-1, 3)
        if pts.shape[0] == 0:
            return 0
        R = self.initial_state.object_pose.rotation
        depth = (wall.point - (self.initial_state.object_pose.translation + pts @ R.T)) @ wall.normal
        return int(np.sum(depth > depth.max() - 1e-9))


# ----------------------------------------------------------------------------------------------------------------
# Ready-made tasks
# ----------------------------------------------------------------------------------------------------------------


def wall_push_goal(start: pin.SE3, wall: Wall, contact_points: np.ndarray, depth: float) -> pin.SE3:
    """The object pose that puts its leading contact point ``depth`` [m] beyond ``wall`` (same orientation).

    The object translates along -normal by the gap between its leading point and the wall plus ``depth``.
    """
    pts = np.asarray(contact_points, dtype=float).reshape(-1, 3)
    if pts.shape[0] == 0:
        raise InvalidInputError("wall_push_goal needs contact points", name="contact_points")
    world = start.translation + pts @ start.rotation.T
    penetration = float(np.max((wall.point - world) @ wall.normal))  # < 0: a gap
    shift = (-penetration + float(depth)) * (-wall.normal)
    return pin.SE3(start.rotation.copy(), start.translation + shift)


def _wall_push_task(
    setup: SceneSetup,
    name: str,
    depth: float,
    move_time: float,
    duration: float,
    gains: ImpedanceGains | None,
    describe: Callable[[pin.SE3, pin.SE3], str],
) -> CooperativeTask:
    """The task of pushing the object of ``setup`` from its initial pose into the scene's first wall: a
    point-to-point reference of ``move_time`` [s] ending ``depth`` [m] beyond it (:func:`wall_push_goal`), then a
    hold; ``describe(start, goal)`` gives the description.
    """
    scene = setup.scene
    x0 = setup.state.object_pose
    goal = wall_push_goal(x0, scene.walls[0], np.asarray(scene.contact_points), depth)
    return CooperativeTask(
        name=name,
        scene=scene,
        initial_state=setup.state,
        trajectory=PointToPoint(x0, goal, move_time),
        gains=gains or default_gains(),
        duration=duration,
        wall_depth=depth,
        description=describe(x0, goal),
    )


def two_panda_wall_task(
    *,
    box_mass: float = 2.5,
    box_size: tuple[float, float, float] = (0.2, 0.2, 0.2),
    box_position: tuple[float, float, float] = (0.45, 0.0, 0.4),
    wall_gap: float = 0.1,
    depth: float = 0.08,
    move_time: float = 1.0,
    duration: float = 2.0,
    wall_stiffness: float = 1e5,
    wall_damping: float = 200.0,
    gains: ImpedanceGains | None = None,
    with_geometry: bool = False,
) -> CooperativeTask:
    """Two Pandas with rigid grasps carry a box into a wall (:func:`mic_pin.scenarios.scenes.two_panda_box_scene`).

    The box starts ``wall_gap`` [m] from the wall; a minimum-jerk segment of ``move_time`` [s] ends with its front
    face ``depth`` [m] beyond the wall plane (the object never gets there: it hits the wall and settles against
    it), then the reference holds.

    Args:
        box_mass: [kg]. box_size: [m]. box_position: initial CoM [m].
        wall_gap: Initial gap between the box front and the wall [m].
        depth: Where the reference ends beyond the wall [m].
        move_time: Duration of the point-to-point segment [s].
        duration: Default run length [s].
        wall_stiffness: Penalty stiffness per contact point [N/m]. wall_damping: [N s/m].
        gains: Impedance (default :func:`default_gains`).
        with_geometry: Load meshes (for replays).
    """
    from mic_pin.scenarios.scenes import panda_box_scene

    setup = panda_box_scene(
        box_size=box_size,
        box_mass=box_mass,
        box_position=box_position,
        wall_gap=wall_gap,
        wall_stiffness=wall_stiffness,
        wall_damping=wall_damping,
        with_geometry=with_geometry,
    )
    return _wall_push_task(
        setup,
        "two_panda_wall",
        depth,
        move_time,
        duration,
        gains,
        lambda x0, goal: (
            f"two Pandas, rigid grasps, {box_mass:g} kg box moved "
            f"{goal.translation[0] - x0.translation[0]:.3g} m in {move_time:g} s into a wall "
            f"{wall_gap:g} m ahead (reference {depth:g} m beyond it)"
        ),
    )


def three_panda_wall_task(
    *,
    box_mass: float = 3.0,
    box_size: tuple[float, float, float] = (0.2, 0.2, 0.2),
    box_position: tuple[float, float, float] = (0.45, 0.0, 0.4),
    side_separation: float = 1.0,
    third_base_x: float = 0.0,
    wall_gap: float = 0.1,
    depth: float = 0.08,
    move_time: float = 1.0,
    duration: float = 2.0,
    wall_stiffness: float = 1e5,
    wall_damping: float = 200.0,
    gains: ImpedanceGains | None = None,
    with_geometry: bool = False,
) -> CooperativeTask:
    """Three Pandas with rigid grasps (on the box's -y, +y and top faces) push it into a wall at +x.

    Arms 0 and 1 stand as in :func:`two_panda_wall_task`; arm 2's base is at (``third_base_x``, 0, 0) facing +x,
    behind the box, its hand on the top face pointing down (the Panda's home orientation). (A hand on the rear face
    pointing +x does not fit: the Panda cannot fold its wrist that close to its base.) The scene is
    :func:`mic_pin.scenarios.scenes.panda_box_scene` with its third arm (built with the :class:`mic_pin.sim.Scene` API).
    Other arguments as :func:`two_panda_wall_task`.
    """
    from mic_pin.scenarios.scenes import panda_box_scene

    setup = panda_box_scene(
        box_size=box_size,
        box_mass=box_mass,
        box_position=box_position,
        base_separation=side_separation,
        third_base_x=third_base_x,
        wall_gap=wall_gap,
        wall_stiffness=wall_stiffness,
        wall_damping=wall_damping,
        with_geometry=with_geometry,
    )
    return _wall_push_task(
        setup,
        "three_panda_wall",
        depth,
        move_time,
        duration,
        gains,
        lambda x0, goal: (
            f"three Pandas (two at the sides, one behind on the top face), rigid grasps, {box_mass:g} kg "
            f"box pushed into a wall {wall_gap:g} m ahead (reference {depth:g} m beyond it)"
        ),
    )


# ----------------------------------------------------------------------------------------------------------------
# Running and scoring
# ----------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TaskMetrics:
    """Scores of one run (see the module docstring for the definitions).

    Attributes:
        completed: The simulation reached its end (no divergence / constraint violation).
        stable: Completed, at rest at the end, contact force settled.
        error: The simulation error's message when not completed.
        object_error_rms: RMS object position error over the run [m].
        object_error_rms_free: RMS object position error before the first contact [m] (whole run without one).
        object_error_final: Object position error at the end [m].
        object_rotation_error_rms: RMS object orientation error [rad].
        object_rotation_error_final: [rad].
        ee_error_rms: Largest over the arms of the RMS EE position error [m].
        ee_error_rms_free: The same before the first contact [m].
        ee_error_final: Largest EE position error at the end [m].
        t_contact: First time the contact force exceeds 1 N [s], or None.
        contact_force_peak: Largest contact force norm [N].
        contact_force_steady: Mean normal contact force over the steady window [N].
        contact_force_predicted: The impedance's prediction of it [N] (None when undefined).
        contact_force_spread: Peak-to-peak normal force over the steady window [N].
        internal_force_rms: RMS of the internal force (force rows) over the run [N].
        internal_force_peak: [N].
        internal_force_steady: Mean over the steady window [N].
        internal_moment_peak: Largest internal moment (moment rows) [N m].
        final_speed: Object CoM speed at the end [m/s].
        contact_losses: Times the contact was lost (after the first contact).
        torque_saturated: Any commanded joint torque beyond the actuator limit.
        wall_time: Simulation wall time [s].
    """

    completed: bool
    stable: bool
    error: str | None
    object_error_rms: float
    object_error_rms_free: float
    object_error_final: float
    object_rotation_error_rms: float
    object_rotation_error_final: float
    ee_error_rms: float
    ee_error_rms_free: float
    ee_error_final: float
    t_contact: float | None
    contact_force_peak: float
    contact_force_steady: float
    contact_force_predicted: float | None
    contact_force_spread: float
    internal_force_rms: float
    internal_force_peak: float
    internal_force_steady: float
    internal_moment_peak: float
    final_speed: float
    contact_losses: int
    torque_saturated: bool
    wall_time: float

    def as_dict(self) -> dict[str, Any]:
        """JSON-serialisable (floats, bools, None)."""
        return asdict(self)


@dataclass(frozen=True)
class TaskSeries:
    """Derived time series of one run (time along axis 0).

    Attributes:
        t: Time [s], (T,).
        object_error: Object position error p_ref - p [m], (T, 3).
        object_rotation_error: log3(R_ref R^T) [rad], (T, 3).
        ee_error: Per arm, EE position error norm [m], (T, n).
        contact_normal: Normal contact force on the object (along the wall's outward normal) [N], (T,).
        internal_force: Norm of the internal force rows [N], (T,).
        internal_moment: Norm of the internal moment rows [N m], (T,).
    """

    t: np.ndarray
    object_error: np.ndarray
    object_rotation_error: np.ndarray
    ee_error: np.ndarray
    contact_normal: np.ndarray
    internal_force: np.ndarray
    internal_moment: np.ndarray


@dataclass
class TaskRun:
    """One simulated run of a task: the record, derived series and metrics.

    Attributes:
        task: The task.
        label: Controller label (e.g. ``"mic"``, ``"oic x1.3"``).
        result: The plant's :class:`mic_pin.sim.SimResult` (partial when the run stopped early).
        series: The :class:`TaskSeries`.
        metrics: The :class:`TaskMetrics`.
    """

    task: CooperativeTask
    label: str
    result: SimResult
    series: TaskSeries
    metrics: TaskMetrics


def run_task(
    task: CooperativeTask,
    controller: ControllerKind | str | Controller = "mic",
    *,
    duration: float | None = None,
    dt: float = 1e-3,
    control_period: float | None = None,
    integrator: Integrator = "rk4",
    object_mass_scale: float = 1.0,
    progress: bool = False,
    warm_start: bool = True,
    label: str | None = None,
    steady_window: float = 0.3,
    rest_speed: float = 5e-3,
    simulator_options: dict[str, Any] | None = None,
    **controller_kwargs: Any,
) -> TaskRun:
    """Simulate ``task`` under ``controller`` and score the run.

    A run that diverges or breaks a grasp is not an error here: it is returned with ``metrics.completed`` (and
    ``stable``) False and its partial record.

    Args:
        task: The task.
        controller: A kind (``"mic"``, ``"oic"``, ``"impedance"``, built by :meth:`CooperativeTask.make_controller`)
            or any controller instance.
        duration: Run length [s] (default ``task.duration``).
        dt: Physics step [s].
        control_period: Controller period [s] (default ``dt``).
        integrator: ``"euler"``, ``"rk2"`` or ``"rk4"``.
        object_mass_scale: For a kind: the controller's object-mass factor (mismatch study).
        progress: Show a progress bar while simulating.
        warm_start: Start as if the controller had been running: its command on the initial measurement is the
            torque applied before t = 0 (:meth:`mic_pin.sim.Simulator.run`), so the first tick measures no
            phantom wrench of limp arms hanging on the object. False: the plant's zero torque before t = 0.
        label: Name of the run (default: the kind, with the mass factor when not 1).
        steady_window: Length of the final window for the steady metrics [s].
        rest_speed: Object speed [m/s] below which the object counts as at rest.
        simulator_options: Further :class:`mic_pin.sim.Simulator` arguments (e.g. ``noise=SensorNoise(...)``).
        **controller_kwargs: Passed to :meth:`CooperativeTask.make_controller`.

    Raises:
        InvalidInputError: unknown kind or bad arguments.
    """
    if isinstance(controller, str):
        ctl = task.make_controller(controller, object_mass_scale=object_mass_scale, **controller_kwargs)
        kind: str | None = controller
        name = label or (controller if object_mass_scale == 1.0 else f"{controller} x{object_mass_scale:g}")
    else:
        ctl, kind = controller, getattr(controller, "name", None)
        name = label or type(controller).__name__
    sim = task.simulator(dt=dt, control_period=control_period, integrator=integrator, **(simulator_options or {}))
    run_for = task.duration if duration is None else as_positive(duration, "duration")
    start = time.perf_counter()
    err: str | None = None
    try:
        result = sim.run(ctl, run_for, task.initial_state, progress=progress, warm_start=warm_start)
    except SimulationError as e:
        partial = getattr(e, "result", None)
        if partial is None:  # pragma: no cover - the simulator always attaches one
            raise
        result, err = partial, f"{type(e).__name__}: {e}"
    wall = time.perf_counter() - start
    series = task_series(task, result)
    predicted = task.predicted_steady_force(kind) if kind in CONTROLLER_KINDS else None
    metrics = evaluate_run(
        task,
        result,
        series,
        error=err,
        predicted=predicted,
        steady_window=steady_window,
        rest_speed=rest_speed,
        wall_time=wall,
    )
    return TaskRun(task=task, label=name, result=result, series=series, metrics=metrics)


def task_series(task: CooperativeTask, result: SimResult) -> TaskSeries:
    """The derived series of a recorded run (see :class:`TaskSeries`)."""
    t = np.asarray(result["t"], dtype=float)
    T = t.shape[0]
    pos = np.asarray(result["object_position"], dtype=float)
    quat = np.asarray(result["object_quaternion"], dtype=float)
    rots = [pin.Quaternion(q[3], q[0], q[1], q[2]).normalized().toRotationMatrix() for q in quat]
    refs = [task.trajectory.sample(float(tk)) for tk in t]
    e_obj = np.array([r.position for r in refs]) - pos if T else np.zeros((0, 3))
    e_rot = np.array([pin.log3(r.rotation @ R.T) for r, R in zip(refs, rots)]) if T else np.zeros((0, 3))
    n = task.n_arms
    ee_pos = ee_positions(result, task.scene.robots)
    ee = np.zeros((T, n))
    for i, g in enumerate(task.scene.grasps):
        p_ref = np.array([ee_reference(r, g).position for r in refs]).reshape(T, 3)
        ee[:, i] = np.linalg.norm(p_ref - ee_pos[i], axis=1)
    wall = task.wall
    cf = np.asarray(result["contact_force"], dtype=float)
    fn = cf[:, :3] @ wall.normal if wall is not None else np.linalg.norm(cf[:, :3], axis=1)
    f_int, n_int = internal_force_series(task.scene.grasps, result, ee_pos)
    return TaskSeries(
        t=t,
        object_error=e_obj,
        object_rotation_error=e_rot,
        ee_error=ee,
        contact_normal=fn,
        internal_force=f_int,
        internal_moment=n_int,
    )


def ee_positions(result: SimResult, robots: Sequence[Robot]) -> list[np.ndarray]:
    """Per arm, the EE frame origin [m] in the world at every recorded tick (forward kinematics of ``q{i}``)."""
    out = []
    for i, robot in enumerate(robots):
        data = robot.model.createData()
        q = np.asarray(result[f"q{i}"], dtype=float)
        pts = np.zeros((q.shape[0], 3))
        for k in range(q.shape[0]):
            pin.forwardKinematics(robot.model, data, q[k])
            pts[k] = pin.updateFramePlacement(robot.model, data, robot.ee_frame_id).translation
        out.append(pts)
    return out


def internal_force_series(
    grasps: Sequence[Grasp], result: SimResult, ee_pos: Sequence[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """Norms of the force and moment rows of (1 - G#G) F_e for the measured wrist wrenches, per tick.

    Each measured wrench (on the object, at EE i's origin, world-aligned) is moved to its grasp point at the
    measured object pose and written in that grasp's components; G is built from the true grasps (unit weights).

    Args:
        grasps: The grasps (true placements).
        result: The recorded run (``t``, ``object_position``, ``object_quaternion``, ``wrist_wrench{i}``).
        ee_pos: Per arm, its EE origin [m] at every tick (:func:`ee_positions`).

    Returns:
        (internal force [N], internal moment [N m]), each (T,).
    """
    t = np.asarray(result["t"])
    T = t.shape[0]
    gmap = GraspMap(list(grasps), task="full")
    pos = np.asarray(result["object_position"], dtype=float)
    quat = np.asarray(result["object_quaternion"], dtype=float)
    wr = [np.asarray(result[f"wrist_wrench{i}"], dtype=float) for i in range(len(grasps))]
    f_out, n_out = np.zeros(T), np.zeros(T)
    lin_mask = np.concatenate([np.arange(sl.stop - sl.start) < 3 for sl in gmap.slices])
    for k in range(T):
        R = pin.Quaternion(quat[k, 3], quat[k, 0], quat[k, 1], quat[k, 2]).normalized().toRotationMatrix()
        gm = gmap.update(pin.SE3(R, pos[k]))
        comps = []
        for i in range(len(grasps)):
            w = wr[i][k]
            r = ee_pos[i][k] - (pos[k] + gm.levers[i])  # EE origin relative to the grasp point
            w_g = np.concatenate([w[:3], w[3:] + np.cross(r, w[:3])])
            comps.append(gm.bases[i].T @ w_g)
        f_int = gm.project(np.concatenate(comps))
        f_out[k] = float(np.linalg.norm(f_int[lin_mask]))
        n_out[k] = float(np.linalg.norm(f_int[~lin_mask]))
    return f_out, n_out


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else math.nan


def evaluate_run(
    task: CooperativeTask,
    result: SimResult,
    series: TaskSeries | None = None,
    *,
    error: str | None = None,
    predicted: float | None = None,
    steady_window: float = 0.3,
    rest_speed: float = 5e-3,
    wall_time: float = math.nan,
) -> TaskMetrics:
    """Score a recorded run (see :class:`TaskMetrics`)."""
    s = series if series is not None else task_series(task, result)
    t = s.t
    completed = error is None and bool(result.metadata.get("completed", True))
    e = np.linalg.norm(s.object_error, axis=1)
    er = np.linalg.norm(s.object_rotation_error, axis=1)
    cf = np.asarray(result["contact_force"], dtype=float)
    fnorm = np.linalg.norm(cf[:, :3], axis=1)
    touching = fnorm > 1.0
    k_c = int(np.argmax(touching)) if touching.any() else None
    free = slice(0, k_c if k_c is not None else len(t))
    steady = t >= t[-1] - steady_window if len(t) else np.zeros(0, dtype=bool)
    fn_steady = s.contact_normal[steady]
    losses = 0
    if k_c is not None:
        tc = touching[k_c:]
        losses = int(np.sum(tc[:-1] & ~tc[1:]))
    speed = float(np.linalg.norm(np.asarray(result["object_twist"])[-1, :3])) if len(t) else math.nan
    mean_fn = float(np.mean(fn_steady)) if fn_steady.size else math.nan
    spread = float(np.ptp(fn_steady)) if fn_steady.size else math.nan
    settled = False
    if fn_steady.size >= 2:
        half = fn_steady.size // 2
        drift = abs(float(np.mean(fn_steady[half:])) - float(np.mean(fn_steady[:half])))
        steady_touch = touching[steady]
        kept = bool(steady_touch.all() or not steady_touch[0])
        settled = kept and drift <= max(1.0, 0.05 * abs(mean_fn))
    sat = False
    for i in range(task.n_arms):
        lim = task.scene.torque_limits(i)
        sat = sat or bool(np.any(np.abs(np.asarray(result[f"tau_cmd{i}"])) > lim))
    ee_free = s.ee_error[free]
    return TaskMetrics(
        completed=completed,
        stable=bool(completed and speed < rest_speed and settled),
        error=error,
        object_error_rms=_rms(e),
        object_error_rms_free=_rms(e[free]),
        object_error_final=float(e[-1]) if e.size else math.nan,
        object_rotation_error_rms=_rms(er),
        object_rotation_error_final=float(er[-1]) if er.size else math.nan,
        ee_error_rms=float(max(_rms(s.ee_error[:, i]) for i in range(task.n_arms))),
        ee_error_rms_free=float(max(_rms(ee_free[:, i]) for i in range(task.n_arms))),
        ee_error_final=float(np.max(s.ee_error[-1])) if len(t) else math.nan,
        t_contact=None if k_c is None else float(t[k_c]),
        contact_force_peak=float(np.max(fnorm)) if fnorm.size else 0.0,
        contact_force_steady=mean_fn,
        contact_force_predicted=predicted,
        contact_force_spread=spread,
        internal_force_rms=_rms(s.internal_force),
        internal_force_peak=float(np.max(s.internal_force)) if len(t) else math.nan,
        internal_force_steady=float(np.mean(s.internal_force[steady])) if fn_steady.size else math.nan,
        internal_moment_peak=float(np.max(s.internal_moment)) if len(t) else math.nan,
        final_speed=speed,
        contact_losses=losses,
        torque_saturated=sat,
        wall_time=float(wall_time),
    )
