"""Tests of mic_pin.internal_forces.reduced: DAQP on the QP with its equality rows eliminated (null-space basis).

The persistent path's DAQP tick solves the reduced problem when the reduction applies; these tests compare it with
the full problem (DAQP on every row, and quadprog through the plain path) on random problems, check the basis and
the particular solution, when the data are (re)built, and that the reduced point is KKT-tested, not trusted.
"""

from __future__ import annotations

import math
import zlib

import numpy as np
import pytest

import mic_pin.internal_forces.persistent as persistent
from mic_pin.internal_forces import (
    InternalForceQP,
    PointContact,
    SoftFingerContact,
    solve_internal_forces,
    squeeze_reference,
)
from mic_pin.internal_forces.persistent import DAQP_EXACT, EQUALITY_OPTIMUM
from mic_pin.internal_forces.reduced import EqualityReduction
from tests.qp_helpers import grasp_matrix, rot_z, three_fingers, two_palms

pytest.importorskip("daqp")


def demo_hands() -> tuple[list, list[np.ndarray]]:
    """The friction demo's layout: two soft fingers on the box's +-y faces, mu 0.6, f_min 20, f_max 200, margin 5."""
    cs = [
        SoftFingerContact([0.0, s, 0.0], mu=0.6, gamma=0.02, f_min=20.0, f_max=200.0, margin=5.0) for s in (1.0, -1.0)
    ]
    return cs, [np.array([0.0, -0.1, 0.0]), np.array([0.0, 0.1, 0.0])]


def four_points() -> tuple[list, list[np.ndarray]]:
    """Four hard fingers on the side faces of a box, normals to the centre, different friction coefficients."""
    cs, ps = [], []
    for k, mu in enumerate((0.3, 0.5, 0.8, 1.2)):
        a = 0.5 * math.pi * k + 0.2
        p = 0.12 * np.array([math.cos(a), math.sin(a), 0.02 * k])
        cs.append(PointContact(-p / np.linalg.norm(p), mu=mu, f_min=1.0, f_max=150.0, facets=8))
        ps.append(p)
    return cs, ps


LAYOUTS = {"demo": demo_hands, "palms": two_palms, "three": three_fingers, "four": four_points}


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    a, b, c, d = q
    return np.array(
        [
            [a * a + b * b - c * c - d * d, 2 * (b * c - a * d), 2 * (b * d + a * c)],
            [2 * (b * c + a * d), a * a - b * b + c * c - d * d, 2 * (c * d - a * b)],
            [2 * (b * d - a * c), 2 * (c * d + a * b), a * a - b * b - c * c + d * d],
        ]
    )


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_reduced_problem_gives_the_full_problems_solution(name: str) -> None:
    # DAQP at every tick (no active-set reuse), on random wrenches and rotations of a grasp fixed on the object:
    # the reduced problem (after its first tick) and the full one (a twin without the reduction) give the same
    # verdict and the same wrenches, which are quadprog's optimum
    cs, ps = LAYOUTS[name]()
    rng = np.random.default_rng(zlib.crc32(name.encode()))  # (a seed stable across processes: str hash is salted)
    reduced = InternalForceQP(cs, reuse_active_set=False, exact_first=True)
    full = InternalForceQP(cs, reuse_active_set=False, exact_first=True)
    full._reduction = None
    n_found = n_reduced = 0
    n_kinds: dict[str, int] = {}
    for _ in range(60):
        R = random_rotation(rng)
        G = grasp_matrix([R @ p for p in ps], cs)
        w = np.concatenate([rng.normal(scale=12.0, size=3), rng.normal(scale=1.0, size=3)])
        ref = squeeze_reference(cs, 30.0, R) if name in ("demo", "palms") else None
        calls = reduced.daqp_calls
        a = reduced.solve(w, G, rotation=R, F_int=ref)
        b = full.solve(w, G, rotation=R, F_int=ref)
        c = solve_internal_forces(w=w, G=G, contacts=cs, rotation=R, F_int=ref, solver="quadprog")
        assert a.verdict is b.verdict is c.verdict, (a.reason, b.reason, c.reason)
        if a.found:
            n_found += 1
            scale = max(1.0, float(np.abs(w).max()))
            np.testing.assert_allclose(a.F_e, b.F_e, atol=1e-9 * scale)
            np.testing.assert_allclose(a.F_e, c.F_e, atol=1e-7 * scale)
            assert a.equality_residual <= 1e-11 * scale and a.constraint_violation <= 1e-6 * scale
            n_reduced += a.status == EQUALITY_OPTIMUM or (a.status == DAQP_EXACT and reduced.daqp_calls == calls + 1)
            n_kinds[a.status] = n_kinds.get(a.status, 0) + 1
    red = reduced._reduction
    assert red is not None and red.N is not None and red.builds == 1  # (the object-frame grasp rows are constant)
    assert n_found >= 20 and n_reduced >= n_found - 1  # (the first tick solves the full problem)
    if name == "demo":  # (both: interior optima without a DAQP call, and DAQP's solves)
        assert n_kinds.get(EQUALITY_OPTIMUM, 0) >= 5 and n_kinds.get(DAQP_EXACT, 0) >= 5, n_kinds


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_basis_and_particular_solution(name: str) -> None:
    # N: orthonormal, in the null space of the equality rows; y_p solves them; the reduced bounds are the rows'
    # bounds shifted by A_I y_p; the reduced gradient is N^T P (y_p - ref)
    cs, ps = LAYOUTS[name]()
    rng = np.random.default_rng(3)
    qp = InternalForceQP(cs, reuse_active_set=False, exact_first=True)
    R = random_rotation(rng)
    G = grasp_matrix([R @ p for p in ps], cs)
    for _ in range(2):  # (the data are computed when the grasp rows are seen a second time)
        qp.solve(np.array([1.0, -2.0, 25.0, 0.2, 0.1, -0.1]), G, rotation=R)
    red = qp._reduction
    assert red is not None and red.N is not None
    A, lo, hi = qp._A, qp._lo, qp._hi
    L = qp._layout
    A_E, A_I = A[L.eq_rows], A[red.ineq]
    N = red.N
    assert N.shape == (L.n, L.n - len(L.eq_rows))
    np.testing.assert_allclose(N.T @ N, np.eye(N.shape[1]), atol=1e-12)
    assert np.abs(A_E @ N).max() <= 1e-12 * max(1.0, np.abs(A_E).max())
    b_G = rng.normal(size=L.rows) * 10.0
    ref = rng.normal(size=L.n) * 5.0
    red.data(b_G, ref)
    y_p = red.y_p.copy()
    b_E = lo[L.eq_rows].copy()
    b_E[: L.rows] = b_G
    np.testing.assert_allclose(A_E @ y_p, b_E, atol=1e-12 * 10.0 * max(1.0, np.abs(A_E).max()))
    np.testing.assert_allclose(y_p, np.linalg.pinv(A_E) @ b_E, atol=1e-11)  # (the minimum-norm one)
    big = np.abs(hi[red.ineq]) >= 1e29
    np.testing.assert_allclose(red.upper[~big], (hi[red.ineq] - A_I @ y_p)[~big], atol=1e-10)
    np.testing.assert_allclose(red.lower, lo[red.ineq] - A_I @ y_p, atol=1e-10)
    np.testing.assert_allclose(red.f, N.T @ L.Q @ (y_p - ref), atol=1e-10)
    np.testing.assert_allclose(red.H, N.T @ L.Q @ N, atol=1e-12)
    np.testing.assert_allclose(red.AN, A_I @ N, atol=1e-12)
    red.data(b_G, None)  # (no reference)
    np.testing.assert_allclose(red.f, N.T @ L.Q @ y_p, atol=1e-10)


def test_data_computed_once_per_grasp_and_not_for_moving_grasp_points() -> None:
    # a grasp fixed on the object: its object-frame rows are constant (to rounding) whatever the rotation, so the
    # basis is computed once; grasp points moving at every tick: never (the full problem is solved), and the answers
    # are the optimum either way
    cs, ps = demo_hands()
    rng = np.random.default_rng(11)
    fixed = InternalForceQP(cs, reuse_active_set=False, exact_first=True)
    moving = InternalForceQP(cs, reuse_active_set=False, exact_first=True)
    for _ in range(25):
        R = random_rotation(rng)
        w = np.concatenate([rng.normal(scale=10.0, size=3), rng.normal(scale=1.0, size=3)])
        G = grasp_matrix([R @ p for p in ps], cs)
        Gm = grasp_matrix([R @ (p + 1e-3 * rng.normal(size=3)) for p in ps], cs)
        ref = squeeze_reference(cs, 50.0, R)
        for qp, g in ((fixed, G), (moving, Gm)):
            res = qp.solve(w, g, rotation=R, F_int=ref)
            exact = solve_internal_forces(w=w, G=g, contacts=cs, rotation=R, F_int=ref, solver="quadprog")
            assert res.verdict is exact.verdict
            if res.found:
                np.testing.assert_allclose(res.F_e, exact.F_e, atol=1e-7 * max(1.0, float(np.abs(w).max())))
    assert fixed._reduction is not None and fixed._reduction.builds == 1
    assert moving._reduction is not None and moving._reduction.builds == 0


def test_rank_deficient_equalities_solve_the_full_problem() -> None:
    # two hard fingers on the x axis: G has rank 5, the reduction does not apply (the full chain decides), and the
    # answers are still the optimum (or the same verdict)
    cs = [PointContact([1.0, 0.0, 0.0], mu=0.5, f_min=1.0), PointContact([-1.0, 0.0, 0.0], mu=0.5, f_min=1.0)]
    G = grasp_matrix([np.array([-0.2, 0.0, 0.0]), np.array([0.2, 0.0, 0.0])], cs)
    qp = InternalForceQP(cs, reuse_active_set=False, exact_first=True)
    for k in range(4):
        w = np.array([0.0, 0.1 * k, 1.0 + k, 0.0, 0.1, 0.0])
        res = qp.solve(w, G)
        exact = solve_internal_forces(w=w, G=G, contacts=cs, solver="quadprog")
        assert res.found and exact.found
        np.testing.assert_allclose(res.F_e, exact.F_e, atol=1e-8)
    red = qp._reduction
    assert red is not None and red.builds == 1 and red.N is None and not red.prepare()


def test_no_reduction_with_torque_rows() -> None:
    cs, _ = demo_hands()
    assert InternalForceQP(cs, torque_dofs=[7, 7])._reduction is None


def test_reduced_point_is_kkt_tested_not_trusted(monkeypatch: pytest.MonkeyPatch) -> None:
    # DAQP's reduced point perturbed: it fails the KKT test, so the tick goes to the exact point of DAQP's active set
    # (which is still the optimum); a point that is not finite makes the tick go on to OSQP
    cs, ps = demo_hands()
    R = rot_z(0.4)
    G = grasp_matrix([R @ p for p in ps], cs)
    w = np.array([40.0, -3.0, 30.0, 0.3, -0.2, 0.1])  # (friction rows active: DAQP solves it)
    ref = squeeze_reference(cs, 50.0, R)
    exact = solve_internal_forces(w=w, G=G, contacts=cs, rotation=R, F_int=ref, solver="quadprog")
    qp = InternalForceQP(cs, reuse_active_set=False, exact_first=True)
    qp.solve(w, G, rotation=R, F_int=ref)  # (the grasp rows seen once: the next tick is reduced)
    assert qp.solve(w, G, rotation=R, F_int=ref).status == DAQP_EXACT
    real = persistent.daqp_solve
    tested: list[int] = []

    def perturbed(*args, **kwargs):  # type: ignore[no-untyped-def]
        got = real(*args, **kwargs)
        assert got is not None
        return got[0] + 1e-3, got[1]

    exact_on = qp._exact_on

    def counted(*args, **kwargs):  # type: ignore[no-untyped-def]
        tested.append(1)
        return exact_on(*args, **kwargs)

    monkeypatch.setattr(persistent, "daqp_solve", perturbed)
    monkeypatch.setattr(qp, "_exact_on", counted)
    res = qp.solve(w, G, rotation=R, F_int=ref)
    assert tested and res.found and res.status == DAQP_EXACT
    np.testing.assert_allclose(res.F_e, exact.F_e, atol=1e-7 * 30.0)
    monkeypatch.setattr(persistent, "daqp_solve", lambda *a, **k: (np.array([np.nan, 0.0]), np.zeros(22)))
    calls = qp.daqp_calls
    res = qp.solve(w, G, rotation=R, F_int=ref)
    assert qp.daqp_calls == calls and res.found and res.status != DAQP_EXACT
    np.testing.assert_allclose(res.F_e, exact.F_e, atol=1e-7 * 30.0)


def test_active_set_learned_from_the_reduced_multipliers() -> None:
    # after a reduced DAQP tick the active set is kept from the inequality rows' multipliers: the same problem on
    # the next tick is solved by it (no DAQP call), with the same answer
    cs, ps = demo_hands()
    R = rot_z(-0.7)
    G = grasp_matrix([R @ p for p in ps], cs)
    ref = squeeze_reference(cs, 50.0, R)
    qp = InternalForceQP(cs, exact_first=True)
    rng = np.random.default_rng(2)
    for _ in range(6):
        w = np.concatenate([rng.normal(scale=15.0, size=3), rng.normal(scale=2.0, size=3)])
        first = qp.solve(w, G, rotation=R, F_int=ref)
        calls = qp.daqp_calls
        again = qp.solve(w, G, rotation=R, F_int=ref)
        if first.found and first.status in (DAQP_EXACT, EQUALITY_OPTIMUM):
            assert again.status == "solved (previous active set)" and qp.daqp_calls == calls
            np.testing.assert_allclose(again.F_e, first.F_e, atol=1e-9 * 30.0)
    red = qp._reduction
    assert red is not None and red.builds == 1


def test_planar_reduced_problem_gives_the_full_problems_solution() -> None:
    # three planar hard fingers (6 unknowns, 3 task rows: a 3-dimensional null space), random yaw and wrenches
    cs, ps = [], []
    for k in range(3):
        ang = 2.0 * math.pi * k / 3.0 + 0.1
        p = 0.2 * np.array([math.cos(ang), math.sin(ang)])
        cs.append(PointContact(-p / np.linalg.norm(p), mu=0.5, f_min=1.0, f_max=100.0))
        ps.append(p)
    rng = np.random.default_rng(8)
    reduced = InternalForceQP(cs, reuse_active_set=False, exact_first=True)
    full = InternalForceQP(cs, reuse_active_set=False, exact_first=True)
    full._reduction = None
    n_found = 0
    for _ in range(40):
        th = float(rng.uniform(-3.0, 3.0))
        R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
        G = grasp_matrix([R @ p for p in ps], cs)
        w = np.concatenate([rng.normal(scale=10.0, size=2), rng.normal(scale=0.5, size=1)])
        a = reduced.solve(w, G, rotation=R)
        b = full.solve(w, G, rotation=R)
        c = solve_internal_forces(w=w, G=G, contacts=cs, rotation=R, solver="quadprog")
        assert a.verdict is b.verdict is c.verdict
        if a.found:
            n_found += 1
            np.testing.assert_allclose(a.F_e, b.F_e, atol=1e-9 * max(1.0, float(np.abs(w).max())))
            np.testing.assert_allclose(a.F_e, c.F_e, atol=1e-7 * max(1.0, float(np.abs(w).max())))
    red = reduced._reduction
    assert red is not None and red.N is not None and red.N.shape == (6, 3) and red.builds == 1
    assert n_found >= 10


def test_restore_brings_the_reduction_back() -> None:
    # snapshot, ticks on other grasp rows (the reduction moves to them), restore: the next tick is answered exactly
    # as by a twin that never saw those ticks (the same path, bit for bit); reset: as by a fresh instance
    cs, ps = demo_hands()
    rng = np.random.default_rng(4)
    R = rot_z(0.9)
    G = grasp_matrix([R @ p for p in ps], cs)
    G_other = grasp_matrix([R @ (p + np.array([0.0, 0.0, 0.02])) for p in ps], cs)
    ref = squeeze_reference(cs, 50.0, R)
    a = InternalForceQP(cs, reuse_active_set=False, exact_first=True)
    b = InternalForceQP(cs, reuse_active_set=False, exact_first=True)
    for _ in range(3):
        w = np.concatenate([rng.normal(scale=15.0, size=3), rng.normal(scale=2.0, size=3)])
        a.solve(w, G, rotation=R, F_int=ref)
        b.solve(w, G, rotation=R, F_int=ref)
    state = a.snapshot()
    for _ in range(3):
        a.solve(np.concatenate([rng.normal(scale=15.0, size=3), [0.1, 0.0, 0.0]]), G_other, rotation=R, F_int=ref)
    assert a._reduction is not None and a._reduction.builds == 2
    a.restore(state)
    for _ in range(5):
        w = np.concatenate([rng.normal(scale=15.0, size=3), rng.normal(scale=2.0, size=3)])
        ra, rb = a.solve(w, G, rotation=R, F_int=ref), b.solve(w, G, rotation=R, F_int=ref)
        assert ra.status == rb.status and np.array_equal(ra.F_e, rb.F_e)
    a.reset()
    fresh = InternalForceQP(cs, reuse_active_set=False, exact_first=True)
    for _ in range(3):
        w = np.concatenate([rng.normal(scale=15.0, size=3), rng.normal(scale=2.0, size=3)])
        ra, rf = a.solve(w, G, rotation=R, F_int=ref), fresh.solve(w, G, rotation=R, F_int=ref)
        assert ra.status == rf.status and np.array_equal(ra.F_e, rf.F_e)


def test_equality_optimum_is_kkt_tested_not_trusted(monkeypatch: pytest.MonkeyPatch) -> None:
    # an interior problem (no inequality row active): the equality rows' own optimum is the answer, with no DAQP
    # call; with that point perturbed (its slacks left as they were) it fails the KKT test and DAQP solves the tick
    cs, ps = demo_hands()
    R = rot_z(-0.3)
    G = grasp_matrix([R @ p for p in ps], cs)
    w = np.array([1.0, -2.0, 20.0, 0.1, 0.0, 0.05])
    ref = squeeze_reference(cs, 50.0, R)
    exact = solve_internal_forces(w=w, G=G, contacts=cs, rotation=R, F_int=ref, solver="quadprog")
    qp = InternalForceQP(cs, reuse_active_set=False, exact_first=True)
    qp.solve(w, G, rotation=R, F_int=ref)
    calls = qp.daqp_calls
    res = qp.solve(w, G, rotation=R, F_int=ref)
    assert res.status == EQUALITY_OPTIMUM and qp.daqp_calls == calls
    np.testing.assert_allclose(res.F_e, exact.F_e, atol=1e-9 * 20.0)
    real, real_stacked = EqualityReduction.data, EqualityReduction.data_stacked

    def shifted(self: EqualityReduction, b_G: np.ndarray, ref: np.ndarray | None) -> None:
        real(self, b_G, ref)
        self.y_u += 1e-4

    def shifted_stacked(self: EqualityReduction, v: np.ndarray) -> None:
        real_stacked(self, v)
        self.y_u += 1e-4

    monkeypatch.setattr(EqualityReduction, "data", shifted)
    monkeypatch.setattr(EqualityReduction, "data_stacked", shifted_stacked)
    res = qp.solve(w, G, rotation=R, F_int=ref)
    assert res.status == DAQP_EXACT and qp.daqp_calls == calls + 1
    np.testing.assert_allclose(res.F_e, exact.F_e, atol=1e-7 * 20.0)
