"""The paper's Example 2 (Fig. 8) on the Pinocchio plant under MIC: CLI outputs and the checkable claims.

Cost: one 15 s run at a 0.5 ms physics step (about 7 s; its metrics agree with the CLI's 0.1 ms step to 1e-4, see
docs/reproduction_example2.md), one 1.2 s run without torque limits, and the CLI's ``--fast`` path (about 8 s).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mic_pin.apps.paper.example2 import PAPER, Example2Run, Example2Settings, initial_state_check, run_example2
from mic_pin.exceptions import InvalidInputError, NotPositiveError
from tests.pages import page_commands, page_info

KP, KD, MDES = 100.0, 300.0, 10.0


@pytest.fixture(scope="module")
def full_run() -> Example2Run:
    """The paper's 15 s manoeuvre (1 kHz control, 0.5 ms physics step)."""
    return run_example2(15.0, dt=5e-4, progress=False)


def test_cli_fast_writes_metrics_figures_and_replay(tmp_path: Path) -> None:
    from mic_pin.apps.cli import main

    assert main(["paper", "example2", "--fast", "--no-progress", "--out", str(tmp_path)]) == 0
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert isinstance(m["t_contact"], float)
    assert set(m["final_error"]) == {"x", "y", "theta"} and all(isinstance(v, float) for v in m["final_error"].values())
    assert set(m["contact_force_steady"]) >= {"x", "y"}
    assert all(isinstance(v, float) for v in m["contact_force_steady"].values())
    assert isinstance(m["estimate_error_max_after_impact"], float)
    assert set(m["torque_saturated"]) == {"start", "contact"}
    assert all(isinstance(v, bool) for v in m["torque_saturated"].values())
    assert set(m["estimators"]) == {"velocity_difference", "pose_difference"}
    for name in ("fig8.png", "fig8_zoom.png", "replay.html"):
        assert (tmp_path / name).stat().st_size > 10_000
    info = page_info(tmp_path / "replay.html")
    assert info["duration"] == pytest.approx(3.0)
    assert "contact0" in info["arrows"]
    paths = [c["path"] for c in page_commands(tmp_path / "replay.html")]
    assert any(p.startswith("/meshcat/walls/") for p in paths)


def test_printed_initial_angles_do_not_fit_the_grasp() -> None:
    """EE positions of the printed angles by hand (two 1 m links), against Pinocchio's FK in the check."""
    chk = initial_state_check()
    q11, q12, q21, q22 = PAPER.initial_angles
    e1 = np.array([math.cos(q11) + math.cos(q11 + q12), math.sin(q11) + math.sin(q11 + q12)])
    e2 = np.array([1.2 + math.cos(q21) + math.cos(q21 + q22), math.sin(q21) + math.sin(q21 + q22)])
    np.testing.assert_allclose(chk["ee_positions_at_printed_angles"], [e1, e2], atol=1e-9)
    assert chk["ee_distance_at_printed_angles"] == pytest.approx(np.linalg.norm(e2 - e1), abs=1e-9)
    assert chk["ee_distance_at_printed_angles"] - 0.6 > 0.1  # 0.711 m, not the 0.6 m the grasp needs
    # the state used: object at x_e(1) + 0.3 (eq. 37), arm 2's EE exactly on the right grasp point
    np.testing.assert_allclose(chk["used"]["object_xy"], e1 + np.array([0.3, 0.0]), atol=1e-9)
    q = chk["used"]["arm2_q"]
    e2_used = [1.2 + math.cos(q[0]) + math.cos(q[0] + q[1]), math.sin(q[0]) + math.sin(q[0] + q[1])]
    np.testing.assert_allclose(e2_used, e1 + np.array([0.6, 0.0]), atol=1e-8)


def test_contact_time_matches_the_linear_error_dynamics_without_torque_limits() -> None:
    """Without saturation, (14) in free motion is linear: x(t) = x_des(t) - e(t) with
    10 e_dd + 300 e_dot + 100 e = 0, e(0) = x_des(0) - x(0), e_dot(0) = 1 m/s; contact when x + 0.3 = 1.2."""
    run = run_example2(1.2, dt=5e-4, progress=False, torque_limit=None)
    x0 = initial_state_check(run.setup)["used"]["object_xy"][0]
    r1, r2 = np.roots([MDES, KD, KP])
    e0, ed0 = -x0, 1.0
    c2 = (ed0 - r1 * e0) / (r2 - r1)
    c1 = e0 - c2
    t = np.linspace(0.0, 1.2, 120001)
    x = 1.0 - np.exp(-t) - (c1 * np.exp(r1 * t) + c2 * np.exp(r2 * t)).real
    t_pred = float(t[np.argmax(x + 0.3 >= 1.2)])
    assert run.metrics.t_contact is not None
    assert abs(run.metrics.t_contact - t_pred) <= 1.5e-3  # one control tick + the wall's penetration onset
    s = run.signals
    free = s.t < run.metrics.t_contact
    x_sim = s.reference[free, 0] - s.e[free, 0]
    assert np.abs(x_sim - np.interp(s.t[free], t, x)).max() < 1e-3  # [m], over a 0.8 m approach
    assert not run.metrics.torque_saturated["start"]


def test_fig8_claims_on_the_full_run(full_run: Example2Run) -> None:
    m = full_run.metrics
    s = full_run.signals
    # contact near the paper's t = 1.0 s, and the object stays on the wall (no bounce)
    assert m.t_contact is not None and 0.95 < m.t_contact < 1.2
    assert not m.contact_lost_after_first_touch
    # steady contact force: -k_p e_x, and e_x -> the 0.1 m between x_des(inf) = 1 and the wall (x_G = 0.9)
    assert m.contact_force_steady["x"] == pytest.approx(m.minus_kp_ex_steady, abs=0.05)
    assert m.contact_force_steady["x"] == pytest.approx(-10.0, abs=0.1)
    assert m.final_error["x"] == pytest.approx(0.1 - 10.0 / PAPER.wall_stiffness, abs=2e-4)
    assert m.contact_force_steady["y"] == 0.0
    # y error: converges to zero monotonically once the start-up is over
    ey = s.e[:, 1]
    after = s.t > 0.2
    assert abs(ey[-1]) < 1e-3 < abs(ey[0])
    assert np.all(np.diff(np.abs(ey[after])) <= 1e-6)
    # estimate error: large only just after the impact
    assert m.estimate_error_max_impact is not None and m.estimate_error_max_impact > 1.0
    assert m.estimate_error_max_after_impact is not None
    assert m.estimate_error_max_after_impact < 0.01 * m.contact_force_peak
    # torque limits reached at start-up and at contact
    assert m.torque_saturated == {"start": True, "contact": True}


def test_target_impedance_holds_in_free_motion_and_in_contact(full_run: Example2Run) -> None:
    """(14) with the true F_c: M_des e_dd + k_d e_dot + k_p e + F_c = 0 in x and y, away from saturation and
    the impact, to < 2 % of the largest term. What remains is first order in the physics step (free-motion y
    residual 0.087 N at 1 ms, 0.041 N at 0.5 ms, 0.005 N at 0.1 ms, for a largest term of 6.3 N)."""
    res = full_run.metrics.impedance_residual
    for phase in ("free", "contact"):
        r = res[phase]
        assert r is not None
        for row in ("x", "y"):
            assert r[row] < 0.02 * r[f"{row}_scale"], (phase, row, r)
    # the contact phase is not vacuous: the wall force is among the terms
    assert res["contact"] is not None and res["contact"]["x_scale"] > 10.0


def test_settings_are_validated() -> None:
    with pytest.raises(InvalidInputError, match="unknown estimator"):
        Example2Settings(estimator="kalman")
    with pytest.raises(NotPositiveError):
        Example2Settings(duration=-1.0)
    with pytest.raises(InvalidInputError, match="orientation_gains"):
        Example2Settings(orientation_gains=(1.0, 2.0))  # type: ignore[arg-type]
