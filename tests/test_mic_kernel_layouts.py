"""controllers.mic_kernel on task-row selections: every arm task (``full``, ``position``, ``planar``,
``planar_position``), ``full`` and ``planar`` object tasks, compliant grasps, against MIC's Python path (the
reference), tick by tick and in closed loop (the paper's Example 2 among them).

Comparisons as in ``tests/test_mic_kernel.py`` (relative to each array's magnitude, ``RTOL``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from controllers import MIC, ImpedanceGains
from mic_pin.core.arm import TaskSelection
from mic_pin.core.grasp import GraspKind
from tests.run_compare import assert_runs_agree, no_fallback
from tests.test_mic_kernel import GAINS, Scenario, _assert_same, _run_pair

#: object gains with couplings between the rows (M_des, k_d, k_p not diagonal): an arm's restricted M_des^-1 applied
#: to its rows of F_c_hat then differs from the rows of the object's M_des^-1 F_c_hat (the paper's (24b) term)
_C = np.eye(6) + 0.2 * (np.eye(6, k=1) + np.eye(6, k=-1)) + 0.1 * (np.eye(6, k=5) + np.eye(6, k=-5))
_Mh, _Dh = np.sqrt(GAINS.M_des), np.sqrt(GAINS.k_d)  # (diagonal: their square roots)
COUPLED = ImpedanceGains(M_des=_Mh @ _C @ _Mh, k_d=_Dh @ _C @ _Dh, k_p=GAINS.k_p)


@pytest.fixture(autouse=True)
def _jit_enabled(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("MIC_PIN_JIT", raising=False)


_LAYOUTS: dict[str, tuple[list[str], list[TaskSelection], list[GraspKind], bool]] = {
    "position_pivots": (["panda"] * 3, ["position"] * 3, ["pivot"] * 3, False),
    "full_and_position": (["panda", "panda"], ["full", "position"], ["rigid", "pivot"], False),
    "ur5_position_three": (
        ["ur5", "panda", "panda"],
        ["position", "full", "position"],
        ["pivot", "rigid", "pivot"],
        False,
    ),
    "compliant": (["panda", "panda"], ["full", "position"], ["compliant", "compliant"], False),
    # a Kinova Gen3 (three continuous joints: its posture error is pin.difference, handed to the kernel) on a
    # position task (redundant: the posture acts) beside a Panda
    "kinova_position": (["kinova", "panda"], ["position", "full"], ["pivot", "rigid"], False),
    "planar_pandas": (["panda", "panda"], ["planar", "planar_position"], ["rigid", "pivot"], True),
    "planar_compliant": (["panda", "panda"], ["planar_position", "planar_position"], ["compliant", "compliant"], True),
}


@pytest.mark.parametrize("term", ["rigid_image", "object"])
@pytest.mark.parametrize("layout", list(_LAYOUTS))
def test_compiled_tick_matches_python_on_task_rows(layout: str, term: str) -> None:
    """Three ticks per layout and EE contact term, coupled gains: every torque and diagnostic to round-off, on the
    arms' and the object's task rows (the diagnostics' shapes are the rows')."""
    kinds, tasks, grasp_kinds, planar = _LAYOUTS[layout]
    sc = Scenario(kinds, seed=200 + len(layout), ticks=3, grasp_kinds=grasp_kinds, tasks=tasks, planar=planar)
    gains = COUPLED.restrict(np.array([0, 1, 5])) if planar else COUPLED
    fast, _, outs = _run_pair(sc, 3, gains=gains, ee_contact_term=term)
    d = outs[-1].diagnostics
    assert d["e"].shape == ((3,) if planar else (6,))
    for i, s in enumerate(fast.slots):
        assert d[f"ee_error{i}"].shape == d[f"Q_f{i}"].shape == (s.arm.m,)
    assert np.abs(d["F_c_hat"]).max() > 1e-3  # a contact estimate, so the contact terms act


def test_planar_layout_with_a_tilted_object_matches_python() -> None:
    """A planar object task while the measured object is tilted out of its plane (the planar scenes never do this):
    the kernel still follows the Python path's arithmetic, the internal force's world-frame task rows included."""
    kinds, tasks, grasp_kinds, _ = _LAYOUTS["planar_pandas"]
    sc = Scenario(kinds, seed=214, ticks=3, grasp_kinds=grasp_kinds, tasks=tasks, planar=True)
    tilt = pin.SE3(pin.exp3(np.array([0.3, -0.2, 0.0])), np.zeros(3))
    sc.steps = [(t, q, v, pose * tilt, tw, wr) for t, q, v, pose, tw, wr in sc.steps]
    _, _, outs = _run_pair(sc, 3, gains=COUPLED.restrict(np.array([0, 1, 5])))
    assert outs[-1].diagnostics["internal_force"][0] > 1e-3


def test_the_contact_terms_differ_on_restricted_rows() -> None:
    """With coupled gains the two EE contact terms give different torques to a 'position' arm (so the test above
    exercises the per-arm M_des^-1 of the paper's (24b), not only the rigid image)."""
    sc = Scenario(["panda", "panda"], seed=211, grasp_kinds=["rigid", "pivot"], tasks=["full", "position"])
    a = sc.controller(True, gains=COUPLED, ee_contact_term="object").compute(sc.meas(0))
    b = sc.controller(True, gains=COUPLED, ee_contact_term="rigid_image").compute(sc.meas(0))
    assert np.abs(a.tau[1] - b.tau[1]).max() > 1e-3


def test_compliant_grasps_move_the_grasp_wrench_to_the_ee_origin() -> None:
    """A compliant grasp on a 'position' arm (its EE origin is not its grasp point: the arm has moved): Q_f0 on the
    arm's rows is the grasp-point wrench G# gives (from F_e,req) with its force unchanged, and matches the Python
    path (_run_pair)."""
    sc = Scenario(["panda", "panda"], seed=212, ticks=3, grasp_kinds=["compliant", "rigid"], tasks=["position", "full"])
    fast, _, outs = _run_pair(sc, 3)
    assert fast.backend == "numba" and fast.backend_reason is None
    d = outs[-1].diagnostics
    gm = fast.grasp_map.update(sc.meas(2).object_pose)
    at_grasp = gm.from_components(d["F_e_req"])
    assert d["Q_f0"].shape == (3,)
    np.testing.assert_allclose(d["Q_f0"], at_grasp[0, :3], rtol=1e-12, atol=1e-12)


def _planar_pair_scene(seed: int) -> Scenario:
    """Two Pandas on a planar object task, one rigid grasp on a 'planar' task and one pivot on 'planar_position'."""
    return Scenario(
        ["panda", "panda"],
        seed=seed,
        ticks=3,
        grasp_kinds=["rigid", "pivot"],
        tasks=["planar", "planar_position"],
        planar=True,
    )


@pytest.mark.parametrize(
    "kw",
    [{"internal_force": np.linspace(-3.0, 3.0, 5)}, {"internal_force_solver": "subclass"}],
    ids=["constant_internal_force", "solver_subclass"],
)
def test_two_phase_tick_on_a_planar_task_matches_python(kw: dict[str, Any]) -> None:
    """The two compiled halves with the solver between them on a planar layout: the solver gets the object wrench on
    the task rows (3,), and the tick agrees with the Python path."""
    from controllers.base import MinimumNormSolver

    class _Sub(MinimumNormSolver):
        pass

    if kw.get("internal_force_solver") == "subclass":
        kw = {"internal_force_solver": _Sub()}
    fast, _, _ = _run_pair(_planar_pair_scene(213), 3, **kw)
    assert fast.kernel_layout.two_phase


def _example2_run(jit: bool, duration: float, monkeypatch: pytest.MonkeyPatch, kind: str = "mic") -> tuple[Any, Any]:
    """The paper's Example 2 (its scene, controller (MIC, or OIC) and settings) simulated for ``duration`` seconds."""
    from mic_pin.apps.paper import example2
    from mic_pin.scenarios.scenes import example2_scene
    from mic_pin.sim import Simulator

    if jit:
        monkeypatch.delenv("MIC_PIN_JIT", raising=False)
    else:
        monkeypatch.setenv("MIC_PIN_JIT", "0")
    st = example2.Example2Settings(duration=duration)
    setup = example2_scene(
        rcc_stiffness=st.rcc_stiffness,
        rcc_damping=st.rcc_damping,
        wall_x=st.wall_x,
        wall_stiffness=st.wall_stiffness,
        torque_limit=math.inf if st.torque_limit is None else st.torque_limit,
        cutoff=None,
    )
    ctl = example2._controller(setup, st, kind)
    if jit:
        no_fallback(ctl)  # every tick compiled
    sim = Simulator(setup.scene, dt=st.dt, control_period=st.control_period)
    return sim.run(ctl, st.duration, setup.state, progress=False), ctl


def test_example2_layout_is_compiled() -> None:
    """Example 2's controller (planar_position arms, a pivot and an RCC compliant grasp, planar object task, zero
    gravity, the velocity-difference estimate) takes the compiled tick."""
    from mic_pin.apps.paper import example2
    from mic_pin.scenarios.scenes import example2_scene

    st = example2.Example2Settings(duration=0.1)
    ctl = example2._controller(example2_scene(rcc_stiffness=st.rcc_stiffness, cutoff=None), st)
    assert ctl.backend == "numba", ctl.backend_reason
    assert [s.arm.task for s in ctl.slots] == ["planar_position", "planar_position"]
    assert sorted(s.grasp.kind for s in ctl.slots) == ["compliant", "pivot"] and ctl.object_model.task == "planar"


def test_example2_closed_loop_compiled_matches_python(monkeypatch: pytest.MonkeyPatch) -> None:
    """1.2 s of Example 2 (1e-4 s physics, 1 kHz control: the approach and the first contact with the wall, ~1.0 s),
    compiled vs ``jit=False``: the object's trajectory agrees to 1e-9 m and every recorded series to 1e-6 of its
    magnitude (the velocity-difference estimate divides the velocity round-off by the 1 ms period, and the stiff
    wall contact amplifies it: measured worst 1.4e-8 on ``ctrl/xdd_cmd``, 8e-12 m on the object position)."""
    a, ca = _example2_run(True, 1.2, monkeypatch)
    b, cb = _example2_run(False, 1.2, monkeypatch)
    assert ca.backend == "numba" and cb.backend == "python"
    assert float(np.abs(np.asarray(b["contact_force"])).max()) > 1.0  # it reaches the wall
    pa, pb = np.asarray(a["object_position"]), np.asarray(b["object_position"])
    assert pa.shape == pb.shape and float(np.abs(pa - pb).max()) <= 1e-9
    qa, qb = np.asarray(a["object_quaternion"]), np.asarray(b["object_quaternion"])
    assert float(np.abs(qa - qb).max()) <= 1e-9
    assert_runs_agree(a, b, 1e-6)


def test_position_arms_closed_loop_compiled_matches_python() -> None:
    """Two Pandas, one on a 'full' task (rigid grasp), one on a 'position' task (a pivot: two pivots could not turn
    the box about the line through them), a null-space posture each, carry the box 0.3 s through its scene (1 ms
    steps): compiled vs Python, every recorded series to 1e-10 of its magnitude."""
    import mic_pin.sim as sim_mod
    from controllers import PostureTask
    from mic_pin.core.arm import Arm
    from mic_pin.core.grasp import Grasp
    from mic_pin.core.trajectory import PointToPoint
    from mic_pin.scenarios import scenes

    setup = scenes.two_panda_box_scene()
    scene = setup.scene
    x0 = setup.state.object_pose
    traj = PointToPoint(x0, pin.SE3(x0.rotation, x0.translation + np.array([0.05, 0.0, 0.03])), 0.3)
    grasps = [scene.grasps[0], Grasp(scene.grasps[1].arm, scene.grasps[1].placement, "pivot")]
    results = []
    for jit in (True, False):
        tasks: tuple[TaskSelection, TaskSelection] = ("full", "position")
        arms = [Arm(r, task=t) for r, t in zip(scene.robots, tasks)]
        post = [PostureTask(q0=q.copy(), kp=5.0, kd=1.0) for q in setup.state.q]
        ctl = MIC(arms, scene.payload, grasps, traj, GAINS, estimator="velocity_difference", posture=post, jit=jit)
        assert ctl.backend == ("numba" if jit else "python"), ctl.backend_reason
        results.append(sim_mod.Simulator(scene, dt=1e-3).run(ctl, 0.3, setup.state))
    a, b = results
    assert_runs_agree(a, b, 1e-10)
    assert float(np.abs(np.asarray(b["object_position"])[-1] - x0.translation).max()) > 1e-3  # it does move


def test_one_compiled_specialization_serves_every_layout(monkeypatch: pytest.MonkeyPatch) -> None:
    """Full, position and planar layouts (and 1 to 3 arms) run on one compiled specialization of the tick."""
    monkeypatch.setenv("MIC_PIN_AOT", "0")  # (numba's just-in-time dispatcher counts its specializations)
    from controllers import mic_kernel

    if not hasattr(mic_kernel.mic_tick, "signatures"):
        pytest.skip("NUMBA_DISABLE_JIT=1: nothing is compiled")
    counts = []
    for name in ("position_pivots", "planar_pandas", "ur5_position_three", "planar_compliant"):
        kinds, tasks, grasp_kinds, planar = _LAYOUTS[name]
        sc = Scenario(kinds, seed=5, grasp_kinds=grasp_kinds, tasks=tasks, planar=planar)
        fast = sc.controller(True)
        assert fast.backend == "numba"
        _assert_same(fast.compute(sc.meas(0)), sc.controller(False).compute(sc.meas(0)))
        counts.append(len(mic_kernel.mic_tick.signatures))
    assert counts[0] >= 1 and all(c == counts[0] for c in counts), counts


def _kind_pair(kind: str, sc: Scenario, ticks: int, gains: ImpedanceGains, **kw: Any) -> list[Any]:
    """OIC (``kind="oic"``) or per-arm impedance (``"impedance"``) compiled and on its Python path over ``ticks``
    measurements of ``sc``: each tick the same to RTOL, the compiled one never falling back.

    A callable ``estimator`` is called once per controller (each gets an estimator of its own).
    """
    from controllers import OIC, PerArmImpedance, PostureTask
    from mic_pin.core.arm import Arm
    from tests.test_mic_kernel import PAYLOAD

    ctls = []
    for jit in (True, False):
        arms = [Arm(r, task=t, damping=1e-6) for r, t in zip(sc.robots, sc.tasks)]
        opts: dict[str, Any] = {k: (v() if k == "estimator" and callable(v) else v) for k, v in kw.items()}
        opts["posture"] = [PostureTask(q0=r.q0, kp=7.0, kd=1.5) for r in sc.robots]
        if sc.planar:
            opts["task"] = "planar"
        if kind == "oic":
            ctl: Any = OIC(arms, PAYLOAD, sc.grasps, sc.trajectory, gains, jit=jit, diagnostics=True, **opts)
        else:
            ctl = PerArmImpedance(arms, sc.grasps, sc.trajectory, gains, jit=jit, **opts)
        assert ctl.backend == ("numba" if jit else "python"), ctl.backend_reason
        ctls.append(ctl)
    no_fallback(ctls[0])
    outs = []
    for k in range(ticks):
        a, b = (c.compute(sc.meas(k)) for c in ctls)
        _assert_same(a, b)
        outs.append(a)
    return outs


def _oic_pair(sc: Scenario, ticks: int, gains: ImpedanceGains, **kw: Any) -> list[Any]:
    """:func:`_kind_pair` for OIC."""
    return _kind_pair("oic", sc, ticks, gains, **kw)


@pytest.mark.parametrize("apparent_inertia", ["bounded", "desired"])
@pytest.mark.parametrize("layout", list(_LAYOUTS))
def test_compiled_impedance_matches_python_on_task_rows(layout: str, apparent_inertia: str) -> None:
    """Per-arm impedance's compiled tick on every task-row layout (each arm's impedance, wrist wrench and bounded
    apparent inertia on its rows), coupled gains, against its Python path; ``ee_error{i}`` has the arm's rows."""
    kinds, tasks, grasp_kinds, planar = _LAYOUTS[layout]
    sc = Scenario(kinds, seed=400 + len(layout), ticks=3, grasp_kinds=grasp_kinds, tasks=tasks, planar=planar)
    gains = COUPLED.restrict(np.array([0, 1, 5])) if planar else COUPLED
    outs = _kind_pair("impedance", sc, 3, gains, apparent_inertia=apparent_inertia)
    for i, t in enumerate(tasks):
        assert outs[-1].diagnostics[f"ee_error{i}"].shape == ({"full": 6, "position": 3, "planar": 3}.get(t, 2),)


@pytest.mark.parametrize("layout", list(_LAYOUTS))
def test_compiled_oic_matches_python_on_task_rows(layout: str) -> None:
    """OIC's compiled tick on every task-row layout (each arm's commanded acceleration on its rows, the object's
    command on the object's rows), coupled gains, against its Python path; ``ee_acc_cmd{i}`` has the arm's rows."""
    kinds, tasks, grasp_kinds, planar = _LAYOUTS[layout]
    sc = Scenario(kinds, seed=300 + len(layout), ticks=3, grasp_kinds=grasp_kinds, tasks=tasks, planar=planar)
    outs = _oic_pair(sc, 3, COUPLED.restrict(np.array([0, 1, 5])) if planar else COUPLED)
    for i, t in enumerate(tasks):
        assert outs[-1].diagnostics[f"ee_acc_cmd{i}"].shape == ({"full": 6, "position": 3, "planar": 3}.get(t, 2),)


def test_two_phase_oic_on_a_planar_task_matches_python() -> None:
    """OIC's two compiled halves with an F_int input between them on a planar layout."""
    _oic_pair(
        _planar_pair_scene(313), 3, COUPLED.restrict(np.array([0, 1, 5])), internal_force=np.linspace(-3.0, 3.0, 5)
    )


@pytest.mark.parametrize("kind", ["oic", "impedance"])
def test_example2_closed_loop_compiled_oic_and_impedance_match_python(
    kind: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """0.6 s of Example 2's scene under OIC or per-arm impedance (the same gains and reference), compiled vs
    ``jit=False``: every recorded series within 1e-6 of its magnitude (OIC's F_c_hat of the largest measured
    wrench's), the object's trajectory to 1e-9 m."""
    a, ca = _example2_run(True, 0.6, monkeypatch, kind)
    b, cb = _example2_run(False, 0.6, monkeypatch, kind)
    assert ca.backend == "numba" and cb.backend == "python"
    pa, pb = np.asarray(a["object_position"]), np.asarray(b["object_position"])
    assert float(np.abs(pa - pb).max()) <= 1e-9
    assert float(np.abs(pb[-1] - pb[0]).max()) > 1e-2  # it moves
    # OIC's F_c_hat = M xdd - F_o - w nearly cancels: it compares relative to the largest measured wrench
    wrench = max(float(np.abs(np.asarray(b[f"wrist_wrench{i}"])).max()) for i in range(2))
    assert_runs_agree(a, b, 1e-6, floors={"ctrl/F_c_hat": wrench})
    assert ca.backend == "numba"


@pytest.mark.parametrize("filtered", [False, True], ids=["raw", "filtered"])
@pytest.mark.parametrize("kind", ["mic", "oic"])
@pytest.mark.parametrize("estimator", ["desired", "commanded", "velocity_difference", "pose_difference"])
def test_planar_layout_matches_python_with_every_estimator(kind: str, estimator: str, filtered: bool) -> None:
    """Every (A.5) estimator on a planar object task, raw and low-pass filtered (5 ms): the desired acceleration
    handed to the estimator, and the filter's state, are on the object's task rows (x, y, theta_z), as on the
    Python path."""
    from mic_pin.core.estimation import make_estimator

    kinds, tasks, grasp_kinds, planar = _LAYOUTS["planar_pandas"]
    sc = Scenario(kinds, seed=320, ticks=4, grasp_kinds=grasp_kinds, tasks=tasks, planar=planar)
    gains = COUPLED.restrict(np.array([0, 1, 5]))
    tc = 0.005 if filtered else 0.0
    if kind == "oic":
        _oic_pair(sc, 4, gains, estimator=lambda: make_estimator(estimator, filter_time_constant=tc))
        return
    fast, ref = (
        sc.controller(jit, gains=gains, estimator=make_estimator(estimator, filter_time_constant=tc))
        for jit in (True, False)
    )
    assert fast.backend == "numba" and ref.backend == "python"
    no_fallback(fast)
    for k in range(4):
        _assert_same(fast.compute(sc.meas(k)), ref.compute(sc.meas(k)))
