"""Sweep throughput: serial (one process) vs a local dask.distributed cluster, and the engine's per-run overhead.

The sweep: the shipped two-Panda wall task under MIC, ``--runs`` points over the box mass, each ``--duration``
seconds of simulation (RK4, 1 ms). Measured:

- serial: :func:`mic_pin.studies.run_sweep` with ``serial=True`` (after one warm-up run in the process);
- local cluster: the same sweep on a ``LocalCluster`` of ``--workers`` processes (one thread each), started and
  warmed up (:class:`mic_pin.studies.plugin.WarmUp`) before the clock starts; its start-up time is printed apart;
- overheads: per run, what :func:`mic_pin.studies.run_point` spends beside the simulation (loading the robots,
  IK, building the controller, scoring the record: its ``elapsed`` minus the metrics' ``wall_time``), what the
  serial engine adds (journal, table), and the scheduler's per-task overhead (a ``client.map`` of a no-op over
  ``--noop`` tasks).

Runs are independent, so throughput grows with the workers until the per-task overhead (plus the journal write
in the client) is comparable to a run. Usage::

    python benchmarks/bench_sweep.py                   # 8 runs of 0.5 s, workers = cores
    python benchmarks/bench_sweep.py --runs 16 --workers 2 --duration 1.0
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

from mic_pin.scenarios.taskfile import shipped_task_path
from mic_pin.studies import SweepSpec, run_sweep, warm_up


def _spec(runs: int, duration: float) -> SweepSpec:
    masses = [1.5 + 2.0 * i / max(1, runs - 1) for i in range(runs)]
    return SweepSpec(
        task=shipped_task_path("two_panda_wall"),
        fixed={"simulation.duration": duration},
        grid={"payload.mass": masses},
    )


def _noop(x: int) -> int:
    return x


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=8, help="runs in the sweep (default 8)")
    ap.add_argument("--duration", type=float, default=0.5, help="simulated seconds per run (default 0.5)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="local workers (default: cores)")
    ap.add_argument("--noop", type=int, default=400, help="no-op tasks for the per-task overhead (default 400)")
    args = ap.parse_args(argv)
    from distributed import Client, LocalCluster

    spec = _spec(args.runs, args.duration)
    task = str(spec.task)
    print(f"sweep: {args.runs} runs of {args.duration:g} s (two Pandas, MIC, RK4, 1 ms); load {os.getloadavg()[0]:.2f}")
    print(f"warm-up in this process: {warm_up(task, spec.fixed):.2f} s")

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        serial = run_sweep(spec, Path(tmp) / "serial", serial=True, progress=False, figures=False)
        t_serial = time.perf_counter() - t0
        sim = float(serial.table["wall_time"].median())
        per_setup = float((serial.table["elapsed"] - serial.table["wall_time"]).median())
        engine = t_serial / args.runs - float(serial.table["elapsed"].mean())

        t0 = time.perf_counter()
        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
        client.run(warm_up, task, spec.fixed)
        t_start = time.perf_counter() - t0
        try:
            t0 = time.perf_counter()
            par = run_sweep(spec, Path(tmp) / "dask", client=client, progress=False, figures=False)
            t_par = time.perf_counter() - t0
            client.gather(client.map(_noop, range(20), pure=False))
            t0 = time.perf_counter()
            client.gather(client.map(_noop, range(args.noop), pure=False))
            per_task = (time.perf_counter() - t0) / args.noop
        finally:
            client.close()
            cluster.close()
    assert set(par.table["status"]) == {"ok"} and set(serial.table["status"]) == {"ok"}
    r_serial, r_par = args.runs / t_serial, args.runs / t_par
    print(f"{'':34s} {'wall [s]':>9s} {'runs/s':>8s}")
    print(f"{'serial (one process)':34s} {t_serial:9.2f} {r_serial:8.3f}")
    print(f"{f'local cluster, {args.workers} workers':34s} {t_par:9.2f} {r_par:8.3f}")
    print(f"throughput ratio cluster / serial: {r_par / r_serial:.2f} (ideal {args.workers})")
    print(f"per run (medians): simulation {sim:.3f} s, set-up + scoring {per_setup:.3f} s, engine {engine:.4f} s")
    print(f"cluster start-up + warm-up: {t_start:.2f} s; scheduler per-task overhead: {1e3 * per_task:.2f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
