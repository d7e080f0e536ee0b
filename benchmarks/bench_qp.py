"""Benchmark of the internal-force QP: microseconds per solve in a control loop.

For 2, 3 and 4 arms holding a box (soft-finger palms, or hard-finger point contacts), a trajectory of control ticks
with a smoothly varying object wrench w (weight plus sinusoidal accelerations) and a slowly rotating object (so G and
the contact normals change every tick) is solved by:

- ``solve_qp osqp``: plain ``qpsolvers.solve_qp(P, q, G, h, A, b, solver="osqp")`` on the prebuilt CSC problem
  (OSQP set up from scratch at every call), once with the persistent path's settings (loose ADMM tolerance plus
  polishing: from a cold start this is NOT accurate, see the last column) and once with the plain path's tight
  settings (``DEFAULT_SETTINGS["osqp"]``, eps 1e-7, which is what a cold start needs for the same accuracy). The
  ``plain/this`` column is relative to the first (the conservative ratio);
- ``persistent``: :class:`mic_pin.internal_forces.InternalForceQP` (one OSQP workspace, ``update`` + warm start),
  timed for the WHOLE call: input checks, constraint assembly, solve, equality check, constraint check, margins;
- ``solve_qp <backend>``: the other installed backends on the same prebuilt problem (dense for daqp / quadprog /
  proxqp, CSC for clarabel);
- ``solve_internal_forces osqp``: the library's plain path (builds the problem, solves, checks), for reference.

Problem building is excluded from the ``solve_qp`` rows (it is done before the timer starts), so their ratios to the
persistent path are conservative. Also printed: the largest equality residual |G F_e - w| and the largest
difference to quadprog's solution over the trajectory.

Run: ``.venv/bin/python benchmarks/bench_qp.py [--ticks 1000]``.
"""

from __future__ import annotations

import argparse
import math
import time
import warnings
from collections.abc import Callable

import numpy as np
import qpsolvers
import scipy.sparse as sp

from mic_pin.internal_forces import (
    DEFAULT_SETTINGS,
    PERSISTENT_SETTINGS,
    InternalForceQP,
    PointContact,
    SoftFingerContact,
    build_internal_force_problem,
    solve_internal_forces,
)


def skew(r: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def grasp_matrix(points: list[np.ndarray], dims: list[int]) -> np.ndarray:
    """G_i = [[I, 0], [[r_i]x, I]] B_i, world-aligned, moments about the CoM."""
    blocks = []
    for r, d in zip(points, dims):
        T = np.eye(6)
        T[3:, :3] = skew(r)
        blocks.append(T if d == 6 else T[:, :3])
    return np.hstack(blocks)


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def scene(n_arms: int, kind: str) -> tuple[list, list[np.ndarray]]:
    """n contacts on the side faces of a 0.4 m box, evenly spread in azimuth, normals to its vertical axis."""
    contacts, points = [], []
    for k in range(n_arms):
        a = 2.0 * math.pi * k / n_arms + math.pi
        p = 0.2 * np.array([math.cos(a), math.sin(a), 0.0])
        n = -p / np.linalg.norm(p)
        if kind == "soft":
            contacts.append(SoftFingerContact(n, mu=0.6, gamma=0.03, f_min=2.0, f_max=400.0, facets=8))
        else:
            contacts.append(PointContact(n, mu=0.6, f_min=2.0, f_max=400.0, facets=8))
        points.append(p)
    return contacts, points


def trajectory(ticks: int, seed: int = 7) -> list[tuple[np.ndarray, np.ndarray]]:
    """(w, R) per tick at 1 kHz: weight of a 3 kg box plus smooth accelerations, slow yaw."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(ticks):
        t = 1e-3 * k
        w = np.array([3.0 * math.sin(2.0 * t), 2.0 * math.cos(1.5 * t), 3.0 * 9.81 + 4.0 * math.sin(3.0 * t),
                      0.2 * math.sin(2.5 * t), 0.3 * math.cos(2.0 * t), 0.2 * math.sin(1.0 * t)])
        w += 1e-3 * rng.standard_normal(6)  # sensor-like noise
        out.append((w, rot_z(0.3 * t)))
    return out


def median_us(fn: Callable[[int], object], ticks: int) -> float:
    times = np.empty(ticks)
    for k in range(ticks):
        t0 = time.perf_counter()
        fn(k)
        times[k] = time.perf_counter() - t0
    return float(np.median(times) * 1e6)


def run(n_arms: int, kind: str, ticks: int) -> list[tuple[str, float, float, float]]:
    contacts, points = scene(n_arms, kind)
    dims = [c.dim for c in contacts]
    traj = trajectory(ticks)
    Gs = [grasp_matrix([R @ p for p in points], dims) for _, R in traj]
    probs = [build_internal_force_problem(w, G, contacts, rotation=R) for (w, R), G in zip(traj, Gs)]
    dense = [p.unpack()[:6] for p in probs]
    csc = [(sp.csc_matrix(P), q, sp.csc_matrix(Gi), h, sp.csc_matrix(A), b) for P, q, Gi, h, A, b in dense]
    ref = [qpsolvers.solve_qp(*d, solver="quadprog") for d in dense]
    rows: list[tuple[str, float, float, float]] = []

    def record(name: str, fn: Callable[[int], object], xs: list[np.ndarray | None]) -> None:
        fn(0)  # warm-up (imports, first setup)
        us = median_us(fn, ticks)
        eq = max(float(np.max(np.abs(G @ x - w))) if x is not None else np.inf for (w, _), G, x in zip(traj, Gs, xs))
        diff = max(float(np.max(np.abs(x - r))) if x is not None and r is not None else np.inf for x, r in zip(xs, ref))
        rows.append((name, us, eq, diff))

    osqp_opts = {k: v for k, v in PERSISTENT_SETTINGS.items()}
    xs: list[np.ndarray | None] = [None] * ticks

    def plain_osqp(k: int) -> None:
        xs[k] = qpsolvers.solve_qp(*csc[k], solver="osqp", **osqp_opts)

    tight = {k: v for k, v in DEFAULT_SETTINGS["osqp"].items() if k != "raise_error"}
    xt: list[np.ndarray | None] = [None] * ticks

    def plain_osqp_tight(k: int) -> None:
        xt[k] = qpsolvers.solve_qp(*csc[k], solver="osqp", **tight)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        record("solve_qp osqp (same settings)", plain_osqp, xs)
        record("solve_qp osqp (eps 1e-7)", plain_osqp_tight, xt)

    qp = InternalForceQP(contacts)
    xp: list[np.ndarray | None] = [None] * ticks
    found = [0]
    osqp_time = np.zeros(ticks)

    def persistent(k: int) -> None:
        res = qp.solve(traj[k][0], Gs[k], rotation=traj[k][1])
        xp[k] = res.F_e
        found[0] += res.found
        osqp_time[k] = qp.last_osqp_time

    qp.solve(traj[0][0], Gs[0], rotation=traj[0][1])
    record("persistent (InternalForceQP)", persistent, xp)
    rows.append(("  of which OSQP update + solve", float(np.median(osqp_time) * 1e6), rows[-1][2], rows[-1][3]))
    if found[0] < ticks + 1:
        print(f"  note: persistent path found {found[0]}/{ticks + 1} ticks")
    if qp.retries:
        print(f"  note: {qp.retries} tick(s) needed the tightened re-solve")

    for backend in ("daqp", "quadprog", "proxqp", "clarabel"):
        if backend not in qpsolvers.available_solvers:
            continue
        data = csc if backend in ("clarabel",) else dense
        xb: list[np.ndarray | None] = [None] * ticks

        def call(k: int, backend: str = backend, data: list = data, xb: list = xb) -> None:
            xb[k] = qpsolvers.solve_qp(*data[k], solver=backend)

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            record(f"solve_qp {backend}", call, xb)

    xl: list[np.ndarray | None] = [None] * ticks

    def library_plain(k: int) -> None:
        xl[k] = solve_internal_forces(w=traj[k][0], G=Gs[k], contacts=contacts, rotation=traj[k][1]).F_e

    record("solve_internal_forces osqp", library_plain, xl)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--ticks", type=int, default=1000, help="control ticks per method (default 1000)")
    parser.add_argument("--arms", type=int, nargs="*", default=[2, 3, 4], help="arm counts (default 2 3 4)")
    args = parser.parse_args()
    print(f"internal-force QP, median over {args.ticks} ticks (us per solve); qpsolvers {qpsolvers.__version__}")
    print(f"persistent OSQP settings: {PERSISTENT_SETTINGS}")
    for n_arms, kind in ((2, "soft"), (3, "point"), (3, "soft"), (4, "point"), (4, "soft")):
        if n_arms not in args.arms:
            continue
        contacts, _ = scene(n_arms, kind)
        n = sum(c.dim for c in contacts)
        print(f"\n{n_arms} arms, {kind}-finger contacts ({n} variables)")
        rows = run(n_arms, kind, args.ticks)
        base = rows[0][1]
        persistent = rows[2][1]
        print(f"  {'method':32s} {'median us':>10s} {'plain/this':>11s} {'this/persist':>13s} {'max|GF-w|':>10s} "
              f"{'max|x-quadprog|':>16s}")
        for name, us, eq, diff in rows:
            print(f"  {name:32s} {us:10.1f} {base / us:10.1f}x {us / persistent:12.2f}x {eq:10.1e} {diff:16.1e}")


if __name__ == "__main__":
    main()
