"""The object level shared by MIC and OIC: models, estimator and the required EE wrenches F_e,req (20).

.. math::
    \\ddot x_{cmd} = \\ddot x_{des} + M_{des}^{-1}(k_d \\dot e + k_p e + \\hat F_c), \\qquad
    F_{e,req} = G^\\# \\{M \\ddot x_{cmd} + F_\\omega - (\\hat F_c + F_o)\\} + (1 - G^\\# G) F_{int}

:class:`ObjectLevelController` holds the controller's models (arms, object, grasp map, estimator, internal-force
solver); :meth:`ObjectLevelController.object_level` refreshes them at a measurement and returns everything the
object level computed at that tick as one :class:`ObjectTick`, from which :class:`controllers.mic.MIC` and
:class:`controllers.oic.OIC` each derive their EE laws.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

from controllers.base import (
    ImpedanceGains,
    InternalForceRequest,
    InternalForceSolver,
    MinimumNormSolver,
    PostureTask,
    as_internal_force,
    checked_output,
    make_slots,
    trajectory_check,
)
from mic_pin.core.arm import Arm
from mic_pin.core.control import ControlOutput, Measurement
from mic_pin.core.estimation import ContactForceEstimator, make_estimator
from mic_pin.core.grasp import Grasp
from mic_pin.core.grasp_matrix import GraspMap, GraspMatrix
from mic_pin.core.measurement_check import CheckedMeasurement, MeasurementChecker
from mic_pin.core.payload import Coordinates, ObjectError, ObjectModel, ObjectTask, Payload
from mic_pin.core.trajectory import Reference, Trajectory, is_kernel_ready
from mic_pin.core.wrenches import shift_wrench, wrench_sum_at
from mic_pin.exceptions import InvalidInputError, ShapeError

__all__ = ["ObjectLevelController", "ObjectTick", "checked_reference", "solver_snapshot", "with_solver_events"]


def checked_reference(ref: Reference) -> Reference:
    """A trajectory sample with float arrays of the exact shapes ((3,), (3, 3), (6,), (6,)).

    ``ref`` itself when it has them (one type comparison for a sample of :mod:`mic_pin.core.trajectory`'s own
    trajectories, :func:`~mic_pin.core.trajectory.is_kernel_ready`; else a few attribute reads), else converted.

    Raises:
        ShapeError: a field of the wrong size.
    """
    if is_kernel_ready(ref):
        return ref
    try:
        if (
            ref.position.shape == (3,)
            and ref.rotation.shape == (3, 3)
            and ref.twist.shape == (6,)
            and ref.acceleration.shape == (6,)
        ):
            return ref
    except AttributeError:  # not arrays (lists, tuples)
        pass
    out = []
    for name, value, shape in zip(Reference._fields, ref, ((3,), (3, 3), (6,), (6,))):
        arr = np.ascontiguousarray(value, dtype=float)
        if arr.shape != shape:
            raise ShapeError(f"trajectory.sample(t).{name}", shape, tuple(arr.shape))
        out.append(arr)
    return Reference(*out)


class ObjectTick(NamedTuple):
    """Everything the object level computed at one tick (:meth:`ObjectLevelController.object_level`).

    Wrenches are (f, n) [N, N m], world-aligned; every array is this tick's own.

    Attributes:
        ref: The object reference sample.
        err: The object error, model coordinates.
        gm: The grasp matrix at the measured pose.
        Fc: F_c_hat (A.5), model coordinates.
        xdd_cmd: The commanded object acceleration (A.2), model coordinates.
        f_e: F_e,req as stacked grasp components, or None when the minimum-norm fast path skipped them.
        W_req: (n, 6) the required wrenches at the grasp points.
        Q_f: (n, 6) the same at the EE origins.
        P_ee: (n, 3) the EE origins in the world [m].
        W_meas: (n, 6) the measured wrist wrenches (on the object, at the EE origins).
        w_meas: Their total at the CoM (6,).
        r_ee: (n, 3) the EE origins relative to the CoM [m].
        H_ee: (n, 4, 4) the EE placements (homogeneous).
    """

    ref: Reference
    err: ObjectError
    gm: GraspMatrix
    Fc: np.ndarray
    xdd_cmd: np.ndarray
    f_e: np.ndarray | None
    W_req: np.ndarray
    Q_f: np.ndarray
    P_ee: np.ndarray
    W_meas: np.ndarray
    w_meas: np.ndarray
    r_ee: np.ndarray
    H_ee: np.ndarray


class ObjectLevelController:
    """Shared object-level machinery of MIC and OIC (object model, grasp map, estimator, F_e,req).

    Args:
        arms: The controller's arm models, one per arm (index = ``Grasp.arm``).
        payload: The object as the controller believes it (may be wrong on purpose).
        grasps: One grasp per arm.
        trajectory: Object reference, ``sample(t) -> Reference``.
        gains: Object impedance (M_des, k_d, k_p) on the object task rows (6 full, 3 planar).
        task: Object task, ``"full"`` or ``"planar"``.
        coordinates: ``"angular"`` (default) or ``"euler"`` object orientation coordinates.
        estimator: Contact-force estimator (instance or name, see :func:`mic_pin.core.estimation.make_estimator`);
            None: (A.3) low-passed with :data:`mic_pin.core.estimation.DEFAULT_FILTER_TIME_CONSTANT` (MIC).
        gravity: Gravity [m/s^2] for the object's weight in F_o.
        external_wrench: Further known constant object wrench at the CoM (world) in F_o.
        weights: Task weighting W of G# (18).
        internal_force: F_int: None, a constant stacked vector, or ``f(t)``.
        internal_force_solver: Maps the required object wrench to F_e (default: :class:`MinimumNormSolver`).
        posture: Null-space posture task(s) for redundant arms.
        diagnostics: Also record ``F_e_req`` (stacked grasp components), ``Q_f{i}`` and ``internal_force`` (norm of
            the internal part of the measured wrist wrenches at the grasp points [N, N m]); a few us a tick.
            The errors, the command and F_c_hat are always recorded.
        max_time_step: Largest accepted step between successive measurement times [s] (the clock rule of
            :mod:`mic_pin.core.measurement_check`; ``math.inf`` disables the bound).

    Every tick is a transaction (:meth:`compute`): the measurement is checked first
    (:class:`~mic_pin.core.measurement_check.MeasurementChecker`), and a tick that raises leaves the estimator and
    the last accepted time as they were, so later ticks equal those of a twin that never saw it.

    Raises:
        NotPositiveDefiniteError: gains violate (32) (from :class:`ImpedanceGains`).
        InvalidInputError: inconsistent arms, grasps, tasks or inputs.
    """

    name = "object_level"

    def __init__(
        self,
        arms: Sequence[Arm],
        payload: Payload,
        grasps: Sequence[Grasp],
        trajectory: Trajectory,
        gains: ImpedanceGains,
        *,
        task: ObjectTask = "full",
        coordinates: Coordinates = "angular",
        estimator: str | ContactForceEstimator | None = None,
        gravity: Any = (0.0, 0.0, -9.81),
        external_wrench: Any = None,
        weights: Any = None,
        internal_force: np.ndarray | Callable[[float], Any] | None = None,
        internal_force_solver: InternalForceSolver | None = None,
        posture: PostureTask | Sequence[PostureTask | None] | None = None,
        diagnostics: bool = True,
        max_time_step: float = 1.0,
    ) -> None:
        if not isinstance(gains, ImpedanceGains):
            raise InvalidInputError("gains must be an ImpedanceGains", name="gains", value=gains)
        self.arms = list(arms)
        self.slots, self.grasps = make_slots(self.arms, grasps, gains, task, posture)
        self.gains = gains
        self.object_model = ObjectModel(
            payload, coordinates=coordinates, task=task, gravity=gravity, external_wrench=external_wrench
        )
        self.grasp_map = GraspMap(self.grasps, task=task, weights=weights)
        self.trajectory = trajectory_check(trajectory)
        self.estimator = make_estimator(estimator)
        self.internal_force_solver: InternalForceSolver = internal_force_solver or MinimumNormSolver()
        self._f_int = as_internal_force(internal_force, self.grasp_map.k)
        #: whether an F_int input was given
        self.internal_force_given = internal_force is not None
        self._Minv, self._Kd, self._Kp = gains.matrices()
        self._K3 = np.hstack([self._Kd, self._Kp, self._Minv])  # [M^-1 k_d, M^-1 k_p, M^-1]
        self._euler = coordinates == "euler"
        self.n = len(self.arms)
        self.diagnostics = bool(diagnostics)
        self._compliant = np.array([i for i, g in enumerate(self.grasps) if g.kind == "compliant"], dtype=np.intp)
        self.checker = MeasurementChecker(
            [a.nq for a in self.arms], [a.nv for a in self.arms], max_time_step=max_time_step
        )
        #: the compiled tick's arm update and packing (a :class:`controllers.native.ArmPacker`; None on the Python path)
        self.arm_packer: Any = None

    def reset(self) -> None:
        """Forget the estimator's histories and the last accepted time."""
        self.estimator.reset()
        self.checker.reset()

    def compute(self, measurement: Measurement) -> ControlOutput:
        """Joint torques for this tick, as a transaction: check, compute, then commit.

        Raises:
            InvalidInputError: the measurement breaks its contract (:mod:`mic_pin.core.measurement_check`: shapes,
                types, finiteness, the object rotation, the clock); nothing changed.
            ControllerError: the output would not be finite; nothing changed.
            SingularityError: Euler coordinates at a singular attitude, or a rank-deficient grasp.
        """
        cm = self.checker.check(measurement, finite=not self.defers_finite_check())
        est = self.estimator
        state = est.snapshot()
        solver_state = solver_snapshot(self.internal_force_solver)
        try:
            out = self.tick(cm, measurement)
        except BaseException:
            est.restore(state)
            if solver_state is not None:
                self.internal_force_solver.restore(solver_state)  # type: ignore[attr-defined]
            raise
        self.checker.accept(cm.t)
        return with_solver_events(out, self.internal_force_solver)

    def compiled_lane(
        self, measurement: Measurement, tick: Callable[[CheckedMeasurement, Measurement], ControlOutput]
    ) -> ControlOutput:
        """:meth:`compute`'s transaction around a compiled ``tick(cm, measurement)``, its indirections inlined.

        The hot path of MIC's and OIC's compiled ticks: the measurement checked without its finiteness scan (the
        compiled tick checks the measured values from its output) and the arms updated into the kernel's input by
        the controller's ``arm_packer`` (:meth:`controllers.native.ArmPacker.check_and_pack`: ``tick`` does not
        pack again), the estimator's and the solver's state restored when ``tick`` raises, the clock committed when
        it returns.
        """
        cm = self.arm_packer.check_and_pack(self.checker, measurement)
        est = self.estimator
        state = est.snapshot()
        solver = self.internal_force_solver
        solver_state = solver_snapshot(solver)
        try:
            out = tick(cm, measurement)
        except BaseException:
            est.restore(state)
            if solver_state is not None:
                solver.restore(solver_state)  # type: ignore[attr-defined]
            raise
        self.checker.last_time = cm.t
        return with_solver_events(out, solver)

    def defers_finite_check(self) -> bool:
        """Whether :meth:`tick` checks the finiteness of the measured values itself (from its output)."""
        return False

    def tick(self, cm: CheckedMeasurement, measurement: Measurement) -> ControlOutput:
        """This tick's law on a checked measurement (``measurement`` is the raw one, for estimators and solvers)."""
        raise NotImplementedError

    def internal_force_input(self, t: float) -> np.ndarray | None:
        """F_int at time t (stacked grasp components), or None without an F_int input."""
        return self._f_int(t)

    # ------------------------------------------------------------------------------------------------------------
    def object_level(self, cm: CheckedMeasurement, meas: Measurement) -> ObjectTick:
        """Update every model at the checked measurement and compute the object-level law (20).

        ``meas`` (the raw measurement) is what the estimator and the internal-force solver are handed.
        Hot path (one call per control tick): small products use ``ndarray.dot`` (a fraction of the call overhead
        of ``@`` on arrays this small) and every array that leaves the tick is a fresh one.
        """
        t = cm.t
        obj = self.object_model
        pose = cm.object_pose
        obj.update(pose, cm.object_twist)
        arms = self.arms
        for arm, q, v in zip(arms, cm.q, cm.v):
            arm.update(q, v, check_finite=False)  # checked
        ref = checked_reference(self.trajectory.sample(t))
        err = obj.error(ref.position, ref.rotation, ref.twist, ref.acceleration)
        gm = self.grasp_map.update(pose, obj.S if self._euler else None)
        Hee = np.array([a.kinematics.placement for a in arms])  # (n, 4, 4) EE placements
        P_ee = Hee[:, :3, 3]
        r_ee = P_ee - obj.position
        W_meas = np.array(cm.wrist_wrenches)  # (n, 6): checked
        w_meas = wrench_sum_at(W_meas, P_ee, obj.position)  # the measured wrenches' total at the CoM
        Fc = self.estimator.estimate(t, obj, w_meas, err.xdd_des, meas)
        xdd_cmd = self._K3.dot(np.concatenate((err.e_dot, err.e, Fc)))  # (A.2)
        xdd_cmd += err.xdd_des
        wrench = obj.M.dot(xdd_cmd)
        wrench += obj.F_omega
        wrench -= obj.F_o
        wrench -= Fc
        f_int = self._f_int(t)
        solver = self.internal_force_solver
        f_e: np.ndarray | None = None
        if f_int is None and type(solver) is MinimumNormSolver:
            W_req = gm.solve_world(wrench)  # fast path: world wrenches at the grasp points
        else:
            f_e = np.asarray(
                solver.solve(
                    InternalForceRequest(
                        wrench=wrench, grasp=gm, f_int=f_int, arms=self.arms, object_model=obj, measurement=meas
                    )
                ),
                dtype=float,
            )
            W_req = gm.from_components(f_e)
        self.estimator.observe_command(xdd_cmd)
        # grasp points -> EE origins. Rigid and pivot grasps hold the EE origin on the grasp point (up to the
        # plant's constraint drift), so only compliant grasps are shifted.
        Q_f = W_req
        if self._compliant.size:
            c = self._compliant
            Q_f = W_req.copy()
            Q_f[c] = shift_wrench(W_req[c], gm.levers[c], r_ee[c])
        return ObjectTick(ref, err, gm, Fc, xdd_cmd, f_e, W_req, Q_f, P_ee, W_meas, w_meas, r_ee, Hee)

    def internal_force(self, tick: ObjectTick) -> float:
        """Norm of the internal (null-space) part of the measured EE wrenches (moved to the grasp points) [N, N m]."""
        c = self._compliant
        if not c.size:
            return tick.gm.internal_norm_masked(tick.W_meas)
        W = tick.W_meas.copy()
        W[c] = shift_wrench(W[c], tick.r_ee[c], tick.gm.levers[c])
        return tick.gm.internal_norm_masked(W)  # a pivot passes no torque: none is internal

    def measured_internal_force(self, cm: CheckedMeasurement, r_ee: np.ndarray) -> float:
        """:meth:`internal_force` of a checked measurement, for a compiled tick that leaves it to Python [N, N m].

        A planar task in Euler coordinates: the measured wrist wrenches (a compliant grasp's moved to its grasp
        point) through the grasp matrix with S at the measured pose, as the Python path evaluates it (the object
        model holds this tick's S).

        Args:
            cm: The tick's checked measurement.
            r_ee: (n, 3) the EE origins relative to the CoM [m] (the compiled tick's scratch ``R_EE``: the same
                differences as the Python path's).
        """
        gm = self.grasp_map.update(cm.object_pose, self.object_model.S if self._euler else None)
        W = np.array(cm.wrist_wrenches)
        c = self._compliant
        if c.size:
            W[c] = shift_wrench(W[c], r_ee[c], gm.levers[c])
        return gm.internal_norm_masked(W)

    def diagnose_grasps(self, tick: ObjectTick, diag: dict[str, np.ndarray]) -> None:
        """Add ``F_e_req`` and ``internal_force`` to ``diag`` (with ``diagnostics=True``)."""
        if self.diagnostics:
            diag["F_e_req"] = tick.gm.to_components(tick.W_req) if tick.f_e is None else tick.f_e
            diag["internal_force"] = np.array([self.internal_force(tick)])

    def finite_output(
        self, cm: CheckedMeasurement, ref: Reference | None, tau: list[np.ndarray], diag: dict[str, np.ndarray]
    ) -> ControlOutput:
        """The output, or ControllerError naming the cause when a torque or a diagnostic is not finite."""
        return checked_output(self.name, cm, ref, tau, diag)


def solver_snapshot(solver: Any) -> Any:
    """The internal-force solver's state before a tick (None when it keeps none: no ``snapshot`` method)."""
    snap = getattr(solver, "snapshot", None)
    return None if snap is None else snap()


def with_solver_events(out: ControlOutput, solver: Any) -> ControlOutput:
    """``out`` with the solver's run-time events of this tick (e.g. ``qp_fallback``) appended to its events."""
    pop = getattr(solver, "pop_events", None)
    if pop is None:
        return out
    events = pop()
    if events:
        out.events = (*out.events, *events)
    return out
