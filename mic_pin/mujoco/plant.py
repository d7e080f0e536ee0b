r"""The MuJoCo plant: a mic-pin scene simulated by MuJoCo, driven by any mic-pin controller, recorded as a SimResult.

:class:`MujocoSimulator` has the interface of :class:`mic_pin.sim.Simulator` (``reset``, ``run(controller,
duration, state, warm_start=...)``, ``state``, ``step``) and the same timing:

- the controller runs every ``control_period`` (an integer multiple of the physics step ``dt``) and its command is
  held (zero-order hold) over the physics steps in between, passed at every step through mic-pin's actuator model
  (:class:`mic_pin.sim.ActuatorBank`: optional filter, saturation);
- at each tick the sensors read the state *before* the new command acts: the wrist wrenches are the grasp
  constraints' forces at the current state under the torque applied just before the tick (``mj_forward`` at the
  tick under that torque);
- the warm start (``warm_start=True``, the default of :func:`mic_pin.scenarios.run_task`) is mic-pin's: the
  command τ₀ the controller returns on the initial measurement taken under τ₀ (a fixed point, iterated) is held
  before t = 0.

Forces: the arm torques enter as ``qfrc_applied`` (held over each physics step, as in mic-pin's plant).
mic-pin's compliant-grasp springs and penalty walls (:class:`mic_pin.sim.forces.InteractionModel`, evaluated on
Pinocchio's coordinates of MuJoCo's state) enter in one of two ways (``interaction=``):

- ``"step"``: added to ``qfrc_applied``, recomputed at every physics step and held over it, so MuJoCo's
  RK4 stages see the value at the step's start where mic-pin's RK4 re-evaluates the law at every stage (the two
  differ by O(dt) while a contact force changes, e.g. at an impact; not at rest against a wall);
- ``"stage"`` (default): added to ``qfrc_passive`` by MuJoCo's passive-force callback at every dynamics evaluation,
  RK4 stages included, as mic-pin's plant does. MuJoCo has one such callback per process
  (``mujoco.set_mjcb_passive``): this module installs one dispatcher, only while a simulator steps (reference-counted
  across threads, the previous callback restored after), that finds the simulator owning the ``MjData`` being
  evaluated and passes every other one to the previously installed callback. Caveat: while it is installed, compiling
  a MuJoCo model in *another thread* fails (MuJoCo calls the callback on the compiler's own data, which the Python
  bindings refuse); compile before stepping, or use ``"step"``.

Walls (``walls=``): ``"penalty"`` (default) applies mic-pin's penalty law as above, MuJoCo's own contacts
disabled; ``"contact"`` makes each wall a MuJoCo **rigid contact** (a plane geom against the payload's shape,
frictionless by default, softness :class:`~mic_pin.mujoco.model.ContactSettings`; see
:mod:`mic_pin.mujoco.model`), solved by MuJoCo's constraint solver with the grasps at every dynamics evaluation.
The recorded ``contact_force`` is then MuJoCo's: at every tick, after the tick's ``mj_forward``, each contact
between the object's geom and a wall plane gives its force in the contact frame (``mj_contactForce``: normal force
first, then the two tangential ones and, for ``condim`` > 3, the torques; the frame's first row is the normal,
pointing from geom 1 to geom 2, and the force is the one geom 1 exerts on geom 2), rotated to the world
(f = Cᵀ f_c with C the row-major ``contact.frame``), signed for the object (+ when the object is geom 2), and
moved from the contact position p_c (the midpoint between the surfaces, where MuJoCo applies it) to the CoM:

.. math:: f = \sum_c f_c, \qquad n_G = \sum_c n_c + (p_c - p_G) \times f_c

(linear then angular, world-aligned at the CoM [N, N m], the environment's wrench on the object, as mic-pin's
plant records it). ``contact_force_point{k}`` attributes each MuJoCo contact's force to the nearest of the
scene's contact points (object frame). The energy series (``record_energy``) then leaves out the contacts'
(MuJoCo's soft constraints store none that the plant can read).

Wrist wrenches (the wrench arm i's EE applies **on the object, world-aligned at the EE origin**): MuJoCo's
generalised constraint force of grasp i alone, :math:`\tau_i = J_i^T \lambda_i` (the rows of its equality in
``efc_force``, ``mj_mulJacTVec``), read on the object's free joint: its translational entries are the world force
f at the body origin (the CoM G), its rotational ones the moment about G in object axes n_o, so

.. math:: n_G = R\, n_o, \qquad n_E = n_G + (p_G - p_E) \times f .

This is independent of how MuJoCo scales a weld's rotational rows (``torquescale``): only J_iᵀ λ_i is used.
The object twist is the free joint's (ṗ_G, R ω_o), the pose its (p_G, quaternion (w, x, y, z) -> R); the recorded
series are those of :class:`mic_pin.sim.Simulator` (``object_quaternion`` in Pinocchio's (x, y, z, w)).
"""

from __future__ import annotations

import contextlib
import math
import threading
import time as _time
import weakref
from dataclasses import dataclass, field, replace
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin

from mic_pin.core.control import Controller, Measurement
from mic_pin.core.events import RunEvent
from mic_pin.core.warm_start import warm_start
from mic_pin.exceptions import (
    ConstraintViolationError,
    DivergenceError,
    InvalidInputError,
    ShapeError,
    SimulationError,
)
from mic_pin.mujoco.model import (
    WALL_MODES,
    ContactSettings,
    MujocoModel,
    WeldSettings,
    build_mujoco_model,
    rotation_wxyz,
)
from mic_pin.sim.actuators import ActuatorBank
from mic_pin.sim.command import CommandCheck, controller_failure
from mic_pin.sim.forces import Interaction, InteractionModel
from mic_pin.sim.limits import JointLaw, JointTorques
from mic_pin.sim.measurement import MeasurementModel
from mic_pin.sim.plant_events import warm_start_event
from mic_pin.sim.recorder import Recorder
from mic_pin.sim.result import SimResult, library_versions
from mic_pin.sim.scene import Scene
from mic_pin.sim.sensors import SensorNoise, Sensors
from mic_pin.sim.settings import substeps_of
from mic_pin.sim.simulator import WARM_START_SETTLED_RTOL, ZeroTorque
from mic_pin.sim.state import State, state_of, state_vectors
from mic_pin.validation import as_positive, as_vector

__all__ = ["INTERACTION_MODES", "MujocoSimulator", "WristReading"]

#: How springs and walls enter MuJoCo's dynamics (see the module docstring).
INTERACTION_MODES: tuple[str, ...] = ("step", "stage")

_EQUALITY = int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)


#: ``interaction="stage"``: MjData address -> the simulator's passive-force method (weakly held).
_STAGED: dict[int, weakref.WeakMethod[Any]] = {}
#: The passive callback that was installed before ours (called for every other MjData).
_FOREIGN: list[Any] = [None]


def _dispatch(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    """The one process-wide passive-force callback: the staged simulator that owns ``d``, else the previous one."""
    ref = _STAGED.get(d._address)
    fn = ref() if ref is not None else None
    if fn is not None:
        fn(m, d)
    elif _FOREIGN[0] is not None:
        _FOREIGN[0](m, d)


_LOCK = threading.Lock()
_ACTIVE = [0]  # how many staged blocks are running (any thread)


class _StagedBlock:
    """A block of MuJoCo evaluations with :func:`_dispatch` installed (reference-counted across threads).

    The callback is installed only inside such blocks: while one is installed MuJoCo calls it for every ``MjData``,
    including the temporary ones of a model being compiled, which the Python bindings cannot pass to Python (the
    compile then fails), so it must not stay installed.
    """

    def __enter__(self) -> None:
        with _LOCK:
            if _ACTIVE[0] == 0:
                _FOREIGN[0] = mujoco.get_mjcb_passive()
                mujoco.set_mjcb_passive(_dispatch)
            _ACTIVE[0] += 1

    def __exit__(self, *exc: object) -> None:
        with _LOCK:
            _ACTIVE[0] -= 1
            if _ACTIVE[0] == 0:
                mujoco.set_mjcb_passive(_FOREIGN[0])
                _FOREIGN[0] = None


@dataclass
class WristReading:
    """The grasp constraints at one state: wrenches on the object and residuals.

    Attributes:
        wrenches: Per constrained arm, the wrench (f, n) its EE applies on the object, world-aligned at the EE
            origin [N, N m].
        residual_position: Largest grasp position residual |p_grasp - p_EE| [m].
        residual_rotation: Largest rigid-grasp rotation residual |log3(R_graspᵀ R_EE)| [rad].
    """

    wrenches: dict[int, np.ndarray] = field(default_factory=dict)
    residual_position: float = 0.0
    residual_rotation: float = 0.0


class MujocoSimulator:
    """A :class:`~mic_pin.sim.Scene` simulated by MuJoCo, with the interface and timing of mic-pin's Simulator.

    Args:
        scene: The scene (3-D; rigid, pivot and compliant grasps; walls).
        dt: Physics step [s] (MuJoCo's timestep).
        control_period: Controller period [s], an integer multiple of ``dt`` (default: ``dt``).
        integrator: ``"euler"`` (semi-implicit), ``"rk4"``, ``"implicit"`` or ``"implicitfast"`` (MuJoCo's);
            mic-pin's ``"rk2"`` has no MuJoCo counterpart.
        weld: The grasp constraints' solref / solimp (:class:`~mic_pin.mujoco.model.WeldSettings`).
        noise: Sensor noise (None: perfect sensors), as mic-pin's plant.
        constraint_tolerance: Largest grasp residual (position [m], rotation [rad]) before the run stops with
            :class:`~mic_pin.exceptions.ConstraintViolationError`.
        max_speed: Largest norm of Pinocchio's combined velocity [m/s, rad/s] before the run stops with
            :class:`~mic_pin.exceptions.DivergenceError`.
        interaction: ``"step"`` or ``"stage"``: how springs and walls enter (see the module docstring).
        record_energy: Also record ``energy`` (kinetic + gravity + springs + walls [J], on the Pinocchio model).
        joint_law: The arms' URDF joint limits, damping and friction, applied exactly as mic-pin's plant applies
            them (:class:`mic_pin.sim.JointLaw`, as generalised forces with the springs and walls; None: its
            defaults, limits and friction on), so that both plants simulate the same arms.
        walls: ``"penalty"`` (default: mic-pin's penalty law per contact point, as mic-pin's plant) or
            ``"contact"`` (MuJoCo rigid contacts between wall planes and the payload's shape; see the module
            docstring).
        contact: The rigid contacts' softness, dimension and friction
            (:class:`~mic_pin.mujoco.model.ContactSettings`; default: τ = 2 dt, damping ratio 1, frictionless);
            only with ``walls="contact"``.

    Raises:
        NotPositiveError: non-positive ``dt``, ``control_period`` or tolerances.
        InvalidInputError: ``control_period`` not a multiple of ``dt``; an unknown ``interaction`` or ``walls``;
            ``contact`` settings with penalty walls; rigid-contact walls on a payload without a shape; a scene or
            integrator MuJoCo's plant does not support (:func:`~mic_pin.mujoco.model.build_mujoco_model`).
    """

    def __init__(
        self,
        scene: Scene,
        dt: float = 1e-3,
        control_period: float | None = None,
        *,
        integrator: str = "rk4",
        weld: WeldSettings | None = None,
        noise: SensorNoise | None = None,
        constraint_tolerance: float = 1e-3,
        max_speed: float = 1e3,
        interaction: str = "stage",
        record_energy: bool = False,
        joint_law: JointLaw | None = None,
        walls: str = "penalty",
        contact: ContactSettings | None = None,
    ) -> None:
        if not isinstance(scene, Scene):
            raise InvalidInputError("MujocoSimulator needs a mic_pin.sim.Scene", name="scene", value=scene)
        if interaction not in INTERACTION_MODES:
            raise InvalidInputError(
                f"unknown interaction {interaction!r}; valid: {', '.join(INTERACTION_MODES)}",
                name="interaction",
                value=interaction,
            )
        if walls not in WALL_MODES:
            raise InvalidInputError(
                f"unknown walls {walls!r}; valid: {', '.join(WALL_MODES)}", name="walls", value=walls
            )
        self.interaction = interaction
        self.walls = walls
        self._rigid_walls = walls == "contact" and len(scene.walls) > 0
        self._staged = interaction == "stage"
        self.scene = scene
        self.dt = as_positive(dt, "dt")
        self.control_period = self.dt if control_period is None else as_positive(control_period, "control_period")
        self.substeps = substeps_of(self.dt, self.control_period)
        self.integrator = integrator
        self.weld = weld or WeldSettings()
        self.contact = (contact or ContactSettings()) if walls == "contact" else None
        self.mj: MujocoModel = build_mujoco_model(scene, self.dt, integrator, self.weld, walls=walls, contact=contact)
        self.plant = self.mj.plant
        self.constraint_tolerance = as_positive(constraint_tolerance, "constraint_tolerance")
        self.max_speed = as_positive(max_speed, "max_speed")
        self.noise = noise or SensorNoise()
        self.sensors = Sensors(self.noise)
        self.record_energy = bool(record_energy)
        self.actuators = ActuatorBank(
            [scene.actuator(i) for i in range(scene.n_arms)],
            [scene.torque_limits(i) for i in range(scene.n_arms)],
            self.dt,
        )
        self.joint_law = JointLaw() if joint_law is None else joint_law
        joints = JointTorques(self.plant, self.joint_law, self.dt)
        self.forces = InteractionModel(self.plant, scene, joints, walls=walls == "penalty")
        self._has_springs = bool(self.forces.springs)
        self._has_joints = joints.active
        self._has_interaction = self._has_springs or self.forces.has_contacts or self._has_joints
        cp = self.forces.contact_points
        self._reach = float(np.sqrt((cp**2).sum(axis=1)).max()) if cp.shape[0] else 0.0
        self._walls = [(w.point.copy(), w.normal.copy()) for w in self.forces.walls]
        self.measurements = MeasurementModel(self.plant, scene, self.sensors)
        self._nv_arms = [a.nv for a in self.plant.arms]
        self._n_tau = sum(self._nv_arms)
        self._command = CommandCheck(self._nv_arms)
        self._constrained = [i for i, e in enumerate(self.mj.equalities) if e is not None]
        self._object_geoms = frozenset(self.mj.object_geoms)
        self._wall_geoms = frozenset(self.mj.wall_geoms)
        self._points = np.asarray(scene.contact_points, dtype=float).reshape(-1, 3)
        self._cbuf = np.zeros(6)
        self._cmd = np.zeros(self._n_tau)
        self._t = 0.0
        self._residual = 0.0
        self._state_set = False
        if self._staged:  # the dispatcher finds this simulator by its data (weakly: no reference cycle kept alive)
            _STAGED[self.mj.data._address] = weakref.WeakMethod(self._passive)

    # ------------------------------------------------------------------ state
    def reset(self, state: State) -> None:
        """Set the plant state (actuator filters at rest unless ``state.actuator`` is given).

        Raises:
            ShapeError: wrong number of arms or joint-vector sizes, or an actuator state not (2, n_joints).
        """
        q, v = state_vectors(self.plant, self.scene.plane_height, state)
        mujoco.mj_resetData(self.mj.model, self.mj.data)
        self.mj.set_state(q, v)
        self._t = float(state.t)
        self.mj.data.time = self._t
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

    def state(self) -> State:
        """The current plant state (a copy)."""
        q, v = self.mj.get_state()
        return state_of(self.plant, q, v, self._t, self.actuators.state())

    # ------------------------------------------------------------------ dynamics
    def _rotation(self, q: np.ndarray) -> np.ndarray:
        x, y, z, w = q[self.plant.object_iq + 3 : self.plant.object_iq + 7].tolist()
        return rotation_wxyz(w, x, y, z)

    def _apply(self, q: np.ndarray, tau_pin: np.ndarray) -> None:
        """Set ``qfrc_applied`` to Pinocchio's generalised force ``tau_pin`` at configuration ``q``."""
        self.mj.data.qfrc_applied[:] = self.mj.force_to_mujoco(tau_pin, self._rotation(q))

    def _passive(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        """MuJoCo's passive-force callback (``interaction="stage"``): springs and walls at the evaluated state."""
        if not self._interacting(d.qpos):
            return
        q, v = self.mj.from_mujoco(d.qpos, d.qvel)
        zero = np.zeros(self.plant.model.nv)
        tau = self.forces.generalized_force(q, v, zero)
        if tau is not zero:
            d.qfrc_passive[:] += self.mj.force_to_mujoco(tau, self._rotation(q))

    def _interacting(self, qpos: np.ndarray) -> bool:
        """Whether a spring, a joint law or a wall can act at MuJoCo's configuration ``qpos`` (else it is zero).

        A wall can act only if the CoM is less than the contact points' largest distance from it away from (or
        behind) the wall plane.
        """
        if self._has_springs or self._has_joints:
            return True
        if not self._has_interaction:
            return False
        pG = qpos[self.mj.object_qpos : self.mj.object_qpos + 3]
        return any(float((point - pG) @ normal) + self._reach >= 0.0 for point, normal in self._walls)

    def _staged_block(self) -> contextlib.AbstractContextManager[None]:
        """The block in which MuJoCo evaluations see this simulator's springs and walls (``"stage"``)."""
        return _StagedBlock() if self._staged else contextlib.nullcontext()

    def _interaction_force(self, frc_tau: np.ndarray) -> np.ndarray:
        """The part of the interaction's generalised force the plant applies itself (all of it with ``"step"``)."""
        return np.zeros_like(frc_tau) if self._staged else frc_tau

    def _full(self, applied: np.ndarray) -> np.ndarray:
        out = np.zeros(self.plant.model.nv)
        out[: self._n_tau] = applied
        return out

    def wrist_reading(self) -> WristReading:
        """The grasp constraints' wrenches on the object and residuals at the data's last ``mj_forward``."""
        m, d, mj = self.mj.model, self.mj.data, self.mj
        out = WristReading()
        ob, ov = mj.object_body, mj.object_dof
        R = d.xmat[ob].reshape(3, 3)
        pG = d.xpos[ob]
        rows_all = d.efc_type[: d.nefc] == _EQUALITY
        vec = np.zeros(d.nefc)
        res = np.zeros(m.nv)
        for i in self._constrained:
            e = mj.equalities[i]
            rows = rows_all & (d.efc_id[: d.nefc] == e)
            vec[:] = 0.0
            vec[rows] = d.efc_force[: d.nefc][rows]
            mujoco.mj_mulJacTVec(m, d, res, vec)
            f = res[ov : ov + 3].copy()
            pE = d.site_xpos[mj.ee_sites[i]]
            n = R @ res[ov + 3 : ov + 6] + np.cross(pG - pE, f)
            out.wrenches[i] = np.concatenate([f, n])
            pg = d.site_xpos[mj.grasp_sites[i]]
            out.residual_position = max(out.residual_position, float(np.linalg.norm(pg - pE)))
            if self.scene.grasps[i].kind == "rigid":
                Rg = d.site_xmat[mj.grasp_sites[i]].reshape(3, 3)
                Re = d.site_xmat[mj.ee_sites[i]].reshape(3, 3)
                out.residual_rotation = max(out.residual_rotation, float(np.linalg.norm(pin.log3(Rg.T @ Re))))
        return out

    def contact_reading(self) -> tuple[np.ndarray, np.ndarray]:
        """The rigid-contact walls' wrench on the object at the data's last ``mj_forward`` (``walls="contact"``).

        Returns:
            The wrench (f, n) the walls apply on the object, world-aligned at the CoM [N, N m] (6,), and the
            forces per scene contact point [N] ((K, 3), world frame: each MuJoCo contact's force on the nearest
            contact point). Zeros when nothing touches (and always with penalty walls).
        """
        m, d = self.mj.model, self.mj.data
        points = np.zeros_like(self._points)
        W = np.zeros(6)
        if not self._rigid_walls:
            return W, points
        ob = self.mj.object_body
        pG = d.xpos[ob]
        R = d.xmat[ob].reshape(3, 3)
        buf = self._cbuf
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(c.geom[0]), int(c.geom[1])
            if g2 in self._object_geoms and g1 in self._wall_geoms:
                sign = 1.0  # the force geom 1 (the wall) exerts on geom 2 (the object)
            elif g1 in self._object_geoms and g2 in self._wall_geoms:
                sign = -1.0
            else:
                continue
            mujoco.mj_contactForce(m, d, i, buf)  # contact frame: (normal, tangent 1, tangent 2, torques)
            C = c.frame.reshape(3, 3)  # rows: the contact frame's axes in the world, the first the normal
            f = sign * (C.T @ buf[:3])
            n = sign * (C.T @ buf[3:])
            r = c.pos - pG
            W[:3] += f
            W[3:] += n + np.cross(r, f)
            if points.shape[0]:
                local = R.T @ r  # the contact position in the object frame
                k = int(np.argmin(((self._points - local) ** 2).sum(axis=1)))
                points[k] += f
        return W, points

    def _forward(self, q: np.ndarray, applied: np.ndarray, frc_tau: np.ndarray) -> WristReading:
        """``mj_forward`` under the arm torques ``applied`` [N m] and the interaction's generalised force ``frc_tau``.

        ``frc_tau`` in Pinocchio's coordinates (applied here with ``"step"``, by the callback with ``"stage"``).
        Returns the grasps' reading.
        """
        self._apply(q, self._full(applied) + self._interaction_force(frc_tau))
        with self._staged_block():
            mujoco.mj_forward(self.mj.model, self.mj.data)
        return self.wrist_reading()

    def _physics_step(self, cmd: np.ndarray) -> None:
        """One MuJoCo step under the held command ``cmd`` (springs and walls at the step's start with ``"step"``).

        With ``"stage"`` the caller has installed the passive-force callback.
        """
        d = self.mj.data
        if self._staged or not self._interacting(d.qpos):  # the arm torques alone (no object entries)
            d.qfrc_applied[:] = 0.0
            d.qfrc_applied[self.mj.dof_of_pin] = self.actuators.output(cmd)
        else:
            q, v = self.mj.get_state()
            self._apply(q, self.forces.generalized_force(q, v, self._full(self.actuators.output(cmd))))
        mujoco.mj_step(self.mj.model, d)
        self.actuators.advance(cmd)

    def step(self, tau_cmd: np.ndarray | None = None, n: int = 1) -> None:
        """Advance ``n`` physics steps under a held command (stacked over the arms) [N m]; no recording."""
        cmd = self._cmd if tau_cmd is None else as_vector(tau_cmd, self._n_tau, "tau_cmd")
        self._cmd = np.array(cmd, dtype=float)
        with self._staged_block():
            for _ in range(int(n)):
                self._physics_step(self._cmd)
        self._t += int(n) * self.dt

    def energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Total mechanical energy [J] at Pinocchio's (q, v): kinetic + gravity + springs + wall penalties."""
        model, data = self.plant.model, self.plant.data
        e = float(pin.computeKineticEnergy(model, data, q, v)) + float(pin.computePotentialEnergy(model, data, q))
        pin.framesForwardKinematics(model, data, q)
        return self.forces.stored_energy(e)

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
        """Simulate ``duration`` seconds under ``controller`` (None: zero torque), recording every control tick.

        As :meth:`mic_pin.sim.Simulator.run` (the same arguments, series, warm start and errors; ``progress`` is
        accepted and ignored).

        Raises:
            DivergenceError: non-finite state or a speed above ``max_speed`` (carries ``time``, ``last_state``,
                the partial ``result``).
            ConstraintViolationError: a grasp residual above ``constraint_tolerance`` (same attributes).
            ControllerFailureError: the controller raised or returned an output the plant cannot apply.
            InvalidInputError: no initial state or a controller without ``reset`` / ``compute``.
        """
        del progress
        duration = as_positive(duration, "duration")
        if controller is not None and not (
            callable(getattr(controller, "compute", None)) and callable(getattr(controller, "reset", None))
        ):
            raise InvalidInputError(
                f"controller must have reset() and compute(measurement), got {type(controller).__name__}",
                name="controller",
                value=controller,
            )
        if state is not None:
            self.reset(state)
        elif not self._state_set:
            raise InvalidInputError("no initial state: pass state=... or call reset(state) first", name="state")
        ctl: Controller = ZeroTorque(self._nv_arms) if controller is None else controller
        n_ticks = math.floor(duration / self.control_period + 1e-9) + 1
        rec = Recorder(n_ticks, self.plant, self.forces.contact_points.shape[0], self.record_energy)
        meta = self._metadata(ctl, duration)
        t0 = self._t
        wall_start = _time.perf_counter()
        events: list[RunEvent] = []
        k_done = [0]
        good = [self.state()]
        try:
            try:
                ctl.reset()
            except Exception as e:
                raise controller_failure(e, t0, "reset") from e
            if warm_start:
                meta["simulation"]["warm_start"] = ws = self._warm_start(ctl)
                if not ws["settled"]:
                    events.append(warm_start_event(t0, int(ws["iterations"]), ws["last_change"]))
                meta["initial_state"] = self.state().as_dict()
            self._ticks(ctl, rec, n_ticks, t0, events, k_done, good)
        except SimulationError as e:
            meta.update(completed=False, error=f"{type(e).__name__}: {e}", stopped_at=e.time)
            meta["wall_time"] = _time.perf_counter() - wall_start
            e.result = SimResult(series=rec.series(k_done[0]), metadata=meta, events=events)
            e.last_state = good[0]
            raise
        self._t = t0 + (n_ticks - 1) * self.control_period
        meta.update(completed=True, wall_time=_time.perf_counter() - wall_start)
        return SimResult(series=rec.series(n_ticks), metadata=meta, events=events)

    def _tick_reading(self, q: np.ndarray, v: np.ndarray, frc: Interaction, t: float) -> dict[int, np.ndarray]:
        """The true wrist wrenches at a tick under the torque applied before it; checks residual and speed."""
        vv = float(v.dot(v))
        if not (vv <= self.max_speed**2 and math.isfinite(float(q.dot(q)))):
            raise DivergenceError(f"the state became non-finite or faster than max_speed = {self.max_speed:g}", time=t)
        wrist = dict(frc.compliant)
        reading = self._forward(q, self.actuators.output(self._cmd), frc.tau)
        wrist.update(reading.wrenches)
        tol = self.constraint_tolerance
        if reading.residual_position > tol or reading.residual_rotation > tol:
            raise ConstraintViolationError(
                f"grasp residual {reading.residual_position:.3g} m / {reading.residual_rotation:.3g} rad exceeds "
                f"constraint_tolerance = {tol:g}",
                time=t,
            )
        self._residual = reading.residual_position
        return wrist

    def _ticks(
        self,
        ctl: Controller,
        rec: Recorder,
        n_ticks: int,
        t0: float,
        events: list[RunEvent],
        k_done: list[int],
        good: list[State],
    ) -> None:
        """The control ticks of :meth:`run` from the current state."""
        for k in range(n_ticks):
            k_done[0] = k
            t = t0 + k * self.control_period
            q, v = self.mj.get_state()
            frc = self.forces.evaluate(q, v)
            wrist = self._tick_reading(q, v, frc, t)
            if self._rigid_walls:  # MuJoCo's contacts at this tick's mj_forward (the module docstring)
                frc.contact, frc.points = self.contact_reading()
            good[0] = state_of(self.plant, q, v, t, self.actuators.state())
            meas = self.measurements.measure(t, q, v, frc, wrist)
            try:
                out = ctl.compute(meas)
                cmd = self._command(out)
                rec.diagnostics(k, out.diagnostics)
                events.extend(out.events or [])
            except Exception as exc:
                raise controller_failure(exc, t, "compute") from exc
            self._cmd = cmd
            applied = self.actuators.output(cmd)
            e = self.energy(q, v) if self.record_energy else 0.0
            rec.record(k, t, q, v, cmd, applied, frc, wrist, meas.wrist_wrenches, e, self._residual)
            if k == n_ticks - 1:
                break
            with self._staged_block():
                for _ in range(self.substeps):
                    self._physics_step(cmd)
            self.mj.data.time = t + self.control_period

    def _warm_start(self, ctl: Controller, max_iter: int = 100, rtol: float = 1e-9) -> dict[str, Any]:
        """Hold τ₀ = controller(measurement under τ₀) before the start, as :meth:`mic_pin.sim.Simulator.run` does.

        :func:`mic_pin.core.warm_start.warm_start` on this plant's initial measurement (the grasp wrenches of an
        ``mj_forward`` under the applied command), the sensor noise rewound before each measurement and after; the
        same record and settling rule as mic-pin's plant (:data:`mic_pin.sim.simulator.WARM_START_SETTLED_RTOL`).
        """
        q, v = self.mj.get_state()
        t = self._t
        noise_state = self.sensors.rng.bit_generator.state
        frc = self.forces.evaluate(q, v)
        lim = self.actuators.limit

        def measure() -> Measurement:
            wrist = dict(frc.compliant)
            wrist.update(self._forward(q, self.actuators.output(self._cmd), frc.tau).wrenches)
            self.sensors.rng.bit_generator.state = noise_state
            return self.measurements.measure(t, q, v, replace(frc, oMo=frc.oMo.copy()), wrist)

        def apply(cmd: np.ndarray) -> None:
            self.actuators.reset(np.where(self.actuators.pre_sat, np.clip(cmd, -lim, lim), cmd))
            self._cmd = np.array(cmd, dtype=float)

        try:
            ws = warm_start(ctl, measure, apply, self._cmd, max_iter=max_iter, rtol=rtol, command=self._command)
        except SimulationError:
            raise
        except Exception as e:
            raise controller_failure(e, t, "warm start: compute") from e
        self.sensors.rng.bit_generator.state = noise_state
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
        versions = library_versions()
        versions["mujoco"] = str(mujoco.__version__)
        return {
            "scene": self.scene.describe(),
            "simulation": {
                "plant": "mujoco",
                "dt": self.dt,
                "control_period": self.control_period,
                "substeps": self.substeps,
                "integrator": self.integrator,
                "interaction": self.interaction,
                "walls": self.walls,
                "contact": None if self.contact is None else self.contact.as_dict(self.dt),
                "weld": self.weld.as_dict(self.dt),
                "constraint_tolerance": self.constraint_tolerance,
                "max_speed": self.max_speed,
                "noise": self.noise.as_dict(),
                "duration": duration,
                "joint_law": self.joint_law.as_dict(),
                "warm_start": None,
            },
            "initial_state": self.state().as_dict(),
            "controller": type(controller).__name__,
            "versions": versions,
            "wrench_convention": "wrench (f, n) the EE applies on the object, world-aligned at the EE origin",
        }
