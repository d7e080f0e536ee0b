"""The plant's compiled kernels give the same doubles as the Python reference they replace (bit for bit)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.grasp import Grasp
from mic_pin.exceptions import InvalidInputError
from mic_pin.scenarios.scenes import example2_scene, panda_box_scene
from mic_pin.sim import Scene, Simulator, State, Wall, points_in_world
from mic_pin.sim.forces import Interaction, InteractionModel
from mic_pin.sim.integrators import (
    euler_step,
    euler_step_reference,
    plant_dynamics,
    rk2_step,
    rk2_step_reference,
    rk4_step,
    rk4_step_reference,
    stepper,
    workspace,
)
from mic_pin.sim.kernels import JOINT_COULOMB, JOINT_DAMPING, JOINT_LIMITS
from mic_pin.sim.limits import JointLaw, JointTorques
from mic_pin.sim.measurement import MeasurementModel
from mic_pin.sim.sensors import Sensors
from tests.sim_helpers import planar_closed_chain


def _compliant_pandas(stiffness: np.ndarray) -> tuple[Scene, State]:
    """Two Pandas on a box by compliant grasps of ``stiffness``; a wall with friction ahead and a floor below."""
    setup = panda_box_scene(wall_friction=0.4, wall_gap=0.02)
    s = setup.scene
    grasps = [Grasp(g.arm, g.placement, "compliant", stiffness=stiffness, damping=0.02 * stiffness) for g in s.grasps]
    floor = Wall(point=np.array([0.0, 0.0, 0.3]), normal=np.array([0.0, 0.0, 1.0]), friction=0.7, damping=50.0)
    walls = [*s.walls, floor]
    return Scene(arms=s.robots, payload=s.payload, grasps=grasps, walls=walls, gravity=s.gravity), setup.state


def _scenes() -> dict[str, tuple[Scene, State]]:
    ex2 = example2_scene()
    pandas = panda_box_scene(wall_gap=0.02, wall_friction=0.3)
    return {
        "example2 (planar, pivot + isotropic RCC, wall)": (ex2.scene, ex2.state),
        "two pandas (rigid, wall with friction)": (pandas.scene, pandas.state),
        "two pandas (isotropic compliant, two walls)": _compliant_pandas(np.array([2e4, 2e4, 2e4])),
        "planar compliant (no walls)": planar_closed_chain("compliant"),
    }


SCENES = _scenes()


def _random_states(sim: Simulator, state: State, n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """States around ``state`` (random velocities), the object moved to within ±2 cm of touching the first wall."""
    rng = np.random.default_rng(seed)
    q0, _ = sim.full_state(state)
    shift = np.zeros(3)
    if sim.forces.has_contacts:
        wall = sim.forces.walls[0]
        gap = -float(np.max(wall.penetration(points_in_world(state.object_pose, sim.forces.contact_points))))
        shift = -gap * wall.normal
    iq, planar = sim.plant.object_iq, sim.plant.planar
    out = []
    for _ in range(n):
        dq = 0.05 * rng.standard_normal(sim.model.nv)
        dq[sim.plant.object_v_index] *= 0.1
        q = pin.integrate(sim.model, q0, dq)
        move = shift + (0.02 * rng.uniform(-1.0, 1.0) * sim.forces.walls[0].normal if sim.forces.has_contacts else 0.0)
        q[iq : iq + (2 if planar else 3)] += move[: 2 if planar else 3]
        out.append((q, rng.standard_normal(sim.model.nv)))
    return out


def _same_interaction(a: Interaction, b: Interaction) -> None:
    assert a.tau.tobytes() == b.tau.tobytes()
    assert a.R == b.R and a.p == b.p and a.twist.tobytes() == b.twist.tobytes()
    assert a.points.shape == b.points.shape and a.points.tobytes() == b.points.tobytes()
    assert a.contact.tobytes() == b.contact.tobytes()
    assert a.compliant.keys() == b.compliant.keys()
    for i in a.compliant:
        assert a.compliant[i].tobytes() == b.compliant[i].tobytes()
    assert a.oMo.homogeneous.tobytes() == b.oMo.homogeneous.tobytes()


@pytest.mark.parametrize("name", list(SCENES))
def test_compiled_forces_equal_the_reference_bit_for_bit(name: str) -> None:
    """generalized_force and evaluate: the compiled kernel's doubles are the reference's, contacts and springs on."""
    scene, state = SCENES[name]
    sim = Simulator(scene, dt=1e-3)
    fast, ref = InteractionModel(sim.plant, scene), InteractionModel(sim.plant, scene, compiled=False)
    assert fast.compiled and not ref.compiled
    rng = np.random.default_rng(3)
    touching = 0
    for q, v in _random_states(sim, state, 300, seed=1):
        base = rng.standard_normal(sim.model.nv) if rng.random() < 0.5 else np.zeros(sim.model.nv)
        ta, tb = fast.generalized_force(q, v, base), ref.generalized_force(q, v, base)
        assert ta.tobytes() == tb.tobytes()
        ea, eb = fast.evaluate(q, v), ref.evaluate(q, v)
        _same_interaction(ea, eb)
        touching += eb.points.shape[0] > 0 and bool(np.any(eb.points != 0.0))
    if fast.has_contacts:
        assert 30 <= touching <= 270, touching  # both sides of the contact law are exercised


@pytest.mark.parametrize("name", list(SCENES))
def test_compiled_joint_torques_equal_the_reference_bit_for_bit(name: str) -> None:
    """The kernel's joint limit, damping and friction torques (JointTorques.add's) with the springs and contacts.

    Friction raised on every arm joint and the configurations spread (some joints beyond their limits), so that
    every joint term acts.
    """
    scene, state = SCENES[name]
    sim = Simulator(scene, dt=1e-3)
    model = sim.model.copy()
    arm_v = np.arange(sum(a.nv for a in sim.plant.arms))
    model.damping[arm_v] += 0.3
    model.friction[arm_v] += 0.7
    plant = replace(sim.plant, model=model, data=model.createData())
    joints = JointTorques(plant, JointLaw(), 1e-3)
    assert joints.kernel_flags == JOINT_LIMITS | JOINT_DAMPING | JOINT_COULOMB
    fast, ref = InteractionModel(plant, scene, joints), InteractionModel(plant, scene, joints, compiled=False)
    assert fast.compiled and not ref.compiled
    rng = np.random.default_rng(7)
    beyond = 0
    lo, up = joints.table.lower, joints.table.upper
    for q, v in _random_states(sim, state, 200, seed=3):
        q = q.copy()
        for j, (a, b) in enumerate(zip(lo, up)):  # a finite limit: anywhere within 30 % of the range beyond it
            if np.isfinite(a) and np.isfinite(b):
                q[joints.table.iq[j]] = rng.uniform(a - 0.3 * (b - a), b + 0.3 * (b - a))
        beyond += bool(np.any((q[joints.table.iq] > up) | (q[joints.table.iq] < lo)))
        base = rng.standard_normal(model.nv) if rng.random() < 0.5 else np.zeros(model.nv)
        ta, tb = fast.generalized_force(q, v, base), ref.generalized_force(q, v, base)
        assert ta.tobytes() == tb.tobytes()
        assert fast.stage_force(q, v, base).tobytes() == tb.tobytes()
        _same_interaction(fast.evaluate(q, v), ref.evaluate(q, v))
    if joints.kernel_limits.shape[0]:
        assert beyond >= 20, beyond


@pytest.mark.parametrize("name", list(SCENES))
def test_fused_dynamics_equal_the_staged_calls_bit_for_bit(name: str) -> None:
    """The simulator's fused dynamics closure gives plant_dynamics(stage_force)'s (and the reference's) doubles."""
    scene, state = SCENES[name]
    sim = Simulator(scene, dt=1e-3)
    staged = plant_dynamics(sim.plant, sim.forces.generalized_force, sim.prox)
    ref = InteractionModel(sim.plant, scene, JointTorques(sim.plant, sim.joint_law, sim.dt), compiled=False)
    reference = plant_dynamics(sim.plant, ref.generalized_force, sim.prox)
    fused = sim.forces.fused_dynamics(sim.prox)
    rng = np.random.default_rng(11)
    for q, v in _random_states(sim, state, 40, seed=6):
        held = 5.0 * rng.standard_normal(sim.model.nv)
        held[sim.plant.object_v_index] = 0.0
        a = fused(q, v, held).copy()
        assert a.tobytes() == staged(q, v, held).tobytes() == reference(q, v, held).tobytes()


def test_rotational_or_anisotropic_springs_use_the_reference() -> None:
    """Springs outside the kernel (anisotropic, rotational) run on the Python reference."""
    scene, _ = _compliant_pandas(np.array([1e4, 2e4, 3e4]))
    assert not InteractionModel(Simulator(scene, dt=1e-3).plant, scene).compiled
    scene, _ = _compliant_pandas(np.array([2e4, 2e4, 2e4, 50.0, 50.0, 50.0]))
    assert not InteractionModel(Simulator(scene, dt=1e-3).plant, scene).compiled


Step = Callable[..., tuple[np.ndarray, ...]]


@pytest.mark.parametrize("name", list(SCENES))
def test_compiled_integrator_steps_equal_the_reference_bit_for_bit(name: str) -> None:
    """euler, rk2, rk4: the kernels' stage arithmetic gives the reference steps' doubles."""
    scene, state = SCENES[name]
    sim = Simulator(scene, dt=1e-3)
    model, data, forces = sim.model, sim.data, sim.forces
    cm, cd = sim.plant.constraint_models, sim.plant.constraint_datas

    def accel(q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        if len(cm):
            return pin.constraintDynamics(model, data, q, v, tau, cm, cd, sim.prox)
        return pin.aba(model, data, q, v, tau)

    def dynamics(q: np.ndarray, v: np.ndarray, held: np.ndarray) -> np.ndarray:
        return accel(q, v, forces.generalized_force(q, v, held))

    ov, planar = sim.plant.object_v_index, sim.plant.planar
    rng = np.random.default_rng(5)
    for q, v in _random_states(sim, state, 40, seed=2):
        held = 5.0 * rng.standard_normal(model.nv)
        held[ov] = 0.0
        a0 = dynamics(q, v, held)
        qa, va = euler_step(model, q, v, a0, sim.dt)
        qb, vb = euler_step_reference(model, q, v, a0, sim.dt)
        assert qa.tobytes() == qb.tobytes() and va.tobytes() == vb.tobytes()
        for fast, ref in ((rk2_step, rk2_step_reference), (rk4_step, rk4_step_reference)):
            qa, va = fast(model, q, v, a0, sim.dt, dynamics, held, ov, planar)
            qb, vb = ref(model, q, v, a0, sim.dt, accel, forces.generalized_force, held, ov, planar)
            assert qa.tobytes() == qb.tobytes() and va.tobytes() == vb.tobytes(), fast.__name__


@pytest.mark.parametrize("name", list(SCENES))
def test_simulator_steppers_equal_the_integrator_steps_bit_for_bit(name: str) -> None:
    """stepper (the kernels at their entry points, the simulator's fused dynamics): euler_step's, rk2_step's and
    rk4_step's doubles, from states where the walls and springs act."""
    scene, state = SCENES[name]
    sim = Simulator(scene, dt=1e-3)
    model, ov, planar = sim.model, sim.plant.object_v_index, sim.plant.planar
    dynamics = sim.forces.fused_dynamics(sim.prox)
    steps = {i: stepper(model, i, sim.dt, dynamics, ov, planar, workspace(model.nv)) for i in ("euler", "rk2", "rk4")}
    rng = np.random.default_rng(8)
    for q, v in _random_states(sim, state, 30, seed=4):
        held = 5.0 * rng.standard_normal(model.nv)
        held[ov] = 0.0
        a0 = dynamics(q, v, held).copy()
        qa, va = steps["euler"](q, v, a0, held)
        qb, vb = euler_step(model, q, v, a0, sim.dt)
        assert qa.tobytes() == qb.tobytes() and va.tobytes() == vb.tobytes()
        for name_, ref in (("rk2", rk2_step), ("rk4", rk4_step)):
            qa, va = steps[name_](q, v, a0, held)
            qb, vb = ref(model, q, v, a0, sim.dt, dynamics, held, ov, planar)
            assert qa.tobytes() == qb.tobytes() and va.tobytes() == vb.tobytes(), name_
            assert not np.array_equal(qa, q)  # the step moved


def test_stepper_refuses_an_unknown_integrator_or_a_foreign_workspace() -> None:
    scene, _ = SCENES["planar compliant (no walls)"]
    sim = Simulator(scene, dt=1e-3)
    m, dyn, ov = sim.model, sim.forces.fused_dynamics(sim.prox), sim.plant.object_v_index
    with pytest.raises(InvalidInputError, match="unknown integrator"):
        stepper(m, "rk3", 1e-3, dyn, ov, True, workspace(m.nv))  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="workspace"):
        stepper(m, "rk4", 1e-3, dyn, ov, True, workspace(m.nv + 1))
    with pytest.raises(InvalidInputError, match="workspace"):
        stepper(m, "rk4", 1e-3, dyn, ov, True, tuple(w.astype(np.float32) for w in workspace(m.nv)))


@pytest.mark.parametrize("name", [n for n in SCENES if "rigid" in n or "pivot" in n])
def test_compiled_wrist_wrenches_equal_the_reference_bit_for_bit(name: str) -> None:
    """The constraints' wrist wrenches and residuals: the kernel's doubles are the reference's."""
    scene, state = SCENES[name]
    sim = Simulator(scene, dt=1e-3)
    fast = MeasurementModel(sim.plant, scene, Sensors())
    ref = MeasurementModel(sim.plant, scene, Sensors(), compiled=False)
    cm, cd = sim.plant.constraint_models, sim.plant.constraint_datas
    for q, v in _random_states(sim, state, 50, seed=4):
        frc = sim.forces.evaluate(q, v)
        pin.constraintDynamics(sim.model, sim.data, q, v, frc.tau, cm, cd, sim.prox)
        wa: dict[int, np.ndarray] = {}
        wb: dict[int, np.ndarray] = {}
        assert fast.constraint_wrenches(frc.R, wa) == ref.constraint_wrenches(frc.R, wb)
        assert wa.keys() == wb.keys() and len(wa) == len(cm)
        for arm in wa:
            assert wa[arm].tobytes() == wb[arm].tobytes()


def test_watch_flags_are_the_conditions_in_numpy() -> None:
    """The plant watch's first look: each bit is its condition's any(), NaN entries never counting, inf limits off."""
    from mic_pin.sim.kernels import watch_flags

    rng = np.random.default_rng(5)
    seen = set()
    for _ in range(400):
        cmd, q, v = (rng.uniform(-2.0, 2.0, 6) for _ in range(3))
        for x in (cmd, q, v):
            x[rng.random(6) < 0.1] = np.nan
        tlim = np.where(rng.random(6) < 0.2, np.inf, rng.uniform(0.5, 3.0, 6))
        qi, vi = rng.permutation(6)[:4], rng.permutation(6)[:3]
        lo, up = rng.uniform(-3.0, -0.8, 4), rng.uniform(0.8, 3.0, 4)
        vmax = rng.uniform(0.5, 3.0, 3)
        flags = watch_flags(cmd, tlim, q, qi.astype(np.int64), np.stack([lo, up], axis=1), v, vi.astype(np.int64), vmax)
        expect = (
            int(bool(np.any(np.abs(cmd) > tlim)))
            | 2 * int(bool(np.any((q[qi] >= up) | (q[qi] <= lo))))
            | 4 * int(bool(np.any(np.abs(v[vi]) > vmax)))
        )
        assert flags == expect
        seen.add(flags)
    assert len(seen) == 8  # every combination of the three bits occurred
    assert watch_flags(np.full(6, 1e9), np.zeros(0), np.zeros(6), np.zeros(0, dtype=np.int64), np.zeros((0, 2)),
                       np.zeros(6), np.zeros(0, dtype=np.int64), np.zeros(0)) == 0  # fmt: skip


def test_entry_points_check_their_arguments_types_in_strict_mode(monkeypatch: pytest.MonkeyPatch) -> None:
    """MIC_PIN_AOT=strict (the test suite's mode): an argument of another type than the entry point's is refused."""
    from mic_pin.sim.kernels import entry_point, rk_first

    z = np.zeros(3)
    monkeypatch.setenv("MIC_PIN_AOT", "strict")
    first = entry_point(rk_first, z, z, 0.5, z, z)
    th, vs = np.zeros(3), np.zeros(3)
    first(np.ones(3), np.ones(3), 0.5, th, vs)
    assert th.tolist() == [0.5] * 3 and vs.tolist() == [1.5] * 3
    with pytest.raises(TypeError, match="argument 0"):
        first(np.ones(3, dtype=np.float32), np.ones(3), 0.5, th, vs)
    with pytest.raises(TypeError, match="argument 1"):
        first(np.ones(3), np.ones(6)[::2], 0.5, th, vs)  # not C-contiguous
    with pytest.raises(TypeError, match="4 arguments, declared 5"):
        first(np.ones(3), np.ones(3), 0.5, th)
    monkeypatch.setenv("MIC_PIN_AOT", "1")
    assert entry_point(rk_first, z, z, 0.5, z, z) is not first  # outside strict mode: the bare entry point
