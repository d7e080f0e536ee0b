"""Tests of the internal-force QP: the problem, the plain path, its fallback, torque limits, input errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
import qpsolvers

from mic_pin.exceptions import InvalidInputError, NotPositiveDefiniteError, ShapeError, SolverError
from mic_pin.internal_forces import (
    InternalForceQP,
    PointContact,
    TorqueLimit,
    build_internal_force_problem,
    friction_margins,
    solve_internal_forces,
    squeeze_reference,
)
from tests.qp_helpers import (
    SOLVERS,
    TOL_W,
    assert_physical,
    grasp_matrix,
    pinv_solution,
    rot_z,
    three_fingers,
    two_palms,
)

# --- the QP ---------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("solver", SOLVERS)
def test_qp_delivers_w_inside_true_cones(solver: str, rng: np.random.Generator) -> None:
    for contacts, points in (two_palms(), three_fingers()):
        G = grasp_matrix(points, contacts)
        for _ in range(3):
            w = np.concatenate([rng.uniform(-5, 5, 2), [rng.uniform(5, 30)], rng.uniform(-0.3, 0.3, 3)])
            if contacts[0].dim == 6:
                w[3] = rng.uniform(-0.1, 0.1)  # torsion about the palms' axis: gamma f_n must carry it
            res = solve_internal_forces(w=w, G=G, contacts=contacts, solver=solver)
            assert res.found and not res.fallback, res.reason
            assert res.reason == "optimal"
            assert res.equality_residual < TOL_W
            assert_physical(res, G, w, contacts)
            # the min-norm solution would slip here: the QP is what keeps the margins positive
            assert friction_margins(pinv_solution(G, w), contacts).min_tangential < 0
            np.testing.assert_allclose(G @ res.F_int, 0.0, atol=1e-7)  # F_int is internal


@pytest.mark.parametrize("solver", SOLVERS)
def test_feasible_min_norm_is_returned(solver: str) -> None:
    # four hard fingers under a box (normals +z into it): holding weight plus small tilting torques, the min-norm
    # distribution pushes up at every corner and is inside every cone, so the internal-force cost keeps it
    cs = [PointContact([0.0, 0.0, 1.0], mu=0.5, facets=8) for _ in range(4)]
    ps = [np.array([sx * 0.2, sy * 0.1, -0.05]) for sx in (-1, 1) for sy in (-1, 1)]
    G = grasp_matrix(ps, cs)
    w = np.array([0.3, -0.2, 40.0, 0.5, -0.8, 0.02])
    x_mn = pinv_solution(G, w)
    pre = friction_margins(x_mn, cs)
    assert pre.min_tangential > 1.0  # precondition: min-norm strictly feasible
    res = solve_internal_forces(w=w, G=G, contacts=cs, solver=solver)
    assert res.found
    np.testing.assert_allclose(res.F_e, x_mn, atol=1e-6)
    np.testing.assert_allclose(res.F_int, 0.0, atol=1e-6)


def test_reference_internal_force_gives_mic_formula() -> None:
    # with no active constraint the QP returns MIC's G# w + (1 - G# G) F_int (hard fingers: no soft-finger
    # equalities)
    cs, ps = three_fingers()
    G = grasp_matrix(ps, cs)
    w = np.array([0.5, 0.2, 10.0, 0.0, 0.3, 0.05])
    F_int = squeeze_reference(cs, 30.0)
    res = solve_internal_forces(w=w, G=G, contacts=cs, F_int=F_int, solver="quadprog")
    assert res.found
    expected = pinv_solution(G, w, F_int)
    assert friction_margins(expected, cs).min_tangential > 1.0  # precondition: nothing active
    np.testing.assert_allclose(res.F_e, expected, atol=1e-9)
    assert np.all(res.friction_margins.normal_force > 25.0)


@pytest.mark.parametrize("solver", SOLVERS)
def test_infeasible_is_flagged_with_min_norm_fallback(solver: str) -> None:
    # mu = 0.05 and f_n <= 50 N can hold at most 2 * 0.05 * 50 = 5 N of weight: 100 N is infeasible
    cs, ps = two_palms(mu=0.05, f_max=50.0)
    G = grasp_matrix(ps, cs)
    w = np.array([0.0, 0.0, 100.0, 0.0, 0.0, 0.0])
    res = solve_internal_forces(w=w, G=G, contacts=cs, solver=solver)
    assert not res.found and res.fallback
    assert "fallback" in res.reason and "friction" in res.reason
    np.testing.assert_allclose(res.F_e, pinv_solution(G, w), atol=1e-9)
    assert np.all(np.isfinite(res.F_e)) and np.all(np.isfinite(res.friction_margins.tangential))
    assert res.equality_residual < TOL_W  # the fallback still delivers w
    assert res.friction_margins.min_tangential < 0


def test_w_outside_range_of_G_falls_back() -> None:
    # two hard fingers on the x axis cannot produce a torque about that axis
    cs = [PointContact([1.0, 0.0, 0.0], mu=0.5), PointContact([-1.0, 0.0, 0.0], mu=0.5)]
    ps = [np.array([-0.2, 0.0, 0.0]), np.array([0.2, 0.0, 0.0])]
    G = grasp_matrix(ps, cs)
    res = solve_internal_forces(w=np.array([0.0, 0.0, 1.0, 0.5, 0.0, 0.0]), G=G, contacts=cs)
    assert res.fallback and not res.found
    assert res.equality_residual == pytest.approx(0.5, abs=1e-9)  # least squares: the x torque is missing
    # in range: the rank-deficient G is handled by every backend
    for solver in SOLVERS:
        r = solve_internal_forces(w=np.array([0.0, 0.0, 1.0, 0.0, 0.1, 0.0]), G=G, contacts=cs, solver=solver)
        assert r.found, (solver, r.reason)
        assert_physical(r, G, np.array([0.0, 0.0, 1.0, 0.0, 0.1, 0.0]), cs)


def test_planar_contacts() -> None:
    cs = [PointContact([1.0, 0.0], mu=0.4, f_min=1.0), PointContact([-1.0, 0.0], mu=0.4, f_min=1.0)]
    ps = [np.array([-0.3, 0.0]), np.array([0.3, 0.0])]
    theta = 0.3
    R = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    G = grasp_matrix([R @ p for p in ps], cs)
    w = np.array([2.0, 9.0, 0.4])
    res = solve_internal_forces(w=w, G=G, contacts=cs, rotation=theta)
    assert res.found
    assert_physical(res, G, w, cs, R)
    qp = InternalForceQP(cs)
    np.testing.assert_allclose(qp.solve(w, G, rotation=R).F_e, res.F_e, atol=1e-7)


# --- torque limits --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("solver", ["osqp", "quadprog"])
def test_torque_limits_respected(solver: str, rng: np.random.Generator) -> None:
    # arm 0's first joint torque is its palm's normal force (plus small random couplings); the squeeze reference
    # asks 60 N, the 40 N m limit caps it, friction (20 N of weight, mu 0.5) needs only about 22 N
    cs, ps = two_palms()
    G = grasp_matrix(ps, cs)
    w = np.array([0.0, 0.0, 20.0, 0.0, 0.4, 0.0])
    JT0 = 0.01 * rng.standard_normal((7, 6))
    JT0[0, :3] += cs[0].normal
    JT1 = 0.3 * rng.standard_normal((7, 6))
    F_int = squeeze_reference(cs, 60.0)
    free = solve_internal_forces(w=w, G=G, contacts=cs, F_int=F_int, solver=solver)
    assert free.found and np.max(np.abs(JT0 @ free.wrenches[0])) > 55.0
    tls = [TorqueLimit(JT0, np.zeros(7), 40.0), TorqueLimit(JT1, np.full(7, 0.5), 1000.0)]
    res = solve_internal_forces(w=w, G=G, contacts=cs, F_int=F_int, torque_limits=tls, solver=solver)
    assert res.found, res.reason
    assert_physical(res, G, w, cs)
    tau0 = JT0 @ res.wrenches[0]
    assert np.max(np.abs(tau0)) == pytest.approx(40.0, abs=1e-6)  # the limit is active and respected
    qp = InternalForceQP(cs, torque_dofs=[7, 7])
    np.testing.assert_allclose(qp.solve(w, G, F_int=F_int, torque_limits=tls).F_e, res.F_e, atol=1e-6)
    # the same with the object turned: the persistent path rotates the Jacobian rows into the object frame
    R = rot_z(0.4)
    G_R = grasp_matrix([R @ p for p in ps], cs)
    F_R = squeeze_reference(cs, 60.0, R)
    plain_R = solve_internal_forces(w=w, G=G_R, contacts=cs, rotation=R, F_int=F_R, torque_limits=tls, solver=solver)
    fast_R = qp.solve(w, G_R, rotation=R, F_int=F_R, torque_limits=tls)
    assert plain_R.found and fast_R.found
    np.testing.assert_allclose(fast_R.F_e, plain_R.F_e, atol=1e-6)
    assert np.max(np.abs(JT0 @ fast_R.wrenches[0])) <= 40.0 + 1e-6
    # a 5 N m cap leaves f_n <= about 5 N, too little to hold 20 N with mu 0.5: flagged (feasible without it)
    tight = [TorqueLimit(JT0, np.zeros(7), 5.0), None]
    bad = solve_internal_forces(w=w, G=G, contacts=cs, torque_limits=tight, solver=solver)
    assert bad.fallback and not bad.found and "fallback" in bad.reason


# --- errors ---------------------------------------------------------------------------------------------------


def test_problem_is_a_qpsolvers_problem() -> None:
    cs, ps = two_palms()
    G = grasp_matrix(ps, cs)
    w = np.array([0.0, 0.0, 10.0, 0.0, 0.0, 0.0])
    prob = build_internal_force_problem(w, G, cs)
    assert isinstance(prob, qpsolvers.Problem)
    sol = qpsolvers.solve_problem(prob, solver="quadprog")
    assert sol.found and sol.x is not None
    np.testing.assert_allclose(G @ sol.x, w, atol=1e-9)
    res = solve_internal_forces(prob, solver="osqp")  # dense problem handed to a sparse backend
    np.testing.assert_allclose(res.F_e, sol.x, atol=1e-6)


def test_unknown_solver_lists_installed() -> None:
    cs, ps = two_palms()
    with pytest.raises(SolverError, match=r"installed qpsolvers backends: .*osqp") as e:
        solve_internal_forces(w=np.zeros(6), G=grasp_matrix(ps, cs), contacts=cs, solver="gurobi")
    assert "osqp" in e.value.available


def test_wrong_w_shape() -> None:
    cs, ps = two_palms()
    with pytest.raises(ShapeError, match="w must have shape"):
        InternalForceQP(cs).solve(np.zeros(5), grasp_matrix(ps, cs))


def test_wrong_G_shape() -> None:
    cs, ps = two_palms()
    with pytest.raises(ShapeError, match="G must have shape"):
        solve_internal_forces(w=np.zeros(6), G=grasp_matrix(ps, cs)[:, :9], contacts=cs)


def test_mixed_planar_and_spatial() -> None:
    with pytest.raises(InvalidInputError, match="all spatial"):
        InternalForceQP([PointContact([1.0, 0.0], mu=0.5), PointContact([1.0, 0.0, 0.0], mu=0.5)])


def test_weight_not_spd() -> None:
    cs, _ = two_palms()
    with pytest.raises(NotPositiveDefiniteError, match="weight"):
        InternalForceQP(cs, weight=-np.ones(12))


def test_torque_limit_wrong_columns() -> None:
    cs, ps = two_palms()
    tl = TorqueLimit(np.ones((7, 3)), np.zeros(7), 10.0)
    with pytest.raises(ShapeError, match=r"torque_limits\[0\].jacobian_T"):
        solve_internal_forces(w=np.zeros(6), G=grasp_matrix(ps, cs), contacts=cs, torque_limits=[tl, None])


def test_torque_limit_nonpositive() -> None:
    with pytest.raises(InvalidInputError, match="tau_max must be > 0"):
        TorqueLimit(np.ones((7, 6)), np.zeros(7), 0.0)


def test_torque_limits_not_declared_in_fast_path() -> None:
    cs, ps = two_palms()
    tl = TorqueLimit(np.ones((7, 6)), np.zeros(7), 10.0)
    with pytest.raises(ShapeError, match="torque_dofs"):
        InternalForceQP(cs).solve(np.zeros(6), grasp_matrix(ps, cs), torque_limits=[tl, None])


def test_problem_and_inputs_both_given() -> None:
    cs, ps = two_palms()
    G = grasp_matrix(ps, cs)
    prob = build_internal_force_problem(np.zeros(6), G, cs)
    with pytest.raises(InvalidInputError, match="not both"):
        solve_internal_forces(prob, w=np.zeros(6), G=G, contacts=cs)


def test_nan_in_w() -> None:
    cs, ps = two_palms()
    with pytest.raises(InvalidInputError, match="w contains non-finite"):
        InternalForceQP(cs).solve(np.full(6, np.nan), grasp_matrix(ps, cs), rotation=np.eye(3))


def test_nan_in_rotation() -> None:
    cs, ps = two_palms()
    R = np.eye(3)
    R[0, 1] = np.nan
    with pytest.raises(InvalidInputError, match="rotation contains non-finite"):
        InternalForceQP(cs).solve(np.zeros(6), grasp_matrix(ps, cs), rotation=R)


def test_bad_osqp_setting_in_fast_path() -> None:
    cs, ps = two_palms()
    with pytest.raises(SolverError, match="OSQP setup failed"):
        InternalForceQP(cs, settings={"no_such_setting": 1}).solve(np.zeros(6), grasp_matrix(ps, cs))


def test_results_are_complete_and_frozen() -> None:
    import dataclasses

    cs, ps = two_palms()
    G = grasp_matrix(ps, cs)
    w = np.array([0.0, 0.0, 10.0, 0.0, 0.0, 0.0])
    qp = InternalForceQP(cs)
    for res in (qp.solve(w, G), qp.solve(w, G), solve_internal_forces(w=w, G=G, contacts=cs)):
        assert all(hasattr(res, f.name) for f in dataclasses.fields(res))
        with pytest.raises(dataclasses.FrozenInstanceError):
            res.found = False  # type: ignore[misc]
        np.testing.assert_allclose(G @ res.F_int, 0.0, atol=1e-9)
        np.testing.assert_allclose(res.F_e - res.F_int, pinv_solution(G, w), atol=1e-9)
