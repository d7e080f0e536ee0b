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
    reference_views,
)

__all__ = ["SOURCES_SHA256", "impedance_tick", "sym_eig"]

#: sha256 of the MIC files whose compiled functions this tick compiles in (see :mod:`controllers.derived_kernels`)
SOURCES_SHA256 = {
    "mic_kernel.py": "ad33903a3d3674e0693fdeb5fe1147634ddb3231e86f6b28c4b9a7aa8ad2d1ec",
    "kernel_blocks.py": "50aaf1ee33e20e56f78aa818a00f11313546b78983b1e8cf1f9ea2214e0bb34b",
}

_kernel = derived_kernel(SOURCES_SHA256)


@_kernel
def sym_eig(A: np.ndarray, V: np.ndarray) -> None:  # pragma: no cover - compiled
    """Eigendecomposition of the symmetric (m, m) ``A`` in place by cyclic Jacobi rotations: A V ~= V diag(A).

    On return ``A``'s diagonal holds the eigenvalues (in no particular order) and ``V``'s columns the orthonormal
    eigenvectors. The rotations are Numerical Recipes' ``jacobi`` (Rutishauser's form); the sweeps stop once the
    off-diagonal part is at round-off level, ``sum_{a != b} A_ab^2 <= 1e-32 ||A||_F^2`` (its entries are then
    below the matrix's norm times the float epsilon, and the eigenvalues' error, second order in them, below
    that), without allocating. ``tests/test_fast_controllers.py`` checks it against LAPACK's ``dsyevd``.
    """
    m = A.shape[0]
    fro = 0.0
    for a in range(m):
        for b in range(m):
            V[a, b] = 1.0 if a == b else 0.0
            fro += A[a, b] * A[a, b]
    for _ in range(64):
        off = 0.0
        for p in range(m - 1):
            for q in range(p + 1, m):
                off += A[p, q] * A[p, q]
        if 2.0 * off <= 1e-32 * fro:
            return
        for p in range(m - 1):
            for q in range(p + 1, m):
                apq = A[p, q]
                if apq == 0.0:
                    continue
                app, aqq = A[p, p], A[q, q]
                h = aqq - app
                if abs(h) + 100.0 * abs(apq) == abs(h):
                    t = apq / h  # (apq negligible against the diagonal gap: t = 1 / (2 theta))
                else:
                    theta = 0.5 * h / apq
                    t = 1.0 / (abs(theta) + np.sqrt(1.0 + theta * theta))
                    if theta < 0.0:
                        t = -t
                c = 1.0 / np.sqrt(1.0 + t * t)
                sn = t * c
                tau = sn / (1.0 + c)
                A[p, p] = app - t * apq
                A[q, q] = aqq + t * apq
                A[p, q] = A[q, p] = 0.0
                for k in range(m):
                    if k != p and k != q:
                        akp, akq = A[k, p], A[k, q]
                        A[k, p] = A[p, k] = akp - sn * (akq + tau * akp)
                        A[k, q] = A[q, k] = akq + sn * (akp - tau * akq)
                for k in range(m):
                    vkp, vkq = V[k, p], V[k, q]
                    V[k, p] = vkp - sn * (vkq + tau * vkp)
                    V[k, q] = vkq + sn * (vkp - tau * vkq)


@_kernel
def _matmul(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """``out`` = A B on ``out``'s (m, m) (the top-left blocks of A and B)."""
    m = out.shape[0]
    for a in range(m):
        for b in range(m):
            acc = 0.0
            for c in range(m):
                acc += A[a, c] * B[c, b]
            out[a, b] = acc


@_kernel
def _shaped(lam: np.ndarray, Mh: np.ndarray, work: np.ndarray, S: np.ndarray) -> bool:  # pragma: no cover
    """S = M_d^-1/2 Lambda M_d^-1/2 (m, m), symmetrised (``Mh``'s top-left block; ``work`` (m, m) scratch).

    Returns whether its entries are finite.
    """
    m = S.shape[0]
    _matmul(lam, Mh, work)
    _matmul(Mh, work, S)
    tot = 0.0
    for a in range(m):
        for b in range(m):
            tot += S[a, b]
    for a in range(m):
        for b in range(a):
            S[a, b] = S[b, a] = 0.5 * (S[a, b] + S[b, a])
    return bool(np.isfinite(tot))


@_kernel
def _matvec(M: np.ndarray, v: np.ndarray, out: np.ndarray, transpose: bool) -> None:  # pragma: no cover
    """``out`` = M v (or M^T v) on ``out``'s length m (M's top-left (m, m) block)."""
    m = out.shape[0]
    for a in range(m):
        acc = 0.0
        for b in range(m):
            acc += (M[b, a] if transpose else M[a, b]) * v[b]
        out[a] = acc


@_kernel
def _apply_bound(  # pragma: no cover - compiled
    S: np.ndarray, V: np.ndarray, Mh: np.ndarray, M2: np.ndarray, u: np.ndarray, out: np.ndarray, y: np.ndarray
) -> None:
    """``out`` = M_d^-1/2 V diag(1 / max(s, 1)) V^T M_d^1/2 u, with s on ``S``'s diagonal (``y``: (m,) scratch)."""
    _matvec(M2, u, out, False)
    _matvec(V, out, y, True)
    for b in range(y.shape[0]):
        y[b] /= max(S[b, b], 1.0)
    _matvec(V, y, out, False)
    _matvec(Mh, out, y, False)
    out[:] = y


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
    its pseudo-inverse). The eigendecomposition is :func:`sym_eig`'s, and :math:`T_i u_i` is applied as
    :math:`M_d^{-1/2} (V (d \\circ (V^T (M_d^{1/2} u_i))))` with :math:`d = 1/\\max(s, 1)` (vector products
    only).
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
    Mh = shaping[i, 0]
    S = np.empty((m, m))
    if not _shaped(lam, Mh, A, S):
        return 0  # (a non-finite Lambda: the torque is non-finite too, and the tick raises naming the cause)
    V = lam  # (Lambda is no longer needed)
    sym_eig(S, V)
    top = S[0, 0]
    for a in range(1, m):
        top = max(top, S[a, a])
    if top <= 1.0:
        return 0  # the arm is lighter than M_d in every direction: M_d itself is kept
    _apply_bound(S, V, Mh, shaping[i, 1], u, e, col)
    for a in range(m):
        w[oXa + a] += e[a] - u[a]
    return 0


@_kernel
def impedance_tick(  # pragma: no cover - compiled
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

    Args (world-aligned, linear then angular): the per-tick input ``x`` (MIC's layout: the wrist wrenches [N, N m]
    at the EE origins, each arm's :class:`~mic_pin.core.arm.ArmKinematics` fields, the object reference in its
    ``REF`` slot, :func:`controllers.mic_kernel.reference_views`); whether to use the wrist wrenches; the packed
    constants and integer table of :class:`controllers.mic_layout.KernelLayout` (its ``rigid_image`` flag off); per arm
    (M_d^{-1/2}, M_d^{1/2}) on its task rows (each in the top-left (m, m) block of a (6, 6)), shape (n, 2, 6, 6), and
    whether to bound the apparent inertia (step 3); the output ``out`` (length ``ci[SIZE_OUT]``, any content: cleared,
    then filled with MIC's layout: torques, ``ee_error{i}``, ``ee_error_dot{i}``) and the scratch ``w`` (length
    ``ci[SIZE_W]``, the controller's own).

    Returns:
        0, or ``1 + i`` when arm i's task Cholesky failed (redo on the Python path), or ``-(1 + i)`` when arm i's
        torque is not finite.
    """
    p_ref, R_ref, tw_ref, acc_ref = reference_views(x, ci)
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
