"""The manipulated rigid object (payload): mass, inertia and shape.

The object's body frame sits at its centre of mass G; ``inertia`` is I_G expressed in that body frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
import pinocchio as pin

from mic_pin.exceptions import InvalidInputError, ShapeError, SingularityError
from mic_pin.validation import as_positive, as_spd, as_vector

__all__ = [
    "COORDINATES",
    "OBJECT_TASKS",
    "TASK_ROWS",
    "Box",
    "Coordinates",
    "Cylinder",
    "ObjectDynamics",
    "ObjectError",
    "ObjectModel",
    "ObjectSnapshot",
    "ObjectTask",
    "Payload",
    "Shape",
    "euler_jacobian",
    "object_dynamics",
]


@dataclass(frozen=True)
class Box:
    """A box centred on the object's CoM frame.

    Attributes:
        size: Edge lengths (x, y, z) [m].
    """

    size: np.ndarray

    def __post_init__(self) -> None:
        s = as_vector(self.size, 3, "Box.size")
        if np.any(s <= 0):
            raise InvalidInputError(f"Box.size must be > 0 in every axis, got {s}", name="size", value=s)
        object.__setattr__(self, "size", s)

    def corners(self) -> np.ndarray:
        """The 8 corners in the object frame [m], shape (8, 3)."""
        h = 0.5 * self.size
        return np.array([[sx * h[0], sy * h[1], sz * h[2]] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])


@dataclass(frozen=True)
class Cylinder:
    """A cylinder along the object's z axis, centred on its CoM frame.

    Attributes:
        radius: [m].
        length: [m].
    """

    radius: float
    length: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", as_positive(self.radius, "Cylinder.radius"))
        object.__setattr__(self, "length", as_positive(self.length, "Cylinder.length"))


Shape = Box | Cylinder


@dataclass(frozen=True)
class Payload:
    """A rigid object.

    Attributes:
        mass: [kg], > 0.
        inertia: Rotational inertia I_G about the CoM in the body frame [kg m^2], symmetric positive definite
            (a scalar or 3-vector is read as a diagonal).
        shape: Geometry for contacts and drawing (a :class:`Box` or :class:`Cylinder`), or None.
        name: Name used in scenes and viewers.

    Raises:
        NotPositiveError: ``mass`` is not > 0.
        NotPositiveDefiniteError: ``inertia`` is not symmetric positive definite.
    """

    mass: float
    inertia: np.ndarray
    shape: Shape | None = None
    name: str = "object"

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", as_positive(self.mass, "Payload.mass"))
        object.__setattr__(self, "inertia", as_spd(self.inertia, 3, "Payload.inertia"))

    @classmethod
    def box(cls, mass: float, size: np.ndarray | list[float] | tuple[float, ...], name: str = "object") -> Payload:
        """A homogeneous box of the given mass [kg] and edge lengths [m]."""
        s = as_vector(size, 3, "size")
        m = as_positive(mass, "mass")
        inertia = m / 12.0 * np.diag([s[1] ** 2 + s[2] ** 2, s[0] ** 2 + s[2] ** 2, s[0] ** 2 + s[1] ** 2])
        return cls(mass=m, inertia=inertia, shape=Box(s), name=name)

    @classmethod
    def cylinder(cls, mass: float, radius: float, length: float, name: str = "object") -> Payload:
        """A homogeneous solid cylinder along the object's z axis, centred on its CoM.

        .. math:: I_{xx} = I_{yy} = \\frac{m}{12}(3 r^2 + L^2), \\qquad I_{zz} = \\frac{m r^2}{2}

        Args:
            mass: [kg], > 0.
            radius: [m], > 0.
            length: [m], > 0.
            name: Name in scenes and viewers.

        Raises:
            NotPositiveError: a non-positive mass, radius or length.
        """
        m = as_positive(mass, "mass")
        shape = Cylinder(radius, length)
        r, L = shape.radius, shape.length
        ixx = m * (3.0 * r**2 + L**2) / 12.0
        return cls(mass=m, inertia=np.diag([ixx, ixx, 0.5 * m * r**2]), shape=shape, name=name)

    @classmethod
    def bar(
        cls,
        mass: float,
        length: float,
        width: float,
        height: float | None = None,
        axis: Literal["x", "y", "z"] = "x",
        name: str = "object",
    ) -> Payload:
        """A homogeneous rectangular bar: a box ``length`` long along ``axis``, with a ``width`` x ``height`` section.

        The section's sides follow the remaining axes in x, y, z order (for ``axis="x"``: width along y, height
        along z); ``height`` defaults to ``width`` (a square section). Its inertia is the box's closed form, which
        tends to the slender rod's :math:`m L^2 / 12` about the transverse axes.

        Raises:
            NotPositiveError: a non-positive mass or size.
            InvalidInputError: ``axis`` not one of x, y, z.
        """
        if axis not in ("x", "y", "z"):
            raise InvalidInputError(f"bar axis must be 'x', 'y' or 'z', got {axis!r}", name="axis", value=axis)
        L = as_positive(length, "length")
        w = as_positive(width, "width")
        h = w if height is None else as_positive(height, "height")
        k = "xyz".index(axis)
        size = [w, h]
        size.insert(k, L)
        return cls.box(mass, size, name=name)


# ----------------------------------------------------------------------------------------------------------------
# Object dynamics (13a), (13b) in two orientation coordinates
# ----------------------------------------------------------------------------------------------------------------

Coordinates = Literal["angular", "euler"]
ObjectTask = Literal["full", "planar"]
COORDINATES: tuple[str, ...] = ("angular", "euler")
OBJECT_TASKS: tuple[str, ...] = ("full", "planar")

#: The rows of a 6-vector (linear, angular) kept by each object task: planar keeps (x, y, theta_z).
TASK_ROWS: dict[str, np.ndarray] = {"full": np.arange(6), "planar": np.array([0, 1, 5])}

_EULER_PITCH_TOL = 1e-6


@dataclass(frozen=True)
class ObjectDynamics:
    """The object's equations of motion (12) in the chosen coordinates, at one state.

    .. math::
        M \\ddot x + F_\\omega = F_c + F_o + G F_e

    Attributes:
        M: Mass matrix (13a), shape (m, m) with m = 6 (full) or 3 (planar).
        F_omega: Velocity terms (13b), shape (m,).
        S: Euler-rate Jacobian S(delta) with omega = S delta_dot (16), world frame; the identity in angular
            coordinates.
        S_dot: Its time derivative (zero in angular coordinates).
    """

    M: np.ndarray
    F_omega: np.ndarray
    S: np.ndarray
    S_dot: np.ndarray


def euler_jacobian(rpy: np.ndarray, rpy_dot: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """S(delta) and its derivative for roll-pitch-yaw angles, world frame (``pin.rpy``; R = Rz(y) Ry(p) Rx(r)).

    Args:
        rpy: (roll, pitch, yaw) [rad].
        rpy_dot: Their rates [rad/s]; when None, S_dot is returned as zeros.

    Returns:
        ``(S, S_dot)``, each (3, 3), with :math:`\\omega = S \\dot\\delta` in the world frame.

    Raises:
        SingularityError: the pitch is within 1e-6 rad of +-pi/2, where S is singular.
    """
    rpy = np.asarray(rpy, dtype=float)
    if abs(np.cos(rpy[1])) < _EULER_PITCH_TOL:
        raise SingularityError(
            f"roll-pitch-yaw Jacobian S(delta) is singular at pitch = {rpy[1]:.6g} rad (+-pi/2): use the "
            "singularity-free 'angular' coordinates or another attitude",
            value=rpy.copy(),
        )
    S = pin.rpy.computeRpyJacobian(rpy, pin.WORLD)
    if rpy_dot is None:
        return S, np.zeros((3, 3))
    return S, pin.rpy.computeRpyJacobianTimeDerivative(rpy, np.asarray(rpy_dot, dtype=float), pin.WORLD)


def object_dynamics(
    payload: Payload,
    pose: pin.SE3,
    twist: np.ndarray,
    coordinates: Coordinates = "angular",
    task: ObjectTask = "full",
) -> ObjectDynamics:
    """M (13a) and F_omega (13b) of ``payload`` at one state.

    In ``"angular"`` coordinates the velocity is the twist (v_G, omega) itself (world-aligned at the CoM) and

    .. math::
        M = \\mathrm{diag}(m 1, I_W), \\quad F_\\omega = (0, \\omega \\times I_W \\omega), \\quad I_W = R I_G R^T.

    In ``"euler"`` coordinates (roll-pitch-yaw delta, :math:`\\omega = S \\dot\\delta`) the angular rows become
    :math:`S^T I_W S` and :math:`S^T(\\omega \\times I_W \\omega + I_W \\dot S \\dot\\delta)` (the paper's form).

    Args:
        payload: The object.
        pose: CoM frame in the world.
        twist: (v_G, omega) [m/s, rad/s], world-aligned at the CoM.
        coordinates: ``"angular"`` (default) or ``"euler"``.
        task: ``"full"`` (6 rows) or ``"planar"`` (rows x, y, theta_z).

    Raises:
        SingularityError: Euler coordinates at a singular attitude.
        InvalidInputError: unknown coordinates or task.
    """
    model = ObjectModel(payload, coordinates=coordinates, task=task, gravity=np.zeros(3))
    model.update(pose, twist)
    return ObjectDynamics(M=model.M.copy(), F_omega=model.F_omega.copy(), S=model.S.copy(), S_dot=model.S_dot.copy())


class ObjectError(NamedTuple):
    """Object tracking error in the model's coordinates (e = x_des - x).

    Attributes:
        e: Pose error: (p_des - p, log3(R_des R^T)) in angular coordinates, (p_des - p, wrap(delta_des - delta))
            in Euler coordinates; task rows only.
        e_dot: Velocity error (twist or Euler-rate difference), task rows.
        xdd_des: Desired acceleration in the model's coordinates, task rows.
    """

    e: np.ndarray
    e_dot: np.ndarray
    xdd_des: np.ndarray


class ObjectSnapshot(NamedTuple):
    """The constants of an :class:`ObjectModel`'s dynamics (what a compiled controller tick packs once).

    Attributes:
        mass: [kg].
        inertia: I_G in the body frame [kg m^2], (3, 3).
        known_wrench: F_o on all six rows: the weight plus the known external wrench (f, n) at the CoM,
            world-aligned [N, N m], (6,).
    """

    mass: float
    inertia: np.ndarray
    known_wrench: np.ndarray


class ObjectModel:
    """A controller's (or estimator's) model of the object: refreshed once per tick by :meth:`update`.

    Holds its own :class:`Payload` (which may differ from the true one, to study mismatch) and the choice of
    orientation coordinates and task rows. After :meth:`update`, the attributes ``M``, ``F_omega``, ``F_o``,
    ``S``, ``S_dot``, ``xdot`` (the velocity in the model's coordinates), ``position``, ``rotation``, ``twist``
    and (Euler) ``rpy`` describe the current state.

    Args:
        payload: The object's mass and inertia as the model believes them.
        coordinates: ``"angular"`` (default, singularity-free: velocity is omega, orientation error
            ``log3(R_des R^T)``) or ``"euler"`` (roll-pitch-yaw with omega = S(delta) delta_dot).
        task: ``"full"`` (6 rows) or ``"planar"`` (x, y, theta_z).
        gravity: Gravity acceleration in the world [m/s^2]; F_o includes the weight m g at the CoM.
        external_wrench: A further known constant wrench (f, n) on the object at its CoM, world-aligned
            [N, N m] (part of F_o).

    Raises:
        InvalidInputError: unknown coordinates or task, bad vectors.
    """

    def __init__(
        self,
        payload: Payload,
        coordinates: Coordinates = "angular",
        task: ObjectTask = "full",
        gravity: np.ndarray | list[float] | tuple[float, ...] = (0.0, 0.0, -9.81),
        external_wrench: np.ndarray | list[float] | None = None,
    ) -> None:
        if coordinates not in COORDINATES:
            raise InvalidInputError(
                f"unknown coordinates {coordinates!r}; valid: {', '.join(COORDINATES)}",
                name="coordinates",
                value=coordinates,
            )
        if task not in OBJECT_TASKS:
            raise InvalidInputError(
                f"unknown object task {task!r}; valid: {', '.join(OBJECT_TASKS)}", name="task", value=task
            )
        if not isinstance(payload, Payload):
            raise InvalidInputError("payload must be a mic_pin.core.payload.Payload", name="payload", value=payload)
        self.payload = payload
        self.coordinates: Coordinates = coordinates
        self.task: ObjectTask = task
        self.rows = TASK_ROWS[task]
        self.dim = int(self.rows.shape[0])
        self._euler = coordinates == "euler"
        self._fast = not self._euler and task == "full"
        g = as_vector(gravity, 3, "gravity")
        ext = np.zeros(6) if external_wrench is None else as_vector(external_wrench, 6, "external_wrench")
        self._F_o6 = ext + np.concatenate([payload.mass * g, np.zeros(3)])
        self.F_o = self._F_o6[self.rows].copy()
        self._inertia_body = payload.inertia
        self._M6 = np.zeros((6, 6))
        self._M6[:3, :3] = payload.mass * np.eye(3)
        self._F6 = np.zeros(6)
        self.M = self._M6[np.ix_(self.rows, self.rows)].copy()
        self.F_omega = np.zeros(self.dim)
        self.S = np.eye(3)
        self.S_dot = np.zeros((3, 3))
        self.position = np.zeros(3)
        self.rotation = np.eye(3)
        self.twist = np.zeros(6)
        self.rpy = np.zeros(3)
        self.rpy_dot = np.zeros(3)
        self.xdot = np.zeros(self.dim)
        self.inertia_world = payload.inertia.copy()

    # -- state ------------------------------------------------------------------------------------------------
    def update(self, pose: pin.SE3, twist: np.ndarray) -> None:
        """Refresh M, F_omega, S, S_dot and the coordinate velocity at the object state (pose, twist).

        Args:
            pose: CoM frame in the world.
            twist: (v_G, omega) [m/s, rad/s], world-aligned at the CoM.

        Raises:
            SingularityError: Euler coordinates at a singular attitude (pitch +-pi/2).
        """
        R = pose.rotation
        self.position = pose.translation
        self.rotation = R
        tw = np.asarray(twist, dtype=float)
        if tw.shape != (6,):
            raise ShapeError("twist", (6,), tuple(tw.shape))
        self.twist = tw
        w = tw[3:]
        Iw = R.dot(self._inertia_body).dot(R.T)  # ndarray.dot: a fraction of @'s call overhead at this size
        self.inertia_world = Iw
        w0, w1, w2 = w.tolist()
        h0, h1, h2 = Iw.dot(w).tolist()
        gyro = (w1 * h2 - w2 * h1, w2 * h0 - w0 * h2, w0 * h1 - w1 * h0)  # w x I_W w as Python floats
        M6 = self._M6
        F6 = self._F6
        if self._euler:
            rpy = pin.rpy.matrixToRpy(R)
            if abs(np.cos(rpy[1])) < _EULER_PITCH_TOL:
                raise SingularityError(
                    f"roll-pitch-yaw Jacobian S(delta) is singular at pitch = {rpy[1]:.6g} rad (+-pi/2): use the "
                    "singularity-free 'angular' coordinates",
                    value=rpy,
                )
            S = pin.rpy.computeRpyJacobian(rpy, pin.WORLD)
            rpy_dot = np.linalg.solve(S, w)
            S_dot = pin.rpy.computeRpyJacobianTimeDerivative(rpy, rpy_dot, pin.WORLD)
            self.rpy, self.rpy_dot, self.S, self.S_dot = rpy, rpy_dot, S, S_dot
            M6[3:, 3:] = S.T @ Iw @ S
            F6[3:] = S.T @ (np.asarray(gyro) + Iw @ (S_dot @ rpy_dot))
            xdot6 = np.concatenate([tw[:3], rpy_dot])
        else:
            M6[3:, 3:] = Iw
            F6[3:] = gyro
            xdot6 = tw
        if self.task == "full":
            # M and F_omega are this model's buffers, refreshed in place by the next update (copy to keep them)
            self.M = M6
            self.F_omega = F6
            self.xdot = xdot6 if self._euler else tw
        else:
            r = self.rows
            self.M = M6[np.ix_(r, r)]
            self.F_omega = F6[r]
            self.xdot = xdot6[r]

    def snapshot(self) -> ObjectSnapshot:
        """The model's constants (mass, body inertia, F_o on all six rows) as one record."""
        return ObjectSnapshot(float(self.payload.mass), self._inertia_body, self._F_o6)

    def set_state(
        self,
        position: np.ndarray,
        rotation: np.ndarray,
        twist: np.ndarray,
        M: np.ndarray,
        F_omega: np.ndarray,
        inertia_world: np.ndarray,
        euler: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """Adopt a state whose dynamics were evaluated elsewhere.

        :meth:`update` evaluates M and F_omega itself; a compiled controller tick (:mod:`controllers.mic_kernel`)
        evaluates them in its own buffers instead and hands them here: :attr:`M`, :attr:`F_omega` and
        :attr:`inertia_world` then *are* those arrays (refreshed in place by their owner), :attr:`position`,
        :attr:`rotation` and :attr:`twist` the given ones (no copies). In angular coordinates :attr:`xdot` is the
        twist on the task rows (the twist itself on a ``full`` task); in Euler coordinates ``euler`` carries what
        :meth:`update` evaluates besides (:func:`controllers.mic_kernel.mic_euler_state`), adopted as they are.

        Args:
            position: CoM in the world [m], (3,).
            rotation: CoM frame orientation in the world, (3, 3).
            twist: (v_G, omega) [m/s, rad/s], world-aligned at the CoM, float (6,).
            M: Mass matrix (13a) on the task rows, in the model's coordinates, (dim, dim).
            F_omega: Velocity terms (13b) on the task rows, in the model's coordinates, (dim,).
            inertia_world: I_W = R I_G R^T [kg m^2], (3, 3).
            euler: Euler coordinates only: (rpy [rad] (3,), rpy_dot [rad/s] (3,), S (3, 3), S_dot [1/s] (3, 3),
                x_dot on the task rows (dim,)).

        Raises:
            InvalidInputError: ``euler`` missing in Euler coordinates, or given in angular ones.
        """
        if (euler is None) == self._euler:
            need = "the Euler state (euler=...)" if self._euler else "no Euler state (angular coordinates)"
            raise InvalidInputError(
                f"set_state in {self.coordinates} coordinates needs {need}", name="coordinates", value=self.coordinates
            )
        self.position = position
        self.rotation = rotation
        self.twist = twist
        self.inertia_world = inertia_world
        self.M = M
        self.F_omega = F_omega
        if euler is None:
            self.xdot = twist if self._fast else twist[self.rows]
        else:
            self.rpy, self.rpy_dot, self.S, self.S_dot, self.xdot = euler

    def dynamics(self) -> ObjectDynamics:
        """The current (M, F_omega, S, S_dot) as an immutable record."""
        return ObjectDynamics(M=self.M.copy(), F_omega=self.F_omega.copy(), S=self.S.copy(), S_dot=self.S_dot.copy())

    # -- coordinate maps ----------------------------------------------------------------------------------------
    def to_generalized(self, wrench: np.ndarray) -> np.ndarray:
        """A physical wrench (f, n) at the CoM (world-aligned, (6,)) as the generalised force on the task rows.

        Angular coordinates: the task rows of (f, n). Euler: (f, S^T n) (rows).
        """
        w = np.asarray(wrench, dtype=float)
        if self._euler:
            w = np.concatenate([w[:3], self.S.T @ w[3:]])
        return w[self.rows] if self.task != "full" else w

    def from_generalized(self, generalized: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`to_generalized`: the physical wrench (6,) (out-of-plane rows zero when planar)."""
        g = np.asarray(generalized, dtype=float)
        w = np.zeros(6)
        w[self.rows] = g
        if self._euler:
            w[3:] = np.linalg.solve(self.S.T, w[3:])
        return w

    def acceleration_to_twist_dot(self, xdd: np.ndarray) -> np.ndarray:
        """Coordinate acceleration (task rows) -> the physical (a_G, alpha) (6,), world-aligned.

        Euler: alpha = S delta_dd + S_dot delta_dot. Planar: the out-of-plane rows are zero.
        """
        a = np.zeros(6)
        a[self.rows] = xdd
        if self._euler:
            a[3:] = self.S @ a[3:] + self.S_dot @ self.rpy_dot
        return a

    def error(
        self, position: np.ndarray, rotation: np.ndarray, twist: np.ndarray, acceleration: np.ndarray
    ) -> ObjectError:
        """Tracking error of the current state against a reference (p, R, (v, omega), (a, alpha)) [world].

        In Euler coordinates the reference is converted with its own S: delta_dot = S^-1 omega,
        delta_dd = S^-1 (alpha - S_dot delta_dot), and the angle error is wrapped to (-pi, pi].

        Raises:
            SingularityError: Euler coordinates and the reference at a singular attitude.
        """
        if self._fast:
            e = np.concatenate((position - self.position, pin.log3(np.dot(rotation, self.rotation.T))))
            return ObjectError(e=e, e_dot=twist - self.twist, xdd_des=acceleration)
        e6 = np.empty(6)
        ed6 = np.empty(6)
        xdd6 = np.empty(6)
        e6[:3] = position - self.position
        ed6[:3] = twist[:3] - self.twist[:3]
        xdd6[:3] = acceleration[:3]
        if self._euler:
            rpy_d = pin.rpy.matrixToRpy(rotation)
            S_d, _ = euler_jacobian(rpy_d)
            rpy_dot_d = np.linalg.solve(S_d, twist[3:])
            S_dot_d = pin.rpy.computeRpyJacobianTimeDerivative(rpy_d, rpy_dot_d, pin.WORLD)
            e6[3:] = np.mod(rpy_d - self.rpy + np.pi, 2.0 * np.pi) - np.pi
            ed6[3:] = rpy_dot_d - self.rpy_dot
            xdd6[3:] = np.linalg.solve(S_d, acceleration[3:] - S_dot_d @ rpy_dot_d)
        else:
            e6[3:] = pin.log3(rotation @ self.rotation.T)
            ed6[3:] = twist[3:] - self.twist[3:]
            xdd6[3:] = acceleration[3:]
        r = self.rows
        return ObjectError(e=e6[r], e_dot=ed6[r], xdd_des=xdd6[r])

    def contact_force(self, xdd: np.ndarray, wrench_from_ees: np.ndarray) -> np.ndarray:
        """(A.1)/(A.5): F_c = M xdd + F_omega - F_o - G F_e, task rows, model coordinates.

        Args:
            xdd: Object acceleration (measured or estimated) in the model's coordinates (task rows).
            wrench_from_ees: The total physical wrench (f, n) (6,) the end-effectors apply on the object,
                world-aligned at the CoM (G F_e in angular coordinates; converted to Euler coordinates here).
        """
        if self._fast:
            return self.M.dot(xdd) + (self.F_omega - self.F_o - wrench_from_ees)
        return self.M @ xdd + self.F_omega - self.F_o - self.to_generalized(wrench_from_ees)
