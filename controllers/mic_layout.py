"""What MIC's compiled tick may cover, and the layout of its buffers, from typed public snapshots only.

:class:`~controllers.mic.MIC` builds its compiled path (:mod:`controllers.mic_kernel`) in two steps:

1. :func:`kernel_support` decides from declared capabilities whether the controller's layout can take it: angular
   or Euler object coordinates (MIC, OIC) on any object task (``full`` or ``planar``) with each arm on any of its
   task selections (:data:`mic_pin.core.arm.TASK_ROWS`: ``full``, ``position``, ``planar``, ``planar_position``; the
   rows go into the integer table, not into the kernel's types), rigid, pivot or compliant grasps, a grasp
   map whose object-frame pseudo-inverse exists (full rank, any task weights), an estimator whose
   :meth:`~mic_pin.core.estimation.ContactForceEstimator.kernel_support` says the kernel may evaluate its (A.5),
   and posture tasks on any arm (on one whose configuration space is not a vector space, a continuous joint say,
   Python hands the kernel the posture error: :func:`controllers.fast_path.write_posture_errors`);
2. :meth:`KernelLayout.build` packs the constants (:class:`MICConstants`, the
   :class:`~mic_pin.core.payload.ObjectSnapshot` and the grasp map's
   :class:`~mic_pin.core.grasp_matrix.ObjectFrameMaps`) and lays out the three float buffers of the tick: the
   constants ``cf``, the output ``out`` and the scratch ``w``, each a sequence of named, disjoint slots
   (:class:`Buffer`), and the integer table ``ci`` that tells the kernel where every slot starts (indexed by
   :class:`controllers.mic_kernel.Ix` and, per arm, :class:`controllers.mic_kernel.ArmIx`).

Importing this module imports numba (through :mod:`controllers.mic_kernel`, which owns the index names: numba's
disk cache tracks only the kernel's own source file, so the names it compiles in live there).
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from controllers.base import ArmSlot
from controllers.mic_kernel import ANGULAR, ARM_BASE, CF, COMPLIANT, POSTURE, REDUNDANT, TORQUE, WF, ArmIx, Ix
from mic_pin.core.estimation import ContactForceEstimator
from mic_pin.core.grasp_matrix import ObjectFrameMaps
from mic_pin.core.payload import ObjectModel, ObjectSnapshot

__all__ = ["ArmConstants", "Buffer", "KernelLayout", "MICConstants", "kernel_support"]


class ArmConstants(NamedTuple):
    """One arm's constants in the compiled tick.

    Attributes:
        nq: Configuration size.
        nv: Velocity size.
        damping2: Task damping squared, lambda^2 in J H^-1 J^T + lambda^2 I.
        redundant: Whether the arm has a null space (nv > m, m its number of task rows).
        posture: The null-space posture task as (q0 (nq,) [rad], kp (nv,) [N m/rad], kd (nv,) [N m s/rad]), or
            None (no posture task, or no null space).
        compliant: Whether the arm holds the object by a compliant grasp (its Q_f is moved from the grasp point to
            the EE origin, and the measured wrench back to the grasp point for the diagnostics).
        rows: Its task rows, indices into the 6-D (linear, angular) twist (:data:`mic_pin.core.arm.TASK_ROWS`).
        gains: (M_des^-1, M_des^-1 k_d, M_des^-1 k_p) restricted to its rows, each (m, m) (``ArmSlot.Minv``, ``Kd``,
            ``Kp``); None: the law's own (a ``full`` arm under a ``full`` object task).
        transmits_torque: Whether its grasp passes a torque (a pivot's measured torque is left out of the internal
            force).
    """

    nq: int
    nv: int
    damping2: float
    redundant: bool
    posture: tuple[np.ndarray, np.ndarray, np.ndarray] | None
    compliant: bool = False
    rows: tuple[int, ...] = (0, 1, 2, 3, 4, 5)
    gains: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    transmits_torque: bool = True


class MICConstants(NamedTuple):
    """MIC's law constants on a layout the compiled tick covers (angular coordinates, any task rows).

    Attributes:
        Minv: M_des^-1 on the object task rows, (mo, mo).
        Kd: M_des^-1 k_d, (mo, mo).
        Kp: M_des^-1 k_p, (mo, mo).
        offset_translations: (n, 3) the EE offsets in the object frame (grasp constraint (25)) [m].
        offset_rotations: (n, 3, 3) their rotations.
        rigid_image: Whether the EE contact term is the rigid-body image (``ee_contact_term="rigid_image"``).
        arms: Per arm, its :class:`ArmConstants`.
        object_rows: The object task rows, indices into the 6-D (linear, angular) rows
            (:data:`mic_pin.core.payload.TASK_ROWS`: all six, or (0, 1, 5) planar).
    """

    Minv: np.ndarray
    Kd: np.ndarray
    Kp: np.ndarray
    offset_translations: np.ndarray
    offset_rotations: np.ndarray
    rigid_image: bool
    arms: tuple[ArmConstants, ...]
    object_rows: tuple[int, ...] = (0, 1, 2, 3, 4, 5)


def kernel_support(
    slots: Sequence[ArmSlot],
    object_model: ObjectModel,
    object_frame: ObjectFrameMaps,
    estimator: ContactForceEstimator,
    euler: bool = False,
) -> str | None:
    """None when a controller with these models can take the compiled tick, else the reason it cannot.

    Euler (roll-pitch-yaw) object coordinates on either object task are covered when the caller's compiled tick
    evaluates their coordinate maps (``euler=True``: MIC and OIC do, :func:`controllers.mic_kernel.mic_euler_state`;
    the grasp map's G in Euler coordinates is diag(1, S^T) G, whose rank and pseudo-inverse follow from the angular
    one).

    Args:
        slots: The controller's arm slots.
        object_model: Its object model.
        object_frame: Its grasp map's object-frame maps (:attr:`mic_pin.core.grasp_matrix.GraspMap.object_frame`).
        estimator: Its contact-force estimator.
        euler: Whether the caller's compiled tick covers Euler object coordinates (MIC's and OIC's do).
    """
    if object_model.coordinates != "angular" and not euler:
        return "Euler object coordinates (this controller's compiled tick works in angular coordinates)"
    if object_frame.pinv is None:
        return "a rank-deficient grasp (no object-frame G#)"
    reason = estimator.kernel_support()
    if reason is not None:
        return reason
    return None


@dataclass(frozen=True)
class Buffer:
    """One flat float buffer of the compiled tick as named, consecutive, disjoint slots.

    Attributes:
        name: ``"cf"`` (constants), ``"x"`` (the per-tick input), ``"out"`` (output) or ``"w"`` (scratch).
        slots: Slot name -> its slice of the buffer, in buffer order.
        size: The buffer's length (the end of its last slot).
    """

    name: str
    slots: dict[str, slice]
    size: int

    def __getitem__(self, slot: str) -> slice:
        """The slice of one slot."""
        return self.slots[slot]


class _Packer:
    """Hands out consecutive slots of one buffer, by name."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.slots: dict[str, slice] = {}
        self.size = 0

    def take(self, slot: str, length: int) -> int:
        """Reserve ``length`` entries for ``slot``; returns its start."""
        if slot in self.slots:
            raise ValueError(f"slot {slot!r} of {self.name} taken twice")
        start = self.size
        self.slots[slot] = slice(start, start + int(length))
        self.size = start + int(length)
        return start

    def buffer(self) -> Buffer:
        return Buffer(self.name, dict(self.slots), self.size)


#: (slot, length) of the fixed scratch slots, named and placed as in :class:`controllers.mic_kernel.WF`
_SCRATCH_FIXED = (
    ("R_IB", 9),  # R I_body
    ("ROT", 9),  # a rotation (R_ref R^T, then R_des R_ee^T)
    ("LOG3", 12),  # log3's work
    ("MEAS", 6),  # the measured EE wrenches' total at the CoM
    ("WRENCH", 6),  # the required object wrench at the CoM, world-aligned
    ("WRENCH_BODY", 6),  # the same in object axes
    ("KW", 9),  # [w_ref]x
    ("KA", 9),  # [al_ref]x + [w_ref]x^2
    ("DV", 6),  # M_des^-1 F_c_hat
    ("KDV", 9),  # [dv_n]x
    ("RD", 3),  # an EE reference's lever arm
    ("RDES", 9),  # an EE reference's rotation R_ref R_off
    ("XDD", 6),  # an EE's commanded acceleration
    ("M", 36),  # the object's M on its task rows (mo, mo), row-major (kept across ticks: its mass block set once)
    ("F", 6),  # its F_omega on its task rows (mo)
    ("IW", 9),  # its I_W (3, 3), row-major
)


def _check_fixed(buf: Buffer, fixed: type[enum.IntEnum], first_free: str) -> None:
    """Raise unless the fixed slots of ``buf`` start where the kernel's compile-time constants say."""
    for member in fixed:
        start = buf[first_free].start if member.name == "END" else buf[member.name].start
        if start != member.value:
            raise ValueError(f"{buf.name} slot {member.name} starts at {start}, the kernel reads {member.value}")


def _input_layout(arms: Sequence[ArmConstants], arm_rows: np.ndarray, mo: int) -> Buffer:
    """The per-tick input ``x``: the wrenches, then each arm's kinematics (its ``ArmIx.X_*`` columns written)."""
    x_p = _Packer("x")
    for i in range(len(arms)):
        arm_rows[i, ArmIx.X_W] = x_p.take(f"W{i}", 6)
    for i, a in enumerate(arms):
        m = len(a.rows)
        for col, slot, length in (
            (ArmIx.X_HE, "HE", 16),
            (ArmIx.X_J, "J", m * a.nv),
            (ArmIx.X_C, "C", a.nv),
            (ArmIx.X_HI, "HI", a.nv * a.nv),
            (ArmIx.X_DJ, "DJ", m),
            (ArmIx.X_Q, "Q", a.nq),
            (ArmIx.X_V, "V", a.nv),
        ):
            arm_rows[i, col] = x_p.take(f"{slot}{i}", length)
    x_p.take("FILTER", 2 + mo)  # the estimator's low-pass step: on (1.0 or 0.0), its gain, the previous estimate
    x_p.take("REF", 24)  # the object reference: position, rotation (row-major), twist, acceleration
    return x_p.buffer()


def _on_rows(A: np.ndarray, rows: Sequence[int]) -> np.ndarray:
    """The (6, 6) matrix that is ``A`` on ``rows`` (and columns) and zero elsewhere."""
    out = np.zeros((6, 6))
    out[np.ix_(rows, rows)] = A
    return out


def _arm_constants(law: MICConstants, cf_p: _Packer, values: dict[str, np.ndarray]) -> np.ndarray:
    """Pack each arm's posture and gains into the constants; returns the arms' rows of the integer table so far."""
    arm_rows = np.zeros((len(law.arms), len(ArmIx)), dtype=np.int64)
    for i, a in enumerate(law.arms):
        m = len(a.rows)
        flags = (REDUNDANT if a.redundant else 0) | (POSTURE if a.posture is not None else 0)
        flags |= (ANGULAR if any(r >= 3 for r in a.rows) else 0) | (COMPLIANT if a.compliant else 0)
        flags |= TORQUE if a.transmits_torque else 0
        q0, kp, kd = a.posture if a.posture is not None else (np.zeros(a.nq), np.zeros(a.nv), np.zeros(a.nv))
        values[f"POSTURE{i}"] = np.concatenate([np.reshape(q0, a.nq), kp, kd])
        arm_rows[i, ArmIx.POST] = cf_p.take(f"POSTURE{i}", a.nq + 2 * a.nv)
        Mi, Kdi, Kpi = a.gains if a.gains is not None else (law.Minv, law.Kd, law.Kp)
        values[f"GAIN{i}"] = np.concatenate([np.vstack([Kdi.T, Kpi.T]).reshape(-1), np.reshape(Mi, -1)])
        arm_rows[i, ArmIx.GAIN] = cf_p.take(f"GAIN{i}", 3 * m * m)
        arm_rows[i, ArmIx.FLAGS], arm_rows[i, ArmIx.NQ], arm_rows[i, ArmIx.NV] = flags, a.nq, a.nv
        arm_rows[i, ArmIx.M] = m
    return arm_rows


@dataclass(frozen=True)
class KernelLayout:
    """The packed constants and buffer layout of one controller's compiled tick.

    Attributes:
        cf: The constants, laid out as :attr:`constants`.
        ci: The integer table: sizes, flags and every slot's start (indexed by
            :class:`~controllers.mic_kernel.Ix`), then per arm its :class:`~controllers.mic_kernel.ArmIx` row.
        constants: The layout of ``cf``.
        inputs: The layout of the per-tick input ``x``: the measured wrist wrenches ``W{i}`` (6,), then per arm its
            :class:`~mic_pin.core.arm.ArmKinematics` fields ``HE{i}`` (the EE placement, 16), ``J{i}`` (6 nv),
            ``C{i}`` (nv), ``HI{i}`` (H^-1, nv nv), ``DJ{i}`` (m), ``Q{i}`` (nq), ``V{i}`` (nv), each row-major, J
            and dJ/dt q_dot on the arm's m task rows (one array whatever the number of arms and their rows: the
            kernel is compiled once for every layout), then ``FILTER`` (2 + mo): the contact-force estimate's
            low-pass step (1.0 when on, else 0.0; the gain; the previous estimate on the mo object task rows), and
            last ``REF`` (24): the object reference (position [m], rotation row-major, twist, acceleration;
            :class:`controllers.fast_path.ReferenceSlot` writes it).
        output: The layout of the tick's output ``out``.
        scratch: The layout of its scratch ``w`` (the controller's own, kept across ticks: its slots ``M``, ``F``,
            ``IW`` hold the object state the tick evaluates in place, :func:`controllers.fast_path.object_state`).
        n: Number of arms.
        two_phase: Whether the tick runs in two halves around the controller's internal-force solver.
        euler: Whether the object coordinates are Euler (roll-pitch-yaw): the caller evaluates their maps.
        tau_slices: Per arm, the slice of its torques in the output.
        diag_slices: (name, slice) of the always-recorded diagnostics in the output.
        extra_slices: (name, slice) of the diagnostics recorded with ``diagnostics=True``.
        xdd_cmd_slice: The commanded object acceleration in the output.
        q_slice: ``W_req{i}`` (n, 6), the world-aligned wrenches at the grasp points, in the output (written by the
            caller in a two-phase tick); the diagnostics ``Q_f{i}`` are their arm task rows.
        fe_slice: F_e,req (stacked grasp components) in the output.
        wrench_slice: The required object wrench at the CoM on the object task rows (mo,), in the scratch after
            :func:`controllers.mic_kernel.mic_object_tick`: a slice (``full``) or an index array.
        zeros: Zeros of the output's size: ``out.dot(zeros)`` is NaN exactly when an entry of ``out`` is not finite
            (the cheapest finiteness test of the whole output).
    """

    cf: np.ndarray
    ci: np.ndarray
    constants: Buffer
    inputs: Buffer
    output: Buffer
    scratch: Buffer
    n: int
    two_phase: bool
    euler: bool
    tau_slices: list[slice]
    diag_slices: list[tuple[str, slice]]
    extra_slices: list[tuple[str, slice]]
    xdd_cmd_slice: slice
    q_slice: slice
    fe_slice: slice
    wrench_slice: slice | np.ndarray
    zeros: np.ndarray

    @classmethod
    def build(
        cls,
        law: MICConstants,
        obj: ObjectSnapshot,
        grasp: ObjectFrameMaps,
        k: int,
        two_phase: bool,
        euler: bool = False,
    ) -> KernelLayout:
        """Pack the constants and lay out the buffers.

        Args:
            law: MIC's constants.
            obj: The object model's constants.
            grasp: The grasp map's object-frame maps (``pinv`` not None).
            k: Number of stacked grasp components.
            two_phase: Whether an internal-force solver runs between two compiled halves.
            euler: Euler object coordinates (the caller writes the scratch slots ``M``, ``F`` and ``EULER`` before
                each tick: :class:`controllers.mic_kernel.Ix` ``W_EULER``).

        Raises:
            ValueError: no object-frame pseudo-inverse (see :func:`kernel_support`).
        """
        if grasp.pinv is None or grasp.internal_masked is None:
            raise ValueError("the compiled tick needs the grasp map's object-frame pseudo-inverse")
        n = len(law.arms)
        nb = 6 * n
        orows = [int(r) for r in law.object_rows]
        mo = len(orows)
        m3 = np.zeros((6, 18))  # [M^-1 k_d | M^-1 k_p | M^-1] (mo, 3 mo) packed at the start of its (6, 18) slot
        m3.reshape(-1)[: 3 * mo * mo] = np.hstack([law.Kd, law.Kp, law.Minv]).reshape(-1)
        Kd6, Kp6 = _on_rows(law.Kd, orows), _on_rows(law.Kp, orows)
        values: dict[str, np.ndarray] = {
            "I_BODY": obj.inertia,
            "F_O": obj.known_wrench,
            "K3": m3,
            "K2": np.vstack([Kd6.T, Kp6.T]),  # [M^-1 k_d; M^-1 k_p]^T on the 6-D rows (12, 6)
            "MINV": _on_rows(law.Minv, orows),  # M^-1 on the 6-D rows, zero off the object task rows
            "DAMP2": np.array([a.damping2 for a in law.arms]),
            "OFF_T": law.offset_translations,
            "OFF_R": law.offset_rotations,
            "POINTS": grasp.points,
            "PINV": grasp.pinv,
            "COMP": grasp.components,
            "INTERNAL": grasp.internal_masked,
        }
        cf_p = _Packer("cf")
        for slot, value in values.items():
            cf_p.take(slot, np.size(value))
        arm_rows = _arm_constants(law, cf_p, values)
        inputs = _input_layout(law.arms, arm_rows, mo)
        out_p = _Packer("out")
        for i, a in enumerate(law.arms):
            arm_rows[i, ArmIx.TAU] = out_p.take(f"tau{i}", a.nv)
        for slot in ("e", "e_dot", "xdd_cmd", "F_c_hat"):
            out_p.take(slot, mo)
        for i, a in enumerate(law.arms):  # X_i = [twist error (m), pose error (m)] on the arm's task rows
            arm_rows[i, ArmIx.X] = out_p.take(f"ee_error_dot{i}", len(a.rows))
            out_p.take(f"ee_error{i}", len(a.rows))
        for i in range(n):
            out_p.take(f"W_req{i}", 6)
        for i, a in enumerate(law.arms):
            arm_rows[i, ArmIx.QF] = out_p.take(f"Q_f{i}", len(a.rows))
        out_p.take("F_e_req", k)
        out_p.take("internal_force", 1)
        nvmax = max(a.nv for a in law.arms)
        w_p = _Packer("w")
        for slot, length in _SCRATCH_FIXED:
            w_p.take(slot, length)
        for slot, length in (
            ("R_EE", 3 * n),
            ("WQ", nb),
            ("WMB", nb),
            ("HJ", 6 * nvmax),
            ("T0", nvmax),
            ("WREQ", nb),
            ("FC6", 6),
            ("E6", 12),
            ("EULER", 63),  # Euler coordinates (controllers.mic_kernel.mic_euler_state; Ix.W_EULER)
        ):
            w_p.take(slot, length)
        constants, output, scratch = cf_p.buffer(), out_p.buffer(), w_p.buffer()
        _check_fixed(constants, CF, "DAMP2")
        _check_fixed(scratch, WF, "R_EE")
        # the integer table: the named entries, the arms' rows, then the task rows (object, then each arm's)
        ci = np.zeros(ARM_BASE + len(ArmIx) * n + mo + sum(len(a.rows) for a in law.arms), dtype=np.int64)
        ci[Ix.N], ci[Ix.K], ci[Ix.RIGID] = n, k, int(law.rigid_image)
        ci[Ix.SIZE_OUT], ci[Ix.SIZE_W] = output.size, scratch.size
        ci[Ix.EULER] = int(bool(euler))
        named = {"C_": constants, "W_": scratch}
        ci[Ix.X_FILTER] = inputs["FILTER"].start
        ci[Ix.X_REF] = inputs["REF"].start
        for ix in Ix:  # every constant and scratch index by its slot's name (a KeyError if a slot is missing)
            buf = named.get(ix.name[:2])
            if buf is not None:
                ci[ix] = buf[ix.name[2:]].start
        for ix, slot in ((Ix.O_E, "e"), (Ix.O_ED, "e_dot"), (Ix.O_X, "xdd_cmd"), (Ix.O_F, "F_c_hat")):
            ci[ix] = output[slot].start
        ci[Ix.O_Q], ci[Ix.O_FE] = output["W_req0"].start, output["F_e_req"].start
        top = ARM_BASE + len(ArmIx) * n
        ci[Ix.MO], ci[Ix.ROWS_O] = mo, top
        ci[top : top + mo] = orows
        top += mo
        for i, a in enumerate(law.arms):
            arm_rows[i, ArmIx.ROWS] = top
            ci[top : top + len(a.rows)] = a.rows
            top += len(a.rows)
        ci[ARM_BASE : ARM_BASE + len(ArmIx) * n] = arm_rows.reshape(-1)
        cf = np.concatenate([np.asarray(values[s], dtype=float).reshape(-1) for s in constants.slots])
        diag = ["e", "e_dot", "xdd_cmd", "F_c_hat"]
        for i in range(n):
            diag += [f"ee_error{i}", f"ee_error_dot{i}"]
        extra = [f"Q_f{i}" for i in range(n)] + ["F_e_req", "internal_force"]
        wr = scratch["WRENCH"]
        wrench: slice | np.ndarray = wr if mo == 6 else wr.start + np.array(orows, dtype=np.intp)
        return cls(
            cf=cf,
            ci=ci,
            constants=constants,
            inputs=inputs,
            output=output,
            scratch=scratch,
            n=n,
            two_phase=bool(two_phase),
            euler=bool(euler),
            tau_slices=[output[f"tau{i}"] for i in range(n)],
            diag_slices=[(name, output[name]) for name in diag],
            extra_slices=[(name, output[name]) for name in extra],
            xdd_cmd_slice=output["xdd_cmd"],
            q_slice=slice(output["W_req0"].start, output[f"W_req{n - 1}"].stop),
            fe_slice=output["F_e_req"],
            wrench_slice=wrench,
            zeros=np.zeros(output.size),
        )
