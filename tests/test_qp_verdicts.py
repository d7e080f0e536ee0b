"""Verdicts of the internal-force QP: KKT certificates, history independence, backend errors, transactional ticks.

The LP oracle over random problems is in test_qp_oracle.py; here: the certificates themselves (a KKT point passes,
a perturbed one fails, an infeasible problem is certified by the phase 1), the verdict and solution of a problem
independent of what the persistent workspace solved before (on the friction demo's layout), every backend error
turned into a typed result or error with no workspace left poisoned, a MIC tick that raises leaving the QP as it was
(both MIC paths), the two MIC paths agreeing, and the ``qp_fallback`` event.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import osqp
import pinocchio as pin
import pytest
import qpsolvers

from controllers import MIC, PostureTask
from mic_pin.core.arm import Arm
from mic_pin.exceptions import InvalidInputError, NonFiniteError
from mic_pin.internal_forces import (
    FrictionQPSolver,
    InternalForceQP,
    PointContact,
    SoftFingerContact,
    build_internal_force_problem,
    certify,
    solve_internal_forces,
    squeeze_reference,
)
from mic_pin.internal_forces.certify import QPVerdict, kkt_check, phase1
from tests.qp_helpers import grasp_matrix
from tests.robust_helpers import GAINS, PAYLOAD, Spiky, World, run, same


def demo_layout() -> tuple[list[SoftFingerContact], np.ndarray, np.ndarray]:
    """The friction demo's hands: two soft fingers on the box's +-y faces, mu 0.6, f_min 20, f_max 200, margin 5."""
    cs = [
        SoftFingerContact([0.0, s, 0.0], mu=0.6, gamma=0.02, f_min=20.0, f_max=200.0, margin=5.0) for s in (1.0, -1.0)
    ]
    G = grasp_matrix([np.array([0.0, -0.1, 0.0]), np.array([0.0, 0.1, 0.0])], cs)
    return cs, G, squeeze_reference(cs, 50.0)


def demo_wrench(rng: np.random.Generator) -> np.ndarray:
    return np.concatenate([rng.normal(scale=15.0, size=3), rng.normal(scale=2.0, size=3)])


# -- certificates -----------------------------------------------------------------------------------------------


def test_kkt_check_passes_the_optimum_and_fails_a_perturbed_point() -> None:
    cs, G, ref = demo_layout()
    w = np.array([0.0, 0.0, 30.0, 0.5, 0.0, 0.0])
    pb = build_internal_force_problem(w, G, cs, F_int=ref)
    a = pb.assembled
    P, q = a.layout.Q, -(a.layout.Q @ a.ref)
    opt = solve_internal_forces(pb, solver="quadprog")
    assert opt.found
    kkt, _ = kkt_check(P, q, a.A, a.lo, a.hi, opt.F_e, a.scale)
    assert kkt.ok and kkt.stationarity < 1e-8 and kkt.primal < 1e-9
    # a feasible but non-optimal point: the internal force changed along the null space of the equality rows
    null = np.linalg.svd(a.A[a.lo == a.hi])[2][-1]
    worse = opt.F_e + 1e-3 * null
    bad, _ = kkt_check(P, q, a.A, a.lo, a.hi, worse, a.scale)
    assert not bad.ok and bad.stationarity > 1e-6


def test_phase1_certifies_an_infeasible_problem() -> None:
    cs, G, _ = demo_layout()
    w = np.array([0.0, 0.0, 400.0, 0.0, 0.0, 0.0])  # 400 N of weight needs sum mu f_n >= 400: f_n <= 200 gives 240
    a = build_internal_force_problem(w, G, cs).assembled
    p1 = phase1(a.A, a.lo, a.hi, a.scale)
    assert p1.feasible is False and p1.slack < 0.0
    res = solve_internal_forces(w=w, G=G, contacts=cs)
    assert not res.found and res.fallback and res.verdict is QPVerdict.INFEASIBLE
    assert "HiGHS phase 1" in res.certificate
    qp = InternalForceQP(cs).solve(w, G)
    assert qp.verdict is QPVerdict.INFEASIBLE


def test_farkas_certificate_is_verified_not_trusted() -> None:
    cs, G, _ = demo_layout()
    w = np.array([0.0, 0.0, 400.0, 0.0, 0.0, 0.0])
    a = build_internal_force_problem(w, G, cs).assembled
    # 400 N of weight against at most 2 x 0.6 x 200 N of friction: OSQP's certificate, verified by farkas_check
    qp = InternalForceQP(cs, reuse_active_set=False)
    res = qp.solve(w, G)
    assert res.verdict is QPVerdict.INFEASIBLE and "certificate verified" in res.certificate
    # a bogus certificate (random signs, or one that leans on an infinite bound) certifies nothing
    rng = np.random.default_rng(0)
    assert certify.farkas_check(a.A, a.lo, a.hi, np.asarray(rng.normal(size=a.lo.shape)), a.scale) == 0.0
    assert certify.farkas_check(a.A, a.lo, a.hi, np.zeros(a.lo.shape), a.scale) == 0.0  # (no direction)


def test_budget_exhausted_returns_the_best_feasible_point(monkeypatch: pytest.MonkeyPatch) -> None:
    # OSQP with a 1-iteration budget and no exact solver: the verdict is budget_exhausted, the wrenches feasible
    cs, G, ref = demo_layout()
    w = np.array([3.0, 1.0, 30.0, 0.5, 0.2, 0.1])
    monkeypatch.setattr(certify, "EXACT_SOLVERS", ())
    monkeypatch.setattr(certify, "daqp_solve", lambda *args: None)
    res = solve_internal_forces(w=w, G=G, contacts=cs, F_int=ref, settings={"max_iter": 1, "polishing": False})
    assert not res.found and res.verdict is QPVerdict.BUDGET_EXHAUSTED and "feasible (HiGHS phase 1" in res.certificate
    assert res.constraint_violation <= 1e-6 * 30.0 and res.equality_residual <= 1e-8
    assert "best feasible point known" in res.reason
    qp = InternalForceQP(cs, settings={"max_iter": 1, "polishing": False}, reuse_active_set=False)
    res2 = qp.solve(w, G, F_int=ref)
    assert res2.verdict is QPVerdict.BUDGET_EXHAUSTED and res2.constraint_violation <= 1e-6 * 30.0


# -- history independence ----------------------------------------------------------------------------------------


def test_verdict_and_solution_do_not_depend_on_history() -> None:
    cs, G, ref = demo_layout()
    rng = np.random.default_rng(5)
    warm = InternalForceQP(cs)  # (the default: exact_first="auto")
    warm_exact = InternalForceQP(cs, exact_first=True)
    warm_osqp = InternalForceQP(cs, exact_first=False)
    rot = [pin.exp3(0.3 * rng.normal(size=3)) for _ in range(4)]
    n_found = 0
    for k in range(150):
        w = demo_wrench(rng)
        R = rot[k % 4]
        prev = demo_wrench(rng)
        warm.solve(prev, G, rotation=R, F_int=ref)  # a random previous problem
        warm_exact.solve(prev, G, rotation=R, F_int=ref)
        warm_osqp.solve(prev, G, rotation=R, F_int=ref)
        a = warm.solve(w, G, rotation=R, F_int=ref)
        e = warm_exact.solve(w, G, rotation=R, F_int=ref)
        o = warm_osqp.solve(w, G, rotation=R, F_int=ref)
        b = InternalForceQP(cs).solve(w, G, rotation=R, F_int=ref)
        c = solve_internal_forces(w=w, G=G, contacts=cs, rotation=R, F_int=ref)
        assert a.verdict is b.verdict is c.verdict is e.verdict is o.verdict, (k, a.reason, b.reason, c.reason)
        if a.found:
            n_found += 1
            np.testing.assert_allclose(a.F_e, b.F_e, atol=1e-7 * max(1.0, np.abs(w).max()))
            np.testing.assert_allclose(a.F_e, c.F_e, atol=1e-6 * max(1.0, np.abs(w).max()))
            np.testing.assert_allclose(a.F_e, e.F_e, atol=1e-7 * max(1.0, np.abs(w).max()))
            np.testing.assert_allclose(a.F_e, o.F_e, atol=1e-7 * max(1.0, np.abs(w).max()))
    assert 30 < n_found < 150  # both verdicts occur


# -- backend errors and huge inputs ------------------------------------------------------------------------------


@pytest.mark.parametrize("bad", [1e30, 1e15, -1e20])
def test_huge_wrench_is_rejected_and_poisons_nothing(bad: float) -> None:
    cs, G, ref = demo_layout()
    w = np.array([1.0, 2.0, 30.0, 0.1, 0.0, 0.2])
    qp = InternalForceQP(cs)
    qp.solve(w * 0.9, G, F_int=ref)
    with pytest.raises(InvalidInputError, match="magnitude"):
        qp.solve(np.full(6, bad), G, F_int=ref)
    with pytest.raises(InvalidInputError, match="magnitude"):
        solve_internal_forces(w=np.full(6, bad), G=G, contacts=cs)
    nxt = qp.solve(w, G, F_int=ref)
    fresh = InternalForceQP(cs).solve(w, G, F_int=ref)
    assert nxt.found and fresh.found
    np.testing.assert_allclose(nxt.F_e, fresh.F_e, atol=1e-9)


def test_huge_reference_and_grasp_matrix_are_rejected() -> None:
    cs, G, ref = demo_layout()
    w = np.array([1.0, 2.0, 30.0, 0.1, 0.0, 0.2])
    with pytest.raises(InvalidInputError, match="F_int"):
        InternalForceQP(cs).solve(w, G, F_int=ref * 1e20)
    with pytest.raises(InvalidInputError, match="G"):
        InternalForceQP(cs).solve(w, G * 1e16)
    with pytest.raises(InvalidInputError, match="F_int"):
        solve_internal_forces(w=w, G=G, contacts=cs, F_int=ref * 1e20)


def test_nan_wrench_is_a_typed_error_on_both_paths() -> None:
    cs, G, _ = demo_layout()
    with pytest.raises(NonFiniteError):
        InternalForceQP(cs).solve(np.full(6, np.nan), G)
    with pytest.raises(NonFiniteError):
        solve_internal_forces(w=np.full(6, np.nan), G=G, contacts=cs)


def test_osqp_exception_becomes_a_result_and_the_next_tick_is_a_fresh_ones(monkeypatch: pytest.MonkeyPatch) -> None:
    cs, G, ref = demo_layout()
    rng = np.random.default_rng(2)
    qp = InternalForceQP(cs, reuse_active_set=False)
    qp.solve(demo_wrench(rng), G, F_int=ref)

    def boom(self: Any) -> Any:
        raise osqp.OSQPException("problem non convex")

    from mic_pin.internal_forces.osqp_workspace import OSQPWorkspace

    with monkeypatch.context() as m:
        m.setattr(OSQPWorkspace, "run", boom)
        w = np.array([1.0, 2.0, 30.0, 0.1, 0.0, 0.2])
        res = qp.solve(w, G, F_int=ref)
        assert res.found and res.verdict is QPVerdict.SOLVED and "osqp: status 'error: OSQPException" in res.certificate
    w2 = np.array([2.0, -1.0, 25.0, 0.0, 0.3, 0.0])
    nxt = qp.solve(w2, G, F_int=ref)
    fresh = InternalForceQP(cs, reuse_active_set=False).solve(w2, G, F_int=ref)
    assert nxt.status == fresh.status and nxt.iterations == fresh.iterations
    np.testing.assert_array_equal(nxt.F_e, fresh.F_e)


def test_stateless_backend_exception_becomes_a_result(monkeypatch: pytest.MonkeyPatch) -> None:
    cs, G, ref = demo_layout()
    w = np.array([1.0, 2.0, 30.0, 0.1, 0.0, 0.2])
    real = qpsolvers.solve_problem

    def flaky(problem: Any, solver: str, **kw: Any) -> Any:
        if solver == "osqp":
            raise osqp.OSQPException("workspace not initialised")
        return real(problem, solver=solver, **kw)

    monkeypatch.setattr(qpsolvers, "solve_problem", flaky)
    res = solve_internal_forces(w=w, G=G, contacts=cs, F_int=ref)
    assert res.found and "OSQPException" in res.certificate


@pytest.mark.parametrize(
    "args", [("abc", 0.5), ([0.0, "a", 1.0], 0.5), ([0.0, 0.0, 1j], 0.5)], ids=["string", "string_entry", "complex"]
)
def test_contact_with_non_numeric_normal_is_a_typed_error(args: tuple[Any, ...]) -> None:
    with pytest.raises(InvalidInputError, match="normal"):
        PointContact(*args)
    with pytest.raises(InvalidInputError, match="normal"):
        SoftFingerContact(*args)


def test_contact_with_string_tangent_is_a_typed_error() -> None:
    with pytest.raises(InvalidInputError, match="tangent"):
        PointContact([0.0, 0.0, 1.0], 0.5, tangent="ab")


# -- MIC: transactional ticks, both paths, events ----------------------------------------------------------------


def _friction_mic(world: World, jit: bool) -> tuple[MIC, FrictionQPSolver]:
    """MIC with the friction QP: soft fingers whose normals point from each grasp to the box's centre."""
    contacts = []
    for g in world.grasps:
        p = np.asarray(g.placement.translation, dtype=float)
        contacts.append(SoftFingerContact(-p / np.linalg.norm(p), mu=0.8, gamma=0.02, f_min=1.0, f_max=300.0))
    solver = FrictionQPSolver(contacts, squeeze=20.0)
    arms = [Arm(r, task="full", damping=1e-6) for r in world.robots]
    post = [PostureTask(q0=r.q0, kp=7.0, kd=1.5) for r in world.robots]
    ctl = MIC(
        arms,
        PAYLOAD,
        world.grasps,
        Spiky(world.base_trajectory),
        GAINS,
        jit=jit,
        posture=post,
        internal_force_solver=solver,
    )
    assert (ctl.backend == "numba") == jit, ctl.backend_reason
    return ctl, solver


def _bad_ticks(world: World, k: int) -> list[Any]:
    out = []
    for edit in ("nan_wrench", "huge_wrench", "nan_q", "nan_pose"):
        m = world.meas(k)
        m.t = world.meas(k - 1).t + 0.5e-3
        if edit == "nan_wrench":
            m.wrist_wrenches[0] = np.full(6, np.nan)
        elif edit == "huge_wrench":
            m.wrist_wrenches[1] = np.full(6, 1e300)
        elif edit == "nan_q":
            m.q[0] = np.full_like(m.q[0], np.nan)
        else:
            m.object_pose = pin.SE3(m.object_pose.rotation, np.full(3, np.nan))
        out.append(m)
    return out


@pytest.fixture(autouse=True)
def _jit_enabled(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("MIC_PIN_JIT", raising=False)


@pytest.mark.parametrize("jit", [True, False], ids=["compiled", "python"])
def test_rejected_tick_leaves_the_friction_qp_as_it_was(jit: bool) -> None:
    world = World(seed=11)
    ctl, solver = _friction_mic(world, jit)
    twin, twin_solver = _friction_mic(world, jit)
    for k in range(2, 12):
        for bad in _bad_ticks(world, k):
            for c in (ctl, twin):
                c.reset()
                for j in (k - 2, k - 1):
                    c.compute(world.meas(j))
            out = run(ctl, bad)
            assert isinstance(out, Exception), "the malformed tick must be rejected"
            a, b = ctl.compute(world.meas(k)), twin.compute(world.meas(k))
            assert same(a, b), (k, "not transactional")
            assert solver.stats.calls == twin_solver.stats.calls
            assert solver.last is not None and twin_solver.last is not None
            np.testing.assert_array_equal(solver.last.F_e, twin_solver.last.F_e)


def test_both_mic_paths_give_the_same_qp_answer() -> None:
    world = World(seed=11)
    a, sa = _friction_mic(world, True)
    b, sb = _friction_mic(world, False)
    rng = np.random.default_rng(4)
    for k in range(2, 60):
        seed = int(rng.integers(1 << 30))
        oa = a.compute(world.meas(k, rng=np.random.default_rng(seed)))
        ob = b.compute(world.meas(k, rng=np.random.default_rng(seed)))
        assert sa.last is not None and sb.last is not None
        assert sa.last.verdict is sb.last.verdict
        np.testing.assert_allclose(sa.last.F_e, sb.last.F_e, atol=1e-6 * max(1.0, np.abs(sa.last.F_e).max()))
        for x, y in zip(oa.tau, ob.tau):
            np.testing.assert_allclose(x, y, rtol=1e-6, atol=1e-6)


def test_fallback_tick_reports_a_qp_fallback_event() -> None:
    world = World(seed=11)
    contacts = []
    for g in world.grasps:
        p = np.asarray(g.placement.translation, dtype=float)
        # too little friction for the box's weight: the QP is infeasible at every tick
        contacts.append(SoftFingerContact(-p / np.linalg.norm(p), mu=0.05, gamma=0.01, f_min=0.0, f_max=5.0))
    solver = FrictionQPSolver(contacts)
    arms = [Arm(r, task="full", damping=1e-6) for r in world.robots]
    ctl = MIC(arms, PAYLOAD, world.grasps, world.base_trajectory, GAINS, jit=False, internal_force_solver=solver)
    out = ctl.compute(world.meas(2))
    kinds = [e.kind for e in out.events]
    assert kinds == ["qp_fallback"]
    assert "infeasible" in out.events[0].message and out.events[0].time == pytest.approx(world.meas(2).t)
    assert solver.pop_events() == ()  # taken by the controller
    assert solver.last is not None and solver.last.verdict is QPVerdict.INFEASIBLE
