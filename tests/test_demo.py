"""The demo (``mic-pin demo``) in fast mode: files, metrics.json content, replay page; bad output folder."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from mic_pin.apps.cli import main
from mic_pin.apps.demo import DemoSettings, run_demo, summary
from mic_pin.exceptions import InvalidInputError

FIGURES = ("fig_object_error.png", "fig_contact_force.png", "fig_internal_force.png", "fig_ee_error.png")
OTHER = ("metrics.json", "replay.html", "report.md")
METRIC_KEYS = (
    "completed",
    "stable",
    "object_error_rms",
    "object_error_rms_free",
    "object_error_final",
    "ee_error_rms",
    "ee_error_final",
    "contact_force_peak",
    "contact_force_steady",
    "contact_force_predicted",
    "internal_force_rms",
    "internal_force_peak",
    "torque_saturated",
    "t_contact",
)


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("demo")
    assert main(["demo", "--out", str(out), "--fast", "--no-progress"]) == 0
    return out


def _numbers(x: Any) -> list[float]:
    if isinstance(x, dict):
        return [v for val in x.values() for v in _numbers(val)]
    if isinstance(x, list):
        return [v for val in x for v in _numbers(val)]
    if isinstance(x, (int, float)) and not isinstance(x, bool):
        return [float(x)]
    return []


def test_fast_demo_writes_figures_metrics_and_replay(demo_dir: Path) -> None:
    for name in FIGURES:
        p = demo_dir / name
        assert p.is_file() and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    page = demo_dir / "replay.html"
    assert page.is_file()
    size = page.stat().st_size
    assert 1e5 < size < 5e6  # collision meshes inlined, not the 15 MB visual meshes
    text = page.read_text(errors="replace")
    assert "micPinReplay" in text  # the page exposes the replay info (duration, robots) to scripts


def _strict(token: str) -> Any:
    raise AssertionError(f"metrics.json holds {token}: not strict JSON")


def test_fast_demo_metrics_are_strict_json(demo_dir: Path) -> None:
    m = json.loads((demo_dir / "metrics.json").read_text(encoding="utf-8"), parse_constant=_strict)
    assert m["two_panda"]


def test_fast_demo_metrics_have_every_controller_with_finite_numbers(demo_dir: Path) -> None:
    m = json.loads((demo_dir / "metrics.json").read_text())
    assert m["mode"] == "fast"
    assert set(m["two_panda"]) == {"mic", "oic", "impedance"}
    for kind, entry in m["two_panda"].items():
        for key in METRIC_KEYS:
            assert key in entry, (kind, key)
        assert entry["completed"] is True, kind
        assert entry["t_contact"] is not None, kind  # 0.8 s gets past the impact
    nums = _numbers(m["two_panda"])
    assert nums and all(math.isfinite(v) for v in nums)
    assert m["mismatch"] == {"skipped": "fast mode"}
    assert set(m["files"]) == {*FIGURES, *OTHER}
    assert all((demo_dir / f).is_file() for f in m["files"])
    # the impact happened with the object model compensated: MIC's free-motion error is sub-millimetre
    assert m["two_panda"]["mic"]["object_error_rms_free"] < 1e-3
    assert m["two_panda"]["impedance"]["object_error_rms_free"] > 5e-3
    assert m["wall_time"]["total"] > m["wall_time"]["simulation"] > 0


def test_report_tables_every_controller(demo_dir: Path) -> None:
    text = (demo_dir / "report.md").read_text()
    assert "fast mode" in text
    for name in ("| MIC |", "| OIC |", "| per-arm impedance |"):
        assert text.count(name) == 1, name


def test_summary_lists_headline_numbers(demo_dir: Path) -> None:
    s = summary(json.loads((demo_dir / "metrics.json").read_text()))
    assert s["mode"] == "fast"
    assert set(s) >= {"mic", "oic", "impedance", "wall_time"}
    assert "contact_force_peak" in s["mic"]


def test_fast_settings() -> None:
    fast = DemoSettings.fast()
    assert not fast.mismatch and not fast.three_arms and fast.duration < DemoSettings().duration


def test_out_must_be_a_folder(tmp_path: Path) -> None:
    f = tmp_path / "file.txt"
    f.write_text("x")
    with pytest.raises(InvalidInputError, match="not a folder"):
        run_demo(f, DemoSettings.fast(), progress=False)
