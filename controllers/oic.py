"""Object Impedance Control (OIC, Schneider and Cannon), as the paper describes it (Sect. 2, Appendix B (B.6)-(B.7)).

The impedance is imposed at the object level only, by feedforward: the commanded object acceleration (A.2)

.. math:: \\ddot x_{cmd} = \\ddot x_{des} + M_{des}^{-1}(k_d \\dot e + k_p e + \\hat F_c)

gives the required EE wrenches F_e = G#(M x_dd_cmd + F_omega - F_o - F_c_hat) (+ internal forces), and each arm
realises, by its own computed torque, the EE acceleration that keeps the grasp under that object acceleration
(the rigid-body image of x_dd_cmd at its grasp, from the *measured* object state) plus its share of the wrench:

.. math::
    a_i = a_{cmd} + \\alpha_{cmd} \\times r_i + \\omega \\times (\\omega \\times r_i), \\qquad
    \\tau_i = J_i^T(\\Lambda_i a_i + \\tilde C_i + F_{e}^{(i)}) + N_i \\tau_0 .

There is no EE position or velocity feedback (the (B.7a) structure: every member is accelerated at x_dd_cmd).
The paper pairs OIC with the desired- or commanded-acceleration estimators (A.2); the default here is the
commanded one, low-passed (:data:`mic_pin.core.estimation.DEFAULT_FILTER_TIME_CONSTANT`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from controllers import fast_path
from controllers.base import ImpedanceGains, MinimumNormSolver, PostureTask, task_torque
from controllers.object_level import ObjectLevelController
from mic_pin.core.arm import Arm
from mic_pin.core.control import ControlOutput, Measurement
from mic_pin.core.estimation import ContactForceEstimator, make_estimator
from mic_pin.core.grasp import Grasp
from mic_pin.core.measurement_check import CheckedMeasurement
from mic_pin.core.payload import Payload
from mic_pin.core.trajectory import Trajectory

__all__ = ["OIC"]


class OIC(ObjectLevelController):
    """Object Impedance Control: object-level impedance by feedforward, no EE feedback.

    Arguments as :class:`controllers.object_level.ObjectLevelController`; ``estimator`` defaults to
    ``"commanded"``, low-passed (:func:`mic_pin.core.estimation.make_estimator`). ``jit``: use the compiled tick
    where it applies (see Backends).

    Diagnostics: ``e``, ``e_dot``, ``xdd_cmd``, ``F_c_hat``, ``ee_acc_cmd{i}``, and (``diagnostics=True``)
    ``F_e_req``, ``internal_force``.

    Backends (as :class:`controllers.mic.MIC`'s): with ``jit=True`` (default), ``MIC_PIN_JIT`` not ``0`` and a layout
    MIC's compiled tick covers (:func:`controllers.mic_layout.kernel_support`; angular or Euler object coordinates,
    Euler's coordinate maps by :func:`controllers.mic_kernel.mic_euler_state`) the law after the Pinocchio calls runs
    in one numba kernel (:mod:`controllers.oic_kernel`), or, with an internal-force solver other than the
    minimum-norm one (the friction-cone QP, say), an F_int input or a planar task in Euler coordinates, in two
    compiled halves with the solver called between them (as MIC's); otherwise the Python path, the reference.
    :attr:`backend` (``"numba"`` or ``"python"``) and :attr:`backend_reason` say which and why. Both paths check the
    measurement by the same checker and make the tick a transaction (a rejected tick changes no state; a singular
    Euler attitude is handed to the Python path, which raises SingularityError).
    """

    name = "oic"

    def __init__(
        self,
        arms: Sequence[Arm],
        payload: Payload,
        grasps: Sequence[Grasp],
        trajectory: Trajectory,
        gains: ImpedanceGains,
        *,
        estimator: str | ContactForceEstimator | None = None,
        posture: PostureTask | Sequence[PostureTask | None] | None = None,
        jit: bool = True,
        **kwargs: Any,
    ) -> None:
        super().__init__(
            arms,
            payload,
            grasps,
            trajectory,
            gains,
            estimator=make_estimator(estimator, default="commanded"),
            posture=posture,
            **kwargs,
        )
        self.jit = bool(jit)
        #: the compiled tick's buffer layout (None on the Python path)
        self.kernel_layout: Any = None
        self._kernel_fn: Any = None
        self._manifold_postures: tuple[int, ...] = ()
        self._kernel_halves: tuple[Any, Any] = (None, None)
        self._kernel_for: tuple[Any, Any] = (None, None)
        # the compiled tick's scratch, kept across ticks, and the object state it evaluates in place there (as MIC's)
        self._w = self._M6 = self._F6 = self._Iw = self._w_euler = np.empty(0)
        e = np.empty(0)
        #: (rpy, rpy_dot, S, S_dot, x_dot): views of the scratch's EULER slot (fast_path.euler_state)
        self._euler_views: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] = (e, e, e, e, e)
        self._euler_planar = False
        self._euler_fn: Any = None
        self._out_size = 0  # the length of each tick's fresh output
        self._x = self._x_main = self._x_filter = np.empty(0)
        self._ref = fast_path.ReferenceSlot(np.zeros(24))  # (the compiled tick's: its slot of x)
        self._diag_slices: list[tuple[str, slice]] = []
        self._diag_names: tuple[str, ...] = ()
        self._diag_views: Any = None
        self._tau_views: Any = None
        self._at_cmd_fc = (0, 0)  # where xdd_cmd and F_c_hat are among the diagnostics' views (always recorded)
        self.backend = "python"
        self.backend_reason: str | None = fast_path.disabled_reason(self.jit)
        #: where the compiled tick comes from: ``"aot"``, ``"jit"`` (:mod:`controllers.aot`), None on the Python path
        self.kernel_build: str | None = None
        #: why ``kernel_build`` is ``"jit"`` (None otherwise)
        self.kernel_build_reason: str | None = None
        #: how the compiled tick updates the arms: ``"native"``, ``"python"`` (:mod:`controllers.native`), None on
        #: the Python path
        self.arm_update: str | None = None
        #: why ``arm_update`` is ``"python"`` (None otherwise)
        self.arm_update_reason: str | None = None
        self._pack: Any = None  # (its bound pack method)
        if self.jit:
            self._build_kernel()

    # ------------------------------------------------------------------------------------------ backend selection
    def _build_kernel(self) -> None:
        """Set up the compiled tick (:mod:`controllers.oic_kernel`) when enabled, importable and supported."""
        self.kernel_layout = None
        self.backend = "python"
        self.kernel_build = self.kernel_build_reason = self.arm_update = self.arm_update_reason = None
        self._kernel_for = (self.estimator, self.internal_force_solver)
        self.backend_reason = fast_path.disabled_reason(self.jit)
        if self.backend_reason is not None:
            return
        try:
            from controllers import aot, mic_layout, native
        except ImportError as e:  # numba missing or broken: the Python path is complete on its own
            self.backend_reason = f"numba unavailable ({e})"
            return
        frame = self.grasp_map.object_frame
        reason = mic_layout.kernel_support(self.slots, self.object_model, frame, self.estimator, euler=True)
        self.backend_reason = reason
        if reason is not None:
            return
        two_phase = type(self.internal_force_solver) is not MinimumNormSolver or self.internal_force_given
        # Euler coordinates on a planar task: distributed by the explicit G between two compiled halves, as MIC's
        self._euler_planar = self._euler and self.object_model.task == "planar"
        two_phase = two_phase or self._euler_planar
        law = fast_path.law_constants(
            self.slots, (self._Minv, self._Kd, self._Kp), object_rows=self.object_model.rows.tolist()
        )
        lay = mic_layout.KernelLayout.build(
            law, self.object_model.snapshot(), frame, self.grasp_map.k, two_phase, self._euler
        )
        self.kernel_layout = lay
        fns = aot.tick_functions()
        self._manifold_postures = fast_path.manifold_postures(self.slots)
        self._kernel_fn = fns.oic_tick
        self._kernel_halves = (fns.mic_object_tick, fns.oic_ee_tick)
        self._euler_fn = fns.mic_euler_state
        self.kernel_build, self.kernel_build_reason = fns.build, fns.reason
        self._x = np.zeros(lay.inputs.size)
        self._w = np.empty(lay.scratch.size)
        self._M6, self._F6, self._Iw = fast_path.object_state(self._w, lay, self.object_model.M)
        self._w_euler, self._euler_views = fast_path.euler_state(self._w, lay, self.object_model.dim)
        self._out_size = lay.output.size
        self._x_main = self._x[: lay.inputs["FILTER"].start]
        self._x_filter = self._x[lay.inputs["FILTER"]]
        self._ref = fast_path.ReferenceSlot(self._x[lay.inputs["REF"]])  # the object reference
        packer = native.ArmPacker(self.slots, lay.inputs, self._x, self._manifold_postures)
        self.arm_packer, self._pack = packer, packer.pack
        self.arm_update, self.arm_update_reason = packer.backend, packer.reason
        out = lay.output
        diag = [(k, out[k]) for k in ("e", "e_dot", "xdd_cmd", "F_c_hat")]
        diag += [(f"ee_acc_cmd{i}", out[f"ee_error_dot{i}"]) for i in range(self.n)]
        if self.diagnostics:
            diag += [(k, out[k]) for k in ("F_e_req", "internal_force")]
        self._diag_slices = diag
        self._diag_names = tuple(name for name, _ in diag)
        self._diag_views = fast_path.slicer([sl for _, sl in diag])  # out -> views of this tick's output
        self._tau_views = fast_path.slicer(lay.tau_slices)
        slices = [sl for _, sl in diag]
        self._at_cmd_fc = (slices.index(lay.xdd_cmd_slice), slices.index(out["F_c_hat"]))
        self.backend = "numba"

    def warm_up(self) -> float:
        """Compile the compiled tick now (or load it from numba's disk cache), so that the first real tick does not.

        One tick on :func:`controllers.fast_path.synthetic_measurement`, then :meth:`reset`.

        Returns:
            The time it took [s] (0.0 on the Python path, which has nothing to compile).
        """
        return fast_path.warm_up(self)

    def defers_finite_check(self) -> bool:
        """True on the compiled path, which checks the finiteness of the measured values from its output.

        (Every measured value reaches a torque or an always-recorded diagnostic, as in MIC's compiled tick.)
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
        if self.jit and (
            self.estimator is not self._kernel_for[0] or self.internal_force_solver is not self._kernel_for[1]
        ):
            self._build_kernel()  # estimator or solver replaced since the kernel was set up: check again
        if self.kernel_layout is None:
            return super().compute(measurement)
        return self.compiled_lane(measurement, self._packed_tick)

    def tick(self, cm: CheckedMeasurement, measurement: Measurement) -> ControlOutput:
        """This tick's torques (called by :meth:`compute`, which checks the measurement and makes it a transaction)."""
        if self.kernel_layout is not None:
            out = self._compiled_tick(cm, measurement)
            if out is not None:
                return out
        return self._checked_python_tick(cm, measurement)

    def _packed_tick(self, cm: CheckedMeasurement, measurement: Measurement) -> ControlOutput:
        """:meth:`tick` with the arms already in the kernel's input (:meth:`compiled_lane`)."""
        out = self._compiled_tick(cm, measurement, packed=True)
        return self._checked_python_tick(cm, measurement) if out is None else out

    def _checked_python_tick(self, cm: CheckedMeasurement, measurement: Measurement) -> ControlOutput:
        if not cm.finite:
            self.checker.finite(cm)
        return self._python_tick(cm, measurement)

    def _compiled_tick(
        self, cm: CheckedMeasurement, measurement: Measurement, packed: bool = False
    ) -> ControlOutput | None:
        """This tick by the compiled kernel; None when it must be redone on the Python path.

        One call of :func:`controllers.oic_kernel.oic_tick`, or, in a two-phase tick, MIC's compiled object level
        (:func:`controllers.mic_kernel.mic_object_tick`), the internal-force solver on ``measurement``
        (:func:`controllers.fast_path.distribute`) and :func:`controllers.oic_kernel.oic_ee_tick`; in Euler
        coordinates first :func:`controllers.mic_kernel.mic_euler_state` (None at a singular attitude, which the
        Python path raises on). ``packed``: the arms are already in the kernel's input (:meth:`compiled_lane`).
        """
        H_obj = cm.H
        tw = cm.object_twist
        obj = self.object_model
        lay = self.kernel_layout
        if not lay.euler:
            obj.set_state(H_obj[:3, 3], H_obj[:3, :3], tw, self._M6, self._F6, self._Iw)
        if not packed:
            self._pack(cm)  # the arms at the measured state, the kernel's input packed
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
        out = np.empty(self._out_size)  # this tick's own (the torques and diagnostics are views of it)
        w = self._w
        if not lay.two_phase:
            status = self._kernel_fn(H_obj, tw, xdd_hat, self._x, self.diagnostics, lay.cf, lay.ci, out, w)
        else:
            first, second = self._kernel_halves
            first(H_obj, tw, xdd_hat, self._x, lay.cf, lay.ci, out, w)
            f_e = fast_path.distribute(self, cm, measurement, w, out)
            status = second(H_obj, tw, self._x, self.diagnostics, lay.cf, lay.ci, out, w)
            if self.diagnostics:
                out[lay.fe_slice] = f_e  # the solver's own components (the kernel's equal them to round-off)
                if self._euler_planar:  # the internal force by the explicit G, as the Python path evaluates it
                    r_ee = w[lay.scratch["R_EE"]].reshape(self.n, 3)
                    out[lay.output["internal_force"]] = self.measured_internal_force(cm, r_ee)
        if status > 0:
            return None  # a task Cholesky failed: the Python path falls back to a pseudo-inverse
        taus = list(self._tau_views(out))
        views = self._diag_views(out)  # (xdd_cmd and F_c_hat among them: the views the estimator is handed)
        diag = dict(zip(self._diag_names, views))
        if status < 0 or not math.isfinite(out.dot(lay.zeros)):
            if not cm.finite:
                self.checker.finite(cm)  # raises NonFiniteError naming a non-finite input
            self.finite_output(cm, ref.reference(), taus, diag)  # raises ControllerError naming the cause
        i_cmd, i_fc = self._at_cmd_fc
        est.observe_command(views[i_cmd])
        if est.filter_time_constant > 0.0:
            est.record_filtered(cm.t, views[i_fc].copy())
        return ControlOutput(taus, diag)

    def _euler_step(self, H_obj: np.ndarray, tw: np.ndarray) -> bool:
        """Euler coordinates: the compiled coordinate maps into the scratch, adopted by the object model (as MIC's).

        After the reference is in the input. Returns False at a singular attitude (measured or reference).
        """
        lay = self.kernel_layout
        if self._euler_fn(H_obj, tw, self._x, lay.cf, lay.ci, self._w):
            return False
        self.object_model.set_state(H_obj[:3, 3], H_obj[:3, :3], tw, self._M6, self._F6, self._Iw, self._euler_views)
        return True

    def _python_tick(self, cm: CheckedMeasurement, measurement: Measurement) -> ControlOutput:
        """The tick on the Python path (the reference)."""
        tk = self.object_level(cm, measurement)
        obj = self.object_model
        acc_obj = obj.acceleration_to_twist_dot(tk.xdd_cmd)  # (a_G, alpha), world
        w = obj.twist[3:]
        Kw = pin.skew(w)
        n = self.n
        ACC = np.empty((n, 6))
        r = tk.r_ee  # keep the grasp where each EE is
        ACC[:, :3] = acc_obj[:3] + r.dot((pin.skew(acc_obj[3:]) + Kw.dot(Kw)).T)  # a + alpha x r + w x (w x r)
        ACC[:, 3:] = acc_obj[3:]
        taus = []
        diag: dict[str, np.ndarray] = {"e": tk.err.e, "e_dot": tk.err.e_dot, "xdd_cmd": tk.xdd_cmd, "F_c_hat": tk.Fc}
        for i, s in enumerate(self.slots):
            acc = ACC[i] if s.full else ACC[i][s.rows6]
            qf = tk.Q_f[i] if s.full else tk.Q_f[i][s.rows6]
            tau = task_torque(s, acc, qf)  # J^T (Lambda acc + C_tilde + Q_f) + N (C + tau_0)
            taus.append(tau)
            diag[f"ee_acc_cmd{i}"] = acc
        self.diagnose_grasps(tk, diag)
        return self.finite_output(cm, tk.ref, taus, diag)
