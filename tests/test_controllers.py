"""Controllers (MIC, OIC, per-arm impedance): construction checks, statics, commanded accelerations, errors."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from controllers import MIC, OIC, ImpedanceGains, PerArmImpedance, PostureTask
from controllers.base import InternalForceRequest, make_slots, task_torque
from mic_pin.core.arm import Arm
from mic_pin.core.control import Measurement
from mic_pin.core.estimation import ContactForceOracle, ee_wrench_on_object
from mic_pin.core.grasp import Grasp
from mic_pin.core.payload import Payload
from mic_pin.core.robots import Robot, load_robot
from mic_pin.core.trajectory import Hold, Reference
from mic_pin.exceptions import ControllerError, InvalidInputError, NotPositiveDefiniteError, SingularityError

GAINS = ImpedanceGains(
    M_des=np.diag([5.0, 5, 5, 0.5, 0.5, 0.5]),
    k_d=np.diag([200.0, 200, 200, 20, 20, 20]),
    k_p=np.diag([400.0, 400, 400, 40, 40, 40]),
)
PAYLOAD = Payload.box(1.5, [0.2, 0.2, 0.2])


@pytest.fixture(scope="module")
def pandas() -> list[Robot]:
    bases = [
        pin.SE3(pin.utils.rotate("z", np.pi / 2), np.array([0.0, -0.45, 0.0])),
        pin.SE3(pin.utils.rotate("z", -np.pi / 2), np.array([0.0, 0.45, 0.0])),
    ]
    return [load_robot("panda", base=b, prefix=f"arm{i}_", with_geometry=False) for i, b in enumerate(bases)]


def _setup(robots: list[Robot], rng: np.random.Generator) -> tuple[list[Arm], list[Grasp], pin.SE3, Measurement]:
    """Two Pandas at random configurations; the object pose and grasps put each EE exactly on its grasp."""
    arms = [Arm(r, task="full", damping=0.0) for r in robots]
    qs = [r.q0 + 0.2 * rng.normal(size=r.nq) for r in robots]
    vs = [0.3 * rng.normal(size=r.nv) for r in robots]
    for a, q, v in zip(arms, qs, vs):
        a.update(q, v)
    obj = pin.SE3(pin.exp3(rng.normal(size=3) * 0.3), 0.5 * (arms[0].position + arms[1].position))
    grasps = [Grasp(i, obj.actInv(a.pose)) for i, a in enumerate(arms)]
    # an object twist consistent with arm 0's EE (arm 1 need not be consistent for single-tick algebra)
    tw0 = arms[0].twist
    w = tw0[3:]
    v_G = tw0[:3] - np.cross(w, obj.translation - arms[0].position)
    wrenches = [rng.normal(size=6) for _ in arms]
    meas = Measurement(
        t=0.3, q=qs, v=vs, object_pose=obj, object_twist=np.concatenate([v_G, w]), wrist_wrenches=wrenches
    )
    return arms, grasps, obj, meas


def test_non_positive_definite_gains_are_refused() -> None:
    with pytest.raises(NotPositiveDefiniteError, match="k_p"):
        ImpedanceGains(M_des=np.eye(6), k_d=np.eye(6), k_p=-np.eye(6))


def test_scalar_only_gains_need_dim() -> None:
    with pytest.raises(InvalidInputError, match="needs dim"):
        ImpedanceGains(1.0, 1.0, 1.0)


def test_grasp_arm_mismatch_raises(pandas: list[Robot]) -> None:
    arms = [Arm(r) for r in pandas]
    with pytest.raises(InvalidInputError, match="one grasp per arm"):
        MIC(arms, PAYLOAD, [Grasp(0), Grasp(0)], Hold(pin.SE3.Identity()), GAINS)


def test_rigid_grasp_on_position_task_raises(pandas: list[Robot]) -> None:
    arms = [Arm(pandas[0], task="position")]
    with pytest.raises(InvalidInputError, match="controls no orientation"):
        MIC(arms, PAYLOAD, [Grasp(0)], Hold(pin.SE3.Identity()), GAINS)


def test_unknown_ee_contact_term_raises(pandas: list[Robot]) -> None:
    with pytest.raises(InvalidInputError, match="ee_contact_term"):
        MIC([Arm(pandas[0])], PAYLOAD, [Grasp(0)], Hold(pin.SE3.Identity()), GAINS, ee_contact_term="x")


def test_non_finite_torque_raises_controller_error(pandas: list[Robot], rng: np.random.Generator) -> None:
    arms, grasps, obj, meas = _setup(pandas, rng)

    class Bad:
        def sample(self, t: float) -> Reference:
            return Reference(obj.translation, obj.rotation, np.zeros(6), np.full(6, np.nan))

    with pytest.raises(ControllerError, match="non-finite joint torques"):
        MIC(arms, PAYLOAD, grasps, Bad(), GAINS).compute(meas)


@pytest.mark.parametrize("posture", [True, False])
def test_task_torque_is_the_operational_space_law(pandas: list[Robot], rng: np.random.Generator, posture: bool) -> None:
    """task_torque = J^T (Lambda xdd + C_tilde + Q_f) + N (C + tau_0) (redundant Panda), J^T (Lambda xdd + C_tilde +
    Q_f) (square UR5), from the explicit matrices."""
    ur5 = load_robot("ur5", with_geometry=False)
    arms = [Arm(pandas[0]), Arm(ur5)]
    post = [PostureTask(q0=pandas[0].q0, kp=7.0, kd=1.5), PostureTask(q0=ur5.q0)] if posture else None
    slots, _ = make_slots(arms, [Grasp(0), Grasp(1)], GAINS, "full", post)
    for s, r in zip(slots, (pandas[0], ur5)):
        q = r.q0 + 0.3 * rng.normal(size=r.nq)
        s.arm.update(q, rng.normal(size=r.nv))
        xdd, qf = rng.normal(size=6), 10.0 * rng.normal(size=6)
        arm = s.arm
        expected = arm.J.T @ (arm.Lambda @ xdd + arm.C_tilde + qf)
        if arm.nv > 6:
            tau0 = np.zeros(arm.nv) if s.posture is None else s.posture.torque(arm)
            expected = expected + arm.N @ (arm.C + tau0)
        np.testing.assert_allclose(task_torque(s, xdd, qf), expected, rtol=1e-8, atol=1e-8)


def test_mic_diagnostics_are_not_overwritten_by_the_next_tick(pandas: list[Robot], rng: np.random.Generator) -> None:
    arms, grasps, obj, meas = _setup(pandas, rng)
    ctl = MIC(arms, PAYLOAD, grasps, Hold(obj), GAINS, posture=[PostureTask(q0=r.q0) for r in pandas])
    first = ctl.compute(meas)
    held = {k: v.copy() for k, v in first.diagnostics.items()}
    taus = [t.copy() for t in first.tau]
    meas2 = Measurement(
        t=meas.t + 1e-3,
        q=[q + 0.01 for q in meas.q],
        v=[v + 0.1 for v in meas.v],
        object_pose=obj,
        object_twist=meas.object_twist + 0.05,
        wrist_wrenches=meas.wrist_wrenches,
    )
    second = ctl.compute(meas2)
    for k, v in first.diagnostics.items():
        np.testing.assert_array_equal(v, held[k], err_msg=k)
    for t, t0 in zip(first.tau, taus):
        np.testing.assert_array_equal(t, t0)
    assert np.abs(second.diagnostics["ee_error_dot0"] - held["ee_error_dot0"]).max() > 1e-3  # the state did change


def test_mic_realises_its_commanded_accelerations_and_wrenches(pandas: list[Robot], rng: np.random.Generator) -> None:
    """Under MIC's torques (and an EE wrench equal to the required one) each EE accelerates as its impedance asks.

    Also: G F_e,req is the object wrench M x_dd_cmd + F_omega - F_c - F_o, and the internal force input changes
    F_e,req only inside the null space of G.
    """
    arms, grasps, obj, meas = _setup(pandas, rng)
    ref_pose = pin.SE3(
        pin.exp3(np.array([0.02, -0.01, 0.03])) @ obj.rotation, obj.translation + np.array([0.01, 0.0, -0.02])
    )
    fc = np.array([-3.0, 1.0, 0.5, 0.1, -0.2, 0.05])
    post = [PostureTask(q0=r.q0, kp=5.0, kd=1.0) for r in pandas]
    Minv, Kd, Kp = GAINS.matrices()
    for term in ("rigid_image", "object"):
        ctl = MIC(
            arms,
            PAYLOAD,
            grasps,
            Hold(ref_pose),
            GAINS,
            estimator=ContactForceOracle(lambda m: fc),
            posture=post,
            ee_contact_term=term,
        )
        out = ctl.compute(meas)
        d = out.diagnostics
        om = ctl.object_model
        wrench = om.M @ d["xdd_cmd"] + om.F_omega - fc - om.F_o
        gm = ctl.grasp_map.update(obj)
        np.testing.assert_allclose(gm.G @ d["F_e_req"], wrench, atol=1e-9)
        np.testing.assert_allclose(d["xdd_cmd"], Kd @ d["e_dot"] + Kp @ d["e"] + Minv @ fc, atol=1e-12)
        dv = Minv @ fc
        for i, s in enumerate(ctl.slots):
            arm = s.arm
            r = arm.position - obj.translation
            contact = np.concatenate([dv[:3] + np.cross(dv[3:], r), dv[3:]]) if term == "rigid_image" else dv
            # Hold: zero reference twist and acceleration
            expected = Kd @ d[f"ee_error_dot{i}"] + Kp @ d[f"ee_error{i}"] + contact
            # the object pushes back with -Q_f: x_dd = Lambda^-1 (Jbar^T tau - C_tilde - Q_f)
            got = np.linalg.solve(arm.Lambda, arm.Jbar.T @ out.tau[i] - arm.C_tilde - d[f"Q_f{i}"])
            np.testing.assert_allclose(got, expected, atol=1e-7)
    # internal forces: only the null-space part of F_int enters, G F_e,req is unchanged
    f_int = rng.normal(size=12) * 20
    ctl2 = MIC(
        arms, PAYLOAD, grasps, Hold(ref_pose), GAINS, estimator=ContactForceOracle(lambda m: fc), internal_force=f_int
    )
    d2 = ctl2.compute(meas).diagnostics
    np.testing.assert_allclose(d2["F_e_req"] - d["F_e_req"], gm.project(f_int), atol=1e-9)


def test_mic_holds_a_static_object_with_gravity_compensation(pandas: list[Robot], rng: np.random.Generator) -> None:
    """At rest on the reference, MIC's torque is the arms' gravity torque plus J^T of each EE's share of the weight."""
    arms, grasps, obj, meas = _setup(pandas, rng)
    meas.v = [np.zeros(r.nv) for r in pandas]
    meas.object_twist = np.zeros(6)
    ctl = MIC(arms, PAYLOAD, grasps, Hold(obj), GAINS, estimator="desired")
    # wrist wrenches exactly the min-norm support of the weight: the estimate of F_c is then zero
    gm = ctl.grasp_map.update(obj)
    support = gm.solve(np.array([0, 0, PAYLOAD.mass * 9.81, 0, 0, 0]))
    meas.wrist_wrenches = gm.grasp_wrenches(support)
    out = ctl.compute(meas)
    np.testing.assert_allclose(out.diagnostics["F_c_hat"], 0.0, atol=1e-9)
    for i, (r, a) in enumerate(zip(pandas, arms)):
        data = r.model.createData()
        g = pin.computeGeneralizedGravity(r.model, data, meas.q[i])
        np.testing.assert_allclose(out.tau[i], g + a.J.T @ meas.wrist_wrenches[i], atol=1e-8)
    # the measured wrenches are exactly the min-norm ones: no internal force
    assert out.diagnostics["internal_force"][0] < 1e-9


def test_oic_feeds_forward_the_rigid_body_image(pandas: list[Robot], rng: np.random.Generator) -> None:
    arms, grasps, obj, meas = _setup(pandas, rng)
    ctl = OIC(arms, PAYLOAD, grasps, Hold(obj), GAINS)
    out = ctl.compute(meas)
    xc = out.diagnostics["xdd_cmd"]
    w = meas.object_twist[3:]
    for i, s in enumerate(ctl.slots):
        r = s.arm.position - obj.translation
        img = np.concatenate([xc[:3] + np.cross(xc[3:], r) + np.cross(w, np.cross(w, r)), xc[3:]])
        Qf = out.diagnostics["F_e_req"][6 * i : 6 * i + 6]
        Qf_ee = np.concatenate([Qf[:3], Qf[3:]])  # rigid grasp at the EE: same point
        R = grasps[i].placement.rotation
        B = np.kron(np.eye(2), obj.rotation @ R)
        got = np.linalg.solve(s.arm.Lambda, s.arm.Jbar.T @ out.tau[i] - s.arm.C_tilde - B @ Qf_ee)
        np.testing.assert_allclose(got, img, atol=1e-7)


def _apparent_inverse(Lam: np.ndarray) -> np.ndarray:
    """M_a^-1 of the bounded law: M_d^-1/2 V diag(1 / max(s, 1)) V^T M_d^-1/2, S = M_d^-1/2 Lambda M_d^-1/2."""
    ev, U = np.linalg.eigh(GAINS.M_des)
    Mh = U @ np.diag(ev**-0.5) @ U.T
    s, V = np.linalg.eigh(Mh @ Lam @ Mh)
    return Mh @ V @ np.diag(1.0 / np.maximum(s, 1.0)) @ V.T @ Mh


@pytest.mark.parametrize("inertia", ["desired", "bounded"])
def test_per_arm_impedance_law(pandas: list[Robot], rng: np.random.Generator, inertia: str) -> None:
    arms, grasps, obj, meas = _setup(pandas, rng)
    ctl = PerArmImpedance(arms, grasps, Hold(obj), GAINS, apparent_inertia=inertia)
    out = ctl.compute(meas)
    Minv = GAINS.matrices()[0]
    for i, s in enumerate(ctl.slots):
        w = meas.wrist_wrenches[i]
        Ma_inv = Minv if inertia == "desired" else _apparent_inverse(s.arm.Lambda)
        e, ed = out.diagnostics[f"ee_error{i}"], out.diagnostics[f"ee_error_dot{i}"]
        expected = Ma_inv @ (GAINS.k_d @ ed + GAINS.k_p @ e - w)
        got = np.linalg.solve(s.arm.Lambda, s.arm.Jbar.T @ out.tau[i] - s.arm.C_tilde - w)
        np.testing.assert_allclose(got, expected, atol=1e-7)
        np.testing.assert_allclose(out.diagnostics[f"ee_error{i}"], 0.0, atol=1e-12)  # EEs sit on their grasps


def test_planar_pivots_with_position_tasks() -> None:
    """The paper's Example-2 layout: planar arms, pivots, 'planar_position' tasks: 2 force rows per arm."""
    robots = [
        load_robot("planar_arm_1", with_geometry=False),
        load_robot("planar_arm_2", base=pin.SE3(np.eye(3), np.array([1.2, 0.0, 0.0])), with_geometry=False),
    ]
    arms = [Arm(r, task="planar_position", damping=0.0) for r in robots]
    qs = [np.array([2.0, -1.8]), np.array([1.0, 1.8])]
    for a, q in zip(arms, qs):
        a.update(q, np.zeros(2))
    p = 0.5 * (arms[0].position + arms[1].position)
    half = 0.5 * (arms[1].position - arms[0].position)
    th = float(np.arctan2(half[1], half[0]))
    obj = pin.SE3(pin.rpy.rpyToMatrix(0, 0, th), np.array([p[0], p[1], 0.0]))
    L = float(np.linalg.norm(half[:2]))
    grasps = [
        Grasp(0, pin.SE3(np.eye(3), np.array([-L, 0.0, 0.0])), kind="pivot"),
        Grasp(1, pin.SE3(np.eye(3), np.array([L, 0.0, 0.0])), kind="pivot"),
    ]
    gains = ImpedanceGains(
        M_des=np.diag([10.0, 10.0, 1.0]), k_d=np.diag([300.0, 300.0, 30.0]), k_p=np.diag([100.0, 100.0, 10.0])
    )
    pl = Payload(mass=3.0, inertia=np.diag([0.5, 0.5, 0.5]))
    target = pin.SE3(obj.rotation, obj.translation + np.array([0.05, 0.0, 0.0]))
    ctl = MIC(arms, pl, grasps, Hold(target), gains, task="planar", gravity=np.zeros(3), estimator="desired")
    meas = Measurement(
        t=0.0, q=qs, v=[np.zeros(2)] * 2, object_pose=obj, object_twist=np.zeros(6), wrist_wrenches=[np.zeros(6)] * 2
    )
    out = ctl.compute(meas)
    d = out.diagnostics
    assert d["e"].shape == (3,) and d["F_e_req"].shape == (4,) and d["Q_f0"].shape == (2,)
    np.testing.assert_allclose(d["e"], [0.05, 0.0, 0.0], atol=1e-12)
    # the pivots together push the object along +x with M x_dd_cmd = m (k_p/M_des) e
    np.testing.assert_allclose(d["Q_f0"] + d["Q_f1"], [3.0 * 10.0 * 0.05, 0.0], atol=1e-12)


def test_minimum_norm_solver_is_pluggable(pandas: list[Robot], rng: np.random.Generator) -> None:
    arms, grasps, obj, meas = _setup(pandas, rng)
    seen: list[InternalForceRequest] = []

    class Spy:
        def solve(self, request: InternalForceRequest) -> np.ndarray:
            seen.append(request)
            return request.grasp.solve(request.wrench)

    out = MIC(arms, PAYLOAD, grasps, Hold(obj), GAINS, internal_force_solver=Spy()).compute(meas)
    assert len(seen) == 1 and seen[0].wrench.shape == (6,)
    total = ee_wrench_on_object(
        seen[0].grasp.grasp_wrenches(out.diagnostics["F_e_req"]), [a.position for a in arms], obj.translation
    )
    np.testing.assert_allclose(seen[0].grasp.G @ out.diagnostics["F_e_req"], total, atol=1e-9)


def test_euler_and_angular_coordinates_agree_at_rest_on_the_reference(
    pandas: list[Robot], rng: np.random.Generator
) -> None:
    arms, grasps, obj, meas = _setup(pandas, rng)
    meas.v = [np.zeros(r.nv) for r in pandas]
    meas.object_twist = np.zeros(6)
    meas.wrist_wrenches = [np.zeros(6), np.zeros(6)]
    taus = []
    for coords in ("angular", "euler"):
        ctl = MIC(
            arms,
            PAYLOAD,
            grasps,
            Hold(obj),
            GAINS,
            coordinates=coords,
            estimator=ContactForceOracle(lambda m: np.zeros(6)),
        )
        out = ctl.compute(meas)
        np.testing.assert_allclose(out.diagnostics["e"], 0.0, atol=1e-12)
        taus.append(out.tau)
    for a, b in zip(*taus):
        np.testing.assert_allclose(a, b, atol=1e-9)


def test_euler_coordinates_at_pitch_90_degrees_raise(pandas: list[Robot], rng: np.random.Generator) -> None:
    arms, grasps, obj, meas = _setup(pandas, rng)
    meas.object_pose = pin.SE3(pin.rpy.rpyToMatrix(0.0, np.pi / 2, 0.0), obj.translation)
    ctl = MIC(arms, PAYLOAD, grasps, Hold(obj), GAINS, coordinates="euler")
    with pytest.raises(SingularityError, match="singular at pitch"):
        ctl.compute(meas)


def test_diagnostics_flag_drops_only_the_extras(pandas: list[Robot], rng: np.random.Generator) -> None:
    arms, grasps, obj, meas = _setup(pandas, rng)
    full = MIC(arms, PAYLOAD, grasps, Hold(obj), GAINS, estimator="desired").compute(meas)
    lean = MIC(arms, PAYLOAD, grasps, Hold(obj), GAINS, estimator="desired", diagnostics=False).compute(meas)
    assert {"F_e_req", "internal_force", "Q_f0"} <= set(full.diagnostics) - set(lean.diagnostics)
    for a, b in zip(full.tau, lean.tau):
        np.testing.assert_allclose(a, b)


@pytest.mark.parametrize("kind", ["mic", "oic", "impedance"])
def test_controllers_settle_against_a_wall_with_the_impedance_force(kind: str) -> None:
    """Closed loop, two Pandas carry a box into a wall 0.1 m short of the goal and settle against it: the steady
    contact force is what the target impedance predicts (object level: F_c = -k_p e; per-arm: F_c = -sum k_p e_i)."""
    import mic_pin.sim as sim_mod
    from mic_pin.core.trajectory import PointToPoint
    from mic_pin.scenarios import scenes

    setup = scenes.two_panda_box_scene()
    scene = setup.scene
    x0 = setup.state.object_pose
    traj = PointToPoint(x0, pin.SE3(x0.rotation, x0.translation + np.array([0.2, 0.0, 0.0])), 0.6)
    arms = [Arm(r, task="full") for r in scene.robots]
    post = [PostureTask(q0=q.copy(), kp=5.0, kd=1.0) for q in setup.state.q]
    ctl: MIC | OIC | PerArmImpedance
    if kind == "mic":
        ctl = MIC(arms, scene.payload, scene.grasps, traj, GAINS, estimator="velocity_difference", posture=post)
    elif kind == "oic":
        ctl = OIC(arms, scene.payload, scene.grasps, traj, GAINS, posture=post)
    else:
        ctl = PerArmImpedance(arms, scene.grasps, traj, GAINS, posture=post)
    res = sim_mod.Simulator(scene, dt=1e-3).run(ctl, 1.6, setup.state)
    fc = res["contact_force"][-200:, 0].mean()
    assert fc < -20.0  # it pushes on the wall
    if kind == "impedance":
        predicted = -sum(GAINS.k_p[0, 0] * res[f"ctrl/ee_error{i}"][-200:, 0].mean() for i in range(2))
    else:
        predicted = -GAINS.k_p[0, 0] * res["ctrl/e"][-200:, 0].mean()
    assert abs(fc - predicted) < 0.03 * abs(fc), (fc, predicted)
    assert np.abs(res["object_twist"][-100:]).max() < 1e-2  # at rest
