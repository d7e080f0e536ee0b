"""Sweeps: seeded points, sweep-file errors, a 2-worker LocalCluster equal to a serial run, resume, a killed worker."""

import os
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import distributed
import pandas as pd
import pytest

from mic_pin.exceptions import TaskFileError
from mic_pin.scenarios.taskfile import shipped_task_path
from mic_pin.studies import SweepSpec, load_sweep, run_sweep, sweep_points

GAINS = {"M_des": {"linear": 5.0, "angular": 0.5}, "k_p": {"linear": 400.0, "angular": 40.0}, "damping_ratio": 2.0}
TINY = {"simulation.duration": 0.2, "simulation.integrator": "euler", "gains": GAINS}
VOLATILE = ["elapsed", "worker", "wall_time"]


def _spec(**kw: Any) -> SweepSpec:
    base: dict[str, Any] = {
        "task": shipped_task_path("two_panda_wall"),
        "fixed": dict(TINY),
        "grid": {"gains.stiffness_scale": [0.75, 1.25]},
        "random": {"payload.mass": ("uniform", [1.5, 3.5])},
        "n_random": 2,
        "seed": 7,
    }
    base.update(kw)
    return SweepSpec(**base)


@pytest.fixture(scope="module")
def client() -> Iterator[Any]:
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, host="127.0.0.1"
    )
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def test_points_are_seeded_and_stable() -> None:
    a, b = sweep_points(_spec()), sweep_points(_spec())
    assert [p.run_id for p in a] == [p.run_id for p in b] and len(a) == 4
    assert a[0].params["payload.mass"] == a[2].params["payload.mass"]  # the same draws at each grid point
    assert a[0].params["payload.mass"] != a[1].params["payload.mass"]
    assert all(1.5 <= p.params["payload.mass"] <= 3.5 for p in a)
    assert sweep_points(_spec(seed=8))[0].params["payload.mass"] != a[0].params["payload.mass"]
    assert len(sweep_points(_spec(grid={"gains.stiffness_scale": [1.0, 1.0]}))) == 2  # repeated value: run once


def test_shipped_sweep_loads() -> None:
    spec = load_sweep("two_panda_stiffness")
    pts = sweep_points(spec)
    assert len(pts) == 20 and spec.map_axes == ("gains.stiffness_scale", "gains.damping_ratio")
    assert spec.task.name == "two_panda_wall.toml" and spec.fixed["gains"]["damping_ratio"] == 1.0


def test_sweep_file_errors(tmp_path: Path) -> None:
    p = tmp_path / "s.toml"
    p.write_text('task = "two_panda_wall"\n[random]\nn = 2\n[random.params]\n"payload.mass" = { gamma = [1, 2] }\n')
    with pytest.raises(TaskFileError, match=r"s\.toml: random\.params\.payload\.mass.*uniform"):
        load_sweep(p)
    p.write_text('task = "nope.toml"\n')
    with pytest.raises(TaskFileError, match=r"s\.toml: task.*two_panda_wall"):
        load_sweep(p)
    p.write_text('task = "two_panda_wall"\n[grid]\n"payload.mass" = []\n')
    with pytest.raises(TaskFileError, match=r"grid\.payload\.mass"):
        load_sweep(p)
    p.write_text('task = "two_panda_wall"\n[grid]\n"payload.mass" = [1.0, 2.0]\n')
    assert [pt.params for pt in sweep_points(load_sweep(p))] == [{"payload.mass": 1.0}, {"payload.mass": 2.0}]


def test_cluster_equals_serial_and_resumes(tmp_path: Path, client: Any) -> None:
    serial = run_sweep(_spec(), tmp_path / "serial", serial=True, progress=False, figures=False)
    par = run_sweep(_spec(), tmp_path / "dask", client=client, progress=False)
    assert par.ran == 4 and par.failed == 0 and set(par.table["status"]) == {"ok"}
    plugins = client.run(lambda dask_worker: sorted(dask_worker.plugins))
    assert all("mic-pin-warm-up" in names for names in plugins.values())  # numba and robots warmed once per worker
    pd.testing.assert_frame_equal(
        serial.table.drop(columns=VOLATILE), par.table.drop(columns=VOLATILE), check_exact=True
    )  # bit for bit
    back = pd.read_parquet(tmp_path / "dask" / "results.parquet")
    pd.testing.assert_frame_equal(back, par.table)
    assert len(pd.read_csv(tmp_path / "dask" / "results.csv")) == 4
    assert (tmp_path / "dask" / "fig_stability_map.png").is_file()
    # resume: nothing left to do; then with the journal cut to its first two rows, only two runs
    again = run_sweep(_spec(), tmp_path / "dask", client=client, progress=False, figures=False)
    assert again.ran == 0 and again.skipped == 4
    journal = tmp_path / "dask" / "runs.jsonl"
    journal.write_text("".join(journal.read_text().splitlines(keepends=True)[:2]) + '{"broken li')
    resumed = run_sweep(_spec(), tmp_path / "dask", client=client, progress=False, figures=False)
    assert resumed.ran == 2 and resumed.skipped == 2
    pd.testing.assert_frame_equal(
        serial.table.drop(columns=VOLATILE), resumed.table.drop(columns=VOLATILE), check_exact=True
    )


def test_failed_run_is_a_row_and_is_retried(tmp_path: Path, client: Any) -> None:
    spec = _spec(grid={"controller.kind": ["mic", "pid"]}, random={}, n_random=0)
    res = run_sweep(spec, tmp_path, client=client, progress=False, figures=False)
    row = res.table.set_index("controller.kind").loc["pid"]
    assert res.failed == 1 and row["status"] == "error" and "TaskFileError" in row["reason"]
    assert "controller.kind" in row["reason"]
    assert res.table.set_index("controller.kind").loc["mic", "status"] == "ok"
    # errors are retried; this time through the scheduler's address (the engine's own client, the cluster kept)
    again = run_sweep(spec, tmp_path, scheduler=client.scheduler.address, progress=False, figures=False)
    assert again.ran == 1 and again.skipped == 1
    assert client.status == "running"


def test_killed_worker_loses_no_row(tmp_path: Path, client: Any) -> None:
    spec = _spec(fixed={**TINY, "simulation.duration": 0.3})
    pids = client.run(os.getpid)
    killed: list[int] = []

    def kill_one(row: dict[str, Any]) -> None:
        if not killed:
            pid = next(iter(pids.values()))
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    res = run_sweep(spec, tmp_path, client=client, progress=False, figures=False, on_row=kill_one)
    assert killed and len(res.table) == 4
    assert res.table["run_id"].is_unique
    assert set(res.table["status"]) == {"ok"}  # the killed worker's run was rerun elsewhere (retries)
    client.wait_for_workers(2, timeout=60)  # the nanny restarts it


def test_cli_sweep_serial_and_bad_args(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from mic_pin.apps.cli import main

    p = tmp_path / "s.toml"
    p.write_text(
        'task = "two_panda_wall"\n[fixed]\n"simulation.duration" = 0.1\n"simulation.integrator" = "euler"\n'
        '[grid]\n"payload.mass" = [2.0, 3.0]\n'
    )
    out = tmp_path / "out"
    assert main(["sweep", str(p), "--out", str(out), "--serial", "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert '"ran": 2' in text and "results.parquet" in text
    assert {"results.csv", "runs.jsonl", "fig_payload_mass.png"} <= {f.name for f in out.iterdir()}
    assert main(["sweep", str(p), "--out", str(out), "--serial", "--no-progress"]) == 0
    assert '"skipped": 2' in capsys.readouterr().out
    with pytest.raises(SystemExit) as e:
        main(["sweep", str(p), "--workers", "0"])
    assert e.value.code == 2 and "mic-pin sweep" in capsys.readouterr().err


def test_cli_sweep_without_the_extra(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import importlib.util

    from mic_pin.apps.cli import main

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda n, *a: None if n == "distributed" else real(n, *a))
    assert main(["sweep", "two_panda_stiffness", "--out", str(tmp_path), "--no-progress"]) == 1
    assert "mic-pin[studies]" in capsys.readouterr().err


def test_monte_carlo_noise_follows_the_run_seed(tmp_path: Path) -> None:
    fixed = {**TINY, "simulation.duration": 0.05, "plant": {"noise": {"force": 0.5, "q": 1e-4}}}
    spec = _spec(fixed=fixed, grid={}, random={"controller.object_mass_scale": ("uniform", [1.0, 1.0])})
    a = run_sweep(spec, tmp_path / "a", serial=True, progress=False, figures=False).table
    b = run_sweep(spec, tmp_path / "b", serial=True, progress=False, figures=False).table
    assert list(a["status"]) == ["ok", "ok"] and a["seed"].nunique() == 2
    pd.testing.assert_frame_equal(a.drop(columns=VOLATILE), b.drop(columns=VOLATILE), check_exact=True)
    assert a["object_error_rms"].iloc[0] != a["object_error_rms"].iloc[1]  # same parameters, different noise
