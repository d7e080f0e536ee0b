"""MIC (B.1-B.3) and OIC (B.6-B.7) for the three-mass chain, with the controller's own (possibly wrong) model.

Each law holds a :class:`~mic_pin.linear.model.ChainParams` *model* whose masses are the paper's estimates
m̂1, m̂2, m̂3 (and whose springs, dampers and free lengths are the controller's beliefs); the plant's true
parameters live elsewhere (:mod:`mic_pin.linear.simulate`). Errors are ``e_i = x_i,des - x_i`` (the paper's (5)).
The references of m1 and m2 follow the object's through the free lengths (B.3):
``x2,des = x3,des - l2``, ``x1,des = x3,des - l1 - l2``.

MIC (B.2), with the line the text extraction lost restored as the m3 impedance term
``m̂3 m_des^-1 (m_des x3des'' + k_d e3' + k_p e3 + f_c)``:

.. math::

    F_1 = \\sum_{i=1}^{3} \\hat m_i\\, m_{des}^{-1}(m_{des}\\ddot x_{i,des} + k_d\\dot e_i + k_p e_i + f_c)
          + [\\text{spring/damper forces of (27) on each mass}] - (f_o + f_c)

OIC (B.6, B.7): the same with every ``a_i`` replaced by the object's commanded acceleration
``xcmd'' = m_des^-1 (m_des x3des'' + k_d e3' + k_p e3 + f_c)``.

The spring and damper compensation terms of (B.2) and (B.7) are the internal forces of (27), written once for each
mass: they cancel pairwise, identically, whatever the controller believes k1, b1, k2, b2, l1, l2 to be. They are kept
literally here (and cancel to rounding); the effective laws are

.. math::

    F_{MIC} = \\sum_i \\hat m_i a_i - f_o - f_c,

    F_{OIC} = (\\hat m_1 + \\hat m_2 + \\hat m_3)\\ddot x_{cmd} - f_o - f_c.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from mic_pin.exceptions import InvalidInputError, NonFiniteError, UnknownNameError
from mic_pin.linear.model import PAPER_CHAIN, ChainParams
from mic_pin.validation import as_positive

__all__ = [
    "AffineGains",
    "ChainLaw",
    "ExpReference",
    "ImpedanceGains",
    "MICLaw",
    "OICLaw",
    "make_law",
]


@dataclass(frozen=True)
class ExpReference:
    """Object reference ``x3,des(t) = amplitude (1 - exp(-t / tau))`` [m] (the paper: amplitude 1 m, tau 1 s)."""

    amplitude: float = 1.0
    tau: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "tau", as_positive(self.tau, "tau"))
        object.__setattr__(self, "amplitude", _finite_real(self.amplitude, "amplitude"))

    def __call__(self, t: float) -> tuple[float, float, float]:
        """(x3des [m], x3des' [m/s], x3des'' [m/s^2]) at time ``t`` [s].

        Raises:
            InvalidInputError: ``t`` is not a real number, or so far before 0 that the exponential overflows.
        """
        try:
            e = math.exp(-t / self.tau)
        except (TypeError, OverflowError) as err:
            raise InvalidInputError(
                f"reference time t must be a real number >= about 0, got {t!r}", name="t", value=t
            ) from err
        a = self.amplitude
        return a * (1.0 - e), a * e / self.tau, -a * e / self.tau**2


@dataclass(frozen=True)
class ImpedanceGains:
    """Target impedance ``m_des e'' + k_d e' + k_p e + f_c = 0`` (B.5).

    Attributes:
        m_des: Desired mass [kg] (> 0: the laws divide by it).
        kd: Desired damping [N s/m] (finite; any sign, so that unstable gains can be studied).
        kp: Desired stiffness [N/m] (finite; any sign).
    """

    m_des: float = 100.0
    kd: float = 700.0
    kp: float = 100.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "m_des", as_positive(self.m_des, "m_des"))
        for name in ("kd", "kp"):
            object.__setattr__(self, name, _finite_real(getattr(self, name), name))


class AffineGains(NamedTuple):
    """A law as the affine map ``F1 = gx . x + gr . (r, r', r'') + gc f_c + g0``.

    Attributes:
        gx: (6,) state gains [N/m, N s/m].
        gr: (3,) reference gains [N/m, N s/m, kg].
        gc: Contact-force gain [-].
        g0: Constant [N] (free lengths).
    """

    gx: np.ndarray
    gr: np.ndarray
    gc: float
    g0: float


class ChainLaw:
    """Base of the two laws: holds the controller's model, the gains and the reference.

    Args:
        model: The controller's model of the chain; its masses are the estimates m̂ [kg].
        gains: Target impedance.
        reference: Object reference ``t -> (x3des, x3des', x3des'')``.
    """

    name = "law"

    def __init__(
        self,
        model: ChainParams = PAPER_CHAIN,
        gains: ImpedanceGains | None = None,
        reference: ExpReference | None = None,
    ) -> None:
        if not isinstance(model, ChainParams):
            raise InvalidInputError(
                f"model must be a ChainParams, got {type(model).__name__}", name="model", value=model
            )
        if gains is not None and not isinstance(gains, ImpedanceGains):
            raise InvalidInputError(
                f"gains must be ImpedanceGains, got {type(gains).__name__}", name="gains", value=gains
            )
        if reference is not None and not callable(reference):
            raise InvalidInputError(
                f"reference must be callable t -> (x, x', x''), got {type(reference).__name__}",
                name="reference",
                value=reference,
            )
        self.model = model
        self.gains = gains if gains is not None else ImpedanceGains()
        self.reference = reference if reference is not None else ExpReference()

    def _internal(self, x: Sequence[float]) -> float:
        """The spring/damper compensation terms of (B.2)/(B.7), literally, one group per mass (sum is 0)."""
        m = self.model
        x1, x2, x3, v1, v2, v3 = x[0], x[1], x[2], x[3], x[4], x[5]
        on1 = m.b1 * (v1 - v2) + m.k1 * (x1 - x2 + m.l1)
        on2 = m.b1 * (v2 - v1) + m.b2 * (v2 - v3) + m.k1 * (x2 - x1 - m.l1) + m.k2 * (x2 - x3 + m.l2)
        on3 = m.b2 * (v3 - v2) + m.k2 * (x3 - x2 - m.l2)
        return on1 + on2 + on3

    def force_from(self, x: Sequence[float], r: float, rd: float, rdd: float, f_c: float, f_o: float = 0.0) -> float:
        """Commanded force F1 [N] from the state, the object reference (r, r', r'') and the contact force f_c [N]."""
        raise NotImplementedError

    def force(self, t: float, x: Sequence[float], f_c: float, f_o: float = 0.0) -> float:
        """Commanded force F1 [N] at time ``t`` [s], state ``x`` (28), measured contact force ``f_c`` [N].

        Raises:
            InvalidInputError: ``t``, ``x`` (6 reals), ``f_c`` or ``f_o`` of the wrong type or size.
        """
        r, rd, rdd = self.reference(t)
        try:
            return self.force_from(x, r, rd, rdd, f_c, f_o)
        except (TypeError, IndexError) as e:  # free unless raised
            raise InvalidInputError(
                f"{self.name}: the state x must be 6 real numbers and f_c, f_o real, got x={x!r}, f_c={f_c!r}, "
                f"f_o={f_o!r}",
                name="x",
                value=x,
            ) from e

    def affine_gains(self) -> AffineGains:
        """The law as an affine map ``F1 = g_x . x + g_r . (r, r', r'') + g_c f_c + g_0``.

        Obtained by probing :meth:`force_from` with unit vectors (exact for an affine law), so that the linear
        analysis uses the very code the simulation runs.

        """
        zero = [0.0] * 6
        g0 = self.force_from(zero, 0.0, 0.0, 0.0, 0.0)
        gx = np.empty(6)
        for i in range(6):
            e = [0.0] * 6
            e[i] = 1.0
            gx[i] = self.force_from(e, 0.0, 0.0, 0.0, 0.0) - g0
        gr = np.array(
            [
                self.force_from(zero, 1.0, 0.0, 0.0, 0.0) - g0,
                self.force_from(zero, 0.0, 1.0, 0.0, 0.0) - g0,
                self.force_from(zero, 0.0, 0.0, 1.0, 0.0) - g0,
            ]
        )
        gc = self.force_from(zero, 0.0, 0.0, 0.0, 1.0) - g0
        return AffineGains(gx=gx, gr=gr, gc=float(gc), g0=float(g0))


class MICLaw(ChainLaw):
    """Multiple Impedance Control of the chain (B.1-B.3): every mass gets the target impedance command."""

    name = "mic"

    def force_from(self, x: Sequence[float], r: float, rd: float, rdd: float, f_c: float, f_o: float = 0.0) -> float:
        """Commanded force F1 [N]: the sum over the masses of m̂_i times each mass's impedance command (B.1)-(B.3)."""
        m, g = self.model, self.gains
        des = (r - m.l1 - m.l2, r - m.l2, r)  # (B.3); velocities and accelerations equal r', r''
        mhat = (m.m1, m.m2, m.m3)
        f = 0.0
        for i in range(3):
            e = des[i] - x[i]
            ed = rd - x[i + 3]
            a = rdd + (g.kd * ed + g.kp * e + f_c) / g.m_des
            f += mhat[i] * a
        return f + self._internal(x) - (f_o + f_c)


class OICLaw(ChainLaw):
    """Object Impedance Control of the chain (B.6-B.7): the whole chain is driven by the object's command."""

    name = "oic"

    def force_from(self, x: Sequence[float], r: float, rd: float, rdd: float, f_c: float, f_o: float = 0.0) -> float:
        """Commanded force F1 [N]: the chain's total mass times the object's impedance command (B.6)-(B.7)."""
        m, g = self.model, self.gains
        e3 = r - x[2]
        e3d = rd - x[5]
        xcmd = rdd + (g.kd * e3d + g.kp * e3 + f_c) / g.m_des  # (B.7c)
        return (m.m1 + m.m2 + m.m3) * xcmd + self._internal(x) - (f_o + f_c)


def _finite_real(value: object, name: str) -> float:
    """``value`` as a finite float, else a typed error (None and complex numbers are not real)."""
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as e:
        raise InvalidInputError(f"{name} must be a real number, got {value!r}", name=name, value=value) from e
    if not math.isfinite(x):
        raise NonFiniteError(name, value)
    return x


def make_law(
    name: str,
    model: ChainParams = PAPER_CHAIN,
    gains: ImpedanceGains | None = None,
    reference: ExpReference | None = None,
) -> ChainLaw:
    """A law by name: ``"mic"`` or ``"oic"``."""
    laws: dict[str, type[ChainLaw]] = {"mic": MICLaw, "oic": OICLaw}
    if not isinstance(name, str) or name not in laws:
        raise UnknownNameError("law", name, laws)
    return laws[name](model, gains, reference)
