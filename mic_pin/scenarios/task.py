"""Cooperative tasks for n arms: a scene, an object reference and controller factories, run and scored in one call.

A :class:`CooperativeTask` bundles what every comparison needs: the plant (:class:`mic_pin.sim.Scene` and a
consistent initial :class:`mic_pin.sim.State`), the object reference (any ``sample(t) -> Reference``), the
impedance gains and a null-space posture. :meth:`CooperativeTask.make_controller` builds MIC, OIC or per-arm
impedance on the same task, each with *its own* models (optionally wrong: ``object_mass_scale``), and
:func:`run_task` simulates one of them and scores the run (:class:`~mic_pin.scenarios.metrics.TaskMetrics`, defined
in :mod:`mic_pin.scenarios.metrics`). Ready-made tasks: :mod:`mic_pin.scenarios.wall_tasks`.

Example (two Pandas carry a 2.5 kg box 8 cm beyond a wall):
    >>> from mic_pin.scenarios import run_task, two_panda_wall_task
    >>> task = two_panda_wall_task(box_mass=2.5, depth=0.08)
    >>> run = run_task(task, "mic")
    >>> round(run.metrics.contact_force_steady)  # k_p * 0.08 m, in series with the wall
    32
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Final, Literal, NamedTuple

import numpy as np

from mic_pin.core.control import Controller
from mic_pin.core.events import EventSummary, summarise_events, warn_events
from mic_pin.core.payload import Payload
from mic_pin.core.trajectory import Trajectory, sample_poses
from mic_pin.exceptions import InvalidInputError, SimulationError
from mic_pin.scenarios.checks import CheckMode, CheckTolerances, SceneIssue, check_scene, enforce, reach_events
from mic_pin.scenarios.metrics import (
    ChatterThresholds,
    TaskMetrics,
    TaskSeries,
    evaluate_run,
    task_series,
    warm_start_event,
)
from mic_pin.sim.scene import points_in_world
from mic_pin.validation import as_positive

if TYPE_CHECKING:
    from controllers import ImpedanceGains
    from mic_pin.core.estimation import ContactForceEstimator
    from mic_pin.mujoco import MujocoSimulator
    from mic_pin.sim import Integrator, Scene, SimResult, Simulator, State, Wall

__all__ = [
    "CONTROLLER_KINDS",
    "DEFAULT_CONTROL_PERIOD",
    "PLANTS",
    "RUN_WARNING_KINDS",
    "ControllerKind",
    "CooperativeTask",
    "SteadyForcePrediction",
    "TaskRun",
    "default_gains",
    "run_task",
]

ControllerKind = Literal["mic", "oic", "impedance"]
CONTROLLER_KINDS: tuple[str, ...] = ("mic", "oic", "impedance")
#: run_task's control period when none is given [s], whatever the physics step.
DEFAULT_CONTROL_PERIOD: Final[float] = 1e-3
#: The event kinds run_task emits as RunWarning (contact losses, part of every wall push, are only summarised).
RUN_WARNING_KINDS: Final[tuple[str, ...]] = (
    "torque_saturation",
    "joint_limit",
    "velocity_limit",
    "qp_fallback",
    "unreachable_reference",
    "measurement_rejected",
    "warm_start_not_converged",
)
#: The plants :func:`run_task` can simulate on: mic-pin's own (Pinocchio) and MuJoCo's (``mic-pin[mujoco]``).
PLANTS: tuple[str, ...] = ("pinocchio", "mujoco")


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
        gains: The impedance (M_des, k_d, k_p) on the 6 object rows; each EE uses the same (MIC, per-arm). In a
            planar scene (``scene.planar``) 3 rows (x, y, theta_z) instead: the controllers run the planar object
            task and each arm its planar grasp rows (:func:`mic_pin.core.arm.grasp_task` with ``planar=True``).
        duration: Default run length [s].
        posture_kp: Null-space posture stiffness [N m/rad] towards the initial configuration (redundant arms).
        posture_kd: Its damping [N m s/rad].
        wall_depth: How far [m] the reference ends beyond the wall, or None (for descriptions: the force prediction
            measures the depth on the reference itself, :meth:`steady_force_prediction`).
        description: One line for reports.
        checks: The scene checks at construction (:mod:`mic_pin.scenarios.checks`): ``"strict"`` (default: errors
            raise, warnings warn), ``"warn"`` (everything warns) or ``"off"``.

    Raises:
        InvalidInputError: a trajectory without ``sample``, gains of the wrong size, a wrong-size initial state, an
            unknown ``checks``.
        SceneCheckError: with ``checks="strict"``, a scene check of severity "error" fails (object inside a wall,
            reference out of reach, torque limits below the arms' own gravity torques).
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
    checks: CheckMode | str = "strict"

    def __post_init__(self) -> None:
        if not callable(getattr(self.trajectory, "sample", None)):
            raise InvalidInputError(
                "CooperativeTask.trajectory must have sample(t) -> Reference", name="trajectory", value=self.trajectory
            )
        if self.gains.dim != 6 and not (self.gains.dim == 3 and self.scene.planar):
            raise InvalidInputError(
                "CooperativeTask.gains must have 6 rows (full object task), or 3 (x, y, theta_z) in a planar scene, "
                f"got {self.gains.dim} (planar scene: {self.scene.planar})",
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
        if self.checks != "off":
            enforce(self.check(), self.checks, stacklevel=4)
        else:
            enforce((), self.checks)

    def check(self, tolerances: CheckTolerances | None = None) -> list[SceneIssue]:
        """The scene checks of :mod:`mic_pin.scenarios.checks` on this task (its initial state and reference)."""
        return check_scene(self.scene, self.initial_state, self.trajectory, self.duration, tolerances)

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
                for MIC / OIC; default (None): MIC ``"velocity_difference"`` (A.3), OIC ``"commanded"`` (A.2), each
                low-passed with :data:`mic_pin.core.estimation.DEFAULT_FILTER_TIME_CONSTANT`.
            **kwargs: Passed to the controller's constructor (e.g. ``internal_force``, ``weights``).

        Each arm controls the task rows its grasp passes (:func:`mic_pin.core.arm.grasp_task`): the full EE frame
        for a rigid grasp, the EE position for a pivot.

        Raises:
            InvalidInputError: unknown ``kind``.
            ArmTaskError: an arm has fewer joints than its grasp's task rows (names the arm and the fix).
            NotPositiveError: a non-positive mass scale.
        """
        from controllers import MIC, OIC, PerArmImpedance, PostureTask
        from mic_pin.core.arm import Arm, grasp_tasks

        if kind not in CONTROLLER_KINDS:
            raise InvalidInputError(
                f"unknown controller kind {kind!r}; valid: {', '.join(CONTROLLER_KINDS)}", name="kind", value=kind
            )
        s_obj = as_positive(object_mass_scale, "object_mass_scale")
        s_arm = as_positive(arm_mass_scale, "arm_mass_scale")
        # each arm's task rows from its grasp: a pivot passes forces only (position rows); ArmTaskError when an
        # arm has fewer joints than its rows
        planar = self.gains.dim == 3
        tasks = grasp_tasks(self.scene.robots, self.scene.grasps, planar=planar)
        arms = [Arm(r, task=t) for r, t in zip(self.scene.robots, tasks)]
        if s_arm != 1.0:
            arms = [a.with_mass_scale(s_arm) for a in arms]
        posture = [
            PostureTask(q0=np.array(q, dtype=float), kp=self.posture_kp, kd=self.posture_kd)
            for q in self.initial_state.q
        ]
        grasps = list(self.scene.grasps)
        if planar:
            kwargs.setdefault("task", "planar")
        if kind == "impedance":
            return PerArmImpedance(arms, grasps, self.trajectory, self.gains, posture=posture, **kwargs)
        true = self.scene.payload
        model = Payload(mass=true.mass * s_obj, inertia=true.inertia * s_obj, shape=true.shape, name=true.name)
        common: dict[str, Any] = {"posture": posture, "gravity": self.scene.gravity, **kwargs}
        if kind == "mic":
            return MIC(arms, model, grasps, self.trajectory, self.gains, estimator=estimator, **common)
        return OIC(arms, model, grasps, self.trajectory, self.gains, estimator=estimator, **common)

    def simulator(
        self, dt: float = 1e-3, control_period: float | None = None, integrator: Integrator = "rk4", **kwargs: Any
    ) -> Simulator:
        """A :class:`mic_pin.sim.Simulator` of this task's scene (physics step ``dt`` [s], control period [s])."""
        from mic_pin.sim import Simulator

        return Simulator(self.scene, dt=dt, control_period=control_period, integrator=integrator, **kwargs)

    def predicted_steady_force(self, kind: ControllerKind | str, *, rigid_walls: bool = False) -> float | None:
        """The steady normal contact force [N] the impedance predicts, or None (see :meth:`steady_force_prediction`)."""
        return self.steady_force_prediction(kind, rigid_walls=rigid_walls).force

    def steady_force_prediction(
        self, kind: ControllerKind | str, *, rigid_walls: bool = False
    ) -> SteadyForcePrediction:
        """The steady normal contact force the impedance predicts at the end of the run, with its depth or a reason.

        The depth d is how far the reference's pose at the end of the run (``sample(initial time + duration)``)
        puts the object's leading contact point beyond the wall it reaches deepest. The object's stiffness k_p along
        the wall normal in series with the wall (stiffness k_w per touching contact point, K of them):

        .. math:: F = \\frac{k\\, K k_w}{k + K k_w}\\, d, \\qquad k = k_p \\ \\text{(MIC, OIC)}, \\quad
                  k = n\\, k_p \\ \\text{(per-arm impedance: n EE springs in parallel)}

        The touching points are those on the object's leading face (at the reference's final pose). With
        ``rigid_walls`` (a plant whose walls are rigid contacts, e.g. MuJoCo's ``walls="contact"``) the wall's
        stiffness is infinite and F = k d. ``force`` is
        None, with the ``reason``, without walls or contact points and when the reference never goes beyond a wall
        (d <= 0: the object stops short of it, no steady contact); d = 0 predicts 0 N.
        """
        pts = np.asarray(self.scene.contact_points, dtype=float).reshape(-1, 3)
        if not self.scene.walls or pts.shape[0] == 0:
            return SteadyForcePrediction(None, None, "no walls" if not self.scene.walls else "no contact points")
        end = self.trajectory.sample(float(self.initial_state.t) + self.duration).pose
        P = points_in_world(end, pts)
        depths = [float(w.penetration(P).max()) for w in self.scene.walls]
        k = int(np.argmax(depths))
        wall, d = self.scene.walls[k], depths[k]
        if d < 0.0:
            return SteadyForcePrediction(
                None,
                d,
                f"the reference ends {1e3 * -d:.1f} mm before wall {k} ({wall.name}): it never reaches a wall",
            )
        n_hat = wall.normal
        rows = 2 if self.gains.dim == 3 else 3  # the linear rows: x, y in a planar task
        kp = float(n_hat[:rows] @ self.gains.k_p[:rows, :rows] @ n_hat[:rows])
        if kind == "impedance":
            kp *= self.n_arms
        pen = wall.penetration(P)
        if rigid_walls:
            return SteadyForcePrediction(kp * d, d, "")
        kw = int(np.sum(pen > pen.max() - 1e-9)) * wall.stiffness
        return SteadyForcePrediction(kp * kw / (kp + kw) * d, d, "")


class SteadyForcePrediction(NamedTuple):
    """The impedance's prediction of the steady contact force (:meth:`CooperativeTask.steady_force_prediction`).

    Attributes:
        force: The steady normal contact force [N], or None when there is none to predict.
        depth: How far the reference's final pose puts the leading contact point beyond the wall [m] (< 0: short
            of it), or None without walls or contact points.
        reason: Why ``force`` is None ("" when it is not).
    """

    force: float | None
    depth: float | None
    reason: str


@dataclass
class TaskRun:
    """One simulated run of a task: the record, derived series and metrics.

    Attributes:
        task: The task.
        label: Controller label (e.g. ``"mic"``, ``"oic x1.3"``).
        result: The plant's :class:`mic_pin.sim.SimResult` (partial when the run stopped early).
        series: The :class:`TaskSeries`.
        metrics: The :class:`TaskMetrics`.
        controller: The controller that ran (its backend, e.g. ``run.controller.backend`` for MIC, its settings).
        events: The run's events per kind (count, first time, first message), from ``result.events``.
        prediction: The steady contact force prediction with its reason (None for a controller instance).
    """

    task: CooperativeTask
    label: str
    result: SimResult
    series: TaskSeries
    metrics: TaskMetrics
    controller: Controller | None = None
    events: dict[str, EventSummary] = field(default_factory=dict)
    prediction: SteadyForcePrediction | None = None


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
    warn: bool = True,
    plant: str = "pinocchio",
    chatter: ChatterThresholds | None = None,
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
        control_period: Controller period [s], a multiple of ``dt``. Default :data:`DEFAULT_CONTROL_PERIOD` (1 ms)
            whatever ``dt``: a finer physics step keeps the controller at 1 kHz (the run's metadata records it);
            a ``dt`` that does not divide 1 ms needs an explicit ``control_period``.
        integrator: ``"euler"``, ``"rk2"`` or ``"rk4"``.
        object_mass_scale: For a kind: the controller's object-mass factor (mismatch study).
        progress: Show a progress bar while simulating.
        warm_start: Start as if the controller had been running: its command on the initial measurement is the
            torque applied before t = 0 (:meth:`mic_pin.sim.Simulator.run`), so the first tick measures no
            phantom wrench of limp arms hanging on the object. False: the plant's zero torque before t = 0.
        label: Name of the run (default: the kind, with the mass factor when not 1).
        steady_window: Length of the final window for the steady metrics [s].
        rest_speed: Object speed [m/s] below which the object counts as at rest.
        simulator_options: Further :class:`mic_pin.sim.Simulator` arguments (e.g. ``noise=SensorNoise(...)``), or
            :class:`mic_pin.mujoco.MujocoSimulator` ones with ``plant="mujoco"`` (e.g. ``walls="contact"``: the
            walls as MuJoCo rigid contacts, then the force prediction takes them as rigid, F = k_p d).
        plant: ``"pinocchio"`` (mic-pin's plant, :class:`mic_pin.sim.Simulator`) or ``"mujoco"``
            (:class:`mic_pin.mujoco.MujocoSimulator`: the same scene, timing and series on MuJoCo; needs the
            ``mujoco`` extra).
        warn: Emit one :class:`~mic_pin.exceptions.RunWarning` per event kind of :data:`RUN_WARNING_KINDS` that
            occurred (every kind is in ``TaskRun.events`` either way).
        chatter: The chatter tests' limits (default :class:`~mic_pin.scenarios.metrics.ChatterThresholds`).
        **controller_kwargs: Passed to :meth:`CooperativeTask.make_controller`.

    Warns:
        RunWarning: the warm start did not converge (``metrics.warm_start_converged`` False), unless the plant
            recorded that as an event of the run (whose warnings are the plant's).

    Raises:
        InvalidInputError: unknown kind or bad arguments; a ``dt`` that does not divide the default control period
            when ``control_period`` is not given.
    """
    if isinstance(controller, str):
        ctl = task.make_controller(controller, object_mass_scale=object_mass_scale, **controller_kwargs)
        kind: str | None = controller
        name = label or (controller if object_mass_scale == 1.0 else f"{controller} x{object_mass_scale:g}")
    else:
        ctl, kind = controller, getattr(controller, "name", None)
        name = label or type(controller).__name__
    control_period = _control_period(dt, control_period)
    if plant not in PLANTS:
        raise InvalidInputError(f"unknown plant {plant!r}; valid: {', '.join(PLANTS)}", name="plant", value=plant)
    if plant == "mujoco":
        from mic_pin.mujoco import MujocoSimulator

        sim: Simulator | MujocoSimulator = MujocoSimulator(
            task.scene, dt=dt, control_period=control_period, integrator=integrator, **(simulator_options or {})
        )
    else:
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
    refs = sample_poses(task.trajectory, np.asarray(result.t, dtype=float))  # once, for the series and the reach
    series = task_series(task, result, references=refs)
    rigid = plant == "mujoco" and (simulator_options or {}).get("walls", "penalty") == "contact"
    prediction = task.steady_force_prediction(kind, rigid_walls=rigid) if kind in CONTROLLER_KINDS else None
    predicted = None if prediction is None else prediction.force
    metrics = evaluate_run(
        task,
        result,
        series,
        error=err,
        predicted=predicted,
        steady_window=steady_window,
        rest_speed=rest_speed,
        wall_time=wall,
        chatter=chatter,
    )
    ws = warm_start_event(result)  # the plant's event, or one read from the warm start's record
    if ws is not None and ws not in result.events:
        result.events.append(ws)
    result.events.extend(reach_events(task.scene, task.trajectory, result.t, references=refs))
    result.events.sort(key=lambda e: e.time)
    events = summarise_events(result.events)
    if warn:
        warn_events([e for e in result.events if e.kind in RUN_WARNING_KINDS], stacklevel=2)
    return TaskRun(
        task=task,
        label=name,
        result=result,
        series=series,
        metrics=metrics,
        events=events,
        prediction=prediction,
        controller=ctl,
    )


def _control_period(dt: float, control_period: float | None) -> float:
    """The control period of run_task: the given one, else :data:`DEFAULT_CONTROL_PERIOD` if ``dt`` divides it.

    Raises:
        InvalidInputError: no ``control_period`` and ``dt`` does not divide the default.
    """
    if control_period is not None:
        return control_period
    dt = as_positive(dt, "dt")
    n = DEFAULT_CONTROL_PERIOD / dt
    if round(n) < 1 or abs(n - round(n)) > 1e-9 * max(1.0, n):
        raise InvalidInputError(
            f"dt = {dt:g} s does not divide the default control period {DEFAULT_CONTROL_PERIOD:g} s: pass "
            "control_period= (a multiple of dt) so that the control rate is chosen, not implied",
            name="dt",
            value=dt,
        )
    return DEFAULT_CONTROL_PERIOD
