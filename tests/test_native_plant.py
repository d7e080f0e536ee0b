"""The native plant step (mic_pin.sim._plant_step) against the Python step: the same doubles, by step and by run.

The native step holds its own copy of the combined model and the grasp constraints and calls the plant's force
kernel back for each stage; every comparison here is exact (``assert_array_equal``): it runs the same Pinocchio and
Eigen code with the same flags as the ``pin`` wheel, and the numba kernels' operations in their order.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

import mic_pin.native
from mic_pin.scenarios import run_task
from mic_pin.scenarios.scenes import example2_scene, mixed_arm_bar_scene
from mic_pin.scenarios.wall_tasks import two_panda_wall_task
from mic_pin.sim import Actuator, SensorNoise, Simulator
from mic_pin.sim.integrators import stepper, workspace
from tests.native_helpers import assert_built_where_required, check_loader_reasons, native_module

MODULE, WHY, needs_native = native_module("mic_pin.sim._plant_step", "the native plant step")


def test_the_native_plant_step_loads_where_ci_requires_it() -> None:
    assert_built_where_required(MODULE, WHY)


def _pivot_planar_setup() -> tuple[Simulator, np.ndarray, np.ndarray]:
    """Example 2's planar scene with both grasps pivots (its RCC replaced: no spring), rk4."""
    setup = example2_scene()
    g0, g1 = setup.scene.grasps
    scene = dataclasses.replace(setup.scene, grasps=[g0, dataclasses.replace(g1, kind="pivot")])
    sim = Simulator(scene, dt=1e-4, integrator="rk4")
    q, v = sim.full_state(setup.state)
    return sim, q, v


def _scenes() -> dict[str, tuple[Simulator, np.ndarray, np.ndarray]]:
    out = {}
    task = two_panda_wall_task()
    for integ in ("rk4", "rk2"):
        sim = task.simulator(integrator=integ)
        out[f"two pandas {integ}"] = (sim, *sim.full_state(task.initial_state))
    bar = mixed_arm_bar_scene()
    sim = Simulator(bar.scene, dt=1e-3, integrator="rk4")
    out["panda ur5 ur10 bar rk4"] = (sim, *sim.full_state(bar.state))
    out["planar pivots rk4"] = _pivot_planar_setup()
    return out


SCENES = _scenes()


@needs_native
@pytest.mark.parametrize("name", sorted(SCENES))
def test_native_step_equals_the_python_step_bit_for_bit(name: str) -> None:
    sim, q, v = SCENES[name]
    assert sim.plant_step == "native", sim.plant_step_reason
    py = stepper(sim.model, sim.integrator, sim.dt, sim._dynamics, sim._object_v, sim._planar, workspace(sim.model.nv))
    rng = np.random.default_rng(7)
    nv, nt = sim.model.nv, sum(a.nv for a in sim.plant.arms)
    native = sim._native
    assert native is not None
    for _ in range(25):
        held = np.zeros(nv)
        held[:nt] = 5.0 * rng.normal(size=nt)
        frc = sim.forces.evaluate(q, v)
        tau0 = held + frc.tau
        a0 = sim._accel(q, v, tau0)
        q1, v1 = py(q, v, a0, held)
        q2, v2 = native(q, v, tau0, None, held)  # a0 computed in the native step
        q3, v3 = native(q, v, None, a0, held)  # a0 given
        for a, b in ((q1, q2), (v1, v2), (q1, q3), (v1, v3)):
            np.testing.assert_array_equal(a, b)
        q, v = q1, v1 + 0.05 * rng.normal(size=nv)


@needs_native
def test_tick_then_resolve_equals_fresh_constrained_dynamics() -> None:
    """The tick's dynamics and sensed wrenches, and a step's re-solve of its factorisation for another torque."""
    sim, q, v = SCENES["two pandas rk4"]
    ps = sim._native.__self__  # type: ignore[union-attr]
    rng = np.random.default_rng(3)
    model, data, cm, cd = sim.model, sim.data, sim.plant.constraint_models, sim.plant.constraint_datas
    arms = sim.measurements.wrench_constants.arms
    touched = 0
    for _ in range(10):
        tau1, held = rng.normal(size=model.nv), np.zeros(model.nv)
        q = q.copy()
        q[sim.plant.object_q_index.start] += 0.02  # (towards the wall: contact in some ticks)
        held[:14] = rng.normal(size=14)
        frc = sim.forces.evaluate(q, v)
        ext, R, p, twist, contact, points, a_tick, pos, rot = ps.tick(q, v, tau1)
        native_frc = sim.forces.interaction(q, ext, R, p, twist, contact, points)
        touched += contact is not None
        for name in ("tau", "points", "contact", "twist"):
            np.testing.assert_array_equal(getattr(native_frc, name), getattr(frc, name), err_msg=name)
        assert (native_frc.R, native_frc.p, native_frc.compliant) == (frc.R, frc.p, frc.compliant)
        np.testing.assert_array_equal(native_frc.oMo.homogeneous, frc.oMo.homogeneous)
        a_ref = pin.constraintDynamics(model, data, q, v, tau1 + frc.tau, cm, cd, sim.prox)
        np.testing.assert_array_equal(a_tick, a_ref)
        np.testing.assert_array_equal(ps.lambda_c, data.lambda_c)
        for c in range(len(cd)):
            np.testing.assert_array_equal(ps.placement_errors[c], cd[c].contact_placement_error.vector)
        wrist: dict[int, np.ndarray] = {}
        assert (pos, rot) == sim.measurements.constraint_wrenches(frc.R, wrist)
        for c, arm in enumerate(arms):
            np.testing.assert_array_equal(ps.wrenches[c], wrist[arm])
        tau0 = held + frc.tau
        q_re, v_re = ps.step(q, v, tau0, None, held)  # re-solves the tick's factorisation
        ps.dynamics(q + 0.0, v * 1.0, tau1)  # another call in between: the step must not re-solve
        q_fr, v_fr = ps.step(q, v, tau0, None, held)
        np.testing.assert_array_equal(q_re, q_fr)
        np.testing.assert_array_equal(v_re, v_fr)
        a0 = pin.constraintDynamics(model, data, q, v, tau0, cm, cd, sim.prox)
        q_py, v_py = ps.step(q, v, None, a0, held)
        np.testing.assert_array_equal(q_re, q_py)
        np.testing.assert_array_equal(v_re, v_py)
        q, v = q_re, v_re + 0.05 * rng.normal(size=model.nv)
    assert touched  # the wall acted in some ticks


@needs_native
@pytest.mark.parametrize("name", sorted(SCENES))
def test_the_force_port_equals_the_compiled_force_kernel(name: str) -> None:
    """Over states with the object pushed through its walls and the joints past their limits, moving."""
    sim, q0, _ = SCENES[name]
    ps = sim._native.__self__  # type: ignore[union-attr]
    rng = np.random.default_rng(11)
    pl = sim.plant
    hi = sim.model.upperPositionLimit
    acted = 0
    for k in range(40):
        q, v = q0.copy(), rng.normal(size=sim.model.nv)
        for a in pl.arms:  # some joints beyond their limits
            qa = q[a.q_index]
            qa += 0.3 * rng.normal(size=qa.shape)
            q[a.q_index] = np.where(rng.random(qa.shape) < 0.2, hi[a.q_index] + 0.05, qa)
        oq = pl.object_q_index
        if not pl.planar:
            q[oq.start : oq.start + 3] += 0.1 * rng.normal(size=3)  # towards / through the walls
            quat = pin.Quaternion(*rng.normal(size=4)).normalized()
            q[oq.start + 3 : oq.stop] = quat.coeffs()
        else:
            q[oq.start : oq.start + 2] += 0.1 * rng.normal(size=2)
        base = rng.normal(size=sim.model.nv) if k % 2 else np.zeros(sim.model.nv)
        ref = sim.forces.stage_force(q, v, base)
        np.testing.assert_array_equal(ps.force(q, v, base), ref)
        acted += not np.array_equal(ref, base)
    assert acted > 10  # the joint and contact terms did act


@needs_native
@pytest.mark.parametrize("kind", ["mic", "oic", "impedance"])
def test_runs_record_the_same_series_on_either_step(kind: str) -> None:
    task = two_panda_wall_task()
    runs = {}
    for native in (True, False):
        tr = run_task(task, kind, duration=0.15, simulator_options={"native": native})
        assert tr.result.metadata["simulation"]["plant_step"] == ("native" if native else "python")
        runs[native] = tr.result
    a, b = runs[True], runs[False]
    assert sorted(a.series) == sorted(b.series)
    for name in a.series:
        np.testing.assert_array_equal(a.series[name], b.series[name], err_msg=name)


@needs_native
@pytest.mark.parametrize("variant", ["filtered actuators, 2 ms control", "sensor noise, rk2"])
def test_filtered_substepped_and_noisy_runs_record_the_same_series(variant: str) -> None:
    """The run loop's other branches: a filtered actuator (each step's a0 in Python), substeps, noisy sensors."""
    task = two_panda_wall_task()
    scene, kw = task.scene, {}
    if variant.startswith("filtered"):
        scene = dataclasses.replace(scene, actuators=Actuator(cutoff=300.0))
        kw = {"control_period": 2e-3, "integrator": "rk4"}
    else:
        kw = {"noise": SensorNoise(q=1e-4, v=1e-3, position=1e-4, force=0.5, seed=5), "integrator": "rk2"}
    runs = {}
    for native in (True, False):
        sim = Simulator(scene, dt=1e-3, native=native, **kw)  # type: ignore[arg-type]
        assert sim.plant_step == ("native" if native else "python")
        runs[native] = sim.run(task.make_controller("mic"), 0.1, task.initial_state, warm_start=True)
    for name in runs[True].series:
        np.testing.assert_array_equal(runs[True].series[name], runs[False].series[name], err_msg=name)


@needs_native
def test_after_a_run_the_plant_data_holds_the_last_tick_as_on_the_python_step() -> None:
    task = two_panda_wall_task()
    res = {}
    for native in (True, False):
        sim = task.simulator(native=native)
        sim.run(task.make_controller("mic"), 0.05, task.initial_state, warm_start=True)
        res[native] = (sim.constraint_residual(), sim.data.lambda_c.copy(), sim.state().q)
    assert res[True][0] == res[False][0]
    np.testing.assert_array_equal(res[True][1], res[False][1])
    for qa, qb in zip(res[True][2], res[False][2]):
        np.testing.assert_array_equal(qa, qb)


@needs_native
def test_native_step_refuses_vectors_of_the_wrong_size() -> None:
    sim, q, v = SCENES["two pandas rk4"]
    held = np.zeros(sim.model.nv)
    with pytest.raises(ValueError, match="q must be a C-contiguous float64 vector of size"):
        sim._native(q[:-1], v, held, None, held)  # type: ignore[misc]
    with pytest.raises(ValueError, match="held must be"):
        sim._native(q, v, held, None, held[:3])  # type: ignore[misc]
    ps = sim._native.__self__  # type: ignore[union-attr]
    with pytest.raises(ValueError, match="v must be a C-contiguous float64 vector"):
        ps.tick(q, v[:5], held)


def test_where_the_python_step_stays_and_why() -> None:
    task = two_panda_wall_task()
    assert task.simulator(native=False).plant_step_reason == "native=False"
    euler = task.simulator(integrator="euler")
    assert euler.plant_step == "python" and "euler integrator" in str(euler.plant_step_reason)
    setup = example2_scene()  # an RCC: a compliant grasp
    sim = Simulator(setup.scene, dt=1e-4, integrator="rk4")
    assert sim.plant_step == "python" and "compliant grasps" in str(sim.plant_step_reason)
    meta = run_task(task, "mic", duration=0.01, simulator_options={"native": False}).result.metadata
    assert meta["simulation"]["plant_step_reason"] == "native=False"


def test_loader_reasons(monkeypatch: pytest.MonkeyPatch) -> None:
    def reason() -> str | None:
        sim = two_panda_wall_task().simulator()
        assert sim.plant_step == "python"
        return sim.plant_step_reason

    check_loader_reasons(monkeypatch, "mic_pin.sim._plant_step", reason)


def test_model_archives_are_shared_by_equal_models_and_follow_changes() -> None:
    """The archive cache answers the model's own saveToString, for an equal model too, never for a changed one."""
    model = two_panda_wall_task().simulator(native=False).model
    first = mic_pin.native.model_archive(model)
    assert first == model.saveToString()
    assert mic_pin.native.model_archive(pin.Model(model)) is first  # an equal copy: the kept archive
    changed = pin.Model(model)
    changed.armature[0] += 0.5
    other = mic_pin.native.model_archive(changed)
    assert other != first and other == changed.saveToString()
    model.armature[1] += 0.25  # the caller's model changed after its archive was kept
    assert mic_pin.native.model_archive(model) == model.saveToString() != first
