"""Scene description for the plant: arms at their bases, one object, grasps, walls, gravity, actuators.

A :class:`Scene` is pure data, validated on construction. :class:`mic_pin.sim.Simulator` turns it into one
combined Pinocchio model (see :mod:`mic_pin.sim.model`).

Conventions: world frame W; the object's body frame sits at its centre of mass G (``Payload``); grasp placements
and contact points are given in that body frame. Planar scenes (``planar=True``) move everything in the plane
z = ``plane_height`` of W: the object gets a planar joint (x, y, θ_z).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pinocchio as pin

from mic_pin.core.grasp import Grasp
from mic_pin.core.payload import Box, Cylinder, Payload
from mic_pin.core.robots import Robot, load_robot
from mic_pin.exceptions import InvalidInputError, NonFiniteError, NotPositiveError, ShapeError
from mic_pin.validation import as_positive, as_real, as_unit_vector, as_vector

__all__ = ["Actuator", "ArmSpec", "FilterOrder", "Scene", "Wall", "points_in_world"]

FilterOrder = Literal["filter_then_saturate", "saturate_then_filter"]


def points_in_world(pose: pin.SE3, points: np.ndarray) -> np.ndarray:
    """World positions [m] of object-frame points ((K, 3), e.g. the contact points) at the object pose ``pose``."""
    return pose.translation + points @ pose.rotation.T


@dataclass(frozen=True)
class Wall:
    """A plane the object's contact points cannot cross without a penalty force (unilateral contact).

    A contact point at world position p penetrates by d = (point - p)·normal [m] (d > 0 behind the plane);
    while d > 0 it feels the normal force

    .. math:: f_n = \\max(0,\\; k_w d + b_w \\dot d)\\quad\\text{along } +\\text{normal}, \\qquad
              f_t = -\\mu f_n \\frac{v_t}{\\sqrt{\\lVert v_t \\rVert^2 + \\epsilon^2}}

    (regularised Coulomb friction, v_t the point's tangential velocity [m/s]).

    Attributes:
        point: A point on the plane, world frame [m].
        normal: Outward normal (pointing to the free side), normalised on construction.
        stiffness: k_w [N/m], > 0.
        damping: b_w [N s/m], >= 0.
        friction: Coulomb coefficient μ, >= 0.
        friction_velocity: Regularisation ε [m/s] of the friction law, > 0.
        name: Label.

    Raises:
        InvalidInputError: zero normal, negative damping / friction.
        NotPositiveError: non-positive stiffness or regularisation velocity.
    """

    point: np.ndarray
    normal: np.ndarray
    stiffness: float = 1e5
    damping: float = 0.0
    friction: float = 0.0
    friction_velocity: float = 1e-3
    name: str = "wall"

    def __post_init__(self) -> None:
        object.__setattr__(self, "point", as_vector(self.point, 3, "Wall.point"))
        object.__setattr__(self, "normal", as_unit_vector(self.normal, 3, "Wall.normal", field="normal"))
        object.__setattr__(self, "stiffness", as_positive(self.stiffness, "Wall.stiffness"))
        for attr in ("damping", "friction"):
            val = float(getattr(self, attr))
            if not np.isfinite(val) or val < 0:
                raise InvalidInputError(f"Wall.{attr} must be finite and >= 0, got {val}", name=attr, value=val)
            object.__setattr__(self, attr, val)
        object.__setattr__(self, "friction_velocity", as_positive(self.friction_velocity, "Wall.friction_velocity"))

    def penetration(self, points: np.ndarray) -> np.ndarray:
        """Penetration depth d = (point - p)·normal [m] of world points p ((K, 3) -> (K,)); > 0 behind the plane."""
        return (self.point - points) @ self.normal

    def contact_forces(self, points: np.ndarray, velocities: np.ndarray) -> np.ndarray:
        """The penalty law above: the force on each contact point [N] ((K, 3)), zero where it does not touch.

        The plant (:class:`mic_pin.sim.forces.InteractionModel`) evaluates this same law on its hot path; this is
        the public, vectorised statement of it (for another simulator, a MuJoCo plant or a test).

        Args:
            points: (K, 3) world positions of the contact points [m].
            velocities: (K, 3) their world velocities [m/s] (v_G + ω × r_i for a rigid object).

        Raises:
            ShapeError: points or velocities not (K, 3) of the same K.
            NonFiniteError: NaN or inf entries.
        """
        P = np.array(as_real(points, "points"), dtype=float)
        V = np.array(as_real(velocities, "velocities"), dtype=float)
        if P.ndim != 2 or P.shape[1] != 3:
            raise ShapeError("points", (-1, 3), tuple(P.shape))
        if V.shape != P.shape:
            raise ShapeError("velocities", P.shape, tuple(V.shape))
        if not (np.all(np.isfinite(P)) and np.all(np.isfinite(V))):
            raise NonFiniteError("points / velocities", (P, V))
        n = self.normal
        d = self.penetration(P)
        vn = V @ n
        fn = np.where(d > 0, self.stiffness * d - self.damping * vn, 0.0)
        fn = np.maximum(fn, 0.0)  # unilateral: the penalty does not pull
        F = fn[:, None] * n
        if self.friction > 0:
            vt = V - vn[:, None] * n
            g = self.friction * fn / np.sqrt(np.sum(vt * vt, axis=1) + self.friction_velocity**2)
            F = F - g[:, None] * vt
        return F

    @classmethod
    def at_x(
        cls, x: float, stiffness: float = 1e5, damping: float = 0.0, friction: float = 0.0, name: str = "wall"
    ) -> Wall:
        """A wall at ``x`` [m] blocking motion towards +x (outward normal -x), as the paper's obstacle."""
        return cls(
            point=np.array([x, 0.0, 0.0]),
            normal=np.array([-1.0, 0.0, 0.0]),
            stiffness=stiffness,
            damping=damping,
            friction=friction,
            name=name,
        )


@dataclass(frozen=True)
class Actuator:
    """Per-arm actuator model: optional 2nd-order Butterworth low-pass, then torque saturation (by default).

    .. math::
        \\frac{\\tau_{filtered}(s)}{\\tau_{cmd}(s)} = \\frac{\\omega_0^2}{s^2 + \\sqrt2\\,\\omega_0 s + \\omega_0^2}
        \\qquad \\text{(the paper's B.18)}

    The filter is integrated exactly for a zero-order-held input over each physics step. With
    ``order="filter_then_saturate"`` (default) the motor's limit clips what is delivered:
    ``tau = clip(filter(tau_cmd), -limit, limit)``; ``"saturate_then_filter"`` clips the command first.

    Attributes:
        torque_limit: Per-joint limits [N m] (scalar or (nv,)); None uses the robot's URDF efforts (inf if unset).
        cutoff: ω0 [rad/s] of the Butterworth filter, or None for no filter.
        order: ``"filter_then_saturate"`` or ``"saturate_then_filter"``.
    """

    torque_limit: float | np.ndarray | None = None
    cutoff: float | None = None
    order: FilterOrder = "filter_then_saturate"

    def __post_init__(self) -> None:
        if self.cutoff is not None:
            object.__setattr__(self, "cutoff", as_positive(self.cutoff, "Actuator.cutoff"))
        if self.order not in ("filter_then_saturate", "saturate_then_filter"):
            raise InvalidInputError(
                f"Actuator.order must be 'filter_then_saturate' or 'saturate_then_filter', got {self.order!r}",
                name="order",
                value=self.order,
            )
        if self.torque_limit is not None:
            lim = np.atleast_1d(np.asarray(self.torque_limit, dtype=float))
            if lim.ndim != 1 or np.any(np.isnan(lim)) or np.any(lim <= 0):
                raise NotPositiveError("Actuator.torque_limit", self.torque_limit)
            object.__setattr__(self, "torque_limit", lim)


@dataclass(frozen=True)
class ArmSpec:
    """How to load one arm of a scene (loaded with prefix ``arm{i}_`` by :class:`Scene`).

    Attributes:
        robot: Registry name or URDF path (see :func:`mic_pin.core.robots.load_robot`).
        base: Base placement in the world.
        ee_frame: End-effector frame (registry default when None).
        with_geometry: Load meshes (for viewers); the simulator does not need them.
    """

    robot: str
    base: pin.SE3 = field(default_factory=pin.SE3.Identity)
    ee_frame: str | None = None
    with_geometry: bool = False


@dataclass
class Scene:
    """n arms, one object, one grasp per arm, walls, gravity, actuators.

    A scene without arms (``arms=[]``, ``grasps=[]``) is a free object (for tests of the contact model).

    Args:
        arms: Per arm an :class:`ArmSpec`, a registry name, or an already loaded :class:`~mic_pin.core.robots.Robot`
            (loaded robots must have distinct prefixes so the combined model has unique names).
        payload: The object (mass, inertia about the CoM in its body frame, shape).
        grasps: One :class:`~mic_pin.core.grasp.Grasp` per arm (``grasp.arm`` indexes ``arms``).
        walls: Environment planes.
        contact_points: (K, 3) object-frame points [m] that can touch walls; None: the box corners (a
            :class:`~mic_pin.core.payload.Box`), 8 rim points per end (a
            :class:`~mic_pin.core.payload.Cylinder`), else none.
        gravity: World gravity [m/s^2]; the paper's planar examples use zero.
        planar: Object on a planar joint (x, y, θ_z) in the plane z = ``plane_height``; arms must move in it.
        plane_height: z [m] of the plane of motion for planar scenes.
        actuators: One :class:`Actuator` for all arms, or one per arm.
        name: Label stored in result metadata.

    Raises:
        InvalidInputError: grasp count or arm index mismatch, duplicate grasp, a grasp frame not on the object's
            shape, bad contact points,
            non-planar grasp frames in a planar scene, torque-limit size mismatch, duplicate robot names.
    """

    arms: Sequence[ArmSpec | Robot | str]
    payload: Payload
    grasps: Sequence[Grasp]
    walls: Sequence[Wall] = ()
    contact_points: np.ndarray | None = None
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -9.81]))
    planar: bool = False
    plane_height: float = 0.0
    actuators: Actuator | Sequence[Actuator] = field(default_factory=Actuator)
    name: str = "scene"
    robots: list[Robot] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.payload, Payload):
            raise InvalidInputError(
                "Scene.payload must be a mic_pin.core.payload.Payload", name="payload", value=self.payload
            )
        self.robots = [self._load(i, a) for i, a in enumerate(self.arms)]
        self._check_joint_names()
        self.grasps = self._checked_grasps()
        self.walls = list(self.walls)
        for w in self.walls:
            if not isinstance(w, Wall):
                raise InvalidInputError("Scene.walls must hold Wall objects", name="walls", value=w)
        self.gravity = as_vector(self.gravity, 3, "Scene.gravity")
        self.plane_height = float(self.plane_height)
        self.contact_points = self._checked_contact_points()
        if self.planar:
            self._check_planar()
        self.actuators = self._checked_actuators()

    def _check_joint_names(self) -> None:
        names = [r.model.name for r in self.robots]
        all_names: set[str] = set()
        for r in self.robots:
            joint_names = set(list(r.model.names)[1:])
            clash = joint_names & all_names
            if clash:
                raise InvalidInputError(
                    f"arms share joint names {sorted(clash)[:5]}: load each Robot with a distinct prefix "
                    f"(or pass ArmSpec / names, which the scene prefixes arm{{i}}_)",
                    name="arms",
                    value=names,
                )
            all_names |= joint_names

    def _checked_grasps(self) -> list[Grasp]:
        """The grasps, one per arm, sorted by arm, each on the object."""
        n = len(self.robots)
        grasps = list(self.grasps)
        if len(grasps) != n:
            raise InvalidInputError(
                f"need exactly one grasp per arm: {n} arms, {len(grasps)} grasps",
                name="grasps",
                value=len(grasps),
            )
        seen: set[int] = set()
        for g in grasps:
            if not isinstance(g, Grasp):
                raise InvalidInputError(
                    "Scene.grasps must hold mic_pin.core.grasp.Grasp objects", name="grasps", value=g
                )
            if not 0 <= int(g.arm) < n:
                raise InvalidInputError(
                    f"grasp arm index {g.arm} out of range: valid 0..{n - 1}", name="grasp.arm", value=g.arm
                )
            if g.arm in seen:
                raise InvalidInputError(f"arm {g.arm} has two grasps; one grasp per arm", name="grasp.arm", value=g.arm)
            seen.add(int(g.arm))
        grasps = sorted(grasps, key=lambda g: int(g.arm))
        for g in grasps:
            _check_on_object(g, self.payload)
        return grasps

    def _checked_contact_points(self) -> np.ndarray:
        """The (K, 3) contact points (the shape's default when None)."""
        if self.contact_points is None:
            return _default_contact_points(self.payload)
        cp = np.asarray(self.contact_points, dtype=float)
        if cp.ndim == 1 and cp.size == 3:
            cp = cp.reshape(1, 3)
        if cp.ndim != 2 or cp.shape[1] != 3 or not np.all(np.isfinite(cp)):
            raise InvalidInputError(
                f"Scene.contact_points must be a finite (K, 3) array, got shape {cp.shape}",
                name="contact_points",
                value=cp,
            )
        return cp

    def _checked_actuators(self) -> list[Actuator]:
        """One actuator per arm, its torque limits sized for the arm."""
        n = len(self.robots)
        acts = [self.actuators] * n if isinstance(self.actuators, Actuator) else list(self.actuators)
        if len(acts) != n or not all(isinstance(a, Actuator) for a in acts):
            raise InvalidInputError(
                f"Scene.actuators must be one Actuator or one per arm ({n})", name="actuators", value=self.actuators
            )
        for i, (a, r) in enumerate(zip(acts, self.robots)):
            if a.torque_limit is not None and np.size(a.torque_limit) not in (1, r.nv):
                raise InvalidInputError(
                    f"arm {i}: torque_limit has {np.size(a.torque_limit)} entries, arm has {r.nv} joints",
                    name="torque_limit",
                    value=a.torque_limit,
                )
        return acts

    @staticmethod
    def _load(i: int, a: ArmSpec | Robot | str) -> Robot:
        if isinstance(a, Robot):
            return a
        if isinstance(a, str):
            a = ArmSpec(a)
        if not isinstance(a, ArmSpec):
            raise InvalidInputError(
                f"arm {i}: expected ArmSpec, Robot or a robot name, got {type(a).__name__}", name="arms", value=a
            )
        return load_robot(a.robot, base=a.base, ee_frame=a.ee_frame, prefix=f"arm{i}_", with_geometry=a.with_geometry)

    def _check_planar(self) -> None:
        ez = np.array([0.0, 0.0, 1.0])
        for g in self.grasps:
            R = g.placement.rotation
            if abs(g.placement.translation[2]) > 1e-9 or not np.allclose(R @ ez, ez, atol=1e-9):
                raise InvalidInputError(
                    f"planar scene: grasp {g.arm}'s frame must lie in the object's xy plane with z up "
                    f"(placement {g.placement})",
                    name="grasp.placement",
                    value=g.placement,
                )
        for w in self.walls:
            if abs(w.normal[2]) > 1e-9:
                raise InvalidInputError(
                    f"planar scene: wall {w.name!r} normal must be horizontal, got {w.normal}",
                    name="wall.normal",
                    value=w.normal,
                )
        if abs(self.gravity[2]) > 1e-12:
            raise InvalidInputError(
                f"planar scene: gravity must lie in the plane (g_z = 0), got {self.gravity}",
                name="gravity",
                value=self.gravity,
            )

    @property
    def n_arms(self) -> int:
        """Number of arms."""
        return len(self.robots)

    def actuator(self, i: int) -> Actuator:
        """Arm i's actuator model."""
        acts = self.actuators
        a = acts if isinstance(acts, Actuator) else acts[i]
        return a

    def torque_limits(self, i: int) -> np.ndarray:
        """Arm i's per-joint torque limits [N m] (inf = none)."""
        a = self.actuator(i)
        r = self.robots[i]
        if a.torque_limit is None:
            return r.torque_limits
        return np.broadcast_to(np.asarray(a.torque_limit, dtype=float), (r.nv,)).copy()

    def describe(self) -> dict[str, object]:
        """A JSON-serialisable summary (stored in result metadata)."""
        acts = [self.actuator(i) for i in range(self.n_arms)]
        return {
            "name": self.name,
            "planar": bool(self.planar),
            "plane_height": self.plane_height,
            "gravity": self.gravity.tolist(),
            "arms": [
                {
                    "name": r.name,
                    "prefix": r.prefix,
                    "ee_frame": r.ee_frame,
                    "nq": r.nq,
                    "nv": r.nv,
                    "base": pin.SE3ToXYZQUAT(r.base).tolist(),
                    "torque_limit": self.torque_limits(i).tolist(),
                }
                for i, r in enumerate(self.robots)
            ],
            "payload": {
                "name": self.payload.name,
                "mass": self.payload.mass,
                "inertia": self.payload.inertia.tolist(),
                "shape": _shape_desc(self.payload),
            },
            "grasps": [
                {
                    "arm": int(g.arm),
                    "kind": g.kind,
                    "placement": pin.SE3ToXYZQUAT(g.placement).tolist(),
                    "stiffness": g.stiffness.tolist(),
                    "damping": g.damping.tolist(),
                    "free_length": g.free_length.tolist(),
                }
                for g in self.grasps
            ],
            "walls": [
                {
                    "name": w.name,
                    "point": w.point.tolist(),
                    "normal": w.normal.tolist(),
                    "stiffness": w.stiffness,
                    "damping": w.damping,
                    "friction": w.friction,
                    "friction_velocity": w.friction_velocity,
                }
                for w in self.walls
            ],
            "contact_points": np.asarray(self.contact_points).tolist(),
            "actuators": [
                {
                    "torque_limit": None if a.torque_limit is None else np.asarray(a.torque_limit).tolist(),
                    "cutoff": a.cutoff,
                    "order": a.order,
                }
                for a in acts
            ],
        }


def _check_on_object(g: Grasp, p: Payload, tol: float = 1e-6) -> None:
    """The grasp origin must lie on (or in) the object's shape, when it has one."""
    x = g.placement.translation
    if isinstance(p.shape, Box):
        outside = np.abs(x) - 0.5 * p.shape.size
        bad = bool(np.any(outside > tol))
        where = f"the box |x| <= {(0.5 * p.shape.size).tolist()}"
    elif isinstance(p.shape, Cylinder):
        bad = bool(np.hypot(x[0], x[1]) > p.shape.radius + tol or abs(x[2]) > 0.5 * p.shape.length + tol)
        where = f"the cylinder r <= {p.shape.radius}, |z| <= {0.5 * p.shape.length}"
    else:
        return
    if bad:
        raise InvalidInputError(
            f"grasp {g.arm}'s frame origin {x.tolist()} is not on the object: it must lie within {where} "
            f"(object frame, [m])",
            name="grasp.placement",
            value=x,
        )


def _shape_desc(p: Payload) -> dict[str, object] | None:
    if isinstance(p.shape, Box):
        return {"type": "box", "size": p.shape.size.tolist()}
    if isinstance(p.shape, Cylinder):
        return {"type": "cylinder", "radius": p.shape.radius, "length": p.shape.length}
    return None


def _default_contact_points(p: Payload) -> np.ndarray:
    if isinstance(p.shape, Box):
        return p.shape.corners()
    if isinstance(p.shape, Cylinder):
        ang = np.linspace(0.0, 2 * np.pi, 8, endpoint=False)
        rim = np.stack([p.shape.radius * np.cos(ang), p.shape.radius * np.sin(ang), np.zeros(8)], axis=1)
        h = 0.5 * p.shape.length
        return np.vstack([rim + np.array([0.0, 0.0, -h]), rim + np.array([0.0, 0.0, h])])
    return np.zeros((0, 3))
