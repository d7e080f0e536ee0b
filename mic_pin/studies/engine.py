"""Running a sweep: one task per run on a dask.distributed cluster (default: a local one), one row per run.

- :func:`run_point` runs one :class:`~mic_pin.studies.sweep.RunPoint` (on a worker or in process) and returns its
  row: the parameters, the metrics, the seed, the library version, a status (``ok``: the run completed;
  ``diverged``: the simulation stopped, its metrics describe the partial run; ``error``: the run could not be
  built or raised) and the reason. It never raises.
- :func:`run_sweep` submits the runs not done yet, appends each row to ``runs.jsonl`` as it arrives (a killed sweep
  keeps what it finished; a rerun skips the ``ok`` and ``diverged`` rows and retries the ``error`` ones), and at
  the end writes ``results.parquet``, ``results.csv`` and the figures. A worker lost mid-run makes Dask rerun its
  tasks elsewhere (``retries``); a run that still cannot finish is an ``error`` row, never a lost one.
- :class:`mic_pin.studies.plugin.WarmUp`, a worker plugin: each worker loads the task and runs a few steps once when
  it starts, so numba's compilation (or cache load) and the robot loading happen once per worker, not per run.
"""

from __future__ import annotations

import json
import os
import socket
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mic_pin.exceptions import InvalidInputError
from mic_pin.scenarios.taskfile import build_task, run_spec
from mic_pin.scenarios.tomldoc import apply_overrides, read_toml
from mic_pin.studies.sweep import RunPoint, SweepSpec, load_sweep, sweep_points

if TYPE_CHECKING:
    import pandas as pd
    from distributed import Client

__all__ = ["DONE_STATUSES", "META_COLUMNS", "SweepResult", "run_point", "run_sweep", "warm_up"]

#: Statuses a rerun skips (``error`` rows are retried).
DONE_STATUSES = ("ok", "diverged")
#: The columns every row has besides its parameters and metrics.
META_COLUMNS = ("index", "run_id", "seed", "status", "reason", "version", "elapsed", "worker")


@lru_cache(maxsize=8)
def _document(path: str) -> str:
    """The task file's text as JSON (cached per process; a copy is parsed per run)."""
    return json.dumps(read_toml(path))


def _scalar(v: Any) -> Any:
    """A table cell: numbers, strings, booleans and None as they are, anything else as JSON."""
    return v if v is None or isinstance(v, (bool, int, float, str)) else json.dumps(v)


def run_point(task: str, fixed: Mapping[str, Any], point: RunPoint) -> dict[str, Any]:
    """Run one point of a sweep and return its row (never raises; see the module docstring).

    Args:
        task: The task file.
        fixed: Overrides applied before the point's parameters.
        point: The run.
    """
    import mic_pin

    start = time.perf_counter()
    row: dict[str, Any] = {"index": point.index, "run_id": point.run_id, "seed": point.seed}
    row.update({k: _scalar(v) for k, v in point.params.items()})
    row.update(version=mic_pin.__version__, worker=f"{socket.gethostname()}:{os.getpid()}")
    try:
        doc = apply_overrides(json.loads(_document(task)), {**fixed, **point.params}, source=task)
        noise = doc.get("plant", {}).get("noise")
        if isinstance(noise, dict) and "seed" not in noise:
            noise["seed"] = point.seed  # Monte-Carlo: each run's own noise sequence, from its seed
        spec = build_task(doc, source=task)
        metrics = run_spec(spec).metrics.as_dict()
    except Exception as e:  # a run's failure is a row, never a lost sweep
        reason = f"{type(e).__name__}: {e}"
        row.update(status="error", reason=reason, traceback=traceback.format_exc(limit=3))
    else:
        row.update(metrics)
        row.update(status="ok" if metrics["completed"] else "diverged", reason=metrics["error"])
    row["elapsed"] = time.perf_counter() - start
    return row


def warm_up(task: str, fixed: Mapping[str, Any] | None = None) -> float:
    """Load ``task`` and run three steps: numba compiles (or loads its cache) and the robots load, once per process.

    Returns:
        The time it took [s].
    """
    start = time.perf_counter()
    doc = apply_overrides(json.loads(_document(task)), dict(fixed or {}), source=task)
    spec = build_task(doc, source=task)
    run_spec(spec, duration=3 * spec.simulation.dt)
    return time.perf_counter() - start


@dataclass
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes:
        table: One row per run (all runs of the sweep, including those of earlier calls).
        ran: Runs executed by this call.
        skipped: Runs already done (resumed).
        failed: Rows with status ``error`` in the table.
        files: Paths written.
        wall_time: This call's wall time [s].
    """

    table: pd.DataFrame
    ran: int
    skipped: int
    failed: int
    files: list[Path] = field(default_factory=list)
    wall_time: float = 0.0


def _read_rows(path: Path) -> dict[str, dict[str, Any]]:
    """The last row of each run id in the journal ``path`` (a line cut by a crash is ignored)."""
    rows: dict[str, dict[str, Any]] = {}
    if path.is_file():
        for line in path.read_text(encoding="utf-8").splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            rows[row["run_id"]] = row
    return rows


def _append(path: Path, row: Mapping[str, Any]) -> None:
    with path.open("a", encoding="utf-8") as fh:
        fh.write(json.dumps(dict(row), default=str) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def _lost_row(point: RunPoint, err: BaseException) -> dict[str, Any]:
    """The row of a run the engine could not finish (e.g. its workers kept dying)."""
    import mic_pin

    row: dict[str, Any] = {"index": point.index, "run_id": point.run_id, "seed": point.seed}
    row.update({k: _scalar(v) for k, v in point.params.items()})
    row.update(version=mic_pin.__version__, status="error", reason=f"{type(err).__name__}: {err}")
    return row


def _local_client(workers: int | None) -> Client:
    from distributed import Client, LocalCluster

    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None)
    return Client(cluster)


def _execute(
    spec: SweepSpec,
    todo: list[RunPoint],
    client: Client | None,
    serial: bool,
    emit: Callable[[RunPoint, dict[str, Any]], None],
    retries: int,
) -> None:
    task, fixed = str(spec.task), dict(spec.fixed)
    if serial:
        for p in todo:
            emit(p, run_point(task, fixed, p))
        return
    from distributed import as_completed

    from mic_pin.studies.plugin import WarmUp

    assert client is not None
    client.register_plugin(WarmUp(task, fixed), name=WarmUp.name)
    futures = client.map(
        run_point, [task] * len(todo), [fixed] * len(todo), todo, key=[f"run-{p.run_id}" for p in todo], retries=retries
    )
    by_key = {f.key: p for f, p in zip(futures, todo)}
    for fut in as_completed(futures):
        p = by_key[fut.key]
        try:
            row = fut.result()
        except Exception as e:  # the engine gave up on this run (e.g. KilledWorker)
            row = _lost_row(p, e)
        emit(p, row)
        fut.release()


def run_sweep(
    sweep: SweepSpec | str | Path,
    out: str | Path,
    client: Client | None = None,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    serial: bool = False,
    progress: bool = True,
    retries: int = 2,
    figures: bool = True,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> SweepResult:
    """Run (or resume) a sweep and write its table and figures into ``out``.

    Args:
        sweep: A :class:`~mic_pin.studies.sweep.SweepSpec` or a sweep file.
        out: Output folder: ``runs.jsonl`` (the journal), ``results.parquet``, ``results.csv``, figures.
        client: A ``distributed.Client`` to run on (not closed); default: ``scheduler``'s, or a new
            ``LocalCluster`` of ``workers`` processes (default: the machine's cores), closed at the end.
        scheduler: Address of a running dask scheduler (``tcp://host:8786``).
        workers: Number of local worker processes.
        serial: Run in this process, one run after the other (no Dask).
        progress: Show a progress bar.
        retries: Times Dask reruns a run whose worker died.
        figures: Write the figures.
        on_row: Called with each new row as it arrives.

    Raises:
        TaskFileError: an invalid sweep file.
        InvalidInputError: ``out`` is a file, or ``client`` and ``scheduler`` both given.
    """
    start = time.perf_counter()
    spec = sweep if isinstance(sweep, SweepSpec) else load_sweep(sweep)
    out_dir = Path(out)
    if out_dir.exists() and not out_dir.is_dir():
        raise InvalidInputError(f"{out_dir} exists and is not a folder", name="out", value=str(out_dir))
    if client is not None and scheduler is not None:
        raise InvalidInputError("give a client or a scheduler address, not both", name="scheduler", value=scheduler)
    out_dir.mkdir(parents=True, exist_ok=True)
    journal = out_dir / "runs.jsonl"
    points = sweep_points(spec)
    rows = _read_rows(journal)
    todo = [p for p in points if rows.get(p.run_id, {}).get("status") not in DONE_STATUSES]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(points), initial=len(points) - len(todo), desc="sweep", unit="run")

    def emit(point: RunPoint, row: dict[str, Any]) -> None:
        rows[point.run_id] = row
        _append(journal, row)
        if on_row is not None:
            on_row(row)
        if bar is not None:
            bar.update(1)

    own = None
    try:
        if todo and not serial and client is None:
            if scheduler is not None:
                from distributed import Client

                own = client = Client(scheduler)
            else:
                own = client = _local_client(workers)
        _execute(spec, todo, client, serial, emit, retries)
    finally:
        if bar is not None:
            bar.close()
        if own is not None:
            cluster = own.cluster
            own.close()
            if cluster is not None and scheduler is None:
                cluster.close()
    return _finish(spec, points, rows, out_dir, len(todo), figures, start)


def _finish(
    spec: SweepSpec,
    points: list[RunPoint],
    rows: Mapping[str, dict[str, Any]],
    out: Path,
    ran: int,
    figures: bool,
    start: float,
) -> SweepResult:
    import pandas as pd

    table = pd.DataFrame([rows[p.run_id] for p in points if p.run_id in rows])
    table = table.drop(columns=["traceback"], errors="ignore").sort_values("index").reset_index(drop=True)
    files = [out / "results.parquet", out / "results.csv"]
    table.to_parquet(files[0], index=False)
    table.to_csv(files[1], index=False)
    if figures:
        from mic_pin.studies.figures import sweep_figures

        files += sweep_figures(spec, table, out)
    failed = int((table["status"] == "error").sum()) if len(table) else 0
    return SweepResult(
        table=table,
        ran=ran,
        skipped=len(points) - ran,
        failed=failed,
        files=files,
        wall_time=time.perf_counter() - start,
    )
