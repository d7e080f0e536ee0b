"""Object dynamics (13a), (13b): against Pinocchio's free-flyer ABA and finite differences of pin.rpy."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.payload import ObjectModel, Payload, object_dynamics
from mic_pin.exceptions import InvalidInputError, ShapeError, SingularityError


def _payload() -> Payload:
    inertia = np.array([[0.30, 0.02, -0.01], [0.02, 0.50, 0.03], [-0.01, 0.03, 0.40]])
    return Payload(mass=2.5, inertia=inertia)


def _random_state(rng: np.random.Generator) -> tuple[pin.SE3, np.ndarray]:
    pose = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3))
    return pose, rng.normal(size=6)


def test_angular_coordinates_match_free_flyer_aba(rng: np.random.Generator) -> None:
    pl = _payload()
    model = pin.Model()
    jid = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "object")
    model.appendBodyToJoint(jid, pin.Inertia(pl.mass, np.zeros(3), pl.inertia), pin.SE3.Identity())
    model.gravity = pin.Motion.Zero()
    data = model.createData()
    for _ in range(5):
        pose, twist = _random_state(rng)
        wrench = rng.normal(size=6) * 3.0
        R = pose.rotation
        q = pin.SE3ToXYZQUAT(pose)
        v_loc = np.concatenate([R.T @ twist[:3], R.T @ twist[3:]])
        tau = np.concatenate([R.T @ wrench[:3], R.T @ wrench[3:]])  # local wrench = generalised force
        acc_loc = pin.aba(model, data, q, v_loc, tau)
        alpha = R @ acc_loc[3:]
        a = R @ (acc_loc[:3] + np.cross(v_loc[3:], v_loc[:3]))  # classical acceleration of the CoM
        dyn = object_dynamics(pl, pose, twist)
        lhs = dyn.M @ np.concatenate([a, alpha]) + dyn.F_omega
        np.testing.assert_allclose(lhs, wrench, atol=1e-10)
        np.testing.assert_allclose(dyn.S, np.eye(3))


def test_euler_coordinates_match_rpy_finite_differences(rng: np.random.Generator) -> None:
    pl = _payload()
    for _ in range(5):
        rpy = rng.uniform(-1.2, 1.2, size=3)
        rpy_d = rng.normal(size=3)
        rpy_dd = rng.normal(size=3)
        p = rng.normal(size=3)

        def omega(
            t: float, rpy: np.ndarray = rpy, rpy_d: np.ndarray = rpy_d, rpy_dd: np.ndarray = rpy_dd
        ) -> np.ndarray:
            d = rpy + rpy_d * t + 0.5 * rpy_dd * t * t
            return pin.rpy.computeRpyJacobian(d, pin.WORLD) @ (rpy_d + rpy_dd * t)

        h = 1e-5
        alpha = (omega(h) - omega(-h)) / (2 * h)
        R = pin.rpy.rpyToMatrix(rpy)
        w = omega(0.0)
        Iw = R @ pl.inertia @ R.T
        torque = Iw @ alpha + np.cross(w, Iw @ w)  # Newton-Euler about the CoM, world frame
        model = ObjectModel(pl, coordinates="euler", gravity=np.zeros(3))
        model.update(pin.SE3(R, p), np.concatenate([np.zeros(3), w]))
        np.testing.assert_allclose(model.rpy, rpy, atol=1e-12)
        np.testing.assert_allclose(model.xdot[3:], rpy_d, atol=1e-12)
        S = model.S
        lhs = model.M[3:, 3:] @ rpy_dd + model.F_omega[3:]
        np.testing.assert_allclose(lhs, S.T @ torque, rtol=1e-6, atol=1e-7)
        # acceleration_to_twist_dot inverts alpha = S rpy_dd + S_dot rpy_d
        np.testing.assert_allclose(
            model.acceleration_to_twist_dot(np.concatenate([np.zeros(3), rpy_dd]))[3:], alpha, rtol=1e-6, atol=1e-7
        )


def test_generalized_roundtrip_and_planar_rows(rng: np.random.Generator) -> None:
    pl = _payload()
    pose, twist = _random_state(rng)
    m = ObjectModel(pl, coordinates="euler")
    m.update(pose, twist)
    w = rng.normal(size=6)
    np.testing.assert_allclose(m.from_generalized(m.to_generalized(w)), w, atol=1e-12)
    planar = ObjectModel(pl, task="planar")
    pose2 = pin.SE3(pin.rpy.rpyToMatrix(0, 0, 0.7), np.array([0.3, 0.1, 0.0]))
    planar.update(pose2, np.array([0.1, -0.2, 0.0, 0.0, 0.0, 1.3]))
    Iw = pose2.rotation @ pl.inertia @ pose2.rotation.T
    np.testing.assert_allclose(planar.M, np.diag([pl.mass, pl.mass, Iw[2, 2]]))
    np.testing.assert_allclose(planar.F_omega, np.zeros(3), atol=1e-12)
    np.testing.assert_allclose(planar.F_o, np.zeros(3))  # horizontal plane: the weight is out of plane


def test_euler_singularity_raises() -> None:
    m = ObjectModel(_payload(), coordinates="euler")
    pose = pin.SE3(pin.rpy.rpyToMatrix(0.1, np.pi / 2, 0.2), np.zeros(3))
    with pytest.raises(SingularityError, match="singular at pitch"):
        m.update(pose, np.zeros(6))


def test_unknown_coordinates_raise() -> None:
    with pytest.raises(InvalidInputError, match="unknown coordinates"):
        ObjectModel(_payload(), coordinates="quaternion")  # type: ignore[arg-type]


def test_unknown_task_raises() -> None:
    with pytest.raises(InvalidInputError, match="unknown object task"):
        ObjectModel(_payload(), task="spatial")  # type: ignore[arg-type]


def test_error_euler_matches_angular_for_small_errors() -> None:
    pl = _payload()
    pose = pin.SE3(pin.rpy.rpyToMatrix(0.2, -0.1, 0.4), np.zeros(3))
    R_des = pin.exp3(np.array([1e-4, -2e-4, 3e-4])) @ pose.rotation
    ang = ObjectModel(pl)
    ang.update(pose, np.zeros(6))
    eu = ObjectModel(pl, coordinates="euler")
    eu.update(pose, np.zeros(6))
    e_a = ang.error(np.zeros(3), R_des, np.zeros(6), np.zeros(6)).e[3:]
    e_e = eu.error(np.zeros(3), R_des, np.zeros(6), np.zeros(6)).e[3:]
    np.testing.assert_allclose(e_a, [1e-4, -2e-4, 3e-4], rtol=1e-6)
    np.testing.assert_allclose(eu.S @ e_e, e_a, rtol=1e-3)  # omega = S delta_dot to first order


def test_set_state_needs_the_euler_state_exactly_in_euler_coordinates() -> None:
    z3, z6, z33 = np.zeros(3), np.zeros(6), np.zeros((3, 3))
    model = ObjectModel(_payload(), coordinates="euler")
    with pytest.raises(InvalidInputError, match="euler coordinates needs the Euler state"):
        model.set_state(z3, np.eye(3), z6, np.zeros((6, 6)), z6, z33)
    angular = ObjectModel(_payload())
    with pytest.raises(InvalidInputError, match="angular coordinates needs no Euler state"):
        angular.set_state(z3, np.eye(3), z6, np.zeros((6, 6)), z6, z33, euler=(z3, z3, z33, z33, z6))
    model.set_state(z3, np.eye(3), z6, np.zeros((6, 6)), z6, z33, euler=(z3, z3, np.eye(3), z33, z6))
    assert model.S is not None and np.array_equal(model.S, np.eye(3))


def test_set_state_on_a_planar_task_keeps_its_rows() -> None:
    """A planar task's state hand-over: M and F_omega on its rows as given, xdot the twist's rows (x, y, theta_z)."""
    model = ObjectModel(_payload(), task="planar")
    twist = np.arange(1.0, 7.0)
    M, F = np.eye(3), np.zeros(3)
    model.set_state(np.zeros(3), np.eye(3), twist, M, F, np.zeros((3, 3)))
    assert model.M is M and model.F_omega is F
    np.testing.assert_array_equal(model.xdot, [1.0, 2.0, 6.0])


def test_set_state_adopts_the_given_arrays(rng: np.random.Generator) -> None:
    """The compiled tick's state hand-over: the arrays as given, no copies."""
    model = ObjectModel(_payload())
    pose, twist = _random_state(rng)
    H = pose.homogeneous
    M, F, Iw = np.zeros((6, 6)), np.zeros(6), np.zeros((3, 3))
    model.set_state(H[:3, 3], H[:3, :3], twist, M, F, Iw)
    np.testing.assert_array_equal(model.position, pose.translation)
    np.testing.assert_array_equal(model.rotation, pose.rotation)
    assert model.twist is twist and model.xdot is twist and model.inertia_world is Iw
    assert model.M is M and model.F_omega is F


def test_snapshot_holds_the_constants() -> None:
    pl = _payload()
    model = ObjectModel(pl, gravity=(0.0, 0.0, -9.81), external_wrench=[1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    snap = model.snapshot()
    assert snap.mass == pl.mass
    np.testing.assert_array_equal(snap.inertia, pl.inertia)
    np.testing.assert_allclose(snap.known_wrench, [1.0, 2.0, 3.0 - 9.81 * pl.mass, 4.0, 5.0, 6.0])
    np.testing.assert_array_equal(snap.known_wrench, model.F_o)


def test_update_with_wrong_twist_size_raises() -> None:
    with pytest.raises(ShapeError, match="twist"):
        ObjectModel(_payload()).update(pin.SE3.Identity(), np.zeros(5))


# ------------------------------------------------------------------------------------ cylinder and bar payloads
def test_cylinder_inertia_matches_the_closed_form_and_pinocchio() -> None:
    m, r, L = 3.0, 0.05, 0.6
    p = Payload.cylinder(m, r, L, name="tube")
    ixx = m * (3 * r**2 + L**2) / 12
    np.testing.assert_allclose(p.inertia, np.diag([ixx, ixx, m * r**2 / 2]), rtol=1e-15)
    np.testing.assert_allclose(p.inertia, pin.Inertia.FromCylinder(m, r, L).inertia, rtol=1e-12)
    assert p.shape is not None and p.name == "tube" and p.mass == m


def test_cylinder_inertia_matches_a_volume_integral() -> None:
    """Midpoint quadrature of the solid cylinder's second moments in cylindrical coordinates."""
    m, r, L = 2.0, 0.1, 0.3
    n = 400
    rr = (np.arange(n) + 0.5) * r / n
    zz = (np.arange(n) + 0.5) * L / n - L / 2
    w_r = rr * (r / n)  # r dr
    vol = np.pi * r**2 * L
    rho = m / vol
    # integrals over theta: int cos^2 = pi, int 1 = 2 pi
    izz = rho * 2 * np.pi * np.sum(w_r * rr**2) * L
    ixx = rho * (np.pi * np.sum(w_r * rr**2) * L + 2 * np.pi * np.sum(w_r) * np.sum(zz**2) * (L / n))
    p = Payload.cylinder(m, r, L)
    assert p.inertia[2, 2] == pytest.approx(izz, rel=1e-5)
    assert p.inertia[0, 0] == pytest.approx(ixx, rel=1e-5)


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_bar_is_a_box_along_its_axis(axis: str) -> None:
    m, L, w, h = 1.5, 1.2, 0.04, 0.02
    p = Payload.bar(m, L, w, h, axis=axis)  # type: ignore[arg-type]
    k = "xyz".index(axis)
    size = [w, h]
    size.insert(k, L)
    assert p.shape is not None
    np.testing.assert_allclose(p.shape.size, size)  # type: ignore[union-attr]
    np.testing.assert_allclose(p.inertia, pin.Inertia.FromBox(m, *size).inertia, rtol=1e-12)
    # slender: the transverse moments tend to m L^2 / 12, the axial one is tiny
    others = [i for i in range(3) if i != k]
    for i in others:
        assert p.inertia[i, i] == pytest.approx(m * L**2 / 12, rel=2e-3)
    assert p.inertia[k, k] == pytest.approx(m * (w**2 + h**2) / 12, rel=1e-12)
    square = Payload.bar(m, L, w, axis=axis)  # type: ignore[arg-type]
    assert square.shape is not None and sorted(square.shape.size) == sorted([L, w, w])  # type: ignore[union-attr]


def test_bar_bad_axis_raises() -> None:
    with pytest.raises(InvalidInputError, match="bar axis must be 'x', 'y' or 'z'"):
        Payload.bar(1.0, 1.0, 0.1, axis="w")  # type: ignore[arg-type]


def test_cylinder_non_positive_radius_raises() -> None:
    from mic_pin.exceptions import NotPositiveError

    with pytest.raises(NotPositiveError, match=r"Cylinder\.radius"):
        Payload.cylinder(1.0, 0.0, 1.0)
