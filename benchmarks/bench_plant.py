"""Plant speed: real-time factors against issue 17's targets, per-step cost against its Pinocchio floor, and a table.

Targets (the default section):

- a two-Panda MIC run through ``mic_pin.scenarios.run_task`` with its defaults (the shipped two-Panda wall task,
  2 s, rk4, 1 ms physics, 1 kHz control): real-time factor >= 5 (stretch 10); printed with its split into
  controller (``compute`` timed), plant (``Simulator.run`` minus the controller) and the scoring after the run;
- Example 2's 15 s run (``mic-pin paper example2``: euler, 0.1 ms physics, 1 kHz control): <= 10 s;
- each physics step's cost <= 1.5x the Pinocchio calls it makes (those functions called alone, at the same state,
  timed in the same interleaved rounds: the floor); and each run's floor (the Pinocchio calls of all its steps and
  ticks) beside its plant time.

Scenes of the table (``--table``): the paper's Example 2 (two planar 2R arms, pivot + RCC, wall at x = 1.2 m; 15 s)
and two Pandas holding a box with rigid grasps (gravity on; 5 s). Controllers: zero torque (the plant alone) and a
trivial joint PD (Example 2: towards a configuration behind the wall, so the run includes the impact and the
contact; Pandas: holding the initial pose against gravity). Physics step 1 ms, control 1 kHz (the accuracy of each
integrator at this step is printed by ``--convergence``).

Usage::

    python benchmarks/bench_plant.py                 # the targets (real-time factors, step / floor)
    python benchmarks/bench_plant.py --table         # the table (median of --repeat runs)
    python benchmarks/bench_plant.py --convergence   # step-size study of Example 2 with impact

The targets are wall times (perf_counter; the run-time figures are medians of ``--repeat`` runs, the step ratios of 7
interleaved rounds). The table's timings are process CPU time (one core; median and best of the repeats), so other
load on the machine inflates them less than wall time (it still does: shared caches and cores). A progress bar over
the table's cases shows on stderr when it is a terminal; the rows go to stdout.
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


class _Timed:
    """A controller wrapper that adds up the wall and CPU time its ``compute`` takes [s]."""

    def __init__(self, inner: object) -> None:
        self.inner, self.seconds, self.cpu = inner, 0.0, 0.0

    def reset(self) -> None:
        self.inner.reset()  # type: ignore[attr-defined]

    def compute(self, m: Measurement) -> ControlOutput:
        t0, c0 = time.perf_counter(), time.process_time()
        out = self.inner.compute(m)  # type: ignore[attr-defined]
        self.seconds += time.perf_counter() - t0
        self.cpu += time.process_time() - c0
        return out  # type: ignore[no-any-return]


def _floor_unit(sim: Simulator, q: np.ndarray, v: np.ndarray) -> dict[str, float]:
    """Median cost [s] of each Pinocchio call of the plant's hot path, called alone at (q, v)."""
    m, d, cm, cd, prox = sim.model, sim.data, sim.plant.constraint_models, sim.plant.constraint_datas, sim.prox
    tau, dq = np.zeros(m.nv), 1e-3 * v
    fids = [c.fid for c in sim.forces.springs]
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def dynamics() -> None:
        if len(cm):
            pin.constraintDynamics(m, d, q, v, tau, cm, cd, prox)
        else:
            pin.aba(m, d, q, v, tau)

    def kinematics() -> None:  # a compliant grasp's kinematics pass (one per force evaluation)
        pin.computeJointJacobians(m, d, q)
        for fid in fids:
            pin.updateFramePlacement(m, d, fid)
            pin.getFrameJacobian(m, d, fid, lwa)

    calls = {"dynamics": dynamics, "kinematics": kinematics, "integrate": lambda: pin.integrate(m, q, dq)}
    out = {}
    for name, fn in calls.items():
        rounds = []
        for _ in range(5):
            t0 = time.process_time()
            for _ in range(200):
                fn()
            rounds.append((time.process_time() - t0) / 200)
        out[name] = statistics.median(rounds) if (name != "kinematics" or fids) else 0.0
    return out


_STAGES = {"euler": (1, 1), "rk2": (2, 2), "rk4": (4, 4)}  # per step: dynamics evaluations, integrate calls


def _step_floor(unit: dict[str, float], integrator: str) -> float:
    """The Pinocchio calls of one physics step (first stage included) [s]."""
    n_dyn, n_int = _STAGES[integrator]
    return n_dyn * (unit["dynamics"] + unit["kinematics"]) + n_int * unit["integrate"]


def _run_floor(unit: dict[str, float], integrator: str, ticks: int, substeps: int) -> float:
    """A run's Pinocchio calls [s]: every step's, plus at each tick the dynamics under the previous torque."""
    return ticks * (substeps * _step_floor(unit, integrator) + unit["dynamics"] + unit["kinematics"])


def _step_ratio(sim: Simulator, state: object, rounds: int, n: int) -> tuple[float, float]:
    """Median cost [s] of one ``Simulator.step`` (held zero command, no recording) and of its floor, interleaved."""
    steps, floors = [], []
    for _ in range(rounds):
        sim.reset(state)  # type: ignore[arg-type]
        q, v = sim.full_state(state)  # type: ignore[arg-type]
        t0 = time.process_time()
        sim.step(n=n)
        steps.append((time.process_time() - t0) / n)
        floors.append(_step_floor(_floor_unit(sim, q, v), sim.integrator))
    return statistics.median(steps), statistics.median(floors)


def targets(repeat: int) -> None:
    """Issue 17's plant targets: real-time factors of the two runs, step cost against its floor."""
    from mic_pin.apps.paper import example2 as ex2_app
    from mic_pin.scenarios import run_task, two_panda_wall_task

    task = two_panda_wall_task()
    run_task(task, "mic", duration=0.01)  # compile / load the kernels outside the clock
    step = task.simulator(integrator="rk4")
    print(
        "two-Panda MIC run, run_task defaults (2 s simulated, rk4, dt 1 ms, control 1 kHz; plant step "
        f"{step.plant_step}{'' if step.plant_step_reason is None else ': ' + step.plant_step_reason}):",
        flush=True,
    )
    rows = []
    for _ in range(repeat):
        # the target: run_task itself, as a user calls it (set-up, warm start, run, scoring)
        t0, c0 = time.perf_counter(), time.process_time()
        tr = run_task(task, "mic")
        total, cpu = time.perf_counter() - t0, time.process_time() - c0
        # the split: the same run with the controller's compute timed (the wrapper's own clock reads land in it)
        ctl = _Timed(task.make_controller("mic"))
        tr2 = run_task(task, ctl)  # type: ignore[arg-type]
        # the plant in CPU time: the same run's Simulator.run alone (run_task's simulator and warm start)
        sim = task.simulator(integrator="rk4")
        ctl2 = _Timed(task.make_controller("mic"))
        c1 = time.process_time()
        sim.run(ctl2, task.duration, task.initial_state, warm_start=True)  # type: ignore[arg-type]
        plant_cpu = time.process_time() - c1 - ctl2.cpu
        rows.append((total, cpu, float(tr.result.metadata["wall_time"]), ctl.seconds, ctl2.cpu, plant_cpu))
        del tr2
    total, cpu, sim_wall, ctrl, ctrl_cpu, plant_cpu = (statistics.median(x) for x in zip(*rows))
    T = task.duration
    q, v = sim.full_state(task.initial_state)
    floor = _run_floor(_floor_unit(sim, q, v), "rk4", len(tr.result.t), sim.substeps)
    print(
        f"  run_task {total:.3f} s -> real-time factor {T / total:.2f} (target >= 5, stretch 10); process CPU time "
        f"{cpu:.3f} s -> {T / cpu:.2f} in CPU time (medians of {repeat})\n"
        f"  wall: Simulator.run {sim_wall:.3f} s, set-up and scoring {total - sim_wall:.3f} s; the controller's "
        f"compute {ctrl:.3f} s (a run with it timed)\n"
        f"  CPU: controller {ctrl_cpu:.3f} s, plant {plant_cpu:.3f} s; the plant's Pinocchio floor {floor:.3f} s "
        f"(plant / floor {plant_cpu / floor:.2f})",
        flush=True,
    )
    print("Example 2, mic-pin paper example2 (15 s simulated, euler, dt 0.1 ms, control 1 kHz):", flush=True)
    ex = ex2_app.run_example2(0.05, progress=False)  # warm up
    t0, c0 = time.perf_counter(), time.process_time()
    ex = ex2_app.run_example2(15.0, progress=False)
    total, cpu = time.perf_counter() - t0, time.process_time() - c0
    e2 = ex.setup
    sim2 = Simulator(e2.scene, dt=ex.settings.dt, control_period=ex.settings.control_period)
    q, v = sim2.full_state(e2.state)
    floor2 = _run_floor(_floor_unit(sim2, q, v), "euler", len(ex.result.t), sim2.substeps)
    print(
        f"  run_example2 {total:.2f} s (target <= 10 s), of which Simulator.run {ex.wall_time:.2f} s "
        f"(real-time factor {15.0 / ex.wall_time:.2f}); process CPU time {cpu:.2f} s; the plant's Pinocchio floor "
        f"{floor2:.2f} s",
        flush=True,
    )
    print("per physics step (held zero command, no recording; CPU time) vs its Pinocchio calls alone (target <= 1.5x):")
    for name, s, st, integ, dt in (
        ("two pandas", task.scene, task.initial_state, "rk4", 1e-3),
        ("example 2", e2.scene, e2.state, "euler", ex.settings.dt),
    ):
        sim = Simulator(s, dt=dt, integrator=integ)  # type: ignore[arg-type]
        step, fl = _step_ratio(sim, st, rounds=7, n=200)
        print(
            f"  {name:<10} {integ}: step {1e6 * step:7.1f} us, floor {1e6 * fl:7.1f} us, ratio {step / fl:.2f} "
            f"({sim.plant_step} step)"
        )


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
    ap.add_argument("--table", action="store_true", help="the table of scenes and integrators")
    args = ap.parse_args()
    if args.convergence:
        convergence()
    elif args.table:
        bench(args.repeat, args.integrators.split(","))
    else:
        targets(args.repeat)


if __name__ == "__main__":
    main()
