"""Wrench algebra shared by the controllers, the estimators and the plant (one place, one convention).

Wrenches are ``(f, n)``, linear then angular [N, N m], world-aligned (``LOCAL_WORLD_ALIGNED``) unless stated.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["shift_wrench", "wrench_sum_at"]


def wrench_sum_at(
    wrenches: Sequence[np.ndarray] | np.ndarray, points: Sequence[np.ndarray] | np.ndarray, point: np.ndarray
) -> np.ndarray:
    r"""Sum of wrenches applied at ``points``, moved to ``point`` (all world-aligned).

    Evaluated point after point in Python floats (for the few points of a control tick, cheaper than the numpy
    calls it would take), in the order of the compiled MIC tick's own loop (:mod:`controllers.mic_kernel`), so the
    two agree bit for bit.

    Args:
        wrenches: Per application point, the wrench (f, n) [N, N m] about that point ((k, 6) array or a list).
        points: The application points in the world [m] ((k, 3) array or a list).
        point: Where the sum is expressed, e.g. the object's CoM [m].

    Returns:
        The (6,) total wrench about ``point`` [N, N m].

    .. math:: f = \sum_i f_i, \quad n = \sum_i n_i + (p_i - p) \times f_i
    """
    W = wrenches if isinstance(wrenches, np.ndarray) and wrenches.ndim == 2 else _rows(wrenches, 6)
    P = points if isinstance(points, np.ndarray) and points.ndim == 2 else _rows(points, 3)
    r = P - np.asarray(point, dtype=float)
    fx = fy = fz = mx = my = mz = 0.0
    for (rx, ry, rz), (f0, f1, f2, n0, n1, n2) in zip(r.tolist(), W.tolist()):
        fx += f0
        fy += f1
        fz += f2
        mx += n0 + ry * f2 - rz * f1
        my += n1 + rz * f0 - rx * f2
        mz += n2 + rx * f1 - ry * f0
    return np.array((fx, fy, fz, mx, my, mz))


def shift_wrench(wrench: np.ndarray, source: np.ndarray, target: np.ndarray) -> np.ndarray:
    r"""Wrenches (f, n) about ``source`` re-expressed about ``target`` (world-aligned) [N, N m]; a new array.

    One wrench (6,) with points (3,), or k of them row by row: (k, 6) with (k, 3) points. Only the difference of the
    points matters (both may be relative to any common origin, e.g. the object's CoM).

    .. math:: n_{target} = n_{source} + (p_{source} - p_{target}) \times f
    """
    w = np.asarray(wrench, dtype=float)
    src, tgt = np.asarray(source, dtype=float), np.asarray(target, dtype=float)
    if w.shape == (6,) and src.shape == (3,) and tgt.shape == (3,):
        return np.array(_shift_one(w.tolist(), src.tolist(), tgt.tolist()))
    if w.ndim == 2 and w.shape[0] <= 8 and w.shape[1] == 6 and src.shape == tgt.shape == (w.shape[0], 3):
        # a few wrenches (the controllers' ticks, per compliant grasp)
        rows = [_shift_one(a, b, c) for a, b, c in zip(w.tolist(), src.tolist(), tgt.tolist())]
        return np.array(rows, dtype=float).reshape(w.shape)
    out = w.copy()
    out[..., 3:] += np.cross(src - tgt, w[..., :3])
    return out


def _shift_one(w: list[float], s: list[float], t: list[float]) -> tuple[float, ...]:
    """One wrench moved from s to t, in Python floats: np.cross's own products and differences (the same doubles)."""
    f0, f1, f2, n0, n1, n2 = w
    d0, d1, d2 = s[0] - t[0], s[1] - t[1], s[2] - t[2]
    return (f0, f1, f2, n0 + (d1 * f2 - d2 * f1), n1 + (d2 * f0 - d0 * f2), n2 + (d0 * f1 - d1 * f0))


def _rows(value: Sequence[np.ndarray] | np.ndarray, k: int) -> np.ndarray:
    return np.asarray(value, dtype=float).reshape(-1, k)
