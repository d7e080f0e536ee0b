"""``mic-pin sweep SWEEP.toml --out DIR``: run (or resume) a sweep file and report what it did."""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path
from typing import Any

from mic_pin.exceptions import MicPinError
from mic_pin.studies import run_sweep

__all__ = ["run_cli"]


def run_cli(args: argparse.Namespace) -> dict[str, Any]:
    """Entry point of ``mic-pin sweep``: ``args.sweep``, ``args.out``, ``args.scheduler``, ``args.workers``.

    Returns:
        Counts (runs done now, skipped as already done, failed) and the wall time [s].

    Raises:
        MicPinError: the ``studies`` extra (dask.distributed, pandas, pyarrow) is not installed.
    """
    needed = ("pandas", "pyarrow") if args.serial else ("distributed", "pandas", "pyarrow")
    missing = [m for m in needed if importlib.util.find_spec(m) is None]
    if missing:
        raise MicPinError(
            f"mic-pin sweep needs {', '.join(missing)}: pip install 'mic-pin[studies]' (dask[distributed], pandas, "
            "pyarrow)"
        )
    res = run_sweep(
        args.sweep,
        Path(args.out),
        scheduler=args.scheduler,
        workers=args.workers,
        serial=args.serial,
        progress=not args.no_progress,
    )
    counts = res.table["status"].value_counts().to_dict() if len(res.table) else {}
    return {
        "runs": len(res.table),
        "ran": res.ran,
        "skipped": res.skipped,
        "status": {str(k): int(v) for k, v in counts.items()},
        "wall_time": res.wall_time,
    }
