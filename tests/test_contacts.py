"""Tests of mic_pin.internal_forces.contacts: the contact models, their pyramids and friction margins."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mic_pin.exceptions import InvalidInputError, NotPositiveError
from mic_pin.internal_forces import (
    PointContact,
    SoftFingerContact,
    friction_margins,
    solve_internal_forces,
)
from tests.qp_helpers import (
    grasp_matrix,
    rot_z,
    three_fingers,
)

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
