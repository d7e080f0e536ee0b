"""The compiled per-arm impedance tick: the law of :class:`controllers.impedance.PerArmImpedance`, in numba.

:meth:`PerArmImpedance.compute <controllers.impedance.PerArmImpedance.compute>` takes this path on every arm task
selection of MIC's kernel (``full``, ``position``, ``planar``, ``planar_position``: each arm's law on its task rows,
as the Python path) when a posture task, if any, is on a vector-space arm. It runs on MIC's buffer layout
(:class:`controllers.mic_layout.KernelLayout`: per-arm offsets, gains, the arms' kinematics in one flat input ``x``)
and compiles in MIC's compiled EE phase (:mod:`controllers.mic_kernel`), with each arm's own contact term in place
of the object's:

1. the reference terms common to every arm ([w]x, [al]x + [w]x^2 of the object reference);
2. per arm, its EE reference (25), its errors (p_des - p, log3(R_des R^T)), (twist_des - J v) and its command

   .. math:: \\ddot x_i = \\ddot x_{des,i} + M_d^{-1}(k_d \\dot e_i + k_p e_i - w_i)

   (MIC's EE command with :math:`M_{des}^{-1} \\hat F_c` replaced by :math:`-M_d^{-1} w_i`, no rigid image);
3. with ``bounded`` (``apparent_inertia="bounded"``) and the wrist force used, the impedance part
   :math:`u_i = M_d^{-1}(k_d \\dot e_i + k_p e_i - w_i)` of that command is replaced by
   :math:`M_a^{-1}(k_d \\dot e_i + k_p e_i - w_i) = T_i u_i`,
   :math:`T_i = M_d^{-1/2} V \\operatorname{diag}(1/\\max(s, 1)) V^T M_d^{1/2}`, where
   :math:`M_d^{-1/2} \\Lambda_i M_d^{-1/2} = V \\operatorname{diag}(s) V^T` (nothing changes when every
   :math:`s \\le 1`), as :meth:`controllers.impedance.PerArmImpedance._apparent_inverse`;
4. its torque :math:`J^T(\\Lambda \\ddot x_i + \\tilde C + w_i) + N(C + \\tau_0)` (MIC's arm torque, with the wrist
   wrench w_i, or zero without ``use_wrist_force``, as Q_f).

``tests/test_fast_controllers.py`` checks it against the Python path (the reference) tick by tick and in closed
loop. The kernel is cached on disk while :data:`SOURCES_SHA256` matches the MIC files it compiles in
(:mod:`controllers.derived_kernels`). Importing this module imports numba.
"""

from __future__ import annotations

import numpy as np

from controllers.derived_kernels import derived_kernel
from controllers.kernel_blocks import cholesky_inplace, cholesky_solve
from controllers.mic_kernel import (
    WF,
    ArmIx,
    Ix,
    _arm,
    _arm_torque,
    _clear,
    _ee_command,
    _reference_terms,
    _task_matrix,
)

__all__ = ["SOURCES_SHA256", "impedance_tick"]

#: sha256 of the MIC files whose compiled functions this tick compiles in (see :mod:`controllers.derived_kernels`)
SOURCES_SHA256 = {
    "mic_kernel.py": "c327dc3723f39d84b1b985ce26d3ec07e827e761874203e668cdd3d51007b84f",
    "kernel_blocks.py": "69e9c5009ec4a097de8d0887ac578504b2751b2a332f66a9083396133583172d",
}

_kernel = derived_kernel(SOURCES_SHA256)


@_kernel
def _bound_command(  # pragma: no cover - compiled
    i: int,
    x: np.ndarray,
    cf: np.ndarray,
    ci: np.ndarray,
    out: np.ndarray,
    w: np.ndarray,
    shaping: np.ndarray,
) -> int:
    """Step 3 for arm i: its commanded acceleration (``W_XDD``, m task rows) with the apparent inertia bounded.

    ``shaping[i, 0]`` is M_d^{-1/2}, ``shaping[i, 1]`` M_d^{1/2}, each in its top-left (m, m) block (M_d the arm's
    impedance on its task rows). Returns 0, or 1 when the task Cholesky failed (the Python path redoes the tick with
    its pseudo-inverse).
    """
    oXi, oXa, m, orow = _arm(ci, i, ArmIx.X), WF.XDD, _arm(ci, i, ArmIx.M), _arm(ci, i, ArmIx.ROWS)
    oG, oQ = _arm(ci, i, ArmIx.GAIN), ci[Ix.O_Q] + 6 * i
    oMi = oG + 2 * m * m
    u = np.empty(m)  # the impedance part of the command: M_d^-1 (k_d e_dot + k_p e - w), on the task rows
    for a in range(m):
        mw = 0.0
        for b in range(m):
            mw += cf[oMi + m * a + b] * out[oQ + ci[orow + b]]
        u[a] = -mw
    for k in range(2 * m):
        xk = out[oXi + k]
        for a in range(m):
            u[a] += xk * cf[oG + m * k + a]
    A = np.empty((m, m))
    _task_matrix(i, x, cf, ci, w, A)  # the lower triangle of J H^-1 J^T + damping^2 I
    if not cholesky_inplace(A):
        return 1
    lam = np.empty((m, m))  # Lambda, column by column
    e = np.zeros(m)
    col = np.empty(m)
    for k in range(m):
        e[k] = 1.0
        cholesky_solve(A, e, col)
        e[k] = 0.0
        for a in range(m):
            lam[a, k] = col[a]
    Mh = np.ascontiguousarray(shaping[i, 0, :m, :m])
    S = Mh @ lam @ Mh
    S = 0.5 * (S + S.T)
    tot = 0.0
    for a in range(m):
        for b in range(m):
            tot += S[a, b]
    if not np.isfinite(tot):
        return 0  # (a non-finite Lambda: the torque is non-finite too, and the tick raises naming the cause)
    s, V = np.linalg.eigh(S)
    if s[m - 1] <= 1.0:
        return 0  # the arm is lighter than M_d in every direction: M_d itself is kept
    VD = V.copy()
    for b in range(m):
        d = 1.0 / max(s[b], 1.0)
        for a in range(m):
            VD[a, b] *= d
    T = Mh @ VD @ V.T @ np.ascontiguousarray(shaping[i, 1, :m, :m])
    Tu = T @ u
    for a in range(m):
        w[oXa + a] += Tu[a] - u[a]
    return 0


@_kernel
def impedance_tick(  # pragma: no cover - compiled
    p_ref: np.ndarray,
    R_ref: np.ndarray,
    tw_ref: np.ndarray,
    acc_ref: np.ndarray,
    x: np.ndarray,
    use_wrist_force: bool,
    cf: np.ndarray,
    ci: np.ndarray,
    shaping: np.ndarray,
    bounded: bool,
    out: np.ndarray,
    w: np.ndarray,
) -> int:
    """One per-arm impedance tick (see the module doc).

    Args (world-aligned, linear then angular): the object reference (p [m], R, twist, acceleration); the per-tick
    input ``x`` (MIC's layout: the wrist wrenches [N, N m] at the EE origins, each arm's
    :class:`~mic_pin.core.arm.ArmKinematics` fields); whether to use the wrist wrenches; the packed constants and
    integer table of :class:`controllers.mic_layout.KernelLayout` (its ``rigid_image`` flag off); per arm
    (M_d^{-1/2}, M_d^{1/2}) on its task rows (each in the top-left (m, m) block of a (6, 6)), shape (n, 2, 6, 6), and
    whether to bound the apparent inertia (step 3); the output ``out`` (length ``ci[SIZE_OUT]``, any content: cleared,
    then filled with MIC's layout: torques, ``ee_error{i}``, ``ee_error_dot{i}``) and the scratch ``w`` (length
    ``ci[SIZE_W]``, the controller's own).

    Returns:
        0, or ``1 + i`` when arm i's task Cholesky failed (redo on the Python path), or ``-(1 + i)`` when arm i's
        torque is not finite.
    """
    _clear(out, ci[Ix.SIZE_OUT])  # (its F_c_hat slot stays 0: no common contact term)
    A = np.empty((6, 6))
    y = np.empty(6)
    z = np.empty(6)
    _reference_terms(tw_ref, acc_ref, cf, ci, out, w)
    oQ, oFc = ci[Ix.O_Q], ci[Ix.W_FC6]
    status = 0
    for i in range(ci[Ix.N]):
        oW = _arm(ci, i, ArmIx.X_W)
        for a in range(6):  # w_i as Q_f, and - w_i as the EE command's contact wrench (its rows: M_d^-1 on them)
            wa = x[oW + a] if use_wrist_force else 0.0
            out[oQ + 6 * i + a] = wa
            w[oFc + a] = -wa
        _ee_command(i, p_ref, R_ref, tw_ref, acc_ref, x, cf, ci, out, w)
        if bounded and use_wrist_force and _bound_command(i, x, cf, ci, out, w, shaping) > 0:
            return 1 + i
        m = _arm(ci, i, ArmIx.M)
        s = _arm_torque(i, x, cf, ci, out, w, A if m == 6 else np.empty((m, m)), y, z)  # (an m x m task matrix)
        if s > 0:
            return 1 + i
        if s < 0 and status == 0:
            status = -(1 + i)
    return status
