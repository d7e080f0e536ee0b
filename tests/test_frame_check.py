"""The frame-consistency check: passes on consistent measurements, names the usual body-axis mistakes."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.control import Measurement
from mic_pin.core.frame_check import check_frame_consistency
from mic_pin.core.ft_sensor import STANDARD_GRAVITY
from mic_pin.core.grasp import Grasp
from mic_pin.core.payload import Payload
from mic_pin.core.wrenches import shift_wrench
from mic_pin.exceptions import InvalidInputError, ShapeError

PAYLOAD = Payload(2.5, np.diag([0.02, 0.03, 0.04]))
GRASPS = [
    Grasp(0, pin.SE3(pin.utils.rotate("x", np.pi / 2), np.array([0.0, -0.1, 0.0]))),
    Grasp(1, pin.SE3(pin.utils.rotate("x", -np.pi / 2), np.array([0.0, 0.1, 0.0]))),
]


def _omega(t: float) -> tuple[np.ndarray, np.ndarray]:
    w = np.array([0.6 * np.sin(2 * t), 0.8 * np.cos(1.4 * t), 0.5 + 0.3 * t])
    dw = np.array([1.2 * np.cos(2 * t), -1.12 * np.sin(1.4 * t), 0.3])
    return w, dw


def _rigid_body_measurements(T: int = 400, period: float = 1e-3, sub: int = 10) -> list[Measurement]:
    """A rotating, accelerating box; the two wrist wrenches are exactly what its Newton-Euler motion needs."""
    R = pin.exp3(np.array([0.7, -0.4, 1.1]))
    out = []
    h = period / sub
    m, I = PAYLOAD.mass, PAYLOAD.inertia
    for k in range(T):
        t = k * period
        p = np.array([0.4 + 0.1 * np.sin(t), 0.2 * t**2, 0.3 - 0.05 * np.cos(3 * t)])
        v = np.array([0.1 * np.cos(t), 0.4 * t, 0.15 * np.sin(3 * t)])
        a = np.array([-0.1 * np.sin(t), 0.4, 0.45 * np.cos(3 * t)])
        w, dw = _omega(t)
        Iw = R @ I @ R.T
        F = np.concatenate([m * (a - STANDARD_GRAVITY), Iw @ dw + np.cross(w, Iw @ w)])  # total wrench at the CoM
        pts = [p + R @ g.placement.translation for g in GRASPS]
        w0 = np.array([3.0, 1.0, 20.0, 0.2, -0.1, 0.05])
        w1 = shift_wrench(F - shift_wrench(w0, pts[0], p), p, pts[1])
        out.append(Measurement(t, [np.zeros(1)], [np.zeros(1)], pin.SE3(R, p), np.concatenate([v, w]), [w0, w1]))
        for j in range(sub):  # integrate R with the midpoint omega
            R = pin.exp3(_omega(t + (j + 0.5) * h)[0] * h) @ R
    return out


def _modify(ms: list[Measurement], twist=None, wrenches=None) -> list[Measurement]:  # type: ignore[no-untyped-def]
    out = []
    for m in ms:
        R = m.object_pose.rotation
        tw = twist(m, R) if twist else m.object_twist
        ws = [wrenches(m, R, g, w) for g, w in zip(GRASPS, m.wrist_wrenches)] if wrenches else m.wrist_wrenches
        out.append(Measurement(m.t, m.q, m.v, m.object_pose, tw, ws))
    return out


def test_consistent_measurements_pass() -> None:
    rep = check_frame_consistency(_rigid_body_measurements(), PAYLOAD, GRASPS)
    assert rep.ok, rep.findings
    assert rep.n_samples == 398
    assert rep.angular_velocity[0] < 1e-5 and rep.moment[0] < 1e-5 and rep.force[0] < 1e-4
    assert rep.hypotheses == {}


def test_angular_velocity_in_body_axes_is_caught_and_named() -> None:
    ms = _modify(
        _rigid_body_measurements(), twist=lambda m, R: np.concatenate([m.object_twist[:3], R.T @ m.object_twist[3:]])
    )
    rep = check_frame_consistency(ms, PAYLOAD, GRASPS)
    assert not rep.ok
    assert rep.angular_velocity[0] > rep.angular_velocity[1]
    causes = [f for f in rep.findings if f.startswith("likely cause")]
    assert causes == [
        "likely cause: angular velocity given in the object's body axes (LOCAL): rotate it by the object rotation"
    ]


def test_moments_left_in_ee_axes_are_caught_and_named() -> None:
    def local_moment(m: Measurement, R: np.ndarray, g: Grasp, w: np.ndarray) -> np.ndarray:
        Re = R @ g.placement.rotation
        return np.concatenate([w[:3], Re.T @ w[3:]])

    rep = check_frame_consistency(_modify(_rigid_body_measurements(), wrenches=local_moment), PAYLOAD, GRASPS)
    assert not rep.ok
    assert rep.moment[0] > rep.moment[1] and rep.force[0] < rep.force[1]
    assert "likely cause: wrist moments left in the EE's axes: rotate them to world axes" in rep.findings


def test_moments_left_in_object_body_axes_are_caught_and_named() -> None:
    body = _modify(_rigid_body_measurements(), wrenches=lambda m, R, g, w: np.concatenate([w[:3], R.T @ w[3:]]))
    rep = check_frame_consistency(body, PAYLOAD, GRASPS)
    causes = [f for f in rep.findings if f.startswith("likely cause")]
    assert causes == ["likely cause: wrist moments left in the object's body axes: rotate them by the object rotation"]


def test_rotation_first_twist_and_flipped_wrenches_are_named() -> None:
    ms = _rigid_body_measurements(T=200)
    swapped = _modify(ms, twist=lambda m, R: np.concatenate([m.object_twist[3:], m.object_twist[:3]]))
    assert any("rotation first (omega, v)" in f for f in check_frame_consistency(swapped, PAYLOAD, GRASPS).findings)
    flipped = _modify(ms, wrenches=lambda m, R, g, w: -w)
    assert any("flip their sign" in f for f in check_frame_consistency(flipped, PAYLOAD, GRASPS).findings)


def test_known_contact_wrench_is_accounted_for() -> None:
    ms = _rigid_body_measurements(T=100)
    push = np.array([-30.0, 0.0, 0.0, 0.0, 0.0, 1.5])  # the environment adds this at the CoM: the arms do less
    less = []
    for m in ms:
        p = m.object_pose.translation
        pts = [p + m.object_pose.rotation @ g.placement.translation for g in GRASPS]
        ws = [w - shift_wrench(0.5 * push, p, pt) for w, pt in zip(m.wrist_wrenches, pts)]
        less.append(Measurement(m.t, m.q, m.v, m.object_pose, m.object_twist, ws))
    assert not check_frame_consistency(less, PAYLOAD, GRASPS).ok
    assert check_frame_consistency(less, PAYLOAD, GRASPS, contact_wrenches=np.tile(push, (100, 1))).ok


def test_mic_pin_plant_measurements_pass_and_moments_in_ee_axes_fail() -> None:
    """On the plant's own recorded run (two Pandas into a wall under OIC) the check passes; EE-axis moments fail.

    (The box does not rotate in this task, so an angular velocity in body axes cannot show here: see above.)
    """
    from mic_pin.scenarios.task import run_task
    from mic_pin.scenarios.wall_tasks import two_panda_wall_task

    task = two_panda_wall_task(duration=2.0)
    res = run_task(task, "oic", dt=1e-3, integrator="rk4").result
    ms = []
    for k in range(len(res["t"])):
        x, y, z, w = res["object_quaternion"][k]
        pose = pin.SE3(pin.Quaternion(w, x, y, z).normalized().toRotationMatrix(), res["object_position"][k])
        wr = [res[f"wrist_wrench{i}"][k] for i in range(2)]
        ms.append(Measurement(float(res["t"][k]), [], [], pose, res["object_twist"][k], wr))
    grasps, cf = task.scene.grasps, res["contact_force"]
    rep = check_frame_consistency(ms, task.scene.payload, grasps, contact_wrenches=cf)
    assert rep.ok, rep.findings
    local = []
    for m in ms:
        R = m.object_pose.rotation
        ws = [np.concatenate([w[:3], (R @ g.placement.rotation).T @ w[3:]]) for g, w in zip(grasps, m.wrist_wrenches)]
        local.append(Measurement(m.t, [], [], m.object_pose, m.object_twist, ws))
    rep_l = check_frame_consistency(local, task.scene.payload, grasps, contact_wrenches=cf)
    assert not rep_l.ok
    assert "likely cause: wrist moments left in the EE's axes: rotate them to world axes" in rep_l.findings
    assert not check_frame_consistency(ms, task.scene.payload, grasps).ok  # the wall's wrench left out


def test_frame_check_bad_input() -> None:
    ms = _rigid_body_measurements(T=5)
    with pytest.raises(InvalidInputError, match=">= 3"):
        check_frame_consistency(ms[:2], PAYLOAD, GRASPS)
    with pytest.raises(InvalidInputError, match="increasing"):
        check_frame_consistency([ms[0], ms[2], ms[1]], PAYLOAD, GRASPS)
    with pytest.raises(ShapeError):
        check_frame_consistency(ms, PAYLOAD, GRASPS[:1])
    with pytest.raises(ShapeError):
        check_frame_consistency(ms, PAYLOAD, GRASPS, contact_wrenches=np.zeros((4, 6)))
    with pytest.raises(ShapeError):
        check_frame_consistency(ms, PAYLOAD, GRASPS, ee_positions=np.zeros((5, 2)))
