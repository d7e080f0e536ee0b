r"""Frame-consistency check of a plant's measurements: do the twists match the poses, the wrenches the motion?

Run it on a recorded sequence of :class:`~mic_pin.core.control.Measurement` from your own simulator or robot
(at the control rate) before trusting a controller on it. Frame mistakes (an angular velocity in body axes, moments
left in the sensor's axes, a rotation-first layout) do not make a controller fail: they bias it quietly. Two
families of residuals are computed by central differences at every interior sample k (:math:`\Delta = t_{k+1} -
t_{k-1}`):

**Kinematics** (the twist against the pose):

.. math::
    r_v = \frac{p_{k+1} - p_{k-1}}{\Delta} - v_k, \qquad
    r_\omega = \frac{\log_3(R_{k+1} R_{k-1}^T)}{\Delta} - \omega_k

**Newton-Euler of the object** (mass m, inertia :math:`I_w = R I_G R^T` about the CoM, gravity g, wrist wrenches
:math:`(f_i, n_i)` on the object at the EE origins :math:`p_i`, an optional known contact wrench :math:`(f_c,
n_c)` at the CoM):

.. math::
    r_f = m a - m g - \sum_i f_i - f_c, \qquad
    r_n = I_w \alpha + \omega \times I_w \omega - \sum_i (n_i + (p_i - p_G) \times f_i) - n_c

with a, α the central differences of the measured v, ω. Each residual's 90th-percentile norm (:data:`PERCENTILE`)
is compared with ``atol + rtol * scale`` (the same percentile of the signal it checks). When a check fails, the
usual mistakes are tried as hypotheses (the angular or linear velocity in body axes, the twist rotation first, the
moments in the object's or the EE's axes, the whole wrenches in the EE's axes, wrenches rotation first, the wrench
on the EE instead of on the object); a hypothesis that passes is named in :attr:`FrameConsistencyReport.findings`.

The wrist-wrench timing matters: mic-pin's plant reads the wrenches under the torque applied *before* the tick;
a central difference straddles a command change, so a few samples around an impact or a step in the command
disagree (the percentile ignores them).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from mic_pin.core.control import Measurement
from mic_pin.core.ft_sensor import STANDARD_GRAVITY
from mic_pin.core.grasp import Grasp
from mic_pin.core.payload import Payload
from mic_pin.exceptions import InvalidInputError, ShapeError
from mic_pin.validation import as_real, as_vector

__all__ = ["FrameConsistencyReport", "check_frame_consistency"]


@dataclass(frozen=True)
class FrameConsistencyReport:
    """What :func:`check_frame_consistency` found (:data:`PERCENTILE` norms over the interior samples).

    Attributes:
        ok: Every residual within its tolerance.
        n_samples: Samples used (interior ones).
        linear_velocity: ||r_v|| [m/s] and its tolerance.
        angular_velocity: ||r_ω|| [rad/s] and its tolerance.
        force: ||r_f|| [N] and its tolerance.
        moment: ||r_n|| [N m] and its tolerance.
        findings: Human-readable causes: a failed check and, when one fits, the frame mistake that explains it.
        hypotheses: Per hypothesis tried, its residuals (same keys as above).
    """

    ok: bool
    n_samples: int
    linear_velocity: tuple[float, float]
    angular_velocity: tuple[float, float]
    force: tuple[float, float]
    moment: tuple[float, float]
    findings: tuple[str, ...]
    hypotheses: dict[str, dict[str, float]]


@dataclass
class _Series:
    t: np.ndarray  # (T,)
    p: np.ndarray  # (T, 3)
    R: np.ndarray  # (T, 3, 3)
    tw: np.ndarray  # (T, 6)
    W: np.ndarray  # (T, n, 6) wrist wrenches
    P: np.ndarray  # (T, n, 3) application points
    Re: np.ndarray  # (T, n, 3, 3) EE (grasp-frame) rotations


_CHECKS = ("linear_velocity", "angular_velocity", "force", "moment")
#: The percentile of the residual norms compared with the tolerances (robust to a few impact samples, sensitive to
#: a mistake that acts over a tenth of the run or more).
PERCENTILE = 90.0


def _series(measurements: Sequence[Measurement], grasps: Sequence[Grasp], ee_positions: Any | None) -> _Series:
    T = len(measurements)
    if T < 3:
        raise InvalidInputError(f"check_frame_consistency needs >= 3 measurements, got {T}", name="measurements")
    n = len(grasps)
    t = np.array([float(m.t) for m in measurements])
    if not np.all(np.diff(t) > 0):
        raise InvalidInputError("measurement times must be strictly increasing", name="t", value=t)
    p = np.array([np.asarray(m.object_pose.translation, dtype=float) for m in measurements])
    R = np.array([np.asarray(m.object_pose.rotation, dtype=float) for m in measurements])
    tw = np.array([as_vector(m.object_twist, 6, "object_twist") for m in measurements])
    for k, m in enumerate(measurements):
        if len(m.wrist_wrenches) != n:
            raise ShapeError(f"measurements[{k}].wrist_wrenches", (n,), (len(m.wrist_wrenches),))
    W = np.array([[as_vector(w, 6, "wrist_wrenches") for w in m.wrist_wrenches] for m in measurements])
    Rg = np.array([np.asarray(g.placement.rotation) for g in grasps])
    Re = np.einsum("tab,nbc->tnac", R, Rg)
    if ee_positions is None:
        c = np.array([np.asarray(g.placement.translation) for g in grasps])
        P = p[:, None, :] + np.einsum("tab,nb->tna", R, c)
    else:
        P = np.array(as_real(ee_positions, "ee_positions"), dtype=float)
        if P.shape != (T, n, 3):
            raise ShapeError("ee_positions", (T, n, 3), tuple(P.shape))
    return _Series(t, p, R, tw, W, P, Re)


def _residuals(
    s: _Series, mass: float, inertia: np.ndarray, gravity: np.ndarray, contact: np.ndarray
) -> dict[str, tuple[float, float]]:
    """Per check, (residual norm, signal norm) at :data:`PERCENTILE` over the interior samples."""
    dt = (s.t[2:] - s.t[:-2])[:, None]
    v_fd = (s.p[2:] - s.p[:-2]) / dt
    rel = np.einsum("tab,tcb->tac", s.R[2:], s.R[:-2])
    w_fd = np.array([pin.log3(x) for x in rel]) / dt
    v, w = s.tw[1:-1, :3], s.tw[1:-1, 3:]
    a = (s.tw[2:, :3] - s.tw[:-2, :3]) / dt
    alpha = (s.tw[2:, 3:] - s.tw[:-2, 3:]) / dt
    Rk = s.R[1:-1]
    Iw = np.einsum("tab,bc,tdc->tad", Rk, inertia, Rk)
    Iww = np.einsum("tab,tb->ta", Iw, w)
    W, P, pG = s.W[1:-1], s.P[1:-1], s.p[1:-1]
    f_sum = W[:, :, :3].sum(axis=1) + contact[1:-1, :3]
    n_sum = (W[:, :, 3:] + np.cross(P - pG[:, None, :], W[:, :, :3])).sum(axis=1) + contact[1:-1, 3:]
    inertial_f = mass * (a - gravity)
    inertial_n = np.einsum("tab,tb->ta", Iw, alpha) + np.cross(w, Iww)

    def med(x: np.ndarray) -> float:
        return float(np.percentile(np.linalg.norm(x, axis=1), PERCENTILE))

    return {
        "linear_velocity": (med(v_fd - v), med(v)),
        "angular_velocity": (med(w_fd - w), med(w)),
        "force": (med(inertial_f - f_sum), max(med(inertial_f), med(f_sum))),
        "moment": (med(inertial_n - n_sum), max(med(inertial_n), med(n_sum))),
    }


def _rot(R: np.ndarray, x: np.ndarray) -> np.ndarray:
    return np.einsum("...ab,...b->...a", R, x)


def _hypotheses() -> dict[str, Callable[[_Series], _Series]]:
    """The usual frame mistakes, each as the correction that would undo it."""

    def twist(f: Callable[[_Series], np.ndarray]) -> Callable[[_Series], _Series]:
        return lambda s: _Series(s.t, s.p, s.R, f(s), s.W, s.P, s.Re)

    def wrench(f: Callable[[_Series], np.ndarray]) -> Callable[[_Series], _Series]:
        return lambda s: _Series(s.t, s.p, s.R, s.tw, f(s), s.P, s.Re)

    return {
        "angular velocity given in the object's body axes (LOCAL): rotate it by the object rotation": twist(
            lambda s: np.concatenate([s.tw[:, :3], _rot(s.R, s.tw[:, 3:])], axis=1)
        ),
        "linear velocity given in the object's body axes: rotate it by the object rotation": twist(
            lambda s: np.concatenate([_rot(s.R, s.tw[:, :3]), s.tw[:, 3:]], axis=1)
        ),
        "twist given in body axes (LOCAL): convert it with mic_pin.core.frames.convert_twist": twist(
            lambda s: np.concatenate([_rot(s.R, s.tw[:, :3]), _rot(s.R, s.tw[:, 3:])], axis=1)
        ),
        "twist given rotation first (omega, v), as mj_objectVelocity: swap the halves": twist(
            lambda s: np.concatenate([s.tw[:, 3:], s.tw[:, :3]], axis=1)
        ),
        "wrist moments left in the object's body axes: rotate them by the object rotation": wrench(
            lambda s: np.concatenate([s.W[..., :3], np.einsum("tab,tnb->tna", s.R, s.W[..., 3:])], axis=-1)
        ),
        "wrist moments left in the EE's axes: rotate them to world axes": wrench(
            lambda s: np.concatenate([s.W[..., :3], _rot(s.Re, s.W[..., 3:])], axis=-1)
        ),
        "wrist wrenches left in the EE's axes (LOCAL): rotate them (mic_pin.core.frames.convert_wrench)": wrench(
            lambda s: np.concatenate([_rot(s.Re, s.W[..., :3]), _rot(s.Re, s.W[..., 3:])], axis=-1)
        ),
        "wrist wrenches given rotation first (n, f), as MuJoCo's cfrc: swap the halves": wrench(
            lambda s: np.concatenate([s.W[..., 3:], s.W[..., :3]], axis=-1)
        ),
        "wrist wrenches are those on the EE, not on the object: flip their sign": wrench(lambda s: -s.W),
    }


def check_frame_consistency(
    measurements: Sequence[Measurement],
    payload: Payload,
    grasps: Sequence[Grasp],
    *,
    contact_wrenches: Any | None = None,
    ee_positions: Any | None = None,
    gravity: Any = STANDARD_GRAVITY,
    rtol: float = 0.05,
    atol: tuple[float, float, float, float] = (1e-3, 1e-3, 0.1, 0.01),
) -> FrameConsistencyReport:
    """Check a recorded measurement sequence for frame consistency (see the module docstring).

    Args:
        measurements: At least three consecutive measurements, times strictly increasing (the control rate; the
            differences are central, so keep the period small against the motion).
        payload: The object's mass and inertia (about the CoM, body axes).
        grasps: The grasps (their origins are the wrenches' application points unless ``ee_positions``).
        contact_wrenches: (T, 6) known environment wrench on the object at the CoM, world-aligned (e.g. a wall's,
            from your simulator); default zero (a free-motion recording).
        ee_positions: (T, n, 3) the EE origins [m] when they differ from the grasp origins (compliant grasps).
        gravity: Gravity in the world [m/s²].
        rtol: Relative tolerance against each signal's norm (at the same percentile).
        atol: Absolute tolerances (linear velocity [m/s], angular velocity [rad/s], force [N], moment [N m]).

    Returns:
        A :class:`FrameConsistencyReport`.

    Raises:
        InvalidInputError: fewer than three measurements or times not increasing.
        ShapeError: a measurement with another number of wrist wrenches than grasps, or bad array shapes.
    """
    s = _series(measurements, grasps, ee_positions)
    T = s.t.shape[0]
    if contact_wrenches is None:
        contact = np.zeros((T, 6))
    else:
        contact = np.array(as_real(contact_wrenches, "contact_wrenches"), dtype=float)
        if contact.shape != (T, 6):
            raise ShapeError("contact_wrenches", (T, 6), tuple(contact.shape))
    g = as_vector(gravity, 3, "gravity")
    tol4 = as_vector(atol, 4, "atol")
    inertia = np.asarray(payload.inertia, dtype=float)

    def verdict(res: dict[str, tuple[float, float]]) -> dict[str, tuple[float, float, bool]]:
        out = {}
        for k, a in zip(_CHECKS, tol4):
            r, scale = res[k]
            tol = float(a + rtol * scale)
            out[k] = (r, tol, r <= tol)
        return out

    base = verdict(_residuals(s, payload.mass, inertia, g, contact))
    findings: list[str] = [
        f"{k}: residual {r:.3g} above tolerance {tol:.3g}" for k, (r, tol, ok) in base.items() if not ok
    ]
    hyps: dict[str, dict[str, float]] = {}
    if findings:
        for name, fix in _hypotheses().items():
            v = verdict(_residuals(fix(s), payload.mass, inertia, g, contact))
            hyps[name] = {k: r for k, (r, _, _) in v.items()}
            if all(ok for _, _, ok in v.values()):
                findings.append(f"likely cause: {name}")
    return FrameConsistencyReport(
        ok=not findings,
        n_samples=T - 2,
        linear_velocity=base["linear_velocity"][:2],
        angular_velocity=base["angular_velocity"][:2],
        force=base["force"][:2],
        moment=base["moment"][:2],
        findings=tuple(findings),
        hypotheses=hyps,
    )
