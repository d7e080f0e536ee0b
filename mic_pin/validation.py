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

__all__ = ["as_matrix", "as_positive", "as_real", "as_spd", "as_unit_vector", "as_vector"]

_REAL_KINDS = ("f", "i", "u")


def as_real(value: Any, name: str) -> np.ndarray:
    """``value`` as a float array of any shape (no copy when it already is one; no finiteness check).

    Raises:
        InvalidInputError: not real numbers: None, a string, complex or boolean entries, ragged nesting, objects.
    """
    if value is None or isinstance(value, (str, bytes)):
        raise InvalidInputError(f"{name}: expected real numbers, got {value!r}", name=name, value=value)
    try:
        arr = np.asarray(value)
    except (ValueError, TypeError) as e:  # ragged nesting
        raise InvalidInputError(f"{name}: not a regular array of numbers ({e})", name=name, value=value) from e
    if arr.dtype.kind not in _REAL_KINDS:
        raise InvalidInputError(f"{name}: expected real numbers, got dtype {arr.dtype}", name=name, value=value)
    return arr.astype(float, copy=False)


def as_vector(value: Any, size: int | None, name: str) -> np.ndarray:
    """``value`` as a finite 1-D float array of length ``size`` (any length when None).

    Raises:
        InvalidInputError: not real numbers (:func:`as_real`).
        ShapeError: another size or shape.
        NonFiniteError: NaN or inf entries.
    """
    arr = np.atleast_1d(as_real(value, name))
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
    """``value`` as a finite 2-D float array of the given shape; a scalar or a vector becomes a diagonal.

    Raises:
        InvalidInputError: not real numbers (:func:`as_real`).
        ShapeError: another shape.
        NonFiniteError: NaN or inf entries.
    """
    arr = as_real(value, name)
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
    """``value`` as a symmetric positive definite ``size x size`` matrix (scalar or vector: diagonal).

    Entries up to the largest float are handled (the symmetric part is formed as ``0.5 a + 0.5 a^T``, which equals
    ``0.5 (a + a^T)`` exactly wherever the latter does not overflow).

    Raises:
        InvalidInputError, ShapeError, NonFiniteError: as :func:`as_matrix`.
        NotPositiveDefiniteError: not symmetric, not positive definite, or eigenvalues beyond the float range.
    """
    arr = as_matrix(value, (size, size), name)
    scale = max(1.0, float(np.max(np.abs(arr))))
    with np.errstate(over="ignore", invalid="ignore"):
        symmetric = np.allclose(arr, arr.T, rtol=0.0, atol=rtol * scale)
    if not symmetric:
        raise NotPositiveDefiniteError(name, arr, reason="not symmetric")
    sym = 0.5 * arr + 0.5 * arr.T
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            eig = np.linalg.eigvalsh(sym)
    except np.linalg.LinAlgError as e:
        raise NotPositiveDefiniteError(name, arr, reason=f"eigenvalues not computable: {e}") from e
    if not np.all(np.isfinite(eig)):
        raise NotPositiveDefiniteError(name, arr, eigenvalues=eig, reason="eigenvalues beyond the float range")
    if eig[0] <= 0.0:
        raise NotPositiveDefiniteError(name, arr, eigenvalues=eig)
    return sym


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
