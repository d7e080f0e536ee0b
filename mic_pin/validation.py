"""Input normalisation and checks shared by the library (raise :mod:`mic_pin.exceptions`, never ``assert``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from mic_pin.exceptions import (
    InvalidInputError,
    NonFiniteError,
    NotPositiveDefiniteError,
    NotPositiveError,
    ShapeError,
)

__all__ = ["as_matrix", "as_positive", "as_spd", "as_unit_vector", "as_vector"]


def as_vector(value: Any, size: int | None, name: str) -> np.ndarray:
    """``value`` as a finite 1-D float array of length ``size`` (any length when None)."""
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.ndim != 1 or (size is not None and arr.shape[0] != size):
        raise ShapeError(name, (size if size is not None else -1,), tuple(arr.shape))
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(name, arr)
    return arr


def as_unit_vector(value: Any, size: int, name: str, *, field: str = "") -> np.ndarray:
    """``value`` as a finite 1-D float array of length ``size``, normalised (a direction, e.g. a plane's normal).

    Raises:
        ShapeError / NonFiniteError: as :func:`as_vector`.
        InvalidInputError: a zero vector (norm < 1e-12); its ``name`` attribute is ``field`` (default ``name``).
    """
    v = as_vector(value, size, name)
    norm = float(np.linalg.norm(v))
    if norm < 1e-12:
        raise InvalidInputError(f"{name} must be a non-zero vector, got {v}", name=field or name, value=v)
    return v / norm


def as_matrix(value: Any, shape: tuple[int, int], name: str) -> np.ndarray:
    """``value`` as a finite 2-D float array of the given shape; a scalar or a vector becomes a diagonal."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = float(arr) * np.eye(shape[0])
    elif arr.ndim == 1 and shape[0] == shape[1] and arr.shape[0] == shape[0]:
        arr = np.diag(arr)
    if arr.shape != shape:
        raise ShapeError(name, shape, tuple(arr.shape))
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(name, arr)
    return arr


def as_spd(value: Any, size: int, name: str, rtol: float = 1e-9) -> np.ndarray:
    """``value`` as a symmetric positive definite ``size x size`` matrix (scalar or vector: diagonal)."""
    arr = as_matrix(value, (size, size), name)
    scale = max(1.0, float(np.max(np.abs(arr))))
    if not np.allclose(arr, arr.T, rtol=0.0, atol=rtol * scale):
        raise NotPositiveDefiniteError(name, arr, reason="not symmetric")
    eig = np.linalg.eigvalsh(0.5 * (arr + arr.T))
    if eig[0] <= 0.0:
        raise NotPositiveDefiniteError(name, arr, eigenvalues=eig)
    return 0.5 * (arr + arr.T)


def as_positive(value: Any, name: str) -> float:
    """``value`` as a finite float > 0."""
    try:
        x = float(value)
    except (TypeError, ValueError) as e:
        raise NotPositiveError(name, value) from e
    if not np.isfinite(x):
        raise NonFiniteError(name, value)
    if x <= 0.0:
        raise NotPositiveError(name, value)
    return x
