"""The ``mic-pin`` command line.

Subcommands (each writes PNG figures and ``metrics.json`` into ``--out``, all but ``rootlocus`` also ``replay.html``;
``mic-pin COMMAND --help`` lists the files):

- ``mic-pin paper example1 --kp 100 --out DIR``: the paper's linear MIC-vs-OIC benchmark (Figs. 5-6).
- ``mic-pin paper rootlocus --out DIR``: root loci over the object stiffness k2 (Fig. 4) and stability verdicts.
- ``mic-pin paper example2 --out DIR``: two planar arms with an RCC hitting an obstacle (Fig. 8).
- ``mic-pin demo --out DIR``: two Pandas carry a box into a wall under MIC, OIC and per-arm impedance.
- ``mic-pin friction --out DIR``: two Pandas hold a box by friction; MIC with the internal-force QP vs min-norm.
- ``mic-pin run TASK.toml --out DIR``: run a task file (or a shipped task: two_panda_wall, three_panda_wall,
  two_panda_compliant_wall).
- ``mic-pin sweep SWEEP.toml --out DIR``: a parameter sweep / Monte-Carlo study of a task file on Dask (a local
  cluster on this machine's cores by default, ``--scheduler ADDRESS`` for a running one); resumable.
- ``mic-pin stiffness --out DIR``: the stability map of MIC and OIC against stiff walls (stiffness x damping x
  estimator).
- ``mic-pin bench NAME [ARGS...]``: run a benchmark script (arm, plant, mic, qp, viz, sweep, loop, mujoco; the
  source tree's ``benchmarks/``, shipped in the wheel as ``mic_pin/benchmarks/``); the remaining arguments go to
  the script.

Each subcommand's implementation is imported only when it runs, so ``mic-pin --help`` is fast. A library error
(:class:`mic_pin.exceptions.MicPinError`) is reported as one line on stderr with exit code 1; bad arguments (an
unknown option, a non-positive ``--kp``, an ``--out`` that is a file, a missing benchmark name) exit with code 2
and the usage of the subcommand they were given to.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import runpy
import sys
import textwrap
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["BENCHMARKS", "FILES", "benchmark_script", "build_parser", "main"]

# subcommand -> (module, function); the function takes the parsed argparse.Namespace and returns metrics.
_RUNNERS: dict[str, tuple[str, str]] = {
    "example1": ("mic_pin.apps.paper.example1", "run_cli"),
    "rootlocus": ("mic_pin.apps.paper.rootlocus", "run_cli"),
    "example2": ("mic_pin.apps.paper.example2", "run_cli"),
    "demo": ("mic_pin.apps.demo", "run_cli"),
    "friction": ("mic_pin.apps.friction_demo", "run_cli"),
    "run": ("mic_pin.apps.run_file", "run_cli"),
    "sweep": ("mic_pin.apps.sweep_cli", "run_cli"),
    "stiffness": ("mic_pin.apps.stiffness", "run_cli"),
}

#: What each subcommand writes into ``--out`` (file name -> what it holds); shown by ``--help``.
FILES: dict[str, dict[str, str]] = {
    "example1": {
        "fig_example1.png": "object error e3, applied force F1 and contact force f_c; MIC left, OIC right",
        "metrics.json": "per law: t_contact [s], limit_cycle, e3_amplitude_last_2s [m], "
        "contact_force_mean_last_2s [N], peak_applied_force [N]",
        "convergence.json": "step-halving check and limit-cycle numbers (not with --fast)",
        "replay.html": "offline Meshcat replay of both chains (MIC front, OIC back) with contact-force bars",
    },
    "rootlocus": {
        "fig_rootlocus_b2_100.png": "root loci of MIC and OIC, free and in contact, damped object (b2 = 100)",
        "fig_rootlocus_b2_0.png": "the same for an undamped object (b2 = 0)",
        "metrics.json": "sums of roots, unstable k2 intervals, controllability determinant vs (30)",
        "verdicts.json": "stability at the nominal k2 from eigenvalues and Routh-Hurwitz",
    },
    "example2": {
        "fig8.png": "Fig. 8: object errors, joint torques, contact force and its estimate",
        "fig8_zoom.png": "the same around the impact",
        "metrics.json": "contact time, steady force vs -k_p e_x, estimation errors (A.3, A.4), saturation",
        "replay.html": "offline Meshcat replay (open in a browser; no server needed)",
    },
    "stiffness": {
        "fig_stability_map.png": "per controller and estimator: wall stiffness x damping, settled or chattering",
        "stability_map.md": "the boundary sentences and the table of every run",
        "stability_map.csv": "the same table",
        "metrics.json": "the boundary sentences and every run's verdict",
    },
    "demo": {
        "fig_object_error.png": "object position error of MIC, OIC and per-arm impedance",
        "fig_contact_force.png": "normal contact force against the impedance's prediction",
        "fig_internal_force.png": "internal (squeezing) force",
        "fig_ee_error.png": "end-effector position errors",
        "fig_mismatch.png": "MIC and OIC with a wrong object mass (not with --fast)",
        "fig_three_panda.png": "the same comparison on three Pandas (not with --fast)",
        "fig_compliant_wrist.png": "MIC vs OIC vs per-arm impedance through compliant wrists (not with --fast)",
        "metrics.json": "per controller: errors, contact and internal forces, stability, wall time",
        "report.md": "the metrics as Markdown tables",
        "replay.html": "offline Meshcat replay of the MIC run with the wall and force arrows",
    },
    "friction": {
        "fig_friction_margins.png": "friction margins and normal forces of both hands, MIC with the QP vs min-norm",
        "metrics.json": "per variant: min friction margin per contact [N], QP found/fallback counts, solve times",
        "replay.html": "offline Meshcat replay of the QP run with the wall and force arrows",
    },
    "run": {
        "fig_tracking.png": "object and EE position errors",
        "fig_forces.png": "normal contact force (and its impedance prediction), internal force and moment",
        "metrics.json": "the task, controller and simulation settings, gains and the run's metrics",
        "report.md": "the metrics as a Markdown table",
        "replay.html": "offline Meshcat replay (with the wall and force arrows when the task has a wall)",
    },
    "sweep": {
        "runs.jsonl": "the journal: one JSON row per finished run, appended as runs finish (a rerun resumes from it)",
        "results.parquet": "one row per run: parameters, metrics, seed, version, status (ok/diverged/error), reason",
        "results.csv": "the same table as CSV",
        "fig_<parameter>.png": "each plotted metric against each swept parameter",
        "fig_stability_map.png": "stable / not stable / failed over two parameters (with two or more parameters)",
    },
}

BENCHMARKS: dict[str, str] = {
    "arm": "one Arm.update (all task-space terms) vs the raw Pinocchio calls",
    "plant": "physics steps per second and real-time factor of the simulator",
    "mic": "one MIC control tick for n = 1..8 arms vs its raw Pinocchio calls",
    "qp": "internal-force QP: plain qpsolvers vs the persistent warm-started OSQP path",
    "viz": "replay.html export time and page size",
    "sweep": "sweep throughput: serial vs a local Dask cluster; per-run and per-task overheads",
    "loop": "deployment loop at 1 kHz: latency, wake-up jitter and deadline misses (mic_pin.deploy)",
    "mujoco": "the MuJoCo plant vs mic-pin's: agreement and run time on the two-Panda task",
}


def _epilog(command: str) -> str:
    width = max(len(f) for f in FILES[command])
    lines = [f"  {name:<{width}}  {what}" for name, what in FILES[command].items()]
    return (
        "writes into --out:\n"
        + "\n".join(lines)
        + "\nA progress bar shows on stderr while it runs (--no-progress hides it)."
    )


def _positive_float(text: str) -> float:
    """An argparse type: a finite number > 0 (argparse reports the error with the subcommand's usage)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def _positive_int(text: str) -> int:
    """An argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text}")
    return value


def _out_folder(text: str) -> Path:
    """An argparse type: an output folder, existing or not, but not an existing file."""
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{path} exists and is not a folder")
    return path


def _add_common(p: argparse.ArgumentParser, default_out: str, command: str) -> None:
    p.add_argument("--out", type=_out_folder, default=Path(default_out), help=f"output folder (default: {default_out})")
    written = [name for name, what in FILES[command].items() if "not with --fast" not in what]
    p.add_argument(
        "--fast",
        action="store_true",
        help=f"shorter run for smoke tests (still writes {', '.join(written)})",
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def _sub(sub: Any, name: str, help_text: str, description: str, files_key: str) -> argparse.ArgumentParser:
    parser: argparse.ArgumentParser = sub.add_parser(
        name,
        help=help_text,
        description=textwrap.fill(description, 100),
        epilog=_epilog(files_key),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    return parser


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``mic-pin``."""
    return _build_parsers()[()]


def _build_parsers() -> dict[tuple[str, ...], argparse.ArgumentParser]:
    """Every parser of ``mic-pin``, keyed by its command path (``()`` the top level, ``("paper", "example1")``)."""
    parser = argparse.ArgumentParser(
        prog="mic-pin",
        description="Multiple Impedance Control for cooperative manipulation on Pinocchio: reproduce the paper's "
        "examples, run the two-Panda demo, run benchmarks. Each run writes figures (PNG) and metrics.json into "
        "--out, all but 'paper rootlocus' also replay.html.",
        epilog="Run 'mic-pin COMMAND --help' for the files each command writes.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    paper = sub.add_parser(
        "paper",
        help="reproduce the examples of Moosavian & Papadopoulos",
        description="Reproduce the paper's examples; each writes figures and metrics.json (example1 and example2 "
        "also replay.html).",
    )
    psub = paper.add_subparsers(dest="example", required=True, metavar="EXAMPLE")
    e1 = _sub(
        psub,
        "example1",
        "linear 3-mass benchmark, MIC vs OIC (Figs. 5, 6)",
        "Simulate the paper's Example 1 (three-mass chain, Butterworth actuator, +-80 N limit, obstacle at "
        "0.7 m) for 10 s under MIC and OIC (RK4, 1e-4 s; --fast: 5e-4 s).",
        "example1",
    )
    e1.add_argument(
        "--kp", type=_positive_float, default=100.0, help="stiffness gain k_p [N/m], > 0 (paper: 100 and 1000)"
    )
    _add_common(e1, "out/example1", "example1")
    rl = _sub(
        psub,
        "rootlocus",
        "root loci over the object stiffness k2 (Fig. 4)",
        "Closed-loop poles of MIC and OIC, free and in contact, for b2 = 100 and b2 = 0, over k2 in "
        "[1e2, 1e6] N/m; sums of roots against (33)-(34); controllability determinant against (30).",
        "rootlocus",
    )
    _add_common(rl, "out/rootlocus", "rootlocus")
    e2 = _sub(
        psub,
        "example2",
        "two planar 2R arms with an RCC hitting an obstacle (Fig. 8)",
        "Simulate the paper's Example 2 for 15 s under MIC with Appendix-A contact-force estimation, (A.3) "
        "and (A.4) (--fast: 3 s at a 5e-4 s step).",
        "example2",
    )
    _add_common(e2, "out/example2", "example2")

    demo = _sub(
        sub,
        "demo",
        "two Pandas carry a box into a wall: MIC vs OIC vs per-arm impedance",
        "The main job: two Franka Pandas with rigid grasps carry a box into a wall under MIC, OIC and "
        "per-arm impedance; then a model-mismatch study and three Pandas (--fast: the two-Panda "
        "comparison only, 0.8 s).",
        "demo",
    )
    _add_common(demo, "out/demo", "demo")

    fr = _sub(
        sub,
        "friction",
        "internal forces: two Pandas hold a box by friction, MIC with the QP vs min-norm",
        "Two Pandas hold a box by soft-finger friction contacts and carry it into a wall; MIC with the "
        "internal-force QP (friction cones, squeeze) against the paper's min-norm split; each contact's "
        "friction margin over time (--fast: 1.2 s).",
        "friction",
    )
    _add_common(fr, "out/friction", "friction")

    run = _sub(
        sub,
        "run",
        "run a task file (TOML): robots, payload, grasps, walls, reference, controller, simulation",
        "Load a task description (TOML; see mic_pin.scenarios.taskfile) or a shipped task (two_panda_wall, "
        "three_panda_wall, two_panda_compliant_wall), run it with its controller and simulation settings and "
        "write its report (--fast: at most 0.8 s, Euler).",
        "run",
    )
    run.add_argument("task", metavar="TASK", help="a .toml task file, or the name of a shipped task")
    _add_common(run, "out/run", "run")

    st = _sub(
        sub,
        "stiffness",
        "stability map: MIC vs OIC against stiff walls (stiffness x damping x estimator)",
        "Push the two-Panda box into penalty walls of 1e5-1e7 N/m (damping 50-2000 N s/m per contact point) "
        "under MIC and OIC with the raw, a 10 ms and the default low-passed contact-force estimate; each run "
        "is scored by TaskMetrics (settled, no chatter). --fast: 1e5 and 1e7 N/m, 200 N s/m, raw and default.",
        "stiffness",
    )
    _add_common(st, "out/stiffness", "stiffness")
    st.add_argument(
        "--control-period",
        type=_positive_float,
        action="append",
        metavar="SECONDS",
        help="controller period [s] (repeat for a control-rate axis; default 0.001)",
    )

    sw = _sub(
        sub,
        "sweep",
        "a parameter sweep or Monte-Carlo study of a task file, on Dask (resumable)",
        "Run every point of a sweep file (a task file, fixed overrides, a grid and/or seeded random draws over "
        "dotted keys; see mic_pin.studies.sweep) on a dask.distributed cluster: by default a local one with one "
        "worker process per core, or the scheduler at --scheduler. Each run is one row; a failed run is a row "
        "with its reason; rerunning with the same --out skips the rows already done.",
        "sweep",
    )
    sw.add_argument("sweep", metavar="SWEEP", help="the sweep file (.toml)")
    sw.add_argument("--out", type=_out_folder, default=Path("out/sweep"), help="output folder (default: out/sweep)")
    sw.add_argument("--scheduler", metavar="ADDRESS", help="address of a running dask scheduler (tcp://host:8786)")
    sw.add_argument("--workers", type=_positive_int, help="local worker processes (default: the machine's cores)")
    sw.add_argument("--serial", action="store_true", help="run in this process, one run after the other (no Dask)")
    sw.add_argument("--no-progress", action="store_true", help="hide the progress bar")

    width = max(map(len, BENCHMARKS))
    bench = sub.add_parser(
        "bench",
        usage="mic-pin bench [-h] NAME [ARGS ...]",
        help="run a benchmark script from benchmarks/",
        description=textwrap.fill(
            "Run one of the benchmark scripts (benchmarks/bench_NAME.py of the source tree, shipped in the "
            "wheel); each prints medians and ratios to stdout and writes no files. Arguments after "
            "NAME go to the script (e.g. 'mic-pin bench arm --reps 300'; 'mic-pin bench arm "
            "--help' shows them).",
            100,
        ),
        epilog="benchmarks:\n" + "\n".join(f"  {k:<{width}}  {v}" for k, v in BENCHMARKS.items()),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    # NAME is optional to argparse (so that a missing one is reported as such, not as "ARGS is required"); main()
    # refuses its absence with bench's usage.
    bench.add_argument("name", nargs="?", choices=list(BENCHMARKS), metavar="NAME", help="which benchmark")
    bench.add_argument("script_args", nargs=argparse.REMAINDER, metavar="ARGS", help="passed to the script")
    return {
        (): parser,
        ("paper",): paper,
        ("paper", "example1"): e1,
        ("paper", "rootlocus"): rl,
        ("paper", "example2"): e2,
        ("demo",): demo,
        ("friction",): fr,
        ("run",): run,
        ("sweep",): sw,
        ("stiffness",): st,
        ("bench",): bench,
    }


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    """Parse ``argv``; bad arguments exit with code 2 and the usage of the subcommand they were given to."""
    parsers = _build_parsers()
    args, extra = parsers[()].parse_known_args(argv)
    path = (args.command, args.example) if args.command == "paper" else (args.command,)
    if extra:
        parsers[path].error(f"unrecognized arguments: {' '.join(extra)}")
    if args.command == "bench" and args.name is None:
        parsers[path].error(f"a benchmark NAME is required, one of: {', '.join(BENCHMARKS)}")
    return args


def benchmark_script(name: str) -> Path:
    """Path of ``benchmarks/bench_<name>.py`` in the source tree (it may not exist in an installed wheel)."""
    package = Path(__file__).resolve().parents[1]
    shipped = package / "benchmarks"
    folder = shipped if shipped.is_dir() else package.parent / "benchmarks"
    return folder / f"bench_{name}.py"


def _run_benchmark(name: str, script_args: Sequence[str]) -> int:
    script = benchmark_script(name)
    if not script.is_file():
        print(
            f"mic-pin: error: benchmark script not found: {script} (benchmarks/ ships with the source tree)",
            file=sys.stderr,
        )
        return 2
    saved = sys.argv
    sys.argv = [str(script), *script_args]  # the scripts parse sys.argv
    try:
        runpy.run_path(str(script), run_name="__main__")
    except SystemExit as e:  # a script's own exit (e.g. its --help)
        code = e.code
        return code if isinstance(code, int) else (0 if code is None else 1)
    finally:
        sys.argv = saved
    return 0


def _print_metrics(metrics: Any, out: Path, limit: int = 4000) -> None:
    text = json.dumps(metrics, indent=2, default=float)
    if len(text) > limit:
        text = text[:limit].rsplit("\n", 1)[0] + f"\n  ... (all of it in {out / 'metrics.json'})"
    print(text)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``mic-pin``; returns the process exit code (0 ok, 1 library error, 2 bad arguments)."""
    args = _parse(argv)
    if args.command == "bench":
        return _run_benchmark(args.name, args.script_args)
    from mic_pin.exceptions import MicPinError

    key = args.example if args.command == "paper" else args.command
    out = Path(args.out)
    module_name, func_name = _RUNNERS[key]
    func = getattr(importlib.import_module(module_name), func_name)
    out.mkdir(parents=True, exist_ok=True)
    start = time.time()
    try:
        metrics: Any = func(args)
    except MicPinError as e:
        print(f"mic-pin: error: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    if metrics is not None:
        _print_metrics(metrics, out)
    written = sorted(p.name for p in out.iterdir() if p.is_file() and p.stat().st_mtime >= start - 1.0)
    print(f"wrote {out}/: {', '.join(written)}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
