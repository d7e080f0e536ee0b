"""Multiple Impedance Control (MIC), the paper's eqs. (19)-(24) with (11), for n arms.

Object level (the required EE wrenches, (20)):

.. math::
    \\ddot x_{cmd} = \\ddot x_{des} + M_{des}^{-1}(k_d \\dot e + k_p e + \\hat F_c), \\qquad
    F_{e,req} = G^\\# \\{M \\ddot x_{cmd} + F_\\omega - (\\hat F_c + F_o)\\} + (1 - G^\\# G) F_{int}

EE level, arm i ((21), (24b), (11)), on the arm's task rows at its EE origin (world-aligned):

.. math::
    \\tilde Q_f = F_{e,req}^{(i)}, \\qquad
    \\tilde Q_m = \\Lambda_i M_{des}^{-1}[M_{des} \\ddot{\\tilde x}_{des} + k_d \\dot{\\tilde e} + k_p \\tilde e
    + \\hat F_c] + \\tilde C_i, \\qquad
    \\tau_i = J_i^T(\\tilde Q_m + \\tilde Q_f) + N_i \\tau_0

Choices made explicit:

- the EE impedance uses the object gains restricted to the arm's task rows. For its contact term the paper's
  literal (24b) (``ee_contact_term="object"``) is **the same contact wrench estimate F_c_hat = (f_c, n_c) at
  the object CoM**, restricted to those rows (force rows: f_c, angular rows: n_c). With rigid grasps, block-diagonal
  gains with the same ratios M_des^-1 k for the linear and angular blocks, and a contact wrench with no moment about
  the CoM, every EE's commanded acceleration is then the rigid-body image of the object's, so (26) holds for the
  object and every EE (with exact models and F_c) up to terms of second order in the errors. A contact moment n_c
  breaks that: the object's angular impedance turns it, which moves EE i by (M_rot^-1 n_c) x r_i, a term the EE's
  linear rows do not command. ``ee_contact_term="rigid_image"`` (the default) uses instead the rigid-body image
  F_c(i) = M_des,i Gamma_i(M_des^-1 F_c_hat) with Gamma_i(a, alpha) = (a + alpha x r_i, alpha), which keeps every EE
  command consistent with the object's whatever n_c (then (26) holds for EE i with F_c(i) in place of F_c).
- the EE references come from the object reference through the grasp constraints (25)
  (:func:`mic_pin.core.trajectory.ee_reference`); orientation errors are ``log3(R_des R^T)`` (EE twist coordinates),
  whatever the object coordinates.
- a pivot grasp passes forces only: Q_f has zero torque rows at the grasp point.
- F_int (stacked grasp components, in the grasp frames) enters through an :class:`InternalForceSolver`
  (default :class:`MinimumNormSolver`, the paper's (20)); the QP of :mod:`mic_pin.internal_forces` can be plugged
  in there.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin

from controllers.base import (
    ImpedanceGains,
    InternalForceRequest,
    InternalForceSolver,
    MinimumNormSolver,
    PostureTask,
    as_internal_force,
    check_measurement,
    make_slots,
    task_torque,
    trajectory_check,
)
from mic_pin.core.arm import Arm
from mic_pin.core.control import ControlOutput, Measurement
from mic_pin.core.estimation import ContactForceEstimator, make_estimator
from mic_pin.core.grasp import Grasp
from mic_pin.core.grasp_matrix import GraspMap, GraspMatrix, cross_rows
from mic_pin.core.payload import Coordinates, ObjectError, ObjectModel, ObjectTask, Payload
from mic_pin.core.trajectory import Reference, Trajectory
from mic_pin.exceptions import ControllerError, InvalidInputError, ShapeError

__all__ = ["MIC", "ObjectLevelController"]


def _wrench6(w: Any) -> np.ndarray:
    """One measured wrist wrench as a contiguous float (6,) array (ShapeError otherwise)."""
    arr = np.ascontiguousarray(w, dtype=float)
    if arr.shape != (6,):
        arr = arr.reshape(-1)
        if arr.shape != (6,):
            raise ShapeError("measurement.wrist_wrenches[i]", (6,), tuple(np.shape(w)))
    return arr


def _checked_reference(ref: Reference) -> Reference:
    """A trajectory sample with float arrays of the exact shapes ((3,), (3, 3), (6,), (6,)): ``ref`` itself when
    it has them (a few attribute reads), else converted, or ShapeError.
    """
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
        estimator: Contact-force estimator (instance or name, see :func:`mic_pin.core.estimation.make_estimator`).
        gravity: Gravity [m/s^2] for the object's weight in F_o.
        external_wrench: Further known constant object wrench at the CoM (world) in F_o.
        weights: Task weighting W of G# (18).
        internal_force: F_int: None, a constant stacked vector, or ``f(t)``.
        internal_force_solver: Maps the required object wrench to F_e (default: :class:`MinimumNormSolver`).
        posture: Null-space posture task(s) for redundant arms.
        diagnostics: Also record ``F_e_req`` (stacked grasp components), ``Q_f{i}`` and ``internal_force`` (norm of
            the internal part of the measured wrist wrenches at the grasp points [N, N m]); a few us a tick.
            The errors, the command and F_c_hat are always recorded.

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
        self._f_int_given = internal_force is not None
        self._Minv, self._Kd, self._Kp = gains.matrices()
        self._K3 = np.hstack([self._Kd, self._Kp, self._Minv])  # [M^-1 k_d, M^-1 k_p, M^-1]
        self._euler = coordinates == "euler"
        self.n = len(self.arms)
        self.diagnostics = bool(diagnostics)
        self._compliant = np.array([i for i, g in enumerate(self.grasps) if g.kind == "compliant"], dtype=np.intp)

    def reset(self) -> None:
        """Forget the estimator's histories."""
        self.estimator.reset()

    # ------------------------------------------------------------------------------------------------------------
    def _object_level(self, meas: Measurement) -> _Tick:
        """Update every model at the measurement and compute the object-level law (20).

        Hot path (one call per control tick): small products use ``ndarray.dot`` (a fraction of the call overhead
        of ``@`` on arrays this small) and every array that leaves the tick is a fresh one.
        """
        n = self.n
        if len(meas.q) != n or len(meas.v) != n or len(meas.wrist_wrenches) != n:
            check_measurement(meas, n)  # raises
        obj = self.object_model
        pose = meas.object_pose
        obj.update(pose, meas.object_twist)
        arms = self.arms
        for arm, q, v in zip(arms, meas.q, meas.v):
            arm.update(q, v)
        ref = _checked_reference(self.trajectory.sample(meas.t))
        err = obj.error(ref.position, ref.rotation, ref.twist, ref.acceleration)
        gm = self.grasp_map.update(pose, obj.S if self._euler else None)
        Hee = np.array([a._kin[0] for a in arms])  # (n, 4, 4) EE placements (Arm.update's homogeneous matrices)
        P_ee = Hee[:, :3, 3]
        r_ee = P_ee - obj.position
        try:
            W_meas = np.array(meas.wrist_wrenches, dtype=float)
            if W_meas.shape != (n, 6):
                W_meas = W_meas.reshape(n, 6)
        except ValueError as e:  # ragged or wrongly sized wrenches
            raise ShapeError("measurement.wrist_wrenches", (n, 6), tuple(np.shape(meas.wrist_wrenches[0]))) from e
        # ee_wrench_on_object(W_meas, P_ee, com): f = sum f_i, n_G = sum n_i + r_i x f_i, in Python floats (a few
        # dozen float operations cost less than the numpy calls they replace)
        fx = fy = fz = mx = my = mz = 0.0
        for (rx, ry, rz), (f0, f1, f2, n0, n1, n2) in zip(r_ee.tolist(), W_meas.tolist()):
            fx += f0
            fy += f1
            fz += f2
            mx += n0 + ry * f2 - rz * f1
            my += n1 + rz * f0 - rx * f2
            mz += n2 + rx * f1 - ry * f0
        w_meas = np.array((fx, fy, fz, mx, my, mz))
        Fc = self.estimator.estimate(meas.t, obj, w_meas, err.xdd_des, meas)
        xdd_cmd = self._K3.dot(np.concatenate((err.e_dot, err.e, Fc)))  # (A.2)
        xdd_cmd += err.xdd_des
        wrench = obj.M.dot(xdd_cmd)
        wrench += obj.F_omega
        wrench -= obj.F_o
        wrench -= Fc
        f_int = self._f_int(meas.t)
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
        # grasp points -> EE origins: n_ee = n + (p_grasp - p_ee) x f. Rigid and pivot grasps hold the EE origin on
        # the grasp point (up to the plant's constraint drift), so only compliant grasps are shifted.
        Q_f = W_req
        if self._compliant.size:
            c = self._compliant
            Q_f = W_req.copy()
            Q_f[c, 3:] += cross_rows(gm.levers[c] - r_ee[c], W_req[c, :3])
        return _Tick(ref, err, gm, Fc, xdd_cmd, f_e, W_req, Q_f, P_ee, W_meas, w_meas, r_ee, Hee)

    def _internal_force(self, tick: _Tick) -> float:
        """Norm of the internal (null-space) part of the measured EE wrenches (moved to the grasp points)."""
        c = self._compliant
        if not c.size:
            return tick.gm.internal_norm_masked(tick.W_meas)
        W = tick.W_meas.copy()
        W[c, 3:] += cross_rows(tick.r_ee[c] - tick.gm.levers[c], W[c, :3])
        return tick.gm.internal_norm_masked(W)  # a pivot passes no torque: none is internal


class _Tick(NamedTuple):
    """Everything the object level computed at one tick (shared by MIC and OIC)."""

    ref: Reference
    err: ObjectError
    gm: GraspMatrix
    Fc: np.ndarray
    xdd_cmd: np.ndarray
    f_e: np.ndarray | None  # stacked grasp components (None on the fast path until asked for)
    W_req: np.ndarray  # (n, 6) required wrenches at the grasp points, world-aligned
    Q_f: np.ndarray  # (n, 6) the same at the EE origins
    P_ee: np.ndarray  # (n, 3) EE origins in the world
    W_meas: np.ndarray  # (n, 6) measured wrist wrenches (on the object, at the EE origins, world-aligned)
    w_meas: np.ndarray  # their total at the CoM
    r_ee: np.ndarray  # (n, 3) EE origins relative to the CoM
    H_ee: np.ndarray  # (n, 4, 4) EE placements (homogeneous)


class MIC(ObjectLevelController):
    """Multiple Impedance Control: object impedance via F_e,req plus each EE's own impedance (see module doc).

    Arguments as :class:`ObjectLevelController`, plus ``ee_contact_term``: ``"rigid_image"`` (default: the
    rigid-body image of M_des^-1 F_c_hat at each EE, consistent with the object's command) or ``"object"`` (the
    paper's literal (24b): the object's F_c_hat on the EE rows). Both agree when the contact wrench has no moment
    about the CoM (the paper's examples). ``jit``: use the compiled tick where it applies (see Backends).

    Diagnostics (recorded by the simulator as ``ctrl/<name>``): ``e``, ``e_dot`` (object error, model
    coordinates), ``xdd_cmd`` (A.2), ``F_c_hat`` (model coordinates), ``ee_error{i}``, ``ee_error_dot{i}`` (arm
    task rows; orientation rows ``log3(R_des R^T)``), and with ``diagnostics=True`` (default) ``F_e_req``
    (stacked grasp components, grasp frames), ``Q_f{i}`` (arm task rows at the EE origin, world-aligned) and
    ``internal_force`` (norm of the internal part of the measured wrist wrenches [N, N m]). Every diagnostic array
    is this tick's own (never overwritten by a later tick).

    Backends (``benchmarks/bench_mic.py``, ``docs/ARCHITECTURE.md``): with ``jit=True`` (default) and a layout the
    compiled kernel covers (every arm on a ``full`` task, angular coordinates, unit task weights, rigid or pivot
    grasps, an unfiltered (A.5) estimator; see :func:`controllers.mic_kernel.kernel_support`) the whole law after
    the Pinocchio calls runs in one numba kernel (:mod:`controllers.mic_kernel`; two Pandas: about 32 us a tick,
    against about 110 us in Python), or, with an internal-force solver other than the minimum-norm or an F_int
    input, in two compiled halves with the solver called between them.
    Otherwise, and with ``jit=False`` or ``MIC_PIN_JIT=0``, the Python path: when every arm has a ``full`` task in
    angular coordinates the EE laws of all arms are evaluated together and each arm's torque by
    :func:`controllers.base.task_torque` (no :math:`\\Lambda`, :math:`\\tilde C` or N formed); other layouts take a
    per-arm path with the same law. :attr:`backend` (``"numba"`` or ``"python"``) and :attr:`backend_reason` say
    which and why. The never-NaN guarantee is one finiteness check per arm on its final torque; non-finite q or v
    raise :class:`~mic_pin.exceptions.NonFiniteError` (from :meth:`mic_pin.core.arm.Arm.update`, or after the compiled
    tick found a non-finite torque).

    Example:
        >>> ctl = MIC(
        ...     arms,
        ...     payload,
        ...     grasps,
        ...     trajectory,
        ...     ImpedanceGains(M_des, k_d, k_p),
        ...     estimator="velocity_difference",
        ...     posture=[PostureTask(r.q0) for r in robots],
        ... )
        >>> out = ctl.compute(measurement)  # out.tau: one torque vector per arm
    """

    name = "mic"

    def __init__(self, *args: Any, ee_contact_term: str = "rigid_image", jit: bool = True, **kwargs: Any) -> None:
        if ee_contact_term not in ("object", "rigid_image"):
            raise InvalidInputError(
                f"unknown ee_contact_term {ee_contact_term!r}; valid: 'object', 'rigid_image'",
                name="ee_contact_term",
                value=ee_contact_term,
            )
        super().__init__(*args, **kwargs)
        self.ee_contact_term = ee_contact_term
        self._all_full = all(s.full for s in self.slots)
        self._keys = [(f"ee_error{i}", f"ee_error_dot{i}", f"Q_f{i}") for i in range(self.n)]
        self._off_t = np.array([s.offset.translation for s in self.slots])
        self._off_R = np.array([s.offset.rotation for s in self.slots])
        # all arms on full 6-D tasks (the common case): the EE laws are evaluated for all arms at once, with the
        # error gains stacked, [e_dot, e] @ [M^-1 k_d; M^-1 k_p]^T
        self._K2 = np.vstack([self._Kd.T, self._Kp.T])
        self._fast_full = self._all_full and not self._euler and self.object_model.task == "full"
        self._rigid = ee_contact_term == "rigid_image"
        self.jit = bool(jit)
        self._kernel: Any = None
        self._kernel_fn: Any = None
        self._kernel_halves: tuple[Any, Any] = (None, None)
        self._Iw = np.zeros((3, 3))  # the object's world inertia, refreshed in place by the compiled tick
        self._kernel_for: tuple[Any, Any] = (None, None)
        self.backend = "python"
        self.backend_reason: str | None = "jit=False" if not self.jit else None
        if self.jit:
            self._build_kernel()

    def _build_kernel(self) -> None:
        """Set up the compiled tick (:mod:`controllers.mic_kernel`) when enabled, importable and supported."""
        self._kernel = None
        self.backend = "python"
        self._kernel_for = (self.estimator, self.internal_force_solver)
        if os.environ.get("MIC_PIN_JIT", "1").strip().lower() in ("0", "false", "no", "off"):
            self.backend_reason = "MIC_PIN_JIT=0"
            return
        try:
            from controllers import mic_kernel
        except ImportError as e:  # numba missing or broken: the Python path is complete on its own
            self.backend_reason = f"numba unavailable ({e})"
            return
        reason = mic_kernel.kernel_support(self)
        self.backend_reason = reason
        if reason is None:
            self._kernel = mic_kernel.MICKernel.build(self)
            self._kernel_fn = mic_kernel.mic_tick
            self._kernel_halves = (mic_kernel.mic_object_tick, mic_kernel.mic_ee_tick)
            self.backend = "numba"

    def warm_up(self) -> float:
        """Compile the compiled tick now (or load it from numba's disk cache), so that the first real tick does not
        pay for it: one tick on a synthetic measurement (each arm at its robot's ``q0`` at rest, the object at the
        reference's start, no wrenches), after which the estimator is reset (:meth:`reset`).

        Returns:
            The time it took [s] (0.0 on the Python path, which has nothing to compile). Compiling takes a few
            seconds the first time on a machine, loading the cached kernel about 0.3 s.
        """
        if self._kernel is None:
            return 0.0
        import time

        t0 = time.perf_counter()
        ref = self.trajectory.sample(0.0)
        meas = Measurement(
            t=0.0,
            q=[np.array(a.robot.q0, dtype=float) for a in self.arms],
            v=[np.zeros(a.nv) for a in self.arms],
            object_pose=pin.SE3(np.asarray(ref.rotation, dtype=float), np.asarray(ref.position, dtype=float)),
            object_twist=np.zeros(6),
            wrist_wrenches=[np.zeros(6) for _ in self.arms],
        )
        self._compute_compiled(meas)
        self.reset()
        return time.perf_counter() - t0

    def compute(self, measurement: Measurement) -> ControlOutput:
        """Joint torques for this tick.

        Raises:
            ControllerError: a non-finite torque.
            SingularityError: Euler coordinates at a singular attitude, or a rank-deficient grasp.
        """
        if self.jit and (
            self.estimator is not self._kernel_for[0] or self.internal_force_solver is not self._kernel_for[1]
        ):
            self._build_kernel()  # estimator or solver replaced since the kernel was set up: check again
        if self._kernel is not None:
            compiled = self._compute_compiled(measurement)
            if compiled is not None:
                return compiled
        tk = self._object_level(measurement)
        ref, err = tk.ref, tk.err
        n = self.n
        arms = self.arms
        # EE references from the grasp constraints (25), all arms at once
        R_ref = ref.rotation
        tw_ref, acc_ref = ref.twist, ref.acceleration
        w_d, al_d = tw_ref[3:], acc_ref[3:]
        r_d = self._off_t.dot(R_ref.T)  # (n, 3) lever arms of the EE references
        Kw = pin.skew(w_d)
        Ka = pin.skew(al_d)
        Ka += Kw.dot(Kw)  # a + al x r + w x (w x r) = a + Ka r
        rigid = self.ee_contact_term == "rigid_image"
        off_R, H_ee = self._off_R, tk.H_ee
        if self._fast_full:
            # X = [twist error, pose error] per arm (a fresh array: rows of it are this tick's diagnostics)
            X = np.empty((n, 12))
            np.subtract(tw_ref[:3], r_d.dot(Kw), out=X[:, :3])  # v + w x r  (rows: r^T [w]x^T = -r^T [w]x)
            X[:, 3:6] = w_d
            np.subtract(ref.position + r_d, tk.P_ee, out=X[:, 6:9])
            for i, a in enumerate(arms):  # twist error; orientation error log3(R_des R^T), R_des = R_ref R_off
                X[i, :6] -= a.twist
                X[i, 9:] = pin.log3(R_ref.dot(off_R[i]).dot(H_ee[i, :3, :3].T))
            XDD = X.dot(self._K2)  # each EE's commanded acceleration (24b): feedback part
            XDD[:, :3] += r_d.dot(Ka.T)
            dv = self._Minv.dot(tk.Fc)
            XDD += acc_ref
            XDD += dv  # rigid image: Gamma_i(dv) = (dv_f + dv_n x r_e, dv_n); object: M_des^-1 F_c_hat on every row
            if rigid:
                XDD[:, :3] -= tk.r_ee.dot(pin.skew(dv[3:]))
            Q_f = tk.Q_f
            taus = []
            diag: dict[str, np.ndarray] = {"e": err.e, "e_dot": err.e_dot, "xdd_cmd": tk.xdd_cmd, "F_c_hat": tk.Fc}
            for i, s in enumerate(self.slots):
                tau = task_torque(s, XDD[i], Q_f[i])
                if not math.isfinite(sum(tau.tolist())):
                    raise ControllerError(f"MIC: non-finite joint torques for arm {i}: {tau!r}", value=tau)
                taus.append(tau)
                k_e, k_ed, k_qf = self._keys[i]
                diag[k_e] = X[i, 6:]
                diag[k_ed] = X[i, :6]
                if self.diagnostics:
                    diag[k_qf] = Q_f[i]
        else:
            R_err = np.matmul(np.matmul(R_ref, off_R), H_ee[:, :3, :3].transpose(0, 2, 1))
            taus, diag = self._compute_general(tk, r_d, Kw, Ka, R_err, rigid)
        if self.diagnostics:
            diag["F_e_req"] = tk.gm.to_components(tk.W_req) if tk.f_e is None else tk.f_e
            diag["internal_force"] = np.array([self._internal_force(tk)])
        return ControlOutput(tau=taus, diagnostics=diag)

    def _compute_compiled(self, meas: Measurement) -> ControlOutput | None:
        """This tick by the compiled kernel; None when it must be redone on the Python path (a task Cholesky
        failed: the Python path falls back to a pseudo-inverse).
        """
        n = self.n
        if len(meas.q) != n or len(meas.v) != n or len(meas.wrist_wrenches) != n:
            check_measurement(meas, n)  # raises
        obj = self.object_model
        H_obj = meas.object_pose.homogeneous
        tw = meas.object_twist
        if type(tw) is not np.ndarray or tw.dtype != np.float64 or tw.shape != (6,):
            tw = np.asarray(tw, dtype=float)
            if tw.shape != (6,):
                raise ShapeError("measurement.object_twist", (6,), tuple(tw.shape))
        W = tuple(meas.wrist_wrenches)
        for w in W:
            if type(w) is not np.ndarray or w.shape != (6,) or w.dtype != np.float64:
                W = tuple(_wrench6(w) for w in W)
                break
        Iw = self._Iw
        obj.set_measured_state(H_obj, tw, Iw)
        arms = self.arms
        for arm, q, v in zip(arms, meas.q, meas.v):
            arm.update(q, v, check_finite=False)  # a NaN reaches the torques: checked below
        kin = tuple([a._kin for a in arms])  # per arm (EE placement, J, C, H^-1, dJdq, q, v)
        t = meas.t
        ref = _checked_reference(self.trajectory.sample(t))  # (the kernel reads it without bounds checks)
        est = self.estimator
        xdd_hat = est.acceleration(t, obj, ref.acceleration)
        est.last_acceleration = xdd_hat
        k = self._kernel
        if type(xdd_hat) is not np.ndarray or xdd_hat.dtype != np.float64:
            xdd_hat = np.asarray(xdd_hat, dtype=float)
        f_e: np.ndarray | None = None
        if not k.two_phase:
            out, status = self._kernel_fn(
                ref.position,
                ref.rotation,
                ref.twist,
                ref.acceleration,
                H_obj,
                tw,
                xdd_hat,
                W,
                obj._M6,
                obj._F6,
                Iw,
                kin,
                self.diagnostics,
                k.cf,
                k.ci,
            )
        else:  # compiled object level, the internal-force solver, compiled EE level
            first, second = self._kernel_halves
            out, work = first(
                ref.position,
                ref.rotation,
                ref.twist,
                ref.acceleration,
                H_obj,
                tw,
                xdd_hat,
                W,
                obj._M6,
                obj._F6,
                Iw,
                kin,
                k.cf,
                k.ci,
            )
            wrench = work[k.wrench_slice].copy()  # the required object wrench at the CoM, world-aligned
            gm = self.grasp_map.update(meas.object_pose)
            f_e = np.asarray(
                self.internal_force_solver.solve(
                    InternalForceRequest(
                        wrench=wrench, grasp=gm, f_int=self._f_int(t), arms=arms, object_model=obj, measurement=meas
                    )
                ),
                dtype=float,
            )
            out[k.q_slice] = gm.from_components(f_e).reshape(-1)  # Q_f: the wrenches at the grasp points
            status = second(
                ref.position,
                ref.rotation,
                ref.twist,
                ref.acceleration,
                H_obj,
                W,
                kin,
                self.diagnostics,
                k.cf,
                k.ci,
                out,
                work,
            )
        if status > 0:
            return None
        if status < 0:
            i = -status - 1
            arm = arms[i]
            arm._check(arm.q, arm.nq, "q")  # NonFiniteError on a non-finite joint state, as Arm.update raises
            arm._check(arm.v, arm.nv, "v")
            tau = out[k.tau_slices[i]]
            raise ControllerError(f"MIC: non-finite joint torques for arm {i}: {tau!r}", value=tau)
        est.observe_command(out[k.xdd_cmd_slice])
        diag = {name: out[sl] for name, sl in k.diag_slices}
        if self.diagnostics:
            if f_e is not None:
                out[k.fe_slice] = f_e  # the solver's own components (the kernel's equal them to round-off)
            for name, sl in k.extra_slices:
                diag[name] = out[sl]
        return ControlOutput(tau=[out[sl] for sl in k.tau_slices], diagnostics=diag)

    def _compute_general(
        self, tk: _Tick, r_d: np.ndarray, Kw: np.ndarray, Ka: np.ndarray, R_err: np.ndarray, rigid: bool
    ) -> tuple[list[np.ndarray], dict[str, np.ndarray]]:
        """The EE laws for any mix of arm tasks, object tasks and coordinates (see :meth:`compute`)."""
        ref, err, obj = tk.ref, tk.err, self.object_model
        n = self.n
        TW = np.empty((n, 6))
        TW[:, :3] = ref.twist[:3] - r_d.dot(Kw)
        TW[:, 3:] = ref.twist[3:]
        BASE = np.empty((n, 6))
        al_d = ref.acceleration[3:]
        if rigid:
            dv = self._Minv.dot(tk.Fc)
            if self._euler or obj.task != "full":
                dv6 = np.zeros(6)
                dv6[obj.rows] = dv
                if self._euler:
                    dv6[3:] = obj.S.dot(dv6[3:])
            else:
                dv6 = dv
            # a + al x r + w x (w x r), plus Gamma_i(M_des^-1 F_c) = (dv_f + dv_n x r_e, dv_n) at the EE
            BASE[:, :3] = (ref.acceleration[:3] + dv6[:3]) + r_d.dot(Ka.T) - tk.r_ee.dot(pin.skew(dv6[3:]))
            BASE[:, 3:] = al_d + dv6[3:]
        else:  # the paper's (24b): the object's F_c_hat on the EE rows, through each EE's restricted M_des^-1
            BASE[:, :3] = ref.acceleration[:3] + r_d.dot(Ka.T)
            BASE[:, 3:] = al_d
            Fc6 = tk.Fc if (not self._euler and obj.task == "full") else obj.from_generalized(tk.Fc)
        # EE errors, all arms at once (6-D; each arm keeps its task rows below)
        E = np.empty((n, 6))
        E[:, :3] = ref.position + r_d - tk.P_ee
        for i in range(n):
            E[i, 3:] = pin.log3(R_err[i])
        taus = []
        diag: dict[str, np.ndarray] = {"e": err.e, "e_dot": err.e_dot, "xdd_cmd": tk.xdd_cmd, "F_c_hat": tk.Fc}
        for i, s in enumerate(self.slots):
            arm = s.arm
            qf = tk.Q_f[i]
            if s.full:
                e = E[i]
                ed = TW[i] - arm.twist
                xdd = BASE[i] + s.Kd.dot(ed) + s.Kp.dot(e)
            else:
                r6 = s.rows6
                e = E[i][r6]
                ed = TW[i][r6] - arm.twist
                xdd = BASE[i][r6] + s.Kd.dot(ed) + s.Kp.dot(e)
                qf = qf[r6]
            if not rigid:
                xdd = xdd + s.Minv.dot(Fc6 if s.full else Fc6[s.rows6])
            tau = task_torque(s, xdd, qf)
            if not math.isfinite(sum(tau.tolist())):
                raise ControllerError(f"MIC: non-finite joint torques for arm {i}: {tau!r}", value=tau)
            taus.append(tau)
            k_e, k_ed, k_qf = self._keys[i]
            diag[k_e] = e
            diag[k_ed] = ed
            if self.diagnostics:
                diag[k_qf] = qf
        return taus, diag
