"""The paper's error analysis (26) in closed loop: with exact models and the exact contact force, the object error
and every EE error obey M_des e_dd + k_d e_dot + k_p e + F_c = 0, along a simulated 3-D trajectory with an impact.

Plant: two Pandas holding a box by rigid grasps (``mic_pin.sim``, RK4, 1 kHz control = physics step), gravity on,
moving the box 0.2 m towards a stiff wall 0.1 m away, with a yaw of 0.1 rad; the box hits the wall (peak contact
force ~ 450 N) and settles against it. The residual is evaluated at every control tick with the plant's exact
accelerations at that tick (constrained dynamics at the recorded state and applied torque), so it measures the
law, not the integrator. For EE i the contact term is the rigid-body image of the object's,
F_c(i) = M_des Gamma_i(M_des^-1 F_c) (equal to F_c when the contact has no moment about the CoM; see
controllers.mic).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

import mic_pin.sim as sim_mod
from controllers import MIC, ImpedanceGains, PostureTask
from mic_pin.core.arm import Arm
from mic_pin.core.control import Measurement
from mic_pin.core.estimation import ContactForceOracle
from mic_pin.core.payload import Payload
from mic_pin.core.trajectory import PointToPoint, ee_reference
from mic_pin.scenarios import scenes

GAINS = ImpedanceGains(
    M_des=np.diag([5.0, 5, 5, 0.5, 0.5, 0.5]),
    k_d=np.diag([200.0, 200, 200, 20, 20, 20]),
    k_p=np.diag([400.0, 400, 400, 40, 40, 40]),
)


@dataclass
class Residual:
    """Largest |M_des e_dd + k_d e_dot + k_p e + F_c| and the largest entry of each term over the run."""

    worst: float
    terms: np.ndarray

    @property
    def relative(self) -> float:
        return self.worst / float(np.max(self.terms))


def _wall_oracle(scene: object):  # type: ignore[no-untyped-def]
    """The true penalty contact wrench from the (perfectly) measured object state: evaluation only."""
    walls, points = scene.walls, np.asarray(scene.contact_points)  # type: ignore[attr-defined]

    def oracle(m: Measurement) -> np.ndarray:
        R, p, tw = m.object_pose.rotation, m.object_pose.translation, m.object_twist
        W = np.zeros(6)
        for wall in walls:
            for c in points:
                r = R @ c
                d = (wall.point - p - r) @ wall.normal
                if d > 0.0:
                    vn = (tw[:3] + np.cross(tw[3:], r)) @ wall.normal
                    f = max(wall.stiffness * d - wall.damping * vn, 0.0) * wall.normal
                    W[:3] += f
                    W[3:] += np.cross(r, f)
        return W

    return oracle


def _run(mass_factor: float = 1.0, duration: float = 1.2):  # type: ignore[no-untyped-def]
    setup = scenes.two_panda_box_scene()
    scene = setup.scene
    scene.actuators = [sim_mod.Actuator(torque_limit=1e4)] * scene.n_arms  # the law, not saturation
    x0 = setup.state.object_pose
    goal = pin.SE3(pin.exp3(np.array([0.0, 0.0, 0.1])) @ x0.rotation, x0.translation + np.array([0.2, 0.0, 0.05]))
    traj = PointToPoint(x0, goal, 1.0)
    pl = scene.payload
    model_payload = Payload(mass=pl.mass * mass_factor, inertia=pl.inertia * mass_factor)
    arms = [Arm(r, task="full", damping=0.0) for r in scene.robots]
    post = [PostureTask(q0=q.copy(), kp=5.0, kd=1.0) for q in setup.state.q]
    ctl = MIC(
        arms, model_payload, scene.grasps, traj, GAINS, estimator=ContactForceOracle(_wall_oracle(scene)), posture=post
    )
    sim = sim_mod.Simulator(scene, dt=1e-3, integrator="rk4")
    res = sim.run(ctl, duration, setup.state)
    return sim, ctl, traj, res


def _residuals(sim, ctl: MIC, traj: PointToPoint, res) -> dict[str, Residual]:  # type: ignore[no-untyped-def]
    model = sim.model
    data = model.createData()
    cms = sim.plant.constraint_models
    cds = pin.StdVec_RigidConstraintData()
    for c in cms:
        cds.append(c.createData())
    pin.initConstraintDynamics(model, data, cms, cds)
    prox = pin.ProximalSettings(1e-12, 1e-12, 100)
    p = sim.plant
    Md, Kd, Kp = GAINS.M_des, GAINS.k_d, GAINS.k_p
    Mdinv = np.linalg.inv(Md)
    arms = [Arm(r, task="full", damping=0.0) for r in sim.scene.robots]
    worst = {k: 0.0 for k in ["object"] + [f"ee{i}" for i in range(len(arms))]}
    terms = {k: np.zeros(4) for k in worst}
    t = res["t"]
    for k in range(len(t)):
        R = pin.Quaternion(res["object_quaternion"][k]).toRotationMatrix()
        pose = pin.SE3(R, res["object_position"][k])
        state = sim_mod.State(
            q=[res[f"q{i}"][k] for i in range(len(arms))],
            v=[res[f"v{i}"][k] for i in range(len(arms))],
            object_pose=pose,
            object_twist=res["object_twist"][k],
        )
        q, v = sim.full_state(state)
        tau = np.zeros(model.nv)
        for i, a in enumerate(p.arms):
            tau[a.iv : a.iv + a.nv] = res[f"tau{i}"][k]
        Fc = res["contact_force"][k]
        tau[p.object_iv : p.object_iv + 6] += np.concatenate([R.T @ Fc[:3], R.T @ Fc[3:]])
        a = pin.constraintDynamics(model, data, q, v, tau, cms, cds, prox)
        ao, vo = a[p.object_iv : p.object_iv + 6], v[p.object_iv : p.object_iv + 6]
        acc = np.concatenate([R @ (ao[:3] + np.cross(vo[3:], vo[:3])), R @ ao[3:]])
        ref = traj.sample(t[k])
        parts = [Md @ (ref.acceleration - acc), Kd @ res["ctrl/e_dot"][k], Kp @ res["ctrl/e"][k], Fc]
        worst["object"] = max(worst["object"], float(np.max(np.abs(sum(parts)))))
        terms["object"] = np.maximum(terms["object"], [np.max(np.abs(x)) for x in parts])
        dv = Mdinv @ Fc
        for i, s in enumerate(ctl.slots):
            arm = arms[i]
            arm.update(res[f"q{i}"][k], res[f"v{i}"][k])
            ai = arm.J @ a[p.arms[i].iv : p.arms[i].iv + p.arms[i].nv] + arm.dJdq
            r = arm.position - pose.translation
            Fc_i = Md @ np.concatenate([dv[:3] + np.cross(dv[3:], r), dv[3:]])
            er = ee_reference(ref, s.grasp)
            parts = [
                Md @ (er.acceleration - ai),
                Kd @ res[f"ctrl/ee_error_dot{i}"][k],
                Kp @ res[f"ctrl/ee_error{i}"][k],
                Fc_i,
            ]
            worst[f"ee{i}"] = max(worst[f"ee{i}"], float(np.max(np.abs(sum(parts)))))
            terms[f"ee{i}"] = np.maximum(terms[f"ee{i}"], [np.max(np.abs(x)) for x in parts])
    return {k: Residual(worst[k], terms[k]) for k in worst}


def test_error_dynamics_26_hold_in_closed_loop_through_an_impact() -> None:
    sim, ctl, traj, res = _run()
    assert np.max(np.abs(res["contact_force"][:, 0])) > 100.0  # there was an impact
    for i in range(2):
        np.testing.assert_array_equal(res[f"tau{i}"], res[f"tau_cmd{i}"])  # nothing saturated
    out = _residuals(sim, ctl, traj, res)
    report = ", ".join(
        f"{k}: {v.worst:.3g} N ({v.relative:.2g} of the largest term {np.max(v.terms):.3g})" for k, v in out.items()
    )
    print("error analysis (26) residuals:", report)
    for k, v in out.items():
        assert v.relative < 2e-3, (k, report)


def test_error_dynamics_26_fail_with_a_wrong_object_mass() -> None:
    """The same check detects a model mismatch (so the test above can fail): object mass +30 % in the controller."""
    sim, ctl, traj, res = _run(mass_factor=1.3, duration=0.6)
    out = _residuals(sim, ctl, traj, res)
    assert out["object"].relative > 1e-2, out["object"]  # > 10x the exact-model bound above
