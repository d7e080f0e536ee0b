"""Plant speed: physics steps per second and real-time factor (RTF) of mic_pin.sim.

Scenes: the paper's Example 2 (two planar 2R arms, pivot + RCC, wall at x = 1.2 m; 15 s) and two Pandas holding
a box with rigid grasps (gravity on; 5 s). Controllers: zero torque (the plant alone) and a trivial joint PD (Example 2:
towards a configuration behind the wall, so the run includes the impact and the contact; Pandas: holding the
initial pose against gravity). Physics step 1 ms, control 1 kHz (the accuracy of each integrator at this step is
printed by ``--convergence``).

Usage::

    python benchmarks/bench_plant.py                 # timings (median of --repeat runs)
    python benchmarks/bench_plant.py --convergence   # step-size study of Example 2 with impact

Timings are process CPU time (one core; median and best of the repeats), so other load on the machine inflates them
less than wall time (it still does: shared caches and cores). A progress bar over the cases shows on stderr when
it is a terminal; the table goes to stdout.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np
import pinocchio as pin
from tqdm import tqdm

from mic_pin.core.control import ControlOutput, Measurement
from mic_pin.scenarios.scenes import example2_scene, two_panda_box_scene
from mic_pin.sim import SimResult, Simulator, solve_grasp_configuration


class JointPD:
    """tau = kp (q_des - q) - kd v (a trivial controller)."""

    def __init__(self, q_des: list[np.ndarray], kp: float, kd: float) -> None:
        self.q_des = [np.asarray(q, dtype=float) for q in q_des]
        self.kp, self.kd = kp, kd

    def reset(self) -> None:
        """Nothing to forget."""

    def compute(self, m: Measurement) -> ControlOutput:
        """PD torques."""
        return ControlOutput(tau=[self.kp * (qd - q) - self.kd * v for qd, q, v in zip(self.q_des, m.q, m.v)])


def _time(
    sim: Simulator, ctrl: JointPD | None, duration: float, state: object, repeat: int
) -> tuple[float, float, float, SimResult]:
    cpu, wall = [], []
    res = None
    for _ in range(repeat):
        c0, w0 = time.process_time(), time.perf_counter()
        res = sim.run(ctrl, duration, state)  # type: ignore[arg-type]
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    assert res is not None
    return statistics.median(cpu), min(cpu), statistics.median(wall), res


def bench(repeat: int, integrators: list[str]) -> None:
    ex2 = example2_scene()
    behind = solve_grasp_configuration(ex2.scene, pin.SE3(np.eye(3), np.array([1.0, 0.5, 0.0])), q_guess=ex2.state.q)
    pandas = two_panda_box_scene()
    cases = [
        ("example2", "zero torque", ex2.scene, ex2.state, None, 15.0),
        ("example2", "joint PD into the wall", ex2.scene, ex2.state, JointPD(behind.q, 300.0, 60.0), 15.0),
        ("two pandas", "zero torque (collapse)", pandas.scene, pandas.state, None, 1.0),
        ("two pandas", "joint PD hold", pandas.scene, pandas.state, JointPD(pandas.state.q, 400.0, 40.0), 5.0),
    ]
    print(
        f"{'scene':<11} {'controller':<24} {'integr.':<6} {'dt':>6} {'T [s]':>6} {'cpu [s]':>8} {'wall [s]':>8} "
        f"{'steps/s':>9} {'RTF':>6} {'RTF best':>8}  notes",
        flush=True,
    )
    bar = _bar(len(cases) * len(integrators), "bench plant")
    for name, cname, scene, state, ctrl, T in cases:
        for integ in integrators:
            bar.set_postfix_str(f"{name}, {cname}, {integ}")
            dt = 1e-3
            # the Pandas collapse under gravity without torque (joint speeds ~10 rad/s): loosen the grasp tolerance
            tol = 1e-2 if (name == "two pandas" and ctrl is None) else 1e-3
            sim = Simulator(scene, dt=dt, integrator=integ, constraint_tolerance=tol)  # type: ignore[arg-type]
            note = ""
            try:
                cpu, best, wall, res = _time(sim, ctrl, T, state, repeat)
                steps = len(res.t) - 1
                if name == "example2" and ctrl is not None:
                    note = f"peak contact {abs(res['contact_force'][:, 0]).max():.0f} N"
                if name == "two pandas":
                    note = f"max grasp residual {res['constraint_residual'].max():.1e} m"
            except Exception as e:  # report, do not hide
                bar.write(f"{name:<11} {cname:<24} {integ:<6} failed: {e}", file=sys.stdout)
                bar.update(1)
                continue
            bar.write(
                f"{name:<11} {cname:<24} {integ:<6} {dt:>6.0e} {T:>6.1f} {cpu:>8.3f} {wall:>8.3f} "
                f"{steps / cpu:>9.0f} {T / cpu:>6.1f} {T / best:>8.1f}  {note}",
                file=sys.stdout,
            )
            bar.update(1)
    bar.close()


def _bar(total: int, desc: str) -> tqdm:
    """A progress bar on stderr (off when stderr is not a terminal); rows go to stdout through ``bar.write``."""
    return tqdm(total=total, desc=desc, unit="case", file=sys.stderr, leave=False, disable=not sys.stderr.isatty())


def convergence() -> None:
    """Example 2 under the joint PD into the wall, 1.5 s (impact at about 0.5 s): error vs an rk4 reference."""
    ex2 = example2_scene()
    behind = solve_grasp_configuration(ex2.scene, pin.SE3(np.eye(3), np.array([1.0, 0.5, 0.0])), q_guess=ex2.state.q)
    ctrl = JointPD(behind.q, 300.0, 60.0)

    def run(integ: str, dt: float) -> SimResult:
        return Simulator(
            ex2.scene,
            dt=dt,
            control_period=1e-3,
            integrator=integ,  # type: ignore[arg-type]
            baumgarte=200.0,
        ).run(ctrl, 1.5, ex2.state)

    ref = run("rk4", 1e-4)
    peak = abs(ref["contact_force"][:, 0]).max()
    print(f"reference rk4 dt=1e-4: peak contact force {peak:.1f} N, final x_G {ref['object_position'][-1, 0]:.6f} m")
    print(
        f"{'integr.':<6} {'dt':>8} {'max |Δx_G| [m]':>15} {'max |Δf_c| [N]':>15} {'rel. f_c':>9} {'max |ΔRCC| [N]':>15}"
    )
    bar = _bar(9, "bench plant --convergence")
    for integ in ("euler", "rk2", "rk4"):
        for dt in (1e-3, 5e-4, 2.5e-4):
            bar.set_postfix_str(f"{integ}, dt {dt:g}")
            r = run(integ, dt)
            ex = np.abs(r["object_position"] - ref["object_position"]).max()
            ef = np.abs(r["contact_force"][:, 0] - ref["contact_force"][:, 0]).max()
            ew = np.abs(r["wrist_wrench1"][:, :2] - ref["wrist_wrench1"][:, :2]).max()
            bar.write(f"{integ:<6} {dt:>8.2e} {ex:>15.2e} {ef:>15.2e} {ef / peak:>9.1e} {ew:>15.2e}", file=sys.stdout)
            bar.update(1)
    bar.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--integrators", default="euler,rk4")
    ap.add_argument("--convergence", action="store_true")
    args = ap.parse_args()
    if args.convergence:
        convergence()
    else:
        bench(args.repeat, args.integrators.split(","))


if __name__ == "__main__":
    main()
