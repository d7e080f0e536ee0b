"""The simulator as a harness: recording, ZOH timing, determinism, noise, save/load, failures, convergence."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.control import ControlOutput, Measurement
from mic_pin.core.grasp import Grasp
from mic_pin.core.payload import Payload
from mic_pin.exceptions import (
    ConstraintViolationError,
    ControllerError,
    ControllerFailureError,
    DivergenceError,
    InvalidInputError,
    ShapeError,
    UnknownNameError,
)
from mic_pin.scenarios.scenes import example2_scene
from mic_pin.sim import ArmSpec, Scene, SensorNoise, SimResult, Simulator, State, solve_grasp_configuration
from tests.sim_helpers import JointPD, planar_closed_chain


@pytest.fixture(scope="module")
def ex2():  # type: ignore[no-untyped-def]
    setup = example2_scene()
    target = solve_grasp_configuration(
        setup.scene, pin.SE3(np.eye(3), np.array([1.0, 0.5, 0.0])), q_guess=setup.state.q
    )
    return setup, target


def test_series_names_shapes_and_ctrl_diagnostics(ex2, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    setup, target = ex2
    sim = Simulator(setup.scene, dt=5e-4, control_period=1e-3)
    res = sim.run(JointPD(target.q, 100.0, 20.0), 0.05, setup.state)
    T = 51
    expected = {
        "t": (T,),
        "q0": (T, 2),
        "v0": (T, 2),
        "q1": (T, 2),
        "v1": (T, 2),
        "tau_cmd0": (T, 2),
        "tau0": (T, 2),
        "tau_cmd1": (T, 2),
        "tau1": (T, 2),
        "object_position": (T, 3),
        "object_quaternion": (T, 4),
        "object_twist": (T, 6),
        "wrist_wrench0": (T, 6),
        "wrist_wrench1": (T, 6),
        "contact_force": (T, 6),
        "contact_force_point0": (T, 3),
        "ctrl/error": (T, 4),
        "ctrl/t": (T,),
    }
    for k, shape in expected.items():
        assert res[k].shape == shape, k
    np.testing.assert_allclose(res.t, np.arange(T) * 1e-3, atol=1e-12)
    np.testing.assert_allclose(res["ctrl/t"], res.t)
    # the controller saw exactly the recorded joint states
    np.testing.assert_allclose(res["ctrl/error"][:, :2], target.q[0] - res["q0"], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(res["object_quaternion"], axis=1), 1.0, atol=1e-12)
    meta = res.metadata
    assert meta["completed"] is True
    assert meta["simulation"]["dt"] == 5e-4 and meta["simulation"]["substeps"] == 2
    assert meta["versions"]["pinocchio"] == pin.__version__
    assert meta["scene"]["grasps"][1]["kind"] == "compliant"
    path = res.save(tmp_path / "run")
    assert path.suffix == ".npz"
    back = SimResult.load(path)
    assert back.keys() == res.keys()
    for k in res.keys():
        np.testing.assert_array_equal(back[k], res[k])
    assert back.metadata == meta
    with pytest.raises(KeyError, match=r"unknown series 'nope'; valid: constraint_residual") as missing:
        back["nope"]
    assert isinstance(missing.value, UnknownNameError) and "q0" in missing.value.valid


def test_zero_order_hold_and_tick_count(ex2) -> None:  # type: ignore[no-untyped-def]
    setup, target = ex2
    ctrl = JointPD(target.q, 100.0, 20.0)
    sim = Simulator(setup.scene, dt=2e-4, control_period=1e-3)
    res = sim.run(ctrl, 0.02, setup.state)
    assert ctrl.calls == 21 == len(res.t)
    # no filter, limits not reached: applied = commanded, constant over each control period
    np.testing.assert_allclose(res["tau0"], res["tau_cmd0"])
    # the command really is held: stepping 5 physics steps by hand under it reproduces the next tick
    sim2 = Simulator(setup.scene, dt=2e-4, control_period=1e-3)
    sim2.reset(setup.state)
    sim2.step(np.concatenate([res["tau_cmd0"][0], res["tau_cmd1"][0]]), n=5)
    np.testing.assert_allclose(sim2.state().q[0], res["q0"][1], atol=1e-14)


def test_torque_saturation_recorded(ex2) -> None:  # type: ignore[no-untyped-def]
    setup, target = ex2
    res = Simulator(setup.scene, dt=1e-3).run(JointPD(target.q, 5000.0, 0.0), 0.01, setup.state)
    assert np.abs(res["tau_cmd0"]).max() > 100.0
    assert np.abs(res["tau0"]).max() == pytest.approx(100.0)  # planar arms' URDF effort limit
    np.testing.assert_allclose(res["tau0"], np.clip(res["tau_cmd0"], -100, 100))


def test_runs_are_deterministic_and_noise_is_seeded(ex2) -> None:  # type: ignore[no-untyped-def]
    setup, target = ex2
    noise = SensorNoise(
        q=1e-3,
        v=1e-2,
        position=1e-3,
        orientation=1e-3,
        linear_velocity=1e-2,
        angular_velocity=1e-2,
        force=0.5,
        torque=0.1,
        seed=7,
    )

    def run(n: SensorNoise | None) -> SimResult:
        return Simulator(setup.scene, dt=1e-3, noise=n).run(JointPD(target.q, 100.0, 20.0), 0.05, setup.state)

    a, b = run(noise), run(noise)
    for k in a.keys():
        np.testing.assert_array_equal(a[k], b[k])
    c = run(SensorNoise(force=0.5, seed=8))
    clean = run(None)
    assert not np.allclose(a["wrist_wrench0"], c["wrist_wrench0"])
    # noise is on the sensors only: the recorded truth of a noise-free-feedback run is unaffected by force noise
    np.testing.assert_array_equal(c["q0"], clean["q0"])
    np.testing.assert_array_equal(c["wrist_wrench_true0"], clean["wrist_wrench_true0"])
    dev = c["wrist_wrench0"][:, :2] - c["wrist_wrench_true0"][:, :2]
    assert 0.3 < dev.std() < 0.7  # σ = 0.5 N


def test_step_size_convergence_orders() -> None:
    """Closed chain with an RCC driven by a joint PD (1 kHz ZOH): errors vs an rk4 reference at dt/8 shrink with
    the integrator's order (euler 1, rk2 2, rk4 4)."""
    scene, state = planar_closed_chain("compliant")
    ctrl = JointPD(state.q, 50.0, 5.0)

    def final(integrator: str, dt: float) -> np.ndarray:
        sim = Simulator(
            scene,
            dt=dt,
            control_period=1e-3,
            integrator=integrator,  # type: ignore[arg-type]
            baumgarte=100.0,
        )  # the same drift correction at every step size
        res = sim.run(ctrl, 0.2, state)
        return np.concatenate([res["object_position"][-1], res["q0"][-1], res["q1"][-1]])

    ref = final("rk4", 1e-3 / 8)
    for integrator, order in (("euler", 1), ("rk2", 2), ("rk4", 4)):
        e = [np.abs(final(integrator, dt) - ref).max() for dt in (1e-3, 5e-4)]
        observed = np.log2(e[0] / e[1])
        assert observed == pytest.approx(order, abs=0.35), (integrator, e)


def test_divergence_stops_with_typed_error_and_partial_record(tmp_path: Path) -> None:
    """A far too stiff RCC for the step (explicit integration unstable): DivergenceError, partial record kept."""
    grasp = Grasp(0, pin.SE3(np.eye(3), np.array([0.2, 0.0, 0.0])), "compliant", stiffness=np.array([1e9, 1e9, 1e9]))
    scene = Scene(
        arms=[ArmSpec("planar_arm_1")],
        payload=Payload(1.0, 0.1 * np.eye(3)),
        grasps=[grasp],
        gravity=np.zeros(3),
        planar=True,
    )
    state = solve_grasp_configuration(
        scene, pin.SE3(np.eye(3), np.array([1.0, 1.0, 0.0])), q_guess=[np.array([0.3, 1.0])]
    )
    state.object_twist = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0])  # stretches the RCC
    sim = Simulator(scene, dt=1e-3)
    with pytest.raises(DivergenceError, match=r"max_speed|non-finite") as info:
        sim.run(None, 2.0, state)
    err = info.value
    assert 0.0 < err.time < 2.0
    assert isinstance(err.last_state, State)
    assert all(np.all(np.isfinite(q)) for q in err.last_state.q)
    assert err.last_state.t < err.time
    part = err.result
    assert isinstance(part, SimResult) and not part.completed
    assert "DivergenceError" in part.metadata["error"]
    n = len(part.t)
    assert 0 < n < 2001 and part.t[-1] == pytest.approx(err.last_state.t)
    back = SimResult.load(part.save(tmp_path / "partial.npz"))
    np.testing.assert_array_equal(back["q0"], part["q0"])
    assert back.metadata["completed"] is False


def test_constraint_violation_stops_with_typed_error() -> None:
    scene, state = planar_closed_chain()
    bad = state.copy()
    bad.q[0] = bad.q[0] + np.array([0.01, 0.0])  # arm 0's EE off its pivot by about 1 cm
    with pytest.raises(ConstraintViolationError, match=r"grasp residual") as info:
        Simulator(scene, dt=1e-3, constraint_tolerance=1e-3).run(None, 0.1, bad)
    assert info.value.time == 0.0
    assert info.value.result is not None and len(info.value.result.t) == 0


class _BadController:
    def __init__(self, tau: list[np.ndarray]) -> None:
        self.tau = tau

    def reset(self) -> None:
        pass

    def compute(self, m: Measurement) -> ControlOutput:
        return ControlOutput(tau=self.tau)


def test_controller_output_checked(ex2) -> None:  # type: ignore[no-untyped-def]
    setup, _ = ex2
    sim = Simulator(setup.scene, dt=1e-3)
    with pytest.raises(ControllerFailureError, match=r"ControlOutput.tau\[1\]") as info:
        sim.run(_BadController([np.zeros(2), np.zeros(3)]), 0.01, setup.state)
    assert isinstance(info.value.__cause__, ShapeError)
    with pytest.raises(ControllerFailureError, match=r"arms") as info:
        sim.run(_BadController([np.zeros(2)]), 0.01, setup.state)
    assert isinstance(info.value.__cause__, ShapeError)
    with pytest.raises(ControllerFailureError, match=r"non-finite torques") as info:
        sim.run(_BadController([np.zeros(2), np.array([np.nan, 0.0])]), 0.01, setup.state)
    assert isinstance(info.value.__cause__, ControllerError)


def test_progress_bar_on_stderr(ex2, capsys: pytest.CaptureFixture[str]) -> None:  # type: ignore[no-untyped-def]
    setup, _ = ex2
    Simulator(setup.scene, dt=1e-3).run(None, 0.05, setup.state, progress=True)
    captured = capsys.readouterr()
    assert "simulating" in captured.err and captured.out == ""


def test_simulator_argument_errors(ex2) -> None:  # type: ignore[no-untyped-def]
    setup, _ = ex2
    with pytest.raises(InvalidInputError, match=r"dt must be > 0"):
        Simulator(setup.scene, dt=0.0)
    with pytest.raises(InvalidInputError, match=r"control_period must be > 0"):
        Simulator(setup.scene, dt=1e-3, control_period=-1e-3)
    with pytest.raises(InvalidInputError, match=r"integer multiple of dt"):
        Simulator(setup.scene, dt=1e-3, control_period=2.5e-3)
    with pytest.raises(InvalidInputError, match=r"unknown integrator"):
        Simulator(setup.scene, integrator="leapfrog")  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match=r"needs a mic_pin.sim.Scene"):
        Simulator("scene")  # type: ignore[arg-type]
    sim = Simulator(setup.scene)
    with pytest.raises(InvalidInputError, match=r"no initial state"):
        sim.run(None, 0.1)
    with pytest.raises(InvalidInputError, match=r"duration must be > 0"):
        sim.run(None, 0.0, setup.state)
    with pytest.raises(ShapeError, match=r"State.q"):
        sim.reset(State(q=[np.zeros(2)], v=[np.zeros(2)], object_pose=pin.SE3.Identity()))
    with pytest.raises(ShapeError, match=r"State.q\[1\]"):
        sim.reset(State(q=[np.zeros(2), np.zeros(3)], v=[np.zeros(2)] * 2, object_pose=pin.SE3.Identity()))
    with pytest.raises(InvalidInputError, match=r"planar scene: the object pose"):
        sim.reset(
            State(
                q=[np.zeros(2)] * 2, v=[np.zeros(2)] * 2, object_pose=pin.SE3(pin.utils.rotate("x", 0.2), np.zeros(3))
            )
        )
    with pytest.raises(InvalidInputError, match=r"SensorNoise.force"):
        SensorNoise(force=-1.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"baumgarte": 0.0}, "baumgarte must be > 0"),
        ({"constraint_tolerance": -1.0}, "constraint_tolerance must be > 0"),
        ({"max_speed": 0.0}, "max_speed must be > 0"),
        ({"prox_accuracy": 0.0}, "prox_accuracy must be > 0"),
        ({"prox_mu": -1.0}, "prox_mu must be > 0"),
        ({"prox_max_iter": 0}, "prox_max_iter must be > 0"),
    ],
)
def test_simulator_settings_must_be_positive(ex2, kwargs: dict[str, float], match: str) -> None:  # type: ignore[no-untyped-def]
    setup, _ = ex2
    with pytest.raises(InvalidInputError, match=match):
        Simulator(setup.scene, **kwargs)  # type: ignore[arg-type]


def test_state_and_output_type_errors(ex2) -> None:  # type: ignore[no-untyped-def]
    setup, _ = ex2
    sim = Simulator(setup.scene)
    with pytest.raises(InvalidInputError, match=r"expected a mic_pin.sim.State"):
        sim.reset("state")  # type: ignore[arg-type]
    bad = setup.state.copy()
    bad.actuator = np.zeros((2, 3))
    with pytest.raises(ShapeError, match=r"State.actuator must have shape \(2, 4\)"):
        sim.reset(bad)
    bad = setup.state.copy()
    bad.object_pose = np.eye(4)
    with pytest.raises(InvalidInputError, match=r"object_pose must be a pinocchio.SE3"):
        sim.reset(bad)
    bad = setup.state.copy()
    bad.object_twist = np.zeros(3)
    with pytest.raises(ShapeError, match=r"State.object_twist"):
        sim.reset(bad)

    class _NotAnOutput(_BadController):
        def compute(self, m: Measurement) -> ControlOutput:
            return self.tau  # type: ignore[return-value]

    with pytest.raises(ControllerFailureError, match=r"must return a ControlOutput") as info:
        sim.run(_NotAnOutput([np.zeros(2), np.zeros(2)]), 0.01, setup.state)
    assert isinstance(info.value.__cause__, InvalidInputError)

    class _Shifty(_BadController):
        n = 0

        def compute(self, m: Measurement) -> ControlOutput:
            self.n += 1
            return ControlOutput(tau=self.tau, diagnostics={"x": np.zeros(1 + self.n % 2)})

    with pytest.raises(ControllerFailureError, match=r"diagnostics\['x'\]") as info:
        sim.run(_Shifty([np.zeros(2), np.zeros(2)]), 0.01, setup.state)
    assert isinstance(info.value.__cause__, ShapeError) and len(info.value.result.t) == 1
    with pytest.raises(InvalidInputError, match=r"Wall.friction_velocity must be > 0"):
        from mic_pin.sim import Wall

        Wall(point=np.zeros(3), normal=np.array([1.0, 0, 0]), friction_velocity=0.0)


def test_quaternion_series_matches_pinocchio() -> None:
    from mic_pin.sim.rotations import quaternions_xyzw as _quaternions

    rng = np.random.default_rng(3)
    Rs = [pin.exp3(rng.normal(size=3) * s) for s in (0.1, 1.0, 2.0, 3.0, 3.14) for _ in range(20)]
    Rs += [np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0]), np.eye(3)]
    Q = _quaternions(np.array(Rs))
    for q, R in zip(Q, Rs):
        np.testing.assert_allclose(pin.Quaternion(q).toRotationMatrix(), R, atol=1e-12)
        assert q[3] >= 0.0


@pytest.fixture(scope="module")
def panda_hold():  # type: ignore[no-untyped-def]
    """Two Pandas holding the 2.5 kg box still under MIC (constant reference at the initial pose)."""
    from dataclasses import replace

    from mic_pin.core.trajectory import Hold
    from mic_pin.scenarios import two_panda_wall_task

    task = two_panda_wall_task()
    return replace(task, trajectory=Hold(task.initial_state.object_pose))


@pytest.mark.parametrize("cutoff", [None, 300.0])
def test_warm_start_removes_the_first_tick_phantom_wrench(panda_hold, cutoff: float | None) -> None:  # type: ignore[no-untyped-def]
    """Without a warm start the t = 0 wrist wrenches are those of limp arms hanging on the box (far from the
    t = 1 ms ones); with it they are the steady holding wrenches: each hand carries half the weight, m g / 2."""
    from dataclasses import replace

    from mic_pin.sim import Actuator

    task = replace(panda_hold, scene=replace(panda_hold.scene, actuators=Actuator(cutoff=cutoff)))
    runs = {
        ws: task.simulator(integrator="rk4").run(task.make_controller("mic"), 2e-3, task.initial_state, warm_start=ws)
        for ws in (False, True)
    }
    half_weight = 0.5 * task.scene.payload.mass * 9.81
    for i in range(2):
        cold, warm = runs[False][f"wrist_wrench{i}"], runs[True][f"wrist_wrench{i}"]
        steady = np.array([0.0, 0.0, half_weight, 0.0, 0.0, 0.0])
        assert np.linalg.norm(cold[0] - steady) > 5.0
        if cutoff is None:  # (a filtered command has hardly risen after 1 ms: cold[1] is still limp)
            assert np.linalg.norm(cold[0] - cold[1]) > 5.0
        np.testing.assert_allclose(warm[0], warm[1], atol=1e-6)
        np.testing.assert_allclose(warm[0], steady, atol=1e-6)
        # the actuators start at rest at the held command: applied = commanded from the first tick
        np.testing.assert_allclose(runs[True][f"tau{i}"][0], runs[True][f"tau_cmd{i}"][0], atol=1e-6)
    info = runs[True].metadata["simulation"]["warm_start"]
    assert info["iterations"] < 100 and info["last_change"] < 1e-6
    assert runs[False].metadata["simulation"]["warm_start"] is None


def test_warm_start_keeps_the_noise_sequence(ex2) -> None:  # type: ignore[no-untyped-def]
    """A joint PD's command does not depend on the wrenches, so its warm start is its first command (2 passes) and
    the motion is that of the cold run; the warm-up's noise draws are rewound: every reading carries the same
    noise. Only the first wrist wrench of the pivot arm changes: measured under that command, not zero torque."""
    setup, _ = ex2
    noise = SensorNoise(q=1e-4, force=0.5, seed=3)
    cold, warm = (
        Simulator(setup.scene, dt=1e-3, noise=noise).run(
            JointPD(setup.state.q, 100.0, 20.0), 0.01, setup.state, warm_start=ws
        )
        for ws in (False, True)
    )
    assert warm.metadata["simulation"]["warm_start"]["iterations"] == 2
    for key in ("q0", "v1", "tau_cmd0", "tau1"):
        np.testing.assert_array_equal(cold[key], warm[key])
    for i in range(2):
        np.testing.assert_array_equal(
            cold[f"wrist_wrench{i}"] - cold[f"wrist_wrench_true{i}"],
            warm[f"wrist_wrench{i}"] - warm[f"wrist_wrench_true{i}"],
        )
    np.testing.assert_array_equal(cold["wrist_wrench_true0"][1:], warm["wrist_wrench_true0"][1:])
    assert np.linalg.norm(cold["wrist_wrench_true0"][0] - warm["wrist_wrench_true0"][0]) > 1e-3


def test_euler_substeps_leave_the_state_in_arrays_of_its_own(ex2) -> None:  # type: ignore[no-untyped-def]
    """The written-out Euler substeps take turns in two velocity buffers; the state after step() and at each tick
    never is one of them (the next substeps would overwrite it), and the buffers change nothing in the numbers."""
    setup, target = ex2
    sim = Simulator(setup.scene, dt=1e-4, control_period=1e-3)
    sim.reset(setup.state)
    sim.step(n=7)
    v7 = sim._v
    assert not any(np.shares_memory(v7, b) for b in sim._v_pair)
    snap = v7.copy()
    sim.step(n=7)
    assert np.array_equal(v7, snap) and not np.array_equal(sim._v, snap)  # the state moved, the old one did not
    one = Simulator(setup.scene, dt=1e-4, control_period=1e-3)
    one.reset(setup.state)
    for _ in range(14):
        one.step(n=1)  # no buffers: every step allocates
    assert one._v.tobytes() == sim._v.tobytes() and one._q.tobytes() == sim._q.tobytes()
    res = sim.run(JointPD(target.q, 100.0, 20.0), 0.01, setup.state)
    assert not any(np.shares_memory(sim._v, b) for b in sim._v_pair)
    assert res["v0"].shape == (11, 2)
