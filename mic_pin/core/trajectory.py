"""Object references (pose, twist, acceleration) and the grasp constraints (25) giving each EE's reference.

A reference sample is a pose (p, R) with the world-aligned twist (v, omega) and its derivative (a, alpha) of the
frame origin. Orientation is interpolated about a fixed world axis u with angle theta (u theta = log3(R_f R_0^T)):
R(t) = exp3(s(t) theta u) R_0, omega = s_dot theta u, alpha = s_dd theta u, for a scalar profile s(t) in [0, 1]:

- :class:`ExponentialApproach`: the paper's x_des = x_f - (x_f - x_0) e^{-t/tau} (s = 1 - e^{-t/tau});
- :class:`PointToPoint`: a quintic (minimum-jerk) segment with zero boundary velocity and acceleration;
- :class:`Hold`: a constant pose;
- :class:`TrajectorySequence`: segments one after the other.

The grasp constraints (25) put EE i at the grasp frame (rigid, pivot) or at the grasp frame shifted by the
spring's free length (compliant): with r = R (p_grasp + R_grasp l_free) from the CoM in the world,

.. math::
    p_i = p + r, \\quad v_i = v + \\omega \\times r, \\quad
    a_i = a + \\alpha \\times r + \\omega \\times (\\omega \\times r), \\quad R_i = R R_{grasp}, \\ \\omega_i = \\omega.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np
import pinocchio as pin

from mic_pin.core.grasp import Grasp
from mic_pin.exceptions import InvalidInputError
from mic_pin.validation import as_positive

__all__ = [
    "ExponentialApproach",
    "Hold",
    "PointToPoint",
    "Reference",
    "Trajectory",
    "TrajectorySequence",
    "ee_offset",
    "ee_reference",
    "ee_references",
    "is_kernel_ready",
    "planar_pose",
    "rigid_transport",
    "sample_poses",
    "sampler_into",
    "sampler_many",
]


class Reference(NamedTuple):
    """One sample of a frame's reference.

    Attributes:
        position: Frame origin in the world [m], (3,).
        rotation: Frame orientation in the world, (3, 3).
        twist: (v, omega) [m/s, rad/s], world-aligned at the frame origin, (6,).
        acceleration: (a, alpha) [m/s^2, rad/s^2]: time derivatives of v and omega (world), (6,).
    """

    position: np.ndarray
    rotation: np.ndarray
    twist: np.ndarray
    acceleration: np.ndarray

    @property
    def pose(self) -> pin.SE3:
        """The pose as an SE3."""
        return pin.SE3(self.rotation, self.position)


class _Sample(Reference):
    """A :class:`Reference` made by this module's trajectories: fresh C-contiguous float64 arrays of the exact shapes.

    Its type vouches for that (``type(ref) is _Sample``), so a controller's per-tick check of a sample
    (:func:`is_kernel_ready`) is one comparison. It prints, compares and unpacks as a Reference; :meth:`_replace`
    returns a plain Reference (whose fields are then checked again).
    """

    __slots__ = ()

    def __repr__(self) -> str:
        return repr(Reference(*self))

    def _replace(self, **kwargs: Any) -> Reference:  # type: ignore[override]
        return Reference(*self)._replace(**kwargs)


_new_sample = tuple.__new__  # _new_sample(_Sample, (p, R, tw, acc)): the NamedTuple without its Python __new__


def is_kernel_ready(ref: object) -> bool:
    """Whether ``ref`` is a sample of this module's trajectories, vouched for by its type.

    Such a sample holds fresh C-contiguous float64 arrays of the exact shapes (3,), (3, 3), (6,), (6,): what a
    compiled controller tick may use without checking its fields.
    """
    return type(ref) is _Sample


@runtime_checkable
class Trajectory(Protocol):
    """Anything with ``sample(t) -> Reference``."""

    def sample(self, t: float) -> Reference:
        """The reference at time t [s]."""
        ...


def planar_pose(x: float, y: float, theta: float, z: float = 0.0) -> pin.SE3:
    """The SE3 of a planar pose (x, y) [m] and rotation theta [rad] about the world z axis."""
    return pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, float(theta)), np.array([float(x), float(y), float(z)]))


def _as_se3(pose: object, name: str) -> pin.SE3:
    if not isinstance(pose, pin.SE3):
        raise InvalidInputError(f"{name} must be a pinocchio.SE3", name=name, value=pose)
    return pose


class _Interpolated:
    """Shared geometry: from pose 0 to pose f along a scalar profile s(t)."""

    def __init__(self, start: pin.SE3, goal: pin.SE3) -> None:
        self.start = _as_se3(start, "start")
        self.goal = _as_se3(goal, "goal")
        self._p0 = self.start.translation.copy()
        self._dp = self.goal.translation - self._p0
        self._R0 = self.start.rotation.copy()
        self._rotvec = pin.log3(self.goal.rotation @ self._R0.T)
        self._d6 = np.concatenate([self._dp, self._rotvec])  # (dp, u theta)
        # R(s) = exp3(s theta u) R0 = R0 + sin(s theta) [u]x R0 + (1 - cos(s theta)) [u]x^2 R0 (Rodrigues), so one
        # sample is one product of a (24, 6) basis with (1, s, s_dot, s_ddot, sin(s theta), 1 - cos(s theta)):
        # (position (3), rotation (9, row-major), twist (6), acceleration (6))
        theta = float(np.linalg.norm(self._rotvec))
        self._theta = theta
        K = pin.skew(self._rotvec / theta) if theta > 0.0 else np.zeros((3, 3))
        KR0 = K @ self._R0
        basis = np.zeros((24, 6))
        basis[:3, 0] = self._p0
        basis[:3, 1] = self._dp
        basis[3:12, 0] = self._R0.ravel()
        basis[3:12, 4] = KR0.ravel()
        basis[3:12, 5] = (K @ KR0).ravel()
        basis[12:18, 2] = self._d6
        basis[18:, 3] = self._d6
        self._basis = basis
        self._coef = np.ones(6)  # the current sample's coefficients (filled in place: cheaper than a new array)

    def _profile(self, t: float) -> tuple[float, float, float]:
        raise NotImplementedError

    def _profiles(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_profile` at every time of ``t`` (T,): (s, s_dot, s_ddot), each (T,)."""
        raise NotImplementedError

    def sample(self, t: float) -> Reference:
        """The reference at time t [s] (fresh arrays: a later sample does not change it).

        Equal to :meth:`sample_readable` to round-off (a few units in the last place).
        """
        s, sd, sdd = self._profile(float(t))
        a = s * self._theta
        c = self._coef
        c[1] = s  # (one scalar at a time: lighter than converting a tuple)
        c[2] = sd
        c[3] = sdd
        c[4] = math.sin(a)
        c[5] = 1.0 - math.cos(a)
        x = self._basis.dot(c)  # a fresh array: its slices are this sample's own
        return _new_sample(_Sample, (x[:3], x[3:12].reshape(3, 3), x[12:18], x[18:]))

    def sample_into(self, t: float, out: np.ndarray) -> bool:
        """:meth:`sample` written flat into ``out`` (24,): position, rotation (row-major), twist, acceleration.

        The same product into the caller's buffer (the same numbers bit for bit; what a compiled controller tick
        reads its reference from, :func:`sampler_into`). Always True: written.
        """
        s, sd, sdd = self._profile(float(t))
        a = s * self._theta
        c = self._coef
        c[1] = s
        c[2] = sd
        c[3] = sdd
        c[4] = math.sin(a)
        c[5] = 1.0 - math.cos(a)
        np.dot(self._basis, c, out=out)
        return True

    def sample_many(self, times: np.ndarray) -> Reference:
        """:meth:`sample` at every time of ``times`` [s] (T,), stacked along a first axis of length T.

        The same coefficients (elementwise, by the same operations) and, per row of the basis, one matrix-vector
        product over all the times (the BLAS kernel :meth:`sample` uses): equal to :meth:`sample` to round-off.

        Returns:
            A :class:`Reference` of fresh C-contiguous arrays: positions (T, 3) [m], rotations (T, 3, 3), twists
            (T, 6) [m/s, rad/s], accelerations (T, 6) [m/s^2, rad/s^2].
        """
        t = np.asarray(times, dtype=float).reshape(-1)
        s, sd, sdd = self._profiles(t)
        a = s * self._theta
        C = np.empty((t.shape[0], 6))
        C[:, 0] = 1.0
        C[:, 1] = s
        C[:, 2] = sd
        C[:, 3] = sdd
        C[:, 4] = np.sin(a)
        C[:, 5] = 1.0 - np.cos(a)
        X = np.empty((24, t.shape[0]))
        for i, row in enumerate(self._basis):  # X[i] = C row . basis row i: sample's products, time by time
            np.dot(C, row, out=X[i])
        return _stacked(X)

    def sample_readable(self, t: float) -> Reference:
        """The reference at time t [s] by the readable formulas (what :meth:`sample` evaluates as one product).

        Position p0 + s dp, rotation exp3(s u theta) R0, twist s_dot (dp, u theta), acceleration s_ddot (dp, u theta).
        """
        s, sd, sdd = self._profile(float(t))
        R = pin.exp3(s * self._rotvec) @ self._R0
        return Reference(self._p0 + s * self._dp, R, sd * self._d6, sdd * self._d6)


class ExponentialApproach(_Interpolated):
    """The paper's exponential approach x(t) = x_f - (x_f - x_0) e^{-(t - t0)/tau} (constant x_0 before t0).

    Args:
        start: Pose at t0.
        goal: Pose approached as t -> infinity.
        tau: Time constant [s] (the paper's Example 2 uses 1 s).
        t0: Start time [s].
    """

    def __init__(self, start: pin.SE3, goal: pin.SE3, tau: float = 1.0, t0: float = 0.0) -> None:
        super().__init__(start, goal)
        self.tau = as_positive(tau, "tau")
        self.t0 = float(t0)

    def _profile(self, t: float) -> tuple[float, float, float]:
        if t < self.t0:
            return 0.0, 0.0, 0.0
        ex = math.exp(-(t - self.t0) / self.tau)
        return 1.0 - ex, ex / self.tau, -ex / self.tau**2

    def _profiles(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        before = t < self.t0
        ex = np.exp(-np.maximum(t - self.t0, 0.0) / self.tau)  # (the times before t0 are not evaluated: no overflow)
        s, sd, sdd = 1.0 - ex, ex / self.tau, -ex / self.tau**2
        s[before] = 0.0
        sd[before] = 0.0
        sdd[before] = 0.0
        return s, sd, sdd


class PointToPoint(_Interpolated):
    """A minimum-jerk (quintic) segment from ``start`` at t0 to ``goal`` at t0 + duration, at rest at both ends.

    s(u) = 10 u^3 - 15 u^4 + 6 u^5, u = (t - t0)/duration, clamped outside [t0, t0 + duration].
    """

    def __init__(self, start: pin.SE3, goal: pin.SE3, duration: float, t0: float = 0.0) -> None:
        super().__init__(start, goal)
        self.duration = as_positive(duration, "duration")
        self.t0 = float(t0)

    def _profile(self, t: float) -> tuple[float, float, float]:
        T = self.duration
        u = (t - self.t0) / T
        if u <= 0.0:
            return 0.0, 0.0, 0.0
        if u >= 1.0:
            return 1.0, 0.0, 0.0
        u2 = u * u
        s = u2 * u * (10.0 - 15.0 * u + 6.0 * u2)
        sd = 30.0 * u2 * (1.0 - 2.0 * u + u2) / T
        sdd = 60.0 * u * (1.0 - 3.0 * u + 2.0 * u2) / T**2
        return s, sd, sdd

    def _profiles(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        T = self.duration
        u = (t - self.t0) / T
        v = np.clip(u, 0.0, 1.0)  # the same u inside the segment (the clamped times are set below)
        u2 = v * v
        s = u2 * v * (10.0 - 15.0 * v + 6.0 * u2)
        sd = 30.0 * u2 * (1.0 - 2.0 * v + u2) / T
        sdd = 60.0 * v * (1.0 - 3.0 * v + 2.0 * u2) / T**2
        rest = (u <= 0.0) | (u >= 1.0)  # clamped: at rest at the start or at the goal
        s[u <= 0.0] = 0.0
        s[u >= 1.0] = 1.0
        sd[rest] = 0.0
        sdd[rest] = 0.0
        return s, sd, sdd


class Hold:
    """A constant pose (zero twist and acceleration)."""

    def __init__(self, pose: pin.SE3) -> None:
        self.pose = _as_se3(pose, "pose")

    def sample(self, t: float) -> Reference:
        """The held reference (any t)."""
        pose = self.pose
        fields = (pose.translation.copy(), pose.rotation.copy(), np.zeros(6), np.zeros(6))
        # (an SE3's fields have the exact shapes; a pose replaced by something else after construction is checked)
        return _new_sample(_Sample if type(pose) is pin.SE3 else Reference, fields)

    def sample_into(self, t: float, out: np.ndarray) -> bool:
        """:meth:`sample` written flat into ``out`` (24,) (as :meth:`ExponentialApproach.sample_into`).

        False, writing nothing, when the pose is no longer a ``pin.SE3`` (then :meth:`sample`, whose fields the
        caller checks).
        """
        pose = self.pose
        if type(pose) is not pin.SE3:
            return False
        out[:3] = pose.translation
        out[3:12] = pose.rotation.ravel()
        out[12:] = 0.0
        return True

    def sample_many(self, times: np.ndarray) -> Reference:
        """:meth:`sample` at every time of ``times`` [s] (T,), stacked (as :meth:`PointToPoint.sample_many`)."""
        T = np.asarray(times).reshape(-1).shape[0]
        pose = self.pose
        X = np.zeros((24, T))
        X[:3] = np.asarray(pose.translation, dtype=float).reshape(3, 1)
        X[3:12] = np.asarray(pose.rotation, dtype=float).reshape(9, 1)
        return _stacked(X)


class TrajectorySequence:
    """Segments played one after the other: segment k is sampled at its own time t - start_k.

    Args:
        segments: The trajectories (each sampled in local time from 0).
        durations: How long each one lasts [s]; the last may be ``inf`` (default: last plays forever).

    Raises:
        InvalidInputError: empty, or lengths differ, or a non-positive duration.
    """

    def __init__(self, segments: Sequence[Trajectory], durations: Sequence[float]) -> None:
        segs = list(segments)
        durs = [float(d) for d in durations]
        if not segs or len(durs) not in (len(segs), len(segs) - 1):
            raise InvalidInputError(
                "TrajectorySequence needs segments and one duration per segment (the last may be omitted)",
                name="durations",
                value=durations,
            )
        if any(not (d > 0) for d in durs):
            raise InvalidInputError(f"durations must be > 0, got {durs}", name="durations", value=durs)
        if len(durs) == len(segs) - 1:
            durs.append(np.inf)
        self.segments = segs
        self.starts = np.concatenate([[0.0], np.cumsum(durs[:-1])])
        self.durations = durs

    def sample(self, t: float) -> Reference:
        """The active segment's reference at t [s] (the first before 0, the last after the end)."""
        k = int(np.searchsorted(self.starts, t, side="right")) - 1
        k = min(max(k, 0), len(self.segments) - 1)
        return self.segments[k].sample(t - float(self.starts[k]))

    def sample_into(self, t: float, out: np.ndarray) -> bool:
        """:meth:`sample` written flat into ``out`` (24,) by the active segment's own :func:`sampler_into`.

        False, writing nothing, when that segment has none (then :meth:`sample`).
        """
        k = int(np.searchsorted(self.starts, t, side="right")) - 1
        k = min(max(k, 0), len(self.segments) - 1)
        into = sampler_into(self.segments[k])
        return into is not None and into(t - float(self.starts[k]), out)

    def sample_many(self, times: np.ndarray) -> Reference:
        """:meth:`sample` at every time of ``times`` [s] (T,), stacked (as :meth:`PointToPoint.sample_many`).

        Each segment samples its own times at once (:func:`sampler_many`), or one ``sample`` at a time when it
        has no such sampler.
        """
        t = np.asarray(times, dtype=float).reshape(-1)
        k = np.clip(np.searchsorted(self.starts, t, side="right") - 1, 0, len(self.segments) - 1)
        X = np.empty((24, t.shape[0]))
        for j in np.unique(k).tolist():
            sel = np.flatnonzero(k == j)
            local = t[sel] - self.starts[j]
            seg = self.segments[j]
            many = sampler_many(seg)
            if many is not None:
                ref = many(local)
                X[:, sel] = np.concatenate(
                    [ref.position, ref.rotation.reshape(-1, 9), ref.twist, ref.acceleration], axis=1
                ).T
            else:
                for col, tk in zip(sel.tolist(), local.tolist()):
                    X[:, col] = _flat(seg.sample(tk))
        return _stacked(X)


def sampler_into(trajectory: object) -> Callable[[float, np.ndarray], bool] | None:
    """``trajectory.sample_into`` when it writes what ``trajectory.sample`` returns, else None.

    The library's trajectories (:class:`ExponentialApproach`, :class:`PointToPoint`, :class:`Hold`,
    :class:`TrajectorySequence`) have it; a subclass that overrides ``sample`` (but not ``sample_into``) does not,
    nor does any other trajectory. The returned function writes the sample at ``t`` [s] flat into a float64
    (24,) buffer (position [m], rotation row-major, twist [m/s, rad/s], acceleration [m/s^2, rad/s^2];
    world-aligned, linear then angular) and returns True, or returns False having written nothing (call
    ``sample`` then).
    """
    cls = type(trajectory)
    for owner in (_Interpolated, Hold, TrajectorySequence):
        if issubclass(cls, owner):
            if cls.sample is owner.sample and cls.sample_into is owner.sample_into:
                return trajectory.sample_into  # type: ignore[attr-defined]
            return None
    return None


def sampler_many(trajectory: object) -> Callable[[np.ndarray], Reference] | None:
    """``trajectory.sample_many`` when it returns what ``trajectory.sample`` does at each time, else None.

    As :func:`sampler_into`: the library's trajectories have it, a subclass that overrides ``sample`` (or, for
    :class:`ExponentialApproach` and :class:`PointToPoint`, the per-time profile ``_profile``) without its
    stacked counterpart does not, nor does any other trajectory. The returned function takes times [s] (T,) and
    returns a :class:`Reference` of stacked arrays (positions (T, 3) [m], rotations (T, 3, 3), twists (T, 6),
    accelerations (T, 6)), equal to the per-time samples to round-off.
    """
    cls = type(trajectory)
    for owner in (_Interpolated, Hold, TrajectorySequence):
        if issubclass(cls, owner):
            if cls.sample is not owner.sample or cls.sample_many is not owner.sample_many:
                return None
            if owner is _Interpolated and _defined_in(cls, "_profile") is not _defined_in(cls, "_profiles"):
                return None
            return trajectory.sample_many  # type: ignore[attr-defined]
    return None


def _defined_in(cls: type, name: str) -> type | None:
    """The class of ``cls``'s MRO that defines attribute ``name``."""
    return next((c for c in cls.__mro__ if name in vars(c)), None)


def _stacked(X: np.ndarray) -> Reference:
    """Stacked samples in the flat layout (24, T) as a :class:`Reference` of C-contiguous arrays, time on axis 0.

    The layout: position, rotation (row-major), twist, acceleration.
    """
    T = X.shape[1]
    Y = np.ascontiguousarray(X.T)
    return Reference(
        np.ascontiguousarray(Y[:, :3]),
        np.ascontiguousarray(Y[:, 3:12]).reshape(T, 3, 3),
        np.ascontiguousarray(Y[:, 12:18]),
        np.ascontiguousarray(Y[:, 18:]),
    )


def _flat(ref: Reference) -> np.ndarray:
    """A sample in the flat layout (24,): position, rotation (row-major), twist, acceleration."""
    return np.concatenate(
        [np.ravel(ref.position), np.ravel(ref.rotation), np.ravel(ref.twist), np.ravel(ref.acceleration)]
    )


# ---------------------------------------------------------------------------------------------------------------
# Grasp constraints (25)
# ---------------------------------------------------------------------------------------------------------------


def sample_poses(trajectory: Trajectory, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The reference's poses at ``times`` [s]: positions (T, 3) [m] and rotations (T, 3, 3).

    All at once when the trajectory has a stacked sampler (:func:`sampler_many`: the library's trajectories; equal
    to the per-time samples to round-off), else one ``sample`` per time.
    """
    t = np.asarray(times, dtype=float).reshape(-1)
    many = sampler_many(trajectory)
    if many is not None:
        ref = many(t)
        return ref.position, ref.rotation
    pos, rot = np.zeros((t.shape[0], 3)), np.zeros((t.shape[0], 3, 3))
    for k, tk in enumerate(t.tolist()):
        r = trajectory.sample(tk)
        pos[k] = r.position
        rot[k] = r.rotation
    return pos, rot


def ee_offset(grasp: Grasp) -> pin.SE3:
    """The EE frame's nominal placement in the object CoM frame implied by the grasp (25).

    Rigid and pivot: the grasp frame. Compliant: the grasp frame translated by the spring's free length
    (expressed in the grasp frame).
    """
    if grasp.kind == "compliant":
        return grasp.placement * pin.SE3(np.eye(3), np.asarray(grasp.free_length, dtype=float))
    return grasp.placement


def rigid_transport(ref: Reference, offset: pin.SE3) -> Reference:
    """The reference of a frame fixed at ``offset`` (in the moving frame) on a frame following ``ref``.

    Rigid-body kinematics: v_i = v + omega x r, a_i = a + alpha x r + omega x (omega x r), omega_i = omega,
    alpha_i = alpha, with r = R offset.translation in the world.
    """
    R = ref.rotation
    r = R @ offset.translation
    w = ref.twist[3:]
    al = ref.acceleration[3:]
    Kw = pin.skew(w)
    twist = ref.twist.copy()
    twist[:3] += Kw @ r
    acc = ref.acceleration.copy()
    acc[:3] += (pin.skew(al) + Kw @ Kw) @ r
    return Reference(ref.position + r, R @ offset.rotation, twist, acc)


def ee_reference(object_ref: Reference, grasp: Grasp) -> Reference:
    """EE reference of ``grasp`` from the object's reference (grasp constraint (25), with derivatives)."""
    return rigid_transport(object_ref, ee_offset(grasp))


def ee_references(object_ref: Reference, grasps: Sequence[Grasp]) -> list[Reference]:
    """:func:`ee_reference` for every grasp."""
    return [ee_reference(object_ref, g) for g in grasps]
