"""MIC with the friction-cone internal-force QP (:class:`FrictionQPSolver`) and the friction demo.

The demo's claims on a short run (through the impact): with the QP every hand's true friction margin (of the true
wrist wrenches) stays positive; with the paper's min-norm wrenches some go negative. The adapter's own claims:
G F_e = w inside MIC (checked with MIC's own grasp matrix, not the adapter's), the min-norm formula when no
constraint is active, the same answer from another backend, torque limits respected, and the fallback flagged.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from controllers.base import InternalForceRequest
from mic_pin.apps.friction_demo import (
    FrictionDemoSettings,
    friction_contacts,
    friction_task,
    margin_series,
    run_friction_demo,
    run_variant,
)
from mic_pin.exceptions import InvalidInputError, ShapeError
from mic_pin.internal_forces import FrictionQPSolver, PointContact, QPDiagnostics, SoftFingerContact
from mic_pin.scenarios import CooperativeTask, run_task

SETTINGS = FrictionDemoSettings.fast()


@pytest.fixture(scope="module")
def task() -> CooperativeTask:
    return friction_task(SETTINGS)


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> Any:
    return run_friction_demo(SETTINGS, out=tmp_path_factory.mktemp("friction"))


def _request(task: CooperativeTask, rng: np.random.Generator, wrench: np.ndarray | None = None) -> InternalForceRequest:
    """A request at a perturbed box pose, arms updated at the task's initial configuration."""
    ctl: Any = task.make_controller("mic")
    x0 = task.initial_state.object_pose
    pose = pin.SE3(x0.rotation @ pin.exp3(0.1 * rng.standard_normal(3)), x0.translation)
    obj = ctl.object_model
    obj.update(pose, np.zeros(6))
    for arm, q, v in zip(ctl.arms, task.initial_state.q, task.initial_state.v):
        arm.update(np.asarray(q), np.asarray(v))
    gm = ctl.grasp_map.update(pose)
    if wrench is None:
        wrench = np.concatenate([[5.0, -3.0, 24.5], 0.5 * rng.standard_normal(3)])
    return InternalForceRequest(wrench=wrench, grasp=gm, f_int=None, arms=ctl.arms, object_model=obj, measurement=None)  # type: ignore[arg-type]


# --------------------------------------------------------------------------------------------------- the demo
def test_qp_keeps_every_margin_positive_min_norm_does_not(demo: Any) -> None:
    qp, mn = demo.metrics["qp"], demo.metrics["min_norm"]
    assert qp["completed"] and mn["completed"]
    t_contact = qp["t_contact"]
    assert t_contact is not None and t_contact < SETTINGS.duration - 0.2  # the run goes through the impact
    assert min(qp["min_margin"]) > 0.0
    assert min(qp["min_torsional_margin"]) > 0.0
    assert min(mn["min_margin"]) < 0.0
    # min-norm squeezes nothing: the box's weight alone, m g / 2 per hand, is tangential
    mg2 = 0.5 * SETTINGS.box_mass * 9.81
    margins = demo.runs["min_norm"].margins
    before = (margins.t > 0.02) & (margins.t < t_contact - 0.05)  # after the first ticks' transient
    np.testing.assert_allclose(margins.tangential[before], -mg2, atol=0.05 * mg2)
    assert qp["qp_found"] == qp["qp_calls"] and qp["qp_fallback"] == 0
    # the plan itself keeps the pyramid's margin delta (the true-cone margin is >= delta)
    assert min(qp["planned_min_margin"]) >= SETTINGS.margin - 1e-6


def test_demo_writes_figure_and_metrics(demo: Any) -> None:
    names = sorted(p.name for p in demo.files)
    assert names == ["fig_friction_margins.png", "friction_metrics.json"]
    assert all(p.stat().st_size > 1000 for p in demo.files)


def _strict(token: str) -> Any:
    raise AssertionError(f"metrics JSON holds {token}: not strict JSON")


def test_demo_metrics_are_strict_json(demo: Any) -> None:
    (path,) = [p for p in demo.files if p.suffix == ".json"]
    assert json.loads(path.read_text(encoding="utf-8"), parse_constant=_strict)["qp"]


def test_margin_series_matches_a_direct_computation(demo: Any) -> None:
    run = demo.runs["qp"].run.result
    ms = margin_series(run, demo.contacts)
    k = 400  # recorded tick k is margins row k - 1 (t = 0 left out)
    assert ms.t[k - 1] == pytest.approx(run["t"][k])
    q = run["object_quaternion"][k]
    R = pin.Quaternion(q[3], q[0], q[1], q[2]).normalized().toRotationMatrix()
    n0 = R @ np.array([0.0, 1.0, 0.0])
    f0 = run["wrist_wrench_true0"][k][:3]
    fn = float(n0 @ f0)
    assert ms.normal_force[k - 1, 0] == pytest.approx(fn, rel=1e-12)
    assert ms.tangential[k - 1, 0] == pytest.approx(SETTINGS.mu * fn - np.linalg.norm(f0 - fn * n0), rel=1e-12)


# --------------------------------------------------------------------------------------------------- the adapter
class _Spy(FrictionQPSolver):
    """Records ||G F_e - w|| with MIC's own grasp matrix (grasp-frame components) at every tick."""

    residuals: list[float]

    def solve(self, request: InternalForceRequest) -> np.ndarray:
        f_e = super().solve(request)
        if not hasattr(self, "residuals"):
            self.residuals = []
        self.residuals.append(float(np.linalg.norm(request.grasp.G @ f_e - request.wrench)))
        return f_e


def test_adapter_delivers_the_object_wrench_inside_mic(task: CooperativeTask) -> None:
    spy = _Spy(friction_contacts(SETTINGS), squeeze=SETTINGS.squeeze)
    run = run_task(task, task.make_controller("mic", internal_force_solver=spy), duration=0.05, integrator="euler")
    assert run.metrics.completed
    # one solve per tick, and one per pass of run_task's warm start (the command held before t = 0)
    assert len(spy.residuals) == 51 + run.result.metadata["simulation"]["warm_start"]["iterations"]
    assert max(spy.residuals) < 1e-8
    # the squeeze reached the hands: normal forces at the reference (no constraint active in free motion)
    ms = margin_series(run.result, friction_contacts(SETTINGS))
    np.testing.assert_allclose(ms.normal_force[-10:], SETTINGS.squeeze, rtol=0.02)


def test_inactive_constraints_give_mic_formula_with_the_squeeze(task: CooperativeTask) -> None:
    # a wrench whose min-norm split needs no torque across the normals (a soft finger cannot transmit one): any
    # force, and a moment about the grasp axis (the box's y axis), which the hands share as torsion
    rng = np.random.default_rng(3)
    req = _request(task, rng)
    axis = req.grasp.R[:, 1]
    req.wrench = np.concatenate([[5.0, -3.0, 24.5], 0.3 * axis])
    contacts = [
        SoftFingerContact(np.array([0.0, 1.0, 0.0]), mu=5.0, gamma=1.0),
        SoftFingerContact(np.array([0.0, -1.0, 0.0]), mu=5.0, gamma=1.0),
    ]
    solver = FrictionQPSolver(contacts, squeeze=40.0)
    f_e = solver.solve(req)
    gm = req.grasp
    # the squeeze as grasp components: 40 N along each normal (the world-aligned normal R n_i)
    R = gm.R
    world = np.zeros((2, 6))
    world[0, :3], world[1, :3] = 40.0 * R[:, 1], -40.0 * R[:, 1]
    expected = gm.solve(req.wrench) + gm.project(gm.to_components(world))
    np.testing.assert_allclose(f_e, expected, atol=1e-7)
    assert solver.last is not None and solver.last.found and not solver.last.fallback
    # the same squeeze given as MIC's own F_int (grasp components) instead of the adapter's squeeze
    req.f_int = gm.to_components(world)
    np.testing.assert_allclose(FrictionQPSolver(contacts).solve(req), expected, atol=1e-7)


def test_other_backend_gives_the_same_wrenches(task: CooperativeTask) -> None:
    import qpsolvers

    backend = next((s for s in ("daqp", "quadprog", "proxqp", "clarabel") if s in qpsolvers.available_solvers), None)
    if backend is None:
        pytest.skip("no second qpsolvers backend installed")
    rng = np.random.default_rng(5)
    req = _request(task, rng)
    contacts = friction_contacts(SETTINGS)
    sa, sb = FrictionQPSolver(contacts, squeeze=10.0), FrictionQPSolver(contacts, squeeze=10.0, solver=backend)
    a, b = sa.solve(req), sb.solve(req)  # squeeze below what friction needs: pyramid faces active
    assert sa.last is not None and sb.last is not None and sa.last.found and sb.last.found
    assert sb.last.solver == backend
    np.testing.assert_allclose(a, b, atol=1e-5)


def test_torque_limits_are_respected(task: CooperativeTask) -> None:
    rng = np.random.default_rng(7)
    req = _request(task, rng)
    contacts = friction_contacts(SETTINGS)
    free = FrictionQPSolver(contacts, squeeze=150.0)
    free.solve(req)
    assert free.last is not None

    def torques(res: Any) -> list[np.ndarray]:
        return [arm.J.T @ w + arm.C for arm, w in zip(req.arms, res.wrenches)]

    peak = max(float(np.max(np.abs(t))) for t in torques(free.last))
    limit = 0.8 * peak
    lim = FrictionQPSolver(contacts, squeeze=150.0, torque_limits=limit)
    f_e = lim.solve(req)
    assert lim.last is not None and lim.last.found
    assert max(float(np.max(np.abs(t))) for t in torques(lim.last)) <= limit * (1 + 1e-6)
    assert np.linalg.norm(req.grasp.G @ f_e - req.wrench) < 1e-8


def test_fallback_is_flagged_in_diagnostics(task: CooperativeTask) -> None:
    # mu = 0.05 and at most 5 N of squeeze cannot hold a 2.5 kg box from the sides: infeasible at every tick
    contacts = [
        SoftFingerContact(np.array([0.0, 1.0, 0.0]), mu=0.05, gamma=0.01, f_max=5.0),
        SoftFingerContact(np.array([0.0, -1.0, 0.0]), mu=0.05, gamma=0.01, f_max=5.0),
    ]
    solver = FrictionQPSolver(contacts)
    ctl = QPDiagnostics(task.make_controller("mic", internal_force_solver=solver), solver)
    run = run_task(task, ctl, duration=0.01, integrator="euler")
    assert run.metrics.completed
    r = run.result
    np.testing.assert_array_equal(r["ctrl/qp_fallback"], 1.0)
    np.testing.assert_array_equal(r["ctrl/qp_found"], 0.0)
    assert solver.stats.fallback == solver.stats.calls == 11 and solver.stats.found == 0
    assert solver.last is not None and solver.last.reason != "optimal"
    assert np.all(np.isfinite(r["ctrl/F_e_req"]))
    # the fallback is the min-norm solution (no squeeze asked for): the same as the paper's (20)
    req = _request(task, np.random.default_rng(11))
    np.testing.assert_allclose(solver.solve(req), req.grasp.solve(req.wrench), atol=1e-9)
    assert solver.last.fallback


# --------------------------------------------------------------------------------------------------- errors
def test_contact_that_does_not_fit_the_grasp_raises(task: CooperativeTask) -> None:
    req = _request(task, np.random.default_rng(1))
    solver = FrictionQPSolver([PointContact(np.array([0.0, s, 0.0]), mu=0.5) for s in (1.0, -1.0)])
    with pytest.raises(InvalidInputError, match="use a 'pivot' grasp"):
        solver.solve(req)


def test_wrong_number_of_contacts_raises(task: CooperativeTask) -> None:
    req = _request(task, np.random.default_rng(1))
    with pytest.raises(InvalidInputError, match="1 contacts for 2 grasps"):
        FrictionQPSolver([SoftFingerContact(np.array([0.0, 1.0, 0.0]), mu=0.5)]).solve(req)


def test_unknown_solver_raises() -> None:
    with pytest.raises(InvalidInputError, match="unknown solver 'nope'"):
        FrictionQPSolver(friction_contacts(SETTINGS), solver="nope")


def test_negative_squeeze_raises() -> None:
    with pytest.raises(InvalidInputError, match="squeeze must be >= 0"):
        FrictionQPSolver(friction_contacts(SETTINGS), squeeze=-1.0)


def test_bad_torque_limits_raise() -> None:
    with pytest.raises(InvalidInputError, match="torque_limits\\[1\\] must be > 0"):
        FrictionQPSolver(friction_contacts(SETTINGS), torque_limits=[10.0, 0.0])


def test_torque_limits_of_the_wrong_length_raise() -> None:
    with pytest.raises(ShapeError):
        FrictionQPSolver(friction_contacts(SETTINGS), torque_limits=[10.0, 10.0, 10.0])


def test_planar_contacts_raise() -> None:
    with pytest.raises(InvalidInputError, match="spatial contacts only"):
        FrictionQPSolver([PointContact(np.array([1.0, 0.0]), mu=0.5), PointContact(np.array([-1.0, 0.0]), mu=0.5)])


def test_unknown_variant_raises(task: CooperativeTask) -> None:
    with pytest.raises(InvalidInputError, match="unknown variant 'x'"):
        run_variant(task, friction_contacts(SETTINGS), "x", SETTINGS)


def test_module_entry_point_writes_files(tmp_path: Any, capsys: pytest.CaptureFixture[str]) -> None:
    from mic_pin.apps.friction_demo import main

    assert main(["--fast", "--out", str(tmp_path), "--set", "duration=0.2", "--set", "torque_limits=true"]) == 0
    out = capsys.readouterr().out
    assert "MIC + friction QP: min friction margin" in out and "fallback 0" in out
    assert (tmp_path / "friction_metrics.json").exists() and (tmp_path / "fig_friction_margins.png").exists()


def test_module_entry_point_rejects_unknown_setting(tmp_path: Any) -> None:
    from mic_pin.apps.friction_demo import main

    with pytest.raises(InvalidInputError, match="--set expects KEY=VALUE"):
        main(["--out", str(tmp_path), "--set", "nope=1"])


def test_point_contacts_on_pivot_grasps_and_euler_rows() -> None:
    """Three fingertips (point contacts, pivot grasps) on a box, grasp frames rotated against the object: the
    adapter's world-aligned G and its frame conversions agree with MIC's own G, also in Euler coordinates (S^T on
    the angular rows), and every fingertip force is inside its true cone."""
    from mic_pin.core.grasp import Grasp
    from mic_pin.core.grasp_matrix import GraspMap
    from mic_pin.internal_forces import friction_margins

    rng = np.random.default_rng(13)
    points = np.array([[0.0, -0.1, 0.0], [0.0, 0.1, 0.0], [0.05, 0.0, 0.1]])
    normals = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
    grasps = [
        Grasp(arm=i, placement=pin.SE3(pin.exp3(rng.standard_normal(3)), p), kind="pivot") for i, p in enumerate(points)
    ]
    contacts = [PointContact(n, mu=0.8, f_min=2.0) for n in normals]
    pose = pin.SE3(pin.exp3(0.3 * rng.standard_normal(3)), np.array([0.4, 0.0, 0.5]))
    w = np.array([3.0, -2.0, 20.0, 0.2, -0.3, 0.1])
    for S in (None, pin.rpy.computeRpyJacobian(pin.rpy.matrixToRpy(pose.rotation))):
        gm = GraspMap(grasps).update(pose, S)
        solver = FrictionQPSolver(contacts, squeeze=10.0)
        req = InternalForceRequest(
            wrench=w,
            grasp=gm,
            f_int=None,
            arms=[],
            object_model=None,  # type: ignore[arg-type]
            measurement=None,  # type: ignore[arg-type]
        )
        f_e = solver.solve(req)
        assert solver.last is not None and solver.last.found
        assert np.linalg.norm(gm.G @ f_e - w) < 1e-8
        world = gm.from_components(f_e)
        np.testing.assert_allclose(world[:, 3:], 0.0, atol=1e-12)  # a pivot passes no torque
        m = friction_margins(list(world[:, :3]), contacts, rotation=pose.rotation)
        assert np.all(m.tangential > 0.0) and np.all(m.normal_force >= 2.0 - 1e-6)


def test_cli_friction_fast_writes_figure_metrics_and_replay(tmp_path: Path) -> None:
    from mic_pin.apps.cli import main

    assert main(["friction", "--fast", "--no-progress", "--out", str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text(encoding="utf-8"), parse_constant=_strict)
    assert min(metrics["qp"]["min_margin"]) > 0.0 > max(metrics["min_norm"]["min_margin"])
    assert (tmp_path / "fig_friction_margins.png").stat().st_size > 10_000
    assert (tmp_path / "replay.html").stat().st_size > 500_000


def test_report_json_writes_non_finite_numbers_as_null(tmp_path: Path) -> None:
    from mic_pin.apps._report import json_clean, write_json

    data = {
        "nan": float("nan"),
        "f32": np.float32("nan"),
        "inf": np.float64("inf"),
        "i": np.int64(3),
        "b": np.bool_(True),
        "arr": np.array([1.0, np.nan]),
        7: (np.float32(0.5), None, "x"),
    }
    clean = json_clean(data)
    assert clean == {
        "nan": None,
        "f32": None,
        "inf": None,
        "i": 3,
        "b": True,
        "arr": [1.0, None],
        "7": [0.5, None, "x"],
    }
    path = write_json(tmp_path / "m.json", data)
    assert json.loads(path.read_text(encoding="utf-8"), parse_constant=_strict) == clean
