"""controllers.mic_kernel: MIC's compiled tick against its Python path (the reference), backend selection, fallback
and errors.

The compiled tick evaluates the same formulas as the Python path, in a different order (scalar loops instead of
BLAS products), so the two agree to round-off: every comparison below is relative to the magnitude of the array it
compares (``RTOL`` times its largest entry; an array that is all below ``ABS_FLOOR`` compares absolutely).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from controllers import MIC, ImpedanceGains, PostureTask
from controllers.base import MinimumNormSolver
from mic_pin.core.arm import TASK_ROWS, Arm, TaskSelection
from mic_pin.core.control import ControlOutput, Measurement
from mic_pin.core.estimation import ContactForceOracle, VelocityDifferenceEstimator
from mic_pin.core.grasp import Grasp, GraspKind
from mic_pin.core.payload import Payload
from mic_pin.core.robots import Robot, load_robot
from mic_pin.core.trajectory import ExponentialApproach, Reference
from mic_pin.exceptions import NonFiniteError, ShapeError
from tests.run_compare import assert_runs_agree, no_fallback

RTOL = 1e-12  # measured worst over these tests: 1.0e-14 (torques), <= 1e-15 for every diagnostic
ABS_FLOOR = 1e-9  # arrays of magnitude below this [SI units] compare absolutely (to RTOL * 1e-9)
DT = 1e-3
GAINS = ImpedanceGains(
    M_des=np.diag([5.0, 5, 5, 0.5, 0.5, 0.5]),
    k_d=np.diag([200.0, 200, 200, 20, 20, 20]),
    k_p=np.diag([400.0, 400, 400, 40, 40, 40]),
)
GAINS_PLANAR = GAINS.restrict(np.array([0, 1, 5]))
PAYLOAD = Payload.box(1.5, [0.3, 0.2, 0.1])  # unequal sides: a non-zero gyroscopic F_omega


@pytest.fixture(autouse=True)
def _jit_enabled(monkeypatch: pytest.MonkeyPatch) -> None:
    """These tests are about the compiled path: independent of a MIC_PIN_JIT=0 in the caller's environment."""
    monkeypatch.delenv("MIC_PIN_JIT", raising=False)


@functools.cache
def _robots(kinds: tuple[str, ...]) -> tuple[Robot, ...]:
    """Robots on a circle around the origin, facing it (Pandas at 0.9 m, a UR5 at 0.55 m)."""
    out = []
    for i, kind in enumerate(kinds):
        ang = 2 * np.pi * i / len(kinds)
        rad = 0.9 if kind == "panda" else 0.55
        base = pin.SE3(pin.utils.rotate("z", ang), np.array([-rad * np.cos(ang), -rad * np.sin(ang), 0.0]))
        out.append(load_robot(kind, base=base, prefix=f"arm{i}_", with_geometry=False))
    return tuple(out)


class Scenario:
    """n arms holding a box at random states; a measurement sequence (fresh copies on every call of ``meas``).

    ``tasks``: each arm's task selection (default ``full``); ``planar``: a ``planar`` object task (the object then
    turns about z only and moves in its xy plane). A ``compliant`` grasp kind gets a stiffness of 1e4 on all six
    rows (on the three translations only when the arm's task has no angular row).
    """

    def __init__(
        self,
        kinds: Sequence[str],
        seed: int,
        ticks: int = 1,
        grasp_kinds: Sequence[GraspKind] | None = None,
        q_at: Sequence[np.ndarray | None] | None = None,
        tasks: Sequence[TaskSelection] | None = None,
        planar: bool = False,
    ) -> None:
        rng = np.random.default_rng(seed)
        self.tasks: list[TaskSelection] = list(tasks) if tasks is not None else ["full"] * len(kinds)
        self.planar = planar
        self.robots = _robots(tuple(kinds))
        n = len(self.robots)
        # (on the configuration manifold: a continuous joint's (cos, sin) pair stays on its circle)
        q_init = [
            r.q0 + 0.2 * rng.normal(size=r.nq) if r.nq == r.nv else pin.integrate(r.model, r.q0, rng.normal(size=r.nv))
            for r in self.robots
        ]
        if q_at is not None:
            q_init = [q if q_fix is None else np.asarray(q_fix, dtype=float) for q, q_fix in zip(q_init, q_at)]
        arms = [Arm(r) for r in self.robots]
        for a, q in zip(arms, q_init):
            a.update(q, np.zeros(a.nv))
        centre = np.mean([a.position for a in arms], axis=0)
        out_of_plane = np.array([1.0, 1.0, 0.0, 0.0, 0.0, 1.0]) if planar else np.ones(6)
        rot0 = pin.utils.rotate("z", 0.3 * rng.normal()) if planar else pin.exp3(0.3 * rng.normal(size=3))
        self.obj0 = pin.SE3(rot0, centre)
        kinds_g: list[GraspKind] = list(grasp_kinds) if grasp_kinds is not None else ["rigid"] * n
        self.grasps = []
        for i, a in enumerate(arms):
            stiff = None
            if kinds_g[i] == "compliant":
                turns = any(r >= 3 for r in TASK_ROWS[self.tasks[i]])
                stiff = np.full(6, 1e4) if turns else np.r_[np.full(3, 1e4), np.zeros(3)]
            extra = {} if stiff is None else {"stiffness": stiff}
            self.grasps.append(Grasp(i, self.obj0.actInv(a.pose), kinds_g[i], **extra))
        goal_rot = pin.utils.rotate("z", 0.3) if planar else pin.exp3(np.array([0.1, -0.2, 0.3]))
        goal = pin.SE3(goal_rot, centre + np.array([0.1, -0.05, 0.05]) * out_of_plane[:3])
        self.trajectory = ExponentialApproach(self.obj0, goal, 0.5)
        # states drift over the ticks (velocities integrated, plus noise) so every estimator's history changes
        vs = [0.3 * rng.normal(size=r.nv) for r in self.robots]
        tw = 0.1 * rng.normal(size=6) * out_of_plane
        self.steps: list[tuple[float, list[np.ndarray], list[np.ndarray], pin.SE3, np.ndarray, list[np.ndarray]]] = []
        for k in range(ticks):
            qk = [
                q + k * DT * v + (1e-4 * rng.normal(size=q.size) if k else 0.0)
                if q.size == v.size
                else pin.integrate(r.model, q, k * DT * v)
                for q, v, r in zip(q_init, vs, self.robots)
            ]
            vk = [v + 0.05 * rng.normal(size=v.size) for v in vs]
            pose = self.obj0 * pin.exp6(pin.Motion((k * DT * tw + 1e-5 * k * rng.normal(size=6)) * out_of_plane))
            twk = tw + 0.02 * rng.normal(size=6) * out_of_plane
            wr = [5.0 * rng.normal(size=6) for _ in range(n)]
            self.steps.append((0.2 + k * DT, qk, vk, pose, twk, wr))

    def controller(self, jit: bool, damping: float = 1e-6, gains: ImpedanceGains | None = None, **kw: Any) -> MIC:
        arms = [Arm(r, task=t, damping=damping) for r, t in zip(self.robots, self.tasks)]
        kw.setdefault("posture", [PostureTask(q0=r.q0, kp=7.0, kd=1.5) for r in self.robots])
        kw.setdefault("estimator", "velocity_difference")  # unfiltered (A.3): the library default is low-passed
        if self.planar:
            kw.setdefault("task", "planar")
        g = gains if gains is not None else (GAINS_PLANAR if self.planar else GAINS)
        return MIC(arms, PAYLOAD, self.grasps, self.trajectory, g, jit=jit, **kw)

    def meas(self, k: int = 0) -> Measurement:
        t, q, v, pose, tw, wr = self.steps[k]
        return Measurement(
            t=t,
            q=[x.copy() for x in q],
            v=[x.copy() for x in v],
            object_pose=pose.copy(),
            object_twist=tw.copy(),
            wrist_wrenches=[w.copy() for w in wr],
        )


def _worst(a: ControlOutput, b: ControlOutput) -> dict[str, float]:
    """Per key (torques as ``tau{i}``), max |a - b| / max(max |b|, ABS_FLOOR); same keys, shapes, all finite."""
    assert len(a.tau) == len(b.tau)
    assert set(a.diagnostics) == set(b.diagnostics)
    pairs = {f"tau{i}": (x, y) for i, (x, y) in enumerate(zip(a.tau, b.tau))}
    pairs.update({k: (a.diagnostics[k], b.diagnostics[k]) for k in b.diagnostics})
    out = {}
    for k, (x, y) in pairs.items():
        x, y = np.asarray(x), np.asarray(y)
        assert x.shape == y.shape, k
        assert np.all(np.isfinite(x)), k
        scale = max(float(np.abs(y).max()) if y.size else 0.0, ABS_FLOOR)
        out[k] = float(np.abs(x - y).max()) / scale if y.size else 0.0
    return out


def _assert_same(a: ControlOutput, b: ControlOutput, rtol: float = RTOL) -> None:
    worst = _worst(a, b)
    bad = {k: v for k, v in worst.items() if v > rtol}
    assert not bad, bad


_MODEL_STATE = ("M", "F_omega", "inertia_world", "xdot", "position", "rotation")


def compare_ticks(
    fast: Any, ref: Any, sc: Scenario, ticks: int, state: tuple[str, ...] = _MODEL_STATE
) -> list[ControlOutput]:
    """The compiled controller ``fast`` and the Python one ``ref`` on the scenario's first ``ticks`` measurements.

    Outputs within RTOL; the object model's ``state`` attributes too (the kernel refreshes the model's buffers in
    place: the model's state is the same). ``fast`` never hands a tick back to the Python path.
    """
    assert fast.backend == "numba", fast.backend_reason
    assert ref.backend == "python" and ref.backend_reason == "jit=False"
    no_fallback(fast)
    outs = []
    for k in range(ticks):
        a = fast.compute(sc.meas(k))
        b = ref.compute(sc.meas(k))
        assert fast.backend == "numba"
        _assert_same(a, b)
        for attr in state:
            x, y = np.asarray(getattr(fast.object_model, attr)), np.asarray(getattr(ref.object_model, attr))
            np.testing.assert_allclose(x, y, rtol=0.0, atol=RTOL * max(float(np.abs(y).max()), ABS_FLOOR), err_msg=attr)
        outs.append(a)
    return outs


def _run_pair(sc: Scenario, ticks: int, **kw: Any) -> tuple[MIC, MIC, list[ControlOutput]]:
    fast, ref = sc.controller(True, **kw), sc.controller(False, **kw)
    return fast, ref, compare_ticks(fast, ref, sc, ticks)


# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [1, 2, 3])
def test_compiled_tick_matches_python_n_pandas(n: int) -> None:
    fast, _, _ = _run_pair(Scenario(["panda"] * n, seed=10 + n, ticks=3), 3)
    assert np.abs(fast.object_model.F_omega[3:]).max() > 1e-6  # the gyroscopic term is exercised


def test_compiled_tick_matches_python_ur5_and_panda() -> None:
    """A square 6-DOF arm (no null space, no posture) beside a redundant one."""
    sc = Scenario(["ur5", "panda"], seed=21, ticks=3)
    fast, _, _ = _run_pair(sc, 3)
    assert not fast.slots[0].redundant and fast.slots[1].redundant


@pytest.mark.parametrize("term", ["rigid_image", "object"])
def test_compiled_tick_matches_python_ee_contact_term(term: str) -> None:
    sc = Scenario(["panda", "panda"], seed=31, ticks=3)
    _, _, outs = _run_pair(sc, 3, ee_contact_term=term)
    assert np.abs(outs[-1].diagnostics["F_c_hat"][3:]).max() > 1e-3  # a contact moment: the two terms differ
    other = "object" if term == "rigid_image" else "rigid_image"
    a = sc.controller(True, ee_contact_term=term).compute(sc.meas(0))
    b = sc.controller(True, ee_contact_term=other).compute(sc.meas(0))
    assert np.abs(a.tau[0] - b.tau[0]).max() > 1e-3  # so this exercises a different branch of the kernel


def test_compiled_tick_matches_python_pivot_and_rigid() -> None:
    sc = Scenario(["panda", "panda"], seed=41, ticks=3, grasp_kinds=["pivot", "rigid"])
    _, _, outs = _run_pair(sc, 3)
    # a pivot passes no torque: F_e,req has 3 components for it, Q_f0's torque rows vanish
    assert outs[0].diagnostics["F_e_req"].shape == (9,)
    np.testing.assert_allclose(outs[0].diagnostics["Q_f0"][3:], 0.0, atol=1e-12)


@pytest.mark.parametrize("diagnostics", [True, False])
@pytest.mark.parametrize("posture", [True, False])
def test_compiled_tick_matches_python_diagnostics_and_posture(diagnostics: bool, posture: bool) -> None:
    sc = Scenario(["panda", "panda"], seed=51, ticks=2)
    kw: dict[str, Any] = {"diagnostics": diagnostics}
    if not posture:
        kw["posture"] = None
    _, _, outs = _run_pair(sc, 2, **kw)
    assert ("F_e_req" in outs[0].diagnostics) is diagnostics
    assert ("Q_f1" in outs[0].diagnostics) is diagnostics


def assert_estimate_moves(outs: list[ControlOutput]) -> None:
    """F_c_hat of the last two ticks differ: the estimate follows the estimator's history."""
    fc = [o.diagnostics["F_c_hat"] for o in outs]
    assert np.abs(fc[-1] - fc[-2]).max() > 1e-6


@pytest.mark.parametrize("estimator", ["velocity_difference", "commanded", "desired", "pose_difference"])
def test_compiled_tick_matches_python_estimator_histories(estimator: str) -> None:
    """Five consecutive ticks: the estimators' histories (velocities, poses, last command) evolve alike."""
    sc = Scenario(["panda", "panda"], seed=61, ticks=5)
    fast, ref, outs = _run_pair(sc, 5, estimator=estimator)
    assert_estimate_moves(outs)
    for attr in ("last_acceleration", "_last_cmd", "_acc"):
        x, y = getattr(fast.estimator, attr, None), getattr(ref.estimator, attr, None)
        assert (x is None) == (y is None), attr
        if x is not None and y is not None:
            np.testing.assert_allclose(x, y, rtol=RTOL, atol=RTOL * max(1.0, float(np.abs(y).max())))


@pytest.mark.parametrize("estimator", ["velocity_difference", "commanded", "pose_difference"])
def test_compiled_tick_matches_python_with_a_filtered_estimate(estimator: str) -> None:
    """A low-pass filtered F_c_hat stays on the compiled path: six ticks agree with the Python path, the filter's state
    (last filtered estimate, its time) evolves alike, and the filter does act (the filtered estimate is not the raw
    (A.5) one after the first tick)."""
    from mic_pin.core.estimation import make_estimator

    sc = Scenario(["panda", "panda"], seed=62, ticks=6)
    fast = sc.controller(True, estimator=make_estimator(estimator, filter_time_constant=0.004))
    ref = sc.controller(False, estimator=make_estimator(estimator, filter_time_constant=0.004))
    raw = sc.controller(False, estimator=estimator)
    assert fast.backend == "numba", fast.backend_reason
    for k in range(6):
        a, b, c = fast.compute(sc.meas(k)), ref.compute(sc.meas(k)), raw.compute(sc.meas(k))
        _assert_same(a, b)
        fa, fb = fast.estimator.filtered, ref.estimator.filtered
        assert fa is not None and fb is not None
        np.testing.assert_allclose(fa, fb, rtol=0.0, atol=RTOL * max(1.0, float(np.abs(fb).max())))
        assert fa is not a.diagnostics["F_c_hat"]  # the filter keeps its own copy
        gap = float(np.abs(a.diagnostics["F_c_hat"] - c.diagnostics["F_c_hat"]).max())
        assert (gap == 0.0) if k == 0 else (gap > 1e-6), (k, gap)  # the first tick passes the raw estimate


def test_filtered_estimate_rejected_tick_leaves_the_filter_as_it_was() -> None:
    """A tick rejected after the estimate (a NaN joint velocity, found from the kernel's output) leaves the filter's
    state untouched: the next valid tick equals that of a twin that never saw the rejected one, bit for bit."""
    from mic_pin.core.estimation import make_estimator

    sc = Scenario(["panda", "panda"], seed=63, ticks=3)
    ctls = [sc.controller(True, estimator=make_estimator("velocity_difference", filter_time_constant=0.004))]
    ctls.append(sc.controller(True, estimator=make_estimator("velocity_difference", filter_time_constant=0.004)))
    for c in ctls:
        c.compute(sc.meas(0))
    bad = sc.meas(1)
    bad.v[1][2] = np.nan
    with pytest.raises(NonFiniteError, match=r"v\[1\]"):
        ctls[0].compute(bad)
    a, b = ctls[0].compute(sc.meas(1)), ctls[1].compute(sc.meas(1))
    for x, y in zip(a.tau, b.tau):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(a.diagnostics["F_c_hat"], b.diagnostics["F_c_hat"])


# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("filter_time_constant", [0.0, 0.005], ids=["raw_estimate", "filtered_estimate"])
def test_closed_loop_runs_agree(filter_time_constant: float) -> None:
    """Two Pandas push the box into a wall for 0.4 s (first contact at 0.098 s, up to ~600 N), compiled vs Python.

    Every recorded series agrees to CLOSED_LOOP_RTOL relative to its magnitude: the tick-level round-off (1e-14)
    grows through the closed loop and the impact to a measured worst of 7.8e-13 (``ctrl/internal_force``; torques
    differ by 5e-12 N m at the end), so 1e-10 leaves a margin of about 100 for the chaotic amplification."""

    def goal(x0: pin.SE3) -> pin.SE3:
        return pin.SE3(x0.rotation, x0.translation + np.array([0.1, 0.0, 0.0]))

    a, b = wall_push_runs(goal, 0.3, 0.4, filter_time_constant)
    assert np.abs(b["contact_force"][:, 0]).max() > 100.0  # it does hit the wall
    assert_runs_agree(a, b, CLOSED_LOOP_RTOL)


def wall_push_runs(
    goal: Callable[[pin.SE3], pin.SE3],
    segment: float,
    duration: float,
    filter_time_constant: float,
    *,
    strict: bool = False,
    **kw: Any,
) -> tuple[Any, Any]:
    """Two Pandas push the box towards ``goal(start)`` (a PointToPoint of ``segment`` [s]) into the wall 2 cm away, for
    ``duration`` [s] of simulation: the compiled MIC's run, then the Python path's (``kw``: more MIC arguments;
    ``strict``: fail on a compiled tick handed back to the Python path)."""
    import mic_pin.sim as sim_mod
    from mic_pin.core.trajectory import PointToPoint
    from mic_pin.scenarios import scenes

    setup = scenes.two_panda_box_scene(wall_gap=0.02)
    scene = setup.scene
    x0 = setup.state.object_pose
    traj = PointToPoint(x0, goal(x0), segment)
    results = []
    for jit in (True, False):
        arms = [Arm(r, task="full") for r in scene.robots]
        post = [PostureTask(q0=q.copy(), kp=5.0, kd=1.0) for q in setup.state.q]
        estimator = VelocityDifferenceEstimator(filter_time_constant=filter_time_constant)
        ctl = MIC(arms, scene.payload, scene.grasps, traj, GAINS, estimator=estimator, posture=post, jit=jit, **kw)
        assert ctl.backend == ("numba" if jit else "python"), ctl.backend_reason
        if jit and strict:
            no_fallback(ctl)
        results.append(sim_mod.Simulator(scene, dt=1e-3).run(ctl, duration, setup.state))
        assert ctl.backend == ("numba" if jit else "python")
    return results[0], results[1]


CLOSED_LOOP_RTOL = 1e-10


# ---------------------------------------------------------------------------------------------------------------
def test_backend_numba_for_the_common_layout() -> None:
    ctl = Scenario(["panda", "panda"], seed=71).controller(True)
    assert ctl.backend == "numba" and ctl.backend_reason is None


class _Subclass(MinimumNormSolver):
    """The same law under another type: the compiled tick does not know what a subclass may change."""


def _python_reason(**kw: Any) -> str:
    sc = Scenario(["panda", "panda"], seed=72)
    ctl = sc.controller(True, **kw)
    assert ctl.backend == "python"
    assert isinstance(ctl.backend_reason, str) and ctl.backend_reason
    out = ctl.compute(sc.meas())  # the Python path still computes the tick
    assert all(np.all(np.isfinite(t)) for t in out.tau)
    return ctl.backend_reason


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"estimator": ContactForceOracle(lambda m: np.zeros(6))}, "estimator"),
    ],
    ids=["oracle"],
)
def test_backend_python_with_a_reason(kw: dict[str, Any], match: str) -> None:
    assert match in _python_reason(**kw)


def _weights(seed: int, k: int = 12) -> np.ndarray:
    """A random SPD task weighting (k, k) with coupled entries (condition number about 10)."""
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(k, k)))
    return Q @ np.diag(np.geomspace(0.5, 5.0, k)) @ Q.T


@pytest.mark.parametrize(
    "kw",
    [
        {"weights": np.r_[np.ones(6), 4.0 * np.ones(6)]},
        {"weights": _weights(5)},
        {"weights": _weights(6), "internal_force": np.linspace(-3.0, 3.0, 12)},
    ],
    ids=["diagonal", "coupled", "coupled_two_phase"],
)
def test_compiled_tick_matches_python_with_task_weights(kw: dict[str, Any]) -> None:
    """Task weights W (18): the compiled tick's constant object-frame G#_W against the Python path's Cholesky
    solve at every pose; the weights move the distribution (so the test would see them ignored)."""
    sc = Scenario(["panda", "panda"], seed=77, ticks=3)
    fast, _, outs = _run_pair(sc, 3, **kw)
    assert fast.kernel_layout.two_phase is ("internal_force" in kw)
    plain = sc.controller(True, **{k: v for k, v in kw.items() if k != "weights"}).compute(sc.meas(0))
    assert np.abs(outs[0].diagnostics["F_e_req"] - plain.diagnostics["F_e_req"]).max() > 1e-2


def _compliant(sc: Scenario, i: int, free_length: Sequence[float] = (0.01, -0.02, 0.03)) -> None:
    """Arm i of ``sc`` on a compliant grasp at the same grasp frame, its EE's rest offset ``free_length`` [m]."""
    g = sc.grasps[i]
    sc.grasps[i] = Grasp(
        i,
        g.placement,
        "compliant",
        stiffness=np.full(6, 1e4),
        damping=np.full(6, 10.0),
        free_length=np.array(free_length),
    )


@pytest.mark.parametrize("both", [False, True], ids=["compliant_and_rigid", "both_compliant"])
@pytest.mark.parametrize("two_phase", [False, True], ids=["one_phase", "two_phase"])
def test_compiled_tick_matches_python_with_compliant_grasps(both: bool, two_phase: bool) -> None:
    """A compliant grasp's Q_f is moved from its grasp point to its EE origin (and the diagnostics' F_e,req and
    internal force stay at the grasp points): compiled as on the Python path, one-phase and two-phase."""
    sc = Scenario(["panda", "panda"], seed=73, ticks=3)
    _compliant(sc, 1)
    if both:
        _compliant(sc, 0, (0.0, 0.0, -0.02))
    kw: dict[str, Any] = {"internal_force": np.linspace(-3.0, 3.0, 12)} if two_phase else {}
    fast, _, outs = _run_pair(sc, 3, **kw)
    assert fast.kernel_layout.two_phase is two_phase
    # the shift is exercised: Q_f1's moment differs from the one at the grasp point (G# of F_e,req) by (R p - r) x f
    gm = fast.grasp_map.update(sc.meas(2).object_pose)
    at_grasp = gm.from_components(outs[-1].diagnostics["F_e_req"])
    assert np.abs(outs[-1].diagnostics["Q_f1"][3:] - at_grasp[1, 3:]).max() > 1e-3
    np.testing.assert_allclose(outs[-1].diagnostics["Q_f1"][:3], at_grasp[1, :3], rtol=1e-12, atol=1e-12)


def test_backend_numba_for_a_planar_task() -> None:
    """The paper's Example 2's layout: planar arms on 'planar_position' tasks, pivots, planar object task."""
    robots = [
        load_robot("planar_arm_1", with_geometry=False),
        load_robot("planar_arm_2", base=pin.SE3(np.eye(3), np.array([1.2, 0.0, 0.0])), with_geometry=False),
    ]
    arms = [Arm(r, task="planar_position") for r in robots]
    grasps = [
        Grasp(0, pin.SE3(np.eye(3), np.array([-0.3, 0.0, 0.0])), kind="pivot"),
        Grasp(1, pin.SE3(np.eye(3), np.array([0.3, 0.0, 0.0])), kind="pivot"),
    ]
    gains = ImpedanceGains(
        M_des=np.diag([10.0, 10.0, 1.0]), k_d=np.diag([300.0, 300.0, 30.0]), k_p=np.diag([100.0, 100.0, 10.0])
    )
    ctl = MIC(
        arms,
        Payload(mass=3.0, inertia=np.diag([0.5, 0.5, 0.5])),
        grasps,
        ExponentialApproach(pin.SE3.Identity(), pin.SE3.Identity()),
        gains,
        task="planar",
        gravity=np.zeros(3),
        estimator="desired",
    )
    assert ctl.backend == "numba" and ctl.backend_reason is None
    lay = ctl.kernel_layout
    assert lay.output["e"].stop - lay.output["e"].start == 3  # the object's task rows (x, y, theta_z)
    assert lay.output["ee_error0"].stop - lay.output["ee_error0"].start == 2  # the arms' (vx, vy)


def test_backend_python_when_jit_false() -> None:
    ctl = Scenario(["panda"], seed=74).controller(False)
    assert ctl.backend == "python" and ctl.backend_reason == "jit=False"


def test_backend_python_with_env_mic_pin_jit_0(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MIC_PIN_JIT", "0")
    ctl = Scenario(["panda"], seed=75).controller(True)
    assert ctl.backend == "python" and ctl.backend_reason == "MIC_PIN_JIT=0"


def test_replacing_the_estimator_switches_the_path() -> None:
    sc = Scenario(["panda", "panda"], seed=76, ticks=3)
    ctl = sc.controller(True, estimator="desired")
    ref = sc.controller(False, estimator="desired")
    _assert_same(ctl.compute(sc.meas(0)), ref.compute(sc.meas(0)))
    assert ctl.backend == "numba"
    ctl.estimator = ContactForceOracle(lambda m: np.array([1.0, 2.0, 3.0, 0.1, 0.2, 0.3]))
    ref.estimator = ContactForceOracle(lambda m: np.array([1.0, 2.0, 3.0, 0.1, 0.2, 0.3]))
    _assert_same(ctl.compute(sc.meas(1)), ref.compute(sc.meas(1)))
    assert ctl.backend == "python" and ctl.backend_reason is not None and "ContactForceOracle" in ctl.backend_reason
    ctl.estimator = VelocityDifferenceEstimator()  # back to a supported one
    ref.estimator = VelocityDifferenceEstimator()
    _assert_same(ctl.compute(sc.meas(2)), ref.compute(sc.meas(2)))
    assert ctl.backend == "numba" and ctl.backend_reason is None


# ---------------------------------------------------------------------------------------------------------------
# Undamped singular tasks. Stretched Pandas (q2 = q4 = 0: joints 1, 3 and 5 turn about one line, J (6x7) has rank 5):
# whether a Cholesky of J H^-1 J^T fails there is decided by round-off (its last pivot is +-1e-17), so this one was
# measured to fail in both the kernel and LAPACK's dpotrf; a 2-DOF planar arm on a 6-D task has exactly zero rows in
# J (z, roll, pitch), so every factorisation fails there exactly.
Q_STRETCHED = np.array([0.5, 0.0, 0.5, 0.0, 0.5, 0.5, 0.5])


@pytest.mark.parametrize(
    ("kinds", "q_at"),
    [(["panda", "panda"], [None, Q_STRETCHED]), (["panda", "planar_arm_1"], None)],
    ids=["stretched_panda", "planar_arm"],
)
def test_singular_task_falls_back_to_the_python_path(kinds: list[str], q_at: list[np.ndarray | None] | None) -> None:
    sc = Scenario(kinds, seed=81, ticks=2, q_at=q_at)

    def meas(k: int) -> Measurement:
        m = sc.meas(k)
        m.q[1] = sc.meas(0).q[1]  # arm 1 stays at its singular configuration
        return m

    probe = sc.controller(True, damping=0.0, estimator="desired")
    probe.arms[1].update(meas(0).q[1], np.zeros(probe.arms[1].nv))
    assert np.linalg.matrix_rank(probe.arms[1].J) < 6
    assert probe.backend == "numba"
    assert probe._compute_compiled(meas(0)) is None  # the kernel's Cholesky of arm 1's J H^-1 J^T failed
    fast = sc.controller(True, damping=0.0, estimator="velocity_difference")
    ref = sc.controller(False, damping=0.0, estimator="velocity_difference")
    for k in range(2):  # the velocity history stays consistent through the redone ticks
        a = fast.compute(meas(k))
        b = ref.compute(meas(k))
        assert all(np.all(np.isfinite(t)) for t in a.tau)
        worst = _worst(a, b)
        assert max(worst.values()) == 0.0, worst  # the same (Python) computation: bit for bit
    assert fast.backend == "numba"  # a redone tick does not switch the controller off its compiled path


def test_exactly_singular_stretched_panda_agrees_with_the_python_path() -> None:
    """At q = 0 (a zero row in J, undamped) both paths see a round-off pivot (mic_pin.core.arm.PIVOT_RTOL) and take the
    pseudo-inverse; before that test the kernel accepted a ~1e-17 pivot and returned |tau| ~ 4.5e15 N m."""
    sc = Scenario(["panda", "panda"], seed=0, q_at=[None, np.zeros(7)])
    a = sc.controller(True, damping=0.0, estimator="desired").compute(sc.meas())
    b = sc.controller(False, damping=0.0, estimator="desired").compute(sc.meas())
    assert np.abs(b.tau[1]).max() < 1e3
    np.testing.assert_allclose(a.tau[1], b.tau[1], rtol=1e-6, atol=1e-6)


# ---------------------------------------------------------------------------------------------------------------
def _call(sc: Scenario, edit: Callable[[Measurement], None], jit: bool) -> Callable[[], ControlOutput]:
    """ctl.compute on an edited measurement (the controller built before, so only compute can raise)."""
    ctl = sc.controller(jit)
    m = sc.meas()
    edit(m)
    return functools.partial(ctl.compute, m)


@pytest.mark.parametrize("jit", [True, False], ids=["numba", "python"])
def test_nan_joint_position_raises_non_finite_error(jit: bool) -> None:
    def edit(m: Measurement) -> None:
        m.q[1][2] = np.nan

    call = _call(Scenario(["panda", "panda"], seed=91), edit, jit)
    with pytest.raises(NonFiniteError, match="q"):
        call()


@pytest.mark.parametrize("jit", [True, False], ids=["numba", "python"])
def test_nan_wrist_wrench_raises_non_finite_error_naming_it(jit: bool) -> None:
    def edit(m: Measurement) -> None:
        m.wrist_wrenches[0][4] = np.nan

    call = _call(Scenario(["panda", "panda"], seed=92), edit, jit)
    with pytest.raises(NonFiniteError, match=r"wrist_wrenches\[0\]"):
        call()


@pytest.mark.parametrize("jit", [True, False], ids=["numba", "python"])
def test_wrist_wrench_of_wrong_length_raises_shape_error(jit: bool) -> None:
    def edit(m: Measurement) -> None:
        m.wrist_wrenches[1] = np.zeros(5)

    call = _call(Scenario(["panda", "panda"], seed=93), edit, jit)
    with pytest.raises(ShapeError, match="wrist_wrenches"):
        call()


@pytest.mark.parametrize("jit", [True, False], ids=["numba", "python"])
def test_object_twist_of_wrong_length_raises_shape_error(jit: bool) -> None:
    def edit(m: Measurement) -> None:
        m.object_twist = np.zeros(5)

    call = _call(Scenario(["panda", "panda"], seed=94), edit, jit)
    with pytest.raises(ShapeError, match="twist"):
        call()


@pytest.mark.parametrize("jit", [True, False], ids=["numba", "python"])
def test_list_valued_wrenches_and_twist_give_the_same_torques(jit: bool) -> None:
    sc = Scenario(["panda", "panda"], seed=95)
    arrays = sc.controller(jit).compute(sc.meas())
    m = sc.meas()
    m.wrist_wrenches = [w.tolist() for w in m.wrist_wrenches]
    m.object_twist = m.object_twist.tolist()
    lists = sc.controller(jit).compute(m)
    for a, b in zip(arrays.tau, lists.tau):
        np.testing.assert_array_equal(a, b)


def test_compiled_diagnostics_are_each_ticks_own() -> None:
    sc = Scenario(["panda", "panda"], seed=96, ticks=2)
    ctl = sc.controller(True)
    first = ctl.compute(sc.meas(0))
    held = {k: v.copy() for k, v in first.diagnostics.items()}
    taus = [t.copy() for t in first.tau]
    second = ctl.compute(sc.meas(1))
    assert ctl.backend == "numba"
    for k, v in first.diagnostics.items():
        np.testing.assert_array_equal(v, held[k], err_msg=k)
    for t, t0 in zip(first.tau, taus):
        np.testing.assert_array_equal(t, t0)
    changed = [k for k in held if not np.array_equal(second.diagnostics[k], held[k])]
    assert len(changed) >= len(held) - 1, changed  # the second tick did write new values (elsewhere)
    assert math.isfinite(float(second.diagnostics["internal_force"][0]))


class _ListReference:
    """A user trajectory whose samples are plain lists (or, with ``drop``, a position one entry short)."""

    def __init__(self, base: Any, drop: bool = False) -> None:
        self.base = base
        self.drop = drop

    def sample(self, t: float) -> Reference:
        r = self.base.sample(t)
        pos = r.position[:2] if self.drop else r.position
        return Reference(pos.tolist(), r.rotation.tolist(), r.twist.tolist(), r.acceleration.tolist())


@pytest.mark.parametrize("jit", [True, False], ids=["numba", "python"])
def test_list_valued_reference_gives_the_same_torques(jit: bool) -> None:
    sc = Scenario(["panda", "panda"], seed=96)
    a = sc.controller(jit).compute(sc.meas())
    ctl = sc.controller(jit)
    ctl.trajectory = _ListReference(ctl.trajectory)
    b = ctl.compute(sc.meas())
    for x, y in zip(a.tau, b.tau):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("jit", [True, False], ids=["numba", "python"])
def test_reference_of_wrong_shape_raises_shape_error(jit: bool) -> None:
    sc = Scenario(["panda", "panda"], seed=97)
    ctl = sc.controller(jit)
    ctl.trajectory = _ListReference(ctl.trajectory, drop=True)
    with pytest.raises(ShapeError, match=r"trajectory.sample\(t\).position"):
        ctl.compute(sc.meas())


def test_warm_up_compiles_and_leaves_no_state_behind() -> None:
    """warm_up runs one compiled tick and resets the estimator: the next ticks equal an unwarmed twin's, bit for bit
    (the velocity-difference history starts at the first real tick in both)."""
    sc = Scenario(["panda", "panda"], seed=98, ticks=3)
    warm = sc.controller(True, estimator="velocity_difference")
    cold = sc.controller(True, estimator="velocity_difference")
    assert warm.warm_up() > 0.0
    for k in range(3):
        a, b = warm.compute(sc.meas(k)), cold.compute(sc.meas(k))
        assert max(_worst(a, b).values()) == 0.0
    assert sc.controller(False).warm_up() == 0.0  # the Python path has nothing to compile


@pytest.mark.parametrize(
    "kw",
    [
        {"internal_force_solver": _Subclass()},
        {"internal_force": np.linspace(-3.0, 3.0, 12)},
        {"internal_force": lambda t: np.full(12, 10.0 * t)},
    ],
    ids=["solver_subclass", "constant_internal_force", "internal_force_of_t"],
)
def test_two_phase_tick_matches_python(kw: dict[str, Any]) -> None:
    """An internal-force solver or an F_int input: compiled object level, the solver in Python, compiled EE level."""
    sc = Scenario(["panda", "panda"], seed=99, ticks=3)
    fast, _, outs = _run_pair(sc, 3, **kw)
    assert fast.kernel_layout.two_phase
    if "internal_force" in kw:  # F_int moves the grasp wrenches, not the object wrench
        plain = sc.controller(True).compute(sc.meas(2))
        assert np.abs(outs[-1].diagnostics["F_e_req"] - plain.diagnostics["F_e_req"]).max() > 1e-3


@pytest.mark.parametrize("kind", ["mic", "oic"])
def test_two_phase_tick_with_the_friction_qp_matches_python_in_closed_loop(kind: str) -> None:
    """MIC and OIC with the friction-cone QP (FrictionQPSolver, soft fingers, squeeze) through the friction demo's
    impact, compiled (two-phase) against the Python path: every recorded series agrees to 1e-8 relative (MIC's
    measured worst 1.2e-12 on the wrenches and 3.9e-10 on the grasp-constraint residual, a quantity near zero; the
    QP's active-set solve is exact, so round-off stays round-off)."""
    from mic_pin.apps.friction_demo import FrictionDemoSettings, friction_contacts, friction_task
    from mic_pin.internal_forces import FrictionQPSolver
    from mic_pin.scenarios import run_task

    settings = FrictionDemoSettings.fast()
    task = friction_task(settings)
    contacts = friction_contacts(settings)
    results = []
    for jit in (True, False):
        solver = FrictionQPSolver(contacts, squeeze=settings.squeeze, solver=settings.solver)
        est: dict[str, Any] = {"estimator": "velocity_difference"} if kind == "mic" else {}  # MIC: unfiltered (A.3)
        ctl: Any = task.make_controller(kind, internal_force_solver=solver, jit=jit, **est)
        assert ctl.backend == ("numba" if jit else "python"), ctl.backend_reason
        run = run_task(task, ctl, dt=settings.dt, integrator=settings.integrator, progress=False)  # type: ignore[arg-type]
        results.append(run.result)
    fast, ref = results
    assert float(np.abs(ref["contact_force"]).max()) > 10.0  # the run goes through the impact
    assert_runs_agree(fast, ref, 1e-8, floor=ABS_FLOOR)


# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kinds", "grasp_kinds", "posture", "tasks", "planar"),
    [
        (["panda"], None, True, None, False),
        (["panda", "panda"], None, True, None, False),
        (["ur5", "panda"], None, False, None, False),
        (["panda", "panda", "panda"], ["pivot", "rigid", "pivot"], True, None, False),
        (["panda", "panda", "panda"], ["pivot", "rigid", "compliant"], True, ["position", "full", "position"], False),
        (["panda", "panda"], ["rigid", "pivot"], True, ["planar", "planar_position"], True),
    ],
    ids=["one_panda", "two_pandas", "ur5_panda", "three_with_pivots", "position_arms", "planar"],
)
def test_kernel_layout_slots_are_disjoint_and_cover_the_buffers(
    kinds: list[str],
    grasp_kinds: list[GraspKind] | None,
    posture: bool,
    tasks: list[TaskSelection] | None,
    planar: bool,
) -> None:
    """Every buffer of the compiled tick is its named slots end to end (no gap, no overlap), and the integer table
    points at exactly those slots."""
    from controllers.mic_kernel import ARM_BASE, CF, WF, ArmIx, Ix
    from controllers.mic_layout import KernelLayout

    sc = Scenario(kinds, seed=3, grasp_kinds=grasp_kinds, tasks=tasks, planar=planar)
    extra: dict[str, Any] = {} if posture else {"posture": None}
    ctl = sc.controller(True, **extra)
    lay = ctl.kernel_layout
    assert isinstance(lay, KernelLayout) and ctl.backend == "numba"
    for buf in (lay.constants, lay.inputs, lay.output, lay.scratch):
        end = 0
        for name, sl in buf.slots.items():  # in buffer order: each slot starts where the previous one ends
            assert sl.step is None and sl.start == end and sl.stop >= sl.start, (buf.name, name, sl)
            end = sl.stop
        assert end == buf.size, buf.name
    assert lay.cf.shape == (lay.constants.size,)
    ci = lay.ci
    n, k = ctl.n, ctl.grasp_map.k
    rows = [len(s.rows6) for s in ctl.slots]
    orows = list(ctl.object_model.rows)
    mo = len(orows)
    assert ci.shape == (ARM_BASE + len(ArmIx) * n + mo + sum(rows),)  # (the object's and the arms' task rows last)
    assert ci[Ix.MO] == mo and list(ci[ci[Ix.ROWS_O] : ci[Ix.ROWS_O] + mo]) == orows
    assert lay.inputs["FILTER"].stop - lay.inputs["FILTER"].start == 2 + mo
    assert (ci[Ix.N], ci[Ix.K], ci[Ix.SIZE_OUT], ci[Ix.SIZE_W]) == (n, k, lay.output.size, lay.scratch.size)
    named = {"C_": lay.constants, "W_": lay.scratch}
    for ix in Ix:
        owner = named.get(ix.name[:2])
        if owner is not None:  # every constant and scratch index names one slot and holds its start
            assert ci[ix] == owner[ix.name[2:]].start, ix.name
    for fixed, buf, first_free in ((CF, lay.constants, "DAMP2"), (WF, lay.scratch, "R_EE")):
        for member in fixed:  # the kernel's compile-time offsets are the slots' starts
            assert member.value == buf[first_free if member.name == "END" else member.name].start, member.name
    out = lay.output
    assert [ci[Ix.O_E], ci[Ix.O_ED], ci[Ix.O_X], ci[Ix.O_F]] == [
        out[s].start for s in ("e", "e_dot", "xdd_cmd", "F_c_hat")
    ]
    assert ci[Ix.O_Q] == out["W_req0"].start and ci[Ix.O_FE] == out["F_e_req"].start
    assert out["internal_force"] == slice(ci[Ix.O_FE] + k, ci[Ix.O_FE] + k + 1)
    for i, s in enumerate(ctl.slots):
        row = ci[ARM_BASE + len(ArmIx) * i : ARM_BASE + len(ArmIx) * (i + 1)]
        assert (row[ArmIx.NQ], row[ArmIx.NV]) == (s.arm.nq, s.arm.nv)
        assert row[ArmIx.TAU] == out[f"tau{i}"].start and out[f"tau{i}"].stop - out[f"tau{i}"].start == s.arm.nv
        m = len(s.rows6)
        assert row[ArmIx.M] == m and list(ci[row[ArmIx.ROWS] : row[ArmIx.ROWS] + m]) == list(s.rows6)
        assert row[ArmIx.X] == out[f"ee_error_dot{i}"].start and out[f"ee_error{i}"].start == row[ArmIx.X] + m
        assert row[ArmIx.QF] == out[f"Q_f{i}"].start and out[f"Q_f{i}"].stop - row[ArmIx.QF] == m
        gain = lay.constants[f"GAIN{i}"]
        assert row[ArmIx.GAIN] == gain.start and gain.stop - gain.start == 3 * m * m
        post = lay.constants[f"POSTURE{i}"]
        assert row[ArmIx.POST] == post.start and post.stop - post.start == s.arm.nq + 2 * s.arm.nv
        assert bool(row[ArmIx.FLAGS] & 1) is s.redundant
        assert bool(row[ArmIx.FLAGS] & 2) is (s.redundant and posture)
        assert out[f"W_req{i}"] == slice(ci[Ix.O_Q] + 6 * i, ci[Ix.O_Q] + 6 * i + 6)
        x = lay.inputs  # the per-tick input: each field where the arm's row says, of the field's size
        sizes = {"W": 6, "HE": 16, "J": m * s.arm.nv, "C": s.arm.nv, "HI": s.arm.nv**2, "DJ": m, "Q": s.arm.nq}
        sizes["V"] = s.arm.nv
        cols = (ArmIx.X_W, ArmIx.X_HE, ArmIx.X_J, ArmIx.X_C, ArmIx.X_HI, ArmIx.X_DJ, ArmIx.X_Q, ArmIx.X_V)
        for col, (slot, size) in zip(cols, sizes.items()):
            assert row[col] == x[f"{slot}{i}"].start and x[f"{slot}{i}"].stop - row[col] == size, (slot, i)
    # the named slices MIC reads its results from are the layout's slots
    assert lay.tau_slices == [out[f"tau{i}"] for i in range(n)]
    named_out = {name for name, _ in lay.diag_slices + lay.extra_slices} | {f"tau{i}" for i in range(n)}
    assert named_out | {f"W_req{i}" for i in range(n)} == set(out.slots)


def test_kernel_layout_packs_the_snapshots() -> None:
    """cf holds each snapshot's array in its named slot (the kernel reads nothing else of the models)."""
    sc = Scenario(["ur5", "panda"], seed=4)
    ctl = sc.controller(True)
    lay = ctl.kernel_layout
    law, obj, frame = ctl.kernel_constants(), ctl.object_model.snapshot(), ctl.grasp_map.object_frame
    c = lay.constants
    np.testing.assert_array_equal(lay.cf[c["I_BODY"]], obj.inertia.reshape(-1))
    np.testing.assert_array_equal(lay.cf[c["F_O"]], obj.known_wrench)
    np.testing.assert_array_equal(lay.cf[c["MINV"]], law.Minv.reshape(-1))
    np.testing.assert_array_equal(lay.cf[c["OFF_R"]], law.offset_rotations.reshape(-1))
    assert frame.pinv is not None and frame.internal_masked is not None
    np.testing.assert_array_equal(lay.cf[c["PINV"]], frame.pinv.reshape(-1))
    np.testing.assert_array_equal(lay.cf[c["INTERNAL"]], frame.internal_masked.reshape(-1))
    np.testing.assert_array_equal(lay.cf[c["DAMP2"]], [a.damping2 for a in law.arms])
    q0, kp, kd = law.arms[1].posture or (None, None, None)
    np.testing.assert_array_equal(lay.cf[c["POSTURE1"]], np.concatenate([q0, kp, kd]))
    assert law.arms[0].posture is None  # the UR5 has no null space


def test_one_compiled_specialization_serves_every_number_of_arms(monkeypatch: pytest.MonkeyPatch) -> None:
    """The tick's arguments have the same types for 1, 2 and 3 arms (flat inputs, offsets in the integer table):
    numba compiles it once, whatever n."""
    monkeypatch.setenv("MIC_PIN_AOT", "0")  # (numba's just-in-time dispatcher counts its specializations)
    from controllers import mic_kernel

    if not hasattr(mic_kernel.mic_tick, "signatures"):
        pytest.skip("NUMBA_DISABLE_JIT=1: nothing is compiled")
    counts = []
    for kinds in (["panda"], ["panda", "panda"], ["ur5", "panda", "panda"]):
        sc = Scenario(kinds, seed=5)
        fast = sc.controller(True)
        fast.compute(sc.meas(0))
        counts.append(len(mic_kernel.mic_tick.signatures))
    # (counted from the first call on: other tests in this process may have compiled other argument layouts)
    assert counts[0] >= 1 and counts[1] == counts[0] and counts[2] == counts[0], counts


_CACHE_PROBE = """
import json, os
from controllers import jit_cache, mic_kernel
print(json.dumps([jit_cache.cache_dir(), mic_kernel.mic_tick._cache._cache_path]))
"""


@pytest.mark.parametrize("numba_dir", [None, "numba-own"])
def test_mic_pin_cache_dir_places_the_kernel_cache(tmp_path: Any, numba_dir: str | None) -> None:
    """MIC_PIN_CACHE_DIR puts the compiled tick's disk cache there (set before the kernels are defined, as in a fresh
    process); an explicit NUMBA_CACHE_DIR wins."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    env = {
        k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "MIC_PIN_CACHE_DIR", "NUMBA_DISABLE_JIT")
    }
    env["MIC_PIN_CACHE_DIR"] = str(tmp_path / "mic")
    if numba_dir is not None:
        env["NUMBA_CACHE_DIR"] = str(tmp_path / numba_dir)
    env["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).resolve().parents[1]), env.get("PYTHONPATH", "")])
    res = subprocess.run([sys.executable, "-c", _CACHE_PROBE], env=env, capture_output=True, text=True, check=True)
    where, cache_path = json.loads(res.stdout.strip().splitlines()[-1])
    expected = str(tmp_path / (numba_dir or "mic"))
    assert where == expected
    assert cache_path.startswith(expected + os.sep)
