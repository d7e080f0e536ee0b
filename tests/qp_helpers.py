"""Helpers of the internal-force QP tests: the grasp matrix from its definition, scenes, the physical checks.

The grasp matrix is built here from its definition, G_i = [[I, 0], [[r_i]x, I]] B_i (B_i = [I3; 0] for a point
contact, I6 for a soft finger), independently of mic_pin.core.grasp_matrix.
"""

from __future__ import annotations

import math

import numpy as np
import qpsolvers

from mic_pin.internal_forces import (
    InternalForceResult,
    PointContact,
    SoftFingerContact,
    friction_margins,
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
