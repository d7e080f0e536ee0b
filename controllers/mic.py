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
import time
from typing import Any

import numpy as np
import pinocchio as pin

from controllers import fast_path
from controllers.base import MinimumNormSolver, non_finite_cause, task_torque
from controllers.object_level import (
    ObjectLevelController,
    ObjectTick,
)
from mic_pin.core.control import ControlOutput, Measurement
from mic_pin.core.measurement_check import CheckedMeasurement
from mic_pin.core.trajectory import Reference
from mic_pin.exceptions import ControllerError, InvalidInputError

__all__ = ["MIC"]

_ALL = slice(None)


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
    compiled kernel covers (angular or Euler coordinates on a ``full`` or ``planar`` object task (Euler: the
    coordinate maps in a compiled step of their own, :func:`controllers.mic_kernel.mic_euler_state`), each arm on
    any of its task
    selections, any task weights, rigid, pivot or compliant grasps, a full-rank grasp map, an estimator that lets the
    kernel evaluate its (A.5); see :func:`controllers.mic_layout.kernel_support`)
    the whole law after the Pinocchio calls runs in one numba kernel (:mod:`controllers.mic_kernel`), or, with an
    internal-force solver other than the minimum-norm or an F_int input, in two compiled halves with the solver
    called between them. Otherwise, and with ``jit=False`` or ``MIC_PIN_JIT=0``, the Python path, the reference:
    the EE references and errors of all arms at once, then each arm's law on its task rows and its torque by
    :func:`controllers.base.task_torque` (no :math:`\\Lambda`, :math:`\\tilde C` or N formed). :attr:`backend`
    (``"numba"`` or ``"python"``) and :attr:`backend_reason` say which and why; :attr:`kernel_layout` is the
    compiled tick's :class:`~controllers.mic_layout.KernelLayout` (None on the Python path). Both paths check
    the measurement by the same :class:`~mic_pin.core.measurement_check.MeasurementChecker` before anything else
    (so they accept and reject alike), and the never-NaN guarantee is one finiteness check of the torques and
    diagnostics at the end of the tick (:class:`~mic_pin.exceptions.ControllerError` naming the cause).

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
        self._keys = [(f"ee_error{i}", f"ee_error_dot{i}", f"Q_f{i}") for i in range(self.n)]
        self._off_t = np.array([s.offset.translation for s in self.slots])
        self._off_R = np.array([s.offset.rotation for s in self.slots])
        self._rigid = ee_contact_term == "rigid_image"
        self.jit = bool(jit)
        #: the compiled tick's constants and buffer layout (None on the Python path)
        self.kernel_layout: Any = None
        self._kernel_fns: tuple[Any, Any, Any, Any] = (None, None, None, None)
        # the compiled tick's scratch, kept across ticks, and the object state it evaluates in place there (M with
        # its mass block, F_omega, I_W on the task rows: views of its slots, fast_path.object_state)
        self._w = self._M6 = self._F6 = self._Iw = self._w_euler = np.empty(0)
        self._euler_planar = False
        e = np.empty(0)
        #: (rpy, rpy_dot, S, S_dot, x_dot): views of the scratch's EULER slot
        self._euler_views: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] = (e, e, e, e, e)
        self._out_size = 0  # the length of each tick's fresh output
        self._kernel_for: tuple[Any, Any] = (None, None)
        self._manifold_postures: tuple[int, ...] = ()
        self._x = self._x_main = self._x_filter = np.empty(0)
        self._ref = fast_path.ReferenceSlot(np.zeros(24))  # (the compiled tick's: its slot of x)
        self._tau_views: Any = None
        self._pack: Any = None  # (its bound pack method)
        self._at_cmd_fc = (0, 0)  # where xdd_cmd and F_c_hat are among the diagnostics' views (always recorded)
        self._diag_views: tuple[tuple[tuple[str, ...], Any], ...] = ()
        self.backend = "python"
        self.backend_reason: str | None = "jit=False" if not self.jit else None
        #: where the compiled tick comes from: ``"aot"``, ``"jit"`` (:mod:`controllers.aot`), None on the Python path
        self.kernel_build: str | None = None
        #: why ``kernel_build`` is ``"jit"`` (None otherwise)
        self.kernel_build_reason: str | None = None
        #: how the compiled tick updates the arms: ``"native"``, ``"python"`` (:mod:`controllers.native`), None on
        #: the Python path
        self.arm_update: str | None = None
        #: why ``arm_update`` is ``"python"`` (None otherwise)
        self.arm_update_reason: str | None = None
        if self.jit:
            self._build_kernel()

    # ------------------------------------------------------------------------------------------ backend selection
    def _build_kernel(self) -> None:
        """Set up the compiled tick (:mod:`controllers.mic_kernel`) when enabled, importable and supported."""
        self.kernel_layout = None
        self.backend = "python"
        self.kernel_build = self.kernel_build_reason = self.arm_update = self.arm_update_reason = None
        self._kernel_for = (self.estimator, self.internal_force_solver)
        if os.environ.get("MIC_PIN_JIT", "1").strip().lower() in ("0", "false", "no", "off"):
            self.backend_reason = "MIC_PIN_JIT=0"
            return
        try:
            from controllers import aot, mic_layout, native
        except ImportError as e:  # numba missing or broken: the Python path is complete on its own
            self.backend_reason = f"numba unavailable ({e})"
            return
        frame = self.grasp_map.object_frame
        reason = mic_layout.kernel_support(self.slots, self.object_model, frame, self.estimator, euler=True)
        self.backend_reason = reason
        if reason is None:
            two_phase = type(self.internal_force_solver) is not MinimumNormSolver or self.internal_force_given
            # Euler coordinates on a planar task: the Python path distributes by the explicit G (grasp components at
            # the measured attitude), not by the constant object-frame map of the angular planar task: its solver
            # runs between the compiled halves, and the internal force is its grasp matrix's (measured_internal_force)
            self._euler_planar = self._euler and self.object_model.task == "planar"
            two_phase = two_phase or self._euler_planar
            self.kernel_layout = mic_layout.KernelLayout.build(
                self.kernel_constants(), self.object_model.snapshot(), frame, self.grasp_map.k, two_phase, self._euler
            )
            fns = aot.tick_functions()
            self._manifold_postures = fast_path.manifold_postures(self.slots)
            self._kernel_fns = (fns.mic_tick, fns.mic_object_tick, fns.mic_ee_tick, fns.mic_euler_state)
            self.kernel_build, self.kernel_build_reason = fns.build, fns.reason
            inputs = self.kernel_layout.inputs
            self._x = np.zeros(inputs.size)  # the per-tick input, rewritten every tick
            self._w = np.empty(self.kernel_layout.scratch.size)
            self._M6, self._F6, self._Iw = fast_path.object_state(self._w, self.kernel_layout, self.object_model.M)
            # (Euler coordinates: mic_euler_state's slot, and the object model's Euler state in it)
            self._w_euler, self._euler_views = fast_path.euler_state(self._w, self.kernel_layout, self.object_model.dim)
            self._out_size = self.kernel_layout.output.size
            self._x_main = self._x[: inputs["FILTER"].start]  # the wrenches and the arms' kinematics
            self._x_filter = self._x[inputs["FILTER"]]  # the estimate's low-pass step
            self._ref = fast_path.ReferenceSlot(self._x[inputs["REF"]])  # the object reference
            packer = native.ArmPacker(self.slots, inputs, self._x, self._manifold_postures)
            self.arm_packer, self._pack = packer, packer.pack
            self.arm_update, self.arm_update_reason = packer.backend, packer.reason
            lay = self.kernel_layout
            self._tau_views = fast_path.slicer(lay.tau_slices)  # out -> the torques, views of this tick's output
            self._diag_views = tuple(  # [diagnostics] -> (names, out -> their views), the dict's order
                (tuple(name for name, _ in d), fast_path.slicer([sl for _, sl in d]))
                for d in (lay.diag_slices, lay.diag_slices + lay.extra_slices)
            )
            slices = [sl for _, sl in lay.diag_slices]
            self._at_cmd_fc = (slices.index(lay.xdd_cmd_slice), slices.index(lay.output["F_c_hat"]))
            self.backend = "numba"

    def kernel_constants(self) -> Any:
        """This controller's law constants for the compiled tick (a :class:`controllers.mic_layout.MICConstants`).

        Meaningful on a layout the compiled tick covers (angular coordinates).
        """
        gains = (self._Minv, self._Kd, self._Kp)
        return fast_path.law_constants(self.slots, gains, self._rigid, self.object_model.rows.tolist())

    def warm_up(self) -> float:
        """Compile the compiled tick now (or load it from numba's disk cache), so that the first real tick does not.

        One tick on a synthetic measurement (each arm at its robot's ``q0`` at rest, the object at the reference's
        start, no wrenches), after which the estimator is reset (:meth:`reset`).

        Returns:
            The time it took [s] (0.0 on the Python path, which has nothing to compile).
        """
        if self.kernel_layout is None:
            return 0.0
        t0 = time.perf_counter()
        self._compute_compiled(fast_path.synthetic_measurement(self.slots, self.trajectory.sample(0.0)))
        self.reset()
        return time.perf_counter() - t0

    # ------------------------------------------------------------------------------------------ the tick
    def defers_finite_check(self) -> bool:
        """True on the compiled path, which checks the finiteness of the measured values from its output.

        Every measured value reaches the kernel's torques or its always-recorded diagnostics (F_c_hat sums every
        wrench; e, e_dot hold the pose and twist; arm i's torque its q and v), whose finiteness the tick checks
        anyway; a non-finite output then names the non-finite input (one check fewer a tick).
        """
        return self.kernel_layout is not None

    def compute(self, measurement: Measurement) -> ControlOutput:
        """Joint torques for this tick, a transaction (:meth:`ObjectLevelController.compute`).

        Raises:
            InvalidInputError: the measurement breaks its contract (:mod:`mic_pin.core.measurement_check`); nothing
                changed.
            ControllerError: the output would not be finite; nothing changed.
            SingularityError: Euler coordinates at a singular attitude, or a rank-deficient grasp.
        """
        if self.kernel_layout is None or (
            self.estimator is not self._kernel_for[0] or self.internal_force_solver is not self._kernel_for[1]
        ):
            return super().compute(measurement)
        return self.compiled_lane(measurement, self._compiled_or_python)

    def _compiled_or_python(self, cm: CheckedMeasurement, measurement: Measurement) -> ControlOutput:
        """The compiled tick, or the Python path where the kernel hands it back (a task Cholesky failure)."""
        out = self._compute_compiled(measurement, cm, packed=True)
        return self._python_tick(cm, measurement) if out is None else out

    def tick(self, cm: CheckedMeasurement, measurement: Measurement) -> ControlOutput:
        """This tick's torques (called by :meth:`compute`, which checks the measurement and makes it a transaction)."""
        if self.jit and (
            self.estimator is not self._kernel_for[0] or self.internal_force_solver is not self._kernel_for[1]
        ):
            self._build_kernel()  # estimator or solver replaced since the kernel was set up: check again
        if self.kernel_layout is not None:
            compiled = self._compute_compiled(measurement, cm)
            if compiled is not None:
                return compiled
        return self._python_tick(cm, measurement)

    def _python_tick(self, cm: CheckedMeasurement, measurement: Measurement) -> ControlOutput:
        """The tick on the Python path (the reference)."""
        if not cm.finite:
            self.checker.finite(cm)
        tk = self.object_level(cm, measurement)
        taus, diag = self._ee_level(tk)
        self.diagnose_grasps(tk, diag)
        return self.finite_output(cm, tk.ref, taus, diag)

    # ------------------------------------------------------------------------------------------ the reference law
    def _contact_acceleration(self, Fc: np.ndarray) -> np.ndarray:
        """M_des^-1 F_c_hat as a physical (a, alpha) (6,): the object's response to the contact (rigid image)."""
        obj = self.object_model
        dv = self._Minv.dot(Fc)
        if not self._euler and obj.task == "full":
            return np.asarray(dv)
        dv6 = np.zeros(6)
        dv6[obj.rows] = dv
        if self._euler:
            dv6[3:] = obj.S.dot(dv6[3:])
        return dv6

    def _ee_targets(self, tk: ObjectTick) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """Every EE's reference (25) and law (24b) up to its feedback, all arms at once, 6-D rows.

        Returns:
            ``(E, TW, BASE, Fc6)``: (n, 6) pose errors (p_des - p, log3(R_des R^T)), (n, 6) reference twists, (n, 6)
            feedforward accelerations (with the rigid image of M_des^-1 F_c_hat), and F_c_hat as a physical
            6-vector for the paper's contact term (None with the rigid image).
        """
        ref, obj, n = tk.ref, self.object_model, self.n
        R_ref, tw, acc = ref.rotation, ref.twist, ref.acceleration
        r_d = self._off_t.dot(R_ref.T)  # (n, 3) lever arms of the EE references
        Kw = pin.skew(tw[3:])
        Ka = pin.skew(acc[3:])
        Ka += Kw.dot(Kw)  # a + al x r + w x (w x r) = a + Ka r
        TW = np.empty((n, 6))
        TW[:, :3] = tw[:3] - r_d.dot(Kw)  # v + w x r (rows: r^T [w]x^T = -r^T [w]x)
        TW[:, 3:] = tw[3:]
        E = np.empty((n, 6))
        E[:, :3] = ref.position + r_d - tk.P_ee
        R_err = np.matmul(np.matmul(R_ref, self._off_R), tk.H_ee[:, :3, :3].transpose(0, 2, 1))  # R_des R_ee^T
        for i in range(n):
            E[i, 3:] = pin.log3(R_err[i])
        BASE = np.empty((n, 6))
        if self._rigid:  # Gamma_i(M_des^-1 F_c) = (dv_f + dv_n x r_e, dv_n) at the EE
            dv6 = self._contact_acceleration(tk.Fc)
            BASE[:, :3] = (acc[:3] + dv6[:3]) + r_d.dot(Ka.T) - tk.r_ee.dot(pin.skew(dv6[3:]))
            BASE[:, 3:] = acc[3:] + dv6[3:]
            return E, TW, BASE, None
        # the paper's (24b): the object's F_c_hat on the EE rows, through each EE's restricted M_des^-1
        BASE[:, :3] = acc[:3] + r_d.dot(Ka.T)
        BASE[:, 3:] = acc[3:]
        Fc6 = tk.Fc if (not self._euler and obj.task == "full") else obj.from_generalized(tk.Fc)
        return E, TW, BASE, Fc6

    def _ee_level(self, tk: ObjectTick) -> tuple[list[np.ndarray], dict[str, np.ndarray]]:
        """The EE laws (24b) and torques of every arm, on its task rows (the reference for the compiled tick)."""
        E, TW, BASE, Fc6 = self._ee_targets(tk)
        err = tk.err
        taus = []
        diag: dict[str, np.ndarray] = {"e": err.e, "e_dot": err.e_dot, "xdd_cmd": tk.xdd_cmd, "F_c_hat": tk.Fc}
        for i, s in enumerate(self.slots):
            rows = _ALL if s.full else s.rows6
            e = E[i][rows]
            ed = TW[i][rows] - s.arm.twist
            xdd = BASE[i][rows] + s.Kd.dot(ed) + s.Kp.dot(e)
            if Fc6 is not None:
                xdd = xdd + s.Minv.dot(Fc6[rows])
            qf = tk.Q_f[i][rows]
            tau = task_torque(s, xdd, qf)
            taus.append(tau)  # finiteness: checked with the diagnostics (finite_output)
            k_e, k_ed, k_qf = self._keys[i]
            diag[k_e] = e
            diag[k_ed] = ed
            if self.diagnostics:
                diag[k_qf] = qf
        return taus, diag

    # ------------------------------------------------------------------------------------------ the compiled tick
    def _compute_compiled(
        self, meas: Measurement, cm: CheckedMeasurement | None = None, packed: bool = False
    ) -> ControlOutput | None:
        """This tick by the compiled kernel; None when it must be redone on the Python path.

        (A task Cholesky failed: the Python path falls back to a pseudo-inverse.) ``meas`` is the raw measurement
        (handed to the internal-force solver), ``cm`` its check (made here when None), ``packed`` whether the
        arms are already in the kernel's input (:meth:`ObjectLevelController.compiled_lane`).
        """
        if cm is None:
            cm = self.checker.check(meas)
        H_obj = cm.H
        tw = cm.object_twist
        obj = self.object_model
        lay = self.kernel_layout
        if not lay.euler:
            obj.set_state(H_obj[:3, 3], H_obj[:3, :3], tw, self._M6, self._F6, self._Iw)
        if not packed:  # the per-tick input x (KernelLayout.inputs): the wrenches, then each arm's fields
            self._pack(cm)
        x = self._x
        ref = self._ref
        ref.write(self.trajectory, cm.t)  # the reference, into x
        if lay.euler and not self._euler_step(H_obj, tw):
            return None  # a singular attitude: the Python path raises SingularityError
        est = self.estimator
        if est.filter_time_constant > 0.0:
            fast_path.pack_filter(est, cm.t, self._x_filter)  # the estimate's low-pass step, applied in the kernel
        else:
            self._x_filter[0] = 0.0  # (pack_filter's answer without a filter: pass the raw estimate)
        if lay.euler:
            acc_des = self._w_euler[57 : 57 + obj.dim].copy()  # xdd_des (A.5)'s rows (mic_euler_state)
        else:
            acc_des = ref.acceleration.copy() if obj.task == "full" else ref.acceleration[obj.rows]  # (A.5)'s rows
        xdd_hat = est.estimate_acceleration(cm.t, obj, acc_des)
        if type(xdd_hat) is not np.ndarray or xdd_hat.dtype != np.float64 or not xdd_hat.flags.c_contiguous:
            xdd_hat = np.ascontiguousarray(xdd_hat, dtype=float)  # (the compiled tick's declared type)
        f_e: np.ndarray | None = None
        out = np.empty(self._out_size)  # this tick's own (the torques and diagnostics are views of it)
        if not lay.two_phase:
            status = self._kernel_fns[0](H_obj, tw, xdd_hat, x, self.diagnostics, lay.cf, lay.ci, out, self._w)
        else:
            status, f_e = self._two_phase(cm, meas, H_obj, tw, xdd_hat, x, out)
        if status:
            if status > 0:
                return None
            self._raise_non_finite_status(cm, ref.reference(), out, -status - 1)
        if f_e is not None:
            if self.diagnostics:
                out[lay.fe_slice] = f_e  # the solver's own components (the kernel's equal them to round-off)
            if not math.isfinite(out.dot(lay.zeros)):  # NaN iff an entry is NaN or inf (x * 0 = 0 for any finite x)
                self._raise_non_finite_output(cm, ref.reference(), out)
        names, views = self._diag_views[1 if self.diagnostics else 0]
        diag = views(out)  # (xdd_cmd and F_c_hat among them: the views the estimator is handed)
        i_cmd, i_fc = self._at_cmd_fc
        est.observe_command(diag[i_cmd])
        if est.filter_time_constant > 0.0:
            est.record_filtered(cm.t, diag[i_fc].copy())
        return ControlOutput(list(self._tau_views(out)), dict(zip(names, diag)))

    def _euler_step(self, H_obj: np.ndarray, tw: np.ndarray) -> bool:
        """Euler coordinates: the compiled coordinate maps into the scratch, adopted by the object model.

        After the reference is in the input. Returns False at a singular attitude (measured or reference).
        """
        lay = self.kernel_layout
        if self._kernel_fns[3](H_obj, tw, self._x, lay.cf, lay.ci, self._w):
            return False
        self.object_model.set_state(H_obj[:3, 3], H_obj[:3, :3], tw, self._M6, self._F6, self._Iw, self._euler_views)
        return True

    def _two_phase(
        self,
        cm: CheckedMeasurement,
        meas: Measurement,
        H_obj: np.ndarray,
        tw: np.ndarray,
        xdd_hat: np.ndarray,
        x: np.ndarray,
        out: np.ndarray,
    ) -> tuple[int, np.ndarray]:
        """Compiled object level, the internal-force solver, compiled EE level into ``out``; returns (status, F_e)."""
        lay = self.kernel_layout
        _, first, second, _ = self._kernel_fns
        w = self._w
        first(H_obj, tw, xdd_hat, x, lay.cf, lay.ci, out, w)
        f_e = fast_path.distribute(self, cm, meas, w, out)  # the solver; Q_f into the output
        status = second(H_obj, x, self.diagnostics, lay.cf, lay.ci, out, w)
        if self._euler_planar and self.diagnostics:
            r_ee = w[lay.scratch["R_EE"]].reshape(self.n, 3)
            out[lay.output["internal_force"]] = self.measured_internal_force(cm, r_ee)
        return status, f_e

    def _raise_non_finite_status(self, cm: CheckedMeasurement, ref: Reference, out: np.ndarray, i: int) -> None:
        """Raise for a kernel status -(1 + i): arm i's torque (i < n) or another output entry (i = n) not finite.

        NonFiniteError naming a non-finite input first, then ControllerError naming the torque or diagnostic
        (neither when every entry is finite).
        """
        if not cm.finite:
            self.checker.finite(cm)  # raises NonFiniteError naming a non-finite input
        if i < self.n:
            tau = out[self.kernel_layout.tau_slices[i]]
            raise ControllerError(
                f"{self.name}: non-finite joint torques for arm {i} ({non_finite_cause(cm, ref)}): {tau!r}", value=tau
            )
        self._raise_non_finite_output(cm, ref, out)  # (the one-phase kernel checked its whole output)

    def _raise_non_finite_output(self, cm: CheckedMeasurement, ref: Reference, out: np.ndarray) -> None:
        """Raise NonFiniteError naming a non-finite input, else ControllerError naming a non-finite diagnostic.

        (Neither when every entry is finite: a sum overflowed.)
        """
        if not cm.finite:
            self.checker.finite(cm)
        lay = self.kernel_layout
        for name, sl in lay.diag_slices + lay.extra_slices:
            x = out[sl]
            if not np.all(np.isfinite(x)):
                raise ControllerError(
                    f"{self.name}: non-finite diagnostic {name} ({non_finite_cause(cm, ref)}): {x!r}", value=x
                )
