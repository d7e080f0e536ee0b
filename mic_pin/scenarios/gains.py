"""Impedance-gain helpers: k_d from a damping ratio, the paper's condition (32) and MIC's rigid-image ratios.

Per row i of the target impedance M_des e_dd + k_d e_dot + k_p e = -F_c (14), a mass-spring-damper:

.. math:: \\omega_i = \\sqrt{k_{p,i} / m_i}, \\qquad \\zeta_i = \\frac{k_{d,i}}{2 \\sqrt{k_{p,i}\\, m_i}}

- :func:`damping_from_ratio` gives k_d = 2 zeta sqrt(k_p m) per row; :func:`impedance_gains` builds a full
  :class:`controllers.ImpedanceGains` from k_p, M_des and zeta.
- :func:`check_gains` reports the paper's sufficient stability condition (32) (m_des, k_d, k_p > 0 on every row)
  and MIC's rigid-image condition: the EE impedances are the rigid image of the object's only when the linear and
  angular blocks have the same ratios M_des^-1 k_d and M_des^-1 k_p (see :mod:`controllers.mic`). Each broken
  condition is a :class:`mic_pin.exceptions.GainWarning` (or, with ``strict``, an :class:`InvalidInputError`).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from mic_pin.exceptions import GainWarning, InvalidInputError

if TYPE_CHECKING:
    from controllers import ImpedanceGains

__all__ = ["GainCheck", "check_gains", "damping_from_ratio", "damping_ratio", "impedance_gains", "natural_frequency"]


def _diag(x: Any, name: str) -> np.ndarray:
    """The diagonal of ``x`` (a scalar, a vector of diagonal entries or a square matrix) as a float vector."""
    a = np.asarray(x, dtype=float)
    if a.ndim == 2:
        if a.shape[0] != a.shape[1]:
            raise InvalidInputError(f"{name} must be square, got shape {a.shape}", name=name, value=a.shape)
        return np.diag(a).copy()
    return np.atleast_1d(a).copy()


def damping_from_ratio(k_p: Any, m: Any, zeta: Any = 1.0) -> np.ndarray:
    """k_d = 2 zeta sqrt(k_p m) per row [N s/m or N m s/rad].

    Args:
        k_p: Stiffness per row [N/m, N m/rad] (scalar, vector or diagonal matrix), >= 0.
        m: Desired inertia per row [kg, kg m^2], >= 0 (broadcast against ``k_p``).
        zeta: Damping ratio per row (1: critical), >= 0.

    Returns:
        The damping per row, a vector (broadcast of the three).

    Raises:
        InvalidInputError: a negative or non-finite entry.
    """
    kp, mm, z = _diag(k_p, "k_p"), _diag(m, "M_des"), _diag(zeta, "zeta")
    for name, v in (("k_p", kp), ("M_des", mm), ("zeta", z)):
        if not np.all(np.isfinite(v)) or np.any(v < 0.0):
            raise InvalidInputError(f"{name} must be finite and >= 0, got {v.tolist()}", name=name, value=v)
    out: np.ndarray = 2.0 * z * np.sqrt(kp * mm)
    return out


def damping_ratio(k_d: Any, k_p: Any, m: Any) -> np.ndarray:
    """Zeta = k_d / (2 sqrt(k_p m)) per row (inf where k_p m = 0 and k_d > 0)."""
    kd, kp, mm = _diag(k_d, "k_d"), _diag(k_p, "k_p"), _diag(m, "M_des")
    with np.errstate(divide="ignore", invalid="ignore"):
        out: np.ndarray = kd / (2.0 * np.sqrt(kp * mm))
    return out


def natural_frequency(k_p: Any, m: Any) -> np.ndarray:
    """Omega = sqrt(k_p / m) per row [rad/s]."""
    kp, mm = _diag(k_p, "k_p"), _diag(m, "M_des")
    with np.errstate(divide="ignore", invalid="ignore"):
        out: np.ndarray = np.sqrt(kp / mm)
    return out


@dataclass(frozen=True)
class GainCheck:
    """What :func:`check_gains` found.

    Attributes:
        condition_32: Every row has m_des > 0, k_d > 0 and k_p > 0 (the paper's (32), sufficient for stability
            of the free object impedance).
        rigid_image: The linear and angular blocks (rows 0-2 and 3-5 of a 6-row impedance; x, y and theta_z of a
            3-row planar one) have the same ratios M_des^-1 k_d and M_des^-1 k_p, to ``rtol`` (always True for
            other sizes).
        damping_ratio: zeta per row.
        natural_frequency: omega per row [rad/s].
        problems: One sentence per broken condition (empty when all hold).
    """

    condition_32: bool
    rigid_image: bool
    damping_ratio: np.ndarray
    natural_frequency: np.ndarray
    problems: tuple[str, ...]

    @property
    def ok(self) -> bool:
        """Both conditions hold."""
        return self.condition_32 and self.rigid_image


def _ratio_problem(name: str, r: np.ndarray, rtol: float) -> str | None:
    """A sentence when the ratio ``r`` is not one value on every row (6 rows, or 3 planar rows x, y, theta_z)."""
    if r.shape[0] not in (3, 6):
        return None
    split = 3 if r.shape[0] == 6 else 2
    lin, ang = r[:split], r[split:]
    ref = float(lin[0])
    if np.allclose(r, ref, rtol=rtol, atol=0.0):
        return None
    return (
        f"MIC's rigid image needs the same M_des^-1 {name} on every row: linear {lin.tolist()}, angular "
        f"{ang.tolist()} [1/s or 1/s^2]"
    )


def check_gains(
    M_des: Any, k_d: Any, k_p: Any, *, rtol: float = 1e-9, warn: bool = True, strict: bool = False
) -> GainCheck:
    """Check a choice of impedance gains against (32) and MIC's rigid-image ratios.

    Args:
        M_des: Desired inertia per row [kg, kg m^2] (vector or diagonal matrix).
        k_d: Damping per row [N s/m, N m s/rad].
        k_p: Stiffness per row [N/m, N m/rad].
        rtol: Relative tolerance of the ratio comparison.
        warn: Issue a :class:`mic_pin.exceptions.GainWarning` per broken condition.
        strict: Raise :class:`mic_pin.exceptions.InvalidInputError` instead of warning.

    Returns:
        The :class:`GainCheck`.

    Raises:
        InvalidInputError: sizes differ, or (``strict``) a condition is broken.
    """
    m, kd, kp = _diag(M_des, "M_des"), _diag(k_d, "k_d"), _diag(k_p, "k_p")
    if not (m.shape == kd.shape == kp.shape):
        raise InvalidInputError(
            f"M_des, k_d and k_p must have as many rows, got {m.shape[0]}, {kd.shape[0]}, {kp.shape[0]}",
            name="gains",
            value=(m.shape, kd.shape, kp.shape),
        )
    problems: list[str] = []
    bad = [name for name, v in (("M_des", m), ("k_d", kd), ("k_p", kp)) if not np.all(v > 0.0)]
    if bad:
        problems.append(f"(32) needs m_des, k_d, k_p > 0 on every row; not so for {', '.join(bad)}")
    ratio_problems: list[str] = []
    if not bad:
        for name, k in (("k_d", kd), ("k_p", kp)):
            p = _ratio_problem(name, k / m, rtol)
            if p is not None:
                ratio_problems.append(p)
    problems += ratio_problems
    if problems and strict:
        raise InvalidInputError("; ".join(problems), name="gains", value=(m.tolist(), kd.tolist(), kp.tolist()))
    if problems and warn:
        for p in problems:
            warnings.warn(p, GainWarning, stacklevel=2)
    return GainCheck(
        condition_32=not bad,
        rigid_image=not bad and not ratio_problems,
        damping_ratio=damping_ratio(kd, kp, m),
        natural_frequency=natural_frequency(kp, m),
        problems=tuple(problems),
    )


def impedance_gains(
    k_p: Sequence[float] | Any,
    M_des: Sequence[float] | Any,
    *,
    zeta: float | Sequence[float] = 1.0,
    k_d: Sequence[float] | Any | None = None,
    check: bool = True,
) -> ImpedanceGains:
    """An :class:`controllers.ImpedanceGains` from per-row stiffness and inertia, damped by ratio ``zeta``.

    Args:
        k_p: Stiffness per row [N/m, N m/rad] (6 rows: x, y, z, rx, ry, rz).
        M_des: Desired inertia per row [kg, kg m^2].
        zeta: Damping ratio (scalar or per row); ignored when ``k_d`` is given.
        k_d: Damping per row [N s/m, N m s/rad] (default 2 zeta sqrt(k_p m)).
        check: Warn (:class:`mic_pin.exceptions.GainWarning`) when the gains break (32) or the rigid-image ratios.

    Raises:
        InvalidInputError: negative entries or sizes that differ.
        NotPositiveDefiniteError: a zero row (from :class:`controllers.ImpedanceGains`).
    """
    from controllers import ImpedanceGains

    kp, m = _diag(k_p, "k_p"), _diag(M_des, "M_des")
    kd = damping_from_ratio(kp, m, zeta) if k_d is None else _diag(k_d, "k_d")
    if check:
        check_gains(m, kd, kp, warn=True)
    return ImpedanceGains(M_des=np.diag(m), k_d=np.diag(kd), k_p=np.diag(kp))
