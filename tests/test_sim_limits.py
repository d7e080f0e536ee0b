"""The plant's URDF joint limits, damping and friction (mic_pin.sim.limits) and its events (mic_pin.sim.plant_events).

A one-joint arm written here (a rod turning about the vertical z axis, no gravity torque) holds a light point
object with a pivot; its motion has closed forms: viscous decay, Coulomb deceleration, a limit's static deflection.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.control import ControlOutput, Measurement
from mic_pin.core.grasp import Grasp
from mic_pin.core.payload import Payload
from mic_pin.core.robots import load_robot
from mic_pin.exceptions import InvalidInputError, NotPositiveError
from mic_pin.scenarios.scenes import two_panda_box_scene
from mic_pin.sim import JointLaw, Scene, Simulator, State, Wall, solve_grasp_configuration
from mic_pin.sim.limits import JointTorques

L = 0.5  # rod length [m]
M_ROD = 2.0  # rod mass [kg], a point at the tip
I_ROD = M_ROD * L**2  # its inertia about the joint axis [kg m^2]
M_OBJ = 1e-3  # the held point object [kg]
I_EFF = I_ROD + M_OBJ * L**2


def _urdf(tmp_path: Path, *, damping: float = 0.0, friction: float = 0.0, upper: float = 3.0) -> Path:
    p = tmp_path / f"rod_{damping}_{friction}_{upper}.urdf"
    p.write_text(
        f"""<?xml version="1.0"?>
<robot name="rod">
  <link name="base"/>
  <link name="rod">
    <inertial><origin xyz="{L} 0 0"/><mass value="{M_ROD}"/>
      <inertia ixx="1e-9" ixy="0" ixz="0" iyy="1e-9" iyz="0" izz="1e-9"/></inertial>
  </link>
  <link name="tip"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="rod"/><axis xyz="0 0 1"/>
    <limit effort="1.0" velocity="2.0" lower="-3.0" upper="{upper}"/>
    <dynamics damping="{damping}" friction="{friction}"/>
  </joint>
  <joint name="tip_joint" type="fixed">
    <parent link="rod"/><child link="tip"/><origin xyz="{L} 0 0"/>
  </joint>
</robot>
""",
        encoding="utf-8",
    )
    return p


def _rod_scene(urdf: Path) -> Scene:
    robot = load_robot(urdf, ee_frame="tip", prefix="arm0_", with_geometry=False)
    return Scene(
        arms=[robot],
        payload=Payload(M_OBJ, 1e-6 * np.eye(3)),
        grasps=[Grasp(0, pin.SE3.Identity(), "pivot")],
        gravity=np.zeros(3),
    )


def _state(theta: float, omega: float) -> State:
    c, s = np.cos(theta), np.sin(theta)
    pose = pin.SE3(np.eye(3), np.array([L * c, L * s, 0.0]))
    twist = np.array([-L * s * omega, L * c * omega, 0.0, 0.0, 0.0, 0.0])
    return State(q=[np.array([theta])], v=[np.array([omega])], object_pose=pose, object_twist=twist)


class Constant:
    """A constant joint torque."""

    def __init__(self, tau: float) -> None:
        self.tau = float(tau)

    def reset(self) -> None:
        """Nothing to forget."""

    def compute(self, m: Measurement) -> ControlOutput:
        """The torque."""
        return ControlOutput(tau=[np.array([self.tau])])


# ---------------------------------------------------------------------------------------------- damping, friction
def test_viscous_damping_decays_exponentially(tmp_path: Path) -> None:
    """I θ̈ = -d θ̇: θ̇(t) = θ̇₀ exp(-d t / I)."""
    d = 0.2
    sim = Simulator(_rod_scene(_urdf(tmp_path, damping=d)), dt=1e-3, integrator="rk4")
    res = sim.run(None, 1.0, _state(0.0, 1.5))
    t, w = res["t"], res["v0"][:, 0]
    expected = 1.5 * np.exp(-d * t / I_EFF)
    assert np.max(np.abs(w - expected)) < 1e-6
    assert w[-1] < 0.9 * w[0]  # it really decays


def test_damping_switched_off_conserves_speed(tmp_path: Path) -> None:
    sim = Simulator(
        _rod_scene(_urdf(tmp_path, damping=0.2)), dt=1e-3, integrator="rk4", joint_law=JointLaw(friction=False)
    )
    res = sim.run(None, 0.5, _state(0.0, 1.5))
    assert np.max(np.abs(res["v0"][:, 0] - 1.5)) < 1e-9
    assert res.metadata["simulation"]["joint_law"]["friction"] is False


def test_coulomb_friction_decelerates_linearly(tmp_path: Path) -> None:
    """I θ̈ = -f sign(θ̇) while |θ̇| ≫ ε: θ̇(t) = θ̇₀ - f t / I (smoothing error ≈ ε² / (2 θ̇²) relative)."""
    f = 0.3
    sim = Simulator(_rod_scene(_urdf(tmp_path, friction=f)), dt=1e-3, integrator="rk4")
    res = sim.run(None, 0.5, _state(0.0, 1.9))
    t, w = res["t"], res["v0"][:, 0]
    expected = 1.9 - f * t / I_EFF
    assert expected[-1] > 1.0  # still far from the smoothed zone
    assert np.max(np.abs(w - expected)) < 1e-4
    assert w[0] - w[-1] > 0.25


def test_damping_energy_balance_on_two_pandas() -> None:
    """Energy lost = ∫ Σ d_j v_j² dt (the Pandas' URDF damping 0.003 N m s/rad, no gravity, welded box)."""
    setup = two_panda_box_scene(gravity=0.0)
    scene = setup.scene
    scene.walls = []
    state = solve_grasp_configuration(
        scene, setup.state.object_pose, q_guess=setup.state.q, object_twist=np.array([0.1, 0.0, 0.0, 0.0, 0.3, 0.2])
    )
    sim = Simulator(scene, dt=1e-3, integrator="rk4", record_energy=True)
    res = sim.run(None, 0.3, state)
    d = np.concatenate([r.model.damping for r in scene.robots])
    assert np.all(d > 0)
    v = np.hstack([res["v0"], res["v1"]])
    power = (v * v) @ d
    dt = np.diff(res["t"])
    lost = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * dt)])
    E = res["energy"]
    assert E[0] - E[-1] > 1e-6  # measurable dissipation
    np.testing.assert_allclose(E[0] - E, lost, atol=2e-3 * (E[0] - E[-1]))


# ---------------------------------------------------------------------------------------------- position limit
def test_driven_into_limit_settles_at_the_law_deflection(tmp_path: Path) -> None:
    """A constant torque τ into the upper limit holds the joint at q_up + τ / k, k = M_jj ω_l²; one event."""
    upper, tau = 0.4, 0.8
    scene = _rod_scene(_urdf(tmp_path, upper=upper))
    law = JointLaw(frequency=100.0)
    sim = Simulator(scene, dt=1e-3, integrator="rk4", joint_law=law)
    res = sim.run(Constant(tau), 1.0, _state(upper - 0.01, 0.0))
    k = I_ROD * law.frequency**2
    assert JointTorques(sim.plant, law, sim.dt).stiffness() == pytest.approx([k], rel=1e-6)
    q = res["q0"][:, 0]
    assert q[-1] == pytest.approx(upper + tau / k, rel=1e-4)
    ev = [e for e in res.events if e.kind == "joint_limit"]
    assert len(ev) == 1
    assert ev[0].arm == 0 and "upper" in ev[0].message and ev[0].value is not None and ev[0].value >= upper


def test_limits_switched_off_pass_through(tmp_path: Path) -> None:
    upper = 0.4
    sim = Simulator(
        _rod_scene(_urdf(tmp_path, upper=upper)), dt=1e-3, integrator="rk4", joint_law=JointLaw(limits=False)
    )
    res = sim.run(Constant(0.8), 0.5, _state(upper - 0.01, 0.0))
    # θ = θ₀ + τ t² / (2 I): far past the limit, as without a law; the event is still recorded
    assert res["q0"][-1, 0] == pytest.approx(upper - 0.01 + 0.8 * 0.25 / (2 * I_EFF), rel=1e-6)
    assert [e.kind for e in res.events if e.kind == "joint_limit"] == ["joint_limit"]


# ---------------------------------------------------------------------------------------------- other events
def test_velocity_and_torque_events_once_per_entry(tmp_path: Path) -> None:
    """Effort 1 N m and velocity 2 rad/s in the URDF: a 1.5 N m command and a 2.5 rad/s start are reported once."""
    sim = Simulator(_rod_scene(_urdf(tmp_path, damping=0.5)), dt=1e-3, integrator="rk4")
    res = sim.run(Constant(-1.5), 0.5, _state(0.0, 2.5))
    kinds = [e.kind for e in res.events]
    assert kinds.count("torque_saturation") == 1
    assert kinds.count("velocity_limit") == 1
    sat = next(e for e in res.events if e.kind == "torque_saturation")
    assert sat.time == 0.0 and sat.value == -1.5 and "arm0_j1" in sat.message
    # the applied torque is clipped at the URDF effort
    assert np.max(np.abs(res["tau0"])) == pytest.approx(1.0)


def test_joint_law_rejects_non_positive_settings() -> None:
    with pytest.raises(NotPositiveError):
        JointLaw(frequency=0.0)


def test_simulator_rejects_a_joint_law_of_the_wrong_type(tmp_path: Path) -> None:
    with pytest.raises(InvalidInputError, match="JointLaw"):
        Simulator(_rod_scene(_urdf(tmp_path)), joint_law="on")  # type: ignore[arg-type]


class Flipping:
    """±0.1 N m, the sign flipping at every call and not on reset: its warm start cannot converge."""

    calls = 0

    def reset(self) -> None:
        """Does not forget the call count (on purpose)."""

    def compute(self, m: Measurement) -> ControlOutput:
        """The flipping torque."""
        Flipping.calls += 1
        return ControlOutput(tau=[np.array([0.1 if Flipping.calls % 2 else -0.1])])


def test_unconverged_warm_start_is_an_event(tmp_path: Path) -> None:
    sim = Simulator(_rod_scene(_urdf(tmp_path)), dt=1e-3, integrator="rk4")
    res = sim.run(Flipping(), 0.002, _state(0.0, 0.0), warm_start=True)
    ws = res.metadata["simulation"]["warm_start"]
    assert ws["iterations"] == 100 and ws["converged"] is False
    ev = [e for e in res.events if e.kind == "warm_start_not_converged"]
    assert len(ev) == 1 and ev[0].time == 0.0 and ev[0].value == pytest.approx(0.2)


def test_a_box_bouncing_off_a_wall_loses_contact_once() -> None:
    """A free box thrown at a stiff wall (no arms, no gravity) touches it and leaves: one contact_lost event."""
    box = Payload.box(1.0, np.array([0.2, 0.2, 0.2]))
    scene = Scene(arms=[], payload=box, grasps=[], walls=[Wall.at_x(0.2, stiffness=1e5)], gravity=np.zeros(3))
    state = State(q=[], v=[], object_pose=pin.SE3.Identity(), object_twist=np.array([1.0, 0, 0, 0, 0, 0]))
    res = Simulator(scene, dt=1e-4, control_period=1e-3, integrator="rk4").run(None, 0.3, state)
    assert res["object_twist"][-1, 0] < -0.9  # it came back
    ev = [e for e in res.events if e.kind == "contact_lost"]
    assert len(ev) == 1 and 0.1 < ev[0].time < 0.2
