"""The compiled OIC tick: the law of :class:`controllers.oic.OIC` after the Pinocchio calls, in numba.

:meth:`OIC.compute <controllers.oic.OIC.compute>` takes this path when the layout allows it (the layouts of MIC's
compiled tick, :func:`controllers.mic_layout.kernel_support`): one kernel, :func:`oic_tick`, with the minimum-norm
distribution (20); with another internal-force solver or an F_int input two halves, MIC's compiled object level
(:func:`controllers.mic_kernel.mic_object_tick`), the solver in Python, then :func:`oic_ee_tick`. It runs on MIC's
buffer layout (:class:`controllers.mic_layout.KernelLayout`, built from OIC's gains and offsets) and compiles in
MIC's own compiled phases (:mod:`controllers.mic_kernel`):

1. the object level up to the required object wrench (the object model, the error, the measured wrenches' total
   at the CoM, :math:`\\hat F_c` (A.5) with its low-pass step, the command (A.2)) and its distribution by G# (20)
   into Q_f, the world-aligned wrenches at the grasp points (a compliant grasp's moved to its EE origin);
2. each EE's commanded acceleration, the rigid-body image of the object's at the EE origin, from the *measured*
   object angular velocity :math:`\\omega`:

   .. math:: a_i = a_{cmd} + (\\alpha_{cmd} \\times + [\\omega]_\\times^2)\\, r_i, \\qquad \\alpha_i = \\alpha_{cmd},

   formed on the 6-D rows from the command on the object's task rows, then kept on the arm's task rows (every
   task selection of MIC's kernel: ``full``, ``position``, ``planar``, ``planar_position``, a ``full`` or
   ``planar`` object task), written into the output slot MIC's layout names ``ee_error_dot{i}`` (OIC's
   ``ee_acc_cmd{i}``);
3. each arm's torque :math:`J^T(\\Lambda a_i + \\tilde C + Q_f^{(i)}) + N(C + \\tau_0)` (MIC's arm torque, the
   law of :func:`controllers.base.task_torque`) and, with diagnostics, F_e,req and the internal force.

Euler (roll-pitch-yaw) object coordinates (``ci[EULER]``) as in MIC's tick: before the estimator, MIC's
:func:`controllers.mic_kernel.mic_euler_state` evaluates the coordinate maps into the scratch (a singular attitude
returns a status on which OIC redoes the tick on its Python path, which raises SingularityError), step 1 is MIC's
Euler object level (on a ``planar`` task in two phases, the solver distributing by the explicit G), and step 2 turns
the commanded coordinate acceleration into the physical one, :math:`\\alpha_{cmd} = S \\ddot\\delta_{cmd} + \\dot S
\\dot\\delta` (:meth:`mic_pin.core.payload.ObjectModel.acceleration_to_twist_dot`).

``tests/test_fast_controllers.py`` (angular coordinates) and ``tests/test_oic_kernel_euler.py`` (Euler) check it
against OIC's Python path (the reference) tick by tick and in closed loop. The kernel is cached on disk while
:data:`SOURCES_SHA256` matches the MIC files it compiles in (:mod:`controllers.derived_kernels`). Importing this
module imports numba.
"""

from __future__ import annotations

import numpy as np

from controllers.derived_kernels import derived_kernel
from controllers.mic_kernel import (
    WF,
    ArmIx,
    Ix,
    _arm,
    _arm_torque,
    _clear,
    _compliant_shift,
    _diagnostics,
    _grasp_phase,
    _object_phase,
    _rigid_image,
    _skew_into,
    reference_views,
)

__all__ = ["SOURCES_SHA256", "oic_ee_tick", "oic_tick"]

#: sha256 of the MIC files whose compiled functions the OIC tick compiles in (see :mod:`controllers.derived_kernels`)
SOURCES_SHA256 = {
    "mic_kernel.py": "ad33903a3d3674e0693fdeb5fe1147634ddb3231e86f6b28c4b9a7aa8ad2d1ec",
    "kernel_blocks.py": "50aaf1ee33e20e56f78aa818a00f11313546b78983b1e8cf1f9ea2214e0bb34b",
}

_kernel = derived_kernel(SOURCES_SHA256)


@_kernel
def _ee_accelerations(tw_obj: np.ndarray, ci: np.ndarray, out: np.ndarray, w: np.ndarray) -> None:  # pragma: no cover
    """Step 2's common terms: the commanded (a_G, alpha) on the 6-D rows and Ka = [alpha]x + [omega]x^2.

    The command x_dd_cmd (the output, on the object task rows) as the physical 6-vector into the first half of the
    scratch ``W_E6`` (zero off the task rows: :meth:`mic_pin.core.payload.ObjectModel.acceleration_to_twist_dot`;
    in Euler coordinates its angular rows alpha = S delta_dd + S_dot delta_dot, from the measured state's S, S_dot
    and delta_dot of :func:`controllers.mic_kernel.mic_euler_state`), Ka into ``KA`` (with [omega]x in ``KW``).
    """
    ox, oKw, oKa, oE6 = ci[Ix.O_X], WF.KW, WF.KA, ci[Ix.W_E6]
    mo, oro = ci[Ix.MO], ci[Ix.ROWS_O]
    for a in range(6):
        w[oE6 + a] = 0.0
    for b in range(mo):
        w[oE6 + ci[oro + b]] = out[ox + b]
    if ci[Ix.EULER] != 0:  # the generalised angular acceleration as alpha = S delta_dd + S_dot delta_dot
        oEu = ci[Ix.W_EULER]
        oS, oRd, oSd = oEu + 18, oEu + 39, oEu + 42  # (mic_euler_state's S, rpy_dot, S_dot)
        d0, d1, d2 = w[oE6 + 3], w[oE6 + 4], w[oE6 + 5]
        q0, q1, q2 = w[oRd], w[oRd + 1], w[oRd + 2]
        for a in range(3):
            w[oE6 + 3 + a] = (w[oS + 3 * a] * d0 + w[oS + 3 * a + 1] * d1 + w[oS + 3 * a + 2] * d2) + (
                w[oSd + 3 * a] * q0 + w[oSd + 3 * a + 1] * q1 + w[oSd + 3 * a + 2] * q2
            )
    _skew_into(tw_obj[3], tw_obj[4], tw_obj[5], w, oKw)
    _skew_into(w[oE6 + 3], w[oE6 + 4], w[oE6 + 5], w, oKa)
    for a in range(3):
        for b in range(3):
            w[oKa + 3 * a + b] += (
                w[oKw + 3 * a] * w[oKw + b] + w[oKw + 3 * a + 1] * w[oKw + 3 + b] + w[oKw + 3 * a + 2] * w[oKw + 6 + b]
            )


@_kernel
def oic_tick(  # pragma: no cover - compiled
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
    """One OIC tick (see the module doc); the arguments are those of :func:`controllers.mic_kernel.mic_tick`.

    The output ``out`` (MIC's layout, each arm's EE command in its ``ee_error_dot{i}`` slot) is cleared and filled,
    the scratch ``w`` (the controller's own, its object state slots included) written.

    Returns:
        0, or ``1 + i`` when arm i's task Cholesky failed (redo on the Python path), or ``-(1 + i)`` when arm i's
        torque is not finite.
    """
    p_ref, R_ref, tw_ref, acc_ref = reference_views(x, ci)
    _clear(out, ci[Ix.SIZE_OUT])
    _object_phase(p_ref, R_ref, tw_ref, acc_ref, H_obj, tw_obj, xdd_hat, x, cf, ci, out, w)
    _grasp_phase(H_obj, cf, ci, out, w)
    return oic_ee_tick(H_obj, tw_obj, x, diagnostics, cf, ci, out, w)


@_kernel
def oic_ee_tick(  # pragma: no cover - compiled
    H_obj: np.ndarray,
    tw_obj: np.ndarray,
    x: np.ndarray,
    diagnostics: bool,
    cf: np.ndarray,
    ci: np.ndarray,
    out: np.ndarray,
    w: np.ndarray,
) -> int:
    """Steps 2-3 from Q_f (the output's slot, at the grasp points) to the torques; the status of :func:`oic_tick`.

    Called by :func:`oic_tick`, and from Python as the second half of a two-phase OIC tick: after
    :func:`controllers.mic_kernel.mic_object_tick` (the same object level) and the internal-force solver, whose Q_f
    the caller wrote into ``out``.
    """
    A = np.empty((6, 6))
    y = np.empty(6)
    z = np.empty(6)
    _compliant_shift(H_obj, cf, ci, out, w)
    _ee_accelerations(tw_obj, ci, out, w)
    oXa, oR, oE6 = WF.XDD.value, ci[Ix.W_R_EE], ci[Ix.W_E6]  # (oXa an int, as in MIC: one _rigid_image)
    oA = oE6 + 6  # the arm's acceleration on the 6-D rows (the second half of W_E6)
    status = 0
    for i in range(ci[Ix.N]):
        for a in range(6):
            w[oA + a] = w[oE6 + a]
        _rigid_image(w, WF.KA, w[oR + 3 * i], w[oR + 3 * i + 1], w[oR + 3 * i + 2], w, oA)
        oXi, m, orow = _arm(ci, i, ArmIx.X), _arm(ci, i, ArmIx.M), _arm(ci, i, ArmIx.ROWS)
        for a in range(m):  # on the arm's task rows: the commanded acceleration and its output slot
            acc = w[oA + ci[orow + a]]
            w[oXa + a] = acc
            out[oXi + a] = acc
        s = _arm_torque(i, x, cf, ci, out, w, A if m == 6 else np.empty((m, m)), y, z)  # (the task matrix is m x m)
        if s > 0:
            return 1 + i
        if s < 0 and status == 0:
            status = -(1 + i)
    if diagnostics:
        _diagnostics(H_obj, x, cf, ci, out, w)
    return status
