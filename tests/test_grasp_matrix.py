"""Grasp matrix (13c), weighted pseudo-inverse (18) and null-space projector: properties and rank deficiency."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.estimation import ee_wrench_on_object
from mic_pin.core.grasp import Grasp
from mic_pin.core.grasp_matrix import GraspMap, grasp_matrix
from mic_pin.core.payload import ObjectTask
from mic_pin.exceptions import InvalidInputError, NotPositiveDefiniteError, RankDeficientGraspError


def _grasps(rng: np.random.Generator) -> list[Grasp]:
    kinds = ["rigid", "pivot", "rigid"]
    return [
        Grasp(i, pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3) * 0.3), kind=k)  # type: ignore[arg-type]
        for i, k in enumerate(kinds)
    ]


def test_pseudo_inverse_projector_and_internal_forces(rng: np.random.Generator) -> None:
    grasps = _grasps(rng)
    pose = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3))
    A = rng.normal(size=(15, 15))
    W = A @ A.T + 15 * np.eye(15)
    for weights in (None, W):
        gm = grasp_matrix(grasps, pose, weights=weights)
        assert gm.G.shape == (6, 15) and gm.rank == 6 and not gm.rank_deficient
        np.testing.assert_allclose(gm.G @ gm.pinv, np.eye(6), atol=1e-10)
        P = gm.projector
        np.testing.assert_allclose(P @ P, P, atol=1e-10)
        np.testing.assert_allclose(gm.G @ P, 0.0, atol=1e-10)
        Winv = np.eye(15) if weights is None else np.linalg.inv(W)
        np.testing.assert_allclose(gm.pinv, Winv @ gm.G.T @ np.linalg.inv(gm.G @ Winv @ gm.G.T), atol=1e-10)
        w = rng.normal(size=6)
        f = gm.solve(w)
        np.testing.assert_allclose(f, gm.pinv @ w, atol=1e-10)
        f_int = rng.normal(size=15) * 10
        np.testing.assert_allclose(gm.G @ (f + gm.project(f_int)), w, atol=1e-9)
        # the weighted minimum norm: adding any internal force increases f^T W f
        Wm = np.eye(15) if weights is None else W
        g = f + gm.project(f_int)
        assert g @ Wm @ g > f @ Wm @ f


def test_G_is_the_physical_wrench_sum(rng: np.random.Generator) -> None:
    grasps = _grasps(rng)
    pose = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3))
    gm = grasp_matrix(grasps, pose)
    f_e = rng.normal(size=gm.cols)
    points = [pose.translation + r for r in gm.levers]
    total = ee_wrench_on_object(gm.grasp_wrenches(f_e), points, pose.translation)
    np.testing.assert_allclose(gm.G @ f_e, total, atol=1e-12)
    # pivots pass no torque
    assert np.allclose(gm.grasp_wrenches(f_e)[1][3:], 0.0)
    # Euler coordinates premultiply the angular rows by S^T
    S = pin.rpy.computeRpyJacobian(np.array([0.1, 0.2, 0.3]), pin.WORLD)
    ge = GraspMap(grasps).update(pose, S)
    np.testing.assert_allclose(ge.G[3:], S.T @ gm.G[3:], atol=1e-12)


def test_collinear_pivots_report_the_uncontrollable_rotation() -> None:
    grasps = [Grasp(i, pin.SE3(np.eye(3), np.array([x, 0.0, 0.0])), kind="pivot") for i, x in enumerate((-0.3, 0.3))]
    with pytest.raises(RankDeficientGraspError, match=r"rank 5 < 6.*\['rx'\]") as info:
        grasp_matrix(grasps, pin.SE3.Identity())
    assert info.value.rank == 5
    gm = grasp_matrix(grasps, pin.SE3.Identity(), on_rank_deficient="flag")
    assert gm.rank_deficient and gm.rank == 5
    np.testing.assert_allclose(np.abs(gm.uncontrollable[:, 0]), [0, 0, 0, 1, 0, 0], atol=1e-9)
    # the least-squares solution still produces every controllable direction
    w = np.array([1.0, 2.0, 3.0, 0.0, 0.5, -0.7])
    np.testing.assert_allclose(gm.G @ gm.solve(w), w, atol=1e-9)


def test_planar_pivots_of_example_2() -> None:
    grasps = [Grasp(i, pin.SE3(np.eye(3), np.array([x, 0.0, 0.0])), kind="pivot") for i, x in enumerate((-0.3, 0.3))]
    pose = pin.SE3(pin.rpy.rpyToMatrix(0, 0, 0.4), np.array([0.5, 0.5, 0.0]))
    gm = grasp_matrix(grasps, pose, task="planar")
    assert gm.G.shape == (3, 4)
    r = pose.rotation @ np.array([0.3, 0.0, 0.0])
    # rows (fx, fy, nz): nz = r x f for f along world x and y
    np.testing.assert_allclose(gm.G[2, 2:] @ np.linalg.inv(gm.bases[1][:2, :2]), [-r[1], r[0]], atol=1e-12)
    np.testing.assert_allclose(gm.G @ gm.pinv, np.eye(3), atol=1e-12)
    with pytest.raises(RankDeficientGraspError, match=r"\['rz'\]"):  # one pivot at the CoM: no torque
        grasp_matrix([Grasp(0, kind="pivot")], pose, task="planar")
    with pytest.raises(RankDeficientGraspError, match=r"x \+ .* y \+ rz"):  # off the CoM: rotation about it
        grasp_matrix(grasps[:1], pose, task="planar")


def test_bad_task_raises() -> None:
    with pytest.raises(InvalidInputError, match="unknown object task"):
        GraspMap([Grasp(0)], task="3d")  # type: ignore[arg-type]


def test_non_spd_weights_raise() -> None:
    with pytest.raises(NotPositiveDefiniteError, match="weights"):
        GraspMap([Grasp(0)], weights=-np.ones(6))


def test_empty_grasps_raise() -> None:
    with pytest.raises(InvalidInputError, match="non-empty"):
        GraspMap([])


def test_closed_form_path_matches_the_explicit_matrix(rng: np.random.Generator) -> None:
    """Unit weights use G G^T in closed form; W = 2 I (same G#) takes the explicit-G path: same answers."""
    grasps = _grasps(rng)
    pose = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3))
    fast = grasp_matrix(grasps, pose)
    slow = grasp_matrix(grasps, pose, weights=2.0 * np.eye(15))  # a scaled W leaves G# unchanged
    w = rng.normal(size=6)
    np.testing.assert_allclose(fast.solve(w), slow.solve(w), atol=1e-10)
    np.testing.assert_allclose(fast.solve_world(w), slow.solve_world(w), atol=1e-10)
    np.testing.assert_allclose(fast.G, slow.G, atol=1e-14)
    f = rng.normal(size=15)
    np.testing.assert_allclose(fast.to_components(fast.from_components(f)), f, atol=1e-14)
    np.testing.assert_allclose(fast.wrench_sum(fast.from_components(f)), slow.G @ f, atol=1e-12)


def test_internal_norm_matches_the_projector(rng: np.random.Generator) -> None:
    grasps = _grasps(rng)
    pose = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3))
    for weights in (None, 2.0 * np.eye(15)):
        gm = grasp_matrix(grasps, pose, weights=weights)
        f = rng.normal(size=15)
        W = gm.from_components(f)
        assert gm.internal_norm(W) == pytest.approx(float(np.linalg.norm(gm.project(f))), rel=1e-10)
        # a torque on the pivot (grasp 1) is masked out: the same norm as without it, without changing the input
        W_t = W.copy()
        W_t[1, 3:] = rng.normal(size=3) * 5
        held = W_t.copy()
        assert gm.internal_norm_masked(W_t) == pytest.approx(gm.internal_norm(W), rel=1e-10)
        np.testing.assert_array_equal(W_t, held)


def test_to_components_are_the_grasp_frame_wrenches(rng: np.random.Generator) -> None:
    """to_components: each grasp's world wrench (f, n) expressed in its grasp frame R_i = R R_grasp, kept rows."""
    grasps = _grasps(rng)
    pose = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3))
    gm = grasp_matrix(grasps, pose)
    W = rng.normal(size=(3, 6))
    expected = []
    for g, w in zip(grasps, W):
        Ri = pose.rotation @ g.placement.rotation
        loc = np.concatenate([Ri.T @ w[:3], Ri.T @ w[3:]])
        expected.append(loc if g.transmits_torque else loc[:3])
    np.testing.assert_allclose(gm.to_components(W), np.concatenate(expected), atol=1e-12)


@pytest.mark.parametrize("task", ["full", "planar"])
def test_weighted_object_frame_maps_match_the_grasp_matrix(rng: np.random.Generator, task: ObjectTask) -> None:
    """With task weights W the object-frame G#_W (a constant: G = diag(R, R) G_c) and its internal projector give,
    at random poses, what GraspMatrix's Cholesky solve of G W^-1 G^T gives there; they differ from unit weights."""
    grasps = _grasps(rng)
    gmap0 = GraspMap(grasps, task=task)
    k = gmap0.k
    A = rng.normal(size=(k, k))
    gmap = GraspMap(grasps, task=task, weights=A @ A.T + k * np.eye(k))
    of, of0 = gmap.object_frame, gmap0.object_frame
    assert of.pinv is not None and of.internal_masked is not None and of0.pinv is not None
    assert np.abs(of.pinv - of0.pinv).max() > 1e-3
    rows = gmap.rows
    for _ in range(3):
        R = pin.exp3(rng.normal(size=3)) if task == "full" else pin.exp3(np.array([0.0, 0.0, rng.normal()]))
        pose = pin.SE3(R, rng.normal(size=3))
        gm = gmap.update(pose)
        w = rng.normal(size=gmap.m)
        w6 = np.zeros(6)
        w6[rows] = w
        wb = (w6.reshape(2, 3) @ R).reshape(6)[rows]  # X^T w
        world = (of.pinv @ wb).reshape(2 * gmap.n, 3) @ R.T
        np.testing.assert_allclose(world.reshape(gmap.n, 6), gm.from_components(gm.solve(w)), atol=1e-11)
        W = gm.from_components(rng.normal(size=k))
        W[1, 3:] = rng.normal(size=3)  # a torque on the pivot: masked out
        internal = of.internal_masked @ (W.reshape(2 * gmap.n, 3) @ R).reshape(-1)
        assert float(np.linalg.norm(internal)) == pytest.approx(gm.internal_norm_masked(W), rel=1e-10)
