r"""Interaction forces on the plant: compliant-grasp springs and wall penalty contacts, as generalised forces.

:class:`InteractionModel` gives, at a state (q, v) of the combined model, ``τ_ext = Σ Jᵀ W`` of every
compliant grasp and every wall contact: :meth:`InteractionModel.generalized_force` alone (the hot path of every
dynamics evaluation) or :meth:`InteractionModel.evaluate`, an :class:`Interaction` with the wrenches, the object
pose and twist that produced it (at the control ticks).

Compliant grasp (RCC) model, grasp frame g on the object (R_g, p_g), EE frame e (R_e, p_e), object CoM twist
(v_G, ω):

.. math::
    s = R_g^T (p_e - p_g) - l_{free}, \qquad \dot s = R_g^T (v_e - v_G - \omega \times (p_e - p_G)), \qquad
    f = R_g (K s + D \dot s)

f acts on the object at the EE origin p_e and −f on the EE (the conservative, momentum-consistent choice:
the spring energy ½ sᵀ K s is conserved by the undamped system). A rotational part n = R_g (K_r log3(R_gᵀ R_e) +
D_r R_gᵀ(ω_e − ω)) acts on the object and −n on the EE when K_r or D_r is non-zero.

Wall contacts: the penalty law of :class:`mic_pin.sim.Wall` at every contact point behind a wall.

The object-side arithmetic (pose, twist, isotropic springs, wall contacts, the object joint's share) runs in one
compiled kernel, :func:`mic_pin.sim.kernels.object_forces`, operation for operation the Python reference of this
module (``InteractionModel(..., compiled=False)``, also the path of anisotropic and rotational springs); the
products with Pinocchio's Jacobians stay in numpy. The reference is on Python floats (3-vectors, a handful of
points): the object pose and twist come from q and v directly (no kinematics pass unless a compliant grasp needs
the EE); a wall is looked at only when a contact point can reach it. The wrenches are summed at the CoM by hand,
in the order of operations the recorded series depend on: :func:`mic_pin.core.wrenches.wrench_sum_at` computes
the same sum in another order (its results differ in the last bits, which the closed loop carries into every
recorded series) and with numpy calls that cost more than the sum on this path.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from mic_pin.core.grasp import Grasp
from mic_pin.exceptions import InvalidInputError
from mic_pin.sim.kernels import (
    ACTS,
    CONTACT,
    OUT_CONTACT,
    OUT_POSE,
    OUT_SPRINGS,
    OUT_TWIST,
    checked_call,
    entry_point,
    object_forces_one,
    object_forces_packed,
    pack_force_settings,
)
from mic_pin.sim.limits import JointTorques
from mic_pin.sim.model import PlantModel
from mic_pin.sim.rotations import Rot9, Vec3
from mic_pin.sim.scene import Scene, Wall, points_in_world

__all__ = ["Interaction", "InteractionModel", "Spring"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
# hot-path Pinocchio functions (module-level names: one lookup less per call)
_computeJointJacobians = pin.computeJointJacobians
_updateFramePlacement = pin.updateFramePlacement
_getFrameJacobian = pin.getFrameJacobian
_object_forces_packed = checked_call(object_forces_packed)  # (ahead of time where the types allow)

_EMPTY_POINTS = np.zeros((0, 3))
_ZERO6 = np.zeros(6)
Wrench6 = tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class Spring:
    """A compliant grasp, precomputed for the force loop.

    Attributes:
        arm: The arm index.
        fid: Its EE frame in the combined model.
        t: Grasp origin in the object frame [m].
        tf: The same as floats.
        R: Grasp orientation in the object frame.
        K: Translational stiffness (grasp frame) [N/m].
        D: Translational damping [N s/m].
        l0: Free length [m].
        Kr: Rotational stiffness [N m/rad].
        Dr: Rotational damping [N m s/rad].
        iso: K = k I, D = d I, l0 = 0: the force needs no grasp-frame rotation.
        k: K[0] (with ``iso``).
        d: D[0] (with ``iso``).
        rot: A rotational part (K_r or D_r non-zero).
    """

    arm: int
    fid: int
    t: np.ndarray
    tf: tuple[float, float, float]
    R: np.ndarray
    K: np.ndarray
    D: np.ndarray
    l0: np.ndarray
    Kr: np.ndarray
    Dr: np.ndarray
    iso: bool
    k: float
    d: float
    rot: bool

    @classmethod
    def of(cls, g: Grasp, fid: int) -> Spring:
        """The spring of compliant grasp ``g`` whose EE is frame ``fid`` of the combined model."""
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

    def grasp_rotation(self, R: Rot9) -> np.ndarray:
        """R_g = R_o R_grasp: the grasp frame's orientation in the world for the object rotation ``R`` (row-major)."""
        return np.array(R).reshape(3, 3) @ self.R

    def anisotropic_wrench(self, R: Rot9, d: Vec3, u: Vec3) -> np.ndarray:
        """The linear part (f, 0) of the wrench on the object, for a spring that is not isotropic [N].

        f = R_g (K (R_gᵀ d - l_free) + D R_gᵀ u), with d the EE origin from the grasp origin [m] and u the EE
        origin's velocity relative to the object's material point there [m/s], both world frame. (The isotropic
        spring, f = k d + b u, is written in :class:`InteractionModel`'s force loop.)
        """
        R_g = self.grasp_rotation(R)
        f = R_g @ (self.K * (R_g.T @ np.array(d) - self.l0) + self.D * (R_g.T @ np.array(u)))
        W = np.zeros(6)
        W[:3] = f
        return W

    def add_moment(self, W: np.ndarray, R: Rot9, oMe: pin.SE3, ve: list[float], tw: tuple[float, ...]) -> None:
        """Set the rotational part n = R_g (K_r log3(R_gᵀ R_e) + D_r R_gᵀ (ω_e − ω)) of the wrench ``W`` [N m].

        Args:
            W: The wrench (f, n) on the object, world-aligned; its n is written.
            R: The object rotation, row-major.
            oMe: The EE pose.
            ve: The EE twist (v_e, ω_e), world-aligned [m/s, rad/s].
            tw: The object twist (v_G, ω) [m/s, rad/s].
        """
        R_g = self.grasp_rotation(R)
        e = pin.log3(R_g.T @ oMe.rotation)
        W[3:] = R_g @ (self.Kr * e + self.Dr * (R_g.T @ (np.array(ve[3:]) - np.array(tw[3:]))))


@dataclass
class Interaction:
    """External generalised forces at one state and what produced them.

    Attributes:
        tau: The generalised force Σ Jᵀ W of springs and contacts, plus the joint-limit and friction torques
            (:mod:`mic_pin.sim.limits`) (combined model's nv).
        compliant: Per compliant arm, the spring's wrench on the object at the EE origin, world-aligned (6,).
        points: (K, 3) contact forces on the object [N] ((0, 3) when no wall acts).
        contact: (6,) total contact wrench on the object at the CoM, world-aligned.
        oMo: The object pose (a fresh one, not Pinocchio's data).
        R: Its rotation, row-major.
        p: Its CoM position [m].
        twist: The object (v_G, ω), world-aligned at the CoM [m/s, rad/s].
    """

    tau: np.ndarray
    compliant: dict[int, np.ndarray]
    points: np.ndarray
    contact: np.ndarray
    oMo: pin.SE3
    R: Rot9
    p: Vec3
    twist: np.ndarray


class _Collected:
    """What :meth:`InteractionModel.evaluate` keeps of one force evaluation besides the generalised force."""

    __slots__ = ("R", "compliant", "contact", "p", "points", "twist")

    def __init__(self) -> None:
        self.compliant: dict[int, np.ndarray] = {}
        self.points = _EMPTY_POINTS  # shared, never written: (0, 3) when no wall acts
        self.contact = _ZERO6
        self.R: Rot9 = ()
        self.p: Vec3 = (0.0, 0.0, 0.0)
        self.twist: tuple[float, ...] | None = None


class InteractionModel:
    """The compliant grasps and wall contacts of a scene on its combined model.

    Args:
        plant: The combined model (its ``data`` is used for the EE kinematics of compliant grasps).
        scene: The scene (grasps, walls, contact points, plane height).
        joints: The arms' joint-limit and friction torques (:mod:`mic_pin.sim.limits`), added to every
            generalised force; None: none.
        compiled: Use the compiled kernel where it applies (every scene whose springs are isotropic without a
            rotational part); False: the Python reference everywhere (the same numbers, slower).
        walls: Apply the scene's walls' penalty law; False: leave the walls out (a plant that models them itself,
            e.g. :class:`mic_pin.mujoco.MujocoSimulator` with ``walls="contact"``).

    Attributes:
        springs: The compliant grasps.
        walls: The walls.
        contact_points: (K, 3) object-frame contact points [m].
        has_contacts: Walls and contact points are both present.
        compiled: Whether the compiled kernel is in use.
    """

    def __init__(
        self,
        plant: PlantModel,
        scene: Scene,
        joints: JointTorques | None = None,
        compiled: bool = True,
        *,
        walls: bool = True,
    ) -> None:
        self.plant = plant
        self._joints = joints if joints is not None and joints.active else None
        self.springs = [Spring.of(g, plant.arms[g.arm].ee_frame_id) for g in scene.grasps if g.kind == "compliant"]
        self.contact_points = np.asarray(scene.contact_points, dtype=float).reshape(-1, 3)
        self.walls: list[Wall] = list(scene.walls) if walls else []
        cp = self.contact_points
        self.has_contacts = len(self.walls) > 0 and cp.shape[0] > 0
        reach = float(np.sqrt((cp**2).sum(axis=1)).max()) * (1 + 1e-9) if cp.shape[0] else 0.0
        # per wall: point, normal, reach of the contact points from the CoM, k_w, b_w, μ, ε²
        self._wallf: list[tuple[float, ...]] = [
            (
                *(float(x) for x in (*w.point, *w.normal)),
                reach,
                float(w.stiffness),
                float(w.damping),
                float(w.friction),
                float(w.friction_velocity) ** 2,
            )
            for w in self.walls
        ]
        self._cpf: list[Vec3] = [(float(a), float(b), float(c)) for a, b, c in cp]
        self._planar = bool(plant.planar)
        self._h = float(scene.plane_height) if self._planar else 0.0
        self._oiq, self._oiv = int(plant.object_iq), int(plant.object_iv)
        self._zero = np.zeros(plant.model.nv)
        self.compiled = bool(compiled) and all(c.iso and not c.rot for c in self.springs)
        # the kernel's inputs (see mic_pin.sim.kernels.object_forces) and its output buffer
        self._k_springs = np.array([(c.k, c.d, *c.tf) for c in self.springs], dtype=float).reshape(-1, 5)
        self._k_ee = np.zeros((len(self.springs), 3))
        self._k_jacs = np.zeros((len(self.springs), 6, plant.model.nv))
        self._k_walls = np.array(self._wallf, dtype=float).reshape(-1, 11)
        self._k_points = np.ascontiguousarray(cp)
        self._k_out = np.zeros(OUT_SPRINGS + 6 * len(self.springs) + 3 * cp.shape[0])
        self._k_fids = [c.fid for c in self.springs]
        # per spring: a persistent view of data.oMf[fid].translation
        self._k_ee_views = [plant.data.oMf[fid].translation for fid in self._k_fids]
        # a persistent reference to data.oMi of the object joint (None if Pinocchio returns a copy)
        oMo = plant.data.oMi[plant.object_joint_id]
        live = np.shares_memory(oMo.translation, plant.data.oMi[plant.object_joint_id].translation)
        self._k_oMo: pin.SE3 | None = oMo if live else None
        self._k_n_obj = 3 if self._planar else 6
        # the joints' limit and friction torques, added by the kernel (JointTorques.add's arithmetic)
        jt = self._joints
        self._k_jl = jt.kernel_limits if jt is not None else np.zeros((0, 6))
        self._k_jd = jt.kernel_damping if jt is not None else np.zeros(plant.model.nv)
        self._k_jc = jt.kernel_coulomb if jt is not None else np.zeros((0, 3))
        self._k_jflags = jt.kernel_flags if jt is not None else 0
        self._k_cfg = pack_force_settings(
            self._oiq, self._oiv, self._planar, self._h, self._k_springs, self._k_walls, self._k_points, self._k_jl,
            self._k_jd, self._k_jc, self._k_jflags,
        )  # fmt: skip
        #: (q, v, base) -> base + the joints', springs' and contacts' generalised force: the dynamics' hot path
        #: (:meth:`generalized_force`'s value, with one call less on the compiled path)
        self.stage_force = self._compiled_stage if self.compiled else self.generalized_force

    # ------------------------------------------------------------------ object state
    def _pose3(self, q: np.ndarray) -> tuple[Rot9, Vec3]:
        """Free-flyer: the object rotation (row-major) and CoM position [m] read off q = (p, x, y, z, w).

        Eigen's quaternion-to-matrix formula, as Pinocchio's joint ``calc`` (no normalisation either).
        """
        i = self._oiq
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

    def _twist3(self, R: Rot9, v: np.ndarray) -> tuple[float, ...]:
        """Free-flyer: the object (v_G, ω) world-aligned at the CoM, R times the body velocity (LWA Jacobian)."""
        i = self._oiv
        ux, uy, uz, wx, wy, wz = v[i : i + 6].tolist()
        R00, R01, R02, R10, R11, R12, R20, R21, R22 = R
        return (
            R00 * ux + R01 * uy + R02 * uz,
            R10 * ux + R11 * uy + R12 * uz,
            R20 * ux + R21 * uy + R22 * uz,
            R00 * wx + R01 * wy + R02 * wz,
            R10 * wx + R11 * wy + R12 * wz,
            R20 * wx + R21 * wy + R22 * wz,
        )

    def stored_energy(self, e0: float = 0.0) -> float:
        """``e0`` + the energy [J] stored in the compliant grasps' springs and the wall penalties.

        Reads the object and EE placements of the plant's data: call after a kinematics pass with frames
        (``pinocchio.framesForwardKinematics``) at the state of interest.
        """
        data = self.plant.data
        e = e0
        oMo = data.oMi[self.plant.object_joint_id]
        for c in self.springs:
            oMg = oMo * pin.SE3(c.R, c.t)
            oMe = data.oMf[c.fid]
            s = oMg.rotation.T @ (oMe.translation - oMg.translation) - c.l0
            e += 0.5 * float(s @ (c.K * s))
            if c.rot:
                th = pin.log3(oMg.rotation.T @ oMe.rotation)
                e += 0.5 * float(th @ (c.Kr * th))
        if self.has_contacts:
            P = points_in_world(oMo, self.contact_points)
            for wall in self.walls:
                depth = np.maximum(wall.penetration(P), 0.0)
                e += 0.5 * wall.stiffness * float(depth @ depth)
        return e

    # ------------------------------------------------------------------ forces
    def generalized_force(self, q: np.ndarray, v: np.ndarray, base: np.ndarray) -> np.ndarray:
        """``base`` + the springs' and contacts' generalised force at (q, v) (``base`` itself when there is none).

        The hot path of every dynamics evaluation; ``base`` is not modified.
        """
        if self.compiled:
            return self._compiled_stage(q, v, base)
        j = self._joints
        return self._interaction(q, v, base if j is None else j.add(q, v, base), None)

    def evaluate(self, q: np.ndarray, v: np.ndarray) -> Interaction:
        """The generalised force at (q, v) and what produced it (wrenches, object pose and twist)."""
        if self.compiled:
            return self._compiled_evaluate(q, v)
        keep = _Collected()
        base = self._zero if self._joints is None else self._joints.add(q, v, self._zero)
        tau = self._interaction(q, v, base, keep)
        R, p = keep.R, keep.p
        if self.springs:  # the kinematics pass of the springs is at this q: Pinocchio's own pose (the same numbers)
            oMo = self.plant.data.oMi[self.plant.object_joint_id].copy()
        elif self._planar:
            oMo = pin.SE3(np.array(R).reshape(3, 3), np.array(p))
        else:  # the same conversion as the free-flyer's
            oMo = pin.XYZQUATToSE3(q[self._oiq : self._oiq + 7])
        return Interaction(
            tau=tau.copy() if tau is base else tau,
            compliant=keep.compliant,
            points=keep.points,
            contact=keep.contact,
            oMo=oMo,
            R=R,
            p=p,
            twist=np.array(keep.twist),
        )

    def owned_evaluate(self) -> Callable[[np.ndarray, np.ndarray], Interaction]:
        """:meth:`evaluate` for the simulator's own state vectors: the compiled kernel at its entry point.

        The same calls and numbers as :meth:`evaluate`, without the type check of every kernel call
        (:func:`mic_pin.sim.kernels.entry_point`): q and v must be C-contiguous float64 vectors of the model's sizes
        (the simulator's state is), which the closure does not check. :meth:`evaluate` itself when not compiled.
        """
        if not self.compiled:
            return self.evaluate
        nv = self.plant.model.nv
        vz = np.zeros(nv)
        kernel = entry_point(
            object_forces_packed, np.zeros(self.plant.model.nq), vz, self._k_cfg, self._k_ee, self._k_jacs,
            self._k_out, vz, vz,
        )  # fmt: skip
        compiled = self._compiled_evaluate

        def evaluate(q: np.ndarray, v: np.ndarray) -> Interaction:
            return compiled(q, v, kernel)

        return evaluate

    def _compiled_evaluate(
        self, q: np.ndarray, v: np.ndarray, kernel: Callable[..., int] = _object_forces_packed
    ) -> Interaction:
        """:meth:`evaluate` through the compiled kernel (which adds the joints' torques), read off its output.

        ``kernel``: :func:`mic_pin.sim.kernels.object_forces_packed` behind a type check (default) or at its entry
        point (:meth:`owned_evaluate`).
        """
        out, base = self._k_out, self._zero
        if self._k_fids:
            self._kernel_frames(q)
        tau = np.empty(base.shape[0])
        flags = kernel(q, v, self._k_cfg, self._k_ee, self._k_jacs, out, base, tau)
        if not (flags & ACTS or self._k_jflags):  # nothing acts: Jᵀ 0 adds exact zeros
            tau = base.copy()
        pose = out[OUT_POSE:OUT_TWIST].tolist()  # R (row-major), then p
        R: Rot9 = tuple(pose[:9])
        p: Vec3 = tuple(pose[9:])
        n_s = len(self._k_fids)
        points, contact = _EMPTY_POINTS, _ZERO6
        if flags & CONTACT:
            points = out[OUT_SPRINGS + 6 * n_s :].reshape(-1, 3).copy()
            contact = out[OUT_CONTACT:OUT_SPRINGS].copy()
        compliant: dict[int, np.ndarray] = {}
        if n_s:
            wrenches = out[OUT_SPRINGS : OUT_SPRINGS + 6 * n_s].reshape(n_s, 6).copy()  # one copy, a row per spring
            for s, c in enumerate(self.springs):
                compliant[c.arm] = wrenches[s]
            # the kinematics pass of the springs is at this q: Pinocchio's own pose (the same numbers)
            live = self._k_oMo
            oMo = (self.plant.data.oMi[self.plant.object_joint_id] if live is None else live).copy()
        elif self._planar:
            oMo = pin.SE3(np.array(R).reshape(3, 3), np.array(p))
        else:  # the same conversion as the free-flyer's
            oMo = pin.XYZQUATToSE3(q[self._oiq : self._oiq + 7])
        # (tau, compliant, points, contact, oMo, R, p, twist): positional, one tick's hot path
        return Interaction(tau, compliant, points, contact, oMo, R, p, out[OUT_TWIST : OUT_TWIST + 6].copy())

    def fused_dynamics(self, prox: pin.ProximalSettings) -> Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
        """(q, v, τ_held) -> dv/dt under τ_held + :attr:`stage_force`, in one Python call (compiled kernel only).

        The same calls as ``plant_dynamics(plant, stage_force, prox)`` of :mod:`mic_pin.sim.integrators` (the same
        doubles), with the force kernel's path written into the closure: one call level less per stage. The force
        kernel is called at its compiled entry point (:func:`mic_pin.sim.kernels.entry_point`, no type dispatch): q, v
        and τ_held must be C-contiguous float64 vectors (the simulator's state, Pinocchio's outputs and its buffers
        are), which the closure does not check.

        Raises:
            InvalidInputError: the model is not compiled (``compiled`` False).
        """
        if not self.compiled:
            raise InvalidInputError("fused_dynamics needs the compiled force kernel", name="compiled", value=False)
        plant = self.plant
        model, data, cm, cd = plant.model, plant.data, plant.constraint_models, plant.constraint_datas
        fids, views, ee, jacs = list(enumerate(self._k_fids)), self._k_ee_views, self._k_ee, self._k_jacs
        cfg, out, jflags, nv = self._k_cfg, self._k_out, self._k_jflags, model.nv
        cdyn, aba = pin.constraintDynamics, pin.aba
        jj, ufp, gfj = _computeJointJacobians, _updateFramePlacement, _getFrameJacobian
        buf = np.empty(nv)  # the generalised force of a stage: read by the dynamics call only, never kept
        # one spring: the kernel reads its EE origin straight from Pinocchio's data (a persistent (1, 3) view)
        ee1 = views[0].reshape(1, 3) if len(fids) == 1 else None
        if ee1 is not None and not np.shares_memory(ee1, views[0]):  # pragma: no cover - a contiguous 3-vector
            ee1 = None
        # the force kernel at its entry point for these buffers and C-contiguous float64 (q, v, τ_held): the closures
        # are the simulator's, which passes only such vectors (its state, Pinocchio's outputs, its own buffers)
        qz, vz = np.zeros(model.nq), np.zeros(nv)
        kernel = entry_point(object_forces_packed, qz, vz, cfg, ee, jacs, out, vz, buf)
        kernel1 = None
        if ee1 is not None:  # one spring: its Jacobian straight from getFrameJacobian when that is a C (6, nv) array
            jac0 = gfj(model, data, fids[0][1], _LWA)
            if jac0.dtype == np.float64 and jac0.shape == (6, nv) and jac0.flags.c_contiguous:
                kernel1 = entry_point(object_forces_one, qz, vz, cfg, ee1, jac0, out, vz, buf)

        def force(q: np.ndarray, v: np.ndarray, held: np.ndarray) -> np.ndarray:
            if fids:
                jj(model, data, q)
                for s, fid in fids:
                    ufp(model, data, fid)
                    ee[s] = views[s]
                    jacs[s] = gfj(model, data, fid, _LWA)
            return buf if (kernel(q, v, cfg, ee, jacs, out, held, buf) & ACTS or jflags) else held

        if not len(cm):

            def free(q: np.ndarray, v: np.ndarray, held: np.ndarray) -> np.ndarray:
                return aba(model, data, q, v, force(q, v, held))

            return free
        if not fids:

            def rigid(q: np.ndarray, v: np.ndarray, held: np.ndarray) -> np.ndarray:
                tau = buf if (kernel(q, v, cfg, ee, jacs, out, held, buf) & ACTS or jflags) else held
                return cdyn(model, data, q, v, tau, cm, cd, prox)

            return rigid
        if ee1 is not None and kernel1 is not None:
            fid0, one = fids[0][1], kernel1

            def one_spring(q: np.ndarray, v: np.ndarray, held: np.ndarray) -> np.ndarray:
                jj(model, data, q)
                ufp(model, data, fid0)
                tau = (
                    buf
                    if (one(q, v, cfg, ee1, gfj(model, data, fid0, _LWA), out, held, buf) & ACTS or jflags)
                    else held
                )
                return cdyn(model, data, q, v, tau, cm, cd, prox)

            return one_spring

        def constrained(q: np.ndarray, v: np.ndarray, held: np.ndarray) -> np.ndarray:
            return cdyn(model, data, q, v, force(q, v, held), cm, cd, prox)

        return constrained

    def interaction(
        self,
        q: np.ndarray,
        tau: np.ndarray,
        R: Rot9,
        p: Vec3,
        twist: np.ndarray,
        contact: np.ndarray | None,
        points: np.ndarray | None,
    ) -> Interaction:
        """The :class:`Interaction` at configuration ``q`` from the force kernel's parts (no springs).

        What :meth:`evaluate` reports, from the parts the native plant step's tick computes (``contact`` and
        ``points`` None when no wall could act; then the shared empty ones).
        """
        if contact is None or points is None:
            points, contact = _EMPTY_POINTS, _ZERO6
        if self._planar:
            oMo = pin.SE3(np.array(R).reshape(3, 3), np.array(p))
        else:  # the same conversion as the free-flyer's
            oMo = pin.XYZQUATToSE3(q[self._oiq : self._oiq + 7])
        return Interaction(tau, {}, points, contact, oMo, R, p, twist)

    @property
    def force_settings(self) -> np.ndarray:
        """The compiled force kernel's constant inputs packed in one array (a copy).

        Header and layout: :func:`mic_pin.sim.kernels.pack_force_settings`; what the native plant step's port of the
        kernel reads (:mod:`mic_pin.sim.native`).
        """
        return np.array(self._k_cfg)

    def _kernel_frames(self, q: np.ndarray) -> None:
        """The compiled kernel's EE positions and Jacobians (LOCAL_WORLD_ALIGNED) at ``q``, into its buffers."""
        fids = self._k_fids
        if fids:
            model, data, ee, jacs = self.plant.model, self.plant.data, self._k_ee, self._k_jacs
            _computeJointJacobians(model, data, q)
            for s, fid in enumerate(fids):
                _updateFramePlacement(model, data, fid)
                ee[s] = self._k_ee_views[s]  # a view of data.oMf[fid].translation
                jacs[s] = _getFrameJacobian(model, data, fid, _LWA)

    def _compiled_stage(self, q: np.ndarray, v: np.ndarray, base: np.ndarray) -> np.ndarray:
        """:meth:`_interaction` through the compiled kernel (isotropic springs without a rotational part).

        ``base`` + the joints' torques (:mod:`mic_pin.sim.limits`, added by the kernel) + Σ Jᵀ W; ``base`` itself when
        nothing acts (:attr:`stage_force`); ``base`` is not modified.
        """
        self._kernel_frames(q)
        tau = np.empty(base.shape[0])
        flags = _object_forces_packed(q, v, self._k_cfg, self._k_ee, self._k_jacs, self._k_out, base, tau)
        return tau if (flags & ACTS or self._k_jflags) else base

    def _interaction(self, q: np.ndarray, v: np.ndarray, base: np.ndarray, keep: _Collected | None) -> np.ndarray:
        """``base`` + Σ Jᵀ W of the springs and contacts at (q, v); their wrenches, the pose and twist into ``keep``.

        Each spring adds -J_eᵀ W on its arm; the object joint's share is Jᵀ (f, n) of the total wrench at the CoM,
        J = its LWA Jacobian there. (One function: it runs at every dynamics evaluation, where each Python call
        counts.)
        """
        if self._planar:  # q = (x, y, cos θ, sin θ) on the plane z = h (exact), v = (v_x, v_y, ω_z) body frame
            i, j = self._oiq, self._oiv
            x, y, cth, sth = q[i : i + 4].tolist()
            R: Rot9 = (cth, -sth, 0.0, sth, cth, 0.0, 0.0, 0.0, 1.0)
            p: Vec3 = (x, y, self._h)
            ux, uy, w = v[j : j + 3].tolist()
            tw: tuple[float, ...] | None = (cth * ux + -sth * uy, sth * ux + cth * uy, 0.0, 0.0, 0.0, w)
        else:
            R, p = self._pose3(q)
            tw = self._twist3(R, v) if (keep is not None or self.springs) else None
        R00, R01, R02, R10, R11, R12, R20, R21, R22 = R
        fx = fy = fz = nx = ny = nz = 0.0  # the wrench on the object at the CoM, world-aligned
        tau: np.ndarray | None = None
        if self.springs:  # base - Σ J_eᵀ W, and Σ W moved to the CoM
            model, data = self.plant.model, self.plant.data
            _computeJointJacobians(model, data, q)
            assert tw is not None
            ox, oy, oz = p
            vx, vy, vz, wx, wy, wz = tw
            tau = base
            for c in self.springs:
                fid = c.fid
                oMe = _updateFramePlacement(model, data, fid)
                J_e = _getFrameJacobian(model, data, fid, _LWA)
                ve = J_e.dot(v).tolist()
                ex, ey, ez = oMe.translation.tolist()
                rx, ry, rz = ex - ox, ey - oy, ez - oz  # EE origin from the CoM
                # velocity of the EE origin relative to the object's material point there (ω × r and R t inline:
                # this loop runs at every dynamics evaluation)
                ux, uy, uz = (
                    ve[0] - vx - (wy * rz - wz * ry),
                    ve[1] - vy - (wz * rx - wx * rz),
                    ve[2] - vz - (wx * ry - wy * rx),
                )
                t0, t1, t2 = c.tf
                dx, dy, dz = (
                    rx - (R00 * t0 + R01 * t1 + R02 * t2),
                    ry - (R10 * t0 + R11 * t1 + R12 * t2),
                    rz - (R20 * t0 + R21 * t1 + R22 * t2),
                )  # EE origin from the grasp origin
                if c.iso:  # f = k d + b u: no grasp-frame rotation
                    k, b = c.k, c.d
                    W = np.array([k * dx + b * ux, k * dy + b * uy, k * dz + b * uz, 0.0, 0.0, 0.0])
                else:
                    W = c.anisotropic_wrench(R, (dx, dy, dz), (ux, uy, uz))
                if c.rot:
                    c.add_moment(W, R, oMe, ve, tw)
                if keep is not None:
                    keep.compliant[c.arm] = W
                tau = tau - J_e.T.dot(W)
                f0, f1, f2, m0, m1, m2 = W.tolist()
                fx += f0
                fy += f1
                fz += f2
                nx += m0 + ry * f2 - rz * f1
                ny += m1 + rz * f0 - rx * f2
                nz += m2 + rx * f1 - ry * f0
        if self.has_contacts:
            fx, fy, fz, nx, ny, nz = self._add_contacts(v, R, p, tw, (fx, fy, fz, nx, ny, nz), keep)
        if keep is not None:
            keep.R, keep.p, keep.twist = R, p, tw
        if tau is None:
            if fx == 0.0 and fy == 0.0 and fz == 0.0 and nx == 0.0 and ny == 0.0 and nz == 0.0:
                return base  # nothing acts: Jᵀ 0 adds exact zeros
            tau = base.copy()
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
        return tau

    def _add_contacts(
        self,
        v: np.ndarray,
        R: Rot9,
        p: Vec3,
        tw: tuple[float, ...] | None,
        wrench: Wrench6,
        keep: _Collected | None,
    ) -> Wrench6:
        """``wrench`` + the contact wrench at the CoM; the point forces and their total into ``keep`` if any acts."""
        ox, oy, oz = p
        rps: list[Vec3] | None = None
        vps: list[Vec3] | None = None
        Fp: list[list[float]] | None = None
        for wpx, wpy, wpz, wnx, wny, wnz, reach, kw, bw, mu, eps2 in self._wallf:
            if (wpx - ox) * wnx + (wpy - oy) * wny + (wpz - oz) * wnz + reach <= 0.0:
                continue  # no contact point can be behind the wall
            if rps is None:  # lever arms R_o c_i from the CoM, world frame
                R00, R01, R02, R10, R11, R12, R20, R21, R22 = R
                rps = [
                    (R00 * a + R01 * b + R02 * c, R10 * a + R11 * b + R12 * c, R20 * a + R21 * b + R22 * c)
                    for a, b, c in self._cpf
                ]
            depths = [(wpx - (r0 + ox)) * wnx + (wpy - (r1 + oy)) * wny + (wpz - (r2 + oz)) * wnz for r0, r1, r2 in rps]
            if max(depths) <= 0.0:
                continue
            if vps is None:  # point velocities v_G + ω × r_i
                if tw is None:
                    tw = self._twist3(R, v)
                vx, vy, vz, wx, wy, wz = tw
                vps = [
                    (vx + (r1 * -wz + r2 * wy), vy + (r0 * wz + r2 * -wx), vz + (r0 * -wy + r1 * wx))
                    for r0, r1, r2 in rps
                ]
            if Fp is None:
                Fp = [[0.0, 0.0, 0.0] for _ in rps]
            for d, (p0, p1, p2), Fi in zip(depths, vps, Fp):  # the penalty law of Wall on each point behind it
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
        if Fp is None:
            return wrench
        assert rps is not None
        # Σ F_i and Σ r_i × F_i, the latter via the antisymmetric part of Σ r_i F_iᵀ
        s0 = s1 = s2 = m01 = m02 = m10 = m12 = m20 = m21 = 0.0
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
        if keep is not None:
            keep.points, keep.contact = np.array(Fp), np.array([s0, s1, s2, c0, c1, c2])
        fx, fy, fz, nx, ny, nz = wrench
        return (fx + s0, fy + s1, fz + s2, nx + c0, ny + c1, nz + c2)
