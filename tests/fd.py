"""Finite-difference helpers for the test suite: derivatives taken through ``pin.integrate`` (on the model's
configuration manifold, so free-flyers, planar joints and quaternions are handled correctly).

Use central differences; with the default step 1e-6 the truncation error is ~1e-12 and round-off ~1e-10 for
quantities of order one, so compare with ``atol`` around 1e-7 .. 1e-8.

Example:
    >>> from tests.fd import fd_frame_jacobian
    >>> J_fd = fd_frame_jacobian(model, q, frame_id)  # (6, nv), LOCAL_WORLD_ALIGNED
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

__all__ = [
    "fd_along_motion",
    "fd_configuration_jacobian",
    "fd_frame_jacobian",
    "fd_jacobian",
    "fd_time_derivative",
    "frame_pose",
]

DEFAULT_EPS = 1e-6


def _unit(nv: int, k: int) -> np.ndarray:
    e = np.zeros(nv)
    e[k] = 1.0
    return e


def fd_jacobian(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, eps: float = DEFAULT_EPS) -> np.ndarray:
    """Central-difference Jacobian of ``f`` at a point ``x`` of a vector space (not a configuration: see
    :func:`fd_configuration_jacobian` for those). Returns shape ``f(x).shape + (x.size,)``."""
    x = np.asarray(x, dtype=float)
    cols = []
    for k in range(x.size):
        dx = np.zeros_like(x)
        dx.flat[k] = eps
        cols.append((np.asarray(f(x + dx), dtype=float) - np.asarray(f(x - dx), dtype=float)) / (2.0 * eps))
    return np.stack(cols, axis=-1)


def fd_configuration_jacobian(
    model: pin.Model, f: Callable[[np.ndarray], np.ndarray], q: np.ndarray, eps: float = DEFAULT_EPS
) -> np.ndarray:
    """Central-difference Jacobian of a vector function of the configuration: column k is
    ``(f(q ⊕ eps e_k) - f(q ⊖ eps e_k)) / (2 eps)``, with ``⊕`` = ``pin.integrate``.

    Args:
        model: The model whose configuration manifold ``q`` lives on.
        f: Function of q returning an array of shape (n,).
        q: Configuration, shape (nq,).
        eps: Step in the tangent space.

    Returns:
        Array of shape (n, nv).
    """
    cols = []
    for k in range(model.nv):
        dq = eps * _unit(model.nv, k)
        fp = np.asarray(f(pin.integrate(model, q, dq)), dtype=float)
        fm = np.asarray(f(pin.integrate(model, q, -dq)), dtype=float)
        cols.append((fp - fm) / (2.0 * eps))
    return np.stack(cols, axis=-1)


def frame_pose(model: pin.Model, q: np.ndarray, frame_id: int, data: pin.Data | None = None) -> pin.SE3:
    """World placement of a frame at configuration ``q`` (forward kinematics on a scratch data)."""
    d = model.createData() if data is None else data
    pin.framesForwardKinematics(model, d, q)
    return d.oMf[frame_id].copy()


def fd_frame_jacobian(model: pin.Model, q: np.ndarray, frame_id: int, eps: float = DEFAULT_EPS) -> np.ndarray:
    """Finite-difference LOCAL_WORLD_ALIGNED frame Jacobian ``(6, nv)``: linear rows from the frame origin's world
    position, angular rows from ``log3(R(q ⊕ δ) R(q ⊖ δ)^T) / (2 eps)`` (world axes).
    """
    d = model.createData()
    cols = []
    for k in range(model.nv):
        dq = eps * _unit(model.nv, k)
        Mp = frame_pose(model, pin.integrate(model, q, dq), frame_id, d)
        Mm = frame_pose(model, pin.integrate(model, q, -dq), frame_id, d)
        lin = (Mp.translation - Mm.translation) / (2.0 * eps)
        ang = pin.log3(Mp.rotation @ Mm.rotation.T) / (2.0 * eps)
        cols.append(np.concatenate([lin, ang]))
    return np.stack(cols, axis=-1)


def fd_along_motion(
    model: pin.Model, f: Callable[[np.ndarray], np.ndarray], q: np.ndarray, v: np.ndarray, eps: float = DEFAULT_EPS
) -> np.ndarray:
    """Central-difference time derivative of ``f(q(t))`` at t = 0 along ``q(t) = q ⊕ t v`` (constant tangent
    velocity ``v``, zero joint acceleration): ``(f(q ⊕ eps v) - f(q ⊖ eps v)) / (2 eps)``.

    With ``f(q) = J(q) v`` this is ``J̇ q̇`` (the classical drift acceleration at zero ``q̈``).
    """
    fp = np.asarray(f(pin.integrate(model, q, eps * v)), dtype=float)
    fm = np.asarray(f(pin.integrate(model, q, -eps * v)), dtype=float)
    return (fp - fm) / (2.0 * eps)


def fd_time_derivative(f: Callable[[float], np.ndarray], t: float, eps: float = DEFAULT_EPS) -> np.ndarray:
    """Central-difference derivative of a function of time: ``(f(t + eps) - f(t - eps)) / (2 eps)``."""
    return (np.asarray(f(t + eps), dtype=float) - np.asarray(f(t - eps), dtype=float)) / (2.0 * eps)
