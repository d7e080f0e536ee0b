"""The ``mic-pin`` command line.

Subcommands (each writes PNG figures, ``metrics.json`` and, where there is motion, ``replay.html`` into ``--out``):

- ``mic-pin paper example1 --kp 100 --out DIR``: the paper's linear MIC-vs-OIC benchmark (Figs. 5-6).
- ``mic-pin paper rootlocus --out DIR``: root loci over the object stiffness k2 (Fig. 4) and stability verdicts.
- ``mic-pin paper example2 --out DIR``: two planar arms with an RCC hitting an obstacle (Fig. 8).
- ``mic-pin demo --out DIR``: two Pandas carry a box into a wall under MIC, OIC and per-arm impedance.
- ``mic-pin bench NAME``: run a benchmark script from ``benchmarks/`` (arm, plant, mic, qp).

Each subcommand's implementation is imported only when it runs, so ``mic-pin --help`` is fast.
"""

from __future__ import annotations

import argparse
import importlib
import json
import runpy
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["main"]

# subcommand -> (module, function); the function takes the parsed argparse.Namespace and returns metrics.
_RUNNERS: dict[str, tuple[str, str]] = {
    "example1": ("mic_pin.paper.example1", "run_cli"),
    "rootlocus": ("mic_pin.paper.rootlocus", "run_cli"),
    "example2": ("mic_pin.paper.example2", "run_cli"),
    "demo": ("mic_pin.demo", "run_cli"),
}
BENCHMARKS = ("arm", "plant", "mic", "qp")


def _add_common(p: argparse.ArgumentParser, default_out: str) -> None:
    p.add_argument("--out", type=Path, default=Path(default_out), help=f"output folder (default: {default_out})")
    p.add_argument("--fast", action="store_true", help="shorter run for smoke tests (figures still written)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``mic-pin``."""
    parser = argparse.ArgumentParser(
        prog="mic-pin",
        description="Multiple Impedance Control for cooperative manipulation on Pinocchio: reproduce the paper's "
        "examples, run the two-Panda demo, run benchmarks.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    paper = sub.add_parser("paper", help="reproduce the examples of Moosavian & Papadopoulos",
                           description="Reproduce the paper's examples; each writes figures and metrics.json.")
    psub = paper.add_subparsers(dest="example", required=True, metavar="EXAMPLE")
    e1 = psub.add_parser(
        "example1",
        help="linear 3-mass benchmark, MIC vs OIC (Figs. 5, 6)",
        description="Simulate the paper's Example 1 (three-mass chain, Butterworth actuator, +-80 N saturation, "
        "obstacle at 0.7 m) for 10 s under MIC and OIC; write fig_example1.png and metrics.json.",
    )
    e1.add_argument("--kp", type=float, default=100.0, help="stiffness gain k_p [N/m] (paper: 100 and 1000)")
    _add_common(e1, "out/example1")
    rl = psub.add_parser(
        "rootlocus",
        help="root loci over the object stiffness k2 (Fig. 4)",
        description="Closed-loop poles of MIC and OIC, free and in contact, for b2 = 100 and b2 = 0, over "
        "k2 in [1e2, 1e6]; sums of roots against (33)-(34); controllability determinant against (30).",
    )
    _add_common(rl, "out/rootlocus")
    e2 = psub.add_parser(
        "example2",
        help="two planar 2R arms with an RCC hitting an obstacle (Fig. 8)",
        description="Simulate the paper's Example 2 for 15 s under MIC with Appendix-A contact-force estimation; "
        "write Fig. 8-style figures, metrics.json and replay.html.",
    )
    _add_common(e2, "out/example2")

    demo = sub.add_parser(
        "demo",
        help="two Pandas carry a box into a wall: MIC vs OIC vs per-arm impedance",
        description="The main job: two Franka Pandas with rigid grasps carry a box into a wall under MIC, OIC and "
        "per-arm impedance control; writes figures, metrics.json and replay.html.",
    )
    _add_common(demo, "out/demo")

    bench = sub.add_parser("bench", help="run a benchmark script from benchmarks/",
                           description="Run one of the benchmark scripts; each prints medians and ratios.")
    bench.add_argument("name", choices=BENCHMARKS, help="which benchmark")
    return parser


def _run_benchmark(name: str) -> int:
    root = Path(__file__).resolve().parent.parent / "benchmarks"
    script = root / f"bench_{name}.py"
    if not script.is_file():
        print(f"benchmark script not found: {script}", file=sys.stderr)
        return 2
    runpy.run_path(str(script), run_name="__main__")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``mic-pin``; returns the process exit code."""
    args = build_parser().parse_args(argv)
    if args.command == "bench":
        return _run_benchmark(args.name)
    key = args.example if args.command == "paper" else args.command
    module_name, func_name = _RUNNERS[key]
    func = getattr(importlib.import_module(module_name), func_name)
    args.out.mkdir(parents=True, exist_ok=True)
    metrics: Any = func(args)
    if metrics is not None:
        print(json.dumps(metrics, indent=2, default=float)[:4000])
    print(f"wrote {args.out}/")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
