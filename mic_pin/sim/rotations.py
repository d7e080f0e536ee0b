"""Rotations as the plant's hot path holds them: row-major 3x3 rotations as 9-float tuples, 3-vectors as floats.

The force model runs at every dynamics evaluation and the wrist-wrench readout at every control tick, on a handful
of 3-vectors, where a numpy call (and even a Python call per 3-vector) costs more than the arithmetic: they write
the products R v inline, on these types, in the order of operations the recorded series depend on.
:func:`compose` multiplies two such rotations; :func:`quaternions_xyzw` is the recorder's vectorised
rotation-to-quaternion conversion.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Rot9", "Vec3", "compose", "quaternions_xyzw"]

#: A rotation matrix, row-major: (R00, R01, R02, R10, R11, R12, R20, R21, R22).
Rot9 = tuple[float, ...]
Vec3 = tuple[float, float, float]


def compose(A: Rot9, B: Rot9) -> Rot9:
    """A B for row-major rotations (row-major result)."""
    a00, a01, a02, a10, a11, a12, a20, a21, a22 = A
    b00, b01, b02, b10, b11, b12, b20, b21, b22 = B
    return (
        a00 * b00 + a01 * b10 + a02 * b20,
        a00 * b01 + a01 * b11 + a02 * b21,
        a00 * b02 + a01 * b12 + a02 * b22,
        a10 * b00 + a11 * b10 + a12 * b20,
        a10 * b01 + a11 * b11 + a12 * b21,
        a10 * b02 + a11 * b12 + a12 * b22,
        a20 * b00 + a21 * b10 + a22 * b20,
        a20 * b01 + a21 * b11 + a22 * b21,
        a20 * b02 + a21 * b12 + a22 * b22,
    )


def quaternions_xyzw(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w) with w >= 0 of rotation matrices (n, 3, 3) (Shepperd's method, vectorised)."""
    n = R.shape[0]
    out = np.zeros((n, 4))
    tr = np.trace(R, axis1=1, axis2=2)
    diag = np.stack([R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]], axis=1)
    case = np.where(tr >= diag.max(axis=1), 3, diag.argmax(axis=1)) if n else np.zeros(0, dtype=int)
    for c in range(4):
        m = case == c
        if not m.any():
            continue
        Rm = R[m]
        if c == 3:
            s = 2.0 * np.sqrt(1.0 + tr[m])
            out[m] = np.stack(
                [
                    (Rm[:, 2, 1] - Rm[:, 1, 2]) / s,
                    (Rm[:, 0, 2] - Rm[:, 2, 0]) / s,
                    (Rm[:, 1, 0] - Rm[:, 0, 1]) / s,
                    0.25 * s,
                ],
                axis=1,
            )
        else:
            i, j, k = c, (c + 1) % 3, (c + 2) % 3
            s = 2.0 * np.sqrt(1.0 + Rm[:, i, i] - Rm[:, j, j] - Rm[:, k, k])
            qv = np.zeros((Rm.shape[0], 4))
            qv[:, i] = 0.25 * s
            qv[:, j] = (Rm[:, j, i] + Rm[:, i, j]) / s
            qv[:, k] = (Rm[:, k, i] + Rm[:, i, k]) / s
            qv[:, 3] = (Rm[:, k, j] - Rm[:, j, k]) / s
            out[m] = qv
    out[out[:, 3] < 0] *= -1.0
    return out
