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
  the previous active set is tried first, then corrected or DAQP (the default ``exact_first="auto"``), then OSQP
  runs), timed for the WHOLE call: input checks, constraint assembly, solve, the optimality and constraint checks,
  the result (friction margins are computed on first access, so not here). The note says how many ticks were
  solved without OSQP; the ``ticks that ran OSQP`` row times those that were not (median and range over them,
  from the last pass; its first tick jumps back to the start of the trajectory);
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

First, three workloads on the friction demo's layout (warm trajectory ticks, a random walk, independent random
wrenches), each with the persistent path's default (``exact_first="auto"``), OSQP first (``exact_first=False``) and
``exact_first=True``: median and p99 per solve and
the ratio to daqp and quadprog from scratch on the same problems, interleaved, beside the targets of issue 13
(``--workloads-only`` stops there).

Run: ``.venv/bin/python benchmarks/bench_qp.py [--ticks 1000] [--repeat 3] [--arms 2 3 4] [--workloads-only]``.
"""

from __future__ import annotations

import argparse
import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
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


@dataclass
class Scenario:
    """One trajectory: (w, R), G and F_int per tick, and quadprog's solutions (None where it found none)."""

    traj: list[tuple[np.ndarray, np.ndarray]]
    Gs: list[np.ndarray]
    Fs: list[np.ndarray | None]
    ref: list[np.ndarray | None]
    exact: list[Any] | None = None  # quadprog's results (found flags), for the harder trajectories


def grasps(points: list[np.ndarray], dims: list[int], traj: list, jitter: np.random.Generator | None = None) -> list:
    """G per tick for the object rotated by each tick's R (contact points jittered by 0.1 mm with ``jitter``)."""
    if jitter is None:
        return [grasp_matrix([R @ p for p in points], dims) for _, R in traj]
    return [grasp_matrix([R @ (p + 1e-4 * jitter.standard_normal(3)) for p in points], dims) for _, R in traj]


def quadprog_scenario(contacts: list[Contact], traj: list, Gs: list, Fs: list) -> Scenario:
    """A scenario with its references from the library's plain path with quadprog."""
    exact = [
        solve_internal_forces(w=w, G=G, contacts=contacts, rotation=R, F_int=F, solver="quadprog")
        for (w, R), G, F in zip(traj, Gs, Fs)
    ]
    return Scenario(traj, Gs, Fs, [r.F_e if r.found else None for r in exact], exact)


class Bench:
    """The problems of one scene and the table being written."""

    def __init__(self, n_arms: int, kind: str, ticks: int, repeat: int) -> None:
        self.ticks, self.repeat = ticks, repeat
        self.contacts, points = scene(n_arms, kind)
        dims = [c.dim for c in self.contacts]
        traj = trajectory(ticks)
        Gs = grasps(points, dims, traj)
        probs = [build_internal_force_problem(w, G, self.contacts, rotation=R) for (w, R), G in zip(traj, Gs)]
        self.dense = [p.unpack()[:6] for p in probs]
        self.csc = [
            (sp.csc_matrix(P), q, sp.csc_matrix(Gi), h, sp.csc_matrix(A), b) for P, q, Gi, h, A, b in self.dense
        ]
        no_F: list[np.ndarray | None] = [None] * ticks
        self.smooth = Scenario(traj, Gs, no_F, [qpsolvers.solve_qp(*d, solver="quadprog") for d in self.dense])
        traj_rw = random_walk(ticks)
        self.random_walk = quadprog_scenario(self.contacts, traj_rw, grasps(points, dims, traj_rw), no_F)
        # moving grasp: the contact points jitter by 0.1 mm (as measured from a compliant grasp: G changes in the
        # object frame too, so the constraint matrix changes every tick) and a 20 N squeeze reference F_int
        Gs_mg = grasps(points, dims, traj, np.random.default_rng(3))
        Fs_mg: list[np.ndarray | None] = [squeeze_reference(self.contacts, 20.0, R) for _, R in traj]
        self.moving_grasp = quadprog_scenario(self.contacts, traj, Gs_mg, Fs_mg)
        self.rows: list[Row] = []
        self.notes: list[str] = []

    def record(
        self,
        name: str,
        fn: Callable[[int], object],
        xs: list[np.ndarray | None],
        times: np.ndarray | None = None,
        data: Scenario | None = None,
    ) -> Row:
        """Time ``fn`` over the ticks and add its row (accuracy of ``xs`` against quadprog on ``data``)."""
        sc = data if data is not None else self.smooth
        fn(0)  # warm-up (imports, first setup)
        us, lo, hi = median_us(fn, self.ticks, self.repeat, times)
        # over the ticks quadprog solved (a method's miss there counts as inf; infeasible ticks are skipped)
        eq = max(
            (
                float(np.max(np.abs(G @ x - w))) if x is not None else np.inf
                for (w, _), G, x, r in zip(sc.traj, sc.Gs, xs, sc.ref)
                if r is not None
            ),
            default=0.0,
        )
        diff = max(
            (float(np.max(np.abs(x - r))) if x is not None else np.inf for x, r in zip(xs, sc.ref) if r is not None),
            default=0.0,
        )
        row = (name, us, lo, hi, eq, diff)
        self.rows.append(row)
        return row

    def plain_osqp(self) -> str:
        """Plain OSQP from scratch; returns the fair baseline's name.

        OSQP's defaults (what solve_qp(..., solver="osqp") does with no settings), then polishing with a sweep of
        ADMM tolerances; the fair baseline is the fastest that is as accurate as the persistent path (every tick
        within 1e-6 of quadprog and |G F_e - w| <= 1e-8).
        """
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
            xs: list[np.ndarray | None] = [None] * self.ticks

            def plain(k: int, opts: dict = opts, xs: list = xs) -> None:
                xs[k] = qpsolvers.solve_qp(*self.csc[k], solver="osqp", **opts)

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                row = self.record(name, plain, xs)
            if row[4] <= 1e-8 and row[5] <= 1e-6 and row[1] < best:
                best, baseline = row[1], name
        if not baseline:
            baseline = self.rows[-1][0]
            self.notes.append("no plain OSQP setting reached the accuracy: baseline is the tightest")
        return baseline

    def persistent(self, tag: str, sc: Scenario, tdata: Scenario | None, reuse: bool) -> None:
        """The persistent path on one scenario (``tdata``: its accuracy reference, None for the smooth one)."""
        ticks = self.ticks
        qp = InternalForceQP(self.contacts, reuse_active_set=reuse)
        xp: list[np.ndarray | None] = [None] * ticks
        found = [0, 0]
        osqp_time = np.zeros(ticks)
        used = np.zeros(ticks, dtype=bool)
        tr, gs, fs = sc.traj, sc.Gs, sc.Fs

        def persistent(k: int) -> None:
            res = qp.solve(tr[k][0], gs[k], rotation=tr[k][1], F_int=fs[k])
            xp[k] = res.F_e if res.found else None
            found[0] += res.found
            found[1] += 1
            osqp_time[k] = qp.last_osqp_time
            used[k] = res.iterations > 0

        qp.solve(tr[0][0], gs[0], rotation=tr[0][1], F_int=fs[0])
        label = ("persistent" if reuse else "persistent, OSQP every tick") + tag
        last = np.empty(ticks)
        row = self.record(label, persistent, xp, last, tdata)
        if tdata is not None and sc.exact is not None:
            n_bad = sum(bool(r.found) != (x is not None) for r, x in zip(sc.exact, xp))
            self.notes.append(
                f"{label}: found differs from quadprog's on {n_bad} of {ticks} ticks; quadprog found "
                f"{sum(r.found for r in sc.exact)}"
            )
        if reuse:
            self._osqp_ticks(label, qp, found, used, last, row)
        else:
            us = float(np.median(osqp_time) * 1e6)
            self.rows.append(("  of which OSQP update + solve", us, us, us, row[4], row[5]))
        if found[0] < found[1]:
            self.notes.append(f"{label}: found {found[0]}/{found[1]} ticks")
        if qp.retries:
            self.notes.append(f"{label}: {qp.retries} tick(s) went to the exact chain (OSQP gave no certified point)")

    def _osqp_ticks(
        self, label: str, qp: InternalForceQP, found: list, used: np.ndarray, last: np.ndarray, row: Row
    ) -> None:
        """The whole call on the ticks of the last pass that ran OSQP.

        Its first tick jumps back to the start of the trajectory: a large change of w and R.
        """
        n_osqp = int(used.sum())
        self.notes.append(
            f"{label}: of {found[1]} calls, {qp.reused_ticks} solved by the previous active set, "
            f"{qp.corrected_ticks} by active-set corrections; {n_osqp} of the {self.ticks} ticks of the last "
            "pass ran OSQP"
        )
        if used.any():
            t_osqp = last[used] * 1e6
            self.rows.append(
                (
                    f"  the {n_osqp} ticks that ran OSQP",
                    float(np.median(t_osqp)),
                    float(t_osqp.min()),
                    float(t_osqp.max()),
                    row[4],
                    row[5],
                )
            )

    def backends(self) -> None:
        """The other installed backends on the prebuilt problems, their default settings."""
        for backend in ("daqp", "quadprog", "proxqp", "clarabel"):
            if backend not in qpsolvers.available_solvers:
                continue
            data = self.csc if backend in ("clarabel",) else self.dense
            xb: list[np.ndarray | None] = [None] * self.ticks

            def call(k: int, data: list = data, xb: list = xb, backend: str = backend) -> None:
                P, q, Gi, h, A, b = data[k]
                xb[k] = qpsolvers.solve_qp(P, q, Gi, h, A, b, solver=backend)

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self.record(f"solve_qp {backend}", call, xb)

    def library_plain(self) -> None:
        """The library's plain path (builds the problem, solves, checks)."""
        xl: list[np.ndarray | None] = [None] * self.ticks
        traj, Gs = self.smooth.traj, self.smooth.Gs

        def library_plain(k: int) -> None:
            xl[k] = solve_internal_forces(w=traj[k][0], G=Gs[k], contacts=self.contacts, rotation=traj[k][1]).F_e

        self.record("solve_internal_forces osqp", library_plain, xl)


def run(n_arms: int, kind: str, ticks: int, repeat: int) -> tuple[list[Row], str, list[str]]:
    """The table rows, the name of the fair plain baseline, and notes."""
    bench = Bench(n_arms, kind, ticks, repeat)
    baseline = bench.plain_osqp()
    scenarios = {
        "": (bench.smooth, None),
        " [random walk]": (bench.random_walk, bench.random_walk),
        " [moving grasp + F_int]": (bench.moving_grasp, bench.moving_grasp),
    }
    for tag, (sc, tdata) in scenarios.items():
        for reuse in (True, False):
            bench.persistent(tag, sc, tdata, reuse)
    bench.backends()
    bench.library_plain()
    return bench.rows, baseline, bench.notes


# -- the three workloads of issue 13 on the friction demo's layout -------------------------------------------------

TARGETS = "targets: median <= 1.0x daqp on warm ticks, <= 2x on independent problems; p99 <= 5x own median"


def demo_workloads(ticks: int, seed: int = 13) -> dict[str, list[tuple[np.ndarray, np.ndarray]]]:
    """(w, R) sequences on the friction demo's layout: warm trajectory ticks, a random walk, independent wrenches."""
    rng = np.random.default_rng(seed)
    warm = trajectory(ticks)
    walk, w, ang = [], np.array([0.0, 0.0, 3.0 * 9.81, 0.0, 0.0, 0.0]), 0.0
    for _ in range(ticks):
        w = 0.98 * w + 0.02 * np.array([0.0, 0.0, 3.0 * 9.81, 0, 0, 0]) + rng.normal(size=6) * [1, 1, 1, 0.1, 0.1, 0.1]
        ang += 0.02 * rng.normal()
        walk.append((w.copy(), rot_z(ang)))
    indep = [
        (np.concatenate([rng.normal(scale=15.0, size=3), rng.normal(scale=2.0, size=3)]), rot_z(rng.uniform(-3, 3)))
        for _ in range(ticks)
    ]
    return {"warm trajectory": warm, "random walk": walk, "independent": indep}


def run_demo_workloads(ticks: int) -> None:
    """Median and p99 per solve of the persistent path against daqp and quadprog from scratch (same problems).

    The layout: two soft fingers on the box's +-y faces (0.1 m), mu 0.6, f_min 20 N, f_max 200 N, margin 5 N, a
    50 N squeeze reference. Per problem, interleaved: the persistent solve (whole call), then daqp and quadprog on
    the prebuilt dense problem (building excluded from their timers). Each workload runs with the persistent path's
    default (``exact_first="auto"``: a failed previous active set is corrected once when the change is small, else
    DAQP), OSQP first (``exact_first=False``: up to 4 corrections, then OSQP) and ``exact_first=True`` (DAQP at
    once).
    """
    cs = [
        SoftFingerContact([0.0, s, 0.0], mu=0.6, gamma=0.02, f_min=20.0, f_max=200.0, margin=5.0) for s in (1.0, -1.0)
    ]
    points = [np.array([0.0, -0.1, 0.0]), np.array([0.0, 0.1, 0.0])]  # object frame; G rotates with the object
    backends = [b for b in ("daqp", "quadprog") if b in qpsolvers.available_solvers]
    print(
        f"\nfriction demo layout (2 soft fingers, mu 0.6, f_min 20 N, f_max 200 N, margin 5 N), {ticks} problems each"
    )
    print(f"  {TARGETS}")
    print(
        f"  {'workload':30s} {'median us':>9s} {'p99 us':>8s} {'p99/med':>8s} "
        + " ".join(f"{b + ' med':>11s} {'this/' + b:>13s}" for b in backends)
        + f" {'found':>6s} {'verdict != daqp':>15s} {'fallbacks':>9s}"
    )
    for (name, seq), exact_first in [(kv, e) for kv in demo_workloads(ticks).items() for e in ("auto", False, True)]:
        qp = InternalForceQP(cs, exact_first=exact_first)
        name = name + {"auto": "", False: " [OSQP first]", True: " [exact_first]"}[exact_first]
        t_own, t_b = [], {b: [] for b in backends}
        found = disagree = fallbacks = 0
        for w, R in seq:
            ref = squeeze_reference(cs, 50.0, R)
            G = grasp_matrix([R @ p for p in points], [6, 6])
            t0 = time.perf_counter()
            res = qp.solve(w, G, rotation=R, F_int=ref)
            t_own.append(time.perf_counter() - t0)
            found += res.found
            fallbacks += res.fallback
            pb = build_internal_force_problem(w, G, cs, rotation=R, F_int=ref)
            for b in backends:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    t0 = time.perf_counter()
                    sol = qpsolvers.solve_problem(pb, solver=b)
                    t_b[b].append(time.perf_counter() - t0)
                if b == "daqp":
                    ok = sol.x is not None and pb.assembled.accept(np.asarray(sol.x))[0] is not None
                    disagree += ok != res.found
        own = np.asarray(t_own) * 1e6
        med, p99 = float(np.median(own)), float(np.percentile(own, 99))
        cols = []
        for b in backends:
            bm = float(np.median(np.asarray(t_b[b]) * 1e6))
            cols.append(f"{bm:11.1f} {med / bm:12.2f}x")
        print(
            f"  {name:30s} {med:9.1f} {p99:8.1f} {p99 / med:7.1f}x "
            + " ".join(cols)
            + f" {found:6d} {disagree:15d} {fallbacks:9d}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--ticks", type=int, default=1000, help="control ticks per pass (default 1000)")
    parser.add_argument("--repeat", type=int, default=3, help="passes per method (default 3)")
    parser.add_argument("--arms", type=int, nargs="*", default=[2, 3, 4], help="arm counts (default 2 3 4)")
    parser.add_argument("--workloads-only", action="store_true", help="only the three demo-layout workloads")
    args = parser.parse_args()
    run_demo_workloads(args.ticks)
    if args.workloads_only:
        return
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
