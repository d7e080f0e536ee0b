"""The Q-weighted minimum-norm solution of ``G x = rhs``: MIC's ``G# rhs`` and the QP's fallback."""

from __future__ import annotations

import numpy as np

__all__ = ["min_norm"]


def min_norm(G: np.ndarray, Qinv: np.ndarray, rhs: np.ndarray, scale: float) -> np.ndarray:
    """Q-weighted least-norm x with G x = rhs (least squares in the range of G when G is rank deficient).

    Args:
        G: (rows, n) matrix.
        Qinv: (n, n) inverse of the weight Q.
        rhs: (rows,) right-hand side.
        scale: Scale of ``rhs`` the 1e-10 residual test of the direct solve refers to.

    Returns:
        ``Q^-1 G^T (G Q^-1 G^T)^-1 rhs`` when that solves ``G x = rhs``, else the least-squares solution.
    """
    QG = Qinv @ G.T
    M = G @ QG
    try:
        x = QG @ np.linalg.solve(M, rhs)
        if np.all(np.isfinite(x)) and float(np.max(np.abs(G @ x - rhs), initial=0.0)) <= 1e-10 * scale:
            return np.asarray(x)
    except np.linalg.LinAlgError:
        pass
    lam = np.linalg.lstsq(M, rhs, rcond=1e-12)[0]
    return np.asarray(QG @ lam)
