"""Tests of mic_pin.internal_forces.persistent: InternalForceQP, its active-set reuse and its OSQP workspace."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mic_pin.exceptions import InvalidInputError
from mic_pin.internal_forces import (
    InternalForceQP,
    PointContact,
    SoftFingerContact,
    TorqueLimit,
    solve_internal_forces,
    squeeze_reference,
)
from mic_pin.internal_forces.certify import QPVerdict
from tests.qp_helpers import (
    assert_physical,
    grasp_matrix,
    rot_z,
    three_fingers,
    two_palms,
)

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


def test_uncertified_point_goes_to_the_exact_chain(monkeypatch: pytest.MonkeyPatch) -> None:
    # without polishing OSQP's point is never certified; with the exact active-set solve switched off the tick must
    # go to the exact chain (daqp, KKT-verified) and return the optimum, its certificate naming the solver
    cs, ps = three_fingers(mu=0.4)
    G = grasp_matrix(ps, cs)
    w = np.array([0.5, 0.3, 30.0, 0.0, 0.05, 0.0])
    exact = solve_internal_forces(w=w, G=G, contacts=cs, solver="quadprog")
    qp = InternalForceQP(cs, settings={"polishing": False}, reuse_active_set=False)
    monkeypatch.setattr(qp, "_exact_on", lambda *args, **kwargs: None)
    res = qp.solve(w, G)
    assert res.found and qp.retries == 1 and res.verdict is QPVerdict.SOLVED
    assert "KKT-verified" in res.certificate
    assert_physical(res, G, w, cs)
    np.testing.assert_allclose(res.F_e, exact.F_e, atol=1e-7)
    # with the exact solve back, the same uncertified point is replaced by the exact optimum (no chain)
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


def test_exact_first_modes_on_unrelated_problems() -> None:
    # independent random wrenches and rotations: the default ("auto") goes to DAQP when the previous active set
    # fails (and, after a run of failures, mostly skips it), False never calls DAQP (corrections, then OSQP), True
    # never corrects; every mode gives the QP's optimum (quadprog) with the same verdict
    cs, ps = three_fingers(mu=0.5)
    rng = np.random.default_rng(17)
    modes: dict[bool | str, InternalForceQP] = {m: InternalForceQP(cs, exact_first=m) for m in ("auto", False, True)}
    for _ in range(40):
        R = rot_z(float(rng.uniform(-3.0, 3.0)))
        G = grasp_matrix([R @ p for p in ps], cs)
        w = np.concatenate([rng.normal(scale=8.0, size=2), [30.0 + 10.0 * rng.normal()], rng.normal(scale=0.3, size=3)])
        exact = solve_internal_forces(w=w, G=G, contacts=cs, rotation=R, solver="quadprog")
        for qp in modes.values():
            res = qp.solve(w, G, rotation=R)
            assert res.found == exact.found, res.reason
            if exact.found:
                np.testing.assert_allclose(res.F_e, exact.F_e, atol=1e-7 * max(1.0, float(np.abs(w).max())))
    auto, osqp_first, daqp_first = modes["auto"], modes[False], modes[True]
    assert auto.daqp_calls > 0 and osqp_first.daqp_calls == 0 and daqp_first.corrected_ticks == 0
    assert auto.osqp_calls < osqp_first.osqp_calls
    with pytest.raises(InvalidInputError, match="exact_first"):
        InternalForceQP(cs, exact_first="yes")
