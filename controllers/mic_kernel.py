"""The compiled MIC tick: the whole law of :class:`controllers.mic.MIC` after the Pinocchio calls, in numba.

:meth:`MIC.compute <controllers.mic.MIC.compute>` takes this path when the layout allows it
(:func:`controllers.mic_layout.kernel_support`). With the paper's minimum-norm distribution (20) it is one kernel,
:func:`mic_tick`; with another internal-force solver (the friction-cone QP, say) or an F_int input the tick runs in
two compiled halves (:func:`mic_object_tick`, :func:`mic_ee_tick`) with the solver called in Python between them.
Python still does what is not arithmetic: the measurement check, each :meth:`mic_pin.core.arm.Arm.update` (the
Pinocchio calls), the reference sample, the estimator's acceleration (its history) and the output dictionary. The
kernel then evaluates the reference law of :class:`~controllers.mic.MIC` with scalar loops in place of its array
products (``tests/test_mic_kernel.py`` checks the two agree to round-off, tick by tick and in closed loop):

Every step runs on the layout's task rows, read from the integer table (never from the kernel's types, so one
specialization serves every layout): the object's mo rows (``ci[ROWS_O:]``: all six, or (x, y, theta_z) on a
``planar`` task) and each arm's m rows (``ArmIx.ROWS``: :data:`mic_pin.core.arm.TASK_ROWS`, ``full``, ``position``,
``planar`` or ``planar_position``), as the Python path selects them (``obj.rows``, ``ArmSlot.rows6``): vectors are
formed on the 6-D (linear, angular) rows, then their task rows kept.

1. the object model (13a, 13b) at the measured state: :math:`I_W = R I_b R^T`, :math:`F_\\omega = (0, \\omega
   \\times I_W \\omega)`, M and F_omega on the object task rows (into the scratch slots of which the controller
   hands views to its :meth:`~mic_pin.core.payload.ObjectModel.set_state`);
2. the object error, the total measured EE wrench at the CoM (:func:`_wrench_sum_at`) and :math:`\\hat F_c` (A.5),
   low-pass filtered when the estimator filters (its step, :meth:`~mic_pin.core.estimation.ContactForceEstimator.
   filter_gain`, and previous value come in the input ``x``);
3. the commanded acceleration (A.2) and the required object wrench, distributed by :math:`G^\\#` (20) through
   the grasp map's constant object-frame matrix (6n, mo) (or, in a two-phase tick, by the controller's solver);
   a compliant grasp's share moved from its grasp point to its EE origin (:func:`_compliant_shift`, as
   :meth:`~controllers.object_level.ObjectLevelController.object_level` does with
   :func:`~mic_pin.core.wrenches.shift_wrench`);
4. each EE's reference (25), errors and commanded acceleration (24b) on its rows with the object gains restricted
   to them (``ArmSlot.Minv``, ``Kd``, ``Kp``), the rigid-body image terms by :func:`_rigid_image`;
5. each arm's torque, :func:`controllers.base.task_torque`'s operational-space law on its m rows (Cholesky of the
   (m, m) :math:`J H^{-1} J^T + \\lambda^2 I`, J and :math:`\\dot J \\dot q` on its rows), and a finiteness check;
6. with diagnostics, F_e,req in grasp components and the internal part of the measured wrenches (a compliant
   grasp's moved to its grasp point; on a ``planar`` object task by :func:`_internal_on_rows`, as the Python path
   evaluates it there).

Euler (roll-pitch-yaw) object coordinates (MIC and OIC, ``ci[EULER]``): before the estimator (which reads the
model's x_dot and xdd_des), :func:`mic_euler_state` evaluates the coordinate maps of
:meth:`mic_pin.core.payload.ObjectModel.update` and :meth:`~mic_pin.core.payload.ObjectModel.error` (rpy, S, S_dot and
their inverses by :mod:`controllers.kernel_blocks`' ports of ``pin.rpy``; a singular attitude, pitch +-pi/2, returns
a status on which the controller redoes the tick on its Python path, which raises SingularityError) into the
scratch: M and F_omega (slots ``M``, ``F``), e, e_dot, xdd_des, S and S^-T (``W_EULER``); steps 1 and 2 then take
those in place of their angular evaluation, the measured torque enters (A.5) as S^T n, the required wrench's
generalised torque is turned into the physical one (S^-T n_g) before G# on a ``full`` task (on a ``planar`` task the
controller runs two phases: its Python path distributes by the explicit G in grasp components), and step 4's contact
terms are turned into physical ones (alpha = S dv_n for the rigid image, n_c = S^-T F_c,n for the paper's term), as
:meth:`controllers.mic.MIC._ee_targets` does (OIC's EE level: :mod:`controllers.oic_kernel`).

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

from controllers.kernel_blocks import (
    cholesky_inplace,
    cholesky_solve,
    kernel,
    log3,
    log3_flat,
    matrix_to_rpy,
    mul33,
    mul33t,
    rpy_jacobian,
    rpy_jacobian_inverse,
    rpy_jacobian_time_derivative,
)

__all__ = [
    "ANGULAR",
    "ARM_BASE",
    "BLOCKS_SHA256",
    "CF",
    "COMPLIANT",
    "EULER_PITCH_TOL",
    "POSTURE",
    "REDUNDANT",
    "TORQUE",
    "WF",
    "ArmIx",
    "Ix",
    "cholesky_inplace",
    "cholesky_solve",
    "log3",
    "log3_flat",
    "mic_ee_tick",
    "mic_euler_state",
    "mic_object_tick",
    "mic_tick",
]

#: sha256 of controllers/kernel_blocks.py, whose functions the kernels here compile in. numba's disk cache tracks only
#: this file: an edit of the blocks must come with an edit of this line, which invalidates the cached tick
#: (tests/test_mic_kernel_blocks.py checks the hash).
BLOCKS_SHA256 = "50aaf1ee33e20e56f78aa818a00f11313546b78983b1e8cf1f9ea2214e0bb34b"

# ---------------------------------------------------------------------------------------------------------------
# the MIC tick

#: :data:`mic_pin.core.payload._EULER_PITCH_TOL` written out (a global is frozen into the cached code; the tests check
#: the two agree): Euler coordinates are singular where |cos(pitch)| is below it
EULER_PITCH_TOL = 1e-6

#: per-arm flags (column ArmIx.FLAGS of the integer table)
REDUNDANT = 1
POSTURE = 2
COMPLIANT = 4  # a compliant grasp: Q_f moved from the grasp point to the EE origin (and back for the diagnostics)
ANGULAR = 8  # the arm's task has an angular row (its orientation error is needed)
TORQUE = 16  # the arm's grasp transmits torque (a pivot's measured torque is masked out of the internal force)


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
    ROT = 9  # a rotation (9): R_ref R^T, then R_des R_ee^T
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
    M = 99  # the object's M (13a) on its task rows (mo, mo), row-major, in a (36) slot: its mass block set once
    F = 135  # its F_omega (13b) on its task rows (mo), in a (6) slot
    IW = 141  # its I_W = R I_b R^T (9), row-major
    END = 150  # where the slots that depend on the arms begin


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
    X_FILTER = 22  # in the input x: the estimate's low-pass step [on (1 or 0), gain a, F_prev (mo)]
    C_POINTS = 23  # the grasp points in the object frame (n, 3)
    W_WREQ = 24  # (6n,) Q_f at the grasp points (before a compliant grasp's shift to its EE origin)
    MO = 25  # number of object task rows mo (6 full, 3 planar)
    ROWS_O = 26  # where in ci the object's task rows (mo indices into the 6-D (linear, angular)) start
    W_FC6 = 27  # (6,) F_c_hat on the 6-D rows (zero off the object task rows)
    W_E6 = 28  # (12,) an EE's 6-D reference twist (then its feedforward acceleration) and pose error
    X_REF = 29  # in the input x: the object reference (24): position, rotation (row-major), twist, acceleration
    W_EULER = 30  # (63,) Euler object coordinates (mic_euler_state): e (mo), e_dot (mo), xdd_des (6-D rows), S,
    # S^-T, rpy, rpy_dot, S_dot, x_dot (mo), xdd_des (mo); fields of 6, 9 or 3 at 0, 6, 12, 18, 27, 36, 39, 42, 51, 57
    EULER = 31  # 1 when the object coordinates are Euler (roll-pitch-yaw): the scratch's EULER slot is this tick's


class ArmIx(enum.IntEnum):
    """Columns of arm i's row of ``ci``, which starts at ``ARM_BASE + len(ArmIx) * i``.

    ``X_*`` are where the arm's measured wrench and :class:`~mic_pin.core.arm.ArmKinematics` fields start in the
    per-tick input ``x`` (each row-major: the EE placement (4, 4), J (m, nv), C (nv), H^-1 (nv, nv), dJ/dt q_dot (m),
    q (nq), v (nv); m the arm's task rows).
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
    M = 14  # its number of task rows m
    ROWS = 15  # where in ci its task rows (m indices into the 6-D (linear, angular)) start
    GAIN = 16  # start of its gains on its rows in the constants: [M^-1 k_d; M^-1 k_p]^T (2m, m), then M^-1 (m, m)
    QF = 17  # start of its Q_f on its task rows (m) in the output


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
def _world_inertia(  # pragma: no cover - compiled
    H_obj: np.ndarray, w0: float, w1: float, w2: float, cf: np.ndarray, w: np.ndarray
) -> tuple[float, float, float]:
    """I_W = R I_b R^T into the scratch's ``IW`` (row-major) and the gyroscopic torque w x I_W w, returned.

    ``(w0, w1, w2)``: the object's angular velocity [rad/s] (world-aligned).
    """
    oIt, oIw = WF.R_IB, WF.IW
    mul33(H_obj, cf, CF.I_BODY.value, w, oIt)  # R I_b (an int offset, as _ee_errors passes: one specialization)
    mul33t(w, oIt, H_obj, w, oIw)  # (R I_b) R^T
    h0 = w[oIw] * w0 + w[oIw + 1] * w1 + w[oIw + 2] * w2
    h1 = w[oIw + 3] * w0 + w[oIw + 4] * w1 + w[oIw + 5] * w2
    h2 = w[oIw + 6] * w0 + w[oIw + 7] * w1 + w[oIw + 8] * w2
    return w1 * h2 - w2 * h1, w2 * h0 - w0 * h2, w0 * h1 - w1 * h0


@kernel
def _object_dynamics(  # pragma: no cover - compiled
    H_obj: np.ndarray, tw_obj: np.ndarray, cf: np.ndarray, ci: np.ndarray, w: np.ndarray
) -> None:
    """Step 1: the object model at the measured state, I_W = R I_b R^T and F_omega = (0, w x I_W w).

    Into the scratch's object state slots (views of which the controller hands to its
    :meth:`~mic_pin.core.payload.ObjectModel.set_state`): I_W (3, 3) into ``IW``, M (mo, mo) into ``M`` and F_omega
    (mo,) into ``F`` (each row-major, on the object task rows): the angular entries are written (the caller set the
    mass block once), the linear entries of F_omega stay 0.
    """
    oIw, oM, oF6 = WF.IW, WF.M, WF.F
    g0, g1, g2 = _world_inertia(H_obj, tw_obj[3], tw_obj[4], tw_obj[5], cf, w)
    mo, oro = ci[Ix.MO], ci[Ix.ROWS_O]
    for a in range(mo):
        ra = ci[oro + a]
        if ra >= 3:
            w[oF6 + a] = g0 if ra == 3 else (g1 if ra == 4 else g2)
            for b in range(mo):
                rb = ci[oro + b]
                if rb >= 3:
                    w[oM + mo * a + b] = w[oIw + 3 * (ra - 3) + rb - 3]


@kernel
def _object_command(
    acc_ref: np.ndarray, cf: np.ndarray, ci: np.ndarray, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    """(A.2) on the object task rows: xdd_cmd = a_ref + K3 [e_dot, e, F_c_hat], K3 = [M^-1 k_d | M^-1 k_p | M^-1]."""
    oe, oed, ox, oF, oK3 = ci[Ix.O_E], ci[Ix.O_ED], ci[Ix.O_X], ci[Ix.O_F], CF.K3
    mo, oro = ci[Ix.MO], ci[Ix.ROWS_O]
    m3 = 3 * mo
    for a in range(mo):
        s = acc_ref[ci[oro + a]]
        if mo == 6:  # (a constant trip count: unrolled)
            for b in range(6):
                s += (
                    cf[oK3 + 18 * a + b] * out[oed + b]
                    + cf[oK3 + 18 * a + 6 + b] * out[oe + b]
                    + cf[oK3 + 18 * a + 12 + b] * out[oF + b]
                )
        else:
            for b in range(mo):
                s += (
                    cf[oK3 + m3 * a + b] * out[oed + b]
                    + cf[oK3 + m3 * a + mo + b] * out[oe + b]
                    + cf[oK3 + m3 * a + 2 * mo + b] * out[oF + b]
                )
        out[ox + a] = s


@kernel
def _euler_errors(ci: np.ndarray, out: np.ndarray, w: np.ndarray) -> None:  # pragma: no cover - compiled
    """Euler coordinates: e and e_dot on the object task rows from the scratch ``W_EULER`` into the output."""
    oe, oed, oEu = ci[Ix.O_E], ci[Ix.O_ED], ci[Ix.W_EULER]
    for a in range(ci[Ix.MO]):
        out[oe + a] = w[oEu + a]
        out[oed + a] = w[oEu + 6 + a]


@kernel
def _generalised_torque(ci: np.ndarray, w: np.ndarray, o: int) -> None:  # pragma: no cover - compiled
    """Euler coordinates: the torque rows of the wrench ``w[o:o + 6]`` as a generalised force, n <- S^T n."""
    oS = ci[Ix.W_EULER] + 18
    n0, n1, n2 = w[o + 3], w[o + 4], w[o + 5]
    for a in range(3):
        w[o + 3 + a] = w[oS + a] * n0 + w[oS + 3 + a] * n1 + w[oS + 6 + a] * n2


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
    cf: np.ndarray,
    ci: np.ndarray,
    out: np.ndarray,
    w: np.ndarray,
) -> None:
    """Steps 1-3 of the tick up to the required object wrench (scratch slot ``W_WRENCH``); see :func:`mic_tick`.

    On the object task rows (mo of them, ``ci[ROWS_O:]``): e, e_dot, F_c_hat and xdd_cmd in the output, the
    wrench on its 6-D rows (zero off the task rows) in the scratch.
    """
    oe, oed, ox, oF, oM, oF6 = ci[Ix.O_E], ci[Ix.O_ED], ci[Ix.O_X], ci[Ix.O_F], WF.M, WF.F
    mo, oro, oE6 = ci[Ix.MO], ci[Ix.ROWS_O], ci[Ix.W_E6]
    oFo, oRe, oWk, oWm, oWr = (
        CF.F_O,
        WF.ROT,
        WF.LOG3,
        WF.MEAS,
        WF.WRENCH,
    )
    euler = ci[Ix.EULER] != 0
    a_des = acc_ref
    if euler:  # M, F_omega, e, e_dot and xdd_des in Euler coordinates: the caller's (scratch M, F and EULER)
        _euler_errors(ci, out, w)
        a_des = w[ci[Ix.W_EULER] + 12 : ci[Ix.W_EULER] + 18]
    else:
        _object_dynamics(H_obj, tw_obj, cf, ci, w)
        # ---- 2. object error (6-D, then its task rows), measured EE wrench at the CoM, F_c_hat (A.5)
        for a in range(3):
            w[oE6 + a] = p_ref[a] - H_obj[a, 3]
        for a in range(3):
            for b in range(3):
                w[oRe + 3 * a + b] = R_ref[a, 0] * H_obj[b, 0] + R_ref[a, 1] * H_obj[b, 1] + R_ref[a, 2] * H_obj[b, 2]
        log3_flat(w, oRe, w, oE6 + 3, w[oWk : oWk + 12])
        for a in range(mo):
            ra = ci[oro + a]
            out[oe + a] = w[oE6 + ra]
            out[oed + a] = tw_ref[ra] - tw_obj[ra]
    _wrench_sum_at(x, ci, H_obj, w, ci[Ix.W_R_EE], oWm)
    if euler:
        _generalised_torque(ci, w, oWm)
    for a in range(mo):
        ra = ci[oro + a]
        s = 0.0
        for b in range(mo):
            s += w[oM + mo * a + b] * xdd_hat[b]
        out[oF + a] = s + (w[oF6 + a] - cf[oFo + ra] - w[oWm + ra])
    oFl = ci[Ix.X_FILTER]
    if x[oFl] != 0.0:  # the estimator's low-pass step F = F_prev + a (F_raw - F_prev)
        g = x[oFl + 1]
        for a in range(mo):
            p = x[oFl + 2 + a]
            out[oF + a] = p + g * (out[oF + a] - p)
    # ---- 3. (A.2) and the required object wrench; K3 = [M^-1 k_d | M^-1 k_p | M^-1] (mo, 3 mo)
    _object_command(a_des, cf, ci, out)
    for a in range(6):
        w[oWr + a] = 0.0
    for a in range(mo):
        s = 0.0
        for b in range(mo):
            s += w[oM + mo * a + b] * out[ox + b]
        w[oWr + ci[oro + a]] = s + w[oF6 + a] - cf[oFo + ci[oro + a]] - out[oF + a]


@kernel
def _grasp_phase(
    H_obj: np.ndarray, cf: np.ndarray, ci: np.ndarray, out: np.ndarray, w: np.ndarray
) -> None:  # pragma: no cover
    """The required object wrench distributed by G# (20) in the object frame.

    Q_f, world-aligned wrenches at the grasp points, into the output's Q_f slot. G# is (6n, mo): the wrench is
    turned into object axes on its 6-D rows, then its task rows are kept (as
    :meth:`mic_pin.core.grasp_matrix.GraspMatrix.solve_world`).
    """
    oP, oQ, oWr, oWb = ci[Ix.C_PINV], ci[Ix.O_Q], WF.WRENCH, WF.WRENCH_BODY
    mo, oro = ci[Ix.MO], ci[Ix.ROWS_O]
    for blk in range(0, 6, 3):  # (R^T f, R^T n)
        for a in range(3):
            w[oWb + blk + a] = (
                H_obj[0, a] * w[oWr + blk] + H_obj[1, a] * w[oWr + blk + 1] + H_obj[2, a] * w[oWr + blk + 2]
            )
    if ci[Ix.EULER] != 0 and mo == 6:  # a generalised torque n_g = S^T n: R^T n = R^T S^-T n_g instead
        oSit = ci[Ix.W_EULER] + 27
        n0, n1, n2 = w[oWr + 3], w[oWr + 4], w[oWr + 5]
        m0 = w[oSit] * n0 + w[oSit + 1] * n1 + w[oSit + 2] * n2
        m1 = w[oSit + 3] * n0 + w[oSit + 4] * n1 + w[oSit + 5] * n2
        m2 = w[oSit + 6] * n0 + w[oSit + 7] * n1 + w[oSit + 8] * n2
        for a in range(3):
            w[oWb + 3 + a] = H_obj[0, a] * m0 + H_obj[1, a] * m1 + H_obj[2, a] * m2
    for r in range(2 * ci[Ix.N]):  # per grasp, (f, n) at the grasp point: R (G#_b w_b)
        ob0 = 0.0
        ob1 = 0.0
        ob2 = 0.0
        if mo == 6:  # (a constant trip count: unrolled)
            for b in range(6):
                wbb = w[oWb + b]
                ob0 += cf[oP + 18 * r + b] * wbb
                ob1 += cf[oP + 18 * r + 6 + b] * wbb
                ob2 += cf[oP + 18 * r + 12 + b] * wbb
        else:
            for b in range(mo):
                wbb = w[oWb + ci[oro + b]]
                ob0 += cf[oP + mo * (3 * r) + b] * wbb
                ob1 += cf[oP + mo * (3 * r + 1) + b] * wbb
                ob2 += cf[oP + mo * (3 * r + 2) + b] * wbb
        for a in range(3):
            out[oQ + 3 * r + a] = H_obj[a, 0] * ob0 + H_obj[a, 1] * ob1 + H_obj[a, 2] * ob2


@kernel
def _compliant_shift(H_obj: np.ndarray, cf: np.ndarray, ci: np.ndarray, out: np.ndarray, w: np.ndarray) -> None:
    """Keep Q_f at the grasp points (scratch ``W_WREQ``) and move a compliant grasp's Q_f to its EE origin.

    :func:`mic_pin.core.wrenches.shift_wrench` from the grasp point (lever arm R p_i) to the EE origin r_i (scratch
    ``W_R_EE``): n += (R p_i - r_i) x f. Rigid and pivot grasps hold the EE origin on the grasp point: unchanged.
    """
    oQ, oWr, oP, oRee = ci[Ix.O_Q], ci[Ix.W_WREQ], ci[Ix.C_POINTS], ci[Ix.W_R_EE]
    for i in range(ci[Ix.N]):
        q = oQ + 6 * i
        for a in range(6):
            w[oWr + 6 * i + a] = out[q + a]
        if _arm(ci, i, ArmIx.FLAGS) & COMPLIANT:
            p0, p1, p2 = cf[oP + 3 * i], cf[oP + 3 * i + 1], cf[oP + 3 * i + 2]
            d0 = H_obj[0, 0] * p0 + H_obj[0, 1] * p1 + H_obj[0, 2] * p2 - w[oRee + 3 * i]
            d1 = H_obj[1, 0] * p0 + H_obj[1, 1] * p1 + H_obj[1, 2] * p2 - w[oRee + 3 * i + 1]
            d2 = H_obj[2, 0] * p0 + H_obj[2, 1] * p1 + H_obj[2, 2] * p2 - w[oRee + 3 * i + 2]
            f0, f1, f2 = out[q], out[q + 1], out[q + 2]
            out[q + 3] += d1 * f2 - d2 * f1
            out[q + 4] += d2 * f0 - d0 * f2
            out[q + 5] += d0 * f1 - d1 * f0


@kernel
def _reference_terms(  # pragma: no cover - compiled
    tw_ref: np.ndarray, acc_ref: np.ndarray, cf: np.ndarray, ci: np.ndarray, out: np.ndarray, w: np.ndarray
) -> None:
    """Step 4's terms common to every arm: [w]x, Ka = [al]x + [w]x^2, F_c_hat, dv = M_des^-1 F_c_hat, [dv_n]x.

    F_c_hat and dv on the 6-D rows (zero off the object task rows).
    """
    oKw, oKa, oDv, oMi, oF, oFc = WF.KW, WF.KA, WF.DV, CF.MINV, ci[Ix.O_F], ci[Ix.W_FC6]
    mo, oro = ci[Ix.MO], ci[Ix.ROWS_O]
    _skew_into(tw_ref[3], tw_ref[4], tw_ref[5], w, oKw)
    _skew_into(acc_ref[3], acc_ref[4], acc_ref[5], w, oKa)
    for a in range(3):  # a + al x r + w x (w x r) = a + Ka r
        for b in range(3):
            w[oKa + 3 * a + b] += (
                w[oKw + 3 * a] * w[oKw + b] + w[oKw + 3 * a + 1] * w[oKw + 3 + b] + w[oKw + 3 * a + 2] * w[oKw + 6 + b]
            )
    for a in range(6):
        w[oFc + a] = 0.0
    for b in range(mo):
        w[oFc + ci[oro + b]] = out[oF + b]
    for a in range(6):  # (M^-1 is held on the 6-D rows, zero off the task rows)
        s = 0.0
        for b in range(6):
            s += cf[oMi + 6 * a + b] * w[oFc + b]
        w[oDv + a] = s
    if ci[Ix.EULER] != 0:  # to physical coordinates: alpha = S dv_n, n_c = S^-T F_c,n (the generalised torque's)
        oS = ci[Ix.W_EULER] + 18
        oSit = oS + 9
        d0, d1, d2 = w[oDv + 3], w[oDv + 4], w[oDv + 5]
        c0, c1, c2 = w[oFc + 3], w[oFc + 4], w[oFc + 5]
        for a in range(3):
            w[oDv + 3 + a] = w[oS + 3 * a] * d0 + w[oS + 3 * a + 1] * d1 + w[oS + 3 * a + 2] * d2
            w[oFc + 3 + a] = w[oSit + 3 * a] * c0 + w[oSit + 3 * a + 1] * c1 + w[oSit + 3 * a + 2] * c2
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
    """Step 4 for arm i: its EE reference (25), errors X_i (output) and commanded acceleration (24b) (``W_XDD``).

    The reference twist, pose error and feedforward are formed on the 6-D rows (scratch ``W_E6``, the orientation
    error only when the arm has an angular row), then the arm's m task rows are kept, as
    :meth:`controllers.mic.MIC._ee_level`.
    """
    m, orow, oG = _arm(ci, i, ArmIx.M), _arm(ci, i, ArmIx.ROWS), _arm(ci, i, ArmIx.GAIN)
    oE6, oRd, oXa, oXi = ci[Ix.W_E6], WF.RD, WF.XDD.value, _arm(ci, i, ArmIx.X)  # (oXa an int: one _rigid_image)
    _ee_errors(i, p_ref, R_ref, tw_ref, x, cf, ci, out, w)
    rd0, rd1, rd2 = w[oRd], w[oRd + 1], w[oRd + 2]
    rigid = ci[Ix.RIGID] != 0
    oDv = WF.DV
    for a in range(6):  # the feedforward a_ref + Ka r (+ Gamma_i(dv) = dv + dv_n x r_e), 6-D, over the twist
        w[oE6 + a] = acc_ref[a] + w[oDv + a] if rigid else acc_ref[a]
    _rigid_image(w, WF.KA, rd0, rd1, rd2, w, oE6)
    if rigid:
        oRee = ci[Ix.W_R_EE] + 3 * i
        _rigid_image(w, WF.KDV, w[oRee], w[oRee + 1], w[oRee + 2], w, oE6)
    for a in range(m):  # xdd_i = feedforward + [k_d, k_p] X_i (+ M_des,i^-1 F_c_hat on the rows: the paper's (24b))
        w[oXa + a] = w[oE6 + ci[orow + a]]
    if m == 6:  # (a constant trip count: unrolled)
        for k in range(12):
            xk = out[oXi + k]
            for a in range(6):
                w[oXa + a] += xk * cf[oG + 6 * k + a]
    else:
        for k in range(2 * m):
            xk = out[oXi + k]
            for a in range(m):
                w[oXa + a] += xk * cf[oG + m * k + a]
    if not rigid:
        oMi, oFc = oG + 2 * m * m, ci[Ix.W_FC6]
        for a in range(m):
            s = 0.0
            for b in range(m):
                s += cf[oMi + m * a + b] * w[oFc + ci[orow + b]]
            w[oXa + a] += s


@kernel
def _ee_errors(  # pragma: no cover - compiled
    i: int,
    p_ref: np.ndarray,
    R_ref: np.ndarray,
    tw_ref: np.ndarray,
    x: np.ndarray,
    cf: np.ndarray,
    ci: np.ndarray,
    out: np.ndarray,
    w: np.ndarray,
) -> None:
    """Arm i's EE reference lever arm r_d (``WF.RD``) and errors X_i on its task rows (output ``ArmIx.X``)."""
    oHe, oJ, oV, nvi = _arm(ci, i, ArmIx.X_HE), _arm(ci, i, ArmIx.X_J), _arm(ci, i, ArmIx.X_V), _arm(ci, i, ArmIx.NV)
    m, orow, fl = _arm(ci, i, ArmIx.M), _arm(ci, i, ArmIx.ROWS), _arm(ci, i, ArmIx.FLAGS)
    oT, oR, oE6 = ci[Ix.C_OFF_T] + 3 * i, ci[Ix.C_OFF_R] + 9 * i, ci[Ix.W_E6]
    oRd, oRdd, oRe, oWk = WF.RD, WF.RDES, WF.ROT, WF.LOG3
    oXi = _arm(ci, i, ArmIx.X)
    for a in range(3):  # r_d = R_ref p_off, the lever arm of the EE reference
        w[oRd + a] = R_ref[a, 0] * cf[oT] + R_ref[a, 1] * cf[oT + 1] + R_ref[a, 2] * cf[oT + 2]
    rd0, rd1, rd2 = w[oRd], w[oRd + 1], w[oRd + 2]
    for a in range(3):  # the reference twist (v + w x r, w) and the position error
        w[oE6 + a] = tw_ref[a]
        w[oE6 + 3 + a] = tw_ref[3 + a]
        w[oE6 + 6 + a] = p_ref[a] + w[oRd + a] - x[oHe + 4 * a + 3]
    _rigid_image(w, WF.KW, rd0, rd1, rd2, w, oE6)
    if fl & ANGULAR:  # orientation error log3(R_ref R_off R_ee^T)
        mul33(R_ref, cf, oR, w, oRdd)  # R_des = R_ref R_off
        _mul33t_h(w, oRdd, x, oHe, w, oRe)  # R_des R_ee^T
        log3_flat(w, oRe, w, oE6 + 9, w[oWk : oWk + 12])
    else:
        for a in range(3):
            w[oE6 + 9 + a] = 0.0
    for a in range(m):  # X_i = [twist error (twist_ref - J v), pose error] on the task rows
        ra = ci[orow + a]
        out[oXi + a] = w[oE6 + ra]
        out[oXi + m + a] = w[oE6 + 6 + ra]
    for k in range(nvi):  # - J v (loops ordered for independent accumulations; a constant trip count when m = 6)
        vk = x[oV + k]
        if m == 6:
            for a in range(6):
                out[oXi + a] -= x[oJ + nvi * a + k] * vk
        else:
            for a in range(m):
                out[oXi + a] -= x[oJ + nvi * a + k] * vk


@kernel
def _task_matrix(  # pragma: no cover - compiled
    i: int, x: np.ndarray, cf: np.ndarray, ci: np.ndarray, w: np.ndarray, A: np.ndarray
) -> None:
    """Arm i's H^-1 J^T and the lower triangle of J H^-1 J^T + damping^2 I (m, m) into A.

    H^-1 J^T (nv, m) goes into the scratch ``W_HJ`` with a row stride of 6.
    """
    oJ, oHi, nvi, m = _arm(ci, i, ArmIx.X_J), _arm(ci, i, ArmIx.X_HI), _arm(ci, i, ArmIx.NV), _arm(ci, i, ArmIx.M)
    oHJ = ci[Ix.W_HJ]
    if m == 6:  # (the same loops with a constant trip count, which the compiler unrolls: the full task's hot path)
        for a in range(nvi):
            for b in range(6):
                w[oHJ + 6 * a + b] = 0.0
            for k in range(nvi):
                h = x[oHi + nvi * a + k]
                for b in range(6):
                    w[oHJ + 6 * a + b] += h * x[oJ + nvi * b + k]
    else:
        for a in range(nvi):
            for b in range(m):
                w[oHJ + 6 * a + b] = 0.0
            for k in range(nvi):
                h = x[oHi + nvi * a + k]
                for b in range(m):
                    w[oHJ + 6 * a + b] += h * x[oJ + nvi * b + k]
    d2 = cf[ci[Ix.C_DAMP2] + i]
    for a in range(6 if m == 6 else m):  # (the factorisation reads only the lower triangle)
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
    m = _arm(ci, i, ArmIx.M)
    oHJ, oT0, oXa = ci[Ix.W_HJ], ci[Ix.W_T0], WF.XDD
    for a in range(m):
        y[a] = w[oXa + a] - x[oDJ + a]
    for k in range(nvi):
        w[oT0 + k] = 0.0
    if fl & REDUNDANT:
        if fl & POSTURE:  # tau_0 = kp (q0 - q) - kd v through the null space
            for k in range(nvi):
                t0k = cf[op + nqi + k] * (cf[op + k] - x[oQ + k]) - cf[op + nqi + nvi + k] * x[oV + k]
                w[oT0 + k] = t0k
                if m == 6:  # (a constant trip count: unrolled)
                    for a in range(6):
                        y[a] -= t0k * w[oHJ + 6 * k + a]
                else:
                    for a in range(m):
                        y[a] -= t0k * w[oHJ + 6 * k + a]
    else:
        for k in range(nvi):
            ck = x[oC + k]
            for a in range(m):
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
    """Step 5 for arm i, :func:`controllers.base.task_torque`'s operational-space law on its m task rows.

    ``A`` is an (m, m) work matrix, ``y`` and ``z`` (6,) work vectors. Writes
    the torques and Q_f on the task rows (from the grasp wrench's 6-D rows) into the output. Returns 0, 1 when the
    task Cholesky failed, -1 when the torque is not finite.
    """
    oJ, oC, m = _arm(ci, i, ArmIx.X_J), _arm(ci, i, ArmIx.X_C), _arm(ci, i, ArmIx.M)
    nvi, fl, ot = _arm(ci, i, ArmIx.NV), _arm(ci, i, ArmIx.FLAGS), _arm(ci, i, ArmIx.TAU)
    _task_matrix(i, x, cf, ci, w, A)
    _task_rhs(i, x, cf, ci, w, y)
    if not cholesky_inplace(A):
        return 1
    cholesky_solve(A, y, z)
    oQ, oQf, orow, oT0 = ci[Ix.O_Q] + 6 * i, _arm(ci, i, ArmIx.QF), _arm(ci, i, ArmIx.ROWS), ci[Ix.W_T0]
    for a in range(m):  # Q_f on the task rows (at the EE origin: _compliant_shift moved a compliant grasp's)
        q = out[oQ + ci[orow + a]]
        out[oQf + a] = q
        z[a] += q
    for k in range(nvi):
        out[ot + k] = (x[oC + k] + w[oT0 + k]) if fl & REDUNDANT else 0.0
    for a in range(6 if m == 6 else m):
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
    """Step 6: F_e,req in grasp components and the norm of the internal part of the measured wrenches.

    Both at the grasp points: Q_f before :func:`_compliant_shift` (scratch ``W_WREQ``), and the measured wrenches
    moved there from a compliant grasp's EE origin (n += (r_i - R p_i) x f).
    """
    n, kc = ci[Ix.N], ci[Ix.K]
    nb = 6 * n
    oC, oN, oQ, oFe, oWq, oWmb = ci[Ix.C_COMP], ci[Ix.C_INTERNAL], ci[Ix.W_WREQ], ci[Ix.O_FE], ci[Ix.W_WQ], ci[Ix.W_WMB]
    oP, oRee, oM = ci[Ix.C_POINTS], ci[Ix.W_R_EE], WF.XDD
    for i in range(n):  # the measured wrench at the grasp point (scratch XDD, free after the arms' torques)
        oW = _arm(ci, i, ArmIx.X_W)
        for a in range(6):
            w[oM + a] = x[oW + a]
        if _arm(ci, i, ArmIx.FLAGS) & COMPLIANT:
            p0, p1, p2 = cf[oP + 3 * i], cf[oP + 3 * i + 1], cf[oP + 3 * i + 2]
            d0 = w[oRee + 3 * i] - (H_obj[0, 0] * p0 + H_obj[0, 1] * p1 + H_obj[0, 2] * p2)
            d1 = w[oRee + 3 * i + 1] - (H_obj[1, 0] * p0 + H_obj[1, 1] * p1 + H_obj[1, 2] * p2)
            d2 = w[oRee + 3 * i + 2] - (H_obj[2, 0] * p0 + H_obj[2, 1] * p1 + H_obj[2, 2] * p2)
            f0, f1, f2 = w[oM], w[oM + 1], w[oM + 2]
            w[oM + 3] += d1 * f2 - d2 * f1
            w[oM + 4] += d2 * f0 - d0 * f2
            w[oM + 5] += d0 * f1 - d1 * f0
        for blk in range(0, 6, 3):  # the required and the measured wrenches in object axes
            r = 2 * i + blk // 3
            for a in range(3):
                w[oWq + 3 * r + a] = (
                    H_obj[0, a] * w[oQ + 3 * r] + H_obj[1, a] * w[oQ + 3 * r + 1] + H_obj[2, a] * w[oQ + 3 * r + 2]
                )
                w[oWmb + 3 * r + a] = (
                    H_obj[0, a] * w[oM + blk] + H_obj[1, a] * w[oM + blk + 1] + H_obj[2, a] * w[oM + blk + 2]
                )
    for a in range(kc):  # F_e,req components
        s = 0.0
        for b in range(nb):
            s += cf[oC + nb * a + b] * w[oWq + b]
        out[oFe + a] = s
    if ci[Ix.MO] < 6:
        out[oFe + kc] = _internal_on_rows(H_obj, cf, ci, w)
        return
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


@kernel
def _internal_on_rows(
    H_obj: np.ndarray, cf: np.ndarray, ci: np.ndarray, w: np.ndarray
) -> float:  # pragma: no cover - compiled
    """The internal force on an object task of mo < 6 rows: the norm of W - G#(G W), G W on the task rows.

    As :meth:`mic_pin.core.grasp_matrix.GraspMatrix.internal_norm` evaluates it there: the total G W is taken on the
    task rows in the world. W: the measured wrenches at the grasp points in object axes (scratch ``W_WMB``), a
    pivot's torque masked; the norm is taken in object axes (rotation invariant).
    """
    n, mo, oro = ci[Ix.N], ci[Ix.MO], ci[Ix.ROWS_O]
    oWmb, oP, oPi, oT, oU = ci[Ix.W_WMB], ci[Ix.C_POINTS], ci[Ix.C_PINV], WF.WRENCH_BODY, WF.MEAS
    for a in range(6):
        w[oT + a] = 0.0
    for i in range(n):  # the total at the CoM, object axes: (sum f, sum t n + p x f)
        t = 1.0 if _arm(ci, i, ArmIx.FLAGS) & TORQUE else 0.0
        o = oWmb + 6 * i
        f0, f1, f2 = w[o], w[o + 1], w[o + 2]
        p0, p1, p2 = cf[oP + 3 * i], cf[oP + 3 * i + 1], cf[oP + 3 * i + 2]
        w[oT] += f0
        w[oT + 1] += f1
        w[oT + 2] += f2
        w[oT + 3] += t * w[o + 3] + p1 * f2 - p2 * f1
        w[oT + 4] += t * w[o + 4] + p2 * f0 - p0 * f2
        w[oT + 5] += t * w[o + 5] + p0 * f1 - p1 * f0
    for blk in range(0, 6, 3):  # to the world, where the task rows are kept
        for a in range(3):
            w[oU + blk + a] = H_obj[a, 0] * w[oT + blk] + H_obj[a, 1] * w[oT + blk + 1] + H_obj[a, 2] * w[oT + blk + 2]
    for k in range(6):
        keep = False
        for b in range(mo):
            keep = keep or ci[oro + b] == k
        if not keep:
            w[oU + k] = 0.0
    for blk in range(0, 6, 3):  # back to object axes
        for a in range(3):
            w[oT + blk + a] = H_obj[0, a] * w[oU + blk] + H_obj[1, a] * w[oU + blk + 1] + H_obj[2, a] * w[oU + blk + 2]
    ss = 0.0
    for r in range(2 * n):  # W - G# (the total's task rows), per grasp (f, n)
        t = 1.0 if (r % 2 == 0 or _arm(ci, r // 2, ArmIx.FLAGS) & TORQUE) else 0.0
        for a in range(3):
            s = 0.0
            for b in range(mo):
                s += cf[oPi + mo * (3 * r + a) + b] * w[oT + ci[oro + b]]
            v = t * w[oWmb + 3 * r + a] - s
            ss += v * v
    return math.sqrt(ss)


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
    _compliant_shift(H_obj, cf, ci, out, w)
    _reference_terms(tw_ref, acc_ref, cf, ci, out, w)
    status = 0
    for i in range(ci[Ix.N]):
        _ee_command(i, p_ref, R_ref, tw_ref, acc_ref, x, cf, ci, out, w)
        m = _arm(ci, i, ArmIx.M)
        s = _arm_torque(i, x, cf, ci, out, w, A if m == 6 else np.empty((m, m)), y, z)
        if s > 0:
            return 1 + i
        if s < 0 and status == 0:
            status = -(1 + i)
    if diagnostics:
        _diagnostics(H_obj, x, cf, ci, out, w)
    return status


@kernel
def _clear(out: np.ndarray, size: int) -> None:  # pragma: no cover - compiled
    """``out[:size] = 0`` (the caller's fresh output: the slots a tick does not write read 0)."""
    for k in range(size):
        out[k] = 0.0


@kernel
def reference_views(
    x: np.ndarray, ci: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """The object reference in the input ``x`` (its ``REF`` slot): views of p (3,), R (3, 3), twist (6,), acc (6,)."""
    o = ci[Ix.X_REF]
    return x[o : o + 3], x[o + 3 : o + 12].reshape((3, 3)), x[o + 12 : o + 18], x[o + 18 : o + 24]


@kernel
def mic_tick(  # pragma: no cover - compiled
    H_obj: np.ndarray,
    tw_obj: np.ndarray,
    xdd_hat: np.ndarray,
    x: np.ndarray,
    diagnostics: bool,
    cf: np.ndarray,
    ci: np.ndarray,
    out: np.ndarray,
    w: np.ndarray,
) -> int:
    """One MIC tick (see the module doc).

    Args (world-aligned, linear then angular): the measured object placement (homogeneous 4x4) and twist, the
    acceleration estimate for (A.5); the per-tick input ``x``: the measured wrist wrenches [N, N m] at the EE origins
    and per arm the fields of its :class:`mic_pin.core.arm.ArmKinematics` (EE placement 4x4, J (6, nv), C (nv), H^-1
    (nv, nv), dJ/dt q_dot (6), q, v), row-major, where the arm's row of ``ci`` says (``ArmIx.X_*``), and the object
    reference (p [m], R row-major, twist, acceleration) in its ``REF`` slot (:func:`reference_views`); whether to
    compute the extra diagnostics; the packed constants and the integer table of
    :class:`controllers.mic_layout.KernelLayout`; the output ``out`` (length ``ci[SIZE_OUT]``, any content: cleared,
    then filled; layout :attr:`KernelLayout.output
    <controllers.mic_layout.KernelLayout.output>`) and the scratch ``w`` (length ``ci[SIZE_W]``, the controller's
    own, kept across ticks: its slots ``M``, ``F``, ``IW`` hold the object state M (the mass block set by the
    caller), F_omega and I_W, rewritten here; every other slot is written before it is read).

    The constants and the scratch are read through flat offsets rather than array views (a view costs a reference
    count: about as much as the arithmetic it would save writing). The caller allocates the output (a fresh array
    per tick, of which its torques and diagnostics are views) and owns the scratch: a call allocates nothing and
    returns a bare int (no tuple to box).

    Returns:
        0, or ``1 + i`` when arm i's task Cholesky failed (redo on the Python path), or ``-(1 + i)`` when arm i's
        torque is not finite, or ``-(1 + n)`` when the torques are finite but another entry of the output is not.
    """
    p_ref, R_ref, tw_ref, acc_ref = reference_views(x, ci)
    _clear(out, ci[Ix.SIZE_OUT])
    _object_phase(p_ref, R_ref, tw_ref, acc_ref, H_obj, tw_obj, xdd_hat, x, cf, ci, out, w)
    _grasp_phase(H_obj, cf, ci, out, w)
    status = _ee_phase(p_ref, R_ref, tw_ref, acc_ref, H_obj, x, diagnostics, cf, ci, out, w)
    if status == 0:  # NaN iff an entry is NaN or inf (x * 0 = 0 for any finite x: no overflow)
        s = 0.0
        for k in range(out.size):
            s += out[k] * 0.0
        if not math.isfinite(s):
            status = -(1 + ci[Ix.N])
    return status


@kernel
def mic_object_tick(  # pragma: no cover - compiled
    H_obj: np.ndarray,
    tw_obj: np.ndarray,
    xdd_hat: np.ndarray,
    x: np.ndarray,
    cf: np.ndarray,
    ci: np.ndarray,
    out: np.ndarray,
    w: np.ndarray,
) -> None:
    """The first half of a two-phase tick (an internal-force solver between the halves); arguments as :func:`mic_tick`.

    The object level up to the required object wrench: the output ``out`` cleared and filled so far, the scratch
    ``w``'s slot ``W_WRENCH`` holding the wrench (6,) [N, N m] at the CoM, world-aligned. Then the caller writes Q_f
    into the output and calls :func:`mic_ee_tick` (or :func:`controllers.oic_kernel.oic_ee_tick`) on both.
    """
    p_ref, R_ref, tw_ref, acc_ref = reference_views(x, ci)
    _clear(out, ci[Ix.SIZE_OUT])
    _object_phase(p_ref, R_ref, tw_ref, acc_ref, H_obj, tw_obj, xdd_hat, x, cf, ci, out, w)


@kernel
def mic_ee_tick(  # pragma: no cover - compiled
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
    p_ref, R_ref, tw_ref, acc_ref = reference_views(x, ci)
    return _ee_phase(p_ref, R_ref, tw_ref, acc_ref, H_obj, x, diagnostics, cf, ci, out, w)


@kernel
def _wrap_angle(d: float) -> float:  # pragma: no cover - compiled
    """``np.mod(d + pi, 2 pi) - pi`` as NumPy evaluates it (fmod, then the divisor's sign): d wrapped to [-pi, pi)."""
    b = 2.0 * math.pi
    m = np.fmod(d + math.pi, b)
    if m != 0.0:
        if m < 0.0:
            m += b
    else:
        m = 0.0
    return m - math.pi


@kernel
def mic_euler_state(  # pragma: no cover - compiled
    H_obj: np.ndarray, tw_obj: np.ndarray, x: np.ndarray, cf: np.ndarray, ci: np.ndarray, w: np.ndarray
) -> int:
    """Euler (roll-pitch-yaw) object coordinates at the measured state and the reference (``REF`` slot of ``x``).

    What :meth:`mic_pin.core.payload.ObjectModel.update` and :meth:`~mic_pin.core.payload.ObjectModel.error`
    evaluate, into the scratch: rpy, S (world), rpy_dot = S^-1 omega, S_dot, S^-T, the x_dot and the errors on the
    task rows (slot ``W_EULER``, :class:`Ix`), M's angular block S^T I_W S and F_omega's S^T (omega x I_W omega + I_W
    S_dot rpy_dot) on the task rows (slots ``M``, ``F``), I_W (``IW``); the reference converted with its own S_d
    (rpy_dot_d = S_d^-1 omega_d, xdd_des = S_d^-1 (alpha_d - S_dot_d rpy_dot_d)), the angle error wrapped.

    Returns:
        0, 1 when the measured attitude is singular (|cos(pitch)| < :data:`EULER_PITCH_TOL`), 2 when the reference's
        is (the caller redoes the tick on the Python path, which raises SingularityError).
    """
    p_ref, R_ref, tw_ref, acc_ref = reference_views(x, ci)
    oEu = ci[Ix.W_EULER]
    oS, oSit, oSd, oT = oEu + 18, oEu + 27, oEu + 42, WF.ROT
    r, p, y = matrix_to_rpy(H_obj)
    if abs(math.cos(p)) < EULER_PITCH_TOL:
        return 1
    rd, pd, yd = matrix_to_rpy(R_ref)
    if abs(math.cos(pd)) < EULER_PITCH_TOL:
        return 2
    # ---- the measured state
    rpy_jacobian(p, y, w, oS)
    rpy_jacobian_inverse(p, y, w, oT)
    for a in range(3):
        for b in range(3):
            w[oSit + 3 * a + b] = w[oT + 3 * b + a]
    w0, w1, w2 = tw_obj[3], tw_obj[4], tw_obj[5]
    for a in range(3):
        w[oEu + 39 + a] = w[oT + 3 * a] * w0 + w[oT + 3 * a + 1] * w1 + w[oT + 3 * a + 2] * w2
    w[oEu + 36], w[oEu + 37], w[oEu + 38] = r, p, y
    q0, q1, q2 = w[oEu + 39], w[oEu + 40], w[oEu + 41]
    rpy_jacobian_time_derivative(p, y, q1, q2, w, oSd)
    oIw, oM, oF = WF.IW, WF.M, WF.F
    g0, g1, g2 = _world_inertia(H_obj, w0, w1, w2, cf, w)
    d0 = w[oSd] * q0 + w[oSd + 1] * q1 + w[oSd + 2] * q2  # S_dot rpy_dot
    d1 = w[oSd + 3] * q0 + w[oSd + 4] * q1 + w[oSd + 5] * q2
    d2 = w[oSd + 6] * q0 + w[oSd + 7] * q1 + w[oSd + 8] * q2
    u0 = g0 + (w[oIw] * d0 + w[oIw + 1] * d1 + w[oIw + 2] * d2)
    u1 = g1 + (w[oIw + 3] * d0 + w[oIw + 4] * d1 + w[oIw + 5] * d2)
    u2 = g2 + (w[oIw + 6] * d0 + w[oIw + 7] * d1 + w[oIw + 8] * d2)
    oK, oE6 = WF.KA, ci[Ix.W_E6]  # (KA: S^T I_W; E6: F's angular rows, then the errors; both rewritten later)
    for a in range(3):
        for b in range(3):
            w[oK + 3 * a + b] = w[oS + a] * w[oIw + b] + w[oS + 3 + a] * w[oIw + 3 + b] + w[oS + 6 + a] * w[oIw + 6 + b]
        w[oE6 + a] = w[oS + a] * u0 + w[oS + 3 + a] * u1 + w[oS + 6 + a] * u2
    mo, oro = ci[Ix.MO], ci[Ix.ROWS_O]
    for a in range(mo):
        ra = ci[oro + a]
        w[oEu + 51 + a] = tw_obj[ra] if ra < 3 else w[oEu + 36 + ra]
        if ra >= 3:
            w[oF + a] = w[oE6 + ra - 3]
            for b in range(mo):
                rb = ci[oro + b]
                if rb >= 3:
                    k = rb - 3
                    w[oM + mo * a + b] = (
                        w[oK + 3 * (ra - 3)] * w[oS + k]
                        + w[oK + 3 * (ra - 3) + 1] * w[oS + 3 + k]
                        + w[oK + 3 * (ra - 3) + 2] * w[oS + 6 + k]
                    )
    # ---- the reference, with its own S_d
    oTi, oTd = WF.RDES, WF.KDV
    rpy_jacobian_inverse(pd, yd, w, oTi)
    v0, v1, v2 = tw_ref[3], tw_ref[4], tw_ref[5]
    e0 = w[oTi] * v0 + w[oTi + 1] * v1 + w[oTi + 2] * v2  # rpy_dot_d
    e1 = w[oTi + 3] * v0 + w[oTi + 4] * v1 + w[oTi + 5] * v2
    e2 = w[oTi + 6] * v0 + w[oTi + 7] * v1 + w[oTi + 8] * v2
    rpy_jacobian_time_derivative(pd, yd, e1, e2, w, oTd)
    c0 = acc_ref[3] - (w[oTd] * e0 + w[oTd + 1] * e1 + w[oTd + 2] * e2)
    c1 = acc_ref[4] - (w[oTd + 3] * e0 + w[oTd + 4] * e1 + w[oTd + 5] * e2)
    c2 = acc_ref[5] - (w[oTd + 6] * e0 + w[oTd + 7] * e1 + w[oTd + 8] * e2)
    oX = oEu + 12
    for a in range(3):
        w[oE6 + a] = p_ref[a] - H_obj[a, 3]
        w[oE6 + 6 + a] = tw_ref[a] - tw_obj[a]
        w[oX + a] = acc_ref[a]
        w[oX + 3 + a] = w[oTi + 3 * a] * c0 + w[oTi + 3 * a + 1] * c1 + w[oTi + 3 * a + 2] * c2
    w[oE6 + 3], w[oE6 + 4], w[oE6 + 5] = _wrap_angle(rd - r), _wrap_angle(pd - p), _wrap_angle(yd - y)
    w[oE6 + 9], w[oE6 + 10], w[oE6 + 11] = e0 - q0, e1 - q1, e2 - q2
    for a in range(mo):
        ra = ci[oro + a]
        w[oEu + a] = w[oE6 + ra]
        w[oEu + 6 + a] = w[oE6 + 6 + ra]
        w[oEu + 57 + a] = w[oX + ra]
    return 0
