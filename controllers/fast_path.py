"""What the compiled OIC and per-arm impedance ticks share on the Python side: the switch, the constants, the input.

:class:`controllers.oic.OIC` and :class:`controllers.impedance.PerArmImpedance` select their compiled tick
(:mod:`controllers.oic_kernel`, :mod:`controllers.impedance_kernel`) as :class:`controllers.mic.MIC` does: with
``jit=True`` (default), ``MIC_PIN_JIT`` not ``0`` and numba importable, on the layouts the kernel covers; otherwise
the Python path (the reference), with the reason in ``backend_reason``. Both kernels run on MIC's buffer layout
(:class:`controllers.mic_layout.KernelLayout`), whose law constants :func:`law_constants` packs from the arm slots.

Importing this module does not import numba (:func:`law_constants` does, on first call).
"""

from __future__ import annotations

import operator
import os
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from controllers.base import ArmSlot, InternalForceRequest
from controllers.object_level import checked_reference
from mic_pin.core.control import Measurement
from mic_pin.core.measurement_check import CheckedMeasurement
from mic_pin.core.trajectory import Reference, is_kernel_ready, sampler_into

__all__ = [
    "ReferenceSlot",
    "disabled_reason",
    "distribute",
    "euler_state",
    "kernel_reference",
    "law_constants",
    "manifold_postures",
    "object_state",
    "pack_filter",
    "slicer",
    "synthetic_measurement",
    "warm_up",
    "write_posture_errors",
]

_F64 = np.dtype(np.float64)


def disabled_reason(jit: bool) -> str | None:
    """Why the compiled tick is off before any layout check (``"jit=False"``, ``"MIC_PIN_JIT=0"``), else None."""
    if not jit:
        return "jit=False"
    if os.environ.get("MIC_PIN_JIT", "1").strip().lower() in ("0", "false", "no", "off"):
        return "MIC_PIN_JIT=0"
    return None


def manifold_postures(slots: Sequence[ArmSlot]) -> tuple[int, ...]:
    """The arms whose posture error the compiled tick is handed each tick (:func:`write_posture_errors`).

    Those with a posture task acting (a redundant arm) on a configuration space that is not a vector space (a
    continuous joint, ``nq > nv``): their error is ``pin.difference(model, q, q0)``, which the kernel (it forms
    ``q0 - q``) does not evaluate.
    """
    return tuple(i for i, s in enumerate(slots) if s.redundant and s.posture is not None and not s.vector_space)


def write_posture_errors(
    slots: Sequence[ArmSlot], arms: Sequence[int], qs: Sequence[np.ndarray], x: np.ndarray, inputs: Any
) -> None:
    """Write the posture error of each arm of ``arms`` (:func:`manifold_postures`) into its ``Q`` slot of ``x``.

    The kernel evaluates arm i's posture error as ``q0 - q`` on the first nv entries of its q0 constant and its
    ``Q`` input; for these arms the constant is packed as zeros (:func:`law_constants`) and the input as
    ``-pin.difference(model, q, q0)`` (then zeros), so it gets ``0 - (-dq) = dq`` exactly: the Python path's
    error (:func:`controllers.base.null_space_torque`).

    Args:
        slots: The controller's arm slots.
        arms: The arms to write.
        qs: Each arm's checked configuration [rad].
        x: The kernel's per-tick input.
        inputs: Its layout (:attr:`controllers.mic_layout.KernelLayout.inputs`).
    """
    for i in arms:
        s = slots[i]
        post = s.posture
        assert post is not None  # (manifold_postures)
        dq = pin.difference(s.arm.model, qs[i], post.q0)
        sl = inputs[f"Q{i}"]
        x[sl] = 0.0
        x[sl.start : sl.start + s.arm.nv] = -dq


def law_constants(
    slots: Sequence[ArmSlot],
    gains: tuple[np.ndarray, np.ndarray, np.ndarray],
    rigid_image: bool = False,
    object_rows: Sequence[int] = (0, 1, 2, 3, 4, 5),
) -> Any:
    """A :class:`controllers.mic_layout.MICConstants` for these arms and gains.

    Per arm its EE offset, posture, damping, task rows and the gains restricted to them.

    Args:
        slots: The controller's arm slots.
        gains: (M_des^-1, M_des^-1 k_d, M_des^-1 k_p) on the object task rows, each (mo, mo).
        rigid_image: MIC's contact-term flag (off for OIC and per-arm impedance).
        object_rows: The object task rows (indices into the 6-D rows; all six by default).
    """
    from controllers.mic_layout import ArmConstants, MICConstants

    arms = []
    for s in slots:
        a = s.arm
        post = s.posture if s.redundant else None
        posture = None
        if post is not None:
            q0 = np.asarray(post.q0, dtype=float).reshape(a.nq)
            posture = (
                q0 if s.vector_space else np.zeros(a.nq),  # (else the error comes in x: write_posture_errors)
                np.broadcast_to(np.asarray(post.kp, dtype=float), (a.nv,)),
                np.broadcast_to(np.asarray(post.kd, dtype=float), (a.nv,)),
            )
        rows = tuple(int(r) for r in s.rows6)
        on_rows = (s.Minv, s.Kd, s.Kp)
        torque = bool(s.grasp.transmits_torque)
        compliant = s.grasp.kind == "compliant"
        d2 = a.damping * a.damping
        arms.append(ArmConstants(a.nq, a.nv, d2, s.redundant, posture, compliant, rows, on_rows, torque))
    Minv, Kd, Kp = gains
    off_t = np.array([s.offset.translation for s in slots])
    off_R = np.array([s.offset.rotation for s in slots])
    orows = tuple(int(r) for r in object_rows)
    return MICConstants(Minv, Kd, Kp, off_t, off_R, bool(rigid_image), tuple(arms), orows)


def object_state(scratch: np.ndarray, layout: Any, M: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Views of a compiled tick's scratch slots that hold the object state the tick evaluates in place.

    ``(M (mo, mo), F_omega (mo,), I_W (3, 3))`` of the slots ``M``, ``F``, ``IW`` of
    :attr:`controllers.mic_layout.KernelLayout.scratch` (C-contiguous float64: what
    :meth:`mic_pin.core.payload.ObjectModel.set_state` adopts each tick). M is set to ``M`` (its mass block stays, the
    tick rewrites the inertia block), F_omega and I_W to zero.

    Args:
        scratch: The controller's scratch (``layout.scratch.size``), kept across ticks.
        layout: Its :class:`controllers.mic_layout.KernelLayout`.
        M: The object model's mass matrix on its mo task rows [kg, kg m^2], (mo, mo).
    """
    mo = M.shape[0]
    slots = layout.scratch
    M_view = scratch[slots["M"]][: mo * mo].reshape(mo, mo)
    M_view[...] = M
    F_view = scratch[slots["F"]][:mo]
    F_view[...] = 0.0
    Iw_view = scratch[slots["IW"]].reshape(3, 3)
    Iw_view[...] = 0.0
    return M_view, F_view, Iw_view


def euler_state(
    scratch: np.ndarray, layout: Any, dim: int
) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """Views of a compiled tick's scratch slot ``EULER`` (:func:`controllers.mic_kernel.mic_euler_state` writes it).

    Returns:
        ``(slot, (rpy (3,), rpy_dot (3,), S (3, 3), S_dot (3, 3), x_dot (dim,)))``: the whole slot (its xdd_des on
        the task rows at ``57:57 + dim``), and the Euler state :meth:`mic_pin.core.payload.ObjectModel.set_state`
        adopts each tick (``euler=``) [rad, rad/s, -, 1/s, m/s and rad/s].

    Args:
        scratch: The controller's scratch (``layout.scratch.size``), kept across ticks.
        layout: Its :class:`controllers.mic_layout.KernelLayout`.
        dim: The object task's number of rows.
    """
    we = scratch[layout.scratch["EULER"]]
    return we, (we[36:39], we[39:42], we[18:27].reshape(3, 3), we[42:51].reshape(3, 3), we[51 : 51 + dim])


def slicer(slices: Sequence[slice]) -> Callable[[np.ndarray], tuple[np.ndarray, ...]]:
    """``f(out) -> tuple(out[s] for s in slices)`` in one C-level call (an ``operator.itemgetter``) for any count.

    A compiled tick's output is a fresh array each tick; its torques and diagnostics are views of it, made by this.
    """
    sl = tuple(slices)
    if len(sl) >= 2:
        return operator.itemgetter(*sl)
    if len(sl) == 1:
        only = sl[0]
        return lambda out: (out[only],)
    return lambda out: ()


def kernel_reference(ref: Reference) -> Reference:
    """A trajectory sample as C-contiguous float64 arrays of the exact shapes (what the compiled ticks are typed for).

    ``ref`` itself when it is one already (a transposed rotation, say, is copied: a Fortran-ordered or integer array
    would make numba compile another specialization of the tick); a sample of :mod:`mic_pin.core.trajectory`'s own
    trajectories is one by construction (:func:`~mic_pin.core.trajectory.is_kernel_ready`: one type comparison).

    Raises:
        ShapeError: a field of the wrong size (:func:`controllers.object_level.checked_reference`).
    """
    if is_kernel_ready(ref):
        return ref
    ref = checked_reference(ref)
    if all(x.dtype == _F64 and x.flags.c_contiguous for x in ref):
        return ref
    return Reference(*(np.ascontiguousarray(x, dtype=float) for x in ref))


class ReferenceSlot:
    """The object reference of a compiled tick, written into the ``REF`` slot of its input (24 floats).

    :meth:`write` samples the trajectory straight into the slot where it can
    (:func:`mic_pin.core.trajectory.sampler_into`: the library's trajectories, bit for bit their ``sample``), and
    otherwise copies its checked ``sample`` (:func:`kernel_reference`) there.

    Args:
        buf: The slot, a view of the input (C-contiguous float64, (24,)).
    """

    def __init__(self, buf: np.ndarray) -> None:
        self.buf = buf
        #: the slot's acceleration [m/s^2, rad/s^2] (a view)
        self.acceleration = buf[18:]
        self._for: Any = None
        self._into: Callable[[float, np.ndarray], bool] | None = None

    def write(self, trajectory: Any, t: float) -> None:
        """Write ``trajectory``'s reference at ``t`` [s] into the slot.

        Raises:
            InvalidInputError: a sample of the wrong shapes or types (:func:`checked_reference`).
        """
        if trajectory is not self._for:
            self._for, self._into = trajectory, sampler_into(trajectory)
        into = self._into
        if into is None or not into(t, self.buf):
            ref = kernel_reference(trajectory.sample(t))
            b = self.buf
            b[:3] = ref.position
            b[3:12] = ref.rotation.ravel()
            b[12:18] = ref.twist
            b[18:] = ref.acceleration

    def reference(self) -> Reference:
        """The slot's reference as a :class:`~mic_pin.core.trajectory.Reference` of fresh arrays."""
        b = self.buf.copy()
        return Reference(b[:3], b[3:12].reshape(3, 3), b[12:18], b[18:])


def synthetic_measurement(slots: Sequence[ArmSlot], reference: Reference) -> Measurement:
    """A warm-up measurement at t = 0: every arm at its ``q0`` at rest, the object at ``reference``, no wrench."""
    return Measurement(
        t=0.0,
        q=[np.array(s.arm.robot.q0, dtype=float) for s in slots],
        v=[np.zeros(s.arm.nv) for s in slots],
        object_pose=pin.SE3(np.asarray(reference.rotation, dtype=float), np.asarray(reference.position, dtype=float)),
        object_twist=np.zeros(6),
        wrist_wrenches=[np.zeros(6) for _ in slots],
    )


def distribute(
    controller: Any, cm: CheckedMeasurement, measurement: Measurement, work: np.ndarray, out: np.ndarray
) -> np.ndarray:
    """A two-phase tick's middle: the controller's internal-force solver on the compiled object level's wrench.

    Reads the required object wrench [N, N m] (at the CoM, world-aligned) from the first half's scratch ``work``,
    hands it with the grasp map at the measured pose, the F_int input and the raw ``measurement`` to
    ``controller.internal_force_solver``, and writes its F_e as Q_f (world-aligned wrenches at the grasp points)
    into the output ``out`` for the second half (MIC's and OIC's).

    Returns:
        F_e, the solver's stacked grasp components.
    """
    lay = controller.kernel_layout
    S = controller.object_model.S if lay.euler else None  # (Euler coordinates: G with S^T on its torque rows)
    gm = controller.grasp_map.update(cm.object_pose, S)
    request = InternalForceRequest(
        wrench=work[lay.wrench_slice].copy(),
        grasp=gm,
        f_int=controller.internal_force_input(cm.t),
        arms=controller.arms,
        object_model=controller.object_model,
        measurement=measurement,
    )
    f_e = np.asarray(controller.internal_force_solver.solve(request), dtype=float)
    out[lay.q_slice] = gm.from_components(f_e).reshape(-1)
    return f_e


def pack_filter(estimator: Any, t: float, out: np.ndarray) -> None:
    """Write the estimate's low-pass step for the tick at ``t`` into the kernel's ``FILTER`` slot ``out``.

    ``out[0]`` is 1.0 when the kernel filters (then ``out[1]`` is the gain of
    :meth:`~mic_pin.core.estimation.ContactForceEstimator.filter_gain` and ``out[2:]`` the previous filtered
    estimate [N, N m]), 0.0 when it passes the raw estimate (no filter, or no previous estimate yet).
    """
    if not estimator.filter_time_constant > 0.0:
        out[0] = 0.0
        return
    gain = estimator.filter_gain(t)
    prev = estimator.filtered if gain is not None else None
    if prev is None:
        out[0] = 0.0
    else:
        out[0], out[1] = 1.0, gain
        out[2:] = prev


def warm_up(controller: Any) -> float:
    """Compile ``controller``'s compiled tick now (or load it from numba's disk cache).

    One tick on :func:`synthetic_measurement`, then ``controller.reset()``.

    Returns:
        The time it took [s] (0.0 on the Python path, which has nothing to compile).
    """
    if controller.kernel_layout is None:
        return 0.0
    t0 = time.perf_counter()
    controller.compute(synthetic_measurement(controller.slots, controller.trajectory.sample(0.0)))
    controller.reset()
    return time.perf_counter() - t0
