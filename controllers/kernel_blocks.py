"""The compiled building blocks of MIC's tick (:mod:`controllers.mic_kernel`), ported from Pinocchio and LAPACK.

:func:`log3` / :func:`log3_flat` are Pinocchio 4's ``log3`` (renormalised rotation, Taylor expansion near 0, the
explicit formula near pi), ported because a kernel cannot call into Pinocchio; :func:`cholesky_inplace` /
:func:`cholesky_solve` factor and solve the (at most 6x6) task-space matrix, failing like LAPACK's ``dpotrf`` and
also on a pivot at round-off level (:data:`PIVOT_RTOL`, the Python path's :data:`mic_pin.core.arm.PIVOT_RTOL`);
:func:`mul33` / :func:`mul33t` are 3x3 products on flat buffers; :func:`matrix_to_rpy` (Pinocchio 4's ``matrixToRpy``
on Eigen's ``eulerAngles(2, 1, 0)``), :func:`rpy_jacobian`, :func:`rpy_jacobian_inverse` and
:func:`rpy_jacobian_time_derivative` (``pin.rpy``'s, world frame) the roll-pitch-yaw maps of Euler object coordinates.
``tests/test_mic_kernel_blocks.py`` checks them against ``pin.log3``, ``pin.rpy`` and ``numpy.linalg``.

numba's disk cache tracks only the source file of the function it compiles: the tick's kernels in
:mod:`controllers.mic_kernel` compile these blocks in, so that module records this file's hash
(:data:`controllers.mic_kernel.BLOCKS_SHA256`, checked by the tests) and an edit here must come with an edit there,
which invalidates the cached tick. Importing this module imports numba and applies ``MIC_PIN_CACHE_DIR``
(:mod:`controllers.jit_cache`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from controllers.jit_cache import configure_cache_dir

__all__ = [
    "PIVOT_RTOL",
    "cholesky_inplace",
    "cholesky_solve",
    "kernel",
    "log3",
    "log3_flat",
    "matrix_to_rpy",
    "mul33",
    "mul33t",
    "rpy_jacobian",
    "rpy_jacobian_inverse",
    "rpy_jacobian_time_derivative",
]

configure_cache_dir()  # MIC_PIN_CACHE_DIR, before any kernel is defined (numba fixes a cache's place then)

#: the options of every compiled function of the tick: cached on disk, no GIL, NumPy's error model (a division by
#: zero gives inf or NaN, which the finiteness check on the torques catches, instead of raising)
kernel = numba.njit(cache=True, nogil=True, error_model="numpy")

#: :data:`mic_pin.core.arm.PIVOT_RTOL` written out (a global is frozen into the cached code: a literal here keeps
#: a change of it visible to the cache; tests/test_mic_kernel_blocks.py checks the two agree)
PIVOT_RTOL = 1e-13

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
def mul33(A: np.ndarray, Bf: np.ndarray, bo: int, out: np.ndarray, oo: int) -> None:  # pragma: no cover
    """out[oo:oo + 9] = A B (row-major), A the top-left 3x3 of a 2-D array, B = Bf[bo:bo + 9] row-major."""
    for a in range(3):
        for b in range(3):
            out[oo + 3 * a + b] = A[a, 0] * Bf[bo + b] + A[a, 1] * Bf[bo + 3 + b] + A[a, 2] * Bf[bo + 6 + b]


@kernel
def mul33t(Af: np.ndarray, ao: int, B: np.ndarray, out: np.ndarray, oo: int) -> None:  # pragma: no cover
    """out[oo:oo + 9] = A B^T (row-major), A = Af[ao:ao + 9] row-major, B the top-left 3x3 of a 2-D array."""
    for a in range(3):
        for b in range(3):
            out[oo + 3 * a + b] = Af[ao + 3 * a] * B[b, 0] + Af[ao + 3 * a + 1] * B[b, 1] + Af[ao + 3 * a + 2] * B[b, 2]


@kernel
def matrix_to_rpy(R: np.ndarray) -> tuple[float, float, float]:  # pragma: no cover - compiled
    """``pin.rpy.matrixToRpy(R)``: (roll, pitch, yaw) [rad] with R = Rz(y) Ry(p) Rx(r), pitch in [-pi/2, pi/2].

    Eigen's ``R.eulerAngles(2, 1, 0)`` (its odd, a0 != a2 branch: i, j, k = 2, 1, 0), reversed, then Pinocchio's
    fold of the pitch into [-pi/2, pi/2]. ``R`` is the top-left 3x3 of a 2-D array.
    """
    pi = math.pi
    a0 = math.atan2(R[1, 0], R[0, 0])
    c2 = math.sqrt(R[2, 2] * R[2, 2] + R[2, 1] * R[2, 1])
    if a0 < 0.0:
        a0 += pi
        a1 = math.atan2(-R[2, 0], -c2)
    else:
        a1 = math.atan2(-R[2, 0], c2)
    s1 = math.sin(a0)
    c1 = math.cos(a0)
    a2 = math.atan2(s1 * R[0, 2] - c1 * R[1, 2], c1 * R[1, 1] - s1 * R[0, 1])
    r, p, y = a2, a1, a0
    if p < -pi / 2:
        p += 2 * pi
    if p > pi / 2:
        p = pi - p
        if r < 0.0:
            r += pi
        else:
            r -= pi
        y -= pi
    return r, p, y


@kernel
def rpy_jacobian(p: float, y: float, out: np.ndarray, oo: int) -> None:  # pragma: no cover - compiled
    """``out[oo:oo + 9]`` = ``pin.rpy.computeRpyJacobian(rpy, pin.WORLD)`` (row-major): omega = S rpy_dot."""
    sp, cp = math.sin(p), math.cos(p)
    sy, cy = math.sin(y), math.cos(y)
    out[oo], out[oo + 1], out[oo + 2] = cp * cy, -sy, 0.0
    out[oo + 3], out[oo + 4], out[oo + 5] = cp * sy, cy, 0.0
    out[oo + 6], out[oo + 7], out[oo + 8] = -sp, 0.0, 1.0


@kernel
def rpy_jacobian_inverse(p: float, y: float, out: np.ndarray, oo: int) -> None:  # pragma: no cover - compiled
    """``out[oo:oo + 9]`` = ``pin.rpy.computeRpyJacobianInverse(rpy, pin.WORLD)`` (row-major), S^-1."""
    sp, cp = math.sin(p), math.cos(p)
    sy, cy = math.sin(y), math.cos(y)
    tp = sp / cp
    out[oo], out[oo + 1], out[oo + 2] = cy / cp, sy / cp, 0.0
    out[oo + 3], out[oo + 4], out[oo + 5] = -sy, cy, 0.0
    out[oo + 6], out[oo + 7], out[oo + 8] = cy * tp, sy * tp, 1.0


@kernel
def rpy_jacobian_time_derivative(  # pragma: no cover - compiled
    p: float, y: float, dp: float, dy: float, out: np.ndarray, oo: int
) -> None:
    """``out[oo:oo + 9]`` = ``pin.rpy.computeRpyJacobianTimeDerivative(rpy, rpy_dot, pin.WORLD)`` (row-major)."""
    sp, cp = math.sin(p), math.cos(p)
    sy, cy = math.sin(y), math.cos(y)
    out[oo], out[oo + 1], out[oo + 2] = -sp * cy * dp - cp * sy * dy, -cy * dy, 0.0
    out[oo + 3], out[oo + 4], out[oo + 5] = cp * cy * dy - sp * sy * dp, -sy * dy, 0.0
    out[oo + 6], out[oo + 7], out[oo + 8] = -cp * dp, 0.0, 0.0
