"""The plant: fixed-step simulation of a scene on Pinocchio's constrained dynamics, driven by a controller.

Per physics step (size ``dt``)::

    tau_ext = Σ Jᵀ W          compliant-grasp springs and wall penalty contacts as generalised forces
    a       = constraintDynamics(q, v, tau_applied + tau_ext)   rigid / pivot grasps, Baumgarte drift correction
    v      += dt a;  q = q ⊕ dt v                             (semi-implicit Euler; or RK2 / RK4)

The controller runs every ``control_period`` (an integer multiple of ``dt``); its torque command is held
(zero-order hold) in between and passes through the actuators (filter, saturation) at every physics step.

Step-size study (``python benchmarks/bench_plant.py --convergence``: Example 2 driven into the wall, 1.5 s with the
impact, 1 kHz control, against rk4 at dt = 1e-4; max errors over the run):

==========  =======  ================  ==========================
integrator  dt       object position   contact force (peak 1572 N)
==========  =======  ================  ==========================
euler       1 ms     7.6e-4 m          37 N (2.3 %)
euler       0.25 ms  1.9e-4 m          8.9 N (0.6 %)
rk2         1 ms     3.9e-5 m          4.3 N (0.3 %)
rk4         1 ms     3.3e-7 m          0.04 N (2.5e-5)
==========  =======  ================  ==========================

Euler (the default, one dynamics call per step) at 1 ms is good for plots and closed-loop behaviour; use
``integrator="rk4"`` (4 calls per step) where numbers are compared against closed forms or conservation laws.

At each control tick the sensors read the state *before* the new command acts: the wrist wrenches of rigid /
pivot grasps come from the constraint forces ``data.lambda_c`` at the current state under the torque applied just
before the tick; those of compliant grasps from the spring-damper. The controller receives a
:class:`mic_pin.core.control.Measurement` and never the simulator.

Compliant grasp (RCC) model, grasp frame g on the object (R_g, p_g), EE frame e (R_e, p_e), object CoM twist
(v_G, ω):

.. math::
    s = R_g^T (p_e - p_g) - l_{free}, \\qquad \\dot s = R_g^T (v_e - v_G - \\omega \\times (p_e - p_G)), \\qquad
    f = R_g (K s + D \\dot s)

f acts on the object at the EE origin p_e and −f on the EE (the conservative, momentum-consistent choice:
the spring energy ½ sᵀ K s is conserved by the undamped system). A rotational part n = R_g (K_r log3(R_gᵀ R_e) +
D_r R_gᵀ(ω_e − ω)) acts on the object and −n on the EE when K_r or D_r is non-zero.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
import pinocchio as pin

from mic_pin.core.control import Controller, ControlOutput, Measurement
from mic_pin.core.grasp import Grasp
from mic_pin.exceptions import (
    ConstraintViolationError,
    DivergenceError,
    InvalidInputError,
    NotPositiveError,
    ShapeError,
)
from mic_pin.sim.actuators import ActuatorBank
from mic_pin.sim.model import PlantModel, build_plant_model
from mic_pin.sim.result import SimResult, library_versions
from mic_pin.sim.scene import Scene
from mic_pin.sim.sensors import SensorNoise, Sensors
from mic_pin.validation import as_positive, as_vector

__all__ = ["Evaluation", "Integrator", "Simulator", "State", "ZeroTorque"]

Integrator = Literal["euler", "rk2", "rk4"]
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
# hot-path Pinocchio functions (module-level names: one lookup less per call)
_computeJointJacobians = pin.computeJointJacobians
_updateFramePlacement = pin.updateFramePlacement
_getFrameJacobian = pin.getFrameJacobian
_constraintDynamics = pin.constraintDynamics
_integrate = pin.integrate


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


@dataclass(frozen=True)
class _Spring:
    """A compliant grasp, precomputed for the force loop."""

    arm: int
    fid: int
    t: np.ndarray  # grasp origin in the object frame
    tf: tuple[float, float, float]  # the same as floats
    R: np.ndarray  # grasp orientation in the object frame
    K: np.ndarray
    D: np.ndarray
    l0: np.ndarray
    Kr: np.ndarray
    Dr: np.ndarray
    iso: bool  # K = k I, D = d I, l0 = 0: the force needs no grasp-frame rotation
    k: float
    d: float
    rot: bool

    @classmethod
    def of(cls, g: Grasp, fid: int) -> _Spring:
        K, D = g.stiffness[:3].copy(), g.damping[:3].copy()
        iso = bool(np.all(K == K[0]) and np.all(D == D[0]) and not np.any(g.free_length))
        rot = bool(np.any(g.stiffness[3:] > 0) or np.any(g.damping[3:] > 0))
        t = g.placement.translation.copy()
        tf = (float(t[0]), float(t[1]), float(t[2]))
        return cls(
            arm=int(g.arm),
            fid=int(fid),
            t=t,
            tf=tf,
            R=g.placement.rotation.copy(),
            K=K,
            D=D,
            l0=g.free_length.copy(),
            Kr=g.stiffness[3:].copy(),
            Dr=g.damping[3:].copy(),
            iso=iso,
            k=float(K[0]),
            d=float(D[0]),
            rot=rot,
        )


@dataclass
class _Forces:
    """External generalised forces at one state and what produced them."""

    tau: np.ndarray
    compliant: dict[int, np.ndarray]  # arm -> wrench on the object at the EE origin, world-aligned (6,)
    points: np.ndarray  # (K, 3) contact forces on the object [N]
    contact: np.ndarray  # (6,) total contact wrench on the object at the CoM, world-aligned
    oMo: pin.SE3  # a fresh object (not Pinocchio's data)
    R: tuple[float, ...]  # its rotation, row-major
    p: tuple[float, float, float]  # its position
    twist: np.ndarray  # object (v_G, ω) LWA at the CoM


class Simulator:
    """Fixed-step simulator of a :class:`~mic_pin.sim.scene.Scene`.

    Args:
        scene: The scene.
        dt: Physics step [s] (> 0).
        control_period: Controller period [s], an integer multiple of ``dt`` (default: ``dt``).
        integrator: ``"euler"`` (semi-implicit Euler, 1 dynamics call per step, order 1), ``"rk2"`` (explicit
            midpoint, 2 calls, order 2) or ``"rk4"`` (classic Runge–Kutta, 4 calls, order 4) on the constrained
            dynamics; the Runge–Kutta schemes are in Munthe-Kaas form (q = q0 ⊕ Θ, Θ' = dexp⁻¹_Θ v) so that the
            object's Lie-group joint keeps their order.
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

    Raises:
        NotPositiveError: non-positive ``dt``, ``control_period``, tolerances.
        InvalidInputError: ``control_period`` not a multiple of ``dt``, unknown integrator.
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
    ) -> None:
        if not isinstance(scene, Scene):
            raise InvalidInputError("Simulator needs a mic_pin.sim.Scene", name="scene", value=scene)
        self.scene = scene
        self.dt = as_positive(dt, "dt")
        self.control_period = self.dt if control_period is None else as_positive(control_period, "control_period")
        ratio = self.control_period / self.dt
        self.substeps = round(ratio)
        if self.substeps < 1 or abs(ratio - self.substeps) > 1e-6 * max(1.0, ratio):
            raise InvalidInputError(
                f"control_period ({self.control_period:g} s) must be an integer multiple of dt ({self.dt:g} s)",
                name="control_period",
                value=self.control_period,
            )
        if integrator not in ("euler", "rk2", "rk4"):
            raise InvalidInputError(
                f"unknown integrator {integrator!r}; valid: 'euler', 'rk2', 'rk4'", name="integrator", value=integrator
            )
        self.integrator: Integrator = integrator
        self.baumgarte = min(0.2 / self.dt, 500.0) if baumgarte is None else as_positive(baumgarte, "baumgarte")
        self.constraint_tolerance = as_positive(constraint_tolerance, "constraint_tolerance")
        self.max_speed = as_positive(max_speed, "max_speed")
        if int(prox_max_iter) < 1:
            raise NotPositiveError("prox_max_iter", prox_max_iter)
        self.prox = pin.ProximalSettings(
            as_positive(prox_accuracy, "prox_accuracy"), as_positive(prox_mu, "prox_mu"), int(prox_max_iter)
        )
        self._prox_params = {"accuracy": float(prox_accuracy), "mu": float(prox_mu), "max_iter": int(prox_max_iter)}
        self.noise = noise or SensorNoise()
        self.sensors = Sensors(self.noise)
        self._noisy = self.noise.active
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
        self._nv_arms = [a.nv for a in self.plant.arms]
        self._n_tau = sum(self._nv_arms)
        self._has_constraints = len(self.plant.constraint_models) > 0
        self._cm, self._cd = self.plant.constraint_models, self.plant.constraint_datas
        self._c6 = [c.type == pin.ContactType.CONTACT_6D for c in self.plant.constraint_models]
        self._cinfo: list[tuple[int, int, tuple[float, ...] | None, bool, Any]] = [
            (
                arm,
                row,
                None if np.array_equal(R, np.eye(3)) else tuple(float(x) for x in R.reshape(-1)),
                is6,
                self.plant.constraint_datas[k],
            )
            for k, (arm, row, is6) in enumerate(zip(self.plant.constraint_grasps, self.plant.constraint_rows, self._c6))
            for R in (scene.grasps[arm].placement.rotation,)
        ]
        iv = 0
        for a in self.plant.arms:  # the arms' joints come first in v, contiguous, in arm order
            if a.iv != iv:  # pragma: no cover - guaranteed by build_plant_model
                raise InvalidInputError("internal: arm velocity slices are not contiguous", name="plant")
            iv += a.nv
        self._tau_full = np.zeros(self.model.nv)
        self._jo = self.plant.object_joint_id
        self._obj_v = slice(self.plant.object_iv, self.plant.object_iv + self.plant.object_nv)
        self._compliant = [
            _Spring.of(g, self.plant.arms[g.arm].ee_frame_id) for g in scene.grasps if g.kind == "compliant"
        ]
        self._cp = np.asarray(scene.contact_points, dtype=float).reshape(-1, 3)
        self._walls = list(scene.walls)
        self._use_contacts = len(self._walls) > 0 and self._cp.shape[0] > 0
        reach = float(np.sqrt((self._cp**2).sum(axis=1)).max()) * (1 + 1e-9) if self._cp.shape[0] else 0.0
        self._reach = [reach] * len(self._walls)
        self._wallf: list[tuple[float, ...]] = [
            (
                *(float(x) for x in (*w.point, *w.normal)),
                r,
                float(w.stiffness),
                float(w.damping),
                float(w.friction),
                float(w.friction_velocity) ** 2,
            )
            for w, r in zip(self._walls, self._reach)
        ]
        self._cpf = [(float(a), float(b), float(c)) for a, b, c in self._cp]
        self._planar = bool(self.plant.planar)
        self._h = float(scene.plane_height) if self._planar else 0.0
        self._oiq, self._oiv = int(self.plant.object_iq), int(self.plant.object_iv)
        self._q = pin.neutral(self.model)
        self._v = np.zeros(self.model.nv)
        self._t = 0.0
        self._cmd = np.zeros(self._n_tau)
        self._state_set = False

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
        if not isinstance(state, State):
            raise InvalidInputError("expected a mic_pin.sim.State", name="state", value=state)
        n = self.scene.n_arms
        if len(state.q) != n or len(state.v) != n:
            raise ShapeError("State.q / State.v (arms)", (n,), (len(state.q), len(state.v)))
        q = np.zeros(self.model.nq)
        v = np.zeros(self.model.nv)
        for i, a in enumerate(self.plant.arms):
            q[a.iq : a.iq + a.nq] = as_vector(state.q[i], a.nq, f"State.q[{i}]")
            v[a.iv : a.iv + a.nv] = as_vector(state.v[i], a.nv, f"State.v[{i}]")
        M = state.object_pose
        if not isinstance(M, pin.SE3):
            raise InvalidInputError("State.object_pose must be a pinocchio.SE3", name="object_pose", value=M)
        tw = as_vector(state.object_twist, 6, "State.object_twist")
        R = M.rotation
        p = self.plant
        if p.planar:
            h = self.scene.plane_height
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

    def state(self) -> State:
        """The current plant state (a copy)."""
        return self._make_state(self._q, self._v, self._t)

    def _make_state(self, q: np.ndarray, v: np.ndarray, t: float) -> State:
        pin.forwardKinematics(self.model, self.data, q)
        oMo = self.data.oMi[self.plant.object_joint_id].copy()
        return State(
            q=[q[a.iq : a.iq + a.nq].copy() for a in self.plant.arms],
            v=[v[a.iv : a.iv + a.nv].copy() for a in self.plant.arms],
            object_pose=oMo,
            object_twist=self._object_twist(oMo.rotation, v),
            t=float(t),
            actuator=self.actuators.state(),
        )

    def _object_twist(self, R: np.ndarray, v: np.ndarray) -> np.ndarray:
        p = self.plant
        vo = v[p.object_iv : p.object_iv + p.object_nv]
        if p.planar:
            lin = R[:, :2] @ vo[:2]
            return np.array([lin[0], lin[1], 0.0, 0.0, 0.0, vo[2]])
        return np.concatenate([R @ vo[:3], R @ vo[3:]])

    # ------------------------------------------------------------------ forces
    def _object_pose(self, q: np.ndarray) -> tuple[tuple[float, ...], tuple[float, float, float]]:
        """Object rotation (row-major 9 floats) and CoM position [m] read off q (as Pinocchio's joint ``calc``).

        Planar joint: q = (x, y, cos θ, sin θ) on the plane z = h (exact); free-flyer: q = (p, x, y, z, w) with
        Eigen's quaternion-to-matrix formula (the one Pinocchio uses; no normalisation either).
        """
        i = self._oiq
        if self._planar:
            x, y, c, s = q[i : i + 4].tolist()
            return (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0), (x, y, self._h)
        px, py, pz, qx, qy, qz, qw = q[i : i + 7].tolist()
        tx, ty, tz = 2.0 * qx, 2.0 * qy, 2.0 * qz
        twx, twy, twz = tx * qw, ty * qw, tz * qw
        txx, txy, txz = tx * qx, ty * qx, tz * qx
        tyy, tyz, tzz = ty * qy, tz * qy, tz * qz
        return (
            (
                1.0 - (tyy + tzz),
                txy - twz,
                txz + twy,
                txy + twz,
                1.0 - (txx + tzz),
                tyz - twx,
                txz - twy,
                tyz + twx,
                1.0 - (txx + tyy),
            ),
            (px, py, pz),
        )

    def _object_twist_f(self, R: tuple[float, ...], v: np.ndarray) -> tuple[float, ...]:
        """Object (v_G, ω) world-aligned at the CoM, from the joint velocity (Pinocchio's LWA joint Jacobian)."""
        i = self._oiv
        R00, R01, R02, R10, R11, R12, R20, R21, R22 = R
        if self._planar:
            ux, uy, w = v[i : i + 3].tolist()
            return (R00 * ux + R01 * uy, R10 * ux + R11 * uy, 0.0, 0.0, 0.0, w)
        ux, uy, uz, wx, wy, wz = v[i : i + 6].tolist()
        return (
            R00 * ux + R01 * uy + R02 * uz,
            R10 * ux + R11 * uy + R12 * uz,
            R20 * ux + R21 * uy + R22 * uz,
            R00 * wx + R01 * wy + R02 * wz,
            R10 * wx + R11 * wy + R12 * wz,
            R20 * wx + R21 * wy + R22 * wz,
        )

    def _forces(self, q: np.ndarray, v: np.ndarray) -> _Forces:
        """Springs and contacts at (q, v): the generalised force and what produced it (used at control ticks)."""
        out = self._ext(q, v, self._tau_full, True)
        assert isinstance(out, _Forces)
        return out

    def _tau(self, q: np.ndarray, v: np.ndarray, base: np.ndarray) -> np.ndarray:
        """``base`` + the springs' and contacts' generalised force at (q, v) (``base`` itself when there is none)."""
        out = self._ext(q, v, base, False)
        assert isinstance(out, np.ndarray)
        return out

    def _ext(self, q: np.ndarray, v: np.ndarray, base: np.ndarray, full: bool) -> np.ndarray | _Forces:
        """The hot path of every dynamics evaluation: base + Σ Jᵀ W of springs and contacts at (q, v).

        3-vector algebra on Python floats; the object pose and twist come from q and v directly (no kinematics
        pass unless a compliant grasp needs the EE); a wall is looked at only when a contact point can reach it.
        With ``full`` the wrenches, pose and twist are returned too (a :class:`_Forces` with tau = the force
        alone when ``base`` is zero).
        """
        if self._planar:  # as _object_pose / _object_twist_f, inline
            i = self._oiq
            ox, oy, R00, R10 = q[i : i + 4].tolist()
            R01, oz = -R10, self._h
            R: tuple[float, ...] = (R00, R01, 0.0, R10, R00, 0.0, 0.0, 0.0, 1.0)
            R02 = R12 = R20 = R21 = 0.0
            R11, R22 = R00, 1.0
            if full or self._compliant:
                i = self._oiv
                ux, uy, w = v[i : i + 3].tolist()
                tw: tuple[float, ...] | None = (R00 * ux + R01 * uy, R10 * ux + R11 * uy, 0.0, 0.0, 0.0, w)
            else:
                tw = None
        else:
            R, (ox, oy, oz) = self._object_pose(q)
            R00, R01, R02, R10, R11, R12, R20, R21, R22 = R
            tw = self._object_twist_f(R, v) if (full or self._compliant) else None
        fx = fy = fz = nx = ny = nz = 0.0  # wrench on the object at the CoM, world-aligned
        tau: np.ndarray | None = None
        compliant: dict[int, np.ndarray] = {}
        R_o: np.ndarray | None = None
        if self._compliant:
            model, data = self.model, self.data
            _computeJointJacobians(model, data, q)
            assert tw is not None
            vx, vy, vz, wx, wy, wz = tw
            for c in self._compliant:
                fid = c.fid
                oMe = _updateFramePlacement(model, data, fid)
                J_e = _getFrameJacobian(model, data, fid, _LWA)
                ve = J_e.dot(v).tolist()
                ex, ey, ez = oMe.translation.tolist()
                rx, ry, rz = ex - ox, ey - oy, ez - oz  # EE origin from the CoM
                # velocity of the EE origin relative to the object's material point there
                ux = ve[0] - vx - (wy * rz - wz * ry)
                uy = ve[1] - vy - (wz * rx - wx * rz)
                uz = ve[2] - vz - (wx * ry - wy * rx)
                t0, t1, t2 = c.tf
                gx, gy, gz = (
                    R00 * t0 + R01 * t1 + R02 * t2,
                    R10 * t0 + R11 * t1 + R12 * t2,
                    R20 * t0 + R21 * t1 + R22 * t2,
                )  # grasp origin from the CoM
                if c.iso:
                    k, d = c.k, c.d
                    W = np.array(
                        [k * (rx - gx) + d * ux, k * (ry - gy) + d * uy, k * (rz - gz) + d * uz, 0.0, 0.0, 0.0]
                    )
                else:
                    if R_o is None:
                        R_o = np.array(R).reshape(3, 3)
                    R_g = R_o @ c.R
                    f = R_g @ (
                        c.K * (R_g.T @ np.array([rx - gx, ry - gy, rz - gz]) - c.l0)
                        + c.D * (R_g.T @ np.array([ux, uy, uz]))
                    )
                    W = np.zeros(6)
                    W[:3] = f
                if c.rot:
                    if R_o is None:
                        R_o = np.array(R).reshape(3, 3)
                    R_g = R_o @ c.R
                    e = pin.log3(R_g.T @ oMe.rotation)
                    W[3:] = R_g @ (c.Kr * e + c.Dr * (R_g.T @ (np.array(ve[3:]) - np.array(tw[3:]))))
                if full:
                    compliant[c.arm] = W
                t_e = J_e.T.dot(W)
                tau = base - t_e if tau is None else tau - t_e
                f0, f1, f2, m0, m1, m2 = W.tolist()
                fx += f0
                fy += f1
                fz += f2
                nx += m0 + ry * f2 - rz * f1
                ny += m1 + rz * f0 - rx * f2
                nz += m2 + rx * f1 - ry * f0
        points = _EMPTY_POINTS
        contact = _ZERO6
        if self._use_contacts:  # per contact point on floats (K is a handful); a wall only when reachable
            rps: list[tuple[float, float, float]] | None = None
            vps: list[tuple[float, float, float]] | None = None
            Fp: list[list[float]] | None = None
            for wpx, wpy, wpz, wnx, wny, wnz, reach, kw, bw, mu, eps2 in self._wallf:
                if (wpx - ox) * wnx + (wpy - oy) * wny + (wpz - oz) * wnz + reach <= 0.0:
                    continue  # no contact point can be behind the wall
                if rps is None:  # lever arms R_o c_i from the CoM, world frame
                    rps = [
                        (R00 * a + R01 * b + R02 * c, R10 * a + R11 * b + R12 * c, R20 * a + R21 * b + R22 * c)
                        for a, b, c in self._cpf
                    ]
                depths = [
                    (wpx - (r0 + ox)) * wnx + (wpy - (r1 + oy)) * wny + (wpz - (r2 + oz)) * wnz for r0, r1, r2 in rps
                ]
                if max(depths) <= 0.0:
                    continue
                if vps is None:  # point velocities v_G + ω × r_i
                    if tw is None:
                        tw = self._object_twist_f(R, v)
                    vx, vy, vz, wx, wy, wz = tw
                    vps = [
                        (vx + (r1 * -wz + r2 * wy), vy + (r0 * wz + r2 * -wx), vz + (r0 * -wy + r1 * wx))
                        for r0, r1, r2 in rps
                    ]
                if Fp is None:
                    Fp = [[0.0, 0.0, 0.0] for _ in rps]
                for d, (p0, p1, p2), Fi in zip(depths, vps, Fp):
                    if d <= 0.0:
                        continue
                    vn = p0 * wnx + p1 * wny + p2 * wnz
                    fn = kw * d - bw * vn
                    if fn <= 0.0:
                        continue  # unilateral: the penalty does not pull
                    a0, a1, a2 = fn * wnx, fn * wny, fn * wnz
                    if mu > 0.0:  # regularised Coulomb friction against the tangential velocity
                        t0, t1, t2 = p0 - vn * wnx, p1 - vn * wny, p2 - vn * wnz
                        g = mu * fn / math.sqrt(t0 * t0 + t1 * t1 + t2 * t2 + eps2)
                        a0, a1, a2 = a0 - g * t0, a1 - g * t1, a2 - g * t2
                    Fi[0] += a0
                    Fi[1] += a1
                    Fi[2] += a2
            if Fp is not None:
                assert rps is not None
                s0 = s1 = s2 = m01 = m02 = m10 = m12 = m20 = m21 = 0.0  # Σ F_i and Σ r_i F_iᵀ
                for (r0, r1, r2), (F0, F1, F2) in zip(rps, Fp):
                    s0 += F0
                    s1 += F1
                    s2 += F2
                    m01 += r0 * F1
                    m02 += r0 * F2
                    m10 += r1 * F0
                    m12 += r1 * F2
                    m20 += r2 * F0
                    m21 += r2 * F1
                c0, c1, c2 = m12 - m21, m20 - m02, m01 - m10
                if full:
                    points = np.array(Fp)
                    contact = np.array([s0, s1, s2, c0, c1, c2])
                fx += s0
                fy += s1
                fz += s2
                nx += c0
                ny += c1
                nz += c2
        if tau is None:
            if fx == 0.0 and fy == 0.0 and fz == 0.0 and nx == 0.0 and ny == 0.0 and nz == 0.0:
                tau = base  # nothing acts: Jᵀ 0 adds exact zeros
            else:
                tau = base.copy()
        if tau is not base:  # the object joint's share Jᵀ (f, n), J = its LWA Jacobian at the CoM
            i = self._oiv
            if self._planar:
                tau[i] += R00 * fx + R10 * fy
                tau[i + 1] += R01 * fx + R11 * fy
                tau[i + 2] += nz
            else:
                tau[i : i + 6] += (
                    R00 * fx + R10 * fy + R20 * fz,
                    R01 * fx + R11 * fy + R21 * fz,
                    R02 * fx + R12 * fy + R22 * fz,
                    R00 * nx + R10 * ny + R20 * nz,
                    R01 * nx + R11 * ny + R21 * nz,
                    R02 * nx + R12 * ny + R22 * nz,
                )
        if not full:
            return tau
        if self._compliant:  # the kinematics pass above is at this q: Pinocchio's own pose (the same numbers)
            oMo = self.data.oMi[self._jo].copy()
        elif self._planar:
            oMo = pin.SE3(np.array(R).reshape(3, 3), np.array([ox, oy, oz]))
        else:  # the same conversion as the free-flyer's
            oMo = pin.XYZQUATToSE3(q[self._oiq : self._oiq + 7])
        assert tw is not None
        return _Forces(
            tau=tau.copy() if tau is base else tau,
            compliant=compliant,
            points=points,
            contact=contact,
            oMo=oMo,
            R=R,
            p=(ox, oy, oz),
            twist=np.array(tw),
        )

    def _accel(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        if self._has_constraints:
            return _constraintDynamics(self.model, self.data, q, v, tau, self._cm, self._cd, self.prox)
        return pin.aba(self.model, self.data, q, v, tau)

    def _dexp_inv(self, q: np.ndarray, theta: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Θ' = J(Θ)⁻¹ v with J = ∂(q ⊕ Θ)/∂Θ (Pinocchio's ``dIntegrate``, ARG1).

        Only the object joint (SE(3) or SE(2)) differs from the identity; there J⁻¹ v = v + ½ [Θ, v] + 1/12
        [Θ, [Θ, v]] + O(|Θ|⁴ |v|) (the dexp⁻¹ series, B₄ terms dropped; Θ = O(dt), so RK4 keeps order 4).
        """
        sl = self._obj_v
        out = v.copy()
        if self.plant.planar:
            tx, ty, tw = theta[sl].tolist()
            ux, uy, uw = v[sl].tolist()
            # [Θ, v] for planar motions (ρ=(tx,ty,0), φ=(0,0,tw)): linear φ×u + ρ×ω, angular 0
            a0, a1 = -tw * uy + ty * uw, tw * ux - tx * uw
            b0, b1 = -tw * a1, tw * a0  # [Θ, [Θ, v]]: the angular part of [Θ, v] is zero
            out[sl] = [ux + 0.5 * a0 + b0 / 12.0, uy + 0.5 * a1 + b1 / 12.0, uw]
            return out
        r0, r1, r2, p0, p1, p2 = theta[sl].tolist()
        v0, v1, v2, w0, w1, w2 = v[sl].tolist()
        # c = [Θ, v] and e = [Θ, c], the spatial motion cross product [t, u] = (φ×v + ρ×ω, φ×ω) for
        # t = (ρ, φ), u = (v, ω)
        c0, c1, c2 = (
            p1 * v2 - p2 * v1 + r1 * w2 - r2 * w1,
            p2 * v0 - p0 * v2 + r2 * w0 - r0 * w2,
            p0 * v1 - p1 * v0 + r0 * w1 - r1 * w0,
        )
        c3, c4, c5 = p1 * w2 - p2 * w1, p2 * w0 - p0 * w2, p0 * w1 - p1 * w0
        e0, e1, e2 = (
            p1 * c2 - p2 * c1 + r1 * c5 - r2 * c4,
            p2 * c0 - p0 * c2 + r2 * c3 - r0 * c5,
            p0 * c1 - p1 * c0 + r0 * c4 - r1 * c3,
        )
        e3, e4, e5 = p1 * c5 - p2 * c4, p2 * c3 - p0 * c5, p0 * c4 - p1 * c3
        out[sl] = (
            v0 + 0.5 * c0 + e0 / 12.0,
            v1 + 0.5 * c1 + e1 / 12.0,
            v2 + 0.5 * c2 + e2 / 12.0,
            w0 + 0.5 * c3 + e3 / 12.0,
            w1 + 0.5 * c4 + e4 / 12.0,
            w2 + 0.5 * c5 + e5 / 12.0,
        )
        return out

    def _full(self, tau_arms: np.ndarray) -> np.ndarray:
        out = self._tau_full.copy()
        out[: self._n_tau] = tau_arms
        return out

    def _wrist_from_lambda(self, R_o: tuple[float, ...], out: dict[int, np.ndarray]) -> tuple[float, float]:
        """Constraint wrenches on the object, world-aligned at the EE origin, into ``out``; returns the largest
        grasp residual (position [m], rotation [rad]). ``R_o``: the object rotation, row-major (9 floats).

        ``lambda_c`` is the wrench on the object in the grasp frame at the grasp origin; its moment is carried to
        the EE origin, which differs from the grasp origin by the constraint residual only (Pinocchio's
        ``contact_placement_error``, whose linear part is R_gᵀ (p_grasp - p_EE) to first order).
        """
        lam = self.data.lambda_c.tolist()
        pos = rot = 0.0
        for arm, row, G, is6, cd in self._cinfo:
            if G is None:
                R00, R01, R02, R10, R11, R12, R20, R21, R22 = R_o
            else:  # R_o @ R_gl
                a00, a01, a02, a10, a11, a12, a20, a21, a22 = R_o
                b00, b01, b02, b10, b11, b12, b20, b21, b22 = G
                R00, R01, R02 = (
                    a00 * b00 + a01 * b10 + a02 * b20,
                    a00 * b01 + a01 * b11 + a02 * b21,
                    a00 * b02 + a01 * b12 + a02 * b22,
                )
                R10, R11, R12 = (
                    a10 * b00 + a11 * b10 + a12 * b20,
                    a10 * b01 + a11 * b11 + a12 * b21,
                    a10 * b02 + a11 * b12 + a12 * b22,
                )
                R20, R21, R22 = (
                    a20 * b00 + a21 * b10 + a22 * b20,
                    a20 * b01 + a21 * b11 + a22 * b21,
                    a20 * b02 + a21 * b12 + a22 * b22,
                )
            l0, l1, l2 = lam[row : row + 3]
            f0, f1, f2 = (
                R00 * l0 + R01 * l1 + R02 * l2,
                R10 * l0 + R11 * l1 + R12 * l2,
                R20 * l0 + R21 * l1 + R22 * l2,
            )
            e0, e1, e2, e3, e4, e5 = cd.contact_placement_error.vector.tolist()
            dx, dy, dz = (
                R00 * e0 + R01 * e1 + R02 * e2,
                R10 * e0 + R11 * e1 + R12 * e2,
                R20 * e0 + R21 * e1 + R22 * e2,
            )
            pos = max(pos, math.sqrt(dx * dx + dy * dy + dz * dz))
            n0, n1, n2 = dy * f2 - dz * f1, dz * f0 - dx * f2, dx * f1 - dy * f0
            if is6:
                l3, l4, l5 = lam[row + 3 : row + 6]
                n0 += R00 * l3 + R01 * l4 + R02 * l5
                n1 += R10 * l3 + R11 * l4 + R12 * l5
                n2 += R20 * l3 + R21 * l4 + R22 * l5
                rot = max(rot, math.sqrt(e3 * e3 + e4 * e4 + e5 * e5))
            out[arm] = np.array([f0, f1, f2, n0, n1, n2])
        return pos, rot

    def evaluate(self) -> Evaluation:
        """Accelerations and interaction forces at the current state under the currently applied torque."""
        q, v = self._q, self._v
        frc = self._forces(q, v)
        applied = self.actuators.output(self._cmd)
        a = self._accel(q, v, self._full(applied) + frc.tau)
        wrist = dict(frc.compliant)
        if self._has_constraints:
            self._wrist_from_lambda(frc.R, wrist)
        pin.forwardKinematics(self.model, self.data, q, v, a)
        pin.updateFramePlacements(self.model, self.data)
        acc = pin.getFrameClassicalAcceleration(self.model, self.data, self.plant.object_frame_id, _LWA)
        K = self._cp.shape[0]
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
        pos, rot = 0.0, 0.0
        for k, c in enumerate(self.plant.constraint_models):
            cd = self.plant.constraint_datas[k]
            pos = max(pos, float(np.linalg.norm(cd.oMc1.translation - cd.oMc2.translation)))
            if c.type == pin.ContactType.CONTACT_6D:
                rot = max(rot, float(np.linalg.norm(pin.log3(cd.oMc1.rotation.T @ cd.oMc2.rotation))))
        return pos, rot

    def energy(self, q: np.ndarray | None = None, v: np.ndarray | None = None) -> float:
        """Total mechanical energy [J]: kinetic + gravity + compliant-grasp springs + wall penalties."""
        q = self._q if q is None else q
        v = self._v if v is None else v
        model, data = self.model, self.data
        e = float(pin.computeKineticEnergy(model, data, q, v)) + float(pin.computePotentialEnergy(model, data, q))
        pin.framesForwardKinematics(model, data, q)
        oMo = data.oMi[self.plant.object_joint_id]
        for c in self._compliant:
            oMg = oMo * pin.SE3(c.R, c.t)
            oMe = data.oMf[c.fid]
            s = oMg.rotation.T @ (oMe.translation - oMg.translation) - c.l0
            e += 0.5 * float(s @ (c.K * s))
            if c.rot:
                th = pin.log3(oMg.rotation.T @ oMe.rotation)
                e += 0.5 * float(th @ (c.Kr * th))
        if self._use_contacts:
            P = self._cp @ oMo.rotation.T + oMo.translation
            for wall in self._walls:
                depth = np.maximum((wall.point - P) @ wall.normal, 0.0)
                e += 0.5 * wall.stiffness * float(depth @ depth)
        return e

    # ------------------------------------------------------------------ stepping
    def _step(
        self, q: np.ndarray, v: np.ndarray, cmd: np.ndarray, tau_ext: np.ndarray | None, a0: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """One physics step from (q, v) under the held command. ``tau_ext`` / ``a0`` may be given when known."""
        dt = self.dt
        model = self.model
        integrate = _integrate
        accel = self._accel
        tau_of = self._tau
        applied: np.ndarray | None = None
        if a0 is None:
            applied = self._full(self.actuators.output(cmd))
            a0 = accel(q, v, tau_of(q, v, applied) if tau_ext is None else applied + tau_ext)
        if self.integrator == "euler":
            v = v + dt * a0
            q = integrate(model, q, dt * v)
        else:
            if applied is None:
                applied = self._full(self.actuators.output(cmd))
            h = 0.5 * dt
            dexp_inv = self._dexp_inv
            # Runge–Kutta–Munthe-Kaas: integrate Θ with q(t) = q ⊕ Θ(t), Θ' = dexp⁻¹_Θ v, in a vector space
            th2 = h * v
            v2 = v + h * a0
            q2 = integrate(model, q, th2)
            a2 = accel(q2, v2, tau_of(q2, v2, applied))
            if self.integrator == "rk2":
                q = integrate(model, q, dt * dexp_inv(q, th2, v2))
                v = v + dt * a2
            else:
                d2 = dexp_inv(q, th2, v2)
                th3 = h * d2
                v3 = v + h * a2
                q3 = integrate(model, q, th3)
                a3 = accel(q3, v3, tau_of(q3, v3, applied))
                d3 = dexp_inv(q, th3, v3)
                th4 = dt * d3
                v4 = v + dt * a3
                q4 = integrate(model, q, th4)
                a4 = accel(q4, v4, tau_of(q4, v4, applied))
                d4 = dexp_inv(q, th4, v4)
                c = dt / 6.0
                # dt/6 (((v + 2 d2) + 2 d3) + d4) and dt/6 (((a0 + 2 a2) + 2 a3) + a4) in place, in this order
                # (the two-Panda run amplifies a reordered sum's round-off to ~1e-6 in a second)
                d2 *= 2.0
                d2 += v
                d3 *= 2.0
                d2 += d3
                d2 += d4
                d2 *= c
                q = integrate(model, q, d2)
                a2 *= 2.0
                a2 += a0
                a3 *= 2.0
                a2 += a3
                a2 += a4
                a2 *= c
                v = v + a2
        self.actuators.advance(cmd)
        return q, v

    def step(self, tau_cmd: np.ndarray | None = None, n: int = 1) -> None:
        """Advance ``n`` physics steps under a held command (stacked over the arms) [N m]; no recording."""
        cmd = self._cmd if tau_cmd is None else as_vector(tau_cmd, self._n_tau, "tau_cmd")
        self._cmd = np.array(cmd, dtype=float)
        q, v = self._q, self._v
        for _ in range(int(n)):
            q, v = self._step(q, v, self._cmd, None, None)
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
        than 1e-9 relative; on the two-Panda wall task MIC and OIC converge in 20 iterations, per-arm impedance
        slowly, to a last change of ~2e-4 N m after the 100 from a first one of 43 N m). It holds τ₀ as the
        torque applied before t = 0 (actuator filters at rest at that output, y = τ₀, ẏ = 0; saturated as the
        actuators would), then resets the controller, rewinds the sensor noise sequence and runs as usual. It
        replaces the state's held command and actuator state. The iteration count and last change are recorded
        in ``metadata["simulation"]["warm_start"]`` (None without a warm start).

        Args:
            controller: Anything with ``reset()`` and ``compute(Measurement) -> ControlOutput``.
            duration: [s] > 0; the run records ``floor(duration / control_period) + 1`` ticks from the start time.
            state: Initial state (default: the one set by :meth:`reset` or left by the previous run).
            progress: Show a tqdm bar on stderr.
            warm_start: Apply the controller's command on the initial measurement before t = 0 (see above).

        Returns:
            The :class:`~mic_pin.sim.result.SimResult` (series named as in docs/ARCHITECTURE.md).

        Raises:
            DivergenceError: non-finite state, a speed above ``max_speed`` or non-finite controller torques;
                carries ``time``, ``last_state`` (the last good tick) and the partial ``result``.
            ConstraintViolationError: a grasp residual above ``constraint_tolerance`` (same attributes).
            ShapeError: the controller returned torques of the wrong shape.
        """
        duration = as_positive(duration, "duration")
        if state is not None:
            self.reset(state)
        elif not self._state_set:
            raise InvalidInputError(
                "no initial state: pass state=... or call Simulator.reset(state) first", name="state"
            )
        if controller is None:
            controller = ZeroTorque(self._nv_arms)
        n_ticks = math.floor(duration / self.control_period + 1e-9) + 1
        rec = _Recorder(n_ticks, self)
        meta = self._metadata(controller, duration)
        meta["simulation"]["warm_start"] = None
        controller.reset()
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=n_ticks, desc="simulating", unit="tick", leave=False)
        chunk = max(1, n_ticks // 100)
        t0 = self._t
        q, v, cmd = self._q, self._v, self._cmd
        good: tuple[np.ndarray, np.ndarray, float, np.ndarray | None] = (q.copy(), v.copy(), t0, self.actuators.state())
        wall_start = _time.perf_counter()
        k = 0
        tol = self.constraint_tolerance
        speed2 = self.max_speed**2
        filtered = self.actuators.any_filter
        applied = np.zeros(self._n_tau)
        try:
            if warm_start:
                meta["simulation"]["warm_start"] = self._warm_start(controller)
                meta["initial_state"] = self._make_state(q, v, t0).as_dict()
                cmd = self._cmd
            # the loop's callables and settings as locals (one attribute lookup per run, not per tick)
            forces, accel, full_tau, act_out = self._forces, self._accel, self._full, self.actuators.output
            wrist_of, measure, compute, command = (
                self._wrist_from_lambda,
                self._measure,
                controller.compute,
                self._command,
            )
            record, step, energy = rec.record, self._step, self.energy
            has_constraints, period, extra_steps = self._has_constraints, self.control_period, self.substeps - 1
            record_energy, k_last = self.record_energy, n_ticks - 1
            for k in range(n_ticks):
                t = t0 + k * period
                vv = float(v.dot(v))
                if not (vv <= speed2 and math.isfinite(float(q.dot(q)))):
                    what = (
                        "the state became non-finite"
                        if not math.isfinite(vv + float(q.dot(q)))
                        else f"the velocity norm reached {math.sqrt(vv):.3g} > max_speed = {self.max_speed:g}"
                    )
                    raise DivergenceError(what, time=t)
                frc = forces(q, v)
                applied_prev = act_out(cmd) if (k == 0 or filtered) else applied
                a_prev: np.ndarray | None = None
                wrist_true = frc.compliant
                res_pos = 0.0
                if has_constraints:
                    a_prev = accel(q, v, full_tau(applied_prev) + frc.tau)
                    if not math.isfinite(float(a_prev.dot(a_prev))):
                        raise DivergenceError("the constrained dynamics returned non-finite accelerations", time=t)
                    res_pos, res_rot = wrist_of(frc.R, wrist_true)
                    if res_pos > tol or res_rot > tol:
                        raise ConstraintViolationError(
                            f"grasp residual {res_pos:.3g} m / {res_rot:.3g} rad exceeds constraint_tolerance = "
                            f"{tol:g}",
                            time=t,
                        )
                good = (q, v, t, self.actuators.state() if filtered else None)
                meas = measure(t, q, v, frc, wrist_true)
                out = compute(meas)
                cmd = command(out, t)
                applied = act_out(cmd)
                record(
                    k,
                    t,
                    q,
                    v,
                    cmd,
                    applied,
                    frc,
                    wrist_true,
                    meas.wrist_wrenches,
                    out,
                    energy(q, v) if record_energy else 0.0,
                    res_pos,
                )
                if bar is not None and (k % chunk == 0 or k == k_last):
                    bar.n = k + 1
                    bar.refresh()
                if k == k_last:
                    break
                # the tick's dynamics serve as the first stage when the applied torque did not change (equal bytes
                # imply equal values; a ±0 mismatch only recomputes the same accelerations)
                same = a_prev is not None and applied.tobytes() == applied_prev.tobytes()
                q, v = step(q, v, cmd, frc.tau, a_prev if same else None)
                for _ in range(extra_steps):
                    q, v = step(q, v, cmd, None, None)
        except (DivergenceError, ConstraintViolationError) as e:
            meta.update(
                completed=False,
                error=f"{type(e).__name__}: {e}",
                stopped_at=e.time,
                wall_time=_time.perf_counter() - wall_start,
            )
            e.result = SimResult(series=rec.series(k), metadata=meta)
            gq, gv, gt, gact = good
            self._q, self._v, self._t, self._cmd = gq.copy(), gv.copy(), gt, cmd
            if gact is not None:
                self.actuators.y, self.actuators.yd = gact[0].copy(), gact[1].copy()
            last = self._make_state(self._q, self._v, gt)
            last.actuator = gact
            e.last_state = last
            raise
        finally:
            if bar is not None:
                bar.close()
        self._q, self._v, self._cmd = q, v, cmd
        self._t = t0 + (n_ticks - 1) * self.control_period
        meta.update(completed=True, wall_time=_time.perf_counter() - wall_start)
        return SimResult(series=rec.series(n_ticks), metadata=meta)

    def _warm_start(self, controller: Controller, max_iter: int = 100, rtol: float = 1e-9) -> dict[str, float]:
        """Hold τ₀ = controller(measurement under τ₀) as the torque applied before the start (see :meth:`run`).

        Fixed-point iteration from the held command; the controller is reset before each evaluation and the sensor
        noise sequence rewound, so every evaluation is a first tick. Returns the iterations and the last change.
        """
        q, v, t = self._q, self._v, self._t
        noise_state = self.sensors.rng.bit_generator.state
        frc = self._forces(q, v)
        lim = self.actuators.limit
        change = math.inf
        it = 0
        while it < max_iter and change > rtol * max(1.0, float(np.linalg.norm(self._cmd))):
            it += 1
            wrist = dict(frc.compliant)
            if self._has_constraints:
                a = self._accel(q, v, self._full(self.actuators.output(self._cmd)) + frc.tau)
                if not math.isfinite(float(a @ a)):
                    raise DivergenceError(
                        "warm start: the constrained dynamics returned non-finite accelerations", time=t
                    )
                self._wrist_from_lambda(frc.R, wrist)
            self.sensors.rng.bit_generator.state = noise_state
            meas = self._measure(t, q, v, replace(frc, oMo=frc.oMo.copy()), wrist)  # a pose of its own each time
            cmd = self._command(controller.compute(meas), t)
            controller.reset()
            change = float(np.linalg.norm(cmd - self._cmd))
            self.actuators.reset(np.where(self.actuators.pre_sat, np.clip(cmd, -lim, lim), cmd))
            self._cmd = np.array(cmd, dtype=float)
        self.sensors.rng.bit_generator.state = noise_state  # the run's noise sequence as without a warm start
        return {"iterations": it, "last_change": change}

    def _measure(
        self, t: float, q: np.ndarray, v: np.ndarray, frc: _Forces, wrist_true: dict[int, np.ndarray]
    ) -> Measurement:
        arms = self.plant.arms
        if not self._noisy:
            qc, vc = q.copy(), v.copy()
            return Measurement(
                t=t,
                q=[qc[a.iq : a.iq + a.nq] for a in arms],
                v=[vc[a.iv : a.iv + a.nv] for a in arms],
                object_pose=frc.oMo,
                object_twist=frc.twist.copy(),
                wrist_wrenches=[wrist_true[i].copy() for i in range(len(arms))],
            )
        qs, vs = [], []
        for a in arms:
            qm, vm = self.sensors.joints(q[a.iq : a.iq + a.nq], v[a.iv : a.iv + a.nv])
            qs.append(qm)
            vs.append(vm)
        pose, twist = self.sensors.object(frc.oMo, frc.twist, self.plant.planar)
        wr = [self.sensors.wrench(wrist_true[i]) for i in range(len(arms))]
        return Measurement(t=t, q=qs, v=vs, object_pose=pose, object_twist=twist, wrist_wrenches=wr)

    def _command(self, out: ControlOutput, t: float) -> np.ndarray:
        try:
            cmd = np.concatenate(out.tau).astype(float, copy=False) if len(out.tau) else np.zeros(0)
        except (AttributeError, TypeError, ValueError):
            cmd = None
        if cmd is None or cmd.shape != (self._n_tau,) or len(out.tau) != len(self._nv_arms):
            self._check_command(out)
        assert cmd is not None
        if not math.isfinite(float(cmd.sum())):  # NaN or inf anywhere makes the sum non-finite
            raise DivergenceError(f"the controller returned non-finite torques {cmd}", time=t)
        return cmd

    def _check_command(self, out: ControlOutput) -> None:
        if not isinstance(out, ControlOutput):
            raise InvalidInputError(
                f"controller.compute must return a ControlOutput, got {type(out).__name__}",
                name="controller",
                value=out,
            )
        if len(out.tau) != self.scene.n_arms:
            raise ShapeError("ControlOutput.tau (arms)", (self.scene.n_arms,), (len(out.tau),))
        for i, (tau, nv) in enumerate(zip(out.tau, self._nv_arms)):
            arr = np.asarray(tau, dtype=float).reshape(-1)
            if arr.shape != (nv,):
                raise ShapeError(f"ControlOutput.tau[{i}]", (nv,), arr.shape)
        raise ShapeError("ControlOutput.tau", (self._n_tau,), (-1,))  # pragma: no cover - caught above

    def _metadata(self, controller: Controller, duration: float) -> dict[str, Any]:
        return {
            "scene": self.scene.describe(),
            "simulation": {
                "dt": self.dt,
                "control_period": self.control_period,
                "substeps": self.substeps,
                "integrator": self.integrator,
                "baumgarte_omega": self.baumgarte,
                "baumgarte_kp": self.baumgarte**2,
                "baumgarte_kd": 2 * self.baumgarte,
                "constraint_tolerance": self.constraint_tolerance,
                "max_speed": self.max_speed,
                "proximal": self._prox_params,
                "noise": self.noise.as_dict(),
                "duration": duration,
            },
            "initial_state": self._make_state(self._q, self._v, self._t).as_dict(),
            "controller": type(controller).__name__,
            "versions": library_versions(),
            "wrench_convention": "wrench (f, n) the EE applies on the object, world-aligned at the EE origin",
        }


_EMPTY_POINTS = np.zeros((0, 3))
_ZERO6 = np.zeros(6)


def _quaternions(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w) with w >= 0 of rotation matrices (n, 3, 3) (Shepperd's method, vectorised)."""
    n = R.shape[0]
    out = np.zeros((n, 4))
    tr = np.trace(R, axis1=1, axis2=2)
    diag = np.stack([R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]], axis=1)
    case = np.where(tr >= diag.max(axis=1), 3, diag.argmax(axis=1)) if n else np.zeros(0, dtype=int)
    for c in range(4):
        m = case == c
        if not m.any():
            continue
        Rm = R[m]
        if c == 3:
            s = 2.0 * np.sqrt(1.0 + tr[m])
            out[m] = np.stack(
                [
                    (Rm[:, 2, 1] - Rm[:, 1, 2]) / s,
                    (Rm[:, 0, 2] - Rm[:, 2, 0]) / s,
                    (Rm[:, 1, 0] - Rm[:, 0, 1]) / s,
                    0.25 * s,
                ],
                axis=1,
            )
        else:
            i, j, k = c, (c + 1) % 3, (c + 2) % 3
            s = 2.0 * np.sqrt(1.0 + Rm[:, i, i] - Rm[:, j, j] - Rm[:, k, k])
            qv = np.zeros((Rm.shape[0], 4))
            qv[:, i] = 0.25 * s
            qv[:, j] = (Rm[:, j, i] + Rm[:, i, j]) / s
            qv[:, k] = (Rm[:, k, i] + Rm[:, i, k]) / s
            qv[:, 3] = (Rm[:, k, j] - Rm[:, j, k]) / s
            out[m] = qv
    out[out[:, 3] < 0] *= -1.0
    return out


class _Recorder:
    """Preallocated per-tick storage (stacked over the arms; split into per-arm series at the end)."""

    def __init__(self, n: int, sim: Simulator) -> None:
        self.n = n
        self.arms = sim.plant.arms
        nq, nv, na = sim.model.nq, sim.model.nv, len(sim.plant.arms)
        self.ntau = sim._n_tau
        self.t = np.zeros(n)
        self.q = np.zeros((n, nq))
        self.v = np.zeros((n, nv))
        self.cmd = np.zeros((n, self.ntau))
        self.tau = np.zeros((n, self.ntau))
        self.wrist = np.zeros((n, na, 6))
        self.wrist_true = np.zeros((n, na, 6))
        self.pos = np.zeros((n, 3))
        self.rot = np.zeros((n, 9))  # row-major
        self.twist = np.zeros((n, 6))
        self.contact = np.zeros((n, 6))
        self.n_points = int(sim._cp.shape[0])
        self.points = np.zeros((n, self.n_points, 3))
        self.energy = np.zeros(n)
        self.residual = np.zeros(n)
        self.record_energy = sim.record_energy
        self.ctrl: dict[str, np.ndarray] = {}

    def record(
        self,
        k: int,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        cmd: np.ndarray,
        applied: np.ndarray,
        frc: _Forces,
        wrist_true: dict[int, np.ndarray],
        wrist_meas: list[np.ndarray],
        out: ControlOutput,
        energy: float,
        residual: float,
    ) -> None:
        self.t[k] = t
        self.q[k] = q
        self.v[k] = v
        self.cmd[k] = cmd
        self.tau[k] = applied
        for i, w in wrist_true.items():
            self.wrist_true[k, i] = w
            self.wrist[k, i] = wrist_meas[i]
        self.pos[k] = frc.p
        self.rot[k] = frc.R
        self.twist[k] = frc.twist
        if frc.points.shape[0]:
            self.contact[k] = frc.contact
            self.points[k] = frc.points
        self.energy[k] = energy
        self.residual[k] = residual
        for name, val in out.diagnostics.items():
            arr = np.asarray(val, dtype=float)
            buf = self.ctrl.get(name)
            if buf is None:
                buf = self.ctrl[name] = np.full((self.n, *arr.shape), np.nan)
            if buf.shape[1:] != arr.shape:
                raise ShapeError(f"diagnostics[{name!r}]", tuple(buf.shape[1:]), tuple(arr.shape))
            buf[k] = arr

    def series(self, n: int) -> dict[str, np.ndarray]:
        """The first ``n`` ticks of every series (copies), named as in docs/ARCHITECTURE.md."""
        out: dict[str, np.ndarray] = {"t": self.t[:n].copy()}
        j = 0
        for i, a in enumerate(self.arms):
            out[f"q{i}"] = self.q[:n, a.iq : a.iq + a.nq].copy()
            out[f"v{i}"] = self.v[:n, a.iv : a.iv + a.nv].copy()
            out[f"tau_cmd{i}"] = self.cmd[:n, j : j + a.nv].copy()
            out[f"tau{i}"] = self.tau[:n, j : j + a.nv].copy()
            out[f"wrist_wrench{i}"] = self.wrist[:n, i].copy()
            out[f"wrist_wrench_true{i}"] = self.wrist_true[:n, i].copy()
            j += a.nv
        out["object_position"] = self.pos[:n].copy()
        out["object_quaternion"] = _quaternions(self.rot[:n].reshape(-1, 3, 3))
        out["object_twist"] = self.twist[:n].copy()
        out["contact_force"] = self.contact[:n].copy()
        for p in range(self.n_points):
            out[f"contact_force_point{p}"] = self.points[:n, p].copy()
        if self.record_energy:
            out["energy"] = self.energy[:n].copy()
        out["constraint_residual"] = self.residual[:n].copy()
        for name, buf in self.ctrl.items():
            out[f"ctrl/{name}"] = buf[:n].copy()
        return out
