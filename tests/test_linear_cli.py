"""Smoke tests of ``mic-pin paper example1`` and ``mic-pin paper rootlocus`` (fast mode) through the real CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mic_pin.apps.cli import main
from tests.pages import clip_tracks, page_commands

EXAMPLE1_KEYS = {"t_contact", "limit_cycle", "e3_amplitude_last_2s", "contact_force_mean_last_2s", "peak_applied_force"}


def test_example1_cli_writes_figure_and_metrics(tmp_path: Path) -> None:
    out = tmp_path / "e1"
    assert main(["paper", "example1", "--kp", "100", "--fast", "--no-progress", "--out", str(out)]) == 0
    assert (out / "fig_example1.png").stat().st_size > 10_000
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == {"mic", "oic"}
    for law in ("mic", "oic"):
        m = metrics[law]
        assert set(m) == EXAMPLE1_KEYS
        assert isinstance(m["limit_cycle"], bool)
        for k in EXAMPLE1_KEYS - {"limit_cycle"}:
            assert isinstance(m[k], float), k
        assert 2.9 < m["t_contact"] < 3.3  # the paper: t ~ 3.0 s
        assert m["peak_applied_force"] <= 80.0 + 1e-9
        assert m["contact_force_mean_last_2s"] < 0.0
    assert metrics["oic"]["limit_cycle"] and not metrics["mic"]["limit_cycle"]
    page = (out / "replay.html").read_text()
    assert '<script src="http' not in page  # offline: three.js inlined
    tracks = clip_tracks(page_commands(out / "replay.html"))
    for law in ("mic", "oic"):  # both chains and their force bars are animated over the whole run
        clip = tracks[f"/meshcat/{law}/m3"]
        frames, x3 = clip["tracks"][".position"]
        assert frames[-1] / clip["fps"] == pytest.approx(10.0, abs=0.05)  # keyframes are in frames
        assert np.ptp(x3[:, 0]) > 0.5  # the object travels ~0.7 m
        assert f"/meshcat/{law}/contact_force" in tracks


def test_rootlocus_cli_writes_figures_and_metrics(tmp_path: Path) -> None:
    out = tmp_path / "rl"
    assert main(["paper", "rootlocus", "--fast", "--no-progress", "--out", str(out)]) == 0
    for b2 in ("b2_100", "b2_0"):
        assert (out / f"fig_rootlocus_{b2}.png").stat().st_size > 10_000
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == {"mic", "oic", "controllability_det", "controllability_det_formula"}
    assert isinstance(metrics["controllability_det"], float)
    assert abs(metrics["controllability_det"] / metrics["controllability_det_formula"] - 1.0) < 1e-9
    for law in ("mic", "oic"):
        assert set(metrics[law]) == {"free", "contact"}
        for phase in ("free", "contact"):
            assert set(metrics[law][phase]) == {"b2_100", "b2_0"}
            for entry in metrics[law][phase].values():
                assert set(entry) == {"sum_of_roots", "unstable_k2_intervals"}
                assert isinstance(entry["sum_of_roots"], float) and entry["sum_of_roots"] < 0.0
                for lo, hi in entry["unstable_k2_intervals"]:
                    assert 1e2 <= lo < hi <= 1e6
    verdicts = json.loads((out / "verdicts.json").read_text())
    for law in ("mic", "oic"):
        for phase in ("free", "contact"):
            for v in verdicts[law][phase].values():
                assert v["stable_nominal_routh_hurwitz"] == v["stable_nominal_eigenvalues"]
    assert not verdicts["oic"]["free"]["b2_0"]["stable_nominal_eigenvalues"]
    assert verdicts["mic"]["free"]["b2_0"]["stable_nominal_eigenvalues"]
    assert metrics["mic"]["free"]["b2_100"]["unstable_k2_intervals"] == []
    assert metrics["oic"]["free"]["b2_0"]["unstable_k2_intervals"] != []
