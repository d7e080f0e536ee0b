"""Cost of one MIC control tick: two Pandas (median [us]), beside the raw Pinocchio calls it makes, and n = 1..8 arms.

Run: ``.venv/bin/python benchmarks/bench_mic.py`` (``--rounds R`` interleaved rounds of ``--block B`` calls per
variant, ``--arms 1,2,4,8`` or ``--max-arms N``, ``--layouts default,filtered``). The variants are timed in
interleaved blocks (tick, lean, raw, ...; one block each per round), so a neighbour's load on this shared machine
hits them alike; each figure is the median over rounds of the block medians, and each ratio the median over rounds
of that round's ratio (its range is printed too).

Setup: n Pandas on a circle of radius 0.9 m facing a 1.5 kg box at its centre, rigid grasps placed where the EEs
are (so the references are consistent), full 6-D tasks, a null-space posture task, the velocity-difference contact
estimator (A.3) (layout ``filtered``: low-pass filtered, 5 ms), W = I. Each ratio is printed beside issue 17's
target (compiled tick <= 2.5x the raw calls; linear fit in n within 5 %). Variants: ``tick`` is
:meth:`MIC.compute` on its compiled path with diagnostics (the default), ``lean`` the same with
``diagnostics=False``, ``python`` the pure-Python path (``MIC(jit=False)``, diagnostics on), ``raw pin`` only the
Pinocchio calls one compiled tick makes, in the same order and at the same states (per arm computeAllTerms, the EE
frame placement, Jacobian and classical acceleration, ``data.nle``, the sparse Cholesky and H^-1, the EE placement
as a homogeneous matrix; per tick exp3 for the reference and the object placement as a homogeneous matrix), and
``Arm.update`` the same arms' :meth:`mic_pin.core.arm.Arm.update` alone (the Python arm update's share). The last
lines give the two-Panda figures with their range over rounds and a linear fit of each variant in n.

``--compile`` times the first compiled tick for n = 1, 2, 4, 8 in fresh subprocesses: on the ahead-of-time ticks
the install built (:mod:`controllers.aot`: loading them and the tick), then on numba's just-in-time ticks
(``MIC_PIN_AOT=0``: compile, or load from numba's disk cache) cold (an empty ``MIC_PIN_CACHE_DIR``) and warm (the
same directory again), wall and CPU time beside the targets (cold <= 5 s, warm <= 0.5 s, independent of n), then two
cold just-in-time processes at once sharing one directory (sweep workers) and a warm one after them.
``--compile-only`` skips the tick table.

``--controllers`` adds every controller kind through the public API (``two_panda_wall_task``, each built by
``CooperativeTask.make_controller`` with its defaults): MIC, OIC and per-arm impedance, each on its compiled path,
on its compiled path with the Python arm update (``MIC_PIN_NATIVE=0``; only where the native one,
:mod:`controllers.native`, is built) and on its Python path (``jit=False``), beside the same raw Pinocchio calls,
in one interleaved run (tick medians, ratios tick/raw with their range over rounds, beside the target).
``--controllers-only`` skips the rest; ``--kinds`` picks the controllers (default ``mic,oic,impedance``; also
``mic-euler`` and ``oic-euler``, MIC and OIC in Euler (roll-pitch-yaw) object coordinates: ``--controllers-only
--kinds oic,oic-euler`` times OIC's compiled Euler tick beside its angular one).

``--example2`` times the paper's Example 2 controller (``mic_pin.apps.paper.example2``: two planar 2-link arms on
``planar_position`` tasks, a pivot and an RCC compliant grasp, a ``planar`` object task, the velocity-difference
estimate) at its initial state: the compiled tick, the Python path and the same raw Pinocchio calls, with the ratio
tick/raw beside issue 17's target for it (<= 3x). ``--example2-only`` skips the rest.
``--floor`` (``--floor-only``) splits the two-Panda compiled tick into cumulative stages, each timed alone in the
same interleaved rounds and printed with its ratio to the raw Pinocchio calls: the calls, then
:meth:`~mic_pin.core.arm.Arm.update` (the same calls with the arm's state), then packing the kernel's input in
Python, then (where it is built) the native arm update and packing alone (:mod:`controllers.native`); then, on the
tick's own arm update, the kernel itself (the controller's ahead-of-time tick) on a fixed reference, then writing
the reference into the input, then the whole :meth:`MIC.compute` (which adds the measurement contract, the
estimator, the transaction and the output): what is left of issue 17's budget (2.5x the raw calls) once the stages
that any compiled tick needs have run.

``--friction`` adds MIC with the friction-cone QP as its internal-force solver (the friction demo's short run: two
Pandas, soft fingers, an impact): the median compute time of the two-phase compiled tick against the Python path.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pinocchio as pin

from controllers import MIC, ImpedanceGains, PostureTask
from mic_pin.core.arm import Arm
from mic_pin.core.control import Measurement
from mic_pin.core.estimation import VelocityDifferenceEstimator
from mic_pin.core.grasp import Grasp
from mic_pin.core.payload import Coordinates, Payload
from mic_pin.core.robots import Robot, load_robot
from mic_pin.core.trajectory import ExponentialApproach

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def build(
    n: int, seed: int = 0, jit: bool = True, filter_time_constant: float = 0.0, coordinates: Coordinates = "angular"
) -> tuple[MIC, Measurement, list[Robot]]:
    """An n-Panda MIC controller and one measurement at consistent grasps (the estimate filtered if asked) [s].

    ``coordinates``: the object orientation coordinates, ``"angular"`` or ``"euler"`` (roll-pitch-yaw).
    """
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
    gains = ImpedanceGains(
        M_des=np.diag([5.0, 5, 5, 0.5, 0.5, 0.5]),
        k_d=np.diag([200.0, 200, 200, 20, 20, 20]),
        k_p=np.diag([400.0, 400, 400, 40, 40, 40]),
    )
    goal = pin.SE3(pin.exp3(np.array([0.0, 0.0, 0.2])), centre + np.array([0.1, 0.0, 0.05]))
    ctl = MIC(
        arms,
        Payload.box(1.5, [0.2, 0.2, 0.2]),
        grasps,
        ExponentialApproach(obj, goal, 0.5),
        gains,
        estimator=VelocityDifferenceEstimator(filter_time_constant=filter_time_constant),
        posture=[PostureTask(q0=r.q0) for r in robots],
        coordinates=coordinates,
        jit=jit,
    )
    meas = Measurement(
        t=0.0,
        q=qs,
        v=vs,
        object_pose=obj,
        object_twist=0.05 * rng.normal(size=6),
        wrist_wrenches=[rng.normal(size=6) for _ in arms],
    )
    return ctl, meas, robots


def time_tick(ctl: MIC, meas: Measurement, repeats: int) -> np.ndarray:
    """Per-call wall times [us] of ctl.compute (a fresh run: the time stamp advances 1 ms per call from 0)."""
    ctl.reset()  # the clock rule: each block starts a new run at t = 0
    out = np.empty(repeats)
    pc = time.perf_counter_ns
    for k in range(repeats):
        meas.t = 1e-3 * k
        t0 = pc()
        ctl.compute(meas)
        out[k] = pc() - t0
    return out * 1e-3


def time_raw(robots: list[Robot], meas: Measurement, repeats: int) -> np.ndarray:
    """Per-tick wall times [us] of the Pinocchio calls alone, those the compiled :meth:`MIC.compute` makes.

    Per arm: computeAllTerms, the EE frame placement, Jacobian and classical acceleration, ``data.nle``, the
    sparse Cholesky and H^-1, the EE placement as a homogeneous matrix; per tick: ``exp3`` (the reference sample)
    and the object placement as a homogeneous matrix.
    """
    models = [r.model for r in robots]
    datas = [m.createData() for m in models]
    fids = [r.ee_frame_id for r in robots]
    pose = meas.object_pose
    x = np.array([0.1, -0.2, 0.3])
    out = np.empty(repeats)
    pc = time.perf_counter_ns
    for k in range(repeats):
        t0 = pc()
        pin.exp3(x)
        _ = pose.homogeneous
        for m, d, f, q, v in zip(models, datas, fids, meas.q, meas.v):
            pin.computeAllTerms(m, d, q, v)
            oMf = pin.updateFramePlacement(m, d, f)
            pin.getFrameJacobian(m, d, f, _LWA)
            _ = pin.getFrameClassicalAcceleration(m, d, f, _LWA).vector
            _ = d.nle
            pin.cholesky.decompose(m, d)
            pin.cholesky.computeMinv(m, d)
            _ = oMf.homogeneous
        out[k] = pc() - t0
    return out * 1e-3


def time_arms(ctl: MIC, meas: Measurement, repeats: int) -> np.ndarray:
    """Per-tick wall times [us] of the controller's Arm.update calls alone (mic_pin.core.arm, part of the tick)."""
    out = np.empty(repeats)
    pc = time.perf_counter_ns
    for k in range(repeats):
        t0 = pc()
        for a, q, v in zip(ctl.arms, meas.q, meas.v):
            a.update(q, v)
        out[k] = pc() - t0
    return out * 1e-3


#: the layouts timed: name -> the estimate's filter time constant [s] (each layout on the compiled path)
LAYOUTS: dict[str, float] = {
    "default": 0.0,  # the velocity-difference estimate, unfiltered
    "filtered": 0.005,  # the same, low-pass filtered
    "euler": 0.0,  # unfiltered, Euler (roll-pitch-yaw) object coordinates
}
#: the object coordinates of a layout (``"angular"`` unless named here)
LAYOUT_COORDINATES: dict[str, Coordinates] = {"euler": "euler"}
#: targets of issue 17: compiled tick / raw Pinocchio calls for two Pandas, worst deviation of the linear fit in n
RATIO_TARGET = 2.5
FIT_TARGET = 0.05


def time_layout(layout: str, ns: list[int], rounds: int, B: int) -> tuple[np.ndarray, np.ndarray]:
    """Interleaved rounds for one layout: (block medians (round, n, variant), per-round tick/raw ratios)."""
    tc = LAYOUTS[layout]
    coords: Coordinates = LAYOUT_COORDINATES.get(layout, "angular")
    setups = {n: build(n, filter_time_constant=tc, coordinates=coords) for n in ns}
    pys = {n: build(n, jit=False, filter_time_constant=tc, coordinates=coords)[0] for n in ns}
    for n in ns:
        if setups[n][0].backend != "numba":
            raise SystemExit(f"MIC is not on its compiled path for n={n}: {setups[n][0].backend_reason}")
    res = np.empty((rounds, len(ns), 5))  # round, n, variant (tick, lean, python, raw, arms)
    for n in ns:  # warm-up (compiles or loads the kernel)
        ctl, meas, robots = setups[n]
        time_tick(ctl, meas, 200)
        time_tick(pys[n], meas, 50)
    gc.disable()
    for r in range(rounds):
        for j, n in enumerate(ns):
            ctl, meas, robots = setups[n]
            ctl.diagnostics = True
            tick = float(np.median(time_tick(ctl, meas, B)))
            ctl.diagnostics = False
            lean = float(np.median(time_tick(ctl, meas, B)))
            ctl.diagnostics = True
            py = float(np.median(time_tick(pys[n], meas, max(B // 4, 20))))
            raw = float(np.median(time_raw(robots, meas, B)))
            arms = float(np.median(time_arms(ctl, meas, B)))
            res[r, j] = (tick, lean, py, raw, arms)
    gc.enable()
    return res, res[:, :, 0] / res[:, :, 3]


def report_layout(layout: str, ns: list[int], res: np.ndarray, ratio: np.ndarray) -> None:
    """Print one layout's table (medians, ratios beside the target) and the linear fits in n."""
    med = np.median(res, axis=0)
    ratio_lean = res[:, :, 1] / res[:, :, 3]
    tc = LAYOUTS[layout]
    coords: Coordinates = LAYOUT_COORDINATES.get(layout, "angular")
    print(
        f"layout {layout!r} ({f'estimate filtered, {tc:g} s' if tc else 'unfiltered estimate'}, {coords} "
        "coordinates): n Pandas [us]"
    )
    print(
        f"{'n':>3} {'tick':>8} {'lean':>8} {'python':>8} {'raw pin':>8} {'tick/raw':>9} {'target':>7} "
        f"{'lean/raw':>9} {'py/tick':>8} {'Arm.update':>11}"
    )
    for j, n in enumerate(ns):
        tick, lean, py, raw, arms = med[j]
        print(
            f"{n:>3} {tick:>8.1f} {lean:>8.1f} {py:>8.1f} {raw:>8.1f} {np.median(ratio[:, j]):>9.2f} "
            f"{'<=' + str(RATIO_TARGET):>7} {np.median(ratio_lean[:, j]):>9.2f} {py / tick:>8.1f} {arms:>11.1f}"
        )
    j2 = ns.index(2) if 2 in ns else 0
    lo, hi = res[:, j2].min(axis=0), res[:, j2].max(axis=0)
    tick, lean, py, raw = med[j2, 0], med[j2, 1], med[j2, 2], med[j2, 3]
    print(
        f"{ns[j2]} Pandas: tick {tick:.1f} us (rounds {lo[0]:.1f}-{hi[0]:.1f}), lean {lean:.1f} us "
        f"({lo[1]:.1f}-{hi[1]:.1f}), python path {py:.1f} us; raw Pinocchio calls {raw:.1f} us "
        f"({lo[3]:.1f}-{hi[3]:.1f}); ratio tick/raw {np.median(ratio[:, j2]):.2f} (rounds "
        f"{ratio[:, j2].min():.2f}-{ratio[:, j2].max():.2f}; target <= {RATIO_TARGET}), lean/raw "
        f"{np.median(ratio_lean[:, j2]):.2f} ({ratio_lean[:, j2].min():.2f}-{ratio_lean[:, j2].max():.2f})"
    )
    if len(ns) >= 2:
        x = np.array(ns, dtype=float)
        for k, name in ((0, "tick"), (1, "lean"), (3, "raw")):
            y = med[:, k]
            slope, icpt = np.polyfit(x, y, 1)
            dev = float(np.max(np.abs(y - (slope * x + icpt)) / y))
            r2 = 1.0 - float(np.sum((y - (slope * x + icpt)) ** 2) / np.sum((y - y.mean()) ** 2))
            print(
                f"linear fit {name}: {icpt:.1f} + {slope:.1f} n us (R^2 {r2:.4f}, worst deviation {100 * dev:.1f} %; "
                f"target <= {100 * FIT_TARGET:.0f} %)"
            )


def time_floor(rounds: int, B: int) -> None:
    """Print where a two-Panda compiled tick goes: cumulative stages against the raw Pinocchio calls (see --floor)."""
    from controllers import aot, fast_path, native

    ctl, meas, robots = build(2)
    ctl.warm_up()
    lay = ctl.kernel_layout
    x = np.zeros(lay.inputs.size)  # the kernel's buffers, this benchmark's own
    x_main = x[: lay.inputs["FILTER"].start]
    w = np.empty(lay.scratch.size)  # its scratch, with the object state (M's mass block set)
    fast_path.object_state(w, lay, ctl.object_model.M)
    n_out = lay.output.size
    H, tw, xdd = meas.object_pose.homogeneous, np.asarray(meas.object_twist, dtype=float), np.zeros(6)
    ref = fast_path.ReferenceSlot(x[lay.inputs["REF"]])
    ref.write(ctl.trajectory, 0.1)  # (the kernel stage's fixed reference)
    arms, q, v, ws = ctl.arms, meas.q, meas.v, list(meas.wrist_wrenches)
    cf, ci, tick_fn = lay.cf, lay.ci, aot.tick_functions().mic_tick  # (what the controller calls)

    def arm_updates() -> None:
        for a, qa, va in zip(arms, q, v):
            a.update(qa, va, check_finite=False)

    def packed() -> None:
        parts = list(ws)
        for a, qa, va in zip(arms, q, v):
            a.update(qa, va, check_finite=False)
            He, J, C, Hi, dJ, qq, vv = a.kinematics_fields
            parts += (He.ravel(), J.ravel(), C, Hi.ravel(), dJ, qq, vv)
        np.concatenate(parts, out=x_main)

    packer = native.ArmPacker(ctl.slots, lay.inputs, x, ctl.arm_packer.postures)  # the tick's own arm update
    cm = ctl.checker.check(meas)

    def native_packed() -> None:
        packer.pack(cm)

    def kernel() -> None:
        packer.pack(cm)
        tick_fn(H, tw, xdd, x, True, cf, ci, np.empty(n_out), w)

    def sampled() -> None:
        ref.write(ctl.trajectory, 0.1)
        packer.pack(cm)
        tick_fn(H, tw, xdd, x, True, cf, ci, np.empty(n_out), w)

    stages: dict[str, Any] = {"+ Arm.update": arm_updates, "+ pack": packed}
    if packer.backend == "native":
        stages["native update + pack"] = native_packed
    stages |= {"+ kernel": kernel, "+ sample": sampled}

    def block(fn: Any) -> float:
        pc, out = time.perf_counter_ns, np.empty(B)
        for k in range(B):
            t0 = pc()
            fn()
            out[k] = pc() - t0
        return float(np.median(out)) * 1e-3

    res = np.empty((rounds, len(stages) + 2))
    gc.disable()
    for r in range(rounds):
        raw = float(np.median(time_raw(robots, meas, B)))
        res[r] = [raw, *(block(fn) for fn in stages.values()), float(np.median(time_tick(ctl, meas, B)))]
    gc.enable()
    med = np.median(res, axis=0)
    ratio = np.median(res / res[:, :1], axis=0)
    print(f"two-Panda compiled MIC tick, cumulative stages [us] (median of {rounds} interleaved rounds of {B} calls);")
    print(
        f"  the tick's arm update: {packer.backend}"
        + (" (the stages from the kernel on use it)" if packer.backend == "native" else f" ({packer.reason})")
    )
    for name, m, rt in zip(["raw Pinocchio calls", *stages, "MIC.compute (the tick)"], med, ratio):
        print(f"  {name:<24} {m:8.1f} us  {rt:5.2f}x raw")
    budget = RATIO_TARGET * med[0]
    at_kernel = med[list(stages).index("+ kernel") + 1]
    print(
        f"  target: the tick <= {RATIO_TARGET}x raw = {budget:.1f} us; the stages up to the kernel on a fixed "
        f"reference take {at_kernel:.1f} us, leaving {budget - at_kernel:.1f} us for the reference, the measurement "
        f"contract, the estimator, the transaction and the output ({med[-1] - at_kernel:.1f} us today)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--block", type=int, default=300)
    ap.add_argument("--arms", type=str, default="1,2,4,8", help="comma-separated numbers of arms")
    ap.add_argument("--max-arms", type=int, default=None, help="time n = 1..N instead of --arms")
    ap.add_argument("--layouts", type=str, default=",".join(LAYOUTS), help=f"comma-separated, of {list(LAYOUTS)}")
    ap.add_argument("--plot", type=str, default=None, help="also write a figure of the first layout to this PNG path")
    ap.add_argument("--compile", action="store_true", help="also time the first tick, cold and warm cache")
    ap.add_argument("--compile-only", action="store_true", help="only time the first tick, cold and warm cache")
    ap.add_argument("--controllers", action="store_true", help="also time MIC, OIC and per-arm impedance (public API)")
    ap.add_argument("--controllers-only", action="store_true", help="only time MIC, OIC and per-arm impedance")
    ap.add_argument(
        "--kinds",
        type=str,
        default=",".join(CONTROLLER_KINDS),
        help=f"the controllers --controllers times, comma-separated, of {list(CONTROLLER_VARIANTS)}",
    )
    ap.add_argument("--example2", action="store_true", help="also time the paper's Example 2 controller (planar)")
    ap.add_argument("--example2-only", action="store_true", help="only time the paper's Example 2 controller")
    ap.add_argument("--floor", action="store_true", help="also split the two-Panda tick into cumulative stages")
    ap.add_argument("--floor-only", action="store_true", help="only split the two-Panda tick into cumulative stages")
    ap.add_argument(
        "--friction",
        action="store_true",
        help="also time MIC with the friction-cone QP (two-phase compiled tick vs the Python path)",
    )
    args = ap.parse_args()
    kinds = tuple(args.kinds.split(","))
    unknown = [k for k in kinds if k not in CONTROLLER_VARIANTS]
    if unknown:
        ap.error(f"unknown --kinds {unknown}; valid: {list(CONTROLLER_VARIANTS)}")
    if args.compile_only:
        time_compile()
        return
    if args.controllers_only:
        time_controllers(args.rounds, args.block, kinds)
        return
    if args.example2_only:
        time_example2(args.rounds, args.block)
        return
    if args.floor_only:
        time_floor(args.rounds, args.block)
        return
    ns = list(range(1, args.max_arms + 1)) if args.max_arms else [int(k) for k in args.arms.split(",")]
    B = args.block
    print(f"MIC control tick [us]: median over {args.rounds} interleaved rounds of {B}-call block medians")
    print(
        "'tick' compiled path with diagnostics, 'lean' without, 'python' MIC(jit=False), 'raw pin' the Pinocchio "
        "calls alone"
    )
    for i, layout in enumerate(args.layouts.split(",")):
        res, ratio = time_layout(layout, ns, args.rounds, B)
        report_layout(layout, ns, res, ratio)
        if args.plot and i == 0:
            plot(ns, np.median(res, axis=0), np.median(ratio, axis=0), args.plot)
            print(f"wrote {args.plot}")
    if args.controllers:
        time_controllers(args.rounds, args.block, kinds)
    if args.example2:
        time_example2(args.rounds, args.block)
    if args.floor:
        time_floor(args.rounds, args.block)
    if args.friction:
        time_friction(max(args.rounds // 5, 2))
    if args.compile:
        time_compile()


#: issue 17's target for Example 2's planar arms: compiled tick / raw Pinocchio calls
EXAMPLE2_TARGET = 3.0


def time_example2(rounds: int, B: int) -> None:
    """The paper's Example 2 controller at its initial state: compiled tick, Python path and raw Pinocchio calls
    [us] in interleaved rounds, and the ratio tick/raw beside :data:`EXAMPLE2_TARGET`."""
    from mic_pin.apps.paper import example2
    from mic_pin.scenarios.scenes import example2_scene

    st = example2.Example2Settings()
    setup = example2_scene(rcc_stiffness=st.rcc_stiffness, rcc_damping=st.rcc_damping, cutoff=None)
    rng = np.random.default_rng(0)
    s0 = setup.state
    meas = Measurement(
        t=0.0,
        q=[np.array(q, dtype=float) for q in s0.q],
        v=[0.1 * rng.normal(size=len(v)) for v in s0.v],
        object_pose=s0.object_pose,
        object_twist=0.05 * rng.normal(size=6) * np.array([1.0, 1.0, 0.0, 0.0, 0.0, 1.0]),
        wrist_wrenches=[rng.normal(size=6) * np.array([1.0, 1.0, 0.0, 0.0, 0.0, 1.0]) for _ in s0.q],
    )
    old = os.environ.get("MIC_PIN_JIT")
    fast = example2._controller(setup, st)
    os.environ["MIC_PIN_JIT"] = "0"
    try:
        py = example2._controller(setup, st)
    finally:
        if old is None:
            del os.environ["MIC_PIN_JIT"]
        else:
            os.environ["MIC_PIN_JIT"] = old
    if fast.backend != "numba":
        raise SystemExit(f"Example 2's MIC is not on its compiled path: {fast.backend_reason}")
    robots = list(setup.scene.robots)
    time_tick(fast, meas, 200)  # warm-up (compiles or loads the kernel)
    time_tick(py, meas, 50)
    res = np.empty((rounds, 3))
    gc.disable()
    for r in range(rounds):
        res[r, 0] = float(np.median(time_tick(fast, meas, B)))
        res[r, 1] = float(np.median(time_tick(py, meas, max(B // 4, 20))))
        res[r, 2] = float(np.median(time_raw(robots, meas, B)))
    gc.enable()
    med = np.median(res, axis=0)
    ratio = res[:, 0] / res[:, 2]
    print(f"Example 2 (two planar arms, planar_position tasks, planar object): median over {rounds} rounds [us]")
    print(f"{'tick':>8} {'python':>8} {'raw pin':>8} {'tick/raw':>9} {'(rounds)':>13} {'target':>7} {'py/tick':>8}")
    print(
        f"{med[0]:>8.1f} {med[1]:>8.1f} {med[2]:>8.1f} {np.median(ratio):>9.2f} "
        f"{f'{ratio.min():.2f}-{ratio.max():.2f}':>13} {'<=' + str(EXAMPLE2_TARGET):>7} {med[1] / med[0]:>8.1f}"
    )


#: the first tick in a fresh process: prints [wall, cpu] [s] of loading the compiled ticks (controllers.aot) and the
#: first MIC.compute (numba already imported), and the build the controller got ("aot" or "jit")
_FIRST_TICK = """
import json, sys, time
sys.path.insert(0, sys.argv[2])
from bench_mic import build
from controllers import aot
w0, c0 = time.perf_counter(), time.process_time()
aot.tick_functions()
w1, c1 = time.perf_counter() - w0, time.process_time() - c0
ctl, meas, _ = build(int(sys.argv[1]))
w0, c0 = time.perf_counter(), time.process_time()
ctl.compute(meas)
print(json.dumps([w1 + time.perf_counter() - w0, c1 + time.process_time() - c0, ctl.kernel_build]))
"""


def _first_tick(n: int, cache: str, build: str = "jit") -> subprocess.Popen[str]:
    """Start a process that times its first compiled tick for n arms with numba's cache in ``cache``, on the
    ahead-of-time ticks (``build="aot"``) or numba's just-in-time ones (``"jit"``)."""
    drop = ("NUMBA_CACHE_DIR", "NUMBA_DISABLE_JIT", "NUMBA_BOUNDSCHECK", "MIC_PIN_JIT", "MIC_PIN_AOT")
    env = {k: v for k, v in os.environ.items() if k not in drop}
    env["MIC_PIN_CACHE_DIR"] = cache
    if build == "jit":
        env["MIC_PIN_AOT"] = "0"
    here = os.path.dirname(os.path.abspath(__file__))
    cmd = [sys.executable, "-c", _FIRST_TICK, str(n), here]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, text=True)


def _result(proc: subprocess.Popen[str], build: str = "jit") -> tuple[float, float]:
    out, _ = proc.communicate()
    if proc.returncode != 0:
        raise SystemExit(f"first-tick process failed ({proc.returncode})")
    wall, cpu, got = json.loads(out.strip().splitlines()[-1])
    if got != build:
        raise SystemExit(f"the first-tick process ran the {got!r} ticks, not {build!r} (see controllers.aot)")
    return float(wall), float(cpu)


def time_compile(ns: tuple[int, ...] = (1, 2, 4, 8)) -> None:
    """First compiled tick [s] per n in fresh processes: the ahead-of-time ticks, then numba's just-in-time ones with
    a cold and a warm cache; then concurrent cold just-in-time workers."""
    print("first compiled tick [s] in a fresh process (wall / CPU), numba cache in a fresh MIC_PIN_CACHE_DIR:")
    print("ahead of time (the installed controllers/_aot_kernels_*, the default), just in time (MIC_PIN_AOT=0)")
    print(
        f"{'n':>3} {'AOT wall':>9} {'AOT CPU':>8} {'JIT cold wall':>14} {'cold CPU':>9} {'JIT warm wall':>14} "
        f"{'warm CPU':>9}   (targets: first tick <= 5 s, warm <= 0.5 s)"
    )
    for n in ns:
        with tempfile.TemporaryDirectory(prefix="mic-pin-cache-") as d:
            aw, ac = _result(_first_tick(n, d, "aot"), "aot")
        with tempfile.TemporaryDirectory(prefix="mic-pin-cache-") as d:
            cw, cc = _result(_first_tick(n, d))
            ww, wc = _result(_first_tick(n, d))
        print(f"{n:>3} {aw:>9.3f} {ac:>8.3f} {cw:>14.2f} {cc:>9.2f} {ww:>14.2f} {wc:>9.2f}")
    with tempfile.TemporaryDirectory(prefix="mic-pin-cache-") as d:
        procs = [_first_tick(2, d), _first_tick(4, d)]
        both = [_result(p) for p in procs]
        after = _result(_first_tick(8, d))
    print(
        "just in time, two cold processes at once on one cache directory (n = 2, 4): "
        + ", ".join(f"{w:.2f} s wall / {c:.2f} s CPU" for w, c in both)
        + f"; then a warm one (n = 8): {after[0]:.2f} s wall / {after[1]:.2f} s CPU"
    )


#: the controller kinds timed by ``--controllers`` (CooperativeTask.make_controller's kinds)
CONTROLLER_KINDS = ("mic", "oic", "impedance")
#: the controllers ``--controllers`` times: name -> (kind, more make_controller arguments); ``--kinds`` picks some
CONTROLLER_VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    **{kind: (kind, {}) for kind in CONTROLLER_KINDS},
    "mic-euler": ("mic", {"coordinates": "euler"}),  # Euler (roll-pitch-yaw) object coordinates
    "oic-euler": ("oic", {"coordinates": "euler"}),
}


def time_controllers(rounds: int, B: int, kinds: tuple[str, ...] = CONTROLLER_KINDS) -> None:
    """Controllers through the public API on the two-Panda wall task, compiled and Python paths, beside the raw
    Pinocchio calls, in interleaved rounds; prints medians [us] and ratios beside the target.

    ``kinds``: names of :data:`CONTROLLER_VARIANTS` (every controller kind by default; ``oic-euler``, say, for OIC
    in Euler object coordinates)."""
    from mic_pin.scenarios import two_panda_wall_task

    task = two_panda_wall_task()
    st = task.initial_state
    rng = np.random.default_rng(0)
    meas = Measurement(
        t=0.0,
        q=[np.array(q, dtype=float) for q in st.q],
        v=[0.1 * rng.normal(size=len(v)) for v in st.v],
        object_pose=st.object_pose,
        object_twist=0.05 * rng.normal(size=6),
        wrist_wrenches=[rng.normal(size=6) for _ in st.q],
    )
    ctls: dict[tuple[str, str], Any] = {}
    variants = ["compiled", "compiled, Python arms", "python"]
    for kind in kinds:
        base, extra = CONTROLLER_VARIANTS[kind]
        for variant in variants:
            with _native_off(variant == "compiled, Python arms"):
                ctl: Any = task.make_controller(base, jit=variant != "python", **extra)
            if variant != "python" and ctl.backend != "numba":
                raise SystemExit(f"{kind} is not on its compiled path: {ctl.backend_reason}")
            if variant == "compiled" and ctl.arm_update != "native":
                print(f"{kind}: the compiled tick updates the arms in Python ({ctl.arm_update_reason})")
            elif variant == "compiled, Python arms" and ctls[(kind, "compiled")].arm_update != "native":
                continue  # (the same as "compiled")
            ctls[(kind, variant)] = ctl
            time_tick(ctl, meas, 200 if variant != "python" else 50)  # warm-up (compiles or loads the kernels)
    robots = list(task.scene.robots)
    names = [f"{k} {v}" for k, v in ctls]
    res = np.empty((rounds, len(ctls) + 1))
    gc.disable()
    for r in range(rounds):
        for c, ((_, variant), ctl) in enumerate(ctls.items()):
            res[r, c] = float(np.median(time_tick(ctl, meas, B if variant != "python" else max(B // 4, 20))))
        res[r, -1] = float(np.median(time_raw(robots, meas, B)))
    gc.enable()
    med = np.median(res, axis=0)
    raw = med[-1]
    print(
        f"every controller, two Pandas (two_panda_wall_task, make_controller defaults) [us]: median over {rounds} "
        f"interleaved rounds of {B}-call block medians; raw Pinocchio calls {raw:.1f} us "
        f"(rounds {res[:, -1].min():.1f}-{res[:, -1].max():.1f})"
    )
    print(f"{'controller':<32} {'tick':>8} {'tick/raw':>9} {'rounds':>12} {'target':>7}")
    for c, name in enumerate(names):
        ratio = res[:, c] / res[:, -1]
        target = f"<={RATIO_TARGET}" if name.endswith("compiled") else ""
        print(
            f"{name:<32} {med[c]:>8.1f} {np.median(ratio):>9.2f} {f'{ratio.min():.2f}-{ratio.max():.2f}':>12} "
            f"{target:>7}"
        )


@contextlib.contextmanager
def _native_off(off: bool) -> Iterator[None]:
    """Build controllers with the Python arm update (``MIC_PIN_NATIVE=0``, :mod:`controllers.native`) when ``off``."""
    old = os.environ.get("MIC_PIN_NATIVE")
    if off:
        os.environ["MIC_PIN_NATIVE"] = "0"
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("MIC_PIN_NATIVE", None)
        else:
            os.environ["MIC_PIN_NATIVE"] = old


class _Timed:
    """A controller wrapper that records the wall time of every compute call [ns]."""

    def __init__(self, ctl: MIC) -> None:
        self.ctl = ctl
        self.ns: list[int] = []

    def reset(self) -> None:
        self.ctl.reset()

    def compute(self, meas: Measurement) -> object:
        t0 = time.perf_counter_ns()
        out = self.ctl.compute(meas)
        self.ns.append(time.perf_counter_ns() - t0)
        return out


def time_friction(runs: int) -> None:
    """MIC with the friction-cone QP on the friction demo's short run (two Pandas, soft fingers, an impact): the
    median compute time over the run's ticks, compiled two-phase tick against the Python path, alternating runs."""
    from mic_pin.apps.friction_demo import FrictionDemoSettings, friction_contacts, friction_task
    from mic_pin.internal_forces import FrictionQPSolver
    from mic_pin.scenarios import run_task

    settings = FrictionDemoSettings.fast()
    task = friction_task(settings)
    contacts = friction_contacts(settings)
    med: dict[bool, list[float]] = {True: [], False: []}
    for _ in range(runs):
        for jit in (True, False):
            solver = FrictionQPSolver(contacts, squeeze=settings.squeeze, solver=settings.solver)
            ctl = task.make_controller("mic", internal_force_solver=solver, jit=jit)
            assert isinstance(ctl, MIC)
            ctl.warm_up()
            timed = _Timed(ctl)
            run_task(
                task,
                timed,  # type: ignore[arg-type]
                dt=settings.dt,
                integrator=settings.integrator,  # type: ignore[arg-type]
                progress=False,
            )
            med[jit].append(float(np.median(timed.ns[5:])) * 1e-3)
    c, p = float(np.median(med[True])), float(np.median(med[False]))
    print(
        f"MIC + friction-cone QP (friction demo, {len(timed.ns)} ticks, median of {runs} runs): compiled "
        f"two-phase tick {c:.1f} us, Python path {p:.1f} us, ratio {p / c:.2f}"
    )


def plot(ns: list[int], med: np.ndarray, ratio: np.ndarray, path: str) -> None:
    """Tick cost against n (compiled, Python path, raw Pinocchio) and the ratio compiled tick / raw calls."""
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(9.0, 3.4), constrained_layout=True)
    x = np.array(ns)
    ax.plot(x, med[:, 2], "s-", color="0.55", label="Python path (jit=False)")
    ax.plot(x, med[:, 0], "o-", color="C0", label="compiled tick (default)")
    ax.plot(x, med[:, 3], "^--", color="C2", label="its raw Pinocchio calls")
    ax.set_xlabel("number of Panda arms n")
    ax.set_ylabel("median cost of one MIC tick [us]")
    ax.set_ylim(bottom=0.0)
    ax.legend(fontsize=8)
    bx.plot(x, ratio, "o-", color="C0")
    bx.set_xlabel("number of Panda arms n")
    bx.set_ylabel("compiled tick / raw Pinocchio calls")
    bx.set_ylim(0.0, max(4.5, float(ratio.max()) * 1.1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
