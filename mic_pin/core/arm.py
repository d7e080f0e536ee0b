"""One arm's task-space dynamics state: pose, twist, Jacobian, inertia, bias, task-space inertia and bias.

:class:`Arm` wraps a :class:`~mic_pin.core.robots.Robot` (its Pinocchio model, a private ``pin.Data`` and its
end-effector frame) and a *task selection* (which rows of the EE twist are controlled). :meth:`Arm.update`
computes, once per control tick, every quantity of the paper's task-space dynamics (eq. 9b), generalised to
redundant arms in the operational-space form:

.. math::

    \\Lambda = (J H^{-1} J^T + \\lambda^2 I)^{-1}, \\qquad
    \\bar J = H^{-1} J^T \\Lambda, \\qquad
    \\tilde C = \\bar J^T C - \\Lambda \\dot J \\dot q,

    \\tau = J^T \\tilde Q + (I - J^T \\bar J^T)\\, \\tau_0 .

With these, the EE (task) acceleration under joint torque :math:`\\tau` is
:math:`\\ddot x = J \\ddot q + \\dot J \\dot q = \\Lambda^{-1} (\\bar J^T \\tau - \\tilde C)`, and for a square,
non-singular :math:`J` (and :math:`\\lambda = 0`) :math:`\\Lambda = J^{-T} H J^{-1}`, the paper's 9b.

Conventions: every task-space quantity is expressed at the EE frame origin in ``LOCAL_WORLD_ALIGNED`` axes
(world axes); twists are ``(v, ω)`` [m/s, rad/s], wrenches ``(f, n)`` [N, N m], linear first. The task
selection keeps rows of these 6-vectors:

=================== ======================== =====
task                rows of ``(v, ω)``       m
=================== ======================== =====
``full``            vx vy vz wx wy wz        6
``position``        vx vy vz                 3
``planar``          vx vy wz                 3
``planar_position`` vx vy                    2
=================== ======================== =====

Gravity is the model's (``model.gravity``, -9.81 z by default): it enters C. The paper's planar arms turn about
z, so it does nothing to them.

Example:
    >>> from mic_pin.core.robots import load_robot
    >>> arm = Arm(load_robot("ur5", with_geometry=False))
    >>> arm.update(arm.robot.q0, np.zeros(arm.nv))
    >>> arm.Lambda.shape
    (6, 6)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Literal, NamedTuple, get_args

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dpotrf as _dpotrf
from scipy.linalg.lapack import dpotrs as _dpotrs
from scipy.linalg.lapack import dsyevd as _dsyevd

from mic_pin.core.grasp import Grasp
from mic_pin.core.robots import Robot, scaled_copy
from mic_pin.exceptions import ArmTaskError, InvalidInputError, NonFiniteError, ShapeError

__all__ = ["PIVOT_RTOL", "TASK_ROWS", "Arm", "ArmKinematics", "TaskSelection", "grasp_task", "grasp_tasks"]

# what Arm.defer_update drops until the deferred update runs: every attribute that update() sets
_DEFERRED = frozenset({"q", "v", "pose", "J", "dJdq", "C", "Hinv", "kinematics_fields", "data", "_lazy"})

TaskSelection = Literal["full", "position", "planar", "planar_position"]

#: Rows of the 6-D LWA twist ``(vx, vy, vz, wx, wy, wz)`` kept by each task selection.
TASK_ROWS: dict[str, tuple[int, ...]] = {
    "full": (0, 1, 2, 3, 4, 5),
    "position": (0, 1, 2),
    "planar": (0, 1, 5),
    "planar_position": (0, 1),
}

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def grasp_task(robot: Robot, grasp: Grasp, *, planar: bool = False, arm: int | None = None) -> TaskSelection:
    """The task rows an arm controls at its grasp: what the grasp passes, checked against the arm's joints.

    A grasp that passes a torque (rigid, or compliant with a rotational stiffness) needs the full EE task
    (``"full"``: 6 rows; planar: ``"planar"``, 3 rows); a pivot (or a purely translational compliance) passes forces
    only, so the arm controls its EE position (``"position"``: 3 rows; planar: ``"planar_position"``, 2 rows) and a
    redundant arm keeps the rest for its posture. There is no reduced task: an arm with fewer joints than the rows
    its grasp needs cannot realise them.

    Args:
        robot: The arm.
        grasp: Its grasp.
        planar: The object moves in a plane (the planar selections).
        arm: The arm's index, for the error message (default ``grasp.arm``).

    Raises:
        ArmTaskError: the arm has fewer joints than the rows (names the arm, its joints and the fix).
    """
    torque = grasp.transmits_torque
    task: TaskSelection = ("planar" if planar else "full") if torque else ("planar_position" if planar else "position")
    rows = len(TASK_ROWS[task])
    i = grasp.arm if arm is None else arm
    if robot.nv < rows:
        fix = (
            f"a pivot grasp (Grasp(kind='pivot'): force only, {2 if planar else 3} position rows) or an arm with at "
            f"least {rows} joints"
            if torque
            else f"an arm with at least {rows} joints" + ("" if planar else " (or a planar scene: 2 rows)")
        )
        raise ArmTaskError(
            f"arm {i} ({robot.name}) has {robot.nv} joints but its {grasp.kind} grasp needs {rows} task rows "
            f"({task!r}): use {fix}",
            arm=i,
            robot=robot.name,
            joints=robot.nv,
            rows=rows,
        )
    return task


def grasp_tasks(robots: Sequence[Robot], grasps: Sequence[Grasp], *, planar: bool = False) -> list[TaskSelection]:
    """:func:`grasp_task` of every arm, by arm index (``grasps[k].arm`` indexes ``robots``)."""
    by_arm = {int(g.arm): g for g in grasps}
    return [grasp_task(r, by_arm[i], planar=planar, arm=i) for i, r in enumerate(robots)]


#: Cholesky pivots (squared diagonal of the factor) at or below this times the largest diagonal entry of the
#: matrix count as a failed factorisation: the task is singular up to round-off (about m eps relative), and the
#: pseudo-inverse is used instead. The compiled tick applies it too (controllers.kernel_blocks.PIVOT_RTOL).
PIVOT_RTOL = 1e-13

_new_record = tuple.__new__


class ArmKinematics(NamedTuple):
    """What one :meth:`Arm.update` computed with Pinocchio, as one record (the input of a compiled controller tick).

    Every array is this update's own (never overwritten by a later update).

    Attributes:
        placement: EE frame placement in the world, homogeneous (4, 4).
        J: Selected rows of the EE frame Jacobian, LWA, (m, nv).
        C: Nonlinear effects ``rnea(q, v, 0)`` [N m], (nv,).
        Hinv: :math:`H^{-1}`, (nv, nv).
        dJdq: :math:`\\dot J \\dot q`, selected rows, (m,).
        q: Joint configuration [rad], (nq,).
        v: Joint velocity [rad/s], (nv,).
    """

    placement: np.ndarray
    J: np.ndarray
    C: np.ndarray
    Hinv: np.ndarray
    dJdq: np.ndarray
    q: np.ndarray
    v: np.ndarray


class Arm:
    """The task-space dynamics of one arm at its latest state.

    Build once per arm (it owns a ``pin.Data``), call :meth:`update` every control tick, then read the
    attributes. Several Arms may share one Robot (each has its own data).

    Args:
        robot: The loaded arm (its model's base placement and gravity apply).
        task: Which EE twist rows are the task (see the module table).
        damping: :math:`\\lambda \\ge 0` in :math:`\\Lambda = (J H^{-1} J^T + \\lambda^2 I)^{-1}`; keeps
            :math:`\\Lambda` finite at singularities (units of the task's inverse-inertia square root).

    Attributes (after :meth:`update`):
        q: Joint configuration [rad] (copy), shape (nq,).
        v: Joint velocity [rad/s] (copy), shape (nv,).
        pose: EE frame placement in the world.
        twist: Selected rows of the EE twist, LWA, shape (m,).
        J: Selected rows of the EE frame Jacobian, LWA, shape (m, nv).
        dJdq: :math:`\\dot J \\dot q`, the classical EE acceleration at zero joint acceleration, shape (m,):
            the EE acceleration is :math:`J \\ddot q + \\dot J \\dot q`.
        H: Joint-space inertia [kg m^2], symmetric, shape (nv, nv).
        C: Nonlinear effects (Coriolis, centrifugal, gravity) ``rnea(q, v, 0)`` [N m], shape (nv,).
        Hinv: :math:`H^{-1}` from Pinocchio's sparse Cholesky, symmetric, shape (nv, nv).
        HinvJt: :math:`H^{-1} J^T`, shape (nv, m).
        Lambda: Task-space inertia, shape (m, m).
        Jbar: Dynamically consistent inverse :math:`H^{-1} J^T \\Lambda`, shape (nv, m).
        C_tilde: Task-space bias :math:`\\bar J^T C - \\Lambda \\dot J \\dot q`, shape (m,).
        cond: Condition number of the undamped :math:`J H^{-1} J^T` (2-norm); large near singularities (a lazily
            evaluated property).
        N: Torque null-space projector :math:`I - J^T \\bar J^T`, shape (nv, nv).
        kinematics: The update's Pinocchio results as one :class:`ArmKinematics` record (its fields as a plain
            tuple: ``kinematics_fields``).

    ``H``, ``Lambda``, ``Jbar``, ``C_tilde`` and ``N`` are evaluated on first access after each update (properties;
    a controller that only needs products with them uses :meth:`apply_lambda` and :attr:`HinvJt`, see
    :class:`controllers.mic.MIC`). Each is a fresh array per update: values read after one update are never
    overwritten by the next.

    Raises:
        InvalidInputError: Unknown ``task`` or a negative / non-finite ``damping``.
    """

    def __init__(self, robot: Robot, task: TaskSelection = "full", damping: float = 1e-6) -> None:
        if task not in TASK_ROWS:
            raise InvalidInputError(
                f"unknown task selection {task!r}; valid: {', '.join(get_args(TaskSelection))}", name="task", value=task
            )
        try:
            lam = float(damping)
        except (TypeError, ValueError) as e:
            raise InvalidInputError(
                f"damping must be a float >= 0, got {damping!r}", name="damping", value=damping
            ) from e
        if not np.isfinite(lam) or lam < 0.0:
            raise InvalidInputError(f"damping must be finite and >= 0, got {damping!r}", name="damping", value=damping)
        self.robot = robot
        #: the state ``(q, v)`` of a :meth:`defer_update` not run yet (None: the attributes are up to date)
        self.deferred: tuple[np.ndarray, np.ndarray] | None = None
        self.model: pin.Model = robot.model
        self.data: pin.Data = robot.model.createData()
        self.ee_frame_id: int = int(robot.ee_frame_id)
        self.task: TaskSelection = task
        self.damping: float = lam
        self.rows: np.ndarray = np.array(TASK_ROWS[task], dtype=np.intp)
        self.m: int = int(self.rows.size)
        self.nv: int = int(self.model.nv)
        self.nq: int = int(self.model.nq)
        rows = TASK_ROWS[task]
        # Row selector: None (all six rows), a slice (contiguous rows: a view, no copy) or an index array.
        self._sel: slice | np.ndarray | None
        if rows == tuple(range(6)):
            self._sel = None
        elif rows == tuple(range(len(rows))):
            self._sel = slice(0, len(rows))
        else:
            self._sel = self.rows
        self._damp2 = lam * lam
        self._eye_nv = np.eye(self.nv)
        nv, m = self.nv, self.m
        self.q = np.zeros(self.nq)
        self.v = np.zeros(self.nv)
        self.pose: pin.SE3 = pin.SE3.Identity()
        self.J = np.zeros((m, nv))
        self.dJdq = np.zeros(m)
        self.Hinv = np.zeros((nv, nv))
        self.C = np.zeros(nv)
        self._eye_m = np.eye(m)
        self._damp_eye = self._damp2 * np.eye(m)
        #: the last update's :class:`ArmKinematics` fields as a plain tuple, in the record's field order (what a
        #: compiled tick hands to numba, which types a plain tuple far faster than a named one)
        self.kinematics_fields: tuple[np.ndarray, ...] = (
            np.eye(4),
            self.J,
            self.C,
            self.Hinv,
            self.dJdq,
            self.q,
            self.v,
        )
        # Lazily evaluated products of the last update, by name (absent: not evaluated yet); update() starts a new
        # dict. "factor" is (J H^-1 J^T, its damped form, the upper Cholesky factor of that or None when it failed,
        # in which case "Lambda" already holds the eigendecomposition pseudo-inverse).
        self._lazy: dict[str, Any] = {
            "twist": np.zeros(m),
            "HinvJt": np.zeros((nv, m)),
            "H": np.zeros((nv, nv)),
            "Lambda": np.zeros((m, m)),
            "Jbar": np.zeros((nv, m)),
            "C_tilde": np.zeros(m),
            "N": np.eye(nv),
            "cond": math.nan,
            "factor": (np.full((m, m), np.nan), np.full((m, m), np.nan), None),
        }

    def __repr__(self) -> str:
        return (
            f"Arm({self.model.name!r}, ee={self.robot.ee_frame!r}, task={self.task!r}, m={self.m}, nv={self.nv}, "
            f"damping={self.damping:g})"
        )

    # ------------------------------------------------------------------ state
    @staticmethod
    def _check(value: Any, size: int, name: str, finite: bool = True) -> np.ndarray:
        """``value`` as a float vector of length ``size``, finite unless ``finite=False``."""
        arr = np.asarray(value, dtype=float)
        if arr.shape != (size,):
            arr = np.atleast_1d(arr)
            if arr.shape != (size,):
                raise ShapeError(name, (size,), tuple(arr.shape))
        if finite and not np.isfinite(arr).all():
            raise NonFiniteError(name, arr)
        return arr

    def update(self, q: Any, v: Any, *, check_finite: bool = True) -> None:
        """Move the arm to joint state ``(q, v)``: the Pinocchio calls, every other term on first access.

        One ``pin.computeAllTerms`` (forward kinematics with ``v`` and zero joint acceleration, CRBA, nonlinear
        effects, joint Jacobians), the EE frame placement, Jacobian, velocity and classical acceleration, and
        Pinocchio's sparse Cholesky of H for :math:`H^{-1}`. Everything else is evaluated on first access after the
        update: :attr:`HinvJt`, the Cholesky factorisation of the (at most 6x6) damped
        :math:`J H^{-1} J^T + \\lambda^2 I` from which :math:`\\Lambda` is solved (or applied to a vector by
        :meth:`apply_lambda`), or, should it fail (a singular task with ``damping`` 0 or round-off below it), a
        clipped eigendecomposition that gives the pseudo-inverse instead; and :attr:`cond`, :attr:`H`,
        :attr:`Lambda`, :attr:`Jbar`, :attr:`C_tilde`, :attr:`N`.

        Args:
            q: Joint configuration [rad], shape (nq,).
            v: Joint velocity [rad/s], shape (nv,).
            check_finite: Raise on NaN or inf in ``q`` or ``v`` (default). A caller that checks what it computes
                from them (the compiled MIC tick checks its torques, and then the inputs) may skip it.

        Raises:
            ShapeError: ``q`` or ``v`` has the wrong size.
            NonFiniteError: ``q`` or ``v`` holds NaN or inf (with ``check_finite``).
        """
        d = self.__dict__
        if d["deferred"] is not None:  # (a deferred state is replaced: nothing of it is computed)
            d["data"] = d.pop("_kept_data")
            d["deferred"] = None
        nq, nv = self.nq, self.nv
        q = np.array(q, dtype=float)  # fresh copies, kept as self.q / self.v
        v = np.array(v, dtype=float)
        if q.shape != (nq,):
            q = self._check(q, nq, "q", finite=False)
        if v.shape != (nv,):
            v = self._check(v, nv, "v", finite=False)
        # the Python sum of the entries is NaN or inf when an entry is; huge finite entries may overflow it too,
        # so look closer before raising (a Python float sum of a few entries is cheaper than any numpy reduction)
        if check_finite and not math.isfinite(sum(q.tolist()) + sum(v.tolist())):
            self._check(q, nq, "q")
            self._check(v, nv, "v")
        self.q = q
        self.v = v
        model, data, fid = self.model, self.data, self.ee_frame_id
        pin.computeAllTerms(model, data, q, v)
        self.pose = pin.updateFramePlacement(model, data, fid)  # returns a copy
        J = pin.getFrameJacobian(model, data, fid, _LWA)  # fresh arrays
        ac = pin.getFrameClassicalAcceleration(model, data, fid, _LWA).vector
        sel = self._sel
        if sel is not None:
            J, ac = J[sel], ac[sel]
        self.J = J
        self.dJdq = ac
        # Pinocchio 4 fills the whole symmetric M in computeAllTerms; data.nle is a view: copy it. H is copied from
        # data.M on first access (this Arm's private data is only written by update).
        self.C = data.nle.copy()  # data.nle is a view on Pinocchio's buffer
        pin.cholesky.decompose(model, data)
        self.Hinv = pin.cholesky.computeMinv(model, data)  # a fresh full symmetric array
        self.kinematics_fields = (self.pose.homogeneous, J, self.C, self.Hinv, ac, q, v)
        # the task-space products (H^-1 J^T, the Cholesky factor of J H^-1 J^T + λ² I, ...) are evaluated on first
        # use: the compiled MIC tick forms its own from J, Hinv, C and dJdq (controllers.mic_kernel)
        self._lazy = {}

    def defer_update(self, q: np.ndarray, v: np.ndarray) -> None:
        """Move the arm to ``(q, v)`` without computing anything: :meth:`update` runs on the first read of a field.

        For a caller that has computed what it needs of this state elsewhere (the controllers' native arm update,
        :mod:`controllers.native`, which writes the packed fields straight into a compiled tick's input). The
        state-dependent attributes (``q``, ``v``, :attr:`pose`, ``J``, ``dJdq``, ``C``, ``Hinv``,
        :attr:`kinematics_fields`, ``data`` and every lazily evaluated term) are dropped, and the first read of any
        of them runs ``update(q, v)`` (the same calls: the same values bit for bit). ``q`` and ``v`` are read then,
        not now: the caller keeps them holding this state until its next ``defer_update`` or ``update`` (the
        controllers hand views of their input buffer, which the next tick rewrites with the next state: while
        :attr:`deferred` still holds those views the arm needs no new deferral).

        Args:
            q: Joint configuration [rad], shape (nq,), already checked.
            v: Joint velocity [rad/s], shape (nv,), already checked.
        """
        d = self.__dict__
        if d["deferred"] is None:
            self._kept_data = d["data"]
            for name in _DEFERRED:
                del d[name]
        self.deferred = (q, v)

    if not TYPE_CHECKING:  # (a type checker sees the declared attributes only)

        def __getattr__(self, name: str) -> Any:
            """A state-dependent attribute dropped by :meth:`defer_update`: run the deferred update, then read it."""
            d = self.__dict__
            deferred = d.get("deferred")
            if deferred is None or name not in _DEFERRED:
                raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
            d["data"] = d.pop("_kept_data")
            d["deferred"] = None
            self.update(*deferred, check_finite=False)
            return d[name]

    def _factor(self) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(J H^-1 J^T, its damped form, the Cholesky factor of the latter or None) at the last update.

        When the factorisation fails, the eigendecomposition pseudo-inverse is stored as Lambda.
        """
        f = self._lazy.get("factor")
        if f is None:
            A = self.J.dot(self.HinvJt)  # J H^-1 J^T; ndarray.dot: far less call overhead than @ on small arrays
            Ad = A + self._damp_eye if self._damp2 else A  # Λ⁻¹ (dpotrf copies it)
            c, info = _dpotrf(Ad)
            # a pivot at round-off level counts as a failure too (as in the compiled tick, controllers.mic_kernel)
            if info == 0 and float(c.diagonal().min()) ** 2 > PIVOT_RTOL * float(Ad.diagonal().max()):
                f = (A, Ad, c)
            else:
                f = (A, Ad, None)
                self._lazy["Lambda"] = self._damped_inverse(A)
            self._lazy["factor"] = f
        return f

    # ------------------------------------------------------------------ lazily evaluated task-space terms
    @property
    def kinematics(self) -> ArmKinematics:
        """The last update's Pinocchio results as one :class:`ArmKinematics` record (of :attr:`kinematics_fields`)."""
        k = self._lazy.get("kinematics")
        if k is None:
            k = self._lazy["kinematics"] = _new_record(ArmKinematics, self.kinematics_fields)
        return k

    @property
    def twist(self) -> np.ndarray:
        """Selected rows of the EE twist (LWA), J v [m/s, rad/s], shape (m,); evaluated on first access."""
        t = self._lazy.get("twist")
        if t is None:
            t = self._lazy["twist"] = self.J.dot(self.v)  # the frame velocity (LWA): cheaper than getFrameVelocity
        return t

    @property
    def HinvJt(self) -> np.ndarray:
        """:math:`H^{-1} J^T`, shape (nv, m)."""
        x = self._lazy.get("HinvJt")
        if x is None:
            x = self._lazy["HinvJt"] = self.Hinv.dot(self.J.T)
        return x

    @property
    def H(self) -> np.ndarray:
        """Joint-space inertia [kg m^2] at the last update, symmetric, shape (nv, nv).

        Copied from this Arm's own ``pin.Data`` on first access after an update (only :meth:`update` writes it: do
        not run other Pinocchio algorithms on ``arm.data``).
        """
        H = self._lazy.get("H")
        if H is None:
            H = self._lazy["H"] = self.data.M.copy()
        return H

    @property
    def Lambda(self) -> np.ndarray:
        """Task-space inertia :math:`\\Lambda = (J H^{-1} J^T + \\lambda^2 I)^{-1}`, shape (m, m)."""
        L = self._lazy.get("Lambda")
        if L is None:
            c = self._factor()[2]
            L = self._lazy.get("Lambda")  # (set by the factorisation when it failed)
            if L is None:
                assert c is not None
                L = self._lazy["Lambda"] = _dpotrs(c, self._eye_m)[0]
        return L

    @property
    def Jbar(self) -> np.ndarray:
        """Dynamically consistent inverse :math:`H^{-1} J^T \\Lambda`, shape (nv, m)."""
        x = self._lazy.get("Jbar")
        if x is None:
            x = self._lazy["Jbar"] = self.HinvJt @ self.Lambda
        return x

    @property
    def C_tilde(self) -> np.ndarray:
        """Task-space bias :math:`\\bar J^T C - \\Lambda \\dot J \\dot q`, shape (m,)."""
        x = self._lazy.get("C_tilde")
        if x is None:
            x = self._lazy["C_tilde"] = self.C @ self.Jbar - self.Lambda @ self.dJdq
        return x

    @property
    def N(self) -> np.ndarray:
        """Torque null-space projector :math:`I - J^T \\bar J^T`, shape (nv, nv)."""
        x = self._lazy.get("N")
        if x is None:
            x = self._lazy["N"] = self._eye_nv - self.J.T @ self.Jbar.T
        return x

    def apply_lambda(self, y: np.ndarray) -> np.ndarray:
        """:math:`\\Lambda y` for a task vector y (m,) by the stored Cholesky factor (no Λ formed); a new array.

        ``y`` must be a float array of shape (m,) (not checked: the controllers' hot path).
        """
        c = self._factor()[2]
        if c is None:
            return np.asarray(self._lazy["Lambda"].dot(y))
        return np.asarray(_dpotrs(c, y)[0])

    def with_mass_scale(self, mass_scale: float | Sequence[float] | np.ndarray) -> Arm:
        """A new Arm (same task and damping) on a copy of this robot whose body masses and inertias are scaled.

        A controller's deliberately wrong model (see :func:`mic_pin.core.robots.scaled_copy`).

        Args:
            mass_scale: One factor > 0 for every body, or one per body (``model.njoints - 1`` values).
        """
        return Arm(scaled_copy(self.robot, mass_scale), task=self.task, damping=self.damping)

    def _damped_inverse(self, A: np.ndarray) -> np.ndarray:
        """:math:`(A + \\lambda^2 I)^{-1}` of a symmetric positive semi-definite A by eigendecomposition.

        Modes below round-off are dropped when :math:`\\lambda = 0` (a pseudo-inverse).
        """
        w, V = np.linalg.eigh(A)
        np.maximum(w, 0.0, out=w)
        d = w + self._damp2
        tiny = max(float(w[-1]), 1e-300) * 1e-14
        inv = np.where(d > tiny, 1.0 / np.maximum(d, tiny), 0.0)
        return np.asarray((V * inv) @ V.T)

    @property
    def cond(self) -> float:
        """Condition number (2-norm) of the undamped :math:`J H^{-1} J^T` at the last update.

        ``inf`` when the task is singular. Evaluated on first access after :meth:`update` (a small eigenvalue
        problem).
        """
        x = self._lazy.get("cond")
        if x is None:
            w = _dsyevd(self._factor()[0], compute_v=0)[0]  # ascending eigenvalues; LAPACK direct: ~4x faster
            x = self._lazy["cond"] = float(w[-1] / w[0]) if w[0] > 0.0 else math.inf
        return float(x)

    # ------------------------------------------------------------------ maps
    @property
    def position(self) -> np.ndarray:
        """EE frame origin in the world [m], shape (3,)."""
        return np.asarray(self.pose.translation)

    @property
    def rotation(self) -> np.ndarray:
        """EE frame orientation in the world, shape (3, 3)."""
        return np.asarray(self.pose.rotation)

    def torque(self, wrench: Any, posture: Any = None) -> np.ndarray:
        """Joint torques realising a task wrench plus a null-space posture torque.

        .. math:: \\tau = J^T F + N \\tau_0, \\qquad N = I - J^T \\bar J^T

        Args:
            wrench: Task wrench F (selected rows of ``(f, n)`` [N, N m], LWA at the EE origin), shape (m,).
            posture: Optional posture torque :math:`\\tau_0` [N m], shape (nv,); only its component that produces
                no task acceleration passes.

        Returns:
            Joint torques [N m], shape (nv,).

        Raises:
            ShapeError, NonFiniteError: bad ``wrench`` or ``posture``.
        """
        f = self._check(wrench, self.m, "wrench")
        tau = self.J.T @ f
        if posture is not None:
            t0 = self._check(posture, self.nv, "posture")
            tau += self.N @ t0
        return tau

    def task_acceleration(self, tau: Any) -> np.ndarray:
        """The task (EE) acceleration produced by joint torques ``tau``.

        .. math:: \\ddot x = \\Lambda^{-1} (\\bar J^T \\tau - \\tilde C)

        Since :math:`\\Lambda^{-1} \\bar J^T = J H^{-1}` (for any damping), this equals Pinocchio's forward dynamics
        :math:`J \\ddot q + \\dot J \\dot q`; a posture torque through :attr:`N` leaves it unchanged.

        Args:
            tau: Joint torques [N m], shape (nv,).

        Returns:
            Selected rows of the EE classical acceleration (LWA) [m/s^2, rad/s^2], shape (m,).
        """
        t = self._check(tau, self.nv, "tau")
        # Λ⁻¹ = J H⁻¹ Jᵀ + λ² I exactly (no solve; also defined where the undamped Λ is a pseudo-inverse)
        jb = self.Jbar.T  # (factors the task terms when not yet done)
        return np.asarray(self._factor()[1] @ (jb @ t - self.C_tilde))
