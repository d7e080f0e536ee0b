"""``mic-pin run TASK.toml``: writes the report files; an invalid file is one error line naming the key."""

import json
from pathlib import Path

import pytest

from mic_pin.apps.cli import main
from mic_pin.scenarios.taskfile import shipped_task_path


def _short_task(tmp_path: Path, extra: str = "") -> Path:
    text = shipped_task_path("two_panda_wall").read_text().replace("duration = 2.0", "duration = 0.2")
    p = tmp_path / "short.toml"
    p.write_text(text.replace('integrator = "rk4"', 'integrator = "euler"') + extra)
    return p


def test_run_writes_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert main(["run", str(_short_task(tmp_path)), "--out", str(out), "--no-progress"]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"metrics.json", "report.md", "fig_tracking.png", "fig_forces.png", "replay.html"} <= names
    m = json.loads((out / "metrics.json").read_text())
    assert m["task"]["name"] == "two_panda_wall" and m["simulation"]["duration"] == 0.2
    assert m["metrics"]["completed"] is True
    assert "| object_error_rms |" in (out / "report.md").read_text()
    assert "wrote" in capsys.readouterr().out


def test_run_bad_file_is_one_error_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = _short_task(tmp_path).read_text().replace('kind = "mic"', 'kind = "pid"')
    p = tmp_path / "bad.toml"
    p.write_text(bad)
    assert main(["run", str(p), "--out", str(tmp_path / "o"), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "TaskFileError" in err and "bad.toml: controller.kind" in err and "mic, oic, impedance" in err


def test_run_needs_a_task(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        main(["run"])
    assert e.value.code == 2
    assert "mic-pin run" in capsys.readouterr().err
