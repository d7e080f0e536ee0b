"""controllers.mic_kernel's building blocks: the compiled log3 against Pinocchio's, the small Cholesky against numpy.

Tolerances are measured, not guessed. ``log3`` follows Pinocchio 4 operation by operation, so the two differ by
round-off only, but near pi the nominal branch is ill-conditioned: theta = acos((tr - 1) / 2) carries a round-off
of about eps / sin(theta) and the factor theta / sin(theta) amplifies it by pi / sin(theta)^2, so the bound used is
``8 eps (1 + 1 / sin(theta)^2)`` (the worst measured ratio over 40 000 draws was 2.9). Away from pi (theta <= 3)
the measured worst difference is 1.8e-14 [rad]; in the explicit near-pi branch and near identity it is < 1e-15.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from controllers import kernel_blocks
from controllers import mic_kernel as jit
from mic_pin.core.arm import PIVOT_RTOL

EPS = float(np.finfo(float).eps)


def _log3(R: np.ndarray) -> np.ndarray:
    out = np.full(3, np.nan)
    jit.log3(np.ascontiguousarray(R, dtype=float), out)
    return out


def _bound(theta: float) -> float:
    """Round-off bound of log3 against pin.log3 at angle theta (conditioning of theta / sin(theta))."""
    s = math.sin(theta)
    return 8.0 * EPS * (1.0 + 1.0 / max(s * s, 1e-300))


def _axes(rng: np.random.Generator, k: int) -> np.ndarray:
    a = rng.normal(size=(k, 3))
    return a / np.linalg.norm(a, axis=1, keepdims=True)


def test_log3_matches_pinocchio_on_random_rotations() -> None:
    rng = np.random.default_rng(11)
    axes = _axes(rng, 3000)
    thetas = np.concatenate([rng.uniform(0.0, np.pi, 2000), np.pi - 10.0 ** rng.uniform(-2.4, -1.0, 1000)])
    worst_far = 0.0
    for ax, th in zip(axes, thetas):
        R = pin.exp3(th * ax)
        ref = pin.log3(R)
        got = _log3(R)
        t = float(np.linalg.norm(ref))
        d = float(np.abs(got - ref).max())
        assert d <= _bound(t), (th, ax, d)
        if t <= 3.0:
            worst_far = max(worst_far, d)
    assert worst_far < 1e-13
    # and it is the rotation vector: exp3 of it gives R back
    R = pin.exp3(np.array([0.3, -1.2, 0.7]))
    np.testing.assert_allclose(pin.exp3(_log3(R)), R, atol=1e-15)


def test_log3_near_identity_uses_the_taylor_branch() -> None:
    rng = np.random.default_rng(12)
    for th in (1e-7, 3e-8, 1e-9, 1e-12, 1e-15, 1e-300, 0.0):
        for ax in _axes(rng, 20):
            R = pin.exp3(th * ax)
            got = _log3(R)
            np.testing.assert_allclose(got, pin.log3(R), rtol=0.0, atol=4.0 * EPS * max(th, 1e-300))
            np.testing.assert_allclose(got, th * ax, rtol=0.0, atol=4.0 * EPS * max(th, 1e-300) + 1e-17)
    np.testing.assert_array_equal(_log3(np.eye(3)), np.zeros(3))


def test_log3_near_pi() -> None:
    rng = np.random.default_rng(13)
    for d in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9):  # the explicit branch (cos < -1 + eps^(1/3))
        for ax in _axes(rng, 30):
            R = pin.exp3((np.pi - d) * ax)
            got = _log3(R)
            np.testing.assert_allclose(got, pin.log3(R), rtol=0.0, atol=4e-15)
            np.testing.assert_allclose(got, (np.pi - d) * ax, rtol=0.0, atol=1e-14)  # the truth (measured 7e-16)


def test_log3_exactly_pi() -> None:
    rng = np.random.default_rng(14)
    axes = np.vstack([np.eye(3), -np.eye(3), _axes(rng, 50)])
    for ax in axes:
        R = 2.0 * np.outer(ax, ax) - np.eye(3)  # rotation by pi about ax
        got = _log3(R)
        np.testing.assert_allclose(got, pin.log3(R), rtol=0.0, atol=4e-15)
        assert abs(np.linalg.norm(got) - np.pi) < 1e-14
        assert abs(abs(float(got.dot(ax))) - np.pi) < 1e-7  # +- pi ax (both are the log of R)
        np.testing.assert_allclose(pin.exp3(got), R, atol=1e-14)


@pytest.mark.parametrize("scale", [1e-9, 1e-6, 1e-3, 1e-2])
def test_log3_renormalises_like_pinocchio(scale: float) -> None:
    """Slightly non-orthonormal input: both renormalise the columns (c0, c1 normalised, c2 = c0 x c1, c0 = c1 x c2),
    so they still agree to round-off (measured worst ratio to the bound 2.4) while the raw matrix is off by scale."""
    rng = np.random.default_rng(15)
    for _ in range(200):
        R = pin.exp3(rng.normal(size=3)) + scale * rng.normal(size=(3, 3))
        ref = pin.log3(R)
        got = _log3(R)
        assert float(np.abs(got - ref).max()) <= _bound(float(np.linalg.norm(ref)))


def test_log3_flat_reads_and_writes_only_its_slots() -> None:
    rng = np.random.default_rng(16)
    R = pin.exp3(rng.normal(size=3))
    Rf = np.full(9 + 13, 7.0)
    Rf[5:14] = R.reshape(9)
    out = np.full(10, -3.0)
    work = np.empty(12)
    jit.log3_flat(Rf, 5, out, 4, work)
    np.testing.assert_allclose(out[4:7], pin.log3(R), atol=1e-14)
    np.testing.assert_array_equal(np.delete(out, [4, 5, 6]), -3.0)
    np.testing.assert_array_equal(Rf[5:14], R.reshape(9))  # the input is not overwritten (work is the scratch)


@pytest.mark.parametrize("m", [1, 2, 3, 4, 5, 6])
def test_cholesky_solve_matches_numpy(m: int) -> None:
    rng = np.random.default_rng(100 + m)
    for _ in range(20):
        B = rng.normal(size=(m, m))
        A = B @ B.T + 10.0 ** rng.uniform(-3, 1) * np.eye(m)
        b = rng.normal(size=m)
        L = A.copy()
        assert jit.cholesky_inplace(L) is True
        np.testing.assert_allclose(np.tril(L), np.linalg.cholesky(A), rtol=0.0, atol=1e-13 * np.sqrt(np.abs(A).max()))
        x = np.empty(m)
        jit.cholesky_solve(L, b, x)
        expected = np.linalg.solve(A, b)
        cond = np.linalg.cond(A)
        np.testing.assert_allclose(x, expected, rtol=0.0, atol=16 * EPS * cond * np.abs(expected).max())
        np.testing.assert_allclose(A @ x, b, rtol=0.0, atol=1e-12 * np.abs(A).max() * np.abs(x).max() + 1e-13)
        y = b.copy()
        jit.cholesky_solve(L, y, y)  # in place (x may be b)
        np.testing.assert_array_equal(y, x)


def test_cholesky_fails_on_a_singular_matrix() -> None:
    v = np.array([1.0, 2.0, -1.0])
    assert jit.cholesky_inplace(np.outer(v, v)) is False  # rank 1: the second pivot is exactly 0
    assert jit.cholesky_inplace(np.zeros((2, 2))) is False


def test_cholesky_fails_on_an_indefinite_matrix() -> None:
    assert jit.cholesky_inplace(np.diag([2.0, 1.0, -1e-12])) is False
    assert jit.cholesky_inplace(np.array([[1.0, 2.0], [2.0, 1.0]])) is False  # eigenvalues 3, -1


@pytest.mark.parametrize("where", [(0, 0), (2, 2), (3, 1)])
def test_cholesky_fails_on_a_nan_entry(where: tuple[int, int]) -> None:
    rng = np.random.default_rng(17)
    B = rng.normal(size=(4, 4))
    A = B @ B.T + np.eye(4)
    A[where] = A[where[::-1]] = np.nan
    assert jit.cholesky_inplace(A) is False


def test_the_tick_records_the_blocks_it_compiles_in() -> None:
    """numba's cache tracks only the file of the function compiled: an edit of controllers/kernel_blocks.py must come
    with an edit of controllers/mic_kernel.py (its recorded hash), which invalidates the cached tick."""
    import hashlib
    from pathlib import Path

    digest = hashlib.sha256(Path(kernel_blocks.__file__).read_bytes()).hexdigest()
    assert jit.BLOCKS_SHA256 == digest, "update controllers/mic_kernel.py's BLOCKS_SHA256 to " + digest
    assert kernel_blocks.PIVOT_RTOL == PIVOT_RTOL  # the literal the compiled Cholesky uses is the arm's tolerance
