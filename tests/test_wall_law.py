"""The public penalty-wall law (Wall.contact_forces) equals what the plant applies at every contact point."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.exceptions import NonFiniteError, ShapeError
from mic_pin.sim import Wall
from mic_pin.sim.scene import points_in_world


def test_contact_forces_closed_form() -> None:
    wall = Wall(point=np.array([1.0, 0, 0]), normal=np.array([-1.0, 0, 0]), stiffness=1e4, damping=50.0)
    P = np.array([[1.01, 0, 0], [0.99, 0, 0], [1.002, 0.3, 0]])
    V = np.array([[0.1, 0, 0], [0.5, 0, 0], [-1.0, 0, 0]])  # the last one leaves fast: the law does not pull
    F = wall.contact_forces(P, V)
    np.testing.assert_allclose(F[0], [-(1e4 * 0.01 + 50.0 * 0.1), 0, 0])
    np.testing.assert_array_equal(F[1], 0.0)  # in front of the wall
    np.testing.assert_array_equal(F[2], 0.0)  # k d - b v_n = 20 - 50 < 0
    fr = Wall(point=np.zeros(3), normal=np.array([0, 0, 1.0]), stiffness=1e3, friction=0.5, friction_velocity=1e-3)
    Ff = fr.contact_forces(np.array([[0, 0, -0.01]]), np.array([[2.0, 0, 0]]))[0]
    assert Ff[2] == pytest.approx(10.0)
    assert Ff[0] == pytest.approx(-0.5 * 10.0 * 2.0 / np.sqrt(4.0 + 1e-6))
    with pytest.raises(ShapeError):
        wall.contact_forces(P, V[:2])
    with pytest.raises(ShapeError):
        wall.contact_forces(np.zeros(3), np.zeros(3))
    with pytest.raises(NonFiniteError):
        wall.contact_forces(P, V * np.nan)


def test_contact_forces_equal_the_plants() -> None:
    from mic_pin.scenarios.wall_tasks import two_panda_wall_task

    task = two_panda_wall_task(wall_damping=200.0)
    wall = task.wall
    assert wall is not None
    sim = task.simulator()
    st = task.initial_state.copy()
    cp = np.asarray(task.scene.contact_points, dtype=float)
    # move the box 5 mm into the wall with a velocity and a spin (the arms follow only approximately: fine here)
    front = points_in_world(st.object_pose, cp) @ -wall.normal
    shift = (float(wall.point @ -wall.normal) - float(np.max(front)) + 0.005) * -wall.normal
    st.object_pose = pin.SE3(st.object_pose.rotation, st.object_pose.translation + shift)
    st.object_twist = np.array([0.05, 0.02, -0.01, 0.1, -0.2, 0.3])
    sim.reset(st)
    ev = sim.evaluate()
    M = sim.state().object_pose
    tw = sim.state().object_twist
    P = points_in_world(M, cp)
    V = tw[:3] + np.cross(tw[3:], P - M.translation)
    F = wall.contact_forces(P, V)
    assert np.count_nonzero(np.linalg.norm(F, axis=1)) >= 2
    np.testing.assert_allclose(F, ev.contact_points, atol=1e-9)
    np.testing.assert_allclose(F.sum(axis=0), ev.contact_force[:3], atol=1e-9)
