"""The internal-force QP's verdicts against independent oracles: an LP (HiGHS) for feasibility, clarabel for optima.

Random problems per contact model (point contacts, soft fingers; 2, 3 or 4 contacts; mu 0.2-1.5; with and without
normal-force bounds and friction margins). For each: the LP oracle (the largest common slack of the inequality rows
subject to G F = w, solved by scipy's HiGHS on the qpsolvers matrices) says feasible or infeasible; every solve path
(stateless OSQP, a fresh persistent workspace, persistent workspaces reused over the whole sequence: the default
``exact_first="auto"``, OSQP first and ``exact_first``; and DAQP's second solve of the problem, on the problem with
its equality rows eliminated when that applies) must agree:
0 false negatives (feasible but not found), 0 false positives (found but outside the constraints, or infeasible but
found), and a found point must be the optimum (clarabel's, cost and wrenches). Boundary problems (|slack| below
1e-5 max(1, |w|)) are skipped. ``MIC_PIN_QP_ORACLE=long`` runs 5,000 problems per model instead of the CI's few
hundred, and prints the counts.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
import qpsolvers
from scipy.optimize import linprog

from mic_pin.internal_forces import InternalForceQP, PointContact, SoftFingerContact, solve_internal_forces
from mic_pin.internal_forces.certify import QPVerdict
from mic_pin.internal_forces.problem import build_internal_force_problem
from tests.qp_helpers import grasp_matrix

LONG = os.environ.get("MIC_PIN_QP_ORACLE", "").strip().lower() == "long"
N_PROBLEMS = 5000 if LONG else 120
BOUNDARY = 1e-5
PATHS = ("stateless", "fresh", "reused", "reused_exact_first", "reused_auto", "reduced")


def random_problem(rng: np.random.Generator, soft: bool) -> tuple[list, np.ndarray, np.ndarray, np.ndarray]:
    """Contacts on a 0.2 m sphere (normals inward), its grasp matrix, a rotation and a random object wrench."""
    nc = int(rng.integers(2, 5))
    mu = float(rng.uniform(0.2, 1.5))
    bounded = bool(rng.integers(0, 2))
    margin = float(rng.uniform(0.0, 3.0)) if rng.integers(0, 2) else 0.0
    f_min = float(rng.uniform(0.0, 20.0)) if bounded else 0.0
    f_max = float(rng.uniform(f_min + 30.0, 300.0)) if bounded else np.inf
    cs: list[PointContact | SoftFingerContact] = []
    ps = []
    for _ in range(nc):
        p = rng.normal(size=3)
        p *= 0.2 / np.linalg.norm(p)
        n = -p / np.linalg.norm(p)
        if soft:
            cs.append(SoftFingerContact(n, mu=mu, gamma=0.02, f_min=f_min, f_max=f_max, margin=margin))
        else:
            cs.append(PointContact(n, mu=mu, f_min=f_min, f_max=f_max, margin=margin))
        ps.append(p)
    G = grasp_matrix(ps, cs)
    w = np.concatenate([rng.normal(scale=20.0, size=3), rng.normal(scale=2.0, size=3)])
    if rng.integers(0, 4):  # mostly in the range of G (two point contacts cannot resist a torque about their axis)
        w = G @ np.linalg.lstsq(G, w, rcond=None)[0]
    return cs, G, w, np.eye(3)


def lp_slack(cs: list, G: np.ndarray, w: np.ndarray) -> float:
    """The oracle: max t s.t. G_in x + t <= h_in, A_eq x = b_eq (HiGHS); -inf when the equalities are inconsistent."""
    pb = build_internal_force_problem(w, G, cs)
    r = pb.grasp_matrix_rank  # pb.A: G reduced to its range, then the contact equalities: use the full G x = w
    Gi, h, A_, b_ = np.asarray(pb.G), np.asarray(pb.h), np.asarray(pb.A), np.asarray(pb.b)
    A, b = np.vstack([G, A_[r:]]), np.concatenate([w, b_[r:]])
    n = pb.P.shape[0]
    c = np.zeros(n + 1)
    c[-1] = -1.0
    res = linprog(
        c,
        A_ub=np.hstack([Gi, np.ones((Gi.shape[0], 1))]),
        b_ub=h,
        A_eq=np.hstack([A, np.zeros((A.shape[0], 1))]),
        b_eq=b,
        bounds=[(None, None)] * n + [(None, 100.0)],
        method="highs",
    )
    if res.status == 2:
        return -np.inf
    assert res.status == 0, res.message
    return float(res.x[-1])


def _cost(x: np.ndarray) -> float:
    return 0.5 * float(x @ x)


def run_oracle(soft: bool, n: int, seed: int) -> dict[str, int]:
    rng = np.random.default_rng(seed)
    counts = {"feasible": 0, "infeasible": 0, "boundary": 0, "false_negative": 0, "false_positive": 0, "suboptimal": 0}
    counts.update({f"suboptimal[{p}]": 0 for p in PATHS})
    counts["reduced_used"] = 0
    reused: dict[tuple[int, bool | str], InternalForceQP] = {}
    for _ in range(n):
        cs, G, w, _R = random_problem(rng, soft)
        t = lp_slack(cs, G, w)
        scale = max(1.0, float(np.abs(w).max()))
        if abs(t) <= BOUNDARY * scale:
            counts["boundary"] += 1
            continue
        feasible = t > 0.0
        counts["feasible" if feasible else "infeasible"] += 1
        for ef in (False, True, "auto"):
            key = (len(cs), ef)
            if key not in reused or reused[key].contacts != tuple(cs):
                reused[key] = InternalForceQP(cs, exact_first=ef)
        twice = InternalForceQP(cs, reuse_active_set=False, exact_first=True)
        twice.solve(w, G)  # (the grasp rows seen once: the second solve uses the reduction when it applies)
        results = [
            solve_internal_forces(w=w, G=G, contacts=cs),
            InternalForceQP(cs).solve(w, G),
            reused[len(cs), False].solve(w, G),
            reused[len(cs), True].solve(w, G),
            reused[len(cs), "auto"].solve(w, G),
            twice.solve(w, G),
        ]
        red = twice._reduction
        counts["reduced_used"] += red is not None and red.N is not None
        ref = solve_internal_forces(w=w, G=G, contacts=cs, solver="clarabel") if feasible else None
        for path, res in zip(PATHS, results):
            if feasible and not res.found:
                counts["false_negative"] += 1
            if res.found and (not feasible or res.constraint_violation > 1e-6 * scale):
                counts["false_positive"] += 1
            if not feasible and res.verdict is not QPVerdict.INFEASIBLE:
                counts["false_positive"] += 1
            if res.found and ref is not None and ref.found:
                c0 = _cost(ref.F_e)
                if _cost(res.F_e) > c0 + 1e-7 * (1.0 + c0) or np.abs(res.F_e - ref.F_e).max() > 1e-4 * scale:
                    counts["suboptimal"] += 1
                    counts[f"suboptimal[{path}]"] += 1
    return counts


@pytest.mark.skipif("clarabel" not in qpsolvers.available_solvers, reason="needs clarabel (the dev extra)")
@pytest.mark.parametrize("soft", [False, True], ids=["point", "soft_finger"])
def test_verdicts_match_the_lp_oracle(soft: bool) -> None:
    counts = run_oracle(soft, N_PROBLEMS, seed=13 + int(soft))
    if LONG:
        print(f"\nQP oracle ({'soft finger' if soft else 'point'}, {N_PROBLEMS} problems): {counts}")
    assert counts["feasible"] > N_PROBLEMS // 5 and counts["infeasible"] > N_PROBLEMS // 10  # both kinds occur
    assert counts["false_negative"] == 0
    assert counts["false_positive"] == 0
    assert counts["suboptimal"] == 0
    assert counts["reduced_used"] > (counts["feasible"] + counts["infeasible"]) // 2  # (the reduced path ran)
