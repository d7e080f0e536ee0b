"""Tests of mic_pin.internal_forces: contact models, the internal-force QP, its fallback and its fast path.

The grasp matrix is built here from its definition, G_i = [[I, 0], [[r_i]x, I]] B_i (B_i = [I3; 0] for a point
contact, I6 for a soft finger), independently of mic_pin.core.grasp_matrix.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import qpsolvers

from mic_pin.exceptions import InvalidInputError, NotPositiveDefiniteError, NotPositiveError, ShapeError, SolverError
from mic_pin.internal_forces import (
    InternalForceQP,
    InternalForceResult,
    PointContact,
    SoftFingerContact,
    TorqueLimit,
    build_internal_force_problem,
    friction_margins,
    solve_internal_forces,
    squeeze_reference,
)

SOLVERS = [s for s in ("osqp", "daqp", "quadprog", "proxqp", "clarabel") if s in qpsolvers.available_solvers]
TOL_W = 1e-8  # the object wrench must be delivered to this [N, N m]
TOL_CONE = 1e-7  # numerical slack on the true cone [N]


def skew(r: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def grasp_matrix(points: list[np.ndarray], contacts: list) -> np.ndarray:
    """G from its definition, world-aligned, moments about the origin (the CoM)."""
    blocks = []
    for r, c in zip(points, contacts):
        if c.planar:
            blocks.append(np.array([[1.0, 0.0], [0.0, 1.0], [-r[1], r[0]]]))
        else:
            T = np.eye(6)
            T[3:, :3] = skew(r)
            blocks.append(T if c.dim == 6 else T[:, :3])
    return np.hstack(blocks)


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def two_palms(mu: float = 0.5, f_max: float = 200.0) -> tuple[list, list[np.ndarray]]:
    """Two soft fingers pressing a 0.4 m box from -x and +x (normals into the box)."""
    cs = [
        SoftFingerContact([1.0, 0.0, 0.0], mu=mu, gamma=0.02, f_min=1.0, f_max=f_max),
        SoftFingerContact([-1.0, 0.0, 0.0], mu=mu, gamma=0.02, f_min=1.0, f_max=f_max),
    ]
    return cs, [np.array([-0.2, 0.0, 0.0]), np.array([0.2, 0.0, 0.0])]


def three_fingers(mu: float = 0.6) -> tuple[list, list[np.ndarray]]:
    """Three hard fingers on the side faces of a box, 120 degrees apart, normals pointing to the centre."""
    cs, ps = [], []
    for k in range(3):
        a = 2.0 * math.pi * k / 3.0
        p = 0.15 * np.array([math.cos(a), math.sin(a), 0.0])
        cs.append(PointContact(-p / np.linalg.norm(p), mu=mu, f_min=0.5, f_max=300.0, facets=6))
        ps.append(p)
    return cs, ps


def pinv_solution(G: np.ndarray, w: np.ndarray, F_int: np.ndarray | None = None) -> np.ndarray:
    """MIC's formula with the Moore-Penrose pseudo-inverse: G^+ w + (1 - G^+ G) F_int."""
    Gp = np.linalg.pinv(G)
    x = Gp @ w
    return x if F_int is None else x + (np.eye(G.shape[1]) - Gp @ G) @ F_int


def assert_physical(
    res: InternalForceResult, G: np.ndarray, w: np.ndarray, contacts: list, rotation: np.ndarray | None = None
) -> None:
    """Delivers w, every contact inside its TRUE cone and normal bounds, no NaN."""
    assert np.all(np.isfinite(res.F_e))
    assert np.max(np.abs(G @ res.F_e - w)) < TOL_W
    m = friction_margins(res.wrenches, contacts, rotation)  # the exact formula, independently of the solver's
    assert np.all(m.tangential >= -TOL_CONE), m.tangential
    assert np.all(m.torsional >= -TOL_CONE), m.torsional
    assert np.all(m.tangential_torque <= TOL_CONE)
    for fn, c in zip(m.normal_force, contacts):
        assert c.f_min - TOL_CONE <= fn <= c.f_max + TOL_CONE
    np.testing.assert_allclose(res.friction_margins.tangential, m.tangential, atol=1e-6)
    np.testing.assert_allclose(res.friction_margins.torsional, m.torsional, atol=1e-9)


# --- contact models -------------------------------------------------------------------------------------------


def test_pyramid_is_inscribed_in_the_true_cone(rng: np.random.Generator) -> None:
    c = PointContact([0.0, 0.0, 1.0], mu=0.8, facets=5)
    rows = c.local_rows()[0]
    faces = rows[: c.facets]
    # random forces that satisfy every face lie inside the true cone
    f = rng.uniform(-3.0, 3.0, size=(4000, 3))
    f[:, 2] = rng.uniform(0.0, 3.0, size=4000)
    inside_pyramid = np.all(f @ faces.T <= 0.0, axis=1)
    assert inside_pyramid.sum() > 300
    fin = f[inside_pyramid]
    assert np.all(0.8 * fin[:, 2] - np.linalg.norm(fin[:, :2], axis=1) >= -1e-12)
    # its vertices touch the cone (inscribed, not smaller): margin 0 at the vertex direction between two faces
    theta = math.pi / 5  # between faces 0 and 1
    vertex = np.array([0.8 * math.cos(theta), 0.8 * math.sin(theta), 1.0])
    assert np.max(faces @ vertex) == pytest.approx(0.0, abs=1e-12)
    assert friction_margins(vertex, [c]).tangential[0] == pytest.approx(0.0, abs=1e-12)
    assert friction_margins(np.vstack([vertex, vertex]), [c, c]).tangential == pytest.approx([0.0, 0.0], abs=1e-12)
    assert c.mu_effective == pytest.approx(0.8 * math.cos(math.pi / 5))


def test_margin_on_faces_guarantees_true_cone_margin(rng: np.random.Generator) -> None:
    c = PointContact([0.0, 1.0, 0.0], mu=0.5, facets=4, margin=2.0)
    rows, _, hi = c.local_rows()
    f = rng.uniform(-20.0, 20.0, size=(4000, 3))
    f[:, 1] = rng.uniform(0.0, 60.0, size=4000)
    ok = np.all(f @ rows[:4].T <= hi[:4], axis=1)
    assert ok.sum() > 100
    m = 0.5 * f[ok, 1] - np.linalg.norm(f[ok][:, [0, 2]], axis=1)
    assert np.all(m >= 2.0 - 1e-9)


def test_friction_margins_by_hand() -> None:
    pc = PointContact([0.0, 0.0, 1.0], mu=0.5)
    sf = SoftFingerContact([0.0, 0.0, 1.0], mu=0.5, gamma=0.1)
    m = friction_margins([np.array([3.0, 4.0, 20.0]), np.array([1.0, 0.0, 10.0, 0.3, 0.0, -0.5])], [pc, sf])
    np.testing.assert_allclose(m.normal_force, [20.0, 10.0])
    np.testing.assert_allclose(m.tangential, [10.0 - 5.0, 5.0 - 1.0])
    np.testing.assert_allclose(m.torsional, [1.0 - 0.5])
    np.testing.assert_allclose(m.tangential_torque, [0.3])
    assert m.torsional_index == (1,)
    assert list(m.inside(1e-9)) == [True, False]  # the soft finger cannot transmit the 0.3 N m tilt
    # a pull (negative normal force) is outside the cone
    assert friction_margins(np.array([0.0, 0.0, -1.0]), [pc]).tangential[0] < 0


def test_rotation_maps_object_frame_normals() -> None:
    R = rot_z(0.7)
    local = [PointContact([1.0, 0.0, 0.0], mu=0.4, tangent=[0.0, 1.0, 0.0])]
    world = [PointContact(R @ [1.0, 0.0, 0.0], mu=0.4, tangent=R @ [0.0, 1.0, 0.0])]
    f = np.array([2.0, 0.3, -0.4])
    assert friction_margins(f, local, R).tangential[0] == pytest.approx(friction_margins(f, world).tangential[0])
    cs, ps = three_fingers()
    w = np.array([1.0, -2.0, 9.81, 0.1, 0.0, 0.05])
    G = grasp_matrix([R @ p for p in ps], cs)
    cs_world = [
        PointContact(R @ c.normal, mu=c.mu, f_min=c.f_min, f_max=c.f_max, facets=c.facets, tangent=R @ c.tangents[0])
        for c in cs
    ]
    a = solve_internal_forces(w=w, G=G, contacts=cs, rotation=R, solver="quadprog")
    b = solve_internal_forces(w=w, G=G, contacts=cs_world, solver="quadprog")
    assert a.found and b.found
    np.testing.assert_allclose(a.F_e, b.F_e, atol=1e-9)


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


# --- the persistent path --------------------------------------------------------------------------------------


def test_persistent_matches_plain_over_a_trajectory() -> None:
    cs, ps = three_fingers()
    qp = InternalForceQP(cs)
    worst = 0.0
    for k in range(40):
        R = rot_z(0.02 * k)
        G = grasp_matrix([R @ p for p in ps], cs)
        w = np.array([2.0 * math.sin(0.1 * k), 1.0, 15.0 + k * 0.2, 0.1, -0.05 * math.cos(0.2 * k), 0.02])
        fast = qp.solve(w, G, rotation=R)
        plain = solve_internal_forces(w=w, G=G, contacts=cs, rotation=R)
        assert fast.found and plain.found, (fast.reason, plain.reason)
        assert fast.solver == "osqp (persistent)"
        assert_physical(fast, G, w, cs, R)
        worst = max(worst, float(np.max(np.abs(fast.F_e - plain.F_e))))
    assert worst < 1e-6
    # an infeasible tick falls back, and the next feasible tick recovers
    G = grasp_matrix(ps, cs)
    assert qp.solve(np.array([1e4, 0.0, 0.0, 0.0, 0.0, 0.0]), G).fallback
    assert qp.solve(np.array([0.0, 0.0, 10.0, 0.0, 0.0, 0.0]), G).found


def test_persistent_with_anisotropic_weight() -> None:
    # a world-frame weight that is not invariant under rotations (x, y, z weighted differently) changes OSQP's P
    # in the object frame at every tick; the answer must still match the plain path
    cs, ps = three_fingers()
    weight = np.tile([1.0, 4.0, 0.5], 3)
    qp = InternalForceQP(cs, weight=weight)
    for k in range(5):
        R = rot_z(0.3 * k)
        G = grasp_matrix([R @ p for p in ps], cs)
        w = np.array([1.0, -0.5, 12.0 + k, 0.05, 0.1, 0.0])
        fast = qp.solve(w, G, rotation=R)
        plain = solve_internal_forces(w=w, G=G, contacts=cs, rotation=R, weight=weight, solver="quadprog")
        assert fast.found and plain.found
        np.testing.assert_allclose(fast.F_e, plain.F_e, atol=1e-6)


REUSED = "solved (previous active set)"
CORRECTED = "solved (active set corrected)"


def test_reused_active_set_matches_quadprog_across_active_set_changes() -> None:
    # the weight sweeps from 2 N (only the f_min bounds bind) to 60 N (friction faces bind), with lateral pushes and
    # a squeeze reference on half of the ticks: the active set changes several times. Every tick, whichever branch
    # solved it (previous active set or OSQP), must be the exact QP optimum (quadprog) and physical
    cs, ps = three_fingers(mu=0.4)
    qp = InternalForceQP(cs)
    plain_qp = InternalForceQP(cs, reuse_active_set=False)
    worst, statuses = 0.0, []
    for k in range(60):
        R = rot_z(0.01 * k)
        G = grasp_matrix([R @ p for p in ps], cs)
        fz = 2.0 + 58.0 * (0.5 - 0.5 * math.cos(2.0 * math.pi * k / 60.0))
        w = np.array([3.0 * math.sin(0.3 * k), 1.0, fz, 0.05, -0.1 * math.cos(0.2 * k), 0.02])
        F_int = squeeze_reference(cs, 15.0, R) if (k // 15) % 2 else None
        fast = qp.solve(w, G, rotation=R, F_int=F_int)
        osqp_only = plain_qp.solve(w, G, rotation=R, F_int=F_int)
        exact = solve_internal_forces(w=w, G=G, contacts=cs, rotation=R, F_int=F_int, solver="quadprog")
        assert fast.found and exact.found and osqp_only.found, (fast.reason, exact.reason)
        assert osqp_only.status != REUSED and osqp_only.iterations > 0
        assert_physical(fast, G, w, cs, R)
        worst = max(
            worst, float(np.max(np.abs(fast.F_e - exact.F_e))), float(np.max(np.abs(osqp_only.F_e - exact.F_e)))
        )
        statuses.append(fast.status)
    assert worst < 1e-7
    assert qp.reused_ticks == statuses.count(REUSED)
    assert qp.corrected_ticks == statuses.count(CORRECTED)
    changed = len(statuses) - statuses.count(REUSED)
    assert 3 <= changed <= 40, statuses  # the active set changed, and was mostly reused
    assert qp.corrected_ticks >= 2, statuses  # changes handled by active-set corrections, without OSQP
    assert plain_qp.reused_ticks == 0 and plain_qp.corrected_ticks == 0


def test_stale_active_set_is_not_reused() -> None:
    # 60 N of weight makes the friction faces active; at 2 N only the f_min bounds are: the previous active set's KKT
    # point has multipliers of the wrong sign there (pulling on the friction faces) and must be rejected
    cs, ps = three_fingers(mu=0.4)
    G = grasp_matrix(ps, cs)
    qp = InternalForceQP(cs)
    heavy = np.array([0.5, 0.3, 60.0, 0.0, 0.0, 0.0])
    light = np.array([0.5, 0.3, 2.0, 0.0, 0.0, 0.0])
    first = qp.solve(heavy, G)
    assert first.status != REUSED and first.found
    assert qp.solve(heavy * 1.01, G).status == REUSED  # same active set
    for w in (light, light):
        exact = solve_internal_forces(w=w, G=G, contacts=cs, solver="quadprog")
        res = qp.solve(w, G)
        assert res.found
        np.testing.assert_allclose(res.F_e, exact.F_e, atol=1e-8)
    assert res.status == REUSED  # the second light tick reuses the light active set
    assert qp.reused_ticks == 2
    qp.reset()
    assert qp.solve(light, G).status != REUSED
    # a purely vertical load puts each vertical tangential force on an edge of its 6-facet pyramid: two faces per
    # contact, 6 active faces for 3 internal degrees of freedom (dependent rows, multipliers not unique): the
    # dependent rows are dropped from the reused set (they stay checked for feasibility) and the tick is exact
    vertical = np.array([0.0, 0.0, 60.0, 0.0, 0.0, 0.0])
    exact = solve_internal_forces(w=vertical, G=G, contacts=cs, solver="quadprog")
    statuses: list[str] = []
    for _ in range(3):
        res = qp.solve(vertical * (1.0 + 0.01 * len(statuses)), G)
        exact = solve_internal_forces(w=vertical * (1.0 + 0.01 * len(statuses)), G=G, contacts=cs, solver="quadprog")
        assert res.found
        np.testing.assert_allclose(res.F_e, exact.F_e, atol=1e-8)
        assert_physical(res, G, vertical * (1.0 + 0.01 * len(statuses)), cs)
        statuses.append(res.status)
    assert statuses[0] != REUSED and statuses[1:] == [REUSED, REUSED]


def test_reused_active_set_with_rank_deficient_grasp() -> None:
    # two hard fingers on the x axis: G has rank 5 (no torque about x), so its rows are dependent; in-range
    # wrenches are reused exactly, an out-of-range one still falls back (its residual is checked, not assumed)
    cs = [PointContact([1.0, 0.0, 0.0], mu=0.5, f_min=1.0), PointContact([-1.0, 0.0, 0.0], mu=0.5, f_min=1.0)]
    G = grasp_matrix([np.array([-0.2, 0.0, 0.0]), np.array([0.2, 0.0, 0.0])], cs)
    qp = InternalForceQP(cs)
    for k in range(3):
        w = np.array([0.0, 0.1 * k, 1.0 + k, 0.0, 0.1, 0.0])
        res = qp.solve(w, G)
        exact = solve_internal_forces(w=w, G=G, contacts=cs, solver="quadprog")
        assert res.found and exact.found
        np.testing.assert_allclose(res.F_e, exact.F_e, atol=1e-8)
    assert res.status == REUSED
    out = qp.solve(np.array([0.0, 0.2, 3.0, 0.5, 0.1, 0.0]), G)
    assert out.fallback and not out.found and out.status != REUSED
    assert out.equality_residual == pytest.approx(0.5, abs=1e-9)


def test_reused_active_set_with_changing_torque_jacobians(rng: np.random.Generator) -> None:
    # the arm's Jacobian changes every tick (the constraint matrix changes): the previous active set is solved
    # afresh (no factorisation kept) and must still be the exact optimum, with the 40 N m limit active throughout
    cs, ps = two_palms()
    G = grasp_matrix(ps, cs)
    JT0 = 0.01 * rng.standard_normal((7, 6))
    JT0[0, :3] += cs[0].normal
    JT1 = 0.3 * rng.standard_normal((7, 6))
    F_int = squeeze_reference(cs, 60.0)
    qp = InternalForceQP(cs, torque_dofs=[7, 7])
    for k in range(12):
        J = JT0 * (1.0 + 0.02 * math.sin(0.5 * k))
        tls = [TorqueLimit(J, np.zeros(7), 40.0), TorqueLimit(JT1, np.full(7, 0.5), 1000.0)]
        w = np.array([0.1 * math.sin(0.3 * k), 0.0, 20.0 + 0.2 * k, 0.0, 0.4, 0.0])
        res = qp.solve(w, G, F_int=F_int, torque_limits=tls)
        exact = solve_internal_forces(w=w, G=G, contacts=cs, F_int=F_int, torque_limits=tls, solver="quadprog")
        assert res.found and exact.found
        np.testing.assert_allclose(res.F_e, exact.F_e, atol=1e-8)
        assert np.max(np.abs(J @ res.wrenches[0])) == pytest.approx(40.0, abs=1e-6)
        assert_physical(res, G, w, cs)
    assert qp.reused_ticks >= 9


@pytest.mark.parametrize(("arms", "kind", "ticks"), [(3, "soft", 300), (2, "soft", 100), (4, "point", 100)])
@pytest.mark.parametrize("reuse", [True, False])
def test_persistent_is_the_exact_optimum_on_a_random_walk(arms: int, kind: str, ticks: int, reuse: bool) -> None:
    # contacts around a box, a random walk of w with occasional jumps, a slowly turning object, a squeeze reference
    # on and off: polishing sometimes fails or lands on a degenerate active set there; every accepted tick must still
    # be the QP's optimum (quadprog), not merely a feasible point (with seed 5 and three soft fingers, accepting
    # OSQP's unpolished or non-stationary points gave three ticks off by up to 0.08 N)
    rng = np.random.default_rng(5)
    cs, ps = [], []
    for k in range(arms):
        a = 2.0 * math.pi * k / arms + math.pi
        p = 0.2 * np.array([math.cos(a), math.sin(a), 0.0])
        n = -p / np.linalg.norm(p)
        cs.append(
            SoftFingerContact(n, mu=0.6, gamma=0.03, f_min=2.0, f_max=400.0, facets=8)
            if kind == "soft"
            else PointContact(n, mu=0.6, f_min=2.0, f_max=400.0, facets=8)
        )
        ps.append(p)
    qp = InternalForceQP(cs, reuse_active_set=reuse)
    w, angle, worst = np.array([0.0, 0.0, 30.0, 0.0, 0.0, 0.0]), 0.0, 0.0
    for k in range(ticks):
        w = w + rng.standard_normal(6) * np.array([0.5, 0.5, 1.0, 0.05, 0.05, 0.05])
        if rng.random() < 0.02:
            w = rng.standard_normal(6) * np.array([5.0, 5.0, 20.0, 0.5, 0.5, 0.5]) + [0.0, 0.0, 30.0, 0.0, 0.0, 0.0]
        angle += 0.01 * rng.standard_normal()
        R = rot_z(angle)
        G = grasp_matrix([R @ p for p in ps], cs)
        F_int = squeeze_reference(cs, 20.0, R) if (k // 50) % 2 else None
        res = qp.solve(w, G, rotation=R, F_int=F_int)
        exact = solve_internal_forces(w=w, G=G, contacts=cs, rotation=R, F_int=F_int, solver="quadprog")
        assert res.found == exact.found, (k, res.reason, exact.reason)
        if exact.found:
            worst = max(worst, float(np.max(np.abs(res.F_e - exact.F_e))))
    assert worst < 1e-7
    if reuse:
        assert qp.reused_ticks > ticks // 2 and qp.corrected_ticks > 0
    else:
        assert qp.reused_ticks == qp.corrected_ticks == 0


def test_uncertified_point_goes_to_the_tightened_resolve(monkeypatch: pytest.MonkeyPatch) -> None:
    # without polishing OSQP's point is never certified; with the exact active-set solve switched off the tick must
    # go to the re-solve at 1e-9 and accept its (feasible) point, close to the optimum, and restore the settings
    cs, ps = three_fingers(mu=0.4)
    G = grasp_matrix(ps, cs)
    w = np.array([0.5, 0.3, 30.0, 0.0, 0.05, 0.0])
    exact = solve_internal_forces(w=w, G=G, contacts=cs, solver="quadprog")
    qp = InternalForceQP(cs, settings={"polishing": False}, reuse_active_set=False)
    monkeypatch.setattr(qp, "_exact_on", lambda *args, **kwargs: None)
    tightened: list[bool] = []
    original = qp._tighten

    def recording_tighten(tight: bool) -> None:
        tightened.append(tight)
        original(tight)

    monkeypatch.setattr(qp, "_tighten", recording_tighten)
    res = qp.solve(w, G)
    assert res.found and qp.retries == 1 and tightened == [True, False]
    assert_physical(res, G, w, cs)
    np.testing.assert_allclose(res.F_e, exact.F_e, atol=1e-5)
    assert qp._osqp.solver._solver.get_settings().eps_abs == pytest.approx(1e-3)  # loose again for the next tick
    # with the exact solve back, the same uncertified point is replaced by the exact optimum (no re-solve)
    monkeypatch.undo()
    res = qp.solve(w * 1.01, G)
    assert res.found and qp.retries == 1 and res.status == "solved (exact on OSQP's active set)"
    np.testing.assert_allclose(
        res.F_e, solve_internal_forces(w=w * 1.01, G=G, contacts=cs, solver="quadprog").F_e, atol=1e-9
    )


def test_nan_tick_leaves_the_workspace_usable() -> None:
    cs, ps = two_palms()
    G = grasp_matrix(ps, cs)
    w = np.array([0.0, 1.0, 10.0, 0.0, 0.0, 0.0])
    qp = InternalForceQP(cs)
    before = qp.solve(w, G)
    with pytest.raises(InvalidInputError, match="G contains non-finite"):
        qp.solve(w, np.where(G == 0.0, np.nan, G))
    after = qp.solve(w, G)
    assert after.found
    np.testing.assert_allclose(after.F_e, before.F_e, atol=1e-10)
    assert_physical(after, G, w, cs)
    # a NaN reference while the active set is being reused (the matrix unchanged: no check before the reuse test)
    F_int = squeeze_reference(cs, 10.0)
    assert qp.solve(w, G, F_int=F_int).found and qp.solve(w, G, F_int=F_int).status == REUSED
    with pytest.raises(InvalidInputError, match="F_int contains non-finite"):
        qp.solve(w, G, F_int=np.where(F_int == 0.0, np.nan, F_int))
    res = qp.solve(w, G, F_int=F_int)
    np.testing.assert_allclose(
        res.F_e, solve_internal_forces(w=w, G=G, contacts=cs, F_int=F_int, solver="quadprog").F_e, atol=1e-8
    )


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


# --- errors ---------------------------------------------------------------------------------------------------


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


def test_nonpositive_mu() -> None:
    with pytest.raises(NotPositiveError, match="mu must be > 0"):
        PointContact([0.0, 0.0, 1.0], mu=0.0)


def test_nonpositive_gamma() -> None:
    with pytest.raises(NotPositiveError, match="gamma must be > 0"):
        SoftFingerContact([0.0, 0.0, 1.0], mu=0.5, gamma=-0.1)


def test_f_min_above_f_max() -> None:
    with pytest.raises(InvalidInputError, match="f_max must be >= f_min"):
        PointContact([0.0, 0.0, 1.0], mu=0.5, f_min=10.0, f_max=5.0)


def test_negative_f_min() -> None:
    with pytest.raises(InvalidInputError, match="f_min must be >= 0"):
        PointContact([0.0, 0.0, 1.0], mu=0.5, f_min=-1.0)


def test_too_few_facets() -> None:
    with pytest.raises(InvalidInputError, match="facets must be an integer >= 3"):
        PointContact([0.0, 0.0, 1.0], mu=0.5, facets=2)


def test_zero_normal() -> None:
    with pytest.raises(InvalidInputError, match="non-zero vector"):
        PointContact([0.0, 0.0, 0.0], mu=0.5)


def test_tangent_parallel_to_normal() -> None:
    with pytest.raises(InvalidInputError, match="must not be parallel"):
        PointContact([0.0, 0.0, 1.0], mu=0.5, tangent=[0.0, 0.0, 2.0])


def test_planar_soft_finger() -> None:
    with pytest.raises(InvalidInputError, match="spatial only"):
        SoftFingerContact([1.0, 0.0], mu=0.5)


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
