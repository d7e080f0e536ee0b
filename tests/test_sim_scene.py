"""Scene validation, actuators, initial configurations and scene factories of mic_pin.sim."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.grasp import Grasp
from mic_pin.core.payload import Cylinder, Payload
from mic_pin.core.robots import load_robot
from mic_pin.exceptions import InvalidInputError, NotPositiveError
from mic_pin.scenarios.scenes import PAPER_EXAMPLE2_INITIAL, example2_scene, panda_box_scene, two_panda_box_scene
from mic_pin.sim import (
    Actuator,
    ActuatorBank,
    ArmSpec,
    InitialConfigurationError,
    Scene,
    SimResult,
    Simulator,
    Wall,
    solve_grasp_configuration,
)
from mic_pin.sim.initial import grasp_target

BASE2 = pin.SE3(np.eye(3), np.array([1.2, 0.0, 0.0]))
PIV = Grasp(0, pin.SE3(np.eye(3), np.array([-0.3, 0.0, 0.0])), "pivot")
PIV2 = Grasp(1, pin.SE3(np.eye(3), np.array([0.3, 0.0, 0.0])), "pivot")
OBJ = Payload.box(3.0, [0.6, 0.1, 0.05])


def _scene(**kw: object) -> Scene:
    args: dict[str, object] = dict(
        arms=[ArmSpec("planar_arm_1"), ArmSpec("planar_arm_2", base=BASE2)],
        payload=OBJ,
        grasps=[PIV, PIV2],
        gravity=np.zeros(3),
        planar=True,
    )
    args.update(kw)
    return Scene(**args)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------- validation
def test_scene_rejects_bad_grasps() -> None:
    with pytest.raises(InvalidInputError, match=r"grasp arm index 2 out of range: valid 0..1"):
        _scene(grasps=[PIV, Grasp(2, pin.SE3(np.eye(3), np.array([0.3, 0.0, 0.0])), "pivot")])
    with pytest.raises(InvalidInputError, match=r"one grasp per arm: 2 arms, 1 grasps"):
        _scene(grasps=[PIV])
    with pytest.raises(InvalidInputError, match=r"arm 0 has two grasps"):
        _scene(grasps=[PIV, Grasp(0, pin.SE3(np.eye(3), np.array([0.3, 0.0, 0.0])), "pivot")])
    with pytest.raises(InvalidInputError, match=r"not on the object"):
        _scene(grasps=[PIV, Grasp(1, pin.SE3(np.eye(3), np.array([0.9, 0.0, 0.0])), "pivot")])
    with pytest.raises(InvalidInputError, match=r"must hold mic_pin.core.grasp.Grasp"):
        _scene(grasps=[PIV, "pivot"])
    with pytest.raises(InvalidInputError, match=r"xy plane"):
        _scene(grasps=[PIV, Grasp(1, pin.SE3(pin.utils.rotate("x", 0.3), np.array([0.3, 0.0, 0.0])), "pivot")])


def test_scene_rejects_other_bad_input() -> None:
    with pytest.raises(InvalidInputError, match=r"wall 'w' normal must be horizontal"):
        _scene(walls=[Wall(point=np.array([0, 0, 0.0]), normal=np.array([0, 0, 1.0]), name="w")])
    with pytest.raises(InvalidInputError, match=r"gravity must lie in the plane"):
        _scene(gravity=np.array([0.0, 0.0, -9.81]))
    with pytest.raises(InvalidInputError, match=r"contact_points must be a finite \(K, 3\) array"):
        _scene(contact_points=np.zeros((2, 2)))
    with pytest.raises(InvalidInputError, match=r"one Actuator or one per arm"):
        _scene(actuators=[Actuator()])
    with pytest.raises(InvalidInputError, match=r"torque_limit has 3 entries, arm has 2 joints"):
        _scene(actuators=Actuator(torque_limit=np.array([1.0, 2.0, 3.0])))
    with pytest.raises(InvalidInputError, match=r"must be a mic_pin.core.payload.Payload"):
        _scene(payload=3.0)
    with pytest.raises(InvalidInputError, match=r"must hold Wall objects"):
        _scene(walls=["wall"])
    with pytest.raises(InvalidInputError, match=r"expected ArmSpec, Robot or a robot name"):
        _scene(arms=[ArmSpec("planar_arm_1"), 42])
    r = load_robot("planar_arm_1", with_geometry=False)
    with pytest.raises(InvalidInputError, match=r"distinct prefix"):
        _scene(arms=[r, load_robot("planar_arm_2", base=BASE2, with_geometry=False)])


def test_wall_actuator_noise_validation() -> None:
    with pytest.raises(InvalidInputError, match=r"Wall.normal must be a non-zero vector"):
        Wall(point=np.array([0, 0, 0.0]), normal=np.array([0, 0, 0.0]))
    with pytest.raises(NotPositiveError, match=r"Wall.stiffness must be > 0"):
        Wall(point=np.array([0, 0, 0.0]), normal=np.array([1, 0, 0.0]), stiffness=0.0)
    with pytest.raises(InvalidInputError, match=r"Wall.damping must be finite and >= 0"):
        Wall(point=np.array([0, 0, 0.0]), normal=np.array([1, 0, 0.0]), damping=-1.0)
    with pytest.raises(InvalidInputError, match=r"Wall.friction must be finite and >= 0"):
        Wall(point=np.array([0, 0, 0.0]), normal=np.array([1, 0, 0.0]), friction=-0.1)
    np.testing.assert_allclose(Wall(point=np.zeros(3), normal=np.array([3, 0, 4.0])).normal, np.array([0.6, 0, 0.8]))
    with pytest.raises(NotPositiveError, match=r"Actuator.cutoff must be > 0"):
        Actuator(cutoff=0.0)
    with pytest.raises(InvalidInputError, match=r"Actuator.order"):
        Actuator(order="both")  # type: ignore[arg-type]
    with pytest.raises(NotPositiveError, match=r"Actuator.torque_limit"):
        Actuator(torque_limit=-5.0)


def test_non_positive_mass_and_bad_inertia_refused() -> None:
    from mic_pin.exceptions import NotPositiveDefiniteError

    with pytest.raises(NotPositiveError, match=r"Payload.mass"):
        Payload(0.0, np.eye(3))
    with pytest.raises(NotPositiveDefiniteError, match=r"Payload.inertia"):
        Payload(1.0, np.diag([1.0, -1.0, 1.0]))


def test_cylinder_contact_points_and_grasp_check() -> None:
    cyl = Payload(1.0, np.eye(3) * 0.01, shape=Cylinder(0.05, 0.2))
    g = Grasp(0, pin.SE3(np.eye(3), np.array([0.05, 0.0, 0.0])), "rigid")
    scene = Scene(arms=["panda"], payload=cyl, grasps=[g])
    assert scene.contact_points is not None and scene.contact_points.shape == (16, 3)
    np.testing.assert_allclose(np.hypot(scene.contact_points[:, 0], scene.contact_points[:, 1]), 0.05)
    with pytest.raises(InvalidInputError, match=r"cylinder"):
        Scene(arms=["panda"], payload=cyl, grasps=[Grasp(0, pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.2])))])


def test_reserved_series_name_refused(tmp_path: Path) -> None:
    with pytest.raises(InvalidInputError, match=r"reserved"):
        SimResult(series={"__metadata_json__": np.zeros(2)}).save(tmp_path / "x.npz")


# ---------------------------------------------------------------------------------------------- actuators
def test_butterworth_step_response_matches_closed_form() -> None:
    w0, dt = 30.0, 1e-3
    bank = ActuatorBank([Actuator(cutoff=w0)], [np.array([np.inf])], dt)
    y = []
    for _ in range(400):
        y.append(bank.output(np.array([1.0]))[0])
        bank.advance(np.array([1.0]))
    t = np.arange(400) * dt
    z = 1 / np.sqrt(2)
    wd = w0 * np.sqrt(1 - z * z)
    exact = 1 - np.exp(-z * w0 * t) * (np.cos(wd * t) + z / np.sqrt(1 - z * z) * np.sin(wd * t))
    np.testing.assert_allclose(y, exact, atol=1e-12)
    assert max(y) == pytest.approx(1 + np.exp(-np.pi * z / np.sqrt(1 - z * z)), abs=1e-4)  # 4.3 % overshoot


def test_saturation_order() -> None:
    dt, lim = 1e-3, 1.0
    out = {}
    for order in ("filter_then_saturate", "saturate_then_filter"):
        bank = ActuatorBank([Actuator(cutoff=30.0, torque_limit=lim, order=order)], [np.array([lim])], dt)
        ys = []
        for _ in range(300):
            ys.append(bank.output(np.array([5.0]))[0])
            bank.advance(np.array([5.0]))
        out[order] = np.array(ys)
    assert out["filter_then_saturate"].max() == pytest.approx(lim)  # the motor limit holds
    assert out["saturate_then_filter"].max() == pytest.approx(lim * 1.0432, abs=1e-3)  # the filter overshoots it
    no_filter = ActuatorBank([Actuator(torque_limit=lim)], [np.array([lim])], dt)
    assert no_filter.output(np.array([-3.0]))[0] == -lim


# ---------------------------------------------------------------------------------------------- initial states
def test_example2_initial_state_closes_the_chain() -> None:
    setup = example2_scene()
    st = setup.state
    np.testing.assert_allclose(st.q[0], PAPER_EXAMPLE2_INITIAL[:2])
    # each EE on its grasp frame (the RCC at rest)
    for g in setup.scene.grasps:
        r = setup.scene.robots[g.arm]
        d = r.model.createData()
        pin.framesForwardKinematics(r.model, d, st.q[g.arm])
        np.testing.assert_allclose(
            d.oMf[r.ee_frame_id].translation, grasp_target(g, st.object_pose).translation, atol=1e-9
        )
    # the paper's printed arm-2 angles are 0.1 m off the grasp: that is what the IK repairs
    r2 = setup.scene.robots[1]
    d = r2.model.createData()
    pin.framesForwardKinematics(r2.model, d, np.array(PAPER_EXAMPLE2_INITIAL[2:]))
    gap = d.oMf[r2.ee_frame_id].translation - grasp_target(setup.scene.grasps[1], st.object_pose).translation
    assert 0.1 < np.linalg.norm(gap) < 0.15
    # a run starts quiet: RCC force zero, no constraint residual
    res = Simulator(setup.scene, dt=1e-3).run(None, 0.01, st)
    assert np.abs(res["wrist_wrench1"]).max() < 1e-6
    assert res["constraint_residual"].max() < 1e-9


def test_ik_rigid_panda_and_consistent_velocities() -> None:
    setup = two_panda_box_scene()
    st = setup.state
    twist = np.array([0.05, -0.02, 0.01, 0.1, 0.0, -0.2])
    st2 = solve_grasp_configuration(setup.scene, st.object_pose, q_guess=st.q, object_twist=twist)
    for g in setup.scene.grasps:
        r = setup.scene.robots[g.arm]
        d = r.model.createData()
        pin.framesForwardKinematics(r.model, d, st2.q[g.arm])
        oMe = d.oMf[r.ee_frame_id]
        oMt = grasp_target(g, st2.object_pose)
        assert np.linalg.norm(pin.log6(oMe.actInv(oMt)).vector) < 1e-9
        lo, hi = r.model.lowerPositionLimit, r.model.upperPositionLimit
        assert np.all(st2.q[g.arm] >= lo) and np.all(st2.q[g.arm] <= hi)
        # EE twist = the grasp frame's twist (rigid)
        J = pin.computeFrameJacobian(r.model, d, st2.q[g.arm], r.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)
        v_e = J @ st2.v[g.arm]
        r_e = oMt.translation - st2.object_pose.translation
        np.testing.assert_allclose(v_e, np.concatenate([twist[:3] + np.cross(twist[3:], r_e), twist[3:]]), atol=1e-9)


def test_ik_out_of_reach_raises() -> None:
    scene = _scene()
    with pytest.raises(InitialConfigurationError, match=r"arm 0 .* cannot reach") as info:
        solve_grasp_configuration(scene, pin.SE3(np.eye(3), np.array([5.0, 5.0, 0.0])))
    assert info.value.arm == 0 and info.value.residual > 1.0
    with pytest.raises(InvalidInputError, match=r"q_guess needs one configuration per arm"):
        solve_grasp_configuration(scene, pin.SE3.Identity(), q_guess=[np.zeros(2)])
    with pytest.raises(InvalidInputError, match=r"object_pose must be a pinocchio.SE3"):
        solve_grasp_configuration(scene, np.eye(4))


def test_panda_box_scene_third_arm_holds_the_top_face() -> None:
    """With ``third_base_x`` a third Panda stands behind the box, its hand on the top face pointing down; every EE
    sits on its grasp frame at the initial pose, and the first two arms are those of :func:`two_panda_box_scene`."""
    three = panda_box_scene(third_base_x=-0.05, box_size=(0.2, 0.3, 0.1))
    two = two_panda_box_scene(box_size=(0.2, 0.3, 0.1))
    assert three.scene.n_arms == 3 and three.scene.name == "three_panda_box" and two.scene.name == "two_panda_box"
    np.testing.assert_allclose(three.scene.grasps[2].placement.translation, [0.0, 0.0, 0.05])
    np.testing.assert_allclose(three.scene.robots[2].base.translation, [-0.05, 0.0, 0.0])
    for i, r in enumerate(three.scene.robots):
        data = r.model.createData()
        pin.framesForwardKinematics(r.model, data, three.state.q[i])
        oMe = data.oMf[r.ee_frame_id]
        target = grasp_target(three.scene.grasps[i], three.state.object_pose)
        np.testing.assert_allclose(oMe.translation, target.translation, atol=1e-8)
        np.testing.assert_allclose(oMe.rotation, target.rotation, atol=1e-8)
    np.testing.assert_allclose(data.oMf[r.ee_frame_id].rotation[:, 2], [0.0, 0.0, -1.0], atol=1e-8)  # arm 2 points down
    for i in range(2):
        np.testing.assert_allclose(three.state.q[i], two.state.q[i], atol=1e-12)
    assert three.scene.walls[0].point[0] == pytest.approx(0.45 + 0.1 + 0.1)
