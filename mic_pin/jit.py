"""Compiled building blocks (numba) for the controllers' hot path: SO(3) log and small Cholesky solves.

Importing this module imports numba (about 0.3 s); :mod:`mic_pin` and :mod:`controllers` import it only when a
controller builds its compiled path (:mod:`controllers.mic_kernel`). Every function is ``numba.njit`` compiled on
first call and cached on disk next to this file (``__pycache__``), so a machine compiles each signature once.

The functions mirror, to round-off, the Pinocchio and LAPACK routines the Python path uses
(``tests/test_jit.py`` checks them against ``pin.log3`` and ``numpy.linalg``):

- :func:`log3`, :func:`log3_flat`: Pinocchio 4's ``log3`` (renormalised rotation, Taylor expansion near 0, the explicit
  formula near pi), ported because a compiled kernel cannot call into Pinocchio;
- :func:`cholesky_inplace`, :func:`cholesky_solve`: the factorisation of a small SPD matrix (the task-space
  :math:`J H^{-1} J^T + \\lambda^2 I`, at most 6x6), reporting failure like LAPACK's ``dpotrf`` (``info != 0``).

Environment: ``MIC_PIN_JIT=0`` keeps every controller on its Python path (numba is then not imported).
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["cholesky_inplace", "cholesky_solve", "kernel", "log3", "log3_flat"]

#: the options of every compiled function here and in the kernels: cached on disk, no GIL, NumPy's error model
#: (a division by zero gives inf or NaN, which the callers' finiteness checks catch, instead of raising)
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

    Returns False (A left partly overwritten) when a pivot is not positive or not finite, as ``dpotrf``'s
    ``info != 0``.
    """
    m = A.shape[0]
    for j in range(m):
        d = A[j, j]
        for k in range(j):
            d -= A[j, k] * A[j, k]
        if not d > 0.0:  # (also catches NaN)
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
