"""Benchmark of the internal-force QP: microseconds per solve in a control loop.

For 2, 3 and 4 arms holding a box (soft-finger palms, or hard-finger point contacts), a trajectory of control ticks
with a smoothly varying object wrench w (weight plus sinusoidal accelerations, sensor-like noise) and a slowly
rotating object (so G and the contact normals change every tick) is solved by:

- ``solve_qp osqp``: plain ``qpsolvers.solve_qp(P, q, G, h, A, b, solver="osqp")`` on the prebuilt CSC problem (OSQP
  set up from scratch at every call): with OSQP's defaults (what the call does with no settings: eps 1e-3, no
  polishing), and with polishing at ADMM tolerances 1e-3 ... 1e-7. From a cold start the loose ones are NOT
  accurate (see the last columns). The **fair baseline** (marked ``*``, the ``base/this`` column) is the fastest
  of these that is as accurate as the persistent path: every tick within 1e-6 of quadprog and |G F_e - w| <= 1e-8;
- ``persistent``: :class:`mic_pin.internal_forces.InternalForceQP` (one OSQP workspace, ``update`` + warm start;
  the previous active set is tried first, then corrected, then OSQP runs), timed for the WHOLE call: input checks,
  constraint assembly, solve, the optimality and constraint checks, the result (friction margins are computed on
  first access, so not here). The note says how many ticks were solved without OSQP; the ``ticks that ran OSQP``
  row times those that were not (median and range over them, from the last pass; its first tick jumps back to the
  start of the trajectory);
- ``persistent, OSQP every tick``: the same with ``reuse_active_set=False`` (OSQP at every tick), and the part of
  it spent in OSQP's update and solve calls;
- both again on two harder trajectories (their last columns against quadprog on the same trajectory):
  ``[random walk]`` (w random walk with 1 % jumps, random yaw steps: frequent active-set changes) and ``[moving
  grasp + F_int]`` (contact points jittering by 0.1 mm, so the constraint matrix changes every tick even in the
  object frame, and a 20 N squeeze reference);
- ``solve_qp <backend>``: the other installed backends on the same prebuilt problem (dense for daqp / quadprog /
  proxqp, CSC for clarabel), their default settings;
- ``solve_internal_forces osqp``: the library's plain path (builds the problem, solves, checks), for reference.

Problem building is excluded from the ``solve_qp`` rows (it is done before the timer starts), so their ratios to the
persistent path are conservative. Each method runs ``--repeat`` passes over the trajectory: the table gives the
median over the passes of the per-pass median over the ticks, and the range of the per-pass medians.

Run: ``.venv/bin/python benchmarks/bench_qp.py [--ticks 1000] [--repeat 3] [--arms 2 3 4]``.
"""

from __future__ import annotations

import argparse
import math
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import qpsolvers
import scipy.sparse as sp

from mic_pin.internal_forces import (
    PERSISTENT_SETTINGS,
    Contact,
    InternalForceQP,
    PointContact,
    SoftFingerContact,
    build_internal_force_problem,
    solve_internal_forces,
    squeeze_reference,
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


def scene(n_arms: int, kind: str) -> tuple[list[Contact], list[np.ndarray]]:
    """n contacts on the side faces of a 0.4 m box, evenly spread in azimuth, normals to its vertical axis."""
    contacts: list[Contact] = []
    points: list[np.ndarray] = []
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
        w = np.array(
            [
                3.0 * math.sin(2.0 * t),
                2.0 * math.cos(1.5 * t),
                3.0 * 9.81 + 4.0 * math.sin(3.0 * t),
                0.2 * math.sin(2.5 * t),
                0.3 * math.cos(2.0 * t),
                0.2 * math.sin(1.0 * t),
            ]
        )
        w += 1e-3 * rng.standard_normal(6)  # sensor-like noise
        out.append((w, rot_z(0.3 * t)))
    return out


def random_walk(ticks: int, seed: int = 5) -> list[tuple[np.ndarray, np.ndarray]]:
    """(w, R) per tick: a random walk of w about the weight with 1 % jumps to a random wrench, random yaw steps: the
    active set changes often (a stress case for the persistent path)."""
    rng = np.random.default_rng(seed)
    base = np.array([0.0, 0.0, 3.0 * 9.81, 0.0, 0.0, 0.0])
    w, angle, out = base.copy(), 0.0, []
    for _ in range(ticks):
        w = w + rng.standard_normal(6) * np.array([0.5, 0.5, 1.0, 0.05, 0.05, 0.05])
        if rng.random() < 0.01:
            w = base + rng.standard_normal(6) * np.array([5.0, 5.0, 20.0, 0.5, 0.5, 0.5])
        angle += 0.01 * rng.standard_normal()
        out.append((w.copy(), rot_z(angle)))
    return out


Row = tuple[str, float, float, float, float, float]  # name, median us, min, max (over repeats), max|GF-w|, max|x-ref|


def median_us(
    fn: Callable[[int], object], ticks: int, repeat: int, times: np.ndarray | None = None
) -> tuple[float, float, float]:
    """Median over the ticks of one pass, as the median (and min, max) over ``repeat`` passes [us]; ``times`` gets
    the last pass's per-tick times [s]."""
    meds = []
    times = np.empty(ticks) if times is None else times
    for _ in range(repeat):
        for k in range(ticks):
            t0 = time.perf_counter()
            fn(k)
            times[k] = time.perf_counter() - t0
        meds.append(float(np.median(times) * 1e6))
    return float(np.median(meds)), min(meds), max(meds)


def run(n_arms: int, kind: str, ticks: int, repeat: int) -> tuple[list[Row], str, list[str]]:
    """The table rows, the name of the fair plain baseline, and notes."""
    contacts, points = scene(n_arms, kind)
    dims = [c.dim for c in contacts]
    traj = traj_s = trajectory(ticks)
    Gs = Gs_s = [grasp_matrix([R @ p for p in points], dims) for _, R in traj]
    probs = [build_internal_force_problem(w, G, contacts, rotation=R) for (w, R), G in zip(traj, Gs)]
    dense = [p.unpack()[:6] for p in probs]
    csc = [(sp.csc_matrix(P), q, sp.csc_matrix(Gi), h, sp.csc_matrix(A), b) for P, q, Gi, h, A, b in dense]
    ref_s = [qpsolvers.solve_qp(*d, solver="quadprog") for d in dense]
    traj_rw = random_walk(ticks)
    Gs_rw = [grasp_matrix([R @ p for p in points], dims) for _, R in traj_rw]
    ref_rw = [
        solve_internal_forces(w=w, G=G, contacts=contacts, rotation=R, solver="quadprog")
        for (w, R), G in zip(traj_rw, Gs_rw)
    ]
    data_rw = (traj_rw, Gs_rw, [r.F_e if r.found else None for r in ref_rw])
    # moving grasp: the contact points jitter by 0.1 mm (as measured from a compliant grasp: G changes in the object
    # frame too, so the constraint matrix changes every tick) and a 20 N squeeze reference F_int
    jit = np.random.default_rng(3)
    Gs_mg = [grasp_matrix([R @ (p + 1e-4 * jit.standard_normal(3)) for p in points], dims) for _, R in traj]
    Fs_mg = [squeeze_reference(contacts, 20.0, R) for _, R in traj]
    ref_mg = [
        solve_internal_forces(w=w, G=G, contacts=contacts, rotation=R, F_int=F, solver="quadprog")
        for (w, R), G, F in zip(traj, Gs_mg, Fs_mg)
    ]
    data_mg = (traj, Gs_mg, [r.F_e if r.found else None for r in ref_mg])
    no_F: list[np.ndarray | None] = [None] * ticks
    rows: list[Row] = []
    notes: list[str] = []

    def record(
        name: str,
        fn: Callable[[int], object],
        xs: list[np.ndarray | None],
        times: np.ndarray | None = None,
        data: tuple | None = None,
    ) -> Row:
        traj, Gs, ref = data if data is not None else (traj_s, Gs_s, ref_s)
        fn(0)  # warm-up (imports, first setup)
        us, lo, hi = median_us(fn, ticks, repeat, times)
        # over the ticks quadprog solved (a method's miss there counts as inf; infeasible ticks are skipped)
        eq = max(
            (
                float(np.max(np.abs(G @ x - w))) if x is not None else np.inf
                for (w, _), G, x, r in zip(traj, Gs, xs, ref)
                if r is not None
            ),
            default=0.0,
        )
        diff = max(
            (float(np.max(np.abs(x - r))) if x is not None else np.inf for x, r in zip(xs, ref) if r is not None),
            default=0.0,
        )
        row = (name, us, lo, hi, eq, diff)
        rows.append(row)
        return row

    # plain OSQP from scratch: OSQP's defaults (what solve_qp(..., solver="osqp") does with no settings), then
    # polishing with a sweep of ADMM tolerances; the fair baseline is the fastest that is as accurate as the
    # persistent path (every tick within 1e-6 of quadprog and |G F_e - w| <= 1e-8)
    baseline = ""
    best = math.inf
    sweeps: list[tuple[str, dict]] = [("solve_qp osqp (OSQP defaults)", {})]
    for eps in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7):
        sweeps.append(
            (
                f"solve_qp osqp (eps {eps:.0e}, polish)",
                {"eps_abs": eps, "eps_rel": eps, "polishing": True, "max_iter": 4000},
            )
        )
    for name, opts in sweeps:
        xs: list[np.ndarray | None] = [None] * ticks

        def plain(k: int, opts: dict = opts, xs: list = xs) -> None:
            xs[k] = qpsolvers.solve_qp(*csc[k], solver="osqp", **opts)

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            row = record(name, plain, xs)
        if row[4] <= 1e-8 and row[5] <= 1e-6 and row[1] < best:
            best, baseline = row[1], name
    if not baseline:
        baseline = rows[-1][0]
        notes.append("no plain OSQP setting reached the accuracy: baseline is the tightest")

    scenarios: dict[str, tuple[Any, ...]] = {
        "": (traj, Gs, no_F, None, None),
        " [random walk]": (traj_rw, Gs_rw, no_F, data_rw, ref_rw),
        " [moving grasp + F_int]": (traj, Gs_mg, Fs_mg, data_mg, ref_mg),
    }
    for tag, reuse in ((t, r) for t in scenarios for r in (True, False)):
        tr, gs, fs, tdata, exact = scenarios[tag]
        qp = InternalForceQP(contacts, reuse_active_set=reuse)
        xp: list[np.ndarray | None] = [None] * ticks
        found = [0, 0]
        osqp_time = np.zeros(ticks)
        used = np.zeros(ticks, dtype=bool)

        def persistent(
            k: int,
            qp: InternalForceQP = qp,
            xp: list = xp,
            found: list = found,
            osqp_time: np.ndarray = osqp_time,
            used: np.ndarray = used,
            tr: list = tr,
            gs: list = gs,
            fs: list = fs,
        ) -> None:
            res = qp.solve(tr[k][0], gs[k], rotation=tr[k][1], F_int=fs[k])
            xp[k] = res.F_e if res.found else None
            found[0] += res.found
            found[1] += 1
            osqp_time[k] = qp.last_osqp_time
            used[k] = res.iterations > 0

        qp.solve(tr[0][0], gs[0], rotation=tr[0][1], F_int=fs[0])
        label = ("persistent" if reuse else "persistent, OSQP every tick") + tag
        last = np.empty(ticks)
        row = record(label, persistent, xp, last, tdata)
        if exact is not None:
            n_bad = sum(bool(r.found) != (x is not None) for r, x in zip(exact, xp))
            notes.append(
                f"{label}: found differs from quadprog's on {n_bad} of {ticks} ticks; quadprog found "
                f"{sum(r.found for r in exact)}"
            )
        if reuse:
            # the whole call on the ticks of the last pass that ran OSQP (its first tick jumps back to the start of
            # the trajectory: a large change of w and R)
            n_osqp = int(used.sum())
            notes.append(
                f"{label}: of {found[1]} calls, {qp.reused_ticks} solved by the previous active set, "
                f"{qp.corrected_ticks} by active-set corrections; {n_osqp} of the {ticks} ticks of the last "
                "pass ran OSQP"
            )
            if used.any():
                t_osqp = last[used] * 1e6
                rows.append(
                    (
                        f"  the {n_osqp} ticks that ran OSQP",
                        float(np.median(t_osqp)),
                        float(t_osqp.min()),
                        float(t_osqp.max()),
                        row[4],
                        row[5],
                    )
                )
        else:
            us = float(np.median(osqp_time) * 1e6)
            rows.append(("  of which OSQP update + solve", us, us, us, row[4], row[5]))
        if found[0] < found[1]:
            notes.append(f"{label}: found {found[0]}/{found[1]} ticks")
        if qp.retries:
            notes.append(f"{label}: {qp.retries} tick(s) needed the tightened re-solve")

    for backend in ("daqp", "quadprog", "proxqp", "clarabel"):
        if backend not in qpsolvers.available_solvers:
            continue
        data = csc if backend in ("clarabel",) else dense
        xb: list[np.ndarray | None] = [None] * ticks

        def call(k: int, backend: str = backend, data: list = data, xb: list = xb) -> None:
            P, q, Gi, h, A, b = data[k]
            xb[k] = qpsolvers.solve_qp(P, q, Gi, h, A, b, solver=backend)

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            record(f"solve_qp {backend}", call, xb)

    xl: list[np.ndarray | None] = [None] * ticks

    def library_plain(k: int) -> None:
        xl[k] = solve_internal_forces(w=traj[k][0], G=Gs[k], contacts=contacts, rotation=traj[k][1]).F_e

    record("solve_internal_forces osqp", library_plain, xl)
    return rows, baseline, notes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--ticks", type=int, default=1000, help="control ticks per pass (default 1000)")
    parser.add_argument("--repeat", type=int, default=3, help="passes per method (default 3)")
    parser.add_argument("--arms", type=int, nargs="*", default=[2, 3, 4], help="arm counts (default 2 3 4)")
    args = parser.parse_args()
    print(
        f"internal-force QP: us per solve, median over {args.ticks} ticks, median [min-max] of {args.repeat} "
        f"passes; qpsolvers {qpsolvers.__version__}"
    )
    print(f"persistent OSQP settings: {PERSISTENT_SETTINGS}")
    for n_arms, kind in ((2, "soft"), (3, "point"), (3, "soft"), (4, "point"), (4, "soft")):
        if n_arms not in args.arms:
            continue
        contacts, _ = scene(n_arms, kind)
        n = sum(c.dim for c in contacts)
        print(f"\n{n_arms} arms, {kind}-finger contacts ({n} variables)")
        rows, baseline, notes = run(n_arms, kind, args.ticks, args.repeat)
        base = next(r[1] for r in rows if r[0] == baseline)
        persistent = next(r[1] for r in rows if r[0] == "persistent")
        print(
            f"  {'method':50s} {'median us':>9s} {'[min-max]':>15s} {'base/this':>10s} {'this/pers':>10s} "
            f"{'max|GF-w|':>10s} {'max|x-quadprog|':>16s}"
        )
        for name, us, lo, hi, eq, diff in rows:
            mark = " *" if name == baseline else ""
            print(
                f"  {name + mark:50s} {us:9.1f} {f'[{lo:.1f}-{hi:.1f}]':>15s} {base / us:9.1f}x "
                f"{us / persistent:9.2f}x {eq:10.1e} {diff:16.1e}"
            )
        print(
            "  * fair plain baseline: the fastest plain OSQP call within 1e-6 of quadprog and 1e-8 of w on every tick"
        )
        for note in notes:
            print(f"  note: {note}")


if __name__ == "__main__":
    main()
