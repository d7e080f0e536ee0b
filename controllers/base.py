"""Shared pieces of the cooperative controllers: impedance gains, posture task, per-arm slots, internal forces.

Every controller holds its own models (one :class:`mic_pin.core.arm.Arm` per arm, and where used an
:class:`mic_pin.core.payload.ObjectModel` and a :class:`mic_pin.core.grasp_matrix.GraspMap`), reads only a
:class:`mic_pin.core.control.Measurement` and returns a :class:`mic_pin.core.control.ControlOutput`. Nothing here
imports the simulator.

Row conventions. The object task is ``"full"`` (rows x, y, z, rx, ry, rz of a 6-vector, linear first) or
``"planar"`` (x, y, rz). Each arm's task (``Arm.task``) selects a subset of those rows at its EE: ``full`` and
``position`` under a full object task, ``planar`` and ``planar_position`` under a planar one. The EE impedance
of arm i uses the object gains restricted to its rows (``M_des[rows][:, rows]`` etc.).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from mic_pin.core.arm import TASK_ROWS as ARM_TASK_ROWS
from mic_pin.core.arm import Arm
from mic_pin.core.control import ControlOutput, Measurement
from mic_pin.core.grasp import Grasp
from mic_pin.core.measurement_check import CheckedMeasurement, largest_input
from mic_pin.core.payload import TASK_ROWS as OBJECT_TASK_ROWS
from mic_pin.core.payload import ObjectTask
from mic_pin.core.trajectory import Reference, Trajectory, ee_offset
from mic_pin.exceptions import ControllerError, InvalidInputError, ShapeError
from mic_pin.internal_forces.solver import InternalForceRequest, InternalForceSolver, MinimumNormSolver
from mic_pin.validation import as_real, as_spd, as_vector

__all__ = [
    "ArmSlot",
    "ImpedanceGains",
    "InternalForceRequest",
    "InternalForceSolver",
    "MinimumNormSolver",
    "PostureTask",
    "check_measurement",
    "checked_output",
    "finite_torques",
    "make_slots",
    "non_finite_cause",
    "null_space_torque",
    "task_torque",
]

_VECTOR_JOINTS = {
    "JointModelRX",
    "JointModelRY",
    "JointModelRZ",
    "JointModelPX",
    "JointModelPY",
    "JointModelPZ",
    "JointModelRevoluteUnaligned",
    "JointModelPrismaticUnaligned",
}
_COMPATIBLE = {"full": ("full", "position"), "planar": ("planar", "planar_position")}


@dataclass(frozen=True)
class ImpedanceGains:
    """The target impedance M_des e_dd + k_d e_dot + k_p e = -F_c (14), each matrix symmetric positive definite.

    The stability condition (32) of the paper (m_des, k_d, k_p > 0; positive definite in the n-D case) is checked
    on construction. Scalars and vectors are read as diagonals of size ``dim``.

    Attributes:
        M_des: Desired inertia [kg, kg m^2] (units of the object coordinates), (dim, dim).
        k_d: Damping [N s/m, N m s/rad], (dim, dim).
        k_p: Stiffness [N/m, N m/rad], (dim, dim).
        dim: Number of task rows (6 full, 3 planar); inferred from the first matrix or vector when None.

    Raises:
        NotPositiveDefiniteError: a matrix is not symmetric positive definite (violates (32)).
        ShapeError: inconsistent sizes.
        InvalidInputError: entries that are not real numbers, or products M_des^-1 k beyond the float range.
    """

    M_des: Any
    k_d: Any
    k_p: Any
    dim: int | None = None

    def __post_init__(self) -> None:
        dim = self.dim
        if dim is None:
            for name in ("M_des", "k_d", "k_p"):
                arr = as_real(getattr(self, name), f"ImpedanceGains.{name}")
                if arr.ndim >= 1:
                    dim = int(arr.shape[0])
                    break
        if dim is None:
            raise InvalidInputError("ImpedanceGains with only scalars needs dim (6 full, 3 planar)", name="dim")
        object.__setattr__(self, "dim", dim)
        for name in ("M_des", "k_d", "k_p"):
            object.__setattr__(self, name, as_spd(getattr(self, name), dim, f"ImpedanceGains.{name}"))
        with np.errstate(over="ignore", invalid="ignore"):
            products = self.matrices()
        if not all(np.all(np.isfinite(m)) for m in products):
            raise InvalidInputError(
                "ImpedanceGains: M_des^-1, M_des^-1 k_d or M_des^-1 k_p overflows the float range",
                name="ImpedanceGains",
                value=self,
            )

    def restrict(self, idx: np.ndarray) -> ImpedanceGains:
        """The gains on a subset of rows (indices into this gain's rows)."""
        ix = np.ix_(idx, idx)
        return ImpedanceGains(self.M_des[ix], self.k_d[ix], self.k_p[ix], dim=len(idx))

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(M_des^-1, M_des^-1 k_d, M_des^-1 k_p): the products the laws use, computed once."""
        Minv = np.linalg.inv(self.M_des)
        return Minv, Minv @ self.k_d, Minv @ self.k_p


@dataclass(frozen=True)
class PostureTask:
    """A joint-space PD to q0 applied through the arm's null space: tau_0 = K_p (q0 - q) - K_d v.

    Attributes:
        q0: Posture configuration [rad] (nq,).
        kp: Stiffness [N m/rad] (scalar or (nv,)).
        kd: Damping [N m s/rad] (scalar or (nv,)).
    """

    q0: np.ndarray
    kp: float | np.ndarray = 10.0
    kd: float | np.ndarray = 2.0

    def torque(self, arm: Arm) -> np.ndarray:
        """tau_0 at the arm's current state (difference on the configuration manifold)."""
        dq = pin.difference(arm.model, arm.q, self.q0)
        return self.kp * dq - self.kd * arm.v


@dataclass
class ArmSlot:
    """One arm as a controller sees it: model, grasp, rows and restricted gains (precomputed).

    Attributes:
        arm: The controller's model of the arm.
        grasp: Its grasp on the object.
        offset: The EE's nominal placement in the object frame (grasp constraint (25)).
        rows6: The arm task's rows in 6-D indexing (linear 0-2, angular 3-5).
        obj_rows: The same rows as indices into the object task's rows.
        Minv, Kd, Kp: Restricted M_des^-1, M_des^-1 k_d, M_des^-1 k_p.
        angular: Positions of the angular rows inside the arm task rows (for orientation errors).
        posture: Optional posture task (null space).
    """

    arm: Arm
    grasp: Grasp
    offset: pin.SE3
    rows6: np.ndarray
    obj_rows: np.ndarray
    Minv: np.ndarray
    Kd: np.ndarray
    Kp: np.ndarray
    linear: np.ndarray
    angular: np.ndarray
    angular6: np.ndarray
    posture: PostureTask | None = None
    full: bool = field(default=False)
    redundant: bool = field(default=False)
    vector_space: bool = field(default=False)


def make_slots(
    arms: Sequence[Arm],
    grasps: Sequence[Grasp],
    gains: ImpedanceGains,
    task: ObjectTask,
    posture: PostureTask | Sequence[PostureTask | None] | None,
) -> tuple[list[ArmSlot], list[Grasp]]:
    """Validate arms/grasps and build the per-arm slots; returns (slots, grasps ordered by arm index).

    Raises:
        InvalidInputError: arm/grasp counts or indices disagree, an arm task incompatible with the object task,
            or a torque-transmitting grasp on an arm that does not control its orientation.
    """
    arms = list(arms)
    if not arms or not all(isinstance(a, Arm) for a in arms):
        raise InvalidInputError("arms must be a non-empty sequence of mic_pin.core.arm.Arm", name="arms", value=arms)
    by_arm = {int(g.arm): g for g in grasps}
    if len(by_arm) != len(list(grasps)) or sorted(by_arm) != list(range(len(arms))):
        raise InvalidInputError(
            f"need exactly one grasp per arm with Grasp.arm in 0..{len(arms) - 1}, got arms "
            f"{sorted(int(g.arm) for g in grasps)}",
            name="grasps",
            value=grasps,
        )
    if gains.dim != len(OBJECT_TASK_ROWS[task]):
        raise ShapeError("gains", (len(OBJECT_TASK_ROWS[task]),), (int(gains.dim or 0),))
    postures: list[PostureTask | None]
    if posture is None or isinstance(posture, PostureTask):
        postures = [posture] * len(arms)
    else:
        postures = list(posture)
        if len(postures) != len(arms):
            raise InvalidInputError("posture: one PostureTask (or None) per arm", name="posture", value=posture)
    obj6 = list(OBJECT_TASK_ROWS[task])
    Minv, Kd, Kp = gains.matrices()
    slots = []
    ordered = [by_arm[i] for i in range(len(arms))]
    for i, (arm, g) in enumerate(zip(arms, ordered)):
        if arm.task not in _COMPATIBLE[task]:
            raise InvalidInputError(
                f"arm {i} task {arm.task!r} does not fit a {task!r} object task; valid: {_COMPATIBLE[task]}",
                name="arms",
                value=arm.task,
            )
        rows6 = np.array(ARM_TASK_ROWS[arm.task], dtype=np.intp)
        if g.transmits_torque and not np.any(rows6 >= 3):
            raise InvalidInputError(
                f"arm {i} has a {g.kind} grasp that transmits torque but its task {arm.task!r} controls no "
                "orientation; use task 'full' or 'planar' (or a pivot grasp)",
                name="arms",
                value=arm.task,
            )
        obj_rows = np.array([obj6.index(r) for r in rows6], dtype=np.intp)
        ix = np.ix_(obj_rows, obj_rows)
        post = postures[i]
        if post is not None and arm.nv <= arm.m:
            post = None  # no null space
        slots.append(
            ArmSlot(
                arm=arm,
                grasp=g,
                offset=ee_offset(g),
                rows6=rows6,
                obj_rows=obj_rows,
                Minv=Minv[ix].copy(),
                Kd=Kd[ix].copy(),
                Kp=Kp[ix].copy(),
                linear=np.flatnonzero(rows6 < 3),
                angular=np.flatnonzero(rows6 >= 3),
                angular6=rows6[rows6 >= 3] - 3,
                posture=post,
                full=arm.task == "full",
                redundant=arm.nv > arm.m,
                vector_space=arm.nq == arm.nv and all(j.shortname() in _VECTOR_JOINTS for j in arm.model.joints[1:]),
            )
        )
    return slots, ordered


def null_space_torque(slot: ArmSlot, tau: np.ndarray) -> np.ndarray:
    """Add N (C + tau_0) for a redundant arm: its own bias and the posture torque, through the null space.

    The task rows only see J^T Q (N is dynamically consistent), and J^T C_tilde + N C = C - J^T Lambda dJdq, so the
    self-motion gets full gravity/Coriolis compensation instead of falling under gravity.
    """
    arm = slot.arm
    if arm.nv <= arm.m:
        return tau
    t0 = arm.C if slot.posture is None else arm.C + slot.posture.torque(arm)
    return tau + arm.N @ t0


def task_torque(slot: ArmSlot, xdd: np.ndarray, qf: np.ndarray) -> np.ndarray:
    """Joint torques realising the task acceleration ``xdd`` under the task wrench ``qf``, with the null space.

    The operational-space law :math:`\\tau = J^T(\\Lambda \\ddot x + \\tilde C + Q_f) + N (C + \\tau_0)` (the last
    term for a redundant arm only, :math:`\\tau_0` its posture torque or 0) evaluated without forming
    :math:`\\Lambda`, :math:`\\tilde C` or N, by the identities :math:`\\tilde C = \\Lambda(J H^{-1} C - \\dot J
    \\dot q)` and :math:`N = 1 - J^T \\Lambda J H^{-1}`:

    .. math::
        \\tau = C + \\tau_0 + J^T\\left(\\Lambda(\\ddot x - \\dot J \\dot q - J H^{-1} \\tau_0) + Q_f\\right)
        \\ \\text{(redundant)}, \\qquad
        \\tau = J^T\\left(\\Lambda(\\ddot x - \\dot J \\dot q + J H^{-1} C) + Q_f\\right) \\ \\text{(otherwise)}.

    Args:
        slot: The arm's slot (its Arm updated at this tick).
        xdd: Task acceleration (arm task rows, LWA at the EE origin), float (m,).
        qf: Task wrench on the arm task rows [N, N m], float (m,).

    Returns:
        Joint torques [N m], a new (nv,) array.
    """
    arm = slot.arm
    y = xdd - arm.dJdq
    if not slot.redundant:
        y += arm.C.dot(arm.HinvJt)
        z = arm.apply_lambda(y)
        z += qf
        return np.asarray(arm.J.T.dot(z))
    post = slot.posture
    if post is None:
        z = arm.apply_lambda(y)
        z += qf
        tau = arm.J.T.dot(z)
        tau += arm.C
        return np.asarray(tau)
    dq = post.q0 - arm.q if slot.vector_space else pin.difference(arm.model, arm.q, post.q0)
    t0 = post.kp * dq - post.kd * arm.v
    y -= t0.dot(arm.HinvJt)
    z = arm.apply_lambda(y)
    z += qf
    tau = arm.J.T.dot(z)
    tau += arm.C
    tau += t0
    return np.asarray(tau)


def check_measurement(meas: Measurement, n: int) -> None:
    """Raise :class:`InvalidInputError` unless the measurement has one q, v and wrist wrench per arm."""
    if len(meas.q) != n or len(meas.v) != n or len(meas.wrist_wrenches) != n:
        raise InvalidInputError(
            f"measurement must hold {n} arms' q, v and wrist wrenches, got {len(meas.q)}, {len(meas.v)}, "
            f"{len(meas.wrist_wrenches)}",
            name="measurement",
        )


def non_finite_cause(cm: CheckedMeasurement, ref: Reference | None) -> str:
    """What made a tick's output non-finite: the reference sample if it is, else the largest measured input.

    Every measured input is finite (checked), so it is a non-finite reference or an overflow.
    """
    if ref is not None and not all(np.all(np.isfinite(np.asarray(x, dtype=float))) for x in ref):
        return f"trajectory.sample({cm.t!r}) is not finite"
    return f"overflow from finite inputs, largest {largest_input(cm)}"


def checked_output(
    name: str, cm: CheckedMeasurement, ref: Reference | None, tau: list[np.ndarray], diag: dict[str, np.ndarray]
) -> ControlOutput:
    """The output, or :class:`ControllerError` naming the cause when a torque or a diagnostic is not finite.

    Args:
        name: The controller's name (for the message).
        cm: The tick's checked measurement.
        ref: The tick's reference sample (or None).
        tau: Per arm, the joint torques [N m].
        diag: The diagnostics.
    """
    tot = 0.0
    for x in tau:
        tot += sum(x.tolist())
    for x in diag.values():
        tot += sum(x.tolist())
    if not math.isfinite(tot):  # NaN / inf, or an overflowing sum: look closer
        for i, x in enumerate(tau):
            if not np.all(np.isfinite(x)):
                raise ControllerError(
                    f"{name}: non-finite joint torques for arm {i} ({non_finite_cause(cm, ref)}): {x!r}", value=x
                )
        for key, x in diag.items():
            if not np.all(np.isfinite(x)):
                raise ControllerError(
                    f"{name}: non-finite diagnostic {key} ({non_finite_cause(cm, ref)}): {x!r}", value=x
                )
    return ControlOutput(tau=tau, diagnostics=diag)


def finite_torques(tau: list[np.ndarray], name: str) -> list[np.ndarray]:
    """Return ``tau`` or raise :class:`ControllerError` when any entry is non-finite."""
    for i, t in enumerate(tau):
        if not np.all(np.isfinite(t)):
            raise ControllerError(f"{name}: non-finite joint torques for arm {i}: {t!r}", value=t)
    return tau


def ee_errors(
    slot: ArmSlot, p_des: np.ndarray, R_des: np.ndarray, twist_des: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """EE pose and velocity errors on the arm's task rows: (p_des - p, log3(R_des R^T)), twist_des - twist."""
    arm = slot.arm
    e6 = np.empty(6)
    e6[:3] = p_des - arm.pose.translation
    if slot.angular.size:
        e6[3:] = pin.log3(R_des @ arm.pose.rotation.T)
    else:
        e6[3:] = 0.0
    rows = slot.rows6
    e = e6 if slot.full else e6[rows]
    ed = (twist_des if slot.full else twist_des[rows]) - arm.twist
    return e, ed


def as_internal_force(
    value: np.ndarray | Callable[[float], Any] | None, k: int
) -> Callable[[float], np.ndarray | None]:
    """Normalise an F_int input (None, a constant (k,) vector, or ``f(t)``) to a callable of time."""
    if value is None:
        return lambda t: None
    if callable(value):
        fn = value

        def call(t: float) -> np.ndarray:
            return as_vector(fn(t), k, "internal_force(t)")

        return call
    vec = as_vector(value, k, "internal_force")
    return lambda t: vec


def trajectory_check(trajectory: object) -> Trajectory:
    """Raise unless ``trajectory`` has ``sample(t)``."""
    if not hasattr(trajectory, "sample") or not callable(trajectory.sample):
        raise InvalidInputError("trajectory must have sample(t) -> Reference", name="trajectory", value=trajectory)
    return trajectory
