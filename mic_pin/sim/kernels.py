r"""Compiled (numba) kernels of the plant's hot path: the object-side force model and the integrators' arithmetic.

Each kernel repeats, operation for operation, the Python arithmetic it replaces (the reference implementations
:meth:`mic_pin.sim.forces.InteractionModel.reference_force` and the docstrings of
:mod:`mic_pin.sim.integrators`): numba compiles without ``fastmath``, so LLVM neither reassociates nor contracts
the floating-point operations, and the results are the same doubles (tests/test_sim_kernels.py checks them bit for
bit). Products with Pinocchio's Jacobians stay in numpy (their BLAS summation order is not a loop's).

Layout of the force kernel's output buffer ``out`` (see :func:`object_forces`):

====================  ==========================================================================================
``out[0:6]``          the object joint's generalised force (free-flyer: 6 entries; planar: 3)
``out[6:15]``         the object rotation R, row-major
``out[15:18]``        the CoM position p [m]
``out[18:24]``        the object twist (v_G, ω), world-aligned at the CoM [m/s, rad/s]
``out[24:30]``        the total contact wrench at the CoM, world-aligned [N, N m]
``out[30:30+6 S]``    per isotropic spring s, its wrench (f, 0) on the object at the EE origin [N]
then ``3 K`` entries  per contact point its force [N]
====================  ==========================================================================================

Importing this module imports numba; the kernels compile on first call and are cached on disk next to this file.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any

import numba
import numpy as np

__all__ = [
    "JOINT_COULOMB",
    "JOINT_DAMPING",
    "JOINT_LIMITS",
    "OUT_CONTACT",
    "OUT_POSE",
    "OUT_SPRINGS",
    "OUT_TWIST",
    "checked_call",
    "constraint_wrenches",
    "dexp_inv_kernel",
    "entry_point",
    "euler_kernel",
    "object_forces",
    "object_forces_one",
    "object_forces_packed",
    "pack_force_settings",
    "rk4_final",
    "rk_first",
    "rk_next",
    "watch_flags",
]

_jit = numba.njit(cache=True, error_model="numpy")


def entry_point(kernel: Callable[..., Any], *example: object) -> Callable[..., Any]:
    """``kernel``'s compiled specialisation for the types of ``example``, to be called without numba's dispatch.

    The dispatcher matches the types of every argument at every call: most of a small kernel's call cost. For the
    plant's own arrays only: every later call must pass arguments of exactly those types (arrays of the same dtype,
    dimension and layout; C-contiguous float64 vectors in the plant), which the entry point does not check (it
    reads the memory as declared). When :mod:`mic_pin.sim.aot_build` exports ``kernel`` for these types and its
    module matches the sources, that module's function (compiled at install: the first call compiles nothing).
    With ``MIC_PIN_AOT=strict`` (the test suite's mode, as for the controllers' ahead-of-time ticks) either is
    wrapped in a check of every argument's type, ``TypeError`` naming the argument otherwise. With numba's JIT
    disabled (``NUMBA_DISABLE_JIT=1``), ``kernel`` itself.
    """
    compile_ = getattr(kernel, "compile", None)
    if compile_ is None:  # pragma: no cover - NUMBA_DISABLE_JIT: the Python function
        return kernel
    ahead = _ahead_of_time(kernel, example)
    if ahead is not None:
        return ahead
    sig = tuple(numba.typeof(a) for a in example)
    fast: Callable[..., Any] = compile_(sig)
    if os.environ.get("MIC_PIN_AOT", "").strip().lower() != "strict":
        return fast
    name = getattr(kernel, "__name__", "kernel")

    def checked(*args: Any) -> Any:
        if len(args) != len(sig):
            raise TypeError(f"{name}: {len(args)} arguments, declared {len(sig)}")
        for k, (a, declared) in enumerate(zip(args, sig)):
            got = numba.typeof(a)
            if got != declared:
                raise TypeError(f"{name}: argument {k} is {got}, the entry point's type is {declared}")
        return fast(*args)

    return checked


def checked_call(kernel: Callable[..., Any]) -> Callable[..., Any]:
    """``kernel`` for callers that hand it arguments the plant does not own: each call checks its types.

    A call whose argument types are those :mod:`mic_pin.sim.aot_build` exports ``kernel`` for goes to the
    ahead-of-time module's function (when it matches the sources; behind :func:`mic_pin.aot.strict` with
    ``MIC_PIN_AOT=strict``), any other to numba's dispatcher (which compiles it on first use). Which module (if any)
    is decided at the first call, from the environment then.
    """
    from mic_pin import aot

    name = getattr(kernel, "__name__", "")
    code = aot.arg_code
    chosen: list[tuple[Callable[..., Any] | None, tuple[str, ...]]] = []

    def call(*args: Any) -> Any:
        if not chosen:
            from mic_pin.sim.aot_build import KERNELS

            try:
                codes = KERNELS.export(name).args
            except KeyError:
                codes = ()
            fns, _ = KERNELS.functions([name]) if codes else (None, None)
            chosen.append((None if fns is None else fns[0], codes))
        ahead, codes = chosen[0]
        if ahead is not None and len(args) == len(codes) and all(code(a) == c for a, c in zip(args, codes)):
            return ahead(*args)
        return kernel(*args)

    return call


def _ahead_of_time(kernel: Any, example: tuple[object, ...]) -> Callable[..., Any] | None:
    """The ahead-of-time module's ``kernel`` (:mod:`mic_pin.sim.aot_build`), or None.

    None unless it is exported for the types of ``example`` and the module matches the sources (behind
    :func:`mic_pin.aot.strict` with ``MIC_PIN_AOT=strict``).
    """
    from mic_pin import aot
    from mic_pin.sim.aot_build import KERNELS

    name = getattr(kernel, "__name__", "")
    try:
        export = KERNELS.export(name)
    except KeyError:
        return None
    if export.args != tuple(aot.arg_code(a) for a in example):
        return None
    fns, _ = KERNELS.functions([name])
    return None if fns is None else fns[0]


#: Offsets into the force kernel's output buffer.
OUT_POSE = 6
OUT_P = 15
OUT_TWIST = 18
OUT_CONTACT = 24
OUT_SPRINGS = 30
#: Flags returned by :func:`object_forces`.
ACTS = 1  # some wrench is not exactly zero (the generalised force differs from its base)
CONTACT = 2  # a wall could act (the point forces were computed, possibly all zero)
#: Joint terms of :func:`object_forces` (``joint_flags``).
JOINT_LIMITS = 1
JOINT_DAMPING = 2  # the viscous term, and with JOINT_COULOMB the Coulomb term
JOINT_COULOMB = 4


@_jit
def object_forces(  # noqa: C901 - one kernel: the force loop of every dynamics evaluation
    q: np.ndarray,
    v: np.ndarray,
    iq: int,
    iv: int,
    planar: bool,
    h: float,
    springs: np.ndarray,
    ee: np.ndarray,
    jacs: np.ndarray,
    walls: np.ndarray,
    points: np.ndarray,
    out: np.ndarray,
    base: np.ndarray,
    tau: np.ndarray,
    joint_limits: np.ndarray,
    joint_damping: np.ndarray,
    joint_coulomb: np.ndarray,
    joint_flags: int,
) -> int:
    """The object's pose, twist, isotropic springs and wall contacts at (q, v), into ``out`` (module docstring).

    Args:
        q: Combined configuration.
        v: Combined velocity.
        iq: First configuration index of the object joint.
        iv: First velocity index of the object joint.
        planar: Planar object joint (q = (x, y, cos θ, sin θ), v = (v_x, v_y, ω_z) body frame) or free-flyer.
        h: Plane height [m] (planar).
        springs: (S, 5) per isotropic spring (k [N/m], d [N s/m], t) with t the grasp origin in the object frame [m].
        ee: (S, 3) per spring the EE origin [m].
        jacs: (S, 6, nv) per spring the EE frame's Jacobian, world-aligned (Pinocchio's LOCAL_WORLD_ALIGNED).
        walls: (W, 11) per wall: point (3), normal (3), reach [m], k_w, b_w, μ, ε².
        points: (K, 3) object-frame contact points [m].
        out: The output buffer.
        base: The generalised force the interaction adds to.
        tau: Written with ``base`` + Σ Jᵀ W when the flags have ``ACTS`` (else untouched: the sum is ``base``); with
            ``joint_flags`` (non-zero), always written: ``base`` + the joints' torques (+ Σ Jᵀ W with ``ACTS``).
        joint_limits: (L, 6) per limited joint (iq, iv, lower, upper, k_j, b_j)
            (:meth:`mic_pin.sim.limits.JointTorques.add`, whose arithmetic this repeats).
        joint_damping: (nv,) the viscous damping d_j over the whole velocity vector.
        joint_coulomb: (F, 3) per joint with friction (iv, f_j, ε_j²).
        joint_flags: ``JOINT_LIMITS | JOINT_DAMPING | JOINT_COULOMB``: which joint terms act (0: none, ``tau``
            is as without joints).

    Returns:
        ``ACTS | CONTACT`` flags.

    The products with the Jacobians are ``np.dot``, which numba hands to BLAS as numpy does (the same kernels:
    the same doubles as numpy's products, checked by the tests).
    """
    if joint_flags:  # base + the joints' limit and friction torques, in JointTorques.add's order of operations
        for j in range(tau.shape[0]):
            tau[j] = base[j]
        if joint_flags & JOINT_LIMITS:
            for r in range(joint_limits.shape[0]):
                xj, lo, up = q[int(joint_limits[r, 0])], joint_limits[r, 2], joint_limits[r, 3]
                jv = int(joint_limits[r, 1])
                if xj > up:
                    e = joint_limits[r, 4] * (xj - up) + joint_limits[r, 5] * v[jv]
                    tau[jv] -= e if e > 0.0 else 0.0  # Python's max(0.0, e)
                elif xj < lo:
                    e = joint_limits[r, 4] * (lo - xj) - joint_limits[r, 5] * v[jv]
                    tau[jv] += e if e > 0.0 else 0.0
        if joint_flags & JOINT_DAMPING:
            for j in range(tau.shape[0]):
                tau[j] = tau[j] - joint_damping[j] * v[j]
            if joint_flags & JOINT_COULOMB:
                for r in range(joint_coulomb.shape[0]):
                    jv = int(joint_coulomb[r, 0])
                    xd = v[jv]
                    tau[jv] -= joint_coulomb[r, 1] * xd / np.sqrt(xd * xd + joint_coulomb[r, 2])
        base = tau.copy()
    if planar:
        x, y, cth, sth = q[iq], q[iq + 1], q[iq + 2], q[iq + 3]
        R00, R01, R02, R10, R11, R12, R20, R21, R22 = cth, -sth, 0.0, sth, cth, 0.0, 0.0, 0.0, 1.0
        ox, oy, oz = x, y, h
        ux, uy, w = v[iv], v[iv + 1], v[iv + 2]
        vx, vy, vz, wx, wy, wz = cth * ux + -sth * uy, sth * ux + cth * uy, 0.0, 0.0, 0.0, w
    else:
        ox, oy, oz = q[iq], q[iq + 1], q[iq + 2]
        qx, qy, qz, qw = q[iq + 3], q[iq + 4], q[iq + 5], q[iq + 6]
        tx, ty, tz = 2.0 * qx, 2.0 * qy, 2.0 * qz
        twx, twy, twz = tx * qw, ty * qw, tz * qw
        txx, txy, txz = tx * qx, ty * qx, tz * qx
        tyy, tyz, tzz = ty * qy, tz * qy, tz * qz
        R00, R01, R02 = 1.0 - (tyy + tzz), txy - twz, txz + twy
        R10, R11, R12 = txy + twz, 1.0 - (txx + tzz), tyz - twx
        R20, R21, R22 = txz - twy, tyz + twx, 1.0 - (txx + tyy)
        bx, by, bz, cx, cy, cz = v[iv], v[iv + 1], v[iv + 2], v[iv + 3], v[iv + 4], v[iv + 5]
        vx = R00 * bx + R01 * by + R02 * bz
        vy = R10 * bx + R11 * by + R12 * bz
        vz = R20 * bx + R21 * by + R22 * bz
        wx = R00 * cx + R01 * cy + R02 * cz
        wy = R10 * cx + R11 * cy + R12 * cz
        wz = R20 * cx + R21 * cy + R22 * cz
    out[6], out[7], out[8], out[9], out[10] = R00, R01, R02, R10, R11
    out[11], out[12], out[13], out[14] = R12, R20, R21, R22
    out[15], out[16], out[17] = ox, oy, oz
    out[18], out[19], out[20], out[21], out[22], out[23] = vx, vy, vz, wx, wy, wz
    fx = fy = fz = nx = ny = nz = 0.0
    n_springs = springs.shape[0]
    for s in range(n_springs):
        k, b, t0, t1, t2 = springs[s, 0], springs[s, 1], springs[s, 2], springs[s, 3], springs[s, 4]
        ve = np.dot(jacs[s], v)
        rx, ry, rz = ee[s, 0] - ox, ee[s, 1] - oy, ee[s, 2] - oz
        ux = ve[0] - vx - (wy * rz - wz * ry)
        uy = ve[1] - vy - (wz * rx - wx * rz)
        uz = ve[2] - vz - (wx * ry - wy * rx)
        dx = rx - (R00 * t0 + R01 * t1 + R02 * t2)
        dy = ry - (R10 * t0 + R11 * t1 + R12 * t2)
        dz = rz - (R20 * t0 + R21 * t1 + R22 * t2)
        f0, f1, f2 = k * dx + b * ux, k * dy + b * uy, k * dz + b * uz
        o = OUT_SPRINGS + 6 * s
        out[o], out[o + 1], out[o + 2], out[o + 3], out[o + 4], out[o + 5] = f0, f1, f2, 0.0, 0.0, 0.0
        fx += f0
        fy += f1
        fz += f2
        nx += 0.0 + ry * f2 - rz * f1
        ny += 0.0 + rz * f0 - rx * f2
        nz += 0.0 + rx * f1 - ry * f0
    flags = 0
    n_points = points.shape[0]
    po = OUT_SPRINGS + 6 * n_springs
    s0 = s1 = s2 = c0 = c1 = c2 = 0.0
    have_r = False
    for j in range(walls.shape[0]):
        wpx, wpy, wpz, wnx, wny, wnz = walls[j, 0], walls[j, 1], walls[j, 2], walls[j, 3], walls[j, 4], walls[j, 5]
        reach, kw, bw, mu, eps2 = walls[j, 6], walls[j, 7], walls[j, 8], walls[j, 9], walls[j, 10]
        if (wpx - ox) * wnx + (wpy - oy) * wny + (wpz - oz) * wnz + reach <= 0.0:
            continue  # no contact point can be behind the wall
        deepest = -math.inf
        for i in range(n_points):
            a, bb, c = points[i, 0], points[i, 1], points[i, 2]
            r0 = R00 * a + R01 * bb + R02 * c
            r1 = R10 * a + R11 * bb + R12 * c
            r2 = R20 * a + R21 * bb + R22 * c
            d = (wpx - (r0 + ox)) * wnx + (wpy - (r1 + oy)) * wny + (wpz - (r2 + oz)) * wnz
            deepest = max(deepest, d)
        if not deepest > 0.0:
            continue
        if not flags & CONTACT:
            flags |= CONTACT
            for i in range(3 * n_points):
                out[po + i] = 0.0
        for i in range(n_points):
            a, bb, c = points[i, 0], points[i, 1], points[i, 2]
            r0 = R00 * a + R01 * bb + R02 * c
            r1 = R10 * a + R11 * bb + R12 * c
            r2 = R20 * a + R21 * bb + R22 * c
            d = (wpx - (r0 + ox)) * wnx + (wpy - (r1 + oy)) * wny + (wpz - (r2 + oz)) * wnz
            if d <= 0.0:
                continue
            p0 = vx + (r1 * -wz + r2 * wy)
            p1 = vy + (r0 * wz + r2 * -wx)
            p2 = vz + (r0 * -wy + r1 * wx)
            vn = p0 * wnx + p1 * wny + p2 * wnz
            fn = kw * d - bw * vn
            if fn <= 0.0:
                continue  # unilateral: the penalty does not pull
            a0, a1, a2 = fn * wnx, fn * wny, fn * wnz
            if mu > 0.0:  # regularised Coulomb friction against the tangential velocity
                e0, e1, e2 = p0 - vn * wnx, p1 - vn * wny, p2 - vn * wnz
                g = mu * fn / math.sqrt(e0 * e0 + e1 * e1 + e2 * e2 + eps2)
                a0, a1, a2 = a0 - g * e0, a1 - g * e1, a2 - g * e2
            o = po + 3 * i
            out[o] += a0
            out[o + 1] += a1
            out[o + 2] += a2
        have_r = True
    if have_r:
        m01 = m02 = m10 = m12 = m20 = m21 = 0.0
        for i in range(n_points):
            a, bb, c = points[i, 0], points[i, 1], points[i, 2]
            r0 = R00 * a + R01 * bb + R02 * c
            r1 = R10 * a + R11 * bb + R12 * c
            r2 = R20 * a + R21 * bb + R22 * c
            o = po + 3 * i
            F0, F1, F2 = out[o], out[o + 1], out[o + 2]
            s0 += F0
            s1 += F1
            s2 += F2
            m01 += r0 * F1
            m02 += r0 * F2
            m10 += r1 * F0
            m12 += r1 * F2
            m20 += r2 * F0
            m21 += r2 * F1
        c0, c1, c2 = m12 - m21, m20 - m02, m01 - m10
        out[24], out[25], out[26], out[27], out[28], out[29] = s0, s1, s2, c0, c1, c2
        fx, fy, fz, nx, ny, nz = fx + s0, fy + s1, fz + s2, nx + c0, ny + c1, nz + c2
    if n_springs > 0 or not (fx == 0.0 and fy == 0.0 and fz == 0.0 and nx == 0.0 and ny == 0.0 and nz == 0.0):
        flags |= ACTS
    n_obj = 3 if planar else 6
    if planar:
        out[0] = R00 * fx + R10 * fy
        out[1] = R01 * fx + R11 * fy
        out[2] = nz
    else:
        out[0] = R00 * fx + R10 * fy + R20 * fz
        out[1] = R01 * fx + R11 * fy + R21 * fz
        out[2] = R02 * fx + R12 * fy + R22 * fz
        out[3] = R00 * nx + R10 * ny + R20 * nz
        out[4] = R01 * nx + R11 * ny + R21 * nz
        out[5] = R02 * nx + R12 * ny + R22 * nz
    if flags & ACTS:  # (base - J_0ᵀ W_0) - J_1ᵀ W_1 ..., then the object joint's share
        for j in range(tau.shape[0]):
            tau[j] = base[j]
        for s in range(n_springs):
            o = OUT_SPRINGS + 6 * s
            jtw = np.dot(jacs[s].T, out[o : o + 6].copy())
            for j in range(tau.shape[0]):
                tau[j] = tau[j] - jtw[j]
        for k in range(n_obj):
            tau[iv + k] += out[k]
    return flags


#: Header length of :func:`pack_force_settings`'s array.
_PACK_HEAD = 10


def pack_force_settings(
    iq: int,
    iv: int,
    planar: bool,
    h: float,
    springs: np.ndarray,
    walls: np.ndarray,
    points: np.ndarray,
    joint_limits: np.ndarray,
    joint_damping: np.ndarray,
    joint_coulomb: np.ndarray,
    joint_flags: int,
) -> np.ndarray:
    """:func:`object_forces`'s constant inputs as one float array, for :func:`object_forces_packed`.

    Header (iq, iv, planar, h, joint_flags, S, W, K, L, nv) then springs (S, 5), walls (W, 11), points (K, 3),
    joint_limits (L, 6), joint_damping (nv,) and joint_coulomb (F, 3), each flattened row-major (F from the length).
    Indices and counts are small integers: exact as doubles.
    """
    sp, wa, pt = (np.ascontiguousarray(x, dtype=float) for x in (springs, walls, points))
    jl, jd, jc = (np.ascontiguousarray(x, dtype=float) for x in (joint_limits, joint_damping, joint_coulomb))
    head = [iq, iv, 1.0 if planar else 0.0, h, joint_flags, sp.shape[0], wa.shape[0], pt.shape[0], jl.shape[0]]
    head.append(jd.shape[0])
    return np.concatenate([np.array(head, dtype=float), *(x.reshape(-1) for x in (sp, wa, pt, jl, jd, jc))])


@_jit
def object_forces_packed(
    q: np.ndarray,
    v: np.ndarray,
    cfg: np.ndarray,
    ee: np.ndarray,
    jacs: np.ndarray,
    out: np.ndarray,
    base: np.ndarray,
    tau: np.ndarray,
) -> int:
    """:func:`object_forces` with its constant inputs packed in ``cfg`` (:func:`pack_force_settings`).

    Eight arguments instead of eighteen: the call's unboxing is most of its cost on the plant's hot path.
    """
    iq, iv, planar, h, flags = int(cfg[0]), int(cfg[1]), cfg[2] != 0.0, cfg[3], int(cfg[4])
    n_s, n_w, n_p, n_l, nv = int(cfg[5]), int(cfg[6]), int(cfg[7]), int(cfg[8]), int(cfg[9])
    o = _PACK_HEAD
    springs = cfg[o : o + 5 * n_s].reshape((n_s, 5))
    o += 5 * n_s
    walls = cfg[o : o + 11 * n_w].reshape((n_w, 11))
    o += 11 * n_w
    points = cfg[o : o + 3 * n_p].reshape((n_p, 3))
    o += 3 * n_p
    limits = cfg[o : o + 6 * n_l].reshape((n_l, 6))
    o += 6 * n_l
    damping = cfg[o : o + nv]
    o += nv
    coulomb = cfg[o:].reshape(((cfg.shape[0] - o) // 3, 3))
    return object_forces(
        q, v, iq, iv, planar, h, springs, ee, jacs, walls, points, out, base, tau, limits, damping, coulomb, flags
    )


@_jit
def object_forces_one(
    q: np.ndarray,
    v: np.ndarray,
    cfg: np.ndarray,
    ee: np.ndarray,
    jac: np.ndarray,
    out: np.ndarray,
    base: np.ndarray,
    tau: np.ndarray,
) -> int:
    """:func:`object_forces_packed` for one spring whose EE Jacobian is ``jac`` (6, nv), C-contiguous.

    Pinocchio's ``getFrameJacobian`` result is passed as it is (a (1, 6, nv) view of it, the same memory layout as
    a row of the (S, 6, nv) buffer it would be copied into: the same products).
    """
    return object_forces_packed(q, v, cfg, ee, jac.reshape((1, jac.shape[0], jac.shape[1])), out, base, tau)


@_jit
def dexp_inv_kernel(theta: np.ndarray, v: np.ndarray, iv: int, planar: bool, out: np.ndarray) -> None:
    """``out`` = Θ' = J(Θ)⁻¹ v (:func:`mic_pin.sim.integrators.dexp_inv`, the object joint's entries from ``iv``)."""
    for j in range(v.shape[0]):
        out[j] = v[j]
    if planar:
        tx, ty, tw = theta[iv], theta[iv + 1], theta[iv + 2]
        ux, uy, uw = v[iv], v[iv + 1], v[iv + 2]
        a0, a1 = -tw * uy + ty * uw, tw * ux - tx * uw
        b0, b1 = -tw * a1, tw * a0
        out[iv] = ux + 0.5 * a0 + b0 / 12.0
        out[iv + 1] = uy + 0.5 * a1 + b1 / 12.0
        out[iv + 2] = uw
        return
    r0, r1, r2, p0, p1, p2 = theta[iv], theta[iv + 1], theta[iv + 2], theta[iv + 3], theta[iv + 4], theta[iv + 5]
    v0, v1, v2, w0, w1, w2 = v[iv], v[iv + 1], v[iv + 2], v[iv + 3], v[iv + 4], v[iv + 5]
    c0 = p1 * v2 - p2 * v1 + r1 * w2 - r2 * w1
    c1 = p2 * v0 - p0 * v2 + r2 * w0 - r0 * w2
    c2 = p0 * v1 - p1 * v0 + r0 * w1 - r1 * w0
    c3, c4, c5 = p1 * w2 - p2 * w1, p2 * w0 - p0 * w2, p0 * w1 - p1 * w0
    e0 = p1 * c2 - p2 * c1 + r1 * c5 - r2 * c4
    e1 = p2 * c0 - p0 * c2 + r2 * c3 - r0 * c5
    e2 = p0 * c1 - p1 * c0 + r0 * c4 - r1 * c3
    e3, e4, e5 = p1 * c5 - p2 * c4, p2 * c3 - p0 * c5, p0 * c4 - p1 * c3
    out[iv] = v0 + 0.5 * c0 + e0 / 12.0
    out[iv + 1] = v1 + 0.5 * c1 + e1 / 12.0
    out[iv + 2] = v2 + 0.5 * c2 + e2 / 12.0
    out[iv + 3] = w0 + 0.5 * c3 + e3 / 12.0
    out[iv + 4] = w1 + 0.5 * c4 + e4 / 12.0
    out[iv + 5] = w2 + 0.5 * c5 + e5 / 12.0


@_jit
def euler_kernel(v: np.ndarray, a: np.ndarray, dt: float, v_out: np.ndarray, dq: np.ndarray) -> None:
    """Semi-implicit Euler's vectors: ``v_out`` = v + dt a and the configuration increment ``dq`` = dt v_out."""
    for j in range(v.shape[0]):
        x = v[j] + dt * a[j]
        v_out[j] = x
        dq[j] = dt * x


@_jit
def rk_first(v: np.ndarray, a: np.ndarray, h: float, theta: np.ndarray, vs: np.ndarray) -> None:
    """The second stage's ``theta`` = h v and velocity ``vs`` = v + h a."""
    for j in range(v.shape[0]):
        theta[j] = h * v[j]
        vs[j] = v[j] + h * a[j]


@_jit
def rk_next(
    theta: np.ndarray,
    vs: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    hs: float,
    iv: int,
    planar: bool,
    d: np.ndarray,
    theta_next: np.ndarray,
    v_next: np.ndarray,
) -> None:
    """From a stage (Θ, v_s) with dv/dt = a: ``d`` = dexp⁻¹_Θ v_s, the next stage's Θ = hs d and velocity v + hs a."""
    dexp_inv_kernel(theta, vs, iv, planar, d)
    for j in range(v.shape[0]):
        theta_next[j] = hs * d[j]
        v_next[j] = v[j] + hs * a[j]


@_jit
def rk4_final(
    theta4: np.ndarray,
    v4: np.ndarray,
    v: np.ndarray,
    d2: np.ndarray,
    d3: np.ndarray,
    a0: np.ndarray,
    a2: np.ndarray,
    a3: np.ndarray,
    a4: np.ndarray,
    c: float,
    iv: int,
    planar: bool,
    d4: np.ndarray,
    dq: np.ndarray,
    v_out: np.ndarray,
) -> None:
    """RK4's increment ``dq`` = c (((2 d2 + v) + 2 d3) + d4) and velocity ``v_out`` = v + c (((2 a2 + a0) + 2 a3) + a4).

    ``d4`` receives dexp⁻¹_Θ4 v4.
    """
    dexp_inv_kernel(theta4, v4, iv, planar, d4)
    for i in range(v.shape[0]):
        x = d2[i] * 2.0
        x = x + v[i]
        x = x + d3[i] * 2.0
        x = x + d4[i]
        dq[i] = x * c
        y = a2[i] * 2.0
        y = y + a0[i]
        y = y + a3[i] * 2.0
        y = y + a4[i]
        v_out[i] = v[i] + y * c


@_jit
def constraint_wrenches(
    lam: np.ndarray,
    R_o: tuple[float, ...],
    grasp_rot: np.ndarray,
    rotated: np.ndarray,
    six_d: np.ndarray,
    rows: np.ndarray,
    err: np.ndarray,
    out: np.ndarray,
) -> tuple[float, float]:
    """The constraints' wrenches on the object, world-aligned at the EE origin, and the largest grasp residual.

    :meth:`mic_pin.sim.measurement.MeasurementModel.constraint_wrenches` (its reference, ``compiled=False``).

    Args:
        lam: Pinocchio's ``data.lambda_c``.
        R_o: The object rotation, row-major.
        grasp_rot: (C, 9) per constraint its grasp rotation in the object frame, row-major.
        rotated: (C,) whether that rotation is not the identity (else R_o is the grasp frame's rotation).
        six_d: (C,) 6-D (rigid) constraint, else 3-D (pivot).
        rows: (C,) its first row in ``lam``.
        err: (C, 6) per constraint Pinocchio's ``contact_placement_error``.
        out: (C, 6) the wrenches (f, n) [N, N m] (written).

    Returns:
        The largest position [m] and rotation [rad] residual.
    """
    pos = rot = 0.0
    for c in range(rows.shape[0]):
        a00, a01, a02, a10, a11, a12, a20, a21, a22 = R_o
        if rotated[c]:  # R_o G (mic_pin.sim.rotations.compose)
            b00, b01, b02 = grasp_rot[c, 0], grasp_rot[c, 1], grasp_rot[c, 2]
            b10, b11, b12 = grasp_rot[c, 3], grasp_rot[c, 4], grasp_rot[c, 5]
            b20, b21, b22 = grasp_rot[c, 6], grasp_rot[c, 7], grasp_rot[c, 8]
            R00 = a00 * b00 + a01 * b10 + a02 * b20
            R01 = a00 * b01 + a01 * b11 + a02 * b21
            R02 = a00 * b02 + a01 * b12 + a02 * b22
            R10 = a10 * b00 + a11 * b10 + a12 * b20
            R11 = a10 * b01 + a11 * b11 + a12 * b21
            R12 = a10 * b02 + a11 * b12 + a12 * b22
            R20 = a20 * b00 + a21 * b10 + a22 * b20
            R21 = a20 * b01 + a21 * b11 + a22 * b21
            R22 = a20 * b02 + a21 * b12 + a22 * b22
        else:
            R00, R01, R02, R10, R11, R12, R20, R21, R22 = a00, a01, a02, a10, a11, a12, a20, a21, a22
        row = rows[c]
        l0, l1, l2 = lam[row], lam[row + 1], lam[row + 2]
        f0 = R00 * l0 + R01 * l1 + R02 * l2
        f1 = R10 * l0 + R11 * l1 + R12 * l2
        f2 = R20 * l0 + R21 * l1 + R22 * l2
        e0, e1, e2, e3, e4, e5 = err[c, 0], err[c, 1], err[c, 2], err[c, 3], err[c, 4], err[c, 5]
        dx = R00 * e0 + R01 * e1 + R02 * e2
        dy = R10 * e0 + R11 * e1 + R12 * e2
        dz = R20 * e0 + R21 * e1 + R22 * e2
        x = math.sqrt(dx * dx + dy * dy + dz * dz)
        if x > pos:  # Python's max(pos, x)
            pos = x
        n0, n1, n2 = dy * f2 - dz * f1, dz * f0 - dx * f2, dx * f1 - dy * f0
        if six_d[c]:
            l3, l4, l5 = lam[row + 3], lam[row + 4], lam[row + 5]
            n0 += R00 * l3 + R01 * l4 + R02 * l5
            n1 += R10 * l3 + R11 * l4 + R12 * l5
            n2 += R20 * l3 + R21 * l4 + R22 * l5
            y = math.sqrt(e3 * e3 + e4 * e4 + e5 * e5)
            if y > rot:
                rot = y
        out[c, 0], out[c, 1], out[c, 2], out[c, 3], out[c, 4], out[c, 5] = f0, f1, f2, n0, n1, n2
    return pos, rot


@_jit
def watch_flags(
    cmd: np.ndarray,
    torque_limit: np.ndarray,
    q: np.ndarray,
    q_index: np.ndarray,
    bounds: np.ndarray,
    v: np.ndarray,
    v_index: np.ndarray,
    speed_limit: np.ndarray,
) -> int:
    """Which of the plant's watched conditions hold somewhere (:class:`mic_pin.sim.plant_events.PlantWatch`).

    Bit 1: some |cmd_j| > torque_limit_j (``torque_limit`` empty: none looked at); bit 2: some q[q_index_k] at or
    outside (bounds[k, 0], bounds[k, 1]); bit 4: some |v[v_index_k]| > speed_limit_k. A NaN compares false.
    """
    flags = 0
    for j in range(torque_limit.shape[0]):  # empty when no joint has a finite limit
        x, lim = cmd[j], torque_limit[j]
        if x > lim or -x > lim:
            flags |= 1
            break
    for k in range(q_index.shape[0]):
        x = q[q_index[k]]
        if x >= bounds[k, 1] or x <= bounds[k, 0]:
            flags |= 2
            break
    for k in range(v_index.shape[0]):
        x, lim = v[v_index[k]], speed_limit[k]
        if x > lim or -x > lim:
            flags |= 4
            break
    return flags
