"""The plant: fixed-step simulation of a scene on Pinocchio's constrained dynamics, driven by a controller.

Per physics step (size ``dt``)::

    tau_ext = Σ Jᵀ W          compliant-grasp springs and wall penalty contacts as generalised forces
    a       = constraintDynamics(q, v, tau_applied + tau_ext)   rigid / pivot grasps, Baumgarte drift correction
    v      += dt a;  q = q ⊕ dt v                             (semi-implicit Euler; or RK2 / RK4)

The controller runs every ``control_period`` (an integer multiple of ``dt``); its torque command is held
(zero-order hold) in between and passes through the actuators (filter, saturation) at every physics step. At each
control tick the sensors read the state *before* the new command acts (the wrist wrenches of rigid / pivot grasps
are the constraint forces under the torque applied just before the tick); the controller receives a
:class:`mic_pin.core.control.Measurement` and never the simulator.

The pieces: :mod:`mic_pin.sim.forces` (springs and contacts), :mod:`mic_pin.sim.integrators` (euler, rk2, rk4),
:mod:`mic_pin.sim.measurement` (wrist wrenches, sensors), :mod:`mic_pin.sim.recorder` (the recorded series),
:mod:`mic_pin.sim.kernels` (the compiled arithmetic of the forces and the integrators),
:mod:`mic_pin.sim.state` (the plant state); this module is the run loop.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from mic_pin.core.control import Controller, ControlOutput, Measurement
from mic_pin.core.events import RunEvent
from mic_pin.core.warm_start import warm_start
from mic_pin.exceptions import (
    ConstraintViolationError,
    DivergenceError,
    InvalidInputError,
    ShapeError,
    SimulationError,
)
from mic_pin.sim.actuators import ActuatorBank
from mic_pin.sim.command import CommandCheck, controller_failure
from mic_pin.sim.forces import Interaction, InteractionModel
from mic_pin.sim.integrators import INTEGRATORS, Integrator, plant_dynamics, rk2_step, rk4_step, stepper, workspace
from mic_pin.sim.kernels import entry_point, euler_kernel
from mic_pin.sim.limits import JointLaw, JointTorques
from mic_pin.sim.measurement import MeasurementModel
from mic_pin.sim.model import PlantModel, build_plant_model
from mic_pin.sim.native import NativeStep, native_step
from mic_pin.sim.plant_events import PlantWatch, warm_start_event
from mic_pin.sim.recorder import Recorder
from mic_pin.sim.result import SimResult, library_versions
from mic_pin.sim.scene import Scene
from mic_pin.sim.sensors import SensorNoise, Sensors
from mic_pin.sim.settings import iteration_cap, squarable, substeps_of
from mic_pin.sim.state import State, state_of, state_vectors
from mic_pin.validation import as_positive, as_vector

if TYPE_CHECKING:
    from tqdm import tqdm

__all__ = ["WARM_START_SETTLED_RTOL", "Evaluation", "Simulator", "ZeroTorque"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_constraintDynamics = pin.constraintDynamics  # hot path: one lookup less per call
#: The last good tick of a run: (q, v, t, actuator state or None). The actuator state is the pair (y, ẏ) of the
#: filters' arrays then (``ActuatorBank.advance`` replaces them, never writes them: no copy per tick), or (2, n).
_Good = tuple[np.ndarray, np.ndarray, float, "tuple[np.ndarray, np.ndarray] | np.ndarray | None"]


#: A warm start whose last change is within this fraction of the start torque's norm (at least 1 N m) has settled:
#: what remains is far below any torque that matters; one that has not is a ``warm_start_not_converged`` event.
WARM_START_SETTLED_RTOL = 1e-3


@dataclass
class _Progress:
    """Where a run is: the tick, the last good tick, the held command (for the report of a stopped run)."""

    k: int
    good: _Good
    cmd: np.ndarray
    events: list[RunEvent] = field(default_factory=list)


class ZeroTorque:
    """A controller that commands zero torque (for passive runs and benchmarks of the plant alone).

    Args:
        nv: Per arm, the number of joints.
    """

    def __init__(self, nv: list[int]) -> None:
        self._tau = [np.zeros(n) for n in nv]

    def reset(self) -> None:
        """Nothing to forget."""

    def compute(self, measurement: Measurement) -> ControlOutput:
        """Zero torques."""
        return ControlOutput(tau=[t.copy() for t in self._tau])


@dataclass
class Evaluation:
    """The dynamics at one state under the torque being applied (see :meth:`Simulator.evaluate`).

    Attributes:
        acceleration: Combined model's dv/dt (Pinocchio's convention per joint).
        object_acceleration: Object (a_G, ω̇) [m/s^2, rad/s^2], classical, world-aligned at the CoM.
        wrist_wrenches: Per arm the true wrench (f, n) the EE applies on the object, world-aligned at the EE origin.
        contact_force: Total contact wrench on the object, world-aligned at the CoM.
        contact_points: (K, 3) contact force at each contact point [N].
        applied_torque: Joint torques delivered by the actuators [N m] (stacked over the arms).
    """

    acceleration: np.ndarray
    object_acceleration: np.ndarray
    wrist_wrenches: list[np.ndarray]
    contact_force: np.ndarray
    contact_points: np.ndarray
    applied_torque: np.ndarray


class Simulator:
    """Fixed-step simulator of a :class:`~mic_pin.sim.scene.Scene`.

    Args:
        scene: The scene.
        dt: Physics step [s] (> 0).
        control_period: Controller period [s], an integer multiple of ``dt`` (default: ``dt``).
        integrator: ``"euler"`` (semi-implicit Euler, 1 dynamics call per step, order 1), ``"rk2"`` (explicit
            midpoint, 2 calls, order 2) or ``"rk4"`` (classic Runge–Kutta, 4 calls, order 4) on the constrained
            dynamics; the Runge–Kutta schemes are in Munthe-Kaas form (q = q0 ⊕ Θ, Θ' = dexp⁻¹_Θ v) so that the
            object's Lie-group joint keeps their order (:mod:`mic_pin.sim.integrators`).
        baumgarte: Drift-correction natural frequency ω_b [rad/s] (Kp = ω_b², Kd = 2 ω_b); default
            min(0.2 / dt, 500).
        noise: Sensor noise (None: perfect sensors).
        constraint_tolerance: Largest grasp residual (position [m], rotation [rad]) before the run stops with
            :class:`~mic_pin.exceptions.ConstraintViolationError`.
        max_speed: Largest norm of the combined velocity vector v [m/s, rad/s] before the run stops with
            :class:`~mic_pin.exceptions.DivergenceError`.
        prox_accuracy: Absolute accuracy of Pinocchio's proximal constraint solver.
        prox_mu: Its proximal regularisation (> 0 lets it cope with redundant rows, e.g. z in planar scenes).
        prox_max_iter: Its iteration cap.
        record_energy: Also record the series ``energy`` (total mechanical energy [J], see :meth:`energy`).
        joint_law: The arms' URDF joint limits, damping and friction (:class:`mic_pin.sim.JointLaw`; None: its
            defaults, limits and friction on; ``JointLaw(limits=False, friction=False)``: neither). The plant's
            events (torque saturation, joint and velocity limits, contact lost) are recorded either way.
        native: Take the native plant step where it applies and is built (:mod:`mic_pin.sim.native`: RK2 / RK4
            with rigid or pivot grasps; the same doubles as the Python step); False: the Python step. It copies
            the grasp constraints and the proximal settings at construction.

    Attributes:
        plant_step: ``"native"`` or ``"python"``: which step the runs take (also in a run's metadata).
        plant_step_reason: Why ``"python"`` (None on ``"native"``).

    Raises:
        NotPositiveError: non-positive ``dt``, ``control_period``, tolerances.
        InvalidInputError: ``control_period`` not a multiple of ``dt``, unknown integrator, ``max_speed`` or
            ``baumgarte`` above 1e150 (the plant squares them), ``prox_max_iter`` above 2**31 - 1.
    """

    def __init__(
        self,
        scene: Scene,
        dt: float = 1e-3,
        control_period: float | None = None,
        *,
        integrator: Integrator = "euler",
        baumgarte: float | None = None,
        noise: SensorNoise | None = None,
        constraint_tolerance: float = 1e-3,
        max_speed: float = 1e3,
        prox_accuracy: float = 1e-10,
        prox_mu: float = 1e-9,
        prox_max_iter: int = 20,
        record_energy: bool = False,
        joint_law: JointLaw | None = None,
        native: bool = True,
    ) -> None:
        if not isinstance(scene, Scene):
            raise InvalidInputError("Simulator needs a mic_pin.sim.Scene", name="scene", value=scene)
        self.scene = scene
        self.dt = as_positive(dt, "dt")
        self.control_period = self.dt if control_period is None else as_positive(control_period, "control_period")
        self.substeps = substeps_of(self.dt, self.control_period)
        if integrator not in INTEGRATORS:
            raise InvalidInputError(
                f"unknown integrator {integrator!r}; valid: 'euler', 'rk2', 'rk4'", name="integrator", value=integrator
            )
        self.integrator: Integrator = integrator
        self.baumgarte = min(0.2 / self.dt, 500.0) if baumgarte is None else squarable(baumgarte, "baumgarte")
        self.constraint_tolerance = as_positive(constraint_tolerance, "constraint_tolerance")
        self.max_speed = squarable(max_speed, "max_speed")
        max_iter = iteration_cap(prox_max_iter)
        self.prox = pin.ProximalSettings(
            as_positive(prox_accuracy, "prox_accuracy"), as_positive(prox_mu, "prox_mu"), max_iter
        )
        self._prox_params = {"accuracy": float(prox_accuracy), "mu": float(prox_mu), "max_iter": max_iter}
        self.noise = noise or SensorNoise()
        self.sensors = Sensors(self.noise)
        self.record_energy = bool(record_energy)

        self.plant: PlantModel = build_plant_model(scene)
        self.plant.set_baumgarte(self.baumgarte**2, 2.0 * self.baumgarte)
        self.model = self.plant.model
        self.data = self.plant.data
        self.actuators = ActuatorBank(
            [scene.actuator(i) for i in range(scene.n_arms)],
            [scene.torque_limits(i) for i in range(scene.n_arms)],
            self.dt,
        )
        self.joint_law = JointLaw() if joint_law is None else joint_law
        joints = JointTorques(self.plant, self.joint_law, self.dt)
        self.forces = InteractionModel(self.plant, scene, joints)
        self.watch = PlantWatch.of(joints.table, self.actuators.limit, scene.robots)
        self.measurements = MeasurementModel(self.plant, scene, self.sensors)
        # the run loop's calls with the simulator's own vectors: the kernels at their entry points (no type checks)
        self._evaluate = self.forces.owned_evaluate()
        self._wrenches = self.measurements.owned_wrenches()
        self._watch = self.watch.owned_check()
        self._nv_arms = [a.nv for a in self.plant.arms]
        self._n_tau = sum(self._nv_arms)
        self._command = CommandCheck(self._nv_arms)
        self._has_constraints = len(self.plant.constraint_models) > 0
        self._cm, self._cd = self.plant.constraint_models, self.plant.constraint_datas
        iv = 0
        for a in self.plant.arms:  # the arms' joints come first in v, contiguous, in arm order
            if a.iv != iv:  # pragma: no cover - guaranteed by build_plant_model
                raise InvalidInputError("internal: arm velocity slices are not contiguous", name="plant")
            iv += a.nv
        self._tau_full = np.zeros(self.model.nv)
        self._object_v, self._planar = self.plant.object_v_index, bool(self.plant.planar)
        self._q = pin.neutral(self.model)
        self._v = np.zeros(self.model.nv)
        self._t = 0.0
        self._cmd = np.zeros(self._n_tau)
        self._state_set = False
        self._dynamics = (
            self.forces.fused_dynamics(self.prox)
            if self.forces.compiled
            else plant_dynamics(self.plant, self.forces.stage_force, self.prox)
        )
        self._rk = None if integrator == "euler" else (rk2_step if integrator == "rk2" else rk4_step)
        self._work = workspace(self.model.nv)
        # the step of the integrator with the kernels at their entry points (the same calls as self._rk / euler_step)
        self._stepper = stepper(
            self.model, integrator, self.dt, self._dynamics, self._object_v, self._planar, self._work
        )
        ps, self.plant_step_reason = native_step(
            self.plant,
            self.prox,
            self.dt,
            integrator,
            self.forces,
            self.measurements.wrench_constants,
            native=bool(native),
        )
        self.plant_step = "python" if ps is None else "native"
        # the native step (one C++ call: τ₀ or a₀ and τ_held in, (q, v) out) and tick (the dynamics and the sensed
        # constraint wrenches, its (C, 6) wrenches array rewritten in place), or None
        self._native: NativeStep | None = None if ps is None else ps.step
        self._native_tick: Callable[..., tuple[Any, ...]] | None = None if ps is None else ps.tick
        self._native_wrenches: np.ndarray | None = None if ps is None else ps.wrenches
        self._constraint_arms = self.measurements.wrench_constants.arms
        if ps is not None:
            native_call = ps.step

            def native_stepper(
                q: np.ndarray, v: np.ndarray, a0: np.ndarray, held: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
                return native_call(q, v, None, a0, held)

            self._stepper = native_stepper
        z = np.zeros(self.model.nv)
        self._euler = entry_point(euler_kernel, z, z, self.dt, z, z)  # the written-out Euler substeps' kernel
        # the written-out Euler substeps' velocities between two ticks (or within one step() call), in turn: no
        # allocation per substep; a tick's (and step()'s final) velocity is always an array of its own
        self._v_pair = (np.zeros(self.model.nv), np.zeros(self.model.nv))

    # ------------------------------------------------------------------ state
    def reset(self, state: State) -> None:
        """Set the plant state (and the actuator filters: at rest unless ``state.actuator`` is given)."""
        q, v = self.full_state(state)
        self._q, self._v, self._t = q, v, float(state.t)
        self._cmd = np.zeros(self._n_tau)
        if state.actuator is not None:
            a = np.asarray(state.actuator, dtype=float)
            if a.shape != (2, self._n_tau):
                raise ShapeError("State.actuator", (2, self._n_tau), a.shape)
            self.actuators.reset(a[0])
            self.actuators.yd = a[1].copy()
        else:
            self.actuators.reset()
        self.sensors.reset()
        self._state_set = True

    def full_state(self, state: State) -> tuple[np.ndarray, np.ndarray]:
        """The combined model's (q, v) for a :class:`State`.

        Raises:
            ShapeError: wrong number of arms or joint-vector sizes.
            InvalidInputError: a non-planar object pose in a planar scene.
        """
        return state_vectors(self.plant, self.scene.plane_height, state)

    def state(self) -> State:
        """The current plant state (a copy)."""
        return self._make_state(self._q, self._v, self._t)

    def _make_state(self, q: np.ndarray, v: np.ndarray, t: float) -> State:
        return state_of(self.plant, q, v, t, self.actuators.state())

    # ------------------------------------------------------------------ dynamics
    def _accel(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        if self._has_constraints:
            return _constraintDynamics(self.model, self.data, q, v, tau, self._cm, self._cd, self.prox)
        return pin.aba(self.model, self.data, q, v, tau)

    def _full(self, tau_arms: np.ndarray) -> np.ndarray:
        out = self._tau_full.copy()
        out[: self._n_tau] = tau_arms
        return out

    def _applied_full(self, cmd: np.ndarray, applied: np.ndarray | None = None) -> np.ndarray:
        """The actuators' output for the held command ``cmd`` as a generalised force of the combined model.

        ``applied``: that output (arm torques [N m]) when already known.
        """
        return self._full(self.actuators.output(cmd) if applied is None else applied)

    def _constrained_tick(
        self,
        q: np.ndarray,
        v: np.ndarray,
        applied: np.ndarray,
        frc: Interaction,
        wrist: dict[int, np.ndarray],
        t: float,
        stage: str = "",
    ) -> tuple[np.ndarray, float, float]:
        """The constrained dynamics at a tick, under ``applied`` (arm torques [N m]) and the interaction ``frc``.

        The constraints' wrist wrenches go into ``wrist``. Returns the accelerations and the largest grasp residual
        (position [m], rotation [rad]).

        Raises:
            DivergenceError: non-finite accelerations (the message starts with ``stage``).
        """
        tau = self._full(applied)
        tau += frc.tau
        a = self._accel(q, v, tau)
        if not math.isfinite(float(a.dot(a))):
            raise DivergenceError(f"{stage}the constrained dynamics returned non-finite accelerations", time=t)
        res_pos, res_rot = self._wrenches(frc.R, wrist)
        return a, res_pos, res_rot

    def evaluate(self) -> Evaluation:
        """Accelerations and interaction forces at the current state under the currently applied torque."""
        q, v = self._q, self._v
        frc = self.forces.evaluate(q, v)
        applied = self.actuators.output(self._cmd)
        a = self._accel(q, v, self._full(applied) + frc.tau)
        wrist = dict(frc.compliant)
        if self._has_constraints:
            self.measurements.constraint_wrenches(frc.R, wrist)
        pin.forwardKinematics(self.model, self.data, q, v, a)
        pin.updateFramePlacements(self.model, self.data)
        acc = pin.getFrameClassicalAcceleration(self.model, self.data, self.plant.object_frame_id, _LWA)
        K = self.forces.contact_points.shape[0]
        pts = frc.points if frc.points.shape[0] else np.zeros((K, 3))
        return Evaluation(
            acceleration=a,
            object_acceleration=acc.vector.copy(),
            wrist_wrenches=[wrist[i] for i in range(self.scene.n_arms)],
            contact_force=np.array(frc.contact),
            contact_points=np.array(pts),
            applied_torque=np.array(applied),
        )

    def constraint_residual(self) -> tuple[float, float]:
        """Largest grasp residual (position [m], rotation [rad]) at the last dynamics evaluation."""
        return self.measurements.constraint_residual()

    def energy(self, q: np.ndarray | None = None, v: np.ndarray | None = None) -> float:
        """Total mechanical energy [J]: kinetic + gravity + compliant-grasp springs + wall penalties."""
        q = self._q if q is None else q
        v = self._v if v is None else v
        model, data = self.model, self.data
        e = float(pin.computeKineticEnergy(model, data, q, v)) + float(pin.computePotentialEnergy(model, data, q))
        pin.framesForwardKinematics(model, data, q)
        return self.forces.stored_energy(e)

    # ------------------------------------------------------------------ stepping
    def _step(
        self,
        q: np.ndarray,
        v: np.ndarray,
        cmd: np.ndarray,
        tau_ext: np.ndarray | None = None,
        a0: np.ndarray | None = None,
        applied: np.ndarray | None = None,
        held: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One physics step from (q, v) under the held command ``cmd``.

        ``tau_ext`` (the interaction's generalised force at (q, v)), ``a0`` (dv/dt at (q, v)), ``applied`` (the
        actuators' output for ``cmd`` now, arm torques [N m]) and ``held`` (that output as a generalised force of
        the combined model) may be given when known.
        """
        if held is None and (a0 is None or self._rk is not None):
            held = self._applied_full(cmd, applied)
        if a0 is None:
            assert held is not None
            a0 = self._dynamics(q, v, held) if tau_ext is None else self._accel(q, v, held + tau_ext)
        q, v = self._stepper(q, v, a0, self._tau_full if held is None else held)  # Euler does not read τ_held
        self.actuators.advance(cmd)
        return q, v

    def step(self, tau_cmd: np.ndarray | None = None, n: int = 1) -> None:
        """Advance ``n`` physics steps under a held command (stacked over the arms) [N m]; no recording."""
        cmd = self._cmd if tau_cmd is None else as_vector(tau_cmd, self._n_tau, "tau_cmd")
        self._cmd = np.array(cmd, dtype=float)
        q, v = self._q, self._v
        held = None if self.actuators.any_filter else self._applied_full(self._cmd)  # unfiltered: constant
        if held is not None and self._rk is None:  # _step's Euler steps written out (as in the run loop)
            dynamics, dt, model, dq, nv = self._dynamics, self.dt, self.model, self._work[0], self.model.nv
            euler, pair, last = self._euler, self._v_pair, int(n) - 1
            for i in range(int(n)):
                vn = pair[i & 1] if i < last else np.empty(nv)  # the last step's v is the state: an array of its own
                euler(v, dynamics(q, v, held), dt, vn, dq)
                q, v = pin.integrate(model, q, dq), vn
        else:
            for _ in range(int(n)):
                q, v = self._step(q, v, self._cmd, held=held)
        self._q, self._v = q, v
        self._t += int(n) * self.dt

    # ------------------------------------------------------------------ run
    def run(
        self,
        controller: Controller | None,
        duration: float,
        state: State | None = None,
        *,
        progress: bool = False,
        warm_start: bool = False,
    ) -> SimResult:
        """Simulate ``duration`` seconds under ``controller`` (None: zero torque) and record every control tick.

        Warm start: the first measurement is taken under the torque applied *before* the first command. By default
        that is the held command of the state (zero after :meth:`reset`: the arms hang limp on the object), so for
        one tick the controller sees the constraint forces of limp arms (a phantom contact / internal force) that
        no running controller would have produced. ``warm_start=True`` starts as if the controller had been
        running: it finds the command τ₀ the controller returns on the initial measurement *taken under τ₀*
        (the measured wrist wrenches depend on the applied torque, so τ₀ is a fixed point: iterated from the held
        command, resetting the controller before each evaluation, at most 100 times or until τ₀ changes by less
        than 1e-9 relative; per-arm impedance converges much more slowly than MIC and OIC and may end at the cap).
        It holds τ₀ as the torque applied before t = 0 (actuator filters at rest at that output, y = τ₀, ẏ = 0;
        saturated as the actuators would), then resets the controller, rewinds the sensor noise sequence and runs as
        usual. It replaces the state's held command and actuator state. The iteration count and last change are
        recorded in ``metadata["simulation"]["warm_start"]`` (None without a warm start).

        Args:
            controller: Anything with ``reset()`` and ``compute(Measurement) -> ControlOutput``.
            duration: [s] > 0; the run records ``floor(duration / control_period) + 1`` ticks from the start time.
            state: Initial state (default: the one set by :meth:`reset` or left by the previous run).
            progress: Show a tqdm bar on stderr.
            warm_start: Apply the controller's command on the initial measurement before t = 0 (see above).

        Returns:
            The :class:`~mic_pin.sim.result.SimResult` (series named as in docs/ARCHITECTURE.md).

        Raises:
            DivergenceError: non-finite state or a speed above ``max_speed``; carries ``time``, ``last_state`` (the
                last good tick) and the partial ``result`` (every tick before the failed one).
            ConstraintViolationError: a grasp residual above ``constraint_tolerance`` (same attributes).
            ControllerFailureError: the controller's ``reset`` or ``compute`` raised, or it returned an output the
                plant cannot apply (not a ControlOutput, wrong number of arms or joints, torques that are not real
                or not finite, malformed diagnostics); the cause is ``__cause__`` (same attributes).
            InvalidInputError: no initial state, a controller without ``reset``/``compute``, or a duration whose
                tick count is not finite.
        """
        duration = as_positive(duration, "duration")
        if controller is not None and not (
            callable(getattr(controller, "compute", None)) and callable(getattr(controller, "reset", None))
        ):
            raise InvalidInputError(
                f"controller must have reset() and compute(measurement), got {type(controller).__name__}",
                name="controller",
                value=controller,
            )
        ticks = duration / self.control_period
        if not math.isfinite(ticks):
            raise InvalidInputError(
                f"duration / control_period = {ticks:g} ticks is not finite", name="duration", value=duration
            )
        if state is not None:
            self.reset(state)
        elif not self._state_set:
            raise InvalidInputError(
                "no initial state: pass state=... or call Simulator.reset(state) first", name="state"
            )
        if controller is None:
            controller = ZeroTorque(self._nv_arms)
        n_ticks = math.floor(ticks + 1e-9) + 1
        rec = Recorder(n_ticks, self.plant, self.forces.contact_points.shape[0], self.record_energy)
        meta = self._metadata(controller, duration)
        meta["simulation"]["warm_start"] = None
        bar = _progress_bar(n_ticks) if progress else None
        t0 = self._t
        wall_start = _time.perf_counter()
        prog = _Progress(k=0, good=(self._q.copy(), self._v.copy(), t0, self.actuators.state()), cmd=self._cmd)
        try:
            try:
                controller.reset()
            except Exception as e:
                raise controller_failure(e, t0, "reset") from e
            if warm_start:
                meta["simulation"]["warm_start"] = ws = self._warm_start(controller)
                if not ws["settled"]:
                    prog.events.append(warm_start_event(t0, int(ws["iterations"]), ws["last_change"]))
                meta["initial_state"] = self._make_state(self._q, self._v, t0).as_dict()
                prog.cmd = self._cmd
            q, v, cmd = self._ticks(controller, rec, n_ticks, t0, prog, bar)
        except SimulationError as e:
            meta.update(
                completed=False,
                error=f"{type(e).__name__}: {e}",
                stopped_at=e.time,
                wall_time=_time.perf_counter() - wall_start,
            )
            e.result = SimResult(series=rec.series(prog.k), metadata=meta, events=prog.events)
            e.last_state = self._restore(prog.good, prog.cmd)
            raise
        finally:
            if bar is not None:
                bar.close()
        self._q, self._v, self._cmd = q, v, cmd
        self._t = t0 + (n_ticks - 1) * self.control_period
        meta.update(completed=True, wall_time=_time.perf_counter() - wall_start)
        return SimResult(series=rec.series(n_ticks), metadata=meta, events=prog.events)

    def _ticks(  # noqa: C901 - the run loop written out: each call of a tick counts
        self, controller: Controller, rec: Recorder, n_ticks: int, t0: float, prog: _Progress, bar: tqdm | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The control ticks of :meth:`run` from the current state; returns the final (q, v, held command).

        ``prog`` follows the tick, the last good state and the held command (for a stopped run's report).
        """
        q, v, cmd = self._q, self._v, prog.cmd
        speed2, filtered = self.max_speed**2, self.actuators.any_filter
        applied = np.zeros(self._n_tau)
        # the loop's callables and settings as locals (one attribute lookup per run, not per tick)
        forces, act_out, wrenches, isfinite = self._evaluate, self.actuators.output, self._wrenches, math.isfinite
        cdyn, data, cm, cd, prox = _constraintDynamics, self.data, self._cm, self._cd, self.prox
        measure, compute, command = self.measurements.measure, controller.compute, self._command
        record, diagnostics, step, energy = rec.record, rec.diagnostics, self._step, self.energy
        has_constraints, period, extra_steps = self._has_constraints, self.control_period, self.substeps - 1
        record_energy, k_last, chunk = self.record_energy, n_ticks - 1, max(1, n_ticks // 100)
        tol, full, watch, events = self.constraint_tolerance, self._full, self._watch, prog.events
        self.watch.reset()
        euler, dynamics, dt, model, integrate = self._rk is None, self._dynamics, self.dt, self.model, pin.integrate
        dq, empty, nv, euler_k = self._work[0], np.empty, self.model.nv, self._euler
        pair, last_sub, stepper, advance = self._v_pair, extra_steps - 1, self._stepper, self.actuators.advance
        native, tick, wr, c_arms = self._native, self._native_tick, self._native_wrenches, self._constraint_arms
        interaction = self.forces.interaction
        tau_tick = self._tau_full  # (tick: the tick's dynamics on the native step's own data; None: the plant's)
        held_prev: np.ndarray | None = None  # the held torque of the last step (unfiltered actuators)
        for k in range(n_ticks):
            prog.k = k
            t = t0 + k * period
            vv = float(v.dot(v))
            if not (vv <= speed2 and math.isfinite(float(q.dot(q)))):
                raise self._divergence(q, vv, t)
            applied_prev = act_out(cmd) if (k == 0 or filtered) else applied
            a_prev: np.ndarray | None = None
            res_pos = res_rot = 0.0
            if tick is not None:  # the native tick: the interaction, the dynamics and the wrenches in one call
                ext, R_o, p_o, tw_o, contact, points, a_prev, res_pos, res_rot = tick(
                    q, v, full(applied_prev) if held_prev is None else held_prev
                )
                frc = interaction(q, ext, R_o, p_o, tw_o, contact, points)
                wrist_true = frc.compliant
                wrist_true.update(zip(c_arms, wr.copy()))  # type: ignore[union-attr]
            else:
                frc = forces(q, v)
                wrist_true = frc.compliant
            if has_constraints:  # _constrained_tick written out (two calls less per tick)
                if tick is None:
                    if held_prev is None:
                        tau_tick = full(applied_prev)
                        tau_tick += frc.tau
                    else:  # unfiltered, after the first tick: full(applied_prev) is the last step's held torque
                        tau_tick = held_prev + frc.tau
                    a_prev = cdyn(model, data, q, v, tau_tick, cm, cd, prox)
                assert a_prev is not None
                if not isfinite(float(a_prev.dot(a_prev))):
                    raise DivergenceError("the constrained dynamics returned non-finite accelerations", time=t)
                if tick is None:
                    res_pos, res_rot = wrenches(frc.R, wrist_true)
                if res_pos > tol or res_rot > tol:
                    raise ConstraintViolationError(
                        f"grasp residual {res_pos:.3g} m / {res_rot:.3g} rad exceeds constraint_tolerance = {tol:g}",
                        time=t,
                    )
            prog.good = (q, v, t, (self.actuators.y, self.actuators.yd) if filtered else None)
            meas = measure(t, q, v, frc, wrist_true)
            try:  # free unless it raises: anything the controller does wrong ends the run with its partial record
                out = compute(meas)
                cmd = command(out)
                diagnostics(k, out.diagnostics)
                if out.events:
                    prog.events.extend(out.events)
            except Exception as exc:
                raise controller_failure(exc, t, "compute") from exc
            prog.cmd = cmd
            applied = act_out(cmd)
            watch(t, q, v, cmd, frc, events)
            e = energy(q, v) if record_energy else 0.0
            record(k, t, q, v, cmd, applied, frc, wrist_true, meas.wrist_wrenches, e, res_pos)
            if bar is not None:
                _show_progress(bar, k, chunk, k_last)
            if k == k_last:
                break
            # the tick's dynamics serve as the first stage when the applied torque did not change (equal bytes
            # imply equal values; a ±0 mismatch only recomputes the same accelerations)
            same = a_prev is not None and applied.tobytes() == applied_prev.tobytes()
            held = held_prev = None if filtered else full(applied)  # unfiltered: the same output over the period
            if held is not None and native is not None:  # the first stage's dynamics in the native step too
                q, v = native(q, v, held + frc.tau, a_prev if same else None, held)
                advance(cmd)
            elif held is not None and has_constraints:  # _step written out (two calls less per tick)
                a0 = a_prev if (same and a_prev is not None) else cdyn(model, data, q, v, held + frc.tau, cm, cd, prox)
                q, v = stepper(q, v, a0, held)
                advance(cmd)
            else:
                q, v = step(q, v, cmd, frc.tau, a_prev if same else None, applied, held)
            if held is not None and euler:  # _step's Euler substeps written out (one call less per step)
                for i in range(extra_steps):  # v in two buffers in turn, the tick's own array at the last substep
                    vn = pair[i & 1] if i < last_sub else empty(nv)
                    euler_k(v, dynamics(q, v, held), dt, vn, dq)
                    q, v = integrate(model, q, dq), vn
            else:
                for _ in range(extra_steps):
                    q, v = step(q, v, cmd, held=held)
        if tick is not None:  # the plant's data as the Python step leaves it: the last tick's dynamics
            tau_tick = full(applied_prev) if held_prev is None else held_prev
            cdyn(model, data, q, v, tau_tick + frc.tau, cm, cd, prox)
        return q, v, cmd

    def _divergence(self, q: np.ndarray, vv: float, t: float) -> DivergenceError:
        """The error for a non-finite state or a squared velocity norm ``vv`` above ``max_speed``²."""
        what = (
            "the state became non-finite"
            if not math.isfinite(vv + float(q.dot(q)))
            else f"the velocity norm reached {math.sqrt(vv):.3g} > max_speed = {self.max_speed:g}"
        )
        return DivergenceError(what, time=t)

    def _restore(self, good: _Good, cmd: np.ndarray) -> State:
        """Back to the last good tick of a stopped run (its state, the command held then); returns that state."""
        gq, gv, gt, pair = good
        gact = None if pair is None else np.stack(list(pair))  # (2, n), a copy
        self._q, self._v, self._t, self._cmd = gq.copy(), gv.copy(), gt, cmd
        if gact is not None:
            self.actuators.y, self.actuators.yd = gact[0].copy(), gact[1].copy()
        last = self._make_state(self._q, self._v, gt)
        last.actuator = gact
        return last

    def _warm_start(self, controller: Controller, max_iter: int = 100, rtol: float = 1e-9) -> dict[str, Any]:
        """Hold τ₀ = controller(measurement under τ₀) as the torque applied before the start (see :meth:`run`).

        :func:`mic_pin.core.warm_start.warm_start` from the held command on this plant's initial measurement; the
        sensor noise sequence is rewound before each measurement and after, so every evaluation is a first tick.
        Returns the iterations, the last change, whether it converged (to ``rtol``) and whether it settled: its last
        change within :data:`WARM_START_SETTLED_RTOL` of the start torque's norm (at least 1 N m). A warm start that
        did not settle is a ``warm_start_not_converged`` event.
        """
        q, v, t = self._q, self._v, self._t
        noise_state = self.sensors.rng.bit_generator.state
        frc = self.forces.evaluate(q, v)
        lim = self.actuators.limit

        def measure() -> Measurement:
            wrist = dict(frc.compliant)
            if self._has_constraints:
                self._constrained_tick(q, v, self.actuators.output(self._cmd), frc, wrist, t, "warm start: ")
            self.sensors.rng.bit_generator.state = noise_state
            return self.measurements.measure(t, q, v, replace(frc, oMo=frc.oMo.copy()), wrist)  # a pose of its own

        def apply(cmd: np.ndarray) -> None:
            self.actuators.reset(np.where(self.actuators.pre_sat, np.clip(cmd, -lim, lim), cmd))
            self._cmd = np.array(cmd, dtype=float)

        try:
            ws = warm_start(controller, measure, apply, self._cmd, max_iter=max_iter, rtol=rtol, command=self._command)
        except SimulationError:
            raise
        except Exception as e:
            raise controller_failure(e, t, "warm start: compute") from e
        self.sensors.rng.bit_generator.state = noise_state  # the run's noise sequence as without a warm start
        settled = ws.converged or ws.last_change <= WARM_START_SETTLED_RTOL * max(
            1.0, float(np.linalg.norm(ws.command))
        )
        return {
            "iterations": ws.iterations,
            "last_change": ws.last_change,
            "converged": ws.converged,
            "settled": settled,
        }

    def _metadata(self, controller: Controller, duration: float) -> dict[str, Any]:
        return {
            "scene": self.scene.describe(),
            "simulation": {
                "dt": self.dt,
                "control_period": self.control_period,
                "substeps": self.substeps,
                "integrator": self.integrator,
                "plant_step": self.plant_step,
                "plant_step_reason": self.plant_step_reason,
                "baumgarte_omega": self.baumgarte,
                "baumgarte_kp": self.baumgarte**2,
                "baumgarte_kd": 2 * self.baumgarte,
                "constraint_tolerance": self.constraint_tolerance,
                "max_speed": self.max_speed,
                "proximal": self._prox_params,
                "noise": self.noise.as_dict(),
                "duration": duration,
                "joint_law": self.joint_law.as_dict(),
            },
            "initial_state": self._make_state(self._q, self._v, self._t).as_dict(),
            "controller": type(controller).__name__,
            "versions": library_versions(),
            "wrench_convention": "wrench (f, n) the EE applies on the object, world-aligned at the EE origin",
        }


def _progress_bar(n_ticks: int) -> tqdm:
    """A tqdm bar over the ticks on stderr."""
    from tqdm import tqdm

    return tqdm(total=n_ticks, desc="simulating", unit="tick", leave=False)


def _show_progress(bar: tqdm, k: int, chunk: int, k_last: int) -> None:
    """Move the bar to tick ``k`` every ``chunk`` ticks and at the last one."""
    if k % chunk == 0 or k == k_last:
        bar.n = k + 1
        bar.refresh()
