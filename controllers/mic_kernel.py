"""The compiled MIC tick: the whole law of :class:`controllers.mic.MIC` after the Pinocchio calls, in one numba kernel.

:meth:`MIC.compute <controllers.mic.MIC.compute>` takes this path when the layout allows it (see
:func:`kernel_support`): every arm on a ``full`` task, angular object coordinates, unit task weights, rigid or
pivot grasps, and an estimator whose estimate is (A.5) of its
:meth:`~mic_pin.core.estimation.ContactForceEstimator.acceleration` without a filter. With the paper's minimum-norm
distribution (20) it is one kernel, :func:`mic_tick`; with another internal-force solver (the friction-cone QP,
say) or an F_int input the tick runs in two compiled halves (:func:`mic_object_tick`, :func:`mic_ee_tick`) with
the solver called in Python between them. Python still does what is not arithmetic: the measurement check, each
:meth:`mic_pin.core.arm.Arm.update` (the Pinocchio calls), the reference sample, the estimator's acceleration (its
history) and the output dictionary. The kernel then evaluates, with the same formulas as the Python path but
scalar loops in place of its array products (``tests/test_mic_kernel.py`` checks the two agree to round-off,
tick by tick and in closed loop):

1. the object model (13a, 13b) at the measured state: :math:`I_W = R I_b R^T`, :math:`F_\\omega = (0, \\omega
   \\times I_W \\omega)` (written into the :class:`~mic_pin.core.payload.ObjectModel`'s own M and F_omega buffers);
2. the object error, the total measured EE wrench at the CoM and :math:`\\hat F_c` (A.5);
3. the commanded acceleration (A.2) and the required object wrench, distributed by :math:`G^\\#` (20) through
   the grasp map's constant object-frame matrix (or, in a two-phase tick, by the controller's solver);
4. each EE's reference (25), errors and commanded acceleration (24b);
5. each arm's torque, :func:`controllers.base.task_torque`'s operational-space law (Cholesky of
   :math:`J H^{-1} J^T + \\lambda^2 I`), and a finiteness check;
6. with diagnostics, F_e,req in grasp components and the internal part of the measured wrenches.

Building blocks, compiled with the same options (:data:`kernel`), mirror to round-off the Pinocchio and LAPACK
routines the Python path uses (``tests/test_mic_kernel_blocks.py`` checks them against ``pin.log3`` and
``numpy.linalg``): :func:`log3` / :func:`log3_flat`, Pinocchio 4's ``log3`` (renormalised rotation, Taylor
expansion near 0, the explicit formula near pi), ported because a kernel cannot call into Pinocchio;
:func:`cholesky_inplace` / :func:`cholesky_solve` for the (at most 6x6) task-space matrix, failing like LAPACK's
``dpotrf`` and also on a pivot at round-off level (:data:`mic_pin.core.arm.PIVOT_RTOL`, the Python path's test too).
Importing this module imports numba (about 0.3 s): :class:`~controllers.mic.MIC` imports it only when it builds
its compiled path. Every function is compiled on first call and cached on disk next to this file; numba's cache
tracks only the source file of the function compiled, so everything the tick calls lives in this file.

A Cholesky failure (a singular task with no damping) returns a status and :class:`~controllers.mic.MIC` redoes
that tick on its Python path (which falls back to a pseudo-inverse); a non-finite torque raises
:class:`~mic_pin.exceptions.ControllerError` as there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numba
import numpy as np

from controllers.base import MinimumNormSolver
from mic_pin.core.arm import PIVOT_RTOL
from mic_pin.core.estimation import ContactForceEstimator

if TYPE_CHECKING:  # pragma: no cover
    from controllers.mic import MIC

__all__ = [
    "MICKernel",
    "cholesky_inplace",
    "cholesky_solve",
    "kernel_support",
    "log3",
    "log3_flat",
    "mic_ee_tick",
    "mic_object_tick",
    "mic_tick",
    "two_phase",
]

# ---------------------------------------------------------------------------------------------------------------
# compiled building blocks (in this file: numba's disk cache tracks a kernel's own source file only, so a change
# to a function it calls in another module would leave a stale compiled tick)

#: the options of every compiled function here: cached on disk, no GIL, NumPy's error model (a division by zero
#: gives inf or NaN, which the finiteness check on the torques catches, instead of raising)
kernel = numba.njit(cache=True, nogil=True, error_model="numpy")

_EPS = float(np.finfo(float).eps)
_PREC2 = _EPS ** (1.0 / 3.0)  # Pinocchio's TaylorSeriesExpansion<double>::precision<2>()


@kernel
def _theta_axis(i0: int, val: float, R: np.ndarray, axis: np.ndarray) -> float:  # pragma: no cover - compiled
    """Angle and axis of a rotation near pi from its i0-th diagonal entry (Pinocchio's compute_theta_axis)."""
    i1 = (i0 + 1) % 3
    i2 = (i0 + 2) % 3
    s = math.sqrt(val + _EPS + _EPS * _EPS) * (1.0 if R[i2, i1] >= R[i1, i2] else -1.0)
    axis[i0] = s / 2.0
    axis[i1] = 1.0 / (2.0 * s) * (R[i1, i0] + R[i0, i1])
    axis[i2] = 1.0 / (2.0 * s) * (R[i2, i0] + R[i0, i2])
    w = 1.0 / (2.0 * s) * (R[i2, i1] - R[i1, i2])
    nrm = math.sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2])
    angle = 2.0 * math.atan2(nrm, w)
    axis[0] /= nrm
    axis[1] /= nrm
    axis[2] /= nrm
    return angle


@kernel
def log3_flat(Rf: np.ndarray, ro: int, out: np.ndarray, oo: int, work: np.ndarray) -> None:  # pragma: no cover
    """Write ``pin.log3(R)`` (the rotation vector u theta, theta in [0, pi]) into ``out[oo:oo + 3]``.

    ``R`` is the row-major 3x3 rotation ``Rf[ro:ro + 9]``; ``work`` a scratch array of at least 12 floats (no
    allocation and no array views here: this runs in the control tick).
    """
    # renormalise the columns as Pinocchio does: c0, c1 normalised, c2 = c0 x c1, c0 = c1 x c2 (into work[:9])
    n0 = math.sqrt(Rf[ro] ** 2 + Rf[ro + 3] ** 2 + Rf[ro + 6] ** 2)
    n1 = math.sqrt(Rf[ro + 1] ** 2 + Rf[ro + 4] ** 2 + Rf[ro + 7] ** 2)
    for k in range(3):
        work[3 * k] = Rf[ro + 3 * k] / n0
        work[3 * k + 1] = Rf[ro + 3 * k + 1] / n1
    w = work
    w[2] = w[3] * w[7] - w[6] * w[4]
    w[5] = w[6] * w[1] - w[0] * w[7]
    w[8] = w[0] * w[4] - w[3] * w[1]
    w[0] = w[4] * w[8] - w[7] * w[5]
    w[3] = w[7] * w[2] - w[1] * w[8]
    w[6] = w[1] * w[5] - w[4] * w[2]
    tr = w[0] + w[4] + w[8]
    cos_value = (tr - 1.0) / 2.0
    if cos_value >= -1.0 + _PREC2:  # nominal case: the antisymmetric part
        if tr <= 3.0 - _PREC2:
            theta = math.acos(cos_value)
        else:
            theta = math.sqrt(2.0 * (1.0 - cos_value) + _EPS * _EPS)
        a0 = 0.5 * (w[7] - w[5])
        a1 = 0.5 * (w[2] - w[6])
        a2 = 0.5 * (w[3] - w[1])
        if theta >= _PREC2:
            t = theta / math.sin(theta)
        else:
            n2 = a0 * a0 + a1 * a1 + a2 * a2
            t = 1.0 + n2 / 6.0 + n2 * n2 * 3.0 / 40.0
        out[oo] = t * a0
        out[oo + 1] = t * a1
        out[oo + 2] = t * a2
        return
    # theta near pi: the largest of the three diagonal-based estimates
    v0 = 2.0 * w[0] - tr + 1.0
    v1 = 2.0 * w[4] - tr + 1.0
    v2 = 2.0 * w[8] - tr + 1.0
    if v0 >= v1:
        i0 = 0 if v0 >= v2 else 2
    else:
        i0 = 1 if v1 >= v2 else 2
    val = v0 if i0 == 0 else (v1 if i0 == 1 else v2)
    theta = _theta_axis(i0, val, w[:9].reshape(3, 3), w[9:12])
    out[oo] = theta * w[9]
    out[oo + 1] = theta * w[10]
    out[oo + 2] = theta * w[11]


@kernel
def log3(R: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """Write ``pin.log3(R)`` of a C-contiguous 3x3 rotation into ``out[:3]`` (:func:`log3_flat`)."""
    log3_flat(R.reshape(9), 0, out, 0, np.empty(12))


@kernel
def cholesky_inplace(A: np.ndarray) -> bool:  # pragma: no cover - compiled
    """Overwrite the lower triangle of the SPD matrix A (m, m) with its Cholesky factor L (A = L L^T).

    Returns False (A left partly overwritten) when a pivot is not finite or not above
    :data:`mic_pin.core.arm.PIVOT_RTOL` times the largest diagonal entry: ``dpotrf``'s ``info != 0``, and also a matrix
    that is singular up to round-off (whose tiny last pivot would otherwise give a solve of size 1/eps). The
    Python path (:meth:`mic_pin.core.arm.Arm.apply_lambda`) applies the same test to LAPACK's factor.
    """
    m = A.shape[0]
    dmax = 0.0
    for j in range(m):
        dmax = max(dmax, A[j, j])
    tol = PIVOT_RTOL * dmax
    for j in range(m):
        d = A[j, j]
        for k in range(j):
            d -= A[j, k] * A[j, k]
        if not d > tol:  # (also catches NaN)
            return False
        d = math.sqrt(d)
        A[j, j] = d
        for i in range(j + 1, m):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / d
    return True


@kernel
def cholesky_solve(L: np.ndarray, b: np.ndarray, x: np.ndarray) -> None:  # pragma: no cover - compiled
    """Write x with L L^T x = b into ``x`` (which may be ``b``), L the lower factor from :func:`cholesky_inplace`."""
    m = L.shape[0]
    for i in range(m):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * x[k]
        x[i] = s / L[i, i]
    for i in range(m - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, m):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]


@kernel
def _mul33(A: np.ndarray, Bf: np.ndarray, bo: int, out: np.ndarray, oo: int) -> None:  # pragma: no cover
    """out[oo:oo + 9] = A B (row-major), A the top-left 3x3 of a 2-D array, B = Bf[bo:bo + 9] row-major."""
    for a in range(3):
        for b in range(3):
            out[oo + 3 * a + b] = A[a, 0] * Bf[bo + b] + A[a, 1] * Bf[bo + 3 + b] + A[a, 2] * Bf[bo + 6 + b]


@kernel
def _mul33t(Af: np.ndarray, ao: int, B: np.ndarray, out: np.ndarray, oo: int) -> None:  # pragma: no cover
    """out[oo:oo + 9] = A B^T (row-major), A = Af[ao:ao + 9] row-major, B the top-left 3x3 of a 2-D array."""
    for a in range(3):
        for b in range(3):
            out[oo + 3 * a + b] = Af[ao + 3 * a] * B[b, 0] + Af[ao + 3 * a + 1] * B[b, 1] + Af[ao + 3 * a + 2] * B[b, 2]


# ---------------------------------------------------------------------------------------------------------------
# the MIC tick

Arrays = tuple[np.ndarray, ...]

#: per-arm flags
REDUNDANT = 1
POSTURE = 2


def kernel_support(ctl: MIC) -> str | None:
    """None when ``ctl`` can take the compiled tick, else the reason it cannot (shown as ``ctl.backend_reason``).

    An internal-force solver other than :class:`~controllers.base.MinimumNormSolver` (e.g. the friction-cone QP,
    :class:`mic_pin.internal_forces.FrictionQPSolver`) or an F_int input makes it a two-phase tick
    (:func:`two_phase`): compiled object level, the solver in Python, compiled EE level.
    """
    if not ctl._fast_full:
        return "not every arm on a 'full' task with a 'full' object task in angular coordinates"
    if ctl._compliant.size:
        return "compliant grasps"
    if ctl.grasp_map._pinv_body is None:
        return "task weights W other than the identity (or a rank-deficient grasp)"
    est = ctl.estimator
    if type(est).estimate is not ContactForceEstimator.estimate or est.filter_time_constant > 0.0:
        return f"estimator {type(est).__name__} (only unfiltered (A.5) estimators are compiled)"
    for i, s in enumerate(ctl.slots):
        if s.redundant and s.posture is not None and not s.vector_space:
            return f"arm {i}'s posture task on a configuration space that is not a vector space"
    return None


def two_phase(ctl: MIC) -> bool:
    """Whether ``ctl``'s compiled tick runs in two halves around its internal-force solver (the solver is not the
    plain :class:`~controllers.base.MinimumNormSolver`, or there is an F_int input).
    """
    return type(ctl.internal_force_solver) is not MinimumNormSolver or ctl._f_int_given


@dataclass
class MICKernel:
    """The constant inputs of :func:`mic_tick` for one controller, packed, and the layout of its flat output.

    Attributes:
        n: Number of arms.
        nv: Per arm, its number of joint velocities.
        cf: Constant floats: mass, I_body, F_o, M_des^-1 k_d | M_des^-1 k_p | M_des^-1, [M_des^-1 k_d;
            M_des^-1 k_p]^T, M_des^-1, the arms' damping^2, the EE offsets in the object frame (translations,
            rotations), the grasp map's object-frame G# (6n, 6), component map (k, 6n) and masked internal
            projector (6n, 6n), then per arm the posture q0, kp, kd (see :func:`mic_tick`).
        ci: Constant integers: n, k, the output size, whether the EE contact term is the rigid image, then per arm
            its flags (:data:`REDUNDANT`, :data:`POSTURE`), nq and nv.
        tau_slices: Per arm, the slice of its torques in the output.
        diag_slices: (name, slice) of the always-recorded diagnostics.
        extra_slices: (name, slice) of the diagnostics recorded with ``diagnostics=True``.
        xdd_cmd_slice: The slice of the commanded object acceleration.
        q_slice: The slice of Q_f (n, 6), the wrenches at the grasp points (written by the caller in a two-phase
            tick).
        fe_slice: The slice of F_e,req (stacked grasp components).
        wrench_slice: The slice of the required object wrench in the scratch of :func:`mic_object_tick`.
        size: Output length.
        two_phase: Whether the tick runs in two halves around the controller's internal-force solver.
    """

    n: int
    nv: tuple[int, ...]
    cf: np.ndarray
    ci: np.ndarray
    tau_slices: list[slice]
    diag_slices: list[tuple[str, slice]]
    extra_slices: list[tuple[str, slice]]
    xdd_cmd_slice: slice
    q_slice: slice
    fe_slice: slice
    wrench_slice: slice
    size: int
    two_phase: bool

    @classmethod
    def build(cls, ctl: MIC) -> MICKernel:
        """Collect ``ctl``'s constant arrays (gains, grasp maps, offsets, posture tasks) and the output layout."""
        obj = ctl.object_model
        gm = ctl.grasp_map
        n = ctl.n
        nv = tuple(s.arm.nv for s in ctl.slots)
        flags, per_arm = [], []
        for s in ctl.slots:
            post = s.posture if s.redundant else None
            flags.append((REDUNDANT if s.redundant else 0) | (POSTURE if post is not None else 0))
            if post is not None:
                per_arm += [
                    np.asarray(post.q0, dtype=float).reshape(s.arm.nq),
                    np.broadcast_to(np.asarray(post.kp, dtype=float), (s.arm.nv,)),
                    np.broadcast_to(np.asarray(post.kd, dtype=float), (s.arm.nv,)),
                ]
            else:
                per_arm += [np.zeros(s.arm.nq), np.zeros(s.arm.nv), np.zeros(s.arm.nv)]
        assert gm._pinv_body is not None
        parts = [
            np.array([float(obj.payload.mass)]),
            obj._inertia_body,
            obj._F_o6,
            ctl._K3,
            ctl._K2,
            ctl._Minv,
            np.array([s.arm._damp2 for s in ctl.slots]),
            ctl._off_t,
            ctl._off_R,
            gm._pinv_body,
            gm._components_body,
            gm._internal_body_masked,
            *per_arm,
        ]
        cf = np.concatenate([np.asarray(a, dtype=float).reshape(-1) for a in parts])
        tau_slices = []
        o = 0
        for k in nv:
            tau_slices.append(slice(o, o + k))
            o += k
        diag = [
            ("e", slice(o, o + 6)),
            ("e_dot", slice(o + 6, o + 12)),
            ("xdd_cmd", slice(o + 12, o + 18)),
            ("F_c_hat", slice(o + 18, o + 24)),
        ]
        xdd_cmd_slice = slice(o + 12, o + 18)
        o += 24
        for i in range(n):  # X rows: [twist error (6), pose error (6)]
            diag.append((f"ee_error{i}", slice(o + 12 * i + 6, o + 12 * i + 12)))
            diag.append((f"ee_error_dot{i}", slice(o + 12 * i, o + 12 * i + 6)))
        o += 12 * n
        extra = [(f"Q_f{i}", slice(o + 6 * i, o + 6 * i + 6)) for i in range(n)]
        q_slice = slice(o, o + 6 * n)
        o += 6 * n
        fe_slice = slice(o, o + gm.k)
        extra.append(("F_e_req", fe_slice))
        o += gm.k
        extra.append(("internal_force", slice(o, o + 1)))
        o += 1
        ci = np.array([n, gm.k, o, int(ctl._rigid), *flags, *(s.arm.nq for s in ctl.slots), *nv], dtype=np.int64)
        return cls(
            n=n,
            nv=nv,
            cf=cf,
            ci=ci,
            tau_slices=tau_slices,
            diag_slices=diag,
            extra_slices=extra,
            xdd_cmd_slice=xdd_cmd_slice,
            q_slice=q_slice,
            fe_slice=fe_slice,
            wrench_slice=slice(_W_WRENCH, _W_WRENCH + 6),
            size=o,
            two_phase=two_phase(ctl),
        )


#: offsets of the fixed packed constants in ``cf`` (MICKernel.build): mass 0, I_body, F_o, [M^-1 k_d | M^-1 k_p |
#: M^-1] (6x18), [M^-1 k_d; M^-1 k_p]^T (12x6), M^-1 (6x6), then the per-arm damping^2 (n) and the rest
_C_I, _C_FO, _C_K3, _C_K2, _C_MI, _C_D = 1, 10, 16, 124, 196, 232
#: fixed scratch slots: R I_b (9), a rotation (9), log3 work (12), the measured wrench (6), the required wrench (6),
#: the latter in object axes (6), [w]x (9), Ka (9), M_des^-1 F_c (6), r_d (3), R_des (9), an EE acceleration (6)
_W_SLOTS = (0, 9, 18, 30, 36, 42, 48, 57, 66, 72, 75, 84)
_W_FIXED = 96
_W_WRENCH = 36  # (the required object wrench, read by the two-phase tick)


@kernel
def _layout(ci: np.ndarray) -> tuple[int, ...]:  # pragma: no cover - compiled
    """Offsets of the packed constants, the flat output and the scratch, from the integer constants ``ci``.

    Returns ``(n, kc, nb, oT, oR, oP, oC, oN, o_post, nvmax, oe, oed, ox, oF, oX, oQ, oFe, oRee, oWq, oWmb, oHJ,
    oT0, wsize)``; the fixed offsets are the module's ``_C_*`` (constants) and ``_W_*`` (scratch).
    """
    n = ci[0]
    kc = ci[1]
    nb = 6 * n
    oT = _C_D + n
    oR = oT + 3 * n
    oP = oR + 9 * n
    oC = oP + 6 * nb
    oN = oC + kc * nb
    o_post = oN + nb * nb
    nvmax = 0
    ntau = 0
    for i in range(n):
        nvmax = max(nvmax, ci[4 + 2 * n + i])
        ntau += ci[4 + 2 * n + i]
    # output: torques, e, e_dot, xdd_cmd, F_c_hat, X (n, 12), Q_f (n, 6), F_e,req (k), internal force
    oe = ntau
    oX = oe + 24
    oQ = oX + 12 * n
    oFe = oQ + nb
    # scratch: the fixed slots, then r_ee (n, 3), two (6n,) work vectors, H^-1 J^T (nv, 6), tau_0 (nv)
    oRee = _W_FIXED
    oWq = oRee + 3 * n
    oWmb = oWq + nb
    oHJ = oWmb + nb
    oT0 = oHJ + 6 * nvmax
    return (
        n,
        kc,
        nb,
        oT,
        oR,
        oP,
        oC,
        oN,
        o_post,
        nvmax,
        oe,
        oe + 6,
        oe + 12,
        oe + 18,
        oX,
        oQ,
        oFe,
        oRee,
        oWq,
        oWmb,
        oHJ,
        oT0,
        oT0 + nvmax,
    )


@kernel
def _object_phase(  # pragma: no cover - compiled
    p_ref: np.ndarray,
    R_ref: np.ndarray,
    tw_ref: np.ndarray,
    acc_ref: np.ndarray,
    H_obj: np.ndarray,
    tw_obj: np.ndarray,
    xdd_hat: np.ndarray,
    W: Arrays,
    M6: np.ndarray,
    F6: np.ndarray,
    Iw: np.ndarray,
    kin: tuple[Arrays, ...],
    cf: np.ndarray,
    ci: np.ndarray,
    out: np.ndarray,
    w: np.ndarray,
) -> None:
    """Steps 1-3 of the tick up to the required object wrench (scratch slot ``_W_WRENCH``); see :func:`mic_tick`."""
    n, _, _, _, _, _, _, _, _, _, oe, oed, ox, oF, _, _, _, oRee, _, _, _, _, _ = _layout(ci)
    oI, oFo, oK3 = _C_I, _C_FO, _C_K3
    oIt, oRe, oWk, oWm, oWr, _, _, _, _, _, _, _ = _W_SLOTS
    # ---- 1. object model at the measured state: I_W = R I_b R^T, F_omega = (0, w x I_W w)
    _mul33(H_obj, cf, oI, w, oIt)  # R I_b
    _mul33t(w, oIt, H_obj, w, oRe)  # (R I_b) R^T (into the Rerr slot, free until step 2)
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
    # ---- 2. object error, measured EE wrench at the CoM, F_c_hat (A.5)
    for a in range(3):
        out[oe + a] = p_ref[a] - H_obj[a, 3]
    for a in range(3):
        for b in range(3):
            w[oRe + 3 * a + b] = R_ref[a, 0] * H_obj[b, 0] + R_ref[a, 1] * H_obj[b, 1] + R_ref[a, 2] * H_obj[b, 2]
    log3_flat(w, oRe, out, oe + 3, w[oWk : oWk + 12])
    for a in range(6):
        out[oed + a] = tw_ref[a] - tw_obj[a]
        w[oWm + a] = 0.0
    for i in range(n):
        He = kin[i][0]
        Wi = W[i]
        rx = He[0, 3] - H_obj[0, 3]
        ry = He[1, 3] - H_obj[1, 3]
        rz = He[2, 3] - H_obj[2, 3]
        w[oRee + 3 * i] = rx
        w[oRee + 3 * i + 1] = ry
        w[oRee + 3 * i + 2] = rz
        f0, f1, f2 = Wi[0], Wi[1], Wi[2]
        w[oWm] += f0
        w[oWm + 1] += f1
        w[oWm + 2] += f2
        w[oWm + 3] += Wi[3] + ry * f2 - rz * f1
        w[oWm + 4] += Wi[4] + rz * f0 - rx * f2
        w[oWm + 5] += Wi[5] + rx * f1 - ry * f0
    for a in range(6):
        s = 0.0
        for b in range(6):
            s += M6[a, b] * xdd_hat[b]
        out[oF + a] = s + (F6[a] - cf[oFo + a] - w[oWm + a])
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
    H_obj: np.ndarray,
    cf: np.ndarray,
    ci: np.ndarray,
    out: np.ndarray,  # pragma: no cover - compiled
    w: np.ndarray,
) -> None:
    """The required object wrench distributed by G# (20) in the object frame: Q_f, world-aligned wrenches at the
    grasp points (the output's Q_f slot).
    """
    n, _, _, _, _, oP, _, _, _, _, _, _, _, _, _, oQ, _, _, _, _, _, _, _ = _layout(ci)
    _, _, _, _, oWr, oWb, _, _, _, _, _, _ = _W_SLOTS
    for blk in range(0, 6, 3):  # (R^T f, R^T n)
        for a in range(3):
            w[oWb + blk + a] = (
                H_obj[0, a] * w[oWr + blk] + H_obj[1, a] * w[oWr + blk + 1] + H_obj[2, a] * w[oWr + blk + 2]
            )
    for r in range(2 * n):  # per grasp, (f, n) at the grasp point: R (G#_b w_b)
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
def _ee_phase(  # pragma: no cover - compiled
    p_ref: np.ndarray,
    R_ref: np.ndarray,
    tw_ref: np.ndarray,
    acc_ref: np.ndarray,
    H_obj: np.ndarray,
    W: Arrays,
    kin: tuple[Arrays, ...],
    diagnostics: bool,
    cf: np.ndarray,
    ci: np.ndarray,
    out: np.ndarray,
    w: np.ndarray,
) -> int:
    """Steps 4-6 from Q_f (the output's slot) to the torques and diagnostics; returns the status of
    :func:`mic_tick`.
    """
    n, kc, nb, oT, oR, _, oC, oN, o_post, _, _, _, _, oF, oX, oQ, oFe, oRee, oWq, oWmb, oHJ, oT0, _ = _layout(ci)
    oK2, oMi, oD = _C_K2, _C_MI, _C_D
    _, oRe, oWk, _, _, _, oKw, oKa, oDv, oRd, oRdd, oXa = _W_SLOTS
    rigid = ci[3] != 0
    A = np.empty((6, 6))
    y = np.empty(6)
    z = np.empty(6)
    # ---- 4. EE references (25), errors and commanded accelerations (24b)
    wd0, wd1, wd2 = tw_ref[3], tw_ref[4], tw_ref[5]
    w[oKw], w[oKw + 1], w[oKw + 2] = 0.0, -wd2, wd1
    w[oKw + 3], w[oKw + 4], w[oKw + 5] = wd2, 0.0, -wd0
    w[oKw + 6], w[oKw + 7], w[oKw + 8] = -wd1, wd0, 0.0
    al0, al1, al2 = acc_ref[3], acc_ref[4], acc_ref[5]
    w[oKa], w[oKa + 1], w[oKa + 2] = 0.0, -al2, al1
    w[oKa + 3], w[oKa + 4], w[oKa + 5] = al2, 0.0, -al0
    w[oKa + 6], w[oKa + 7], w[oKa + 8] = -al1, al0, 0.0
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
    status = 0
    ot = 0
    op = o_post
    for i in range(n):
        He, Ji, Ci, Hi, dJi, qi, vi = kin[i]
        nqi = ci[4 + n + i]
        nvi = ci[4 + 2 * n + i]
        oXi = oX + 12 * i
        for a in range(3):
            w[oRd + a] = (
                R_ref[a, 0] * cf[oT + 3 * i] + R_ref[a, 1] * cf[oT + 3 * i + 1] + R_ref[a, 2] * cf[oT + 3 * i + 2]
            )
        rd0, rd1, rd2 = w[oRd], w[oRd + 1], w[oRd + 2]
        for a in range(3):  # X_i = [twist error (v + w x r - v_ee, w - w_ee), pose error]
            out[oXi + a] = tw_ref[a] + (w[oKw + 3 * a] * rd0 + w[oKw + 3 * a + 1] * rd1 + w[oKw + 3 * a + 2] * rd2)
            out[oXi + 3 + a] = tw_ref[3 + a]
            out[oXi + 6 + a] = p_ref[a] + w[oRd + a] - He[a, 3]
        for k in range(nvi):  # - J v (loops ordered for independent accumulations)
            vk = vi[k]
            for a in range(6):
                out[oXi + a] -= Ji[a, k] * vk
        # orientation error log3(R_ref R_off R_ee^T)
        _mul33(R_ref, cf, oR + 9 * i, w, oRdd)  # R_des = R_ref R_off
        _mul33t(w, oRdd, He, w, oRe)  # R_des R_ee^T
        log3_flat(w, oRe, out, oXi + 9, w[oWk : oWk + 12])
        for a in range(6):  # xdd_i = [k_d, k_p] X_i + a_ref + M_des^-1 F_c (+ Ka r, + dv_n x r_e)
            w[oXa + a] = acc_ref[a] + w[oDv + a]
        for k in range(12):
            xk = out[oXi + k]
            for a in range(6):
                w[oXa + a] += xk * cf[oK2 + 6 * k + a]
        for a in range(3):
            w[oXa + a] += w[oKa + 3 * a] * rd0 + w[oKa + 3 * a + 1] * rd1 + w[oKa + 3 * a + 2] * rd2
        if rigid:  # Gamma_i(dv): + dv_n x r_e
            re0, re1, re2 = w[oRee + 3 * i], w[oRee + 3 * i + 1], w[oRee + 3 * i + 2]
            w[oXa] += w[oDv + 4] * re2 - w[oDv + 5] * re1
            w[oXa + 1] += w[oDv + 5] * re0 - w[oDv + 3] * re2
            w[oXa + 2] += w[oDv + 3] * re1 - w[oDv + 4] * re0
        # ---- 5. the operational-space torque (controllers.base.task_torque)
        for a in range(nvi):  # H^-1 J^T, (nv, 6) row-major
            for b in range(6):
                w[oHJ + 6 * a + b] = 0.0
            for k in range(nvi):
                h = Hi[a, k]
                for b in range(6):
                    w[oHJ + 6 * a + b] += h * Ji[b, k]
        d2 = cf[oD + i]
        for a in range(6):  # J H^-1 J^T + damping^2 I (lower triangle: the factorisation reads only it)
            for b in range(a + 1):
                A[a, b] = 0.0
            for k in range(nvi):
                jk = Ji[a, k]
                for b in range(a + 1):
                    A[a, b] += jk * w[oHJ + 6 * k + b]
            A[a, a] += d2
        for a in range(6):
            y[a] = w[oXa + a] - dJi[a]
        fl = ci[4 + i]
        for k in range(nvi):
            w[oT0 + k] = 0.0
        if fl & REDUNDANT:
            if fl & POSTURE:  # tau_0 = kp (q0 - q) - kd v through the null space
                for k in range(nvi):
                    t0k = cf[op + nqi + k] * (cf[op + k] - qi[k]) - cf[op + nqi + nvi + k] * vi[k]
                    w[oT0 + k] = t0k
                    for a in range(6):
                        y[a] -= t0k * w[oHJ + 6 * k + a]
        else:
            for k in range(nvi):
                ck = Ci[k]
                for a in range(6):
                    y[a] += ck * w[oHJ + 6 * k + a]
        op += nqi + 2 * nvi
        if not cholesky_inplace(A):
            return 1 + i
        cholesky_solve(A, y, z)
        for a in range(6):
            z[a] += out[oQ + 6 * i + a]
        for k in range(nvi):
            out[ot + k] = (Ci[k] + w[oT0 + k]) if fl & REDUNDANT else 0.0
        for a in range(6):
            za = z[a]
            for k in range(nvi):
                out[ot + k] += Ji[a, k] * za
        tot = 0.0
        for k in range(nvi):
            tot += out[ot + k]
        if not math.isfinite(tot) and status == 0:
            status = -(1 + i)
        ot += nvi
    # ---- 6. diagnostics: F_e,req in grasp components, internal part of the measured wrenches
    if diagnostics:
        for r in range(2 * n):
            i, blk = r // 2, 3 * (r % 2)
            Wi = W[i]
            for a in range(3):
                w[oWq + 3 * r + a] = (
                    H_obj[0, a] * out[oQ + 3 * r]
                    + H_obj[1, a] * out[oQ + 3 * r + 1]
                    + H_obj[2, a] * out[oQ + 3 * r + 2]
                )
                w[oWmb + 3 * r + a] = H_obj[0, a] * Wi[blk] + H_obj[1, a] * Wi[blk + 1] + H_obj[2, a] * Wi[blk + 2]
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
    W: Arrays,
    M6: np.ndarray,
    F6: np.ndarray,
    Iw: np.ndarray,
    kin: tuple[Arrays, ...],
    diagnostics: bool,
    cf: np.ndarray,
    ci: np.ndarray,
) -> tuple[np.ndarray, int]:
    """One MIC tick (see the module doc).

    Args (world-aligned, linear then angular): the reference (p [m], R, twist, acceleration), the measured object
    placement (homogeneous 4x4) and twist, the acceleration estimate for (A.5), the measured wrist wrenches (a
    tuple of n (6,) arrays) [N, N m] at the EE origins; the object model's M (6x6), F_omega (6) and I_W (3x3)
    buffers (written); per arm a tuple (``Arm._kin``) of the EE placement (4x4), J (6, nv), C (nv), H^-1
    (nv, nv), dJ/dt q_dot (6), q, v; whether to compute the extra diagnostics; the packed constants of
    :class:`MICKernel`.

    The constants and the scratch are read through flat offsets rather than array views (a view costs a reference
    count: about 20 ns, as much as the arithmetic it would save writing).

    Returns:
        ``(out, status)``: the flat output (layout of :class:`MICKernel`) and 0, or ``1 + i`` when arm i's task
        Cholesky failed (redo on the Python path), or ``-(1 + i)`` when arm i's torque is not finite.
    """
    out = np.zeros(ci[2])
    w = np.empty(_layout(ci)[-1])
    _object_phase(p_ref, R_ref, tw_ref, acc_ref, H_obj, tw_obj, xdd_hat, W, M6, F6, Iw, kin, cf, ci, out, w)
    _grasp_phase(H_obj, cf, ci, out, w)
    return out, _ee_phase(p_ref, R_ref, tw_ref, acc_ref, H_obj, W, kin, diagnostics, cf, ci, out, w)


@kernel
def mic_object_tick(  # pragma: no cover - compiled
    p_ref: np.ndarray,
    R_ref: np.ndarray,
    tw_ref: np.ndarray,
    acc_ref: np.ndarray,
    H_obj: np.ndarray,
    tw_obj: np.ndarray,
    xdd_hat: np.ndarray,
    W: Arrays,
    M6: np.ndarray,
    F6: np.ndarray,
    Iw: np.ndarray,
    kin: tuple[Arrays, ...],
    cf: np.ndarray,
    ci: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The first half of a two-phase tick (an internal-force solver between the halves): the object level up to
    the required object wrench. Returns ``(out, w)``: the output being filled and the scratch, whose slot
    ``_W_WRENCH`` holds the wrench (6,) [N, N m] at the CoM, world-aligned. Then the caller writes Q_f into the
    output and calls :func:`mic_ee_tick`.
    """
    out = np.zeros(ci[2])
    w = np.empty(_layout(ci)[-1])
    _object_phase(p_ref, R_ref, tw_ref, acc_ref, H_obj, tw_obj, xdd_hat, W, M6, F6, Iw, kin, cf, ci, out, w)
    return out, w


@kernel
def mic_ee_tick(  # pragma: no cover - compiled
    p_ref: np.ndarray,
    R_ref: np.ndarray,
    tw_ref: np.ndarray,
    acc_ref: np.ndarray,
    H_obj: np.ndarray,
    W: Arrays,
    kin: tuple[Arrays, ...],
    diagnostics: bool,
    cf: np.ndarray,
    ci: np.ndarray,
    out: np.ndarray,
    w: np.ndarray,
) -> int:
    """The second half of a two-phase tick: from the Q_f the caller wrote into ``out`` to the torques and
    diagnostics (in ``out``); returns the status of :func:`mic_tick`.
    """
    return _ee_phase(p_ref, R_ref, tw_ref, acc_ref, H_obj, W, kin, diagnostics, cf, ci, out, w)
