"""Fixed-step integrators of the constrained dynamics on the combined model's configuration manifold.

``"euler"`` (semi-implicit Euler, one dynamics call per step, order 1), ``"rk2"`` (explicit midpoint, 2 calls,
order 2) and ``"rk4"`` (classic Runge–Kutta, 4 calls, order 4). The Runge–Kutta schemes are in Munthe-Kaas form
(q = q0 ⊕ Θ, Θ' = dexp⁻¹_Θ v, integrated in a vector space) so that the object's Lie-group joint keeps their
order; :func:`dexp_inv` is the only place the object joint differs from a vector space.

The accuracy of each scheme and step on Example 2 driven into the wall (impact included), against rk4 at a tenth
of the step, is printed by ``python benchmarks/bench_plant.py --convergence``.

Euler (the default) at 1 ms is good for plots and closed-loop behaviour; use ``integrator="rk4"`` where numbers
are compared against closed forms or conservation laws.

The steps' vector arithmetic runs in the compiled kernels of :mod:`mic_pin.sim.kernels` (one call per stage); the
``*_reference`` functions are the same steps in numpy, operation for operation (the tests check that both give
the same doubles).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import numpy as np
import pinocchio as pin

from mic_pin.exceptions import InvalidInputError
from mic_pin.sim.kernels import entry_point, euler_kernel, rk4_final, rk_first, rk_next
from mic_pin.sim.model import PlantModel

__all__ = [
    "INTEGRATORS",
    "Integrator",
    "dexp_inv",
    "euler_step",
    "euler_step_reference",
    "plant_dynamics",
    "rk2_step",
    "rk2_step_reference",
    "rk4_step",
    "rk4_step_reference",
    "stepper",
    "workspace",
]

Integrator = Literal["euler", "rk2", "rk4"]
#: The valid integrator names.
INTEGRATORS: tuple[str, ...] = ("euler", "rk2", "rk4")

#: (q, v, τ) -> dv/dt: the (constrained) dynamics under the generalised force τ (the ``*_reference`` steps);
#: for the compiled steps (q, v, τ_held) -> dv/dt under τ_held and the state's own forces (:func:`plant_dynamics`).
Dynamics = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
#: (q, v, τ_held) -> τ_held + the state-dependent generalised forces (springs, contacts) at (q, v).
Forces = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
#: (q, v, a0, τ_held) -> (q, v) one step later (:func:`stepper`).
Step = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
_integrate = pin.integrate


def euler_step_reference(
    model: pin.Model, q: np.ndarray, v: np.ndarray, a0: np.ndarray, dt: float
) -> tuple[np.ndarray, ...]:
    """:func:`euler_step` in numpy."""
    v = v + dt * a0
    return _integrate(model, q, dt * v), v


def rk2_step_reference(
    model: pin.Model,
    q: np.ndarray,
    v: np.ndarray,
    a0: np.ndarray,
    dt: float,
    accel: Dynamics,
    forces: Forces,
    tau_held: np.ndarray,
    object_v: slice,
    planar: bool,
) -> tuple[np.ndarray, ...]:
    """:func:`rk2_step` in numpy."""
    h = 0.5 * dt
    th2 = h * v
    v2 = v + h * a0
    q2 = _integrate(model, q, th2)
    a2 = accel(q2, v2, forces(q2, v2, tau_held))
    return _integrate(model, q, dt * dexp_inv(th2, v2, object_v, planar)), v + dt * a2


def rk4_step_reference(
    model: pin.Model,
    q: np.ndarray,
    v: np.ndarray,
    a0: np.ndarray,
    dt: float,
    accel: Dynamics,
    forces: Forces,
    tau_held: np.ndarray,
    object_v: slice,
    planar: bool,
) -> tuple[np.ndarray, ...]:
    """:func:`rk4_step` in numpy."""
    h = 0.5 * dt
    th2 = h * v
    v2 = v + h * a0
    q2 = _integrate(model, q, th2)
    a2 = accel(q2, v2, forces(q2, v2, tau_held))
    d2 = dexp_inv(th2, v2, object_v, planar)
    th3 = h * d2
    v3 = v + h * a2
    q3 = _integrate(model, q, th3)
    a3 = accel(q3, v3, forces(q3, v3, tau_held))
    d3 = dexp_inv(th3, v3, object_v, planar)
    th4 = dt * d3
    v4 = v + dt * a3
    q4 = _integrate(model, q, th4)
    a4 = accel(q4, v4, forces(q4, v4, tau_held))
    d4 = dexp_inv(th4, v4, object_v, planar)
    c = dt / 6.0
    # dt/6 (((v + 2 d2) + 2 d3) + d4) and dt/6 (((a0 + 2 a2) + 2 a3) + a4) in place, in this order
    # (the two-Panda run amplifies a reordered sum's round-off to ~1e-6 in a second)
    d2 *= 2.0
    d2 += v
    d3 *= 2.0
    d2 += d3
    d2 += d4
    d2 *= c
    q = _integrate(model, q, d2)
    a2 *= 2.0
    a2 += a0
    a3 *= 2.0
    a2 += a3
    a2 += a4
    a2 *= c
    return q, v + a2


def plant_dynamics(plant: PlantModel, forces: Forces, prox: pin.ProximalSettings) -> Dynamics:
    """(q, v, τ_held) -> dv/dt of ``plant`` under τ_held + ``forces(q, v, τ_held)``: one call per stage.

    Pinocchio's ``constraintDynamics`` (the rigid / pivot grasps, proximal settings ``prox``), or ``aba`` when
    the plant has no constraints.
    """
    model, data = plant.model, plant.data
    if not len(plant.constraint_models):
        aba = pin.aba

        def free(q: np.ndarray, v: np.ndarray, held: np.ndarray) -> np.ndarray:
            return aba(model, data, q, v, forces(q, v, held))

        return free
    cm, cd, cdyn = plant.constraint_models, plant.constraint_datas, pin.constraintDynamics

    def constrained(q: np.ndarray, v: np.ndarray, held: np.ndarray) -> np.ndarray:
        return cdyn(model, data, q, v, forces(q, v, held), cm, cd, prox)

    return constrained


def workspace(nv: int) -> tuple[np.ndarray, ...]:
    """Buffers for the compiled steps' stage vectors (nv entries each; reused from step to step)."""
    return tuple(np.zeros(nv) for _ in range(10))


def euler_step(
    model: pin.Model,
    q: np.ndarray,
    v: np.ndarray,
    a0: np.ndarray,
    dt: float,
    work: tuple[np.ndarray, ...] | None = None,
) -> tuple[np.ndarray, ...]:
    """Semi-implicit Euler: v += dt a0, then q = q ⊕ dt v.

    Args:
        model: The combined model.
        q: Configuration.
        v: Velocity.
        a0: dv/dt at (q, v).
        dt: Step [s].
        work: Stage buffers (:func:`workspace`; allocated when None).

    Returns:
        (q, v) after the step (new arrays).
    """
    dq = (work or workspace(v.shape[0]))[0]
    vn = np.empty(v.shape[0])
    euler_kernel(v, a0, dt, vn, dq)
    return _integrate(model, q, dq), vn


def rk2_step(
    model: pin.Model,
    q: np.ndarray,
    v: np.ndarray,
    a0: np.ndarray,
    dt: float,
    dynamics: Dynamics,
    tau_held: np.ndarray,
    object_v: slice,
    planar: bool,
    work: tuple[np.ndarray, ...] | None = None,
) -> tuple[np.ndarray, ...]:
    """Explicit midpoint (Runge–Kutta–Munthe-Kaas, order 2); arguments as :func:`rk4_step`."""
    th2, v2, d2, dq = (work or workspace(v.shape[0]))[:4]
    iv, vn = int(object_v.start), np.empty(v.shape[0])
    rk_first(v, a0, 0.5 * dt, th2, v2)
    a2 = dynamics(_integrate(model, q, th2), v2, tau_held)
    rk_next(th2, v2, v, a2, dt, iv, planar, d2, dq, vn)
    return _integrate(model, q, dq), vn


def rk4_step(
    model: pin.Model,
    q: np.ndarray,
    v: np.ndarray,
    a0: np.ndarray,
    dt: float,
    dynamics: Dynamics,
    tau_held: np.ndarray,
    object_v: slice,
    planar: bool,
    work: tuple[np.ndarray, ...] | None = None,
) -> tuple[np.ndarray, ...]:
    """Classic Runge–Kutta in Munthe-Kaas form: integrate Θ with q(t) = q ⊕ Θ(t), Θ' = dexp⁻¹_Θ v.

    Args:
        model: The combined model.
        q: Configuration.
        v: Velocity.
        a0: dv/dt at (q, v) (the first stage).
        dt: Step [s].
        dynamics: dv/dt at a stage's (q, v) under ``tau_held`` and the state's own generalised forces.
        tau_held: The held applied torque as a generalised force (combined model's nv).
        object_v: The object joint's slice of v.
        planar: Whether the object joint is planar (SE(2)) rather than a free-flyer (SE(3)).
        work: Stage buffers (:func:`workspace`; allocated when None).

    Returns:
        (q, v) after the step (new arrays).
    """
    th2, v2, d2, th3, v3, d3, th4, v4, d4, dq = work or workspace(v.shape[0])
    iv, h, vn = int(object_v.start), 0.5 * dt, np.empty(v.shape[0])
    rk_first(v, a0, h, th2, v2)
    a2 = dynamics(_integrate(model, q, th2), v2, tau_held)
    rk_next(th2, v2, v, a2, h, iv, planar, d2, th3, v3)
    a3 = dynamics(_integrate(model, q, th3), v3, tau_held)
    rk_next(th3, v3, v, a3, dt, iv, planar, d3, th4, v4)
    a4 = dynamics(_integrate(model, q, th4), v4, tau_held)
    # dt/6 (((v + 2 d2) + 2 d3) + d4) and dt/6 (((a0 + 2 a2) + 2 a3) + a4), in this order
    # (the two-Panda run amplifies a reordered sum's round-off to ~1e-6 in a second)
    rk4_final(th4, v4, v, d2, d3, a0, a2, a3, a4, dt / 6.0, iv, planar, d4, dq, vn)
    return _integrate(model, q, dq), vn


def dexp_inv(theta: np.ndarray, v: np.ndarray, object_v: slice, planar: bool) -> np.ndarray:
    """Θ' = J(Θ)⁻¹ v with J = ∂(q ⊕ Θ)/∂Θ (Pinocchio's ``dIntegrate``, ARG1).

    Only the object joint (SE(3) or SE(2), entries ``object_v``) differs from the identity; there J⁻¹ v = v + ½
    [Θ, v] + 1/12 [Θ, [Θ, v]] + O(|Θ|⁴ |v|) (the dexp⁻¹ series, B₄ terms dropped; Θ = O(dt), so RK4 keeps order 4).
    """
    sl = object_v
    out = v.copy()
    if planar:
        tx, ty, tw = theta[sl].tolist()
        ux, uy, uw = v[sl].tolist()
        # [Θ, v] for planar motions (ρ=(tx,ty,0), φ=(0,0,tw)): linear φ×u + ρ×ω, angular 0
        a0, a1 = -tw * uy + ty * uw, tw * ux - tx * uw
        b0, b1 = -tw * a1, tw * a0  # [Θ, [Θ, v]]: the angular part of [Θ, v] is zero
        out[sl] = [ux + 0.5 * a0 + b0 / 12.0, uy + 0.5 * a1 + b1 / 12.0, uw]
        return out
    r0, r1, r2, p0, p1, p2 = theta[sl].tolist()
    v0, v1, v2, w0, w1, w2 = v[sl].tolist()
    # c = [Θ, v] and e = [Θ, c], the spatial motion cross product [t, u] = (φ×v + ρ×ω, φ×ω) for
    # t = (ρ, φ), u = (v, ω)
    c0, c1, c2 = (
        p1 * v2 - p2 * v1 + r1 * w2 - r2 * w1,
        p2 * v0 - p0 * v2 + r2 * w0 - r0 * w2,
        p0 * v1 - p1 * v0 + r0 * w1 - r1 * w0,
    )
    c3, c4, c5 = p1 * w2 - p2 * w1, p2 * w0 - p0 * w2, p0 * w1 - p1 * w0
    e0, e1, e2 = (
        p1 * c2 - p2 * c1 + r1 * c5 - r2 * c4,
        p2 * c0 - p0 * c2 + r2 * c3 - r0 * c5,
        p0 * c1 - p1 * c0 + r0 * c4 - r1 * c3,
    )
    e3, e4, e5 = p1 * c5 - p2 * c4, p2 * c3 - p0 * c5, p0 * c4 - p1 * c3
    out[sl] = (
        v0 + 0.5 * c0 + e0 / 12.0,
        v1 + 0.5 * c1 + e1 / 12.0,
        v2 + 0.5 * c2 + e2 / 12.0,
        w0 + 0.5 * c3 + e3 / 12.0,
        w1 + 0.5 * c4 + e4 / 12.0,
        w2 + 0.5 * c5 + e5 / 12.0,
    )
    return out


def stepper(
    model: pin.Model,
    integrator: Integrator,
    dt: float,
    dynamics: Dynamics,
    object_v: slice,
    planar: bool,
    work: tuple[np.ndarray, ...],
) -> Step:
    """(q, v, a0, τ_held) -> (q, v): :func:`euler_step`, :func:`rk2_step` or :func:`rk4_step`, kernels at entry points.

    ``dt``, ``dynamics`` and the rest are fixed; the kernels are called at their compiled entry points (no type
    dispatch per call, :func:`mic_pin.sim.kernels.entry_point`). The same calls in the same order as those
    functions (the same doubles). For the simulator's own vectors: q, v, a0 and τ_held must be C-contiguous
    float64 vectors of the model's sizes (its state, Pinocchio's outputs and its buffers are), which the step does
    not check; ``work`` is :func:`workspace`'s.

    Raises:
        InvalidInputError: an unknown integrator or a workspace of the wrong size.
    """
    nv = model.nv
    if integrator not in INTEGRATORS:
        raise InvalidInputError(f"unknown integrator {integrator!r}", name="integrator", value=integrator)
    if len(work) != 10 or any(w.shape != (nv,) or w.dtype != np.float64 or not w.flags.c_contiguous for w in work):
        raise InvalidInputError("stepper needs workspace(model.nv)'s buffers", name="work")
    z, dt, iv, planar, integrate, empty = (
        np.zeros(nv),
        float(dt),
        int(object_v.start),
        bool(planar),
        _integrate,
        np.empty,
    )
    th2, v2, d2, th3, v3, d3, th4, v4, d4, dq = work
    h, c = 0.5 * dt, dt / 6.0
    if integrator == "euler":
        euler = entry_point(euler_kernel, z, z, dt, z, z)

        def euler_(q: np.ndarray, v: np.ndarray, a0: np.ndarray, held: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            vn = empty(nv)
            euler(v, a0, dt, vn, dq)
            return integrate(model, q, dq), vn

        return euler_
    first = entry_point(rk_first, z, z, h, z, z)
    nxt = entry_point(rk_next, z, z, z, z, h, iv, planar, z, z, z)
    if integrator == "rk2":

        def rk2(q: np.ndarray, v: np.ndarray, a0: np.ndarray, held: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            vn = empty(nv)
            first(v, a0, h, th2, v2)
            a2 = dynamics(integrate(model, q, th2), v2, held)
            nxt(th2, v2, v, a2, dt, iv, planar, d2, dq, vn)
            return integrate(model, q, dq), vn

        return rk2
    final = entry_point(rk4_final, z, z, z, z, z, z, z, z, z, c, iv, planar, z, z, z)

    def rk4(q: np.ndarray, v: np.ndarray, a0: np.ndarray, held: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        vn = empty(nv)
        first(v, a0, h, th2, v2)
        a2 = dynamics(integrate(model, q, th2), v2, held)
        nxt(th2, v2, v, a2, h, iv, planar, d2, th3, v3)
        a3 = dynamics(integrate(model, q, th3), v3, held)
        nxt(th3, v3, v, a3, dt, iv, planar, d3, th4, v4)
        a4 = dynamics(integrate(model, q, th4), v4, held)
        final(th4, v4, v, d2, d3, a0, a2, a3, a4, c, iv, planar, d4, dq, vn)
        return integrate(model, q, dq), vn

    return rk4
