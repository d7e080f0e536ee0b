"""controllers.oic_kernel with Euler (roll-pitch-yaw) object coordinates against OIC's Python path (the reference).

The compiled tick evaluates the coordinate maps in MIC's compiled step (:func:`controllers.mic_kernel.mic_euler_state`)
and the law in OIC's kernel, whose EE command turns the commanded coordinate acceleration into the physical one
(alpha = S delta_dd + S_dot delta_dot). Every object task (``full``, ``planar``), grasp kind (rigid, pivot, compliant),
arm task, estimator and internal-force input the Python path allows with Euler coordinates is compared tick by tick
(``RTOL`` of ``tests/test_mic_kernel.py``, relative to each array's magnitude) and in closed loop through run_task, and
the singular attitude (pitch +-pi/2) raises SingularityError on both paths, leaving no state behind.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from controllers import OIC, ImpedanceGains, PostureTask
from mic_pin.core.arm import Arm, TaskSelection
from mic_pin.core.control import ControlOutput
from mic_pin.core.estimation import VelocityDifferenceEstimator
from mic_pin.core.trajectory import ExponentialApproach
from mic_pin.exceptions import SingularityError
from tests.run_compare import assert_runs_agree, assert_wall_task_runs_agree, compiled_and_python_runs
from tests.test_mic_kernel import (
    GAINS,
    GAINS_PLANAR,
    PAYLOAD,
    RTOL,
    Scenario,
    _worst,
    assert_estimate_moves,
    compare_ticks,
)
from tests.test_mic_kernel_euler import _LAYOUTS, TWO_PHASE, two_phase_case
from tests.test_mic_kernel_layouts import COUPLED

CLOSED_LOOP_RTOL = 1e-10


@pytest.fixture(autouse=True)
def _jit_enabled(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("MIC_PIN_JIT", raising=False)


def oic(sc: Scenario, jit: bool, gains: ImpedanceGains | None = None, **kw: Any) -> OIC:
    """An OIC in Euler coordinates on the scenario's arms, grasps and reference (defaults as Scenario.controller's)."""
    arms = [Arm(r, task=t, damping=1e-6) for r, t in zip(sc.robots, sc.tasks)]
    kw.setdefault("posture", [PostureTask(q0=r.q0, kp=7.0, kd=1.5) for r in sc.robots])
    kw.setdefault("estimator", "velocity_difference")  # unfiltered (A.3): reads the model's Euler x_dot
    kw.setdefault("coordinates", "euler")
    if sc.planar:
        kw.setdefault("task", "planar")
    g = gains if gains is not None else (GAINS_PLANAR if sc.planar else GAINS)
    return OIC(arms, PAYLOAD, sc.grasps, sc.trajectory, g, jit=jit, **kw)


_STATE = ("rpy", "rpy_dot", "S", "S_dot", "xdot", "M", "F_omega", "inertia_world", "position", "rotation")


def _run_pair(sc: Scenario, ticks: int, **kw: Any) -> tuple[OIC, OIC, list[ControlOutput]]:
    """The compiled and the Python OIC on the same ticks: outputs within RTOL, and the same object model state."""
    fast, ref = oic(sc, True, **kw), oic(sc, False, **kw)
    assert fast.kernel_layout.euler and fast.object_model.coordinates == "euler"
    return fast, ref, compare_ticks(fast, ref, sc, ticks, _STATE)  # (the compiled Euler state: the model's update's)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("layout", list(_LAYOUTS))
def test_euler_tick_matches_python(layout: str, seed: int) -> None:
    """Every object task and grasp kind, coupled gains, random drifting states: compiled == Python, 3 ticks."""
    kinds, tasks, grasp_kinds, planar = _LAYOUTS[layout]
    sc = Scenario(
        kinds, seed=500 + 17 * seed + len(layout), ticks=3, grasp_kinds=grasp_kinds, tasks=tasks, planar=planar
    )
    gains = COUPLED.restrict(np.array([0, 1, 5])) if planar else COUPLED
    fast, _, _ = _run_pair(sc, 3, gains=gains)
    assert fast.kernel_layout.two_phase is planar  # (a planar Euler task distributes by the explicit G)


def test_euler_acceleration_map_is_exercised() -> None:
    """The command's angular rows go through S and S_dot: the EE commands differ from the angular reading of it."""
    sc = Scenario(["panda", "panda"], seed=510, ticks=2)
    _, ref, outs = _run_pair(sc, 2)
    obj = ref.object_model
    assert np.abs(obj.S - np.eye(3)).max() > 1e-2 and np.abs(obj.S_dot).max() > 1e-3
    xdd = outs[-1].diagnostics["xdd_cmd"]
    alpha = obj.acceleration_to_twist_dot(xdd)[3:]
    assert np.abs(alpha - xdd[3:]).max() > 1e-3  # the map changes the angular command
    np.testing.assert_allclose(outs[-1].diagnostics["ee_acc_cmd0"][3:], alpha, rtol=RTOL, atol=RTOL)


def test_euler_planar_task_with_a_tilted_object_matches_python() -> None:
    """A planar Euler task while the measured object is tilted out of its plane (S not block-diagonal) and turning
    out of it (S_dot delta_dot, in the commanded alpha, has out-of-plane rows)."""
    kinds, tasks, grasp_kinds, _ = _LAYOUTS["planar_pandas"]
    sc = Scenario(kinds, seed=514, ticks=3, grasp_kinds=grasp_kinds, tasks=tasks, planar=True)
    tilt = pin.exp3(np.array([0.2, -0.15, 0.0]))
    turn = np.array([0.0, 0.0, 0.0, 0.05, -0.04, 0.0])
    sc.steps = [
        (t, q, v, pin.SE3(tilt @ pose.rotation, pose.translation), tw + turn, wr) for t, q, v, pose, tw, wr in sc.steps
    ]
    _, ref, _ = _run_pair(sc, 3)
    obj = ref.object_model
    assert np.abs(obj.S[2, :2]).max() > 1e-2
    assert np.abs(obj.S_dot @ obj.rpy_dot)[:2].max() > 1e-6


@pytest.mark.parametrize("diagnostics", [True, False])
def test_euler_tick_matches_python_with_and_without_diagnostics(diagnostics: bool) -> None:
    sc = Scenario(["panda", "panda"], seed=515, ticks=2, grasp_kinds=["rigid", "pivot"])
    _, _, outs = _run_pair(sc, 2, diagnostics=diagnostics)
    assert ("F_e_req" in outs[0].diagnostics) is diagnostics
    assert ("internal_force" in outs[0].diagnostics) is diagnostics


@pytest.mark.parametrize("estimator", ["desired", "commanded", "velocity_difference", "pose_difference"])
def test_euler_tick_matches_python_estimators(estimator: str) -> None:
    """(A.5) on each estimator's history in Euler coordinates (their xdd_des, x_dot and pose increments)."""
    sc = Scenario(["panda", "panda"], seed=541, ticks=5)
    _, _, outs = _run_pair(sc, 5, estimator=estimator)
    assert_estimate_moves(outs)


@pytest.mark.parametrize("planar", [False, True], ids=["full", "planar"])
def test_euler_tick_matches_python_with_oics_default_estimator(planar: bool) -> None:
    """OIC's default estimate, the commanded acceleration low-passed: the filter's state evolves alike."""
    if planar:
        sc = Scenario(["panda", "panda"], seed=542, ticks=6, tasks=["planar", "planar"], planar=True)
    else:
        sc = Scenario(["panda", "panda"], seed=542, ticks=6)
    fast, ref, _ = _run_pair(sc, 6, estimator=None)
    assert fast.estimator.filter_time_constant > 0.0
    fa, fb = fast.estimator.filtered, ref.estimator.filtered
    assert fa is not None and fb is not None
    np.testing.assert_allclose(fa, fb, rtol=0.0, atol=RTOL * max(1.0, float(np.abs(fb).max())))


def test_euler_tick_matches_python_filtered_velocity_difference() -> None:
    sc = Scenario(["panda", "panda"], seed=543, ticks=4)
    _run_pair(sc, 4, estimator=VelocityDifferenceEstimator(filter_time_constant=0.005))


@TWO_PHASE
@pytest.mark.parametrize("planar", [False, True], ids=["full", "planar"])
def test_euler_two_phase_tick_matches_python(kw: dict[str, Any], planar: bool) -> None:
    """The two compiled halves with the solver between them: the solver gets the generalised wrench and G with S."""
    sc, kw = two_phase_case(kw, planar, seed=544)
    fast, _, outs = _run_pair(sc, 3, **kw)
    assert fast.kernel_layout.two_phase
    if "internal_force" in kw:  # F_int does move the tick
        plain = oic(sc, True).compute(sc.meas(2))
        assert np.abs(plain.tau[0] - outs[2].tau[0]).max() > 1e-6


def test_euler_weights_match_python() -> None:
    """The weighted G# (18) with Euler coordinates: the grasp phase's S^-T before the object-frame map."""
    sc = Scenario(["panda", "panda"], seed=545, ticks=2)
    _run_pair(sc, 2, weights=np.linspace(1.0, 4.0, 12))


@pytest.mark.parametrize("where", ["measured", "reference"])
@pytest.mark.parametrize("jit", [True, False], ids=["compiled", "python"])
def test_singular_attitude_raises_on_both_paths(where: str, jit: bool) -> None:
    """Pitch = pi/2 (measured or in the reference) raises SingularityError, and leaves no state behind: the next
    (regular) tick equals a twin's that never saw the singular one, bit for bit."""
    sc = Scenario(["panda", "panda"], seed=546, ticks=3)
    singular = pin.rpy.rpyToMatrix(0.3, np.pi / 2, -0.2)
    ctl, twin = oic(sc, jit, estimator=None), oic(sc, jit, estimator=None)  # (the filtered default: more state)
    assert ctl.backend == ("numba" if jit else "python"), ctl.backend_reason
    for c in (ctl, twin):
        c.compute(sc.meas(0))
    bad = sc.meas(1)
    if where == "measured":
        bad.object_pose = pin.SE3(singular, bad.object_pose.translation)
    else:
        pose = pin.SE3(singular, sc.obj0.translation)
        ctl.trajectory = ExponentialApproach(pose, pose, 0.5)
    with pytest.raises(SingularityError):
        ctl.compute(bad)
    ctl.trajectory = twin.trajectory
    a, b = ctl.compute(sc.meas(1)), twin.compute(sc.meas(1))
    for x, y in zip(a.tau, b.tau):
        np.testing.assert_array_equal(x, y)
    for k in b.diagnostics:
        np.testing.assert_array_equal(a.diagnostics[k], b.diagnostics[k], err_msg=k)


def test_singular_attitude_the_compiled_path_hands_back(monkeypatch: pytest.MonkeyPatch) -> None:
    """The compiled tick does not evaluate a singular attitude itself: it hands the tick to the Python path (which
    raises), and a near-singular one (pitch pi/2 - 1e-3) it evaluates, as the Python path does."""
    sc = Scenario(["panda", "panda"], seed=547, ticks=1)
    fast, ref = oic(sc, True), oic(sc, False)
    handed = []
    inner = fast._python_tick

    def python_tick(*args: Any) -> Any:
        handed.append(True)
        return inner(*args)

    monkeypatch.setattr(fast, "_python_tick", python_tick)
    m = sc.meas(0)
    m.object_pose = pin.SE3(pin.rpy.rpyToMatrix(0.3, np.pi / 2, -0.2), m.object_pose.translation)
    with pytest.raises(SingularityError):
        fast.compute(m)
    assert handed == [True]
    m = sc.meas(0)
    m.object_pose = pin.SE3(pin.rpy.rpyToMatrix(0.3, np.pi / 2 - 1e-3, -0.2), m.object_pose.translation)
    a, b = fast.compute(m), ref.compute(m)
    assert handed == [True]  # (compiled)
    worst = _worst(a, b)
    assert max(worst.values()) < 1e-9, worst  # (S^-1 of norm about 1e3: round-off amplified accordingly)


@pytest.mark.parametrize("planar", [False, True], ids=["full", "planar"])
def test_oic_takes_the_compiled_tick_with_euler_coordinates(planar: bool) -> None:
    """kernel_support covers OIC's Euler coordinates on both object tasks (a planar one in two phases)."""
    tasks: list[TaskSelection] = ["planar", "planar"] if planar else ["full", "full"]
    ctl = oic(Scenario(["panda", "panda"], seed=548, tasks=tasks, planar=planar), True)
    assert (ctl.backend, ctl.backend_reason) == ("numba", None)
    assert ctl.kernel_layout.euler and ctl.kernel_layout.two_phase is planar


# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("contact", [False, True], ids=["demo_task", "wall_contact"])
def test_euler_closed_loop_runs_agree(contact: bool) -> None:
    """run_task with make_controller's OIC (its default estimator, the commanded acceleration low-passed) in Euler
    coordinates, compiled against the Python path: every recorded series within CLOSED_LOOP_RTOL of its magnitude
    (:func:`tests.run_compare.assert_wall_task_runs_agree`)."""
    assert_wall_task_runs_agree("oic", contact, CLOSED_LOOP_RTOL, coordinates="euler")


def test_euler_closed_loop_runs_agree_with_compliant_grasps() -> None:
    """The shipped compliant-wrist task (RCC wrists, pushed into a wall; its first 0.6 s) with OIC in Euler
    coordinates: compiled against the Python path within CLOSED_LOOP_RTOL of each series' magnitude."""
    from mic_pin.scenarios import compliant_wrist_wall_task

    a, b = compiled_and_python_runs(compliant_wrist_wall_task(), "oic", duration=0.6, coordinates="euler")
    assert np.abs(b["contact_force"]).max() > 10.0  # it does hit the wall
    assert_runs_agree(a, b, CLOSED_LOOP_RTOL)
