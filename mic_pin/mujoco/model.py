r"""A MuJoCo model of a mic-pin :class:`~mic_pin.sim.Scene`, and the conversions between its state and Pinocchio's.

:func:`build_mujoco_model` writes the scene with MuJoCo's spec API (``mujoco.MjSpec``) from the *same* Pinocchio
model the mic-pin plant integrates (:func:`mic_pin.sim.build_plant_model`, itself built from the arms' URDFs at their
bases), so both plants see the same kinematic tree and the same inertias:

- one MuJoCo body per Pinocchio joint of each arm, at that joint's placement in its parent, holding the joint's
  inertia (mass, CoM, the full rotational inertia about the CoM; Pinocchio has already merged the URDF's fixed links
  into their parents) and one hinge or slide joint with Pinocchio's axis and armature (rotor inertia); no joint
  limits, damping or friction in the MJCF (the plant applies mic-pin's own :class:`mic_pin.sim.JointLaw` as a
  generalised force at every stage instead, so both plants share one law), no collision geometry;
- the object as a body on a free joint whose frame is the object's CoM frame (so MuJoCo's free-joint position is
  the CoM), with the :class:`~mic_pin.core.payload.Payload`'s mass and inertia;
- a site per grasp on the object (at ``grasp.placement``) and one per arm at its EE frame (on the body of the EE's
  parent joint, at the frame's placement);
- per rigid grasp a site-to-site **weld** equality constraint (per pivot grasp a site-to-site **connect**); compliant
  grasps are no MuJoCo element: the plant applies mic-pin's own spring law
  (:class:`mic_pin.sim.forces.InteractionModel`) as a generalised force (see :mod:`mic_pin.mujoco.plant`);
- the walls, in one of two ways (``walls=``, :data:`WALL_MODES`): ``"penalty"`` (default) makes them no MuJoCo
  element either (the plant applies mic-pin's penalty law of :class:`mic_pin.sim.Wall` per contact point, as for the
  springs, and MuJoCo's contacts stay disabled); ``"contact"`` makes each wall a **MuJoCo rigid contact**: a plane
  geom in the world body at ``wall.point`` whose +z axis is ``wall.normal`` (MuJoCo's planes are half-spaces, solid
  behind the plane: unilateral like the penalty wall), and the payload's shape as the object's collision geom (a box
  geom of the :class:`~mic_pin.core.payload.Box`'s half sizes, a cylinder geom of the
  :class:`~mic_pin.core.payload.Cylinder`, both centred on the CoM frame and massless: the body keeps the payload's
  explicit inertia). The wall's own ``stiffness``, ``damping`` and ``friction`` are then unused: the contact's
  softness and friction are :class:`ContactSettings` (frictionless, ``condim=1``, by default).

The grasps are MuJoCo's soft constraints made as stiff as MuJoCo allows (:class:`WeldSettings`): impedance
d = 0.9999 (``mjMAXIMP``) over the whole residual range, a critically damped reference with time constant 2 dt (MuJoCo's
safe minimum): the constraint's reference acceleration is a_ref = -b J v - k r with b = 2 / (d_max τ) and
k = d / (d_max² τ²), and the solved constraint acceleration is d a_ref + (1 - d) a_0 (a_0 the unconstrained one).
The rigid-contact walls use the same soft-constraint model with their own :class:`ContactSettings` (the same
defaults: τ = 2 dt, damping ratio 1, d = 0.9999), on the normal rows only (unilateral: the solver's force is
>= 0). At rest the contact force balances whatever pushes the object (the soft constraint only sets how deep it
sinks, r = (1 - d) a_0 / (d k) along the normal, micrometres here), so a static force balance is exact; during
an impact the contact behaves like a critically damped spring-damper of time constant τ in acceleration space,
i.e. a stiffness of about m_eff / τ² (with m_eff the inertia the contact sees: 2.5e5 N/m per kg at dt = 1 ms).

State conventions (the conversions :meth:`MujocoModel.to_mujoco` / :meth:`MujocoModel.from_mujoco`):

.. math::
    q_{mj} = (p_G,\ w, x, y, z), \quad \dot q_{mj} = (\dot p_G \text{ (world)},\ \omega \text{ (object axes)})
    \qquad
    q_{pin} = (p_G,\ x, y, z, w), \quad v_{pin} = (R^T \dot p_G,\ \omega \text{ (object axes)})

and a generalised force on the object joint, (f, n) in object axes for Pinocchio's free-flyer, is (R f, n) for
MuJoCo's free joint (the duals of the two velocity parametrisations). The arms' joints are the same coordinates in
both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin

from mic_pin.core.payload import Box, Cylinder
from mic_pin.exceptions import InvalidInputError
from mic_pin.sim.model import PlantModel, build_plant_model
from mic_pin.sim.scene import Scene
from mic_pin.validation import as_positive

__all__ = [
    "CONDIMS",
    "INTEGRATOR_NAMES",
    "WALL_MODES",
    "ContactSettings",
    "MujocoModel",
    "WeldSettings",
    "build_mujoco_model",
    "rotation_wxyz",
]

#: How the scene's walls enter the MuJoCo model (see the module docstring).
WALL_MODES: tuple[str, ...] = ("penalty", "contact")
#: MuJoCo's contact dimensions: 1 frictionless, 3 sliding friction, 4 and torsional, 6 and rolling.
CONDIMS: tuple[int, ...] = (1, 3, 4, 6)

#: mic-pin integrator names -> MuJoCo's (``"rk2"`` has no MuJoCo counterpart).
INTEGRATOR_NAMES: dict[str, int] = {
    "euler": int(mujoco.mjtIntegrator.mjINT_EULER),
    "rk4": int(mujoco.mjtIntegrator.mjINT_RK4),
    "implicit": int(mujoco.mjtIntegrator.mjINT_IMPLICIT),
    "implicitfast": int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST),
}

_HINGE = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}
_SLIDE = {"JointModelPX": (1.0, 0.0, 0.0), "JointModelPY": (0.0, 1.0, 0.0), "JointModelPZ": (0.0, 0.0, 1.0)}


@dataclass(frozen=True)
class WeldSettings:
    """The MuJoCo solver parameters of the grasp constraints (``solref`` / ``solimp`` of every weld and connect).

    Attributes:
        timeconst: Time constant τ [s] of the constraint's reference dynamics (``solref[0]``); None: 2 dt,
            MuJoCo's smallest safe value at the physics step dt.
        dampratio: Its damping ratio (``solref[1]``); 1 = critically damped.
        impedance: d, the constraint's impedance (``solimp[0]`` = ``solimp[1]``, constant over the residual);
            in (0.0001, 0.9999]: the closer to 1 the harder (0.9999 is MuJoCo's largest).
        width: ``solimp[2]`` [m] (irrelevant with a constant impedance).

    Raises:
        NotPositiveError: a non-positive time constant, damping ratio or width.
        InvalidInputError: an impedance outside MuJoCo's range.
    """

    timeconst: float | None = None
    dampratio: float = 1.0
    impedance: float = 0.9999
    width: float = 0.001

    def __post_init__(self) -> None:
        cls = type(self).__name__  # also ContactSettings'
        if self.timeconst is not None:
            object.__setattr__(self, "timeconst", as_positive(self.timeconst, f"{cls}.timeconst"))
        object.__setattr__(self, "dampratio", as_positive(self.dampratio, f"{cls}.dampratio"))
        object.__setattr__(self, "width", as_positive(self.width, f"{cls}.width"))
        d = float(self.impedance)
        if not (mujoco.mjMINIMP < d <= mujoco.mjMAXIMP):
            raise InvalidInputError(
                f"{cls}.impedance must be in ({mujoco.mjMINIMP}, {mujoco.mjMAXIMP}], got {d}",
                name="impedance",
                value=d,
            )
        object.__setattr__(self, "impedance", d)

    def solref(self, dt: float) -> np.ndarray:
        """``solref`` = (τ [s], damping ratio) at the physics step ``dt`` [s]."""
        tc = 2.0 * float(dt) if self.timeconst is None else float(self.timeconst)
        return np.array([tc, self.dampratio])

    def solimp(self) -> np.ndarray:
        """``solimp`` = (d, d, width, 0.5, 2): a constant impedance d."""
        return np.array([self.impedance, self.impedance, self.width, 0.5, 2.0])

    def as_dict(self, dt: float) -> dict[str, list[float]]:
        """The two vectors at ``dt`` (stored in result metadata)."""
        return {"solref": self.solref(dt).tolist(), "solimp": self.solimp().tolist()}


@dataclass(frozen=True)
class ContactSettings(WeldSettings):
    """The MuJoCo contact parameters of rigid-contact walls (``walls="contact"``): softness, dimension, friction.

    Set on the wall planes and on the object's collision geom alike (so MuJoCo's mixing of the two geoms'
    parameters returns them unchanged). The softness fields are those of :class:`WeldSettings`, with the same
    defaults (as stiff as MuJoCo is stable at the physics step: τ = 2 dt, critically damped, d = 0.9999).

    Attributes:
        timeconst: Time constant τ [s] of the contact's reference dynamics (``solref[0]``); None: 2 dt.
        dampratio: Its damping ratio (``solref[1]``); 1 = critically damped.
        impedance: d (``solimp[0]`` = ``solimp[1]``), in (0.0001, 0.9999].
        width: ``solimp[2]`` [m] (irrelevant with a constant impedance).
        condim: MuJoCo's contact dimension: 1 frictionless (default), 3 sliding friction, 4 and torsional,
            6 and rolling friction.
        friction: (sliding [-], torsional [m], rolling [m]) coefficients (MuJoCo's geom ``friction``), used when
            ``condim`` > 1.

    Raises:
        NotPositiveError: a non-positive time constant, damping ratio or width.
        InvalidInputError: an impedance outside MuJoCo's range, a ``condim`` not in :data:`CONDIMS`, friction
            coefficients that are not three finite values >= 0.
    """

    condim: int = 1
    friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.condim not in CONDIMS:
            raise InvalidInputError(
                f"ContactSettings.condim must be one of {CONDIMS}, got {self.condim!r}",
                name="condim",
                value=self.condim,
            )
        fr = np.asarray(self.friction, dtype=float).reshape(-1)
        if fr.shape != (3,) or not np.all(np.isfinite(fr)) or np.any(fr < 0):
            raise InvalidInputError(
                f"ContactSettings.friction must be 3 finite values >= 0, got {self.friction!r}",
                name="friction",
                value=self.friction,
            )
        object.__setattr__(self, "condim", int(self.condim))
        object.__setattr__(self, "friction", (float(fr[0]), float(fr[1]), float(fr[2])))

    def as_dict(self, dt: float) -> dict[str, Any]:
        """solref, solimp at ``dt``, condim and friction (stored in result metadata)."""
        return {**super().as_dict(dt), "condim": self.condim, "friction": list(self.friction)}


@dataclass
class MujocoModel:
    """The compiled MuJoCo model of a scene, its data, and the index maps to the Pinocchio plant model.

    Attributes:
        model: The ``mujoco.MjModel``.
        data: Its ``mujoco.MjData``.
        plant: The combined Pinocchio model the MuJoCo model was written from (mic-pin's bookkeeping: arm slices,
            the interaction laws, the measurement and the recorder run on it).
        qpos_of_pin: For each arm coordinate of Pinocchio's q (in order), its index in MuJoCo's qpos.
        dof_of_pin: For each arm coordinate of Pinocchio's v, its index in MuJoCo's qvel.
        object_qpos: First qpos index of the object's free joint (7 entries).
        object_dof: First qvel index of the object's free joint (6 entries).
        object_body: The object's body id.
        ee_sites: Per arm, the site id of its EE frame.
        grasp_sites: Per arm, the site id of its grasp frame on the object.
        equalities: Per arm, the equality id of its grasp (None for a compliant grasp).
        walls: How the walls are modelled (:data:`WALL_MODES`).
        wall_geoms: Per scene wall, the id of its plane geom (``walls="contact"``; empty with ``"penalty"``).
        object_geoms: The object's collision geom ids (``walls="contact"``; empty with ``"penalty"``).
    """

    model: mujoco.MjModel
    data: mujoco.MjData
    plant: PlantModel
    qpos_of_pin: np.ndarray
    dof_of_pin: np.ndarray
    object_qpos: int
    object_dof: int
    object_body: int
    ee_sites: list[int]
    grasp_sites: list[int]
    equalities: list[int | None]
    walls: str = "penalty"
    wall_geoms: list[int] = field(default_factory=list)
    object_geoms: list[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        # the arms' MuJoCo coordinates as slices when they are contiguous and in Pinocchio's order (the usual case)
        self._qs: slice | np.ndarray = _as_slice(self.qpos_of_pin)
        self._vs: slice | np.ndarray = _as_slice(self.dof_of_pin)

    def to_mujoco(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """MuJoCo's (qpos, qvel) of Pinocchio's combined (q, v) (see the module docstring)."""
        p = self.plant
        qpos = np.zeros(self.model.nq)
        qvel = np.zeros(self.model.nv)
        na_q, na_v = p.object_iq, p.object_iv  # the arms' coordinates come first in Pinocchio's vectors
        qpos[self._qs] = q[:na_q]
        qvel[self._vs] = v[:na_v]
        oq, ov = self.object_qpos, self.object_dof
        x, y, z, w = q[p.object_iq + 3 : p.object_iq + 7].tolist()
        qpos[oq : oq + 3] = q[p.object_iq : p.object_iq + 3]
        qpos[oq + 3 : oq + 7] = (w, x, y, z)
        R = rotation_wxyz(w, x, y, z)
        qvel[ov : ov + 3] = R @ v[p.object_iv : p.object_iv + 3]
        qvel[ov + 3 : ov + 6] = v[p.object_iv + 3 : p.object_iv + 6]
        return qpos, qvel

    def from_mujoco(self, qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pinocchio's combined (q, v) of MuJoCo's (qpos, qvel)."""
        p = self.plant
        q = np.zeros(p.model.nq)
        v = np.zeros(p.model.nv)
        q[: p.object_iq] = qpos[self._qs]
        v[: p.object_iv] = qvel[self._vs]
        oq, ov = self.object_qpos, self.object_dof
        w, x, y, z = qpos[oq + 3 : oq + 7].tolist()
        q[p.object_iq : p.object_iq + 3] = qpos[oq : oq + 3]
        q[p.object_iq + 3 : p.object_iq + 7] = (x, y, z, w)
        R = rotation_wxyz(w, x, y, z)
        v[p.object_iv : p.object_iv + 3] = R.T @ qvel[ov : ov + 3]
        v[p.object_iv + 3 : p.object_iv + 6] = qvel[ov + 3 : ov + 6]
        return q, v

    def force_to_mujoco(self, tau: np.ndarray, R: np.ndarray) -> np.ndarray:
        """MuJoCo's generalised force (``qfrc_applied``) of Pinocchio's ``tau`` at object rotation ``R``."""
        p = self.plant
        out = np.zeros(self.model.nv)
        out[self._vs] = tau[: p.object_iv]
        ov = self.object_dof
        out[ov : ov + 3] = R @ tau[p.object_iv : p.object_iv + 3]
        out[ov + 3 : ov + 6] = tau[p.object_iv + 3 : p.object_iv + 6]
        return out

    def set_state(self, q: np.ndarray, v: np.ndarray) -> None:
        """Write Pinocchio's (q, v) into ``data`` (qpos, qvel); no kinematics."""
        qpos, qvel = self.to_mujoco(q, v)
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel

    def get_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Pinocchio's (q, v) of ``data``."""
        return self.from_mujoco(self.data.qpos, self.data.qvel)


def _as_slice(index: np.ndarray) -> slice | np.ndarray:
    """``index`` as a slice when it is a contiguous increasing run (faster to index with), else itself."""
    if index.size and np.array_equal(index, np.arange(index[0], index[0] + index.size)):
        return slice(int(index[0]), int(index[0]) + index.size)
    return index


def rotation_wxyz(w: float, x: float, y: float, z: float) -> np.ndarray:
    """The rotation matrix of the quaternion (w, x, y, z) (MuJoCo's order), normalised first."""
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array(
        [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
            [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
            [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
        ]
    )


def _quat_wxyz(R: np.ndarray) -> list[float]:
    c = pin.Quaternion(np.asarray(R)).normalized().coeffs()  # (x, y, z, w)
    return [float(c[3]), float(c[0]), float(c[1]), float(c[2])]


def _fullinertia(inertia: np.ndarray) -> list[float]:
    I = np.asarray(inertia)
    return [float(I[0, 0]), float(I[1, 1]), float(I[2, 2]), float(I[0, 1]), float(I[0, 2]), float(I[1, 2])]


def _joint_axis(jm: pin.JointModel) -> tuple[int, tuple[float, float, float]]:
    """MuJoCo's joint type and axis of a one-dof Pinocchio joint.

    Raises:
        InvalidInputError: a joint type MuJoCo cannot express with one hinge or slide (e.g. a continuous joint).
    """
    name = jm.shortname()
    if name in _HINGE:
        return int(mujoco.mjtJoint.mjJNT_HINGE), _HINGE[name]
    if name in _SLIDE:
        return int(mujoco.mjtJoint.mjJNT_SLIDE), _SLIDE[name]
    if name in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
        ax = np.asarray(jm.extract().axis, dtype=float)
        kind = mujoco.mjtJoint.mjJNT_HINGE if "Revolute" in name else mujoco.mjtJoint.mjJNT_SLIDE
        return int(kind), (float(ax[0]), float(ax[1]), float(ax[2]))
    raise InvalidInputError(
        f"the MuJoCo plant supports revolute and prismatic arm joints (nq = nv = 1), got {name}",
        name="joint",
        value=name,
    )


def _add_arms(spec: mujoco.MjSpec, plant: PlantModel) -> None:
    """One body + joint per Pinocchio arm joint; an EE site per arm."""
    model = plant.model
    bodies: dict[int, mujoco.MjsBody] = {}
    for j in range(1, model.njoints):
        if j == plant.object_joint_id:
            continue
        parent = int(model.parents[j])
        parent_body = spec.worldbody if parent == 0 else bodies[parent]
        M = model.jointPlacements[j]
        Y = model.inertias[j]
        body = parent_body.add_body(
            name=f"{model.names[j]}_body", pos=M.translation.tolist(), quat=_quat_wxyz(M.rotation)
        )
        body.explicitinertial = True
        body.mass = float(Y.mass)
        body.ipos = np.asarray(Y.lever).tolist()
        body.fullinertia = _fullinertia(Y.inertia)
        jtype, axis = _joint_axis(model.joints[j])
        iv = int(model.idx_vs[j])
        body.add_joint(name=model.names[j], type=jtype, axis=list(axis), armature=float(model.armature[iv]))
        bodies[j] = body
    for i, a in enumerate(plant.arms):
        fr = model.frames[a.ee_frame_id]
        bodies[a.ee_joint_id].add_site(
            name=f"ee{i}", pos=fr.placement.translation.tolist(), quat=_quat_wxyz(fr.placement.rotation)
        )


def _add_object(spec: mujoco.MjSpec, scene: Scene) -> None:
    """The object on a free joint, its body frame at the CoM; a site per grasp."""
    p = scene.payload
    body = spec.worldbody.add_body(name="object")
    body.explicitinertial = True
    body.mass = float(p.mass)
    body.ipos = [0.0, 0.0, 0.0]
    body.fullinertia = _fullinertia(p.inertia)
    body.add_freejoint(name="object_joint")
    for g in scene.grasps:
        body.add_site(name=f"grasp{g.arm}", pos=g.placement.translation.tolist(), quat=_quat_wxyz(g.placement.rotation))


def _add_grasps(spec: mujoco.MjSpec, scene: Scene, weld: WeldSettings, dt: float) -> None:
    """A weld (rigid) or connect (pivot) between the grasp site on the object and the EE site."""
    for g in scene.grasps:
        if g.kind == "compliant":
            continue
        eq = spec.add_equality(
            name=f"grasp{g.arm}",
            type=mujoco.mjtEq.mjEQ_WELD if g.kind == "rigid" else mujoco.mjtEq.mjEQ_CONNECT,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            name1=f"grasp{g.arm}",
            name2=f"ee{g.arm}",
        )
        eq.solref = weld.solref(dt).tolist()
        eq.solimp = weld.solimp().tolist()
        if g.kind == "rigid":
            data = np.array(eq.data)
            data[10] = 1.0  # torquescale: rotation residual [rad] weighted as position [m]
            eq.data = data.tolist()


def _normal_quat(normal: np.ndarray) -> list[float]:
    """The quaternion (w, x, y, z) of a rotation taking +z to the unit vector ``normal``."""
    n = np.asarray(normal, dtype=float)
    R = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), n).toRotationMatrix()
    return _quat_wxyz(R)


def _set_contact(geom: mujoco.MjsGeom, contact: ContactSettings, dt: float) -> None:
    geom.condim = contact.condim
    geom.friction = list(contact.friction)
    geom.solref = contact.solref(dt).tolist()
    geom.solimp = contact.solimp().tolist()
    geom.margin = 0.0
    geom.gap = 0.0


def _add_contacts(spec: mujoco.MjSpec, scene: Scene, contact: ContactSettings, dt: float) -> None:
    """A plane geom per wall and the payload's shape as the object's collision geom (``walls="contact"``).

    Raises:
        InvalidInputError: a payload without a :class:`~mic_pin.core.payload.Box` or
            :class:`~mic_pin.core.payload.Cylinder` shape.
    """
    shape = scene.payload.shape
    body = spec.body("object")
    if isinstance(shape, Box):
        geom = body.add_geom(name="object_geom", type=mujoco.mjtGeom.mjGEOM_BOX, size=(0.5 * shape.size).tolist())
    elif isinstance(shape, Cylinder):
        geom = body.add_geom(
            name="object_geom", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[shape.radius, 0.5 * shape.length, 0.0]
        )
    else:
        raise InvalidInputError(
            "walls='contact' needs the payload's shape (a Box or a Cylinder) as the object's collision geometry, "
            f"got {shape!r}",
            name="payload.shape",
            value=shape,
        )
    geom.density = 0.0  # massless: the body keeps the payload's explicit inertia
    geom.mass = 0.0
    geom.rgba = [0.8, 0.5, 0.2, 1.0]
    _set_contact(geom, contact, dt)
    for k, w in enumerate(scene.walls):
        plane = spec.worldbody.add_geom(
            name=f"wall{k}",
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            pos=np.asarray(w.point, dtype=float).tolist(),
            quat=_normal_quat(w.normal),
            size=[1.0, 1.0, 0.05],  # rendering only: MuJoCo's planes collide as infinite half-spaces
            rgba=[0.6, 0.6, 0.7, 0.5],
        )
        _set_contact(plane, contact, dt)


def build_mujoco_model(
    scene: Scene,
    dt: float = 1e-3,
    integrator: str = "rk4",
    weld: WeldSettings | None = None,
    *,
    walls: str = "penalty",
    contact: ContactSettings | None = None,
    solver_tolerance: float = 1e-14,
    solver_iterations: int = 100,
) -> MujocoModel:
    """The MuJoCo model of ``scene`` (see the module docstring) at physics step ``dt`` [s].

    Args:
        scene: A 3-D scene (the object on a free joint); planar scenes are not supported.
        dt: MuJoCo's timestep [s].
        integrator: ``"euler"`` (semi-implicit), ``"rk4"``, ``"implicit"`` or ``"implicitfast"``.
        weld: The grasp constraints' solver parameters (default :class:`WeldSettings`).
        walls: ``"penalty"`` (default: no MuJoCo element, contacts disabled) or ``"contact"`` (MuJoCo rigid
            contacts between wall planes and the payload's shape; see the module docstring).
        contact: The rigid contacts' parameters (default :class:`ContactSettings`); only with ``walls="contact"``.
        solver_tolerance: MuJoCo's constraint solver tolerance (Newton's method).
        solver_iterations: Its iteration cap.

    Raises:
        InvalidInputError: a planar scene, an unknown integrator or wall mode, ``contact`` settings with penalty
            walls, ``walls="contact"`` on a payload without a shape, an unsupported arm joint, or a model MuJoCo
            refuses to compile (its message, wrapped).
    """
    if scene.planar:
        raise InvalidInputError("the MuJoCo plant supports 3-D scenes only (planar=False)", name="planar", value=True)
    if integrator not in INTEGRATOR_NAMES:
        raise InvalidInputError(
            f"unknown MuJoCo integrator {integrator!r}; valid: {', '.join(INTEGRATOR_NAMES)}",
            name="integrator",
            value=integrator,
        )
    if walls not in WALL_MODES:
        raise InvalidInputError(f"unknown walls {walls!r}; valid: {', '.join(WALL_MODES)}", name="walls", value=walls)
    if contact is not None and walls != "contact":
        raise InvalidInputError(
            "contact= (ContactSettings) applies to walls='contact' only", name="contact", value=contact
        )
    if contact is not None and not isinstance(contact, ContactSettings):
        raise InvalidInputError("contact must be a ContactSettings", name="contact", value=contact)
    rigid_walls = walls == "contact"
    dt = as_positive(dt, "dt")
    weld = weld or WeldSettings()
    plant = build_plant_model(scene)
    spec = mujoco.MjSpec()
    spec.modelname = scene.name
    spec.compiler.alignfree = False  # keep the object's body frame at its CoM frame (not its principal axes)
    opt = spec.option
    opt.timestep = dt
    opt.gravity = np.asarray(scene.gravity, dtype=float).tolist()
    opt.integrator = INTEGRATOR_NAMES[integrator]
    opt.jacobian = int(mujoco.mjtJacobian.mjJAC_DENSE)
    opt.solver = int(mujoco.mjtSolver.mjSOL_NEWTON)
    opt.tolerance = float(solver_tolerance)
    opt.iterations = int(solver_iterations)
    flags = int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
    if not rigid_walls:
        flags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    opt.disableflags = flags
    _add_arms(spec, plant)
    _add_object(spec, scene)
    _add_grasps(spec, scene, weld, dt)
    if rigid_walls:
        _add_contacts(spec, scene, contact or ContactSettings(), dt)
    try:
        model = spec.compile()
    except ValueError as e:
        raise InvalidInputError(f"MuJoCo could not compile the scene {scene.name!r}: {e}", name="scene") from e
    data = mujoco.MjData(model)
    pm = plant.model
    qpos_of, dof_of = [], []
    for j in range(1, pm.njoints):
        if j == plant.object_joint_id:
            continue
        jid = model.joint(pm.names[j]).id
        qpos_of.append(int(model.jnt_qposadr[jid]))
        dof_of.append(int(model.jnt_dofadr[jid]))
    ojid = model.joint("object_joint").id
    n = scene.n_arms
    eqs: list[int | None] = [None] * n
    for g in scene.grasps:
        if g.kind != "compliant":
            eqs[g.arm] = int(model.equality(f"grasp{g.arm}").id)
    return MujocoModel(
        model=model,
        data=data,
        plant=plant,
        qpos_of_pin=np.array(qpos_of, dtype=int),
        dof_of_pin=np.array(dof_of, dtype=int),
        object_qpos=int(model.jnt_qposadr[ojid]),
        object_dof=int(model.jnt_dofadr[ojid]),
        object_body=int(model.body("object").id),
        ee_sites=[int(model.site(f"ee{i}").id) for i in range(n)],
        grasp_sites=[int(model.site(f"grasp{i}").id) for i in range(n)],
        equalities=eqs,
        walls=walls,
        wall_geoms=[int(model.geom(f"wall{k}").id) for k in range(len(scene.walls))] if rigid_walls else [],
        object_geoms=[int(model.geom("object_geom").id)] if rigid_walls else [],
    )
