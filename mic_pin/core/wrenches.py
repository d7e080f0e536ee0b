"""Wrench algebra shared by the controllers, the estimators and the plant (one place, one convention).

Wrenches are ``(f, n)``, linear then angular [N, N m], world-aligned (``LOCAL_WORLD_ALIGNED``) unless stated.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["shift_wrench", "wrench_sum_at"]

_ANTI_P = np.array([5, 6, 1])  # (1,2), (2,0), (0,1) of a flattened 3x3
_ANTI_M = np.array([7, 2, 3])  # (2,1), (0,2), (1,0)


def wrench_sum_at(
    wrenches: Sequence[np.ndarray] | np.ndarray, points: Sequence[np.ndarray] | np.ndarray, point: np.ndarray
) -> np.ndarray:
    r"""Sum of wrenches applied at ``points``, moved to ``point`` (all world-aligned).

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
    total = np.add.reduce(W, axis=0)
    A = (r.T @ W[:, :3]).ravel()  # sum_i r_i f_i^T: its antisymmetric part is sum_i r_i x f_i
    total[3:] += A[_ANTI_P] - A[_ANTI_M]
    return total


def shift_wrench(wrench: np.ndarray, source: np.ndarray, target: np.ndarray) -> np.ndarray:
    r"""Wrenches (f, n) about ``source`` re-expressed about ``target`` (world-aligned) [N, N m]; a new array.

    One wrench (6,) with points (3,), or k of them row by row: (k, 6) with (k, 3) points. Only the difference of the
    points matters (both may be relative to any common origin, e.g. the object's CoM).

    .. math:: n_{target} = n_{source} + (p_{source} - p_{target}) \times f
    """
    w = np.asarray(wrench, dtype=float)
    out = w.copy()
    out[..., 3:] += np.cross(np.asarray(source, dtype=float) - np.asarray(target, dtype=float), w[..., :3])
    return out


def _rows(value: Sequence[np.ndarray] | np.ndarray, k: int) -> np.ndarray:
    return np.asarray(value, dtype=float).reshape(-1, k)
