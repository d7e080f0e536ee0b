"""Cost of one MIC control tick: two Pandas (median [us]), beside the raw Pinocchio calls it makes, and n = 1..8 arms.

Run: ``.venv/bin/python benchmarks/bench_mic.py`` (``--repeats N``, ``--max-arms N``).

Setup: n Pandas on a circle of radius 0.9 m facing a 1.5 kg box at its centre, rigid grasps placed where the EEs
are (so the references are consistent), full 6-D tasks, a null-space posture task, the velocity-difference contact
estimator (A.3), W = I. The "raw Pinocchio" column times only the Pinocchio calls one tick needs, in the same
order and at the same states (per arm: computeAllTerms, EE frame placement / Jacobian / velocity / classical
acceleration, sparse Cholesky and H^-1, log3 of the EE error, difference for the posture; per tick: log3 of the
object error); the ratio is tick / raw.
"""

from __future__ import annotations

import argparse
import gc
import time

import numpy as np
import pinocchio as pin

from controllers import MIC, ImpedanceGains, PostureTask
from mic_pin.arm import Arm
from mic_pin.control import Measurement
from mic_pin.grasp import Grasp
from mic_pin.payload import Payload
from mic_pin.robots import Robot, load_robot
from mic_pin.trajectory import ExponentialApproach

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def build(n: int, seed: int = 0) -> tuple[MIC, Measurement, list[Robot]]:
    """An n-Panda MIC controller and one measurement at consistent grasps."""
    rng = np.random.default_rng(seed)
    robots = []
    for i in range(n):
        ang = 2 * np.pi * i / n
        base = pin.SE3(pin.utils.rotate("z", ang), np.array([-0.9 * np.cos(ang), -0.9 * np.sin(ang), 0.0]))
        robots.append(load_robot("panda", base=base, prefix=f"arm{i}_", with_geometry=False))
    arms = [Arm(r, task="full") for r in robots]
    qs = [r.q0 + 0.05 * rng.normal(size=r.nq) for r in robots]
    vs = [0.1 * rng.normal(size=r.nv) for r in robots]
    for a, q, v in zip(arms, qs, vs):
        a.update(q, v)
    centre = np.mean([a.position for a in arms], axis=0)
    obj = pin.SE3(np.eye(3), centre)
    grasps = [Grasp(i, obj.actInv(a.pose)) for i, a in enumerate(arms)]
    gains = ImpedanceGains(M_des=np.diag([5.0, 5, 5, 0.5, 0.5, 0.5]), k_d=np.diag([200.0, 200, 200, 20, 20, 20]),
                           k_p=np.diag([400.0, 400, 400, 40, 40, 40]))
    goal = pin.SE3(pin.exp3(np.array([0.0, 0.0, 0.2])), centre + np.array([0.1, 0.0, 0.05]))
    ctl = MIC(arms, Payload.box(1.5, [0.2, 0.2, 0.2]), grasps, ExponentialApproach(obj, goal, 0.5), gains,
              estimator="velocity_difference", posture=[PostureTask(q0=r.q0) for r in robots])
    meas = Measurement(t=0.0, q=qs, v=vs, object_pose=obj, object_twist=0.05 * rng.normal(size=6),
                       wrist_wrenches=[rng.normal(size=6) for _ in arms])
    return ctl, meas, robots


def time_tick(ctl: MIC, meas: Measurement, repeats: int) -> np.ndarray:
    """Per-call wall times [us] of ctl.compute (the time stamp advances 1 ms per call)."""
    out = np.empty(repeats)
    pc = time.perf_counter_ns
    for k in range(repeats):
        meas.t = 1e-3 * k
        t0 = pc()
        ctl.compute(meas)
        out[k] = pc() - t0
    return out * 1e-3


def time_raw(robots: list[Robot], meas: Measurement, repeats: int) -> np.ndarray:
    """Per-tick wall times [us] of the Pinocchio calls alone."""
    models = [r.model for r in robots]
    datas = [m.createData() for m in models]
    fids = [r.ee_frame_id for r in robots]
    q0s = [r.q0 for r in robots]
    R = meas.object_pose.rotation
    out = np.empty(repeats)
    pc = time.perf_counter_ns
    for k in range(repeats):
        t0 = pc()
        pin.log3(R)
        for m, d, f, q, v, qr in zip(models, datas, fids, meas.q, meas.v, q0s):
            pin.computeAllTerms(m, d, q, v)
            oMf = pin.updateFramePlacement(m, d, f)
            pin.getFrameJacobian(m, d, f, _LWA)
            pin.getFrameVelocity(m, d, f, _LWA)
            pin.getFrameClassicalAcceleration(m, d, f, _LWA)
            pin.cholesky.decompose(m, d)
            pin.cholesky.computeMinv(m, d)
            pin.log3(oMf.rotation)
            pin.difference(m, q, qr)
        out[k] = pc() - t0
    return out * 1e-3


def time_arms(ctl: MIC, meas: Measurement, repeats: int) -> np.ndarray:
    """Per-tick wall times [us] of the controller's Arm.update calls alone (mic_pin.arm, part of the tick)."""
    out = np.empty(repeats)
    pc = time.perf_counter_ns
    for k in range(repeats):
        t0 = pc()
        for a, q, v in zip(ctl.arms, meas.q, meas.v):
            a.update(q, v)
        out[k] = pc() - t0
    return out * 1e-3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3000)
    ap.add_argument("--max-arms", type=int, default=8)
    args = ap.parse_args()
    gc.disable()
    rows = []
    for n in range(1, args.max_arms + 1):
        ctl, meas, robots = build(n)
        time_tick(ctl, meas, 200)  # warm-up
        tick = float(np.median(time_tick(ctl, meas, args.repeats)))
        ctl.diagnostics = False
        lean = float(np.median(time_tick(ctl, meas, args.repeats)))
        raw = float(np.median(time_raw(robots, meas, args.repeats)))
        arms = float(np.median(time_arms(ctl, meas, args.repeats)))
        rows.append((n, tick, lean, raw, arms))
    gc.enable()
    print(f"MIC control tick, n Pandas (median of {args.repeats} calls) [us]; 'lean' = diagnostics=False;")
    print("'raw pin' = the Pinocchio calls alone; 'Arm.update' = mic_pin.arm's share of the tick")
    print(f"{'n':>3} {'tick':>8} {'lean':>8} {'raw pin':>8} {'lean/raw':>9} {'Arm.update':>11} {'lean/n':>8}")
    for n, tick, lean, raw, arms in rows:
        print(f"{n:>3} {tick:>8.1f} {lean:>8.1f} {raw:>8.1f} {lean / raw:>9.2f} {arms:>11.1f} {lean / n:>8.1f}")
    two = rows[1] if len(rows) >= 2 else rows[0]
    ns = np.array([r[0] for r in rows], dtype=float)
    ts = np.array([r[1] for r in rows])
    if len(rows) >= 2:
        slope, icpt = np.polyfit(ns, ts, 1)
        lin = float(np.max(np.abs(ts - (slope * ns + icpt)) / ts))
        fit = f"; tick ~ {icpt:.1f} + {slope:.1f} n us (worst deviation from linear {100 * lin:.1f} %)"
    else:
        fit = ""
    print(f"{two[0]} Pandas: {two[1]:.1f} us per tick ({two[2]:.1f} lean), {two[2] / two[3]:.2f}x the raw Pinocchio "
          f"calls ({two[3]:.1f} us){fit}")


if __name__ == "__main__":
    main()
