"""The MuJoCo plant (mic_pin.mujoco) against mic-pin's own: agreement and run time on the two-Panda box task.

Cases (MIC on both plants, RK4, control period 1 ms, warm start, runs interleaved plant by plant):

- ``free``: the box moved 5 cm forward, 3 cm sideways, 4 cm up and turned 0.1 rad in 1 s, then held (the wall stays
  5 cm away: free motion), physics step ``--dt`` (0.1 ms); agreement = the largest object position difference;
- ``wall``: the shipped two-Panda wall task (2.5 kg box pushed 8 cm beyond the wall), physics step ``--wall-dt``
  (1 ms); agreement = the steady contact forces (``TaskMetrics.contact_force_steady``) and their relative difference.

Usage::

    python benchmarks/bench_mujoco.py            # 2 s runs, 3 repeats
    python benchmarks/bench_mujoco.py --fast     # 0.3 s free run, 1 repeat

Timings are process CPU time (median of the repeats; the first repeat of the first plant includes loading MIC's
compiled kernel). The ratio is MuJoCo's median over mic-pin's.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import pinocchio as pin

from mic_pin.core.trajectory import PointToPoint
from mic_pin.scenarios import CooperativeTask, TaskRun, run_task, two_panda_box_scene, two_panda_wall_task

PLANTS = ("pinocchio", "mujoco")


def free_task(duration: float) -> CooperativeTask:
    setup = two_panda_box_scene()
    x0 = setup.state.object_pose
    goal = pin.SE3(pin.utils.rotate("z", 0.1) @ x0.rotation, x0.translation + np.array([0.05, 0.03, 0.04]))
    traj = PointToPoint(x0, goal, 1.0)
    return CooperativeTask(
        name="free", scene=setup.scene, initial_state=setup.state, trajectory=traj, duration=duration
    )


def timed(task: CooperativeTask, dt: float, repeat: int) -> tuple[dict[str, list[float]], dict[str, TaskRun]]:
    cpu: dict[str, list[float]] = {p: [] for p in PLANTS}
    runs: dict[str, TaskRun] = {}
    for _ in range(repeat):
        for p in PLANTS:
            c0 = time.process_time()
            runs[p] = run_task(task, "mic", dt=dt, control_period=1e-3, plant=p)
            cpu[p].append(time.process_time() - c0)
    return cpu, runs


def report_times(name: str, cpu: dict[str, list[float]], simulated: float) -> None:
    med = {p: statistics.median(v) for p, v in cpu.items()}
    for p in PLANTS:
        print(f"  {name:5s} {p:>9s}: median CPU {med[p]:7.2f} s over {len(cpu[p])} runs ({simulated:g} s simulated)")
    print(f"  {name:5s} ratio mujoco / pinocchio: {med['mujoco'] / med['pinocchio']:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=2.0, help="free-motion run length [s]")
    ap.add_argument("--dt", type=float, default=1e-4, help="physics step of the free-motion runs [s]")
    ap.add_argument("--wall-dt", type=float, default=1e-3, help="physics step of the wall runs [s]")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--fast", action="store_true", help="0.3 s free run, 1 repeat")
    args = ap.parse_args()
    duration, repeat = (0.3, 1) if args.fast else (args.duration, args.repeat)

    print(f"free motion: MIC, dt = {args.dt:g} s, control 1 ms, {duration:g} s")
    cpu, runs = timed(free_task(duration), args.dt, repeat)
    a, b = runs["pinocchio"].result, runs["mujoco"].result
    dp = np.abs(a["object_position"] - b["object_position"]).max(axis=1)
    dq = np.abs(a["object_quaternion"] - b["object_quaternion"]).max()
    dw = max(np.abs(a[f"wrist_wrench{i}"] - b[f"wrist_wrench{i}"]).max() for i in range(2))
    print(f"  object position: max difference {dp.max():.2e} m (at t = {a['t'][dp.argmax()]:.3f} s)")
    print(f"  object quaternion: max difference {dq:.2e}; wrist wrenches: max difference {dw:.2e} N / N m")
    report_times("free", cpu, duration)

    task = two_panda_wall_task()
    print(f"wall: MIC, dt = {args.wall_dt:g} s, control 1 ms, {task.duration:g} s")
    cpu, runs = timed(task, args.wall_dt, repeat)
    fa, fb = (runs[p].metrics.contact_force_steady for p in PLANTS)
    rel = abs(fb - fa) / fa
    print(f"  steady contact force: pinocchio {fa:.4f} N, mujoco {fb:.4f} N, relative difference {rel:.1e}")
    report_times("wall", cpu, task.duration)


if __name__ == "__main__":
    main()
