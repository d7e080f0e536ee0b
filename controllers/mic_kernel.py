"""The compiled MIC tick: the whole law of :class:`controllers.mic.MIC` after the Pinocchio calls, in numba.

:meth:`MIC.compute <controllers.mic.MIC.compute>` takes this path when the layout allows it
(:func:`controllers.mic_layout.kernel_support`). With the paper's minimum-norm distribution (20) it is one kernel,
:func:`mic_tick`; with another internal-force solver (the friction-cone QP, say) or an F_int input the tick runs in
two compiled halves (:func:`mic_object_tick`, :func:`mic_ee_tick`) with the solver called in Python between them.
Python still does what is not arithmetic: the measurement check, each :meth:`mic_pin.core.arm.Arm.update` (the
Pinocchio calls), the reference sample, the estimator's acceleration (its history) and the output dictionary. The
kernel then evaluates the reference law of :class:`~controllers.mic.MIC` with scalar loops in place of its array
products (``tests/test_mic_kernel.py`` checks the two agree to round-off, tick by tick and in closed loop):

1. the object model (13a, 13b) at the measured state: :math:`I_W = R I_b R^T`, :math:`F_\\omega = (0, \\omega
   \\times I_W \\omega)` (into the buffers the controller hands to its
   :meth:`~mic_pin.core.payload.ObjectModel.set_state`);
2. the object error, the total measured EE wrench at the CoM (:func:`_wrench_sum_at`) and :math:`\\hat F_c` (A.5),
   low-pass filtered when the estimator filters (its step, :meth:`~mic_pin.core.estimation.ContactForceEstimator.
   filter_gain`, and previous value come in the input ``x``);
3. the commanded acceleration (A.2) and the required object wrench, distributed by :math:`G^\\#` (20) through
   the grasp map's constant object-frame matrix (or, in a two-phase tick, by the controller's solver);
4. each EE's reference (25), errors and commanded acceleration (24b), the rigid-body image terms by
   :func:`_rigid_image`;
5. each arm's torque, :func:`controllers.base.task_torque`'s operational-space law (Cholesky of
   :math:`J H^{-1} J^T + \\lambda^2 I`), and a finiteness check;
6. with diagnostics, F_e,req in grasp components and the internal part of the measured wrenches.

Every input is a typed public snapshot: the measured wrist wrenches and the arms'
:class:`~mic_pin.core.arm.ArmKinematics`, packed every tick into one flat input ``x`` (layout
:attr:`KernelLayout.inputs <controllers.mic_layout.KernelLayout.inputs>`), and, packed once by
:class:`controllers.mic_layout.KernelLayout` into the constants ``cf`` and the integer table ``ci`` (entries named by
:class:`Ix` and :class:`ArmIx`), MIC's :class:`~controllers.mic_layout.MICConstants`, the object's
:class:`~mic_pin.core.payload.ObjectSnapshot` and the grasp map's :class:`~mic_pin.core.grasp_matrix.ObjectFrameMaps`.

The building blocks (log3, a small Cholesky, 3x3 products) are :mod:`controllers.kernel_blocks`. A Cholesky
failure returns a status and MIC redoes that tick on its Python path (which falls back to a pseudo-inverse); a
non-finite torque raises :class:`~mic_pin.exceptions.ControllerError` as there.

Every argument is a float64 or int64 array of fixed dimension (or a flag), whatever the number of arms, each arm's
place in them read from the integer table: numba compiles each kernel once (one specialization for any n), and
``cache=True`` keeps it on disk for the next process (where: :mod:`controllers.jit_cache`, ``MIC_PIN_CACHE_DIR``).

Importing this module imports numba. Every function is compiled on first call and cached on disk, except the
phases that only sequence other kernels (``_phase``): those are inlined into their callers.
numba's cache tracks only the source file of the function compiled: every index name the tick compiles in lives
here, and the hash of the blocks' file is recorded here (:data:`BLOCKS_SHA256`), so that editing them edits this
file too (globals are frozen into the compiled code: the blocks write the arm's pivot tolerance out).
"""

from __future__ import annotations

import enum
import math

import numba
import numpy as np

from controllers.kernel_blocks import cholesky_inplace, cholesky_solve, kernel, log3, log3_flat, mul33, mul33t

__all__ = [
    "ARM_BASE",
    "BLOCKS_SHA256",
    "CF",
    "POSTURE",
    "REDUNDANT",
    "WF",
    "ArmIx",
    "Ix",
    "cholesky_inplace",
    "cholesky_solve",
    "log3",
    "log3_flat",
    "mic_ee_tick",
    "mic_object_tick",
    "mic_tick",
]

#: sha256 of controllers/kernel_blocks.py, whose functions the kernels here compile in. numba's disk cache tracks only
#: this file: an edit of the blocks must come with an edit of this line, which invalidates the cached tick
#: (tests/test_mic_kernel_blocks.py checks the hash).
BLOCKS_SHA256 = "69e9c5009ec4a097de8d0887ac578504b2751b2a332f66a9083396133583172d"

# ---------------------------------------------------------------------------------------------------------------
# the MIC tick

#: per-arm flags (column ArmIx.FLAGS of the integer table)
REDUNDANT = 1
POSTURE = 2


class CF(enum.IntEnum):
    """Where the fixed-size slots that open the constants ``cf`` start (compile-time constants of the kernel)."""

    I_BODY = 0  # I_body (3, 3)
    F_O = 9  # F_o (6,)
    K3 = 15  # [M^-1 k_d | M^-1 k_p | M^-1] (6, 18)
    K2 = 123  # [M^-1 k_d; M^-1 k_p]^T (12, 6)
    MINV = 195  # M^-1 (6, 6)
    END = 231  # where the slots that depend on the arms begin


class WF(enum.IntEnum):
    """Where the fixed-size slots that open the scratch ``w`` start (compile-time constants of the kernel)."""

    R_IB = 0  # R I_body (9)
    ROT = 9  # a rotation (9): I_W, then R_ref R^T, then R_des R_ee^T
    LOG3 = 18  # log3's work (12)
    MEAS = 30  # the measured EE wrenches' total at the CoM (6)
    WRENCH = 36  # the required object wrench at the CoM, world-aligned (6)
    WRENCH_BODY = 42  # the same in object axes (6)
    KW = 48  # [w_ref]x (9)
    KA = 57  # [al_ref]x + [w_ref]x^2 (9)
    DV = 66  # M_des^-1 F_c_hat (6)
    KDV = 72  # [dv_n]x (9)
    RD = 81  # an EE reference's lever arm (3)
    RDES = 84  # an EE reference's rotation R_ref R_off (9)
    XDD = 93  # an EE's commanded acceleration (6)
    END = 99  # where the slots that depend on the arms begin


class Ix(enum.IntEnum):
    """Entries of the integer table ``ci`` (:class:`controllers.mic_layout.KernelLayout`).

    Sizes, flags and where every slot whose place depends on the arms starts (``C_*`` constants ``cf``, ``O_*``
    output, ``W_*`` scratch; the fixed slots are :class:`CF` and :class:`WF`).
    """

    N = 0  # number of arms
    K = 1  # number of stacked grasp components
    RIGID = 2  # 1 when the EE contact term is the rigid image
    SIZE_OUT = 3  # output length
    SIZE_W = 4  # scratch length
    C_DAMP2 = 5  # per arm damping^2 (n,)
    C_OFF_T = 6  # EE offsets in the object frame (n, 3)
    C_OFF_R = 7  # their rotations (n, 3, 3)
    C_PINV = 8  # the grasp map's object-frame G# (6n, 6)
    C_COMP = 9  # its component map (k, 6n)
    C_INTERNAL = 10  # its masked internal projector (6n, 6n)
    O_E = 11  # e, then e_dot, xdd_cmd, F_c_hat (6 each)
    O_ED = 12
    O_X = 13
    O_F = 14
    O_Q = 15  # Q_f (n, 6)
    O_FE = 16  # F_e,req (k), then the internal force (1)
    W_R_EE = 17  # (n, 3) EE origins relative to the CoM
    W_WQ = 18  # (6n,) work
    W_WMB = 19  # (6n,) work
    W_HJ = 20  # H^-1 J^T (nv, 6) of one arm
    W_T0 = 21  # tau_0 (nv) of one arm
    X_FILTER = 22  # in the input x: the estimate's low-pass step [on (1 or 0), gain a, F_prev (6)]


class ArmIx(enum.IntEnum):
    """Columns of arm i's row of ``ci``, which starts at ``ARM_BASE + len(ArmIx) * i``.

    ``X_*`` are where the arm's measured wrench and :class:`~mic_pin.core.arm.ArmKinematics` fields start in the
    per-tick input ``x`` (each row-major: the EE placement (4, 4), J (6, nv), C (nv), H^-1 (nv, nv), dJ/dt q_dot (6),
    q (nq), v (nv)).
    """

    FLAGS = 0  # REDUNDANT | POSTURE
    NQ = 1
    NV = 2
    TAU = 3  # start of its torques in the output
    POST = 4  # start of its posture q0 (nq), kp (nv), kd (nv) in the constants
    X = 5  # start of its X_i = [twist error (6), pose error (6)] in the output
    X_W = 6  # its measured wrist wrench (6)
    X_HE = 7  # EE placement (16)
    X_J = 8  # J (6 nv)
    X_C = 9  # C (nv)
    X_HI = 10  # H^-1 (nv nv)
    X_DJ = 11  # dJ/dt q_dot (6)
    X_Q = 12  # q (nq)
    X_V = 13  # v (nv)


ARM_BASE = len(Ix)
_ARM_COLS = len(ArmIx)

#: the phases that only sequence other kernels (_object_phase, _arm_torque, _ee_phase): inlined into their callers
#: in numba's IR (``inline="always"``) instead of compiled on their own, which would have LLVM optimise and
#: generate code for each callee once more per phase (benchmarks/README.md, "Compile time")
_phase = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")


@kernel
def _arm(ci: np.ndarray, i: int, col: int) -> int:  # pragma: no cover - compiled
    """Entry ``col`` (:class:`ArmIx`) of arm i's row of the integer table."""
    return ci[ARM_BASE + _ARM_COLS * i + col]


@kernel
def _rigid_image(  # pragma: no cover - compiled
    K: np.ndarray, ko: int, r0: float, r1: float, r2: float, out: np.ndarray, oo: int
) -> None:
    """``out[oo:oo + 3] += K r``: the rigid-body image of a lever arm r, K = ``K[ko:ko + 9]`` row-major.

    K = [w]x maps a twist to a point's velocity (w x r), K = [al]x + [w]x^2 an acceleration (al x r + w x (w x r)),
    K = [dv_n]x the contact term's image (dv_n x r).
    """
    for a in range(3):
        out[oo + a] += K[ko + 3 * a] * r0 + K[ko + 3 * a + 1] * r1 + K[ko + 3 * a + 2] * r2


@kernel
def _skew_into(v0: float, v1: float, v2: float, out: np.ndarray, oo: int) -> None:  # pragma: no cover - compiled
    """``out[oo:oo + 9]`` = [v]x, row-major."""
    out[oo], out[oo + 1], out[oo + 2] = 0.0, -v2, v1
    out[oo + 3], out[oo + 4], out[oo + 5] = v2, 0.0, -v0
    out[oo + 6], out[oo + 7], out[oo + 8] = -v1, v0, 0.0


@kernel
def _mul33t_h(  # pragma: no cover - compiled
    Af: np.ndarray, ao: int, Hf: np.ndarray, ho: int, out: np.ndarray, oo: int
) -> None:
    """out[oo:oo + 9] = A R^T (row-major), A = Af[ao:ao + 9] row-major, R the rotation of the row-major 4x4 Hf[ho:]."""
    for a in range(3):
        for b in range(3):
            out[oo + 3 * a + b] = (
                Af[ao + 3 * a] * Hf[ho + 4 * b]
                + Af[ao + 3 * a + 1] * Hf[ho + 4 * b + 1]
                + Af[ao + 3 * a + 2] * Hf[ho + 4 * b + 2]
            )


@kernel
def _wrench_sum_at(  # pragma: no cover - compiled
    x: np.ndarray, ci: np.ndarray, H_obj: np.ndarray, w: np.ndarray, o_r: int, o_sum: int
) -> None:
    """The EE wrenches' total at the CoM, the compiled :func:`mic_pin.core.wrenches.wrench_sum_at`.

    f = sum f_i, n = sum n_i + r_i x f_i into ``w[o_sum:o_sum + 6]``, and each EE origin relative to the CoM r_i
    into ``w[o_r + 3 i:o_r + 3 i + 3]``.
    """
    for a in range(6):
        w[o_sum + a] = 0.0
    for i in range(ci[Ix.N]):
        oHe, oW = _arm(ci, i, ArmIx.X_HE), _arm(ci, i, ArmIx.X_W)
        rx = x[oHe + 3] - H_obj[0, 3]
        ry = x[oHe + 7] - H_obj[1, 3]
        rz = x[oHe + 11] - H_obj[2, 3]
        w[o_r + 3 * i] = rx
        w[o_r + 3 * i + 1] = ry
        w[o_r + 3 * i + 2] = rz
        f0, f1, f2 = x[oW], x[oW + 1], x[oW + 2]
        w[o_sum] += f0
        w[o_sum + 1] += f1
        w[o_sum + 2] += f2
        w[o_sum + 3] += x[oW + 3] + ry * f2 - rz * f1
        w[o_sum + 4] += x[oW + 4] + rz * f0 - rx * f2
        w[o_sum + 5] += x[oW + 5] + rx * f1 - ry * f0


@kernel
def _object_dynamics(  # pragma: no cover - compiled
    H_obj: np.ndarray,
    tw_obj: np.ndarray,
    M6: np.ndarray,
    F6: np.ndarray,
    Iw: np.ndarray,
    cf: np.ndarray,
    ci: np.ndarray,
    w: np.ndarray,
) -> None:
    """Step 1: the object model at the measured state, I_W = R I_b R^T and F_omega = (0, w x I_W w)."""
    oIt, oRe = WF.R_IB, WF.ROT
    mul33(H_obj, cf, CF.I_BODY.value, w, oIt)  # R I_b (an int offset, as _ee_command passes: one specialization)
    mul33t(w, oIt, H_obj, w, oRe)  # (R I_b) R^T (into the rotation slot, free until step 2)
    for a in range(3):
        for b in range(3):
            s = w[oRe + 3 * a + b]
            Iw[a, b] = s
            M6[3 + a, 3 + b] = s
    w0, w1, w2 = tw_obj[3], tw_obj[4], tw_obj[5]
    h0 = Iw[0, 0] * w0 + Iw[0, 1] * w1 + Iw[0, 2] * w2
    h1 = Iw[1, 0] * w0 + Iw[1, 1] * w1 + Iw[1, 2] * w2
    h2 = Iw[2, 0] * w0 + Iw[2, 1] * w1 + Iw[2, 2] * w2
    F6[3] = w1 * h2 - w2 * h1
    F6[4] = w2 * h0 - w0 * h2
    F6[5] = w0 * h1 - w1 * h0


@_phase
def _object_phase(  # pragma: no cover - compiled
    p_ref: np.ndarray,
    R_ref: np.ndarray,
    tw_ref: np.ndarray,
    acc_ref: np.ndarray,
    H_obj: np.ndarray,
    tw_obj: np.ndarray,
    xdd_hat: np.ndarray,
    x: np.ndarray,
    M6: np.ndarray,
    F6: np.ndarray,
    Iw: np.ndarray,
    cf: np.ndarray,
    ci: np.ndarray,
    out: np.ndarray,
    w: np.ndarray,
) -> None:
    """Steps 1-3 of the tick up to the required object wrench (scratch slot ``W_WRENCH``); see :func:`mic_tick`."""
    _object_dynamics(H_obj, tw_obj, M6, F6, Iw, cf, ci, w)
    oe, oed, ox, oF = ci[Ix.O_E], ci[Ix.O_ED], ci[Ix.O_X], ci[Ix.O_F]
    oFo, oK3, oRe, oWk, oWm, oWr = (
        CF.F_O,
        CF.K3,
        WF.ROT,
        WF.LOG3,
        WF.MEAS,
        WF.WRENCH,
    )
    # ---- 2. object error, measured EE wrench at the CoM, F_c_hat (A.5)
    for a in range(3):
        out[oe + a] = p_ref[a] - H_obj[a, 3]
    for a in range(3):
        for b in range(3):
            w[oRe + 3 * a + b] = R_ref[a, 0] * H_obj[b, 0] + R_ref[a, 1] * H_obj[b, 1] + R_ref[a, 2] * H_obj[b, 2]
    log3_flat(w, oRe, out, oe + 3, w[oWk : oWk + 12])
    for a in range(6):
        out[oed + a] = tw_ref[a] - tw_obj[a]
    _wrench_sum_at(x, ci, H_obj, w, ci[Ix.W_R_EE], oWm)
    for a in range(6):
        s = 0.0
        for b in range(6):
            s += M6[a, b] * xdd_hat[b]
        out[oF + a] = s + (F6[a] - cf[oFo + a] - w[oWm + a])
    oFl = ci[Ix.X_FILTER]
    if x[oFl] != 0.0:  # the estimator's low-pass step F = F_prev + a (F_raw - F_prev)
        g = x[oFl + 1]
        for a in range(6):
            p = x[oFl + 2 + a]
            out[oF + a] = p + g * (out[oF + a] - p)
    # ---- 3. (A.2) and the required object wrench
    for a in range(6):
        s = acc_ref[a]
        for b in range(6):
            s += (
                cf[oK3 + 18 * a + b] * out[oed + b]
                + cf[oK3 + 18 * a + 6 + b] * out[oe + b]
                + cf[oK3 + 18 * a + 12 + b] * out[oF + b]
            )
        out[ox + a] = s
    for a in range(6):
        s = 0.0
        for b in range(6):
            s += M6[a, b] * out[ox + b]
        w[oWr + a] = s + F6[a] - cf[oFo + a] - out[oF + a]


@kernel
def _grasp_phase(
    H_obj: np.ndarray, cf: np.ndarray, ci: np.ndarray, out: np.ndarray, w: np.ndarray
) -> None:  # pragma: no cover
    """The required object wrench distributed by G# (20) in the object frame.

    Q_f, world-aligned wrenches at the grasp points, into the output's Q_f slot.
    """
    oP, oQ, oWr, oWb = ci[Ix.C_PINV], ci[Ix.O_Q], WF.WRENCH, WF.WRENCH_BODY
    for blk in range(0, 6, 3):  # (R^T f, R^T n)
        for a in range(3):
            w[oWb + blk + a] = (
                H_obj[0, a] * w[oWr + blk] + H_obj[1, a] * w[oWr + blk + 1] + H_obj[2, a] * w[oWr + blk + 2]
            )
    for r in range(2 * ci[Ix.N]):  # per grasp, (f, n) at the grasp point: R (G#_b w_b)
        ob0 = 0.0
        ob1 = 0.0
        ob2 = 0.0
        for b in range(6):
            wbb = w[oWb + b]
            ob0 += cf[oP + 6 * (3 * r) + b] * wbb
            ob1 += cf[oP + 6 * (3 * r + 1) + b] * wbb
            ob2 += cf[oP + 6 * (3 * r + 2) + b] * wbb
        for a in range(3):
            out[oQ + 3 * r + a] = H_obj[a, 0] * ob0 + H_obj[a, 1] * ob1 + H_obj[a, 2] * ob2


@kernel
def _reference_terms(  # pragma: no cover - compiled
    tw_ref: np.ndarray, acc_ref: np.ndarray, cf: np.ndarray, ci: np.ndarray, out: np.ndarray, w: np.ndarray
) -> None:
    """Step 4's terms common to every arm: [w]x, Ka = [al]x + [w]x^2, dv = M_des^-1 F_c_hat and [dv_n]x."""
    oKw, oKa, oDv, oMi, oF = WF.KW, WF.KA, WF.DV, CF.MINV, ci[Ix.O_F]
    _skew_into(tw_ref[3], tw_ref[4], tw_ref[5], w, oKw)
    _skew_into(acc_ref[3], acc_ref[4], acc_ref[5], w, oKa)
    for a in range(3):  # a + al x r + w x (w x r) = a + Ka r
        for b in range(3):
            w[oKa + 3 * a + b] += (
                w[oKw + 3 * a] * w[oKw + b] + w[oKw + 3 * a + 1] * w[oKw + 3 + b] + w[oKw + 3 * a + 2] * w[oKw + 6 + b]
            )
    for a in range(6):
        s = 0.0
        for b in range(6):
            s += cf[oMi + 6 * a + b] * out[oF + b]
        w[oDv + a] = s
    _skew_into(w[oDv + 3], w[oDv + 4], w[oDv + 5], w, WF.KDV)


@kernel
def _ee_command(  # pragma: no cover - compiled
    i: int,
    p_ref: np.ndarray,
    R_ref: np.ndarray,
    tw_ref: np.ndarray,
    acc_ref: np.ndarray,
    x: np.ndarray,
    cf: np.ndarray,
    ci: np.ndarray,
    out: np.ndarray,
    w: np.ndarray,
) -> None:
    """Step 4 for arm i: its EE reference (25), errors X_i (output) and commanded acceleration (24b) (``W_XDD``)."""
    oHe, oJ, oV, nvi = _arm(ci, i, ArmIx.X_HE), _arm(ci, i, ArmIx.X_J), _arm(ci, i, ArmIx.X_V), _arm(ci, i, ArmIx.NV)
    oT, oR, oK2 = ci[Ix.C_OFF_T] + 3 * i, ci[Ix.C_OFF_R] + 9 * i, CF.K2
    oRd, oRdd, oRe, oWk, oXa = WF.RD, WF.RDES, WF.ROT, WF.LOG3, WF.XDD.value  # (oXa an int: one _rigid_image)
    oXi = _arm(ci, i, ArmIx.X)
    for a in range(3):  # r_d = R_ref p_off, the lever arm of the EE reference
        w[oRd + a] = R_ref[a, 0] * cf[oT] + R_ref[a, 1] * cf[oT + 1] + R_ref[a, 2] * cf[oT + 2]
    rd0, rd1, rd2 = w[oRd], w[oRd + 1], w[oRd + 2]
    for a in range(3):  # X_i = [twist error (v + w x r - v_ee, w - w_ee), pose error]
        out[oXi + a] = tw_ref[a]
        out[oXi + 3 + a] = tw_ref[3 + a]
        out[oXi + 6 + a] = p_ref[a] + w[oRd + a] - x[oHe + 4 * a + 3]
    _rigid_image(w, WF.KW, rd0, rd1, rd2, out, oXi)
    for k in range(nvi):  # - J v (loops ordered for independent accumulations)
        vk = x[oV + k]
        for a in range(6):
            out[oXi + a] -= x[oJ + nvi * a + k] * vk
    # orientation error log3(R_ref R_off R_ee^T)
    mul33(R_ref, cf, oR, w, oRdd)  # R_des = R_ref R_off
    _mul33t_h(w, oRdd, x, oHe, w, oRe)  # R_des R_ee^T
    log3_flat(w, oRe, out, oXi + 9, w[oWk : oWk + 12])
    oDv = WF.DV
    for a in range(6):  # xdd_i = [k_d, k_p] X_i + a_ref + M_des^-1 F_c (+ Ka r, + dv_n x r_e)
        w[oXa + a] = acc_ref[a] + w[oDv + a]
    for k in range(12):
        xk = out[oXi + k]
        for a in range(6):
            w[oXa + a] += xk * cf[oK2 + 6 * k + a]
    _rigid_image(w, WF.KA, rd0, rd1, rd2, w, oXa)
    if ci[Ix.RIGID] != 0:  # Gamma_i(dv): + dv_n x r_e
        oRee = ci[Ix.W_R_EE] + 3 * i
        _rigid_image(w, WF.KDV, w[oRee], w[oRee + 1], w[oRee + 2], w, oXa)


@kernel
def _task_matrix(  # pragma: no cover - compiled
    i: int, x: np.ndarray, cf: np.ndarray, ci: np.ndarray, w: np.ndarray, A: np.ndarray
) -> None:
    """Arm i's H^-1 J^T (scratch ``W_HJ``, (nv, 6) row-major) and the lower triangle of J H^-1 J^T + damping^2 I."""
    oJ, oHi, nvi = _arm(ci, i, ArmIx.X_J), _arm(ci, i, ArmIx.X_HI), _arm(ci, i, ArmIx.NV)
    oHJ = ci[Ix.W_HJ]
    for a in range(nvi):
        for b in range(6):
            w[oHJ + 6 * a + b] = 0.0
        for k in range(nvi):
            h = x[oHi + nvi * a + k]
            for b in range(6):
                w[oHJ + 6 * a + b] += h * x[oJ + nvi * b + k]
    d2 = cf[ci[Ix.C_DAMP2] + i]
    for a in range(6):  # (the factorisation reads only the lower triangle)
        for b in range(a + 1):
            A[a, b] = 0.0
        for k in range(nvi):
            jk = x[oJ + nvi * a + k]
            for b in range(a + 1):
                A[a, b] += jk * w[oHJ + 6 * k + b]
        A[a, a] += d2


@kernel
def _task_rhs(
    i: int, x: np.ndarray, cf: np.ndarray, ci: np.ndarray, w: np.ndarray, y: np.ndarray
) -> None:  # pragma: no cover
    """The right-hand side y = xdd - dJ/dt q_dot (+ J H^-1 C, or - J H^-1 tau_0) and tau_0 (scratch ``W_T0``)."""
    oC, oDJ, oQ, oV = _arm(ci, i, ArmIx.X_C), _arm(ci, i, ArmIx.X_DJ), _arm(ci, i, ArmIx.X_Q), _arm(ci, i, ArmIx.X_V)
    nqi, nvi, fl, op = _arm(ci, i, ArmIx.NQ), _arm(ci, i, ArmIx.NV), _arm(ci, i, ArmIx.FLAGS), _arm(ci, i, ArmIx.POST)
    oHJ, oT0, oXa = ci[Ix.W_HJ], ci[Ix.W_T0], WF.XDD
    for a in range(6):
        y[a] = w[oXa + a] - x[oDJ + a]
    for k in range(nvi):
        w[oT0 + k] = 0.0
    if fl & REDUNDANT:
        if fl & POSTURE:  # tau_0 = kp (q0 - q) - kd v through the null space
            for k in range(nvi):
                t0k = cf[op + nqi + k] * (cf[op + k] - x[oQ + k]) - cf[op + nqi + nvi + k] * x[oV + k]
                w[oT0 + k] = t0k
                for a in range(6):
                    y[a] -= t0k * w[oHJ + 6 * k + a]
    else:
        for k in range(nvi):
            ck = x[oC + k]
            for a in range(6):
                y[a] += ck * w[oHJ + 6 * k + a]


@_phase
def _arm_torque(  # pragma: no cover - compiled
    i: int,
    x: np.ndarray,
    cf: np.ndarray,
    ci: np.ndarray,
    out: np.ndarray,
    w: np.ndarray,
    A: np.ndarray,
    y: np.ndarray,
    z: np.ndarray,
) -> int:
    """Step 5 for arm i, :func:`controllers.base.task_torque`'s operational-space law, into the output.

    Returns 0, 1 when the task Cholesky failed, -1 when the torque is not finite.
    """
    oJ, oC = _arm(ci, i, ArmIx.X_J), _arm(ci, i, ArmIx.X_C)
    nvi, fl, ot = _arm(ci, i, ArmIx.NV), _arm(ci, i, ArmIx.FLAGS), _arm(ci, i, ArmIx.TAU)
    _task_matrix(i, x, cf, ci, w, A)
    _task_rhs(i, x, cf, ci, w, y)
    if not cholesky_inplace(A):
        return 1
    cholesky_solve(A, y, z)
    oQ, oT0 = ci[Ix.O_Q] + 6 * i, ci[Ix.W_T0]
    for a in range(6):
        z[a] += out[oQ + a]
    for k in range(nvi):
        out[ot + k] = (x[oC + k] + w[oT0 + k]) if fl & REDUNDANT else 0.0
    for a in range(6):
        za = z[a]
        for k in range(nvi):
            out[ot + k] += x[oJ + nvi * a + k] * za
    tot = 0.0
    for k in range(nvi):
        tot += out[ot + k]
    return 0 if math.isfinite(tot) else -1


@kernel
def _diagnostics(
    H_obj: np.ndarray, x: np.ndarray, cf: np.ndarray, ci: np.ndarray, out: np.ndarray, w: np.ndarray
) -> None:  # pragma: no cover
    """Step 6: F_e,req in grasp components and the norm of the internal part of the measured wrenches."""
    n, kc = ci[Ix.N], ci[Ix.K]
    nb = 6 * n
    oC, oN, oQ, oFe, oWq, oWmb = ci[Ix.C_COMP], ci[Ix.C_INTERNAL], ci[Ix.O_Q], ci[Ix.O_FE], ci[Ix.W_WQ], ci[Ix.W_WMB]
    for r in range(2 * n):  # the required and the measured wrenches in object axes
        i, blk = r // 2, 3 * (r % 2)
        oW = _arm(ci, i, ArmIx.X_W) + blk
        for a in range(3):
            w[oWq + 3 * r + a] = (
                H_obj[0, a] * out[oQ + 3 * r] + H_obj[1, a] * out[oQ + 3 * r + 1] + H_obj[2, a] * out[oQ + 3 * r + 2]
            )
            w[oWmb + 3 * r + a] = H_obj[0, a] * x[oW] + H_obj[1, a] * x[oW + 1] + H_obj[2, a] * x[oW + 2]
    for a in range(kc):  # F_e,req components
        s = 0.0
        for b in range(nb):
            s += cf[oC + nb * a + b] * w[oWq + b]
        out[oFe + a] = s
    for a in range(nb):
        w[oWq + a] = 0.0  # reused: the internal part of the measured wrenches, object axes
    for b in range(nb):
        wmb = w[oWmb + b]
        for a in range(nb):
            w[oWq + a] += cf[oN + nb * a + b] * wmb
    ss = 0.0
    for a in range(nb):
        ss += w[oWq + a] * w[oWq + a]
    out[oFe + kc] = math.sqrt(ss)


@_phase
def _ee_phase(  # pragma: no cover - compiled
    p_ref: np.ndarray,
    R_ref: np.ndarray,
    tw_ref: np.ndarray,
    acc_ref: np.ndarray,
    H_obj: np.ndarray,
    x: np.ndarray,
    diagnostics: bool,
    cf: np.ndarray,
    ci: np.ndarray,
    out: np.ndarray,
    w: np.ndarray,
) -> int:
    """Steps 4-6 from Q_f (the output's slot) to the torques and diagnostics; returns the status of :func:`mic_tick`."""
    A = np.empty((6, 6))
    y = np.empty(6)
    z = np.empty(6)
    _reference_terms(tw_ref, acc_ref, cf, ci, out, w)
    status = 0
    for i in range(ci[Ix.N]):
        _ee_command(i, p_ref, R_ref, tw_ref, acc_ref, x, cf, ci, out, w)
        s = _arm_torque(i, x, cf, ci, out, w, A, y, z)
        if s > 0:
            return 1 + i
        if s < 0 and status == 0:
            status = -(1 + i)
    if diagnostics:
        _diagnostics(H_obj, x, cf, ci, out, w)
    return status


@kernel
def mic_tick(  # pragma: no cover - compiled
    p_ref: np.ndarray,
    R_ref: np.ndarray,
    tw_ref: np.ndarray,
    acc_ref: np.ndarray,
    H_obj: np.ndarray,
    tw_obj: np.ndarray,
    xdd_hat: np.ndarray,
    x: np.ndarray,
    M6: np.ndarray,
    F6: np.ndarray,
    Iw: np.ndarray,
    diagnostics: bool,
    cf: np.ndarray,
    ci: np.ndarray,
) -> tuple[np.ndarray, int]:
    """One MIC tick (see the module doc).

    Args (world-aligned, linear then angular): the reference (p [m], R, twist, acceleration), the measured object
    placement (homogeneous 4x4) and twist, the acceleration estimate for (A.5); the per-tick input ``x``: the
    measured wrist wrenches [N, N m] at the EE origins and per arm the fields of its
    :class:`mic_pin.core.arm.ArmKinematics` (EE placement 4x4, J (6, nv), C (nv), H^-1 (nv, nv), dJ/dt q_dot (6), q,
    v), row-major, where the arm's row of ``ci`` says (``ArmIx.X_*``); the object state's M (6x6, its mass block
    set), F_omega (6) and I_W (3x3) buffers (written); whether to compute the extra diagnostics; the packed
    constants and the integer table of :class:`controllers.mic_layout.KernelLayout`.

    The constants and the scratch are read through flat offsets rather than array views (a view costs a reference
    count: about as much as the arithmetic it would save writing).

    Returns:
        ``(out, status)``: the flat output (layout :attr:`KernelLayout.output
        <controllers.mic_layout.KernelLayout.output>`) and 0, or ``1 + i`` when arm i's task Cholesky failed (redo
        on the Python path), or ``-(1 + i)`` when arm i's torque is not finite, or ``-(1 + n)`` when the torques are
        finite but another entry of the output is not.
    """
    out = np.zeros(ci[Ix.SIZE_OUT])
    w = np.empty(ci[Ix.SIZE_W])
    _object_phase(p_ref, R_ref, tw_ref, acc_ref, H_obj, tw_obj, xdd_hat, x, M6, F6, Iw, cf, ci, out, w)
    _grasp_phase(H_obj, cf, ci, out, w)
    status = _ee_phase(p_ref, R_ref, tw_ref, acc_ref, H_obj, x, diagnostics, cf, ci, out, w)
    if status == 0:  # NaN iff an entry is NaN or inf (x * 0 = 0 for any finite x: no overflow)
        s = 0.0
        for k in range(out.size):
            s += out[k] * 0.0
        if not math.isfinite(s):
            status = -(1 + ci[Ix.N])
    return out, status


@kernel
def mic_object_tick(  # pragma: no cover - compiled
    p_ref: np.ndarray,
    R_ref: np.ndarray,
    tw_ref: np.ndarray,
    acc_ref: np.ndarray,
    H_obj: np.ndarray,
    tw_obj: np.ndarray,
    xdd_hat: np.ndarray,
    x: np.ndarray,
    M6: np.ndarray,
    F6: np.ndarray,
    Iw: np.ndarray,
    cf: np.ndarray,
    ci: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The first half of a two-phase tick (an internal-force solver between the halves).

    The object level up to the required object wrench. Returns ``(out, w)``: the output being filled and the
    scratch, whose slot ``W_WRENCH`` holds the wrench (6,) [N, N m] at the CoM, world-aligned. Then the caller
    writes Q_f into the output and calls :func:`mic_ee_tick`.
    """
    out = np.zeros(ci[Ix.SIZE_OUT])
    w = np.empty(ci[Ix.SIZE_W])
    _object_phase(p_ref, R_ref, tw_ref, acc_ref, H_obj, tw_obj, xdd_hat, x, M6, F6, Iw, cf, ci, out, w)
    return out, w


@kernel
def mic_ee_tick(  # pragma: no cover - compiled
    p_ref: np.ndarray,
    R_ref: np.ndarray,
    tw_ref: np.ndarray,
    acc_ref: np.ndarray,
    H_obj: np.ndarray,
    x: np.ndarray,
    diagnostics: bool,
    cf: np.ndarray,
    ci: np.ndarray,
    out: np.ndarray,
    w: np.ndarray,
) -> int:
    """The second half of a two-phase tick.

    From the Q_f the caller wrote into ``out`` to the torques and diagnostics (in ``out``); returns the status of
    :func:`mic_tick`.
    """
    return _ee_phase(p_ref, R_ref, tw_ref, acc_ref, H_obj, x, diagnostics, cf, ci, out, w)
