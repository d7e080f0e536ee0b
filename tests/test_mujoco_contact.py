"""The MuJoCo plant's rigid-contact walls (``MujocoSimulator(..., walls="contact")``).

A free box resting on a rigid floor and pushed by gravity into a rigid side wall: the recorded contact wrench is
the static balance m g, pointing away from the wall (along its outward normal), with no moment about the CoM; during
an impact on an edge the wrench read from ``mj_contactForce`` (rotated to the world, shifted to the CoM) equals the
contacts' generalised force Jᵀ λ on the object's free joint. MIC with the library's defaults pushing the box into a
rigid wall settles without chatter on k_p d. Penalty walls stay the default.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.payload import Payload
from mic_pin.exceptions import InvalidInputError, NotPositiveError
from mic_pin.mujoco import ContactSettings, MujocoSimulator, build_mujoco_model
from mic_pin.scenarios import TaskRun, run_task, two_panda_wall_task
from mic_pin.sim import Scene, State, Wall

G = 9.81
BOX = Payload.box(2.0, [0.2, 0.1, 0.3])


def _free_box(wall: Wall, gravity: np.ndarray, payload: Payload = BOX) -> Scene:
    return Scene(arms=[], payload=payload, grasps=[], walls=[wall], gravity=gravity)


def _state(pose: pin.SE3) -> State:
    return State(q=[], v=[], object_pose=pose)


@pytest.mark.parametrize(
    ("normal", "gravity"),
    [
        (np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -G])),  # a floor under gravity
        (np.array([-1.0, 0.0, 0.0]), np.array([G, 0.0, 0.0])),  # a wall at +x, the box pushed into it along +x
    ],
)
def test_resting_box_contact_balances_gravity_and_points_away_from_the_wall(
    normal: np.ndarray, gravity: np.ndarray
) -> None:
    wall = Wall(point=np.zeros(3), normal=normal)
    sim = MujocoSimulator(_free_box(wall, gravity), dt=1e-3, walls="contact")
    # the box 5 mm off the wall, its 0.2 x 0.1 face towards it, falls onto it and settles
    half = 0.5 * BOX.shape.size  # type: ignore[union-attr]
    along = float(np.abs(normal) @ half)
    res = sim.run(None, 0.5, _state(pin.SE3(np.eye(3), (along + 0.005) * normal)))
    W = res["contact_force"][-1]
    np.testing.assert_allclose(W[:3], -BOX.mass * gravity, rtol=1e-9, atol=1e-9)  # = m g along +normal
    assert float(W[:3] @ normal) == pytest.approx(BOX.mass * G, rel=1e-9)  # pushes the object away
    np.testing.assert_allclose(W[3:], 0.0, atol=1e-9)  # through the CoM: no moment about it
    # the box sinks into the soft constraint by micrometres at most, and the force is split over the face's corners
    depth = along - float(res["object_position"][-1] @ normal)
    assert 0.0 <= depth < 1e-6
    points = np.array([res[f"contact_force_point{k}"][-1] for k in range(8)])
    np.testing.assert_allclose(points.sum(axis=0), W[:3], rtol=1e-12, atol=1e-12)
    assert int(np.sum(np.linalg.norm(points, axis=1) > 1.0)) == 4
    assert res.metadata["simulation"]["walls"] == "contact"


def test_a_cylinder_payload_rests_on_its_end_face() -> None:
    cyl = Payload.cylinder(1.5, 0.05, 0.2)
    floor = Wall(point=np.zeros(3), normal=np.array([0.0, 0.0, 1.0]))
    sim = MujocoSimulator(_free_box(floor, np.array([0.0, 0.0, -G]), cyl), walls="contact")
    res = sim.run(None, 0.5, _state(pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.105]))))
    np.testing.assert_allclose(res["contact_force"][-1], [0.0, 0.0, 1.5 * G, 0.0, 0.0, 0.0], atol=1e-9)
    assert res["object_position"][-1][2] == pytest.approx(0.1, abs=1e-6)


def test_contact_wrench_is_the_contacts_generalised_force_during_an_impact() -> None:
    """mj_contactForce rotated from the contact frame and moved to the CoM = Jᵀ λ of the contact rows."""
    floor = Wall(point=np.zeros(3), normal=np.array([0.0, 0.0, 1.0]))
    sim = MujocoSimulator(_free_box(floor, np.array([0.0, 0.0, -G])), dt=1e-3, walls="contact")
    R0 = pin.utils.rotate("x", 0.4) @ pin.utils.rotate("y", 0.3)  # lands on a corner: force and moment
    sim.reset(_state(pin.SE3(R0, np.array([0.0, 0.0, 0.25]))))
    m, d = sim.mj.model, sim.mj.data
    ov = sim.mj.object_dof
    contact_rows = int(mujoco.mjtConstraint.mjCNSTR_CONTACT_FRICTIONLESS)
    checked = 0
    for _ in range(400):
        sim.step(np.zeros(0))
        mujoco.mj_forward(m, d)
        W, points = sim.contact_reading()
        vec = np.where(d.efc_type[: d.nefc] == contact_rows, d.efc_force[: d.nefc], 0.0)
        gen = np.zeros(m.nv)
        mujoco.mj_mulJacTVec(m, d, gen, vec)
        R = d.xmat[sim.mj.object_body].reshape(3, 3)
        expected = np.concatenate([gen[ov : ov + 3], R @ gen[ov + 3 : ov + 6]])  # free joint: world f, body-axis n
        scale = max(1.0, float(np.abs(expected).max()))
        np.testing.assert_allclose(W, expected, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(points.sum(axis=0), W[:3], rtol=0, atol=1e-9 * scale)
        if np.linalg.norm(W[3:]) > 1e-3:
            checked += 1
            assert W[2] > 0.0  # the floor pushes up (along its normal), never pulls
    assert checked > 5  # the check ran with contact moments


def test_contact_settings_reach_the_mujoco_model_and_the_metadata() -> None:
    wall = Wall.at_x(0.3)
    scene = _free_box(wall, np.zeros(3))
    mm = build_mujoco_model(scene, dt=5e-4, walls="contact")
    assert mm.walls == "contact" and len(mm.wall_geoms) == 1 and len(mm.object_geoms) == 1
    for g in (*mm.wall_geoms, *mm.object_geoms):
        np.testing.assert_allclose(mm.model.geom_solref[g], [1e-3, 1.0])  # τ = 2 dt, critically damped
        np.testing.assert_allclose(mm.model.geom_solimp[g][:2], [0.9999, 0.9999])
        assert mm.model.geom_condim[g] == 1  # frictionless
    plane = mm.wall_geoms[0]
    assert mm.model.geom_type[plane] == mujoco.mjtGeom.mjGEOM_PLANE
    mujoco.mj_forward(mm.model, mm.data)
    np.testing.assert_allclose(mm.data.geom_xmat[plane].reshape(3, 3)[:, 2], wall.normal, atol=1e-12)  # +z = normal
    np.testing.assert_allclose(mm.model.geom_size[mm.object_geoms[0]], 0.5 * BOX.shape.size)  # type: ignore[union-attr]
    assert mm.model.body_mass[mm.object_body] == BOX.mass  # the massless geom leaves the payload's inertia
    soft = ContactSettings(timeconst=0.01, dampratio=0.7, condim=3, friction=(0.5, 0.0, 0.0))
    sim = MujocoSimulator(scene, dt=1e-3, walls="contact", contact=soft)
    assert sim.mj.model.geom_condim[sim.mj.wall_geoms[0]] == 3
    np.testing.assert_allclose(sim.mj.model.geom_friction[sim.mj.wall_geoms[0]], [0.5, 0.0, 0.0])
    meta = sim.run(None, 0.002, _state(pin.SE3.Identity())).metadata["simulation"]
    assert meta["walls"] == "contact"
    assert meta["contact"]["solref"] == [0.01, 0.7] and meta["contact"]["condim"] == 3


def test_penalty_walls_stay_the_default() -> None:
    scene = _free_box(Wall.at_x(0.3), np.zeros(3))
    sim = MujocoSimulator(scene)
    assert sim.walls == "penalty" and sim.contact is None
    assert sim.mj.model.ngeom == 0 and sim.mj.model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert sim.forces.has_contacts  # mic-pin's penalty law
    meta = sim.run(None, 0.002, _state(pin.SE3.Identity())).metadata["simulation"]
    assert meta["walls"] == "penalty" and meta["contact"] is None


def test_bad_wall_options_raise() -> None:
    scene = _free_box(Wall.at_x(0.3), np.zeros(3))
    with pytest.raises(InvalidInputError, match="walls"):
        MujocoSimulator(scene, walls="rigid")
    with pytest.raises(InvalidInputError, match="walls='contact'"):
        MujocoSimulator(scene, contact=ContactSettings())
    with pytest.raises(InvalidInputError, match="shape"):
        MujocoSimulator(_free_box(Wall.at_x(0.3), np.zeros(3), Payload(1.0, np.eye(3) * 0.01)), walls="contact")
    with pytest.raises(InvalidInputError, match="condim"):
        ContactSettings(condim=2)
    with pytest.raises(InvalidInputError, match="friction"):
        ContactSettings(friction=(1.0, -1.0, 0.0))
    with pytest.raises(InvalidInputError, match="impedance"):
        ContactSettings(impedance=1.5)
    with pytest.raises(NotPositiveError, match=r"ContactSettings\.timeconst"):
        ContactSettings(timeconst=0.0)


@pytest.fixture(scope="module")
def mic_run() -> TaskRun:
    """MIC with the library's defaults pushes the box 2 cm into a rigid wall (8 cm beyond it), 0.9 s."""
    task = two_panda_wall_task(wall_gap=0.02, move_time=0.4, duration=0.9)
    return run_task(task, "mic", plant="mujoco", simulator_options={"walls": "contact"}, warn=False)


def test_mic_defaults_settle_on_a_rigid_wall_at_kp_times_depth(mic_run: TaskRun) -> None:
    m = mic_run.metrics
    assert m.completed and m.stable and not m.chatter, m.chatter_reasons
    assert m.contact_losses_steady == 0 and m.contact_fraction_steady == 1.0
    assert mic_run.prediction is not None and mic_run.prediction.depth is not None
    depth = mic_run.prediction.depth
    kp = float(mic_run.task.gains.k_p[0, 0])
    assert m.contact_force_predicted == pytest.approx(kp * depth, rel=1e-12)  # a rigid wall: no series spring
    assert m.contact_force_steady == pytest.approx(kp * depth, rel=0.01)
    assert m.contact_force_spread < 0.01 * kp * depth
    # the environment's wrench on the object points away from the wall (its outward normal, -x)
    W = mic_run.result["contact_force"][-1]
    normal = mic_run.task.scene.walls[0].normal
    assert W[0] < 0.0 and float(W[:3] @ normal) == pytest.approx(float(np.linalg.norm(W[:3])), rel=1e-9)
    assert mic_run.result.metadata["simulation"]["walls"] == "contact"
