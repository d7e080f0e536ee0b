r"""Joint limits, damping and friction of the plant's arms, as the URDF gives them.

:class:`JointLaw` (the settings, one per :class:`~mic_pin.sim.Simulator`) switches two torque terms that act on
every arm joint with one degree of freedom (revolute, prismatic) at every dynamics evaluation:

**Position limits** (``limits=True``, default): a stiff one-sided spring-damper beyond each finite URDF limit
[q_lo, q_up], unilateral like the wall penalty (it pushes the joint back, never pulls it in):

.. math::
    \tau_{lim} = -\max\bigl(0,\ k_j (q - q_{up}) + b_j \dot q\bigr) \quad (q > q_{up}), \qquad
    \tau_{lim} = \max\bigl(0,\ k_j (q_{lo} - q) - b_j \dot q\bigr) \quad (q < q_{lo}),

with k_j = M_jj ω_l², b_j = 2 ζ_l M_jj ω_l: a limit of natural frequency ω_l (``frequency``, default 200 rad/s)
and damping ratio ζ_l (``damping_ratio``, default 1) on the joint's own inertia M_jj (the diagonal of the arm's
joint-space mass matrix at Pinocchio's neutral configuration; a closed chain only adds inertia, which lowers the
frequency). A constant torque τ pushing a joint into its limit holds it at q_up + τ / k_j.

**Damping and friction** (``friction=True``, default): the URDF's ``<dynamics damping friction>`` (Pinocchio's
``model.damping`` d_j and ``model.friction`` f_j), viscous plus a smoothed Coulomb term,

.. math:: \tau_{fr} = -d_j \dot q - f_j \frac{\dot q}{\sqrt{\dot q^2 + \varepsilon_j^2}},

with ε_j = max(``friction_velocity``, 2 f_j dt / M_jj) (the smoothing is widened where the Coulomb slope f_j / ε_j
would make an explicit step unstable).

Velocity and torque limits are not forces: the plant clips torques in its actuators and reports both as events
(:mod:`mic_pin.sim.plant_events`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from mic_pin.exceptions import InvalidInputError
from mic_pin.sim.kernels import JOINT_COULOMB, JOINT_DAMPING, JOINT_LIMITS
from mic_pin.sim.model import PlantModel
from mic_pin.validation import as_positive

__all__ = ["JointLaw", "JointTable", "JointTorques", "joint_table"]

#: URDF limits at or beyond this magnitude count as none (Pinocchio fills missing limits with the largest float).
_NO_LIMIT = 1e10


@dataclass(frozen=True)
class JointLaw:
    """How the plant treats the arms' joint limits, damping and friction (see the module docstring).

    Attributes:
        limits: Apply the URDF's position limits (stiff spring-damper beyond them).
        friction: Apply the URDF's joint damping and (smoothed) Coulomb friction.
        frequency: ω_l, natural frequency of a joint in its limit [rad/s] (> 0).
        damping_ratio: ζ_l of the limit (> 0).
        friction_velocity: ε, the Coulomb term's smoothing velocity [rad/s or m/s] (> 0).

    Raises:
        NotPositiveError: a non-positive ``frequency``, ``damping_ratio`` or ``friction_velocity``.
    """

    limits: bool = True
    friction: bool = True
    frequency: float = 200.0
    damping_ratio: float = 1.0
    friction_velocity: float = 1e-2

    def __post_init__(self) -> None:
        object.__setattr__(self, "frequency", as_positive(self.frequency, "JointLaw.frequency"))
        object.__setattr__(self, "damping_ratio", as_positive(self.damping_ratio, "JointLaw.damping_ratio"))
        object.__setattr__(self, "friction_velocity", as_positive(self.friction_velocity, "JointLaw.friction_velocity"))

    def as_dict(self) -> dict[str, float | bool]:
        """The settings (stored in the result metadata)."""
        return {
            "limits": self.limits,
            "friction": self.friction,
            "frequency": self.frequency,
            "damping_ratio": self.damping_ratio,
            "friction_velocity": self.friction_velocity,
        }


@dataclass(frozen=True)
class JointTable:
    """The arms' one-DOF joints of a combined model and their URDF data (arrays over those joints).

    Attributes:
        arm: The arm of each joint.
        name: Its name in the combined model.
        iq: Its configuration index.
        iv: Its velocity index.
        lower: Lower position limit [rad or m] (-inf: none).
        upper: Upper position limit (inf: none).
        velocity: Velocity limit [rad/s or m/s] (inf: none).
        damping: URDF viscous damping d_j [N m s/rad].
        friction: URDF Coulomb friction f_j [N m].
        inertia: M_jj at the arm's neutral configuration [kg m^2 or kg].
    """

    arm: np.ndarray
    name: tuple[str, ...]
    iq: np.ndarray
    iv: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    damping: np.ndarray
    friction: np.ndarray
    inertia: np.ndarray


def _finite_or(x: float, default: float) -> float:
    return float(x) if abs(x) < _NO_LIMIT else default


def joint_table(plant: PlantModel) -> JointTable:
    """The one-DOF arm joints of ``plant`` with their limits, damping, friction and neutral inertia."""
    model = plant.model
    M = pin.crba(model, model.createData(), pin.neutral(model))
    rows: list[tuple[int, str, int, int, float, float, float, float, float, float]] = []
    for a, sl in enumerate(plant.arms):
        for j in range(1, model.njoints):
            iq, iv = int(model.idx_qs[j]), int(model.idx_vs[j])
            if not (sl.iv <= iv < sl.iv + sl.nv) or model.nqs[j] != 1 or model.nvs[j] != 1:
                continue
            rows.append(
                (
                    a,
                    str(model.names[j]),
                    iq,
                    iv,
                    _finite_or(float(model.lowerPositionLimit[iq]), -np.inf),
                    _finite_or(float(model.upperPositionLimit[iq]), np.inf),
                    _finite_or(float(model.velocityLimit[iv]), np.inf),
                    float(model.damping[iv]),
                    float(model.friction[iv]),
                    float(M[iv, iv]),
                )
            )
    cols = list(zip(*rows)) if rows else [()] * 10
    return JointTable(
        arm=np.array(cols[0], dtype=int),
        name=tuple(str(n) for n in cols[1]),
        iq=np.array(cols[2], dtype=int),
        iv=np.array(cols[3], dtype=int),
        lower=np.array(cols[4], dtype=float),
        upper=np.array(cols[5], dtype=float),
        velocity=np.array(cols[6], dtype=float),
        damping=np.array(cols[7], dtype=float),
        friction=np.array(cols[8], dtype=float),
        inertia=np.array(cols[9], dtype=float),
    )


class JointTorques:
    """The limit and friction torques of :class:`JointLaw` on a combined model, added at every dynamics evaluation.

    Args:
        plant: The combined model.
        law: The settings.
        dt: The physics step [s] (for the friction smoothing's stability bound).

    Attributes:
        table: The arms' one-DOF joints.
        active: Whether any term acts at all (else :meth:`add` returns its input).
        kernel_limits: (L, 6) per limited joint (iq, iv, lower, upper, k_j, b_j): the compiled force kernel's copy.
        kernel_damping: (nv,) d_j over the whole velocity vector (the kernel's).
        kernel_coulomb: (F, 3) per joint with damping or friction (iv, f_j, ε_j²) (the kernel's).
        kernel_flags: The kernel's ``joint_flags`` (:data:`mic_pin.sim.kernels.JOINT_LIMITS` ...; 0: none acts).
    """

    def __init__(self, plant: PlantModel, law: JointLaw, dt: float) -> None:
        if not isinstance(law, JointLaw):
            raise InvalidInputError("joint_law must be a mic_pin.sim.JointLaw", name="joint_law", value=law)
        self.law = law
        self.table = t = joint_table(plant)
        m = np.maximum(t.inertia, 1e-12)
        lim = (np.isfinite(t.lower) | np.isfinite(t.upper)) if law.limits else np.zeros(t.iq.size, dtype=bool)
        self._lq, self._lv = t.iq[lim], t.iv[lim]
        self._lo, self._up = t.lower[lim], t.upper[lim]
        w = law.frequency
        self._k = m[lim] * w * w
        self._b = 2.0 * law.damping_ratio * w * m[lim]
        fr = (t.damping > 0) | (t.friction > 0) if law.friction else np.zeros(t.iq.size, dtype=bool)
        self._fv = t.iv[fr]
        self._d = t.damping[fr]
        self._f = t.friction[fr]
        self._coulomb = bool(np.any(self._f > 0))
        self._eps2 = np.maximum(law.friction_velocity, 2.0 * self._f * float(dt) / m[fr]) ** 2
        self._has_limits = self._lq.size > 0
        self._has_friction = self._fv.size > 0
        self.active = self._has_limits or self._has_friction
        self._lqs, self._lvs, self._fvs = _as_slice(self._lq), _as_slice(self._lv), _as_slice(self._fv)
        self._bounds = list(zip(self._lo.tolist(), self._up.tolist()))
        self._kl, self._bl, self._lvl = self._k.tolist(), self._b.tolist(), self._lv.tolist()
        self._d_full = np.zeros(plant.model.nv)  # viscous damping over the whole velocity vector: one product
        self._d_full[self._fv] = self._d
        # the same terms as the compiled force kernel's inputs (mic_pin.sim.kernels.object_forces)
        self.kernel_limits = np.column_stack(
            [self._lq.astype(float), self._lv.astype(float), self._lo, self._up, self._k, self._b]
        ).reshape(-1, 6)
        self.kernel_damping = self._d_full
        self.kernel_coulomb = np.column_stack([self._fv.astype(float), self._f, self._eps2]).reshape(-1, 3)
        self.kernel_flags = (
            (JOINT_LIMITS if self._has_limits else 0)
            | (JOINT_DAMPING if self._has_friction else 0)
            | (JOINT_COULOMB if self._has_friction and self._coulomb else 0)
        )

    def stiffness(self) -> np.ndarray:
        """k_j of the limited joints [N m/rad] (in the order of the table's joints with a finite limit)."""
        return self._k.copy()

    def add(self, q: np.ndarray, v: np.ndarray, base: np.ndarray) -> np.ndarray:
        """``base`` + the limit and friction torques at (q, v) (``base`` itself, unmodified, when none acts)."""
        out = base
        if self._has_limits:
            x = q[self._lqs].tolist()
            if _beyond(x, self._bounds):  # the law on the few joints beyond a limit, in Python floats
                out = out.copy()
                for xj, (lo, up), k, b, iv in zip(x, self._bounds, self._kl, self._bl, self._lvl):
                    if xj > up:
                        out[iv] -= max(0.0, k * (xj - up) + b * float(v[iv]))
                    elif xj < lo:
                        out[iv] += max(0.0, k * (lo - xj) - b * float(v[iv]))
        if self._has_friction:
            out = out - self._d_full * v  # a new array: ``base`` is not modified
            if self._coulomb:
                xd = v[self._fvs]
                out[self._fvs] -= self._f * xd / np.sqrt(xd * xd + self._eps2)
        return out


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    """``idx`` as a slice when it is a contiguous ascending range (cheaper to index with), else itself."""
    if idx.size and bool(np.all(np.diff(idx) == 1)):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


def _beyond(x: list[float], bounds: list[tuple[float, float]]) -> bool:
    """Whether any x_j lies outside its (lower, upper) (a Python loop: cheaper than numpy on a few joints)."""
    for xj, (lo, up) in zip(x, bounds):
        if xj > up or xj < lo:
            return True
    return False
