"""Per-arm impedance control: each arm its own Cartesian impedance on its EE reference, no object model.

Each EE reference comes from the object reference through the grasp constraints (25). With the measured wrist
wrench w_i (what EE i applies on the object, so the object pushes the EE with -w_i), the target is

.. math::
    M_d \\ddot{\\tilde e} + k_d \\dot{\\tilde e} + k_p \\tilde e = w_i

(the EE yields to the load it carries), realised by

.. math::
    \\tau_i = J_i^T\\left(\\Lambda_i [\\ddot{\\tilde x}_{des} + M_d^{-1}(k_d \\dot{\\tilde e} + k_p \\tilde e - w_i)]
    + \\tilde C_i + w_i\\right) + N_i \\tau_0 .

The object's inertia and weight are not compensated (the paper's Sect. 2 point): they appear as w_i and the EEs
sag by k_p^-1 w_i.

The wrist force enters the torque through (1 - Lambda_i M_d^-1) w_i: shaping the EE's apparent inertia down from the
arm's own Lambda_i to M_d is a force feedback of gain Lambda_i M_d^-1 - 1, and several arms on one rigid object
close that loop through it. Where an arm is heavier than the target (a UR10's Lambda against M_d = 5 kg,
0.5 kg m^2) the gain exceeds 1 and the loop diverges from the first tick. By default (``apparent_inertia=
"bounded"``) each arm's apparent inertia is therefore M_d raised to the arm's own where the arm's is larger, in the
M_d metric:

.. math::
    S = M_d^{-1/2} \\Lambda_i M_d^{-1/2} = V \\operatorname{diag}(s) V^T, \\qquad
    M_a^{-1} = M_d^{-1/2} V \\operatorname{diag}(1 / \\max(s, 1)) V^T M_d^{-1/2},

so the force-feedback gain (1 - Lambda_i M_a^-1, eigenvalues 1 - s / max(s, 1) in [0, 1)) never amplifies, and the
law is the exact M_d one wherever the arm is lighter than the target (k_d, k_p unchanged, so the statics, the
steady forces and the sag, are the same). ``apparent_inertia="desired"`` keeps M_d everywhere.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from controllers import fast_path
from controllers.base import (
    ImpedanceGains,
    PostureTask,
    checked_output,
    ee_errors,
    make_slots,
    task_torque,
    trajectory_check,
)
from mic_pin.core.arm import Arm
from mic_pin.core.control import ControlOutput, Measurement
from mic_pin.core.grasp import Grasp
from mic_pin.core.grasp_matrix import ObjectFrameMaps
from mic_pin.core.measurement_check import CheckedMeasurement, MeasurementChecker
from mic_pin.core.payload import TASK_ROWS, ObjectSnapshot, ObjectTask
from mic_pin.core.trajectory import Trajectory, rigid_transport
from mic_pin.exceptions import InvalidInputError

__all__ = ["PerArmImpedance"]


class PerArmImpedance:
    """Each arm's own impedance on its EE reference, with its wrist force; no object model.

    Args:
        arms: The controller's arm models.
        grasps: One grasp per arm (only the placements are used, to build the EE references (25)).
        trajectory: Object reference.
        gains: The impedance on the object task rows (6 full, 3 planar); each arm uses it restricted to its rows.
        task: ``"full"`` or ``"planar"`` (which rows the gains describe).
        use_wrist_force: Use the measured wrist wrench (default True); False gives plain Cartesian PD +
            computed torque.
        apparent_inertia: ``"bounded"`` (default): the target inertia M_d raised to the arm's own Lambda where the
            arm's is larger (see the module docstring); ``"desired"``: M_d everywhere.
        posture: Null-space posture task(s).
        max_time_step: Largest accepted step between successive measurement times [s] (the clock rule of
            :mod:`mic_pin.core.measurement_check`).
        jit: Use the compiled tick where it applies (see Backends).

    Raises:
        NotPositiveDefiniteError: gains violate (32).
        InvalidInputError: inconsistent arms and grasps.

    Diagnostics: ``ee_error{i}``, ``ee_error_dot{i}``.

    Backends (as :class:`controllers.mic.MIC`'s): with ``jit=True`` (default), ``MIC_PIN_JIT`` not ``0`` and posture
    tasks on vector-space arms, the law after the Pinocchio calls runs in one numba kernel on every arm task
    selection (:mod:`controllers.impedance_kernel`); otherwise the Python path, the reference. :attr:`backend`
    (``"numba"`` or ``"python"``) and :attr:`backend_reason` say which and why. Both paths check the measurement by
    the same checker before anything else, and commit its time only when the tick succeeds.
    """

    name = "impedance"

    def __init__(
        self,
        arms: Sequence[Arm],
        grasps: Sequence[Grasp],
        trajectory: Trajectory,
        gains: ImpedanceGains,
        *,
        task: ObjectTask = "full",
        use_wrist_force: bool = True,
        apparent_inertia: str = "bounded",
        posture: PostureTask | Sequence[PostureTask | None] | None = None,
        max_time_step: float = 1.0,
        jit: bool = True,
    ) -> None:
        if not isinstance(gains, ImpedanceGains):
            raise InvalidInputError("gains must be an ImpedanceGains", name="gains", value=gains)
        self.arms = list(arms)
        self.slots, self.grasps = make_slots(self.arms, grasps, gains, task, posture)
        self.trajectory = trajectory_check(trajectory)
        self.use_wrist_force = bool(use_wrist_force)
        if apparent_inertia not in ("bounded", "desired"):
            raise InvalidInputError(
                f"unknown apparent_inertia {apparent_inertia!r}; valid: 'bounded', 'desired'",
                name="apparent_inertia",
                value=apparent_inertia,
            )
        self.apparent_inertia = apparent_inertia
        # per arm: M_d^{-1/2} and the impedance's k_d, k_p on its rows (M_d^-1 k from the slot, times M_d)
        self._shaping = []
        for sl in self.slots:
            Md = np.linalg.inv(sl.Minv)
            Md = 0.5 * (Md + Md.T)
            ev, U = np.linalg.eigh(Md)
            self._shaping.append((U @ np.diag(ev**-0.5) @ U.T, Md @ sl.Kd, Md @ sl.Kp))
        self.n = len(self.arms)
        self.checker = MeasurementChecker(
            [a.nq for a in self.arms], [a.nv for a in self.arms], max_time_step=max_time_step
        )
        self.jit = bool(jit)
        #: the compiled tick's buffer layout (None on the Python path)
        self.kernel_layout: Any = None
        self._kernel_fn: Any = None
        self._manifold_postures: tuple[int, ...] = ()
        self._x = self._x_main = np.empty(0)
        self._ref = fast_path.ReferenceSlot(np.zeros(24))  # (the compiled tick's: its slot of x)
        self._w = np.empty(0)  # the compiled tick's scratch, kept across ticks
        self._out_size = 0  # the length of each tick's fresh output
        self._diag_slices: list[tuple[str, slice]] = []
        self._diag_names: tuple[str, ...] = ()
        self._diag_views: Any = None
        self._tau_views: Any = None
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
        #: the compiled tick's arm update and packing (a :class:`controllers.native.ArmPacker`; None on the Python path)
        self.arm_packer: Any = None
        self._pack: Any = None  # (its bound pack method)
        if self.backend_reason is None:
            self._build_kernel(gains, task)

    def _build_kernel(self, gains: ImpedanceGains, task: ObjectTask) -> None:
        """Set up the compiled tick (:mod:`controllers.impedance_kernel`) when importable and supported."""
        reason = None
        try:
            from controllers import aot, mic_layout, native
        except ImportError as e:  # numba missing or broken: the Python path is complete on its own
            reason = f"numba unavailable ({e})"
        self.backend_reason = reason
        if reason is not None:
            return
        n = self.n
        law = fast_path.law_constants(self.slots, gains.matrices(), object_rows=TASK_ROWS[task].tolist())
        nothing = ObjectSnapshot(0.0, np.zeros((3, 3)), np.zeros(6))  # no object model (unused by the kernel)
        no_grasp_map = ObjectFrameMaps(
            np.zeros((n, 3)),
            np.tile(np.eye(3), (n, 1, 1)),
            np.zeros((0, 6 * n)),
            np.zeros((6 * n, 6)),
            None,
            np.zeros((6 * n, 6 * n)),
        )
        lay = mic_layout.KernelLayout.build(law, nothing, no_grasp_map, 0, False)
        self.kernel_layout = lay
        fns = aot.tick_functions()
        self._manifold_postures = fast_path.manifold_postures(self.slots)
        self._kernel_fn = fns.impedance_tick
        self.kernel_build, self.kernel_build_reason = fns.build, fns.reason
        # per arm (M_d^{-1/2}, M_d^{1/2}) for the bounded apparent inertia (the kernel's step 3)
        self._kernel_shaping = np.zeros((n, 2, 6, 6))  # each arm's (m, m) blocks in the top-left corner
        for i, (Mh, _, _) in enumerate(self._shaping):
            m = Mh.shape[0]
            self._kernel_shaping[i, 0, :m, :m] = Mh
            self._kernel_shaping[i, 1, :m, :m] = np.linalg.inv(Mh)
        self._x = np.zeros(lay.inputs.size)
        self._x_main = self._x[: lay.inputs["FILTER"].start]  # (the filter slot stays 0: off)
        self._ref = fast_path.ReferenceSlot(self._x[lay.inputs["REF"]])  # the object reference
        self._w = np.empty(lay.scratch.size)
        self._out_size = lay.output.size
        packer = native.ArmPacker(self.slots, lay.inputs, self._x, self._manifold_postures)
        self.arm_packer, self._pack = packer, packer.pack
        self.arm_update, self.arm_update_reason = packer.backend, packer.reason
        out = lay.output
        for i in range(n):
            self._diag_slices += [(f"ee_error{i}", out[f"ee_error{i}"]), (f"ee_error_dot{i}", out[f"ee_error_dot{i}"])]
        self._diag_names = tuple(name for name, _ in self._diag_slices)
        self._diag_views = fast_path.slicer([sl for _, sl in self._diag_slices])  # out -> views of this tick's output
        self._tau_views = fast_path.slicer(lay.tau_slices)
        self.backend = "numba"

    def warm_up(self) -> float:
        """Compile the compiled tick now (or load it from numba's disk cache), so that the first real tick does not.

        One tick on :func:`controllers.fast_path.synthetic_measurement`, then :meth:`reset`.

        Returns:
            The time it took [s] (0.0 on the Python path, which has nothing to compile).
        """
        return fast_path.warm_up(self)

    def reset(self) -> None:
        """Forget the last accepted time (the law itself is stateless)."""
        self.checker.reset()

    def compute(self, measurement: Measurement) -> ControlOutput:
        """Joint torques for this tick.

        The measurement is checked first (:class:`~mic_pin.core.measurement_check.MeasurementChecker`); the time
        stamp is committed only when the tick succeeds.

        Raises:
            InvalidInputError: the measurement breaks its contract (shapes, types, finiteness, the clock).
            ControllerError: a non-finite torque or diagnostic.
        """
        fast = self.kernel_layout is not None
        # the compiled tick defers the finiteness check to its output when every measured value reaches it (the
        # wrist wrenches do only when used; the object state, unused, is checked beside the output)
        packed = fast and self.use_wrist_force
        if packed:  # (the arms packed into the kernel's input with the check: controllers.native)
            cm = self.arm_packer.check_and_pack(self.checker, measurement)
        else:
            cm = self.checker.check(measurement)
        if fast:
            compiled = self._compiled_tick(cm, packed)
            if compiled is not None:
                self.checker.accept(cm.t)
                return compiled
        if not cm.finite:
            self.checker.finite(cm)
        ref = self.trajectory.sample(cm.t)
        taus = []
        diag: dict[str, np.ndarray] = {}
        for i, (s, q, v) in enumerate(zip(self.slots, cm.q, cm.v)):
            arm = s.arm
            arm.update(q, v, check_finite=False)  # checked
            ee = rigid_transport(ref, s.offset)
            e, ed = ee_errors(s, ee.position, ee.rotation, ee.twist)
            acc = ee.acceleration if s.full else ee.acceleration[s.rows6]
            w6 = cm.wrist_wrenches[i]
            w = (w6 if s.full else w6[s.rows6]) if self.use_wrist_force else np.zeros(arm.m)
            Ma_inv = self._apparent_inverse(i) if self.use_wrist_force else None
            if Ma_inv is None:
                xdd = acc + s.Kd.dot(ed) + s.Kp.dot(e) - s.Minv.dot(w)
            else:
                _, kd, kp = self._shaping[i]
                xdd = acc + Ma_inv.dot(kd.dot(ed) + kp.dot(e) - w)
            tau = task_torque(s, xdd, w)  # J^T (Lambda xdd + C_tilde + w) + N (C + tau_0)
            taus.append(tau)
            diag[f"ee_error{i}"] = e
            diag[f"ee_error_dot{i}"] = ed
        out = checked_output("PerArmImpedance", cm, ref, taus, diag)
        self.checker.accept(cm.t)
        return out

    def _apparent_inverse(self, i: int) -> np.ndarray | None:
        """M_a^-1 of arm i at its current state (module docstring), or None where M_d itself is kept."""
        if self.apparent_inertia != "bounded":
            return None
        Mh, _, _ = self._shaping[i]
        S = Mh @ self.slots[i].arm.Lambda @ Mh
        s, V = np.linalg.eigh(0.5 * (S + S.T))
        if s[-1] <= 1.0:
            return None
        return Mh @ (V / np.maximum(s, 1.0)) @ V.T @ Mh

    def _compiled_tick(self, cm: CheckedMeasurement, packed: bool = False) -> ControlOutput | None:
        """This tick by :func:`controllers.impedance_kernel.impedance_tick`; None to redo it on the Python path.

        ``packed``: the arms are already in the kernel's input (:meth:`controllers.native.ArmPacker.check_and_pack`).
        """
        lay = self.kernel_layout
        if not packed:
            self._pack(cm)  # the arms at the measured state, the kernel's input packed
        self._ref.write(self.trajectory, cm.t)  # the reference, into x
        bounded = self.apparent_inertia == "bounded"
        out = np.empty(self._out_size)  # this tick's own (the torques and diagnostics are views of it)
        status = self._kernel_fn(
            self._x, self.use_wrist_force, lay.cf, lay.ci, self._kernel_shaping, bounded, out, self._w
        )
        if status > 0:
            return None  # a task Cholesky failed: the Python path falls back to a pseudo-inverse
        taus = list(self._tau_views(out))
        diag = dict(zip(self._diag_names, self._diag_views(out)))
        H, tw = cm.H, cm.object_twist
        unused = sum(H.ravel().tolist()) + sum(tw.tolist())  # the object state: not in the output
        if status < 0 or not math.isfinite(out.dot(lay.zeros) + 0.0 * unused):
            if not cm.finite:
                self.checker.finite(cm)  # raises NonFiniteError naming a non-finite input
            # finite inputs, a non-finite output: an overflow (wrenches near the float range), whose exact point
            # depends on the order of the operations; the readable path decides (it raises ControllerError or
            # returns its finite torques), so both paths accept and reject alike
            return None
        return ControlOutput(taus, diag)
