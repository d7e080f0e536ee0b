"""Median cost of one ``Arm.update`` and of its task-space terms beside the raw Pinocchio calls it makes.

Run: ``.venv/bin/python benchmarks/bench_arm.py [--reps N]`` (or ``mic-pin bench arm``).

For each robot it times, with ``time.perf_counter`` over many repetitions (after a warm-up), one
``Arm.update(q, v)`` and the Pinocchio calls inside it (``computeAllTerms``, ``updateFramePlacement``,
``getFrameJacobian``, ``getFrameClassicalAcceleration``, ``cholesky.decompose``, ``cholesky.computeMinv``), and
prints medians [us] and the ratio update / raw. ``Arm.update`` makes only those calls (plus copies and input
checks); every task-space term is evaluated on first access. ``+task`` adds what the Python controllers read
(``HinvJt`` and ``apply_lambda``: the Cholesky factorisation of the damped J H^-1 J^T and one solve), ``+cond``
reading ``Arm.cond``, ``+all`` reading every task-space term (``H``, ``Lambda``, ``Jbar``, ``C_tilde``, ``N``).
The last line repeats the Panda's figures (full 6-D task): ``+all`` and ``Arm.update`` alone.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pinocchio as pin

_CHECKOUT = Path(__file__).resolve().parent.parent
if (_CHECKOUT / "mic_pin" / "__init__.py").is_file():  # a source checkout (from the wheel: mic_pin/benchmarks/)
    sys.path.insert(0, str(_CHECKOUT))

from mic_pin.core.arm import Arm, TaskSelection
from mic_pin.core.robots import load_robot

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def median_us(f: Callable[[], object], reps: int, batch: int = 10) -> float:
    """Median over ``reps`` batches of the per-call time of ``f`` [us] (batching hides the timer's own cost)."""
    for _ in range(200):
        f()
    samples = []
    for _ in range(reps):
        t0 = time.perf_counter()
        for _ in range(batch):
            f()
        samples.append((time.perf_counter() - t0) / batch)
    return 1e6 * statistics.median(samples)


def bench_robot(name: str, task: TaskSelection, reps: int, seed: int = 0) -> dict[str, float]:
    robot = load_robot(name, with_geometry=False)
    arm = Arm(robot, task=task)
    model, fid = robot.model, robot.ee_frame_id
    data = model.createData()
    rng = np.random.default_rng(seed)
    lo = np.maximum(model.lowerPositionLimit, -np.pi)
    hi = np.minimum(model.upperPositionLimit, np.pi)
    q = lo + (hi - lo) * rng.random(model.nq)  # revolute arms: seeded, unlike pin.randomConfiguration
    v = rng.normal(size=model.nv)

    def raw() -> None:
        pin.computeAllTerms(model, data, q, v)
        pin.updateFramePlacement(model, data, fid)
        pin.getFrameJacobian(model, data, fid, LWA)
        pin.getFrameClassicalAcceleration(model, data, fid, LWA)
        pin.cholesky.decompose(model, data)
        pin.cholesky.computeMinv(model, data)

    def update_and_cond() -> float:
        arm.update(q, v)
        return arm.cond

    def update_and_all() -> object:
        arm.update(q, v)
        return arm.H, arm.Lambda, arm.Jbar, arm.C_tilde, arm.N

    y = rng.normal(size=arm.m)

    def update_and_task() -> object:
        arm.update(q, v)
        return arm.HinvJt, arm.apply_lambda(y)

    return {
        "update": median_us(lambda: arm.update(q, v), reps),
        "update+task": median_us(update_and_task, reps),
        "update+cond": median_us(update_and_cond, reps),
        "update+all": median_us(update_and_all, reps),
        "raw": median_us(raw, reps),
        "computeAllTerms": median_us(lambda: pin.computeAllTerms(model, data, q, v), reps),
        "aba": median_us(lambda: pin.aba(model, data, q, v, v), reps),
        "nv": float(model.nv),
        "m": float(arm.m),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=3000, help="timed batches of 10 calls per measurement")
    args = parser.parse_args(argv)
    cases: list[tuple[str, TaskSelection]] = [("panda", "full"), ("ur5", "full"), ("planar_arm_1", "planar_position")]
    print(f"pinocchio {pin.__version__}, numpy {np.__version__}; medians over {args.reps} x 10 calls [us]")
    print(
        f"{'robot':<14}{'task':<17}{'nv':>3}{'m':>3}{'Arm.update':>12}{'raw pin':>10}{'ratio':>8}"
        f"{'+task':>8}{'+cond':>8}{'+all':>8}{'(CAT':>8}{'aba)':>7}"
    )
    results = {}
    for name, task in cases:
        r = bench_robot(name, task, args.reps)
        results[name] = r
        print(
            f"{name:<14}{task:<17}{int(r['nv']):>3}{int(r['m']):>3}{r['update']:>12.2f}{r['raw']:>10.2f}"
            f"{r['update'] / r['raw']:>8.2f}{r['update+task']:>8.2f}{r['update+cond']:>8.2f}{r['update+all']:>8.2f}"
            f"{r['computeAllTerms']:>8.2f}{r['aba']:>7.2f}"
        )
    panda = results["panda"]
    print(
        f"Panda, full 6-D task: Arm.update with every task-space term {panda['update+all']:.2f} us, "
        f"Arm.update alone {panda['update']:.2f} us, its raw Pinocchio calls {panda['raw']:.2f} us (medians)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
