"""The compiled OIC and per-arm impedance ticks (controllers.oic_kernel, controllers.impedance_kernel) against their
Python paths (the references): tick by tick at random drifting states, transactional, in closed loop through
run_task, the backend selection and its reasons, the errors, and the disk-cache guard.

The compiled ticks evaluate the same formulas as the Python paths in a different order (scalar loops instead of
BLAS products), so the two agree to round-off: each comparison is relative to the magnitude of the array compared
(``RTOL`` times its largest entry; an array all below ``ABS_FLOOR`` compares absolutely).
"""

from __future__ import annotations

import functools
import zlib
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from controllers import OIC, ImpedanceGains, PerArmImpedance, PostureTask, fast_path
from controllers.base import MinimumNormSolver
from mic_pin.core.arm import Arm
from mic_pin.core.control import ControlOutput, Measurement
from mic_pin.core.estimation import ContactForceOracle, VelocityDifferenceEstimator
from mic_pin.core.grasp import Grasp, GraspKind
from mic_pin.core.payload import Payload
from mic_pin.core.robots import Robot, load_robot
from mic_pin.core.trajectory import ExponentialApproach, Reference
from mic_pin.exceptions import ControllerError, NonFiniteError
from tests.run_compare import assert_runs_agree, assert_wall_task_runs_agree, no_fallback

RTOL = 1e-10
ABS_FLOOR = 1e-9
CLOSED_LOOP_RTOL = 1e-9
DT = 1e-3
GAINS = ImpedanceGains(
    M_des=np.diag([5.0, 5, 5, 0.5, 0.5, 0.5]),
    k_d=np.diag([200.0, 200, 200, 20, 20, 20]),
    k_p=np.diag([400.0, 400, 400, 40, 40, 40]),
)
PAYLOAD = Payload.box(1.5, [0.3, 0.2, 0.1])
KINDS = ("oic", "impedance")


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
    """n arms holding a box at random drifting states (fresh measurement copies on every call of ``meas``)."""

    def __init__(self, kinds: Sequence[str], seed: int, grasp_kinds: Sequence[GraspKind] | None = None) -> None:
        self.rng = np.random.default_rng(seed)
        rng = self.rng
        self.robots = _robots(tuple(kinds))
        n = len(self.robots)
        self.q_init = [r.q0 + 0.2 * rng.normal(size=r.nq) for r in self.robots]
        arms = [Arm(r) for r in self.robots]
        for a, q in zip(arms, self.q_init):
            a.update(q, np.zeros(a.nv))
        centre = np.mean([a.position for a in arms], axis=0)
        self.obj0 = pin.SE3(pin.exp3(0.3 * rng.normal(size=3)), centre)
        gk: list[GraspKind] = list(grasp_kinds) if grasp_kinds is not None else ["rigid"] * n
        self.grasps = [Grasp(i, self.obj0.actInv(a.pose), gk[i]) for i, a in enumerate(arms)]
        goal = pin.SE3(pin.exp3(np.array([0.1, -0.2, 0.3])), centre + np.array([0.1, -0.05, 0.05]))
        self.trajectory = ExponentialApproach(self.obj0, goal, 0.5)
        self.vs = [0.3 * rng.normal(size=r.nv) for r in self.robots]
        self.tw = 0.1 * rng.normal(size=6)

    def controller(self, kind: str, jit: bool, posture: bool = True, **kw: Any) -> Any:
        arms = [Arm(r, task=kw.pop("task", "full"), damping=1e-6) for r in self.robots]
        post = [PostureTask(q0=r.q0, kp=7.0, kd=1.5) for r in self.robots] if posture else None
        if kind == "impedance":
            return PerArmImpedance(arms, self.grasps, self.trajectory, GAINS, posture=post, jit=jit, **kw)
        return OIC(arms, PAYLOAD, self.grasps, self.trajectory, GAINS, posture=post, jit=jit, **kw)

    def meas(self, k: int) -> Measurement:
        g = np.random.default_rng(1000 + k)
        q = [q + k * DT * v + 1e-4 * g.normal(size=q.size) for q, v in zip(self.q_init, self.vs)]
        v = [v + 0.05 * g.normal(size=v.size) for v in self.vs]
        pose = self.obj0 * pin.exp6(pin.Motion(k * DT * self.tw + 1e-5 * g.normal(size=6)))
        return Measurement(
            0.2 + k * DT, q, v, pose, self.tw + 0.02 * g.normal(size=6), [5.0 * g.normal(size=6) for _ in q]
        )


def _worst(a: ControlOutput, b: ControlOutput) -> dict[str, float]:
    """Per key (torques as ``tau{i}``), max |a - b| / max(max |b|, ABS_FLOOR); same keys and shapes, all finite."""
    assert len(a.tau) == len(b.tau)
    assert set(a.diagnostics) == set(b.diagnostics)
    pairs = {f"tau{i}": (x, y) for i, (x, y) in enumerate(zip(a.tau, b.tau))}
    pairs.update({k: (a.diagnostics[k], b.diagnostics[k]) for k in b.diagnostics})
    out = {}
    for k, (x, y) in pairs.items():
        x, y = np.asarray(x), np.asarray(y)
        assert x.shape == y.shape, k
        assert np.all(np.isfinite(x)), k
        out[k] = float(np.abs(x - y).max()) / max(float(np.abs(y).max()) if y.size else 0.0, ABS_FLOOR)
    return out


def _run_pair(kind: str, sc: Scenario, ticks: int = 4, **kw: Any) -> tuple[Any, Any]:
    fast = sc.controller(kind, True, **dict(kw))
    ref = sc.controller(kind, False, **dict(kw))
    assert fast.backend == "numba" and fast.backend_reason is None, fast.backend_reason
    assert ref.backend == "python" and ref.backend_reason == "jit=False"
    no_fallback(fast)
    for k in range(ticks):
        worst = _worst(fast.compute(sc.meas(k)), ref.compute(sc.meas(k)))
        bad = {key: v for key, v in worst.items() if v > RTOL}
        assert not bad, (k, bad)
    assert fast.backend == "numba"
    return fast, ref


# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("n", [1, 2, 3])
def test_compiled_tick_matches_python_n_pandas(kind: str, n: int) -> None:
    _run_pair(kind, Scenario(["panda"] * n, seed=10 + n))


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("posture", [True, False], ids=["posture", "no_posture"])
def test_compiled_tick_matches_python_ur5_and_panda(kind: str, posture: bool) -> None:
    _run_pair(kind, Scenario(["ur5", "panda"], seed=21), posture=posture)


def test_compiled_oic_matches_python_with_pivot_grasps_and_no_diagnostics() -> None:
    sc = Scenario(["panda", "panda", "panda"], seed=22, grasp_kinds=["pivot", "rigid", "pivot"])
    _run_pair("oic", sc)
    fast, _ = _run_pair("oic", sc, diagnostics=False)
    assert "F_e_req" not in fast.compute(sc.meas(5)).diagnostics


@pytest.mark.parametrize("estimator", ["commanded", "desired", "velocity_difference", "pose_difference"])
def test_compiled_oic_matches_python_estimator_histories(estimator: str) -> None:
    _run_pair("oic", Scenario(["panda", "panda"], seed=23), ticks=6, estimator=estimator)


def test_compiled_oic_matches_python_with_a_filtered_estimate() -> None:
    sc = Scenario(["panda", "panda"], seed=24)
    fast, ref = _run_pair("oic", sc, ticks=6, estimator=VelocityDifferenceEstimator(filter_time_constant=0.005))
    np.testing.assert_allclose(fast.estimator.filtered, ref.estimator.filtered, rtol=RTOL, atol=1e-12)


def test_compiled_impedance_matches_python_without_wrist_force() -> None:
    _run_pair("impedance", Scenario(["panda", "panda"], seed=25), use_wrist_force=False)


@pytest.mark.parametrize("huge", [1e300, -1e308, 1.7e308])
def test_compiled_impedance_defers_an_overflow_to_the_python_path(huge: float) -> None:
    """A wrist wrench near the float range overflows somewhere in the law, where depends on the operations' order:
    the compiled tick hands a non-finite output from finite inputs to the Python path, so both accept (finite
    torques) or both raise ControllerError (the long fuzz run found four such wrenches before)."""
    sc = Scenario(["panda", "panda"], seed=27)
    outcomes: list[Any] = []
    for jit in (True, False):
        ctl = sc.controller("impedance", jit)
        m = sc.meas(0)
        m.wrist_wrenches[0][4] = huge
        try:
            out = ctl.compute(m)
        except ControllerError:
            outcomes.append("ControllerError")
            continue
        assert all(np.all(np.isfinite(t)) for t in out.tau)
        outcomes.append([t.copy() for t in out.tau])
    if isinstance(outcomes[1], str):
        assert outcomes[0] == outcomes[1]
    else:
        assert not isinstance(outcomes[0], str)
        for a, b in zip(outcomes[0], outcomes[1]):
            np.testing.assert_allclose(a, b, rtol=1e-9)  # (the Python path's own where the kernel overflowed)


@pytest.mark.parametrize("apparent_inertia", ["bounded", "desired"])
def test_compiled_impedance_matches_python_bounded_and_desired(apparent_inertia: str) -> None:
    """Both apparent-inertia laws compile; on these arms the bound is active (each arm heavier than M_d in some
    direction), so the compiled bound (its eigen-decomposition of M_d^-1/2 Lambda M_d^-1/2) is what is compared."""
    sc = Scenario(["panda", "ur5", "panda"], seed=26)
    fast, ref = _run_pair("impedance", sc, ticks=5, apparent_inertia=apparent_inertia)
    active = [ref._apparent_inverse(i) is not None for i in range(3)]
    assert all(active) if apparent_inertia == "bounded" else not any(active)
    if apparent_inertia == "bounded":  # and the bound changes the torque: the laws differ on the same tick
        other = sc.controller("impedance", True, apparent_inertia="desired")
        a, b = fast.compute(sc.meas(9)), other.compute(sc.meas(9))
        assert max(float(np.abs(x - y).max()) for x, y in zip(a.tau, b.tau)) > 1e-3


# ---------------------------------------------------------------------------------------------------------------
class _Spiky:
    """A trajectory with a NaN acceleration at the times in ``bad`` (an error the checker cannot see)."""

    def __init__(self, base: Any) -> None:
        self.base = base
        self.bad: set[float] = set()

    def sample(self, t: float) -> Reference:
        r = self.base.sample(t)
        return Reference(r.position, r.rotation, r.twist, np.full(6, np.nan)) if t in self.bad else r


@pytest.mark.parametrize("kind", KINDS)
def test_a_rejected_compiled_tick_changes_no_state(kind: str) -> None:
    """A tick that raises ControllerError (a NaN reference) leaves the controller as it was: the later ticks equal
    those of a twin that never saw it, bit for bit (estimator histories, filter and clock included)."""
    sc = Scenario(["panda", "panda"], seed=31)
    kw: dict[str, Any] = {} if kind == "impedance" else {"estimator": VelocityDifferenceEstimator(0.005)}
    a = sc.controller(kind, True, **dict(kw))
    b = sc.controller(kind, True, **dict(kw))
    spiky = _Spiky(sc.trajectory)
    a.trajectory = spiky
    bad = sc.meas(2)
    spiky.bad.add(bad.t)
    for k in range(2):
        a.compute(sc.meas(k))
        b.compute(sc.meas(k))
    with pytest.raises(ControllerError, match="not finite"):
        a.compute(bad)
    for k in range(3, 6):
        x, y = a.compute(sc.meas(k)), b.compute(sc.meas(k))
        assert all(np.array_equal(p, q) for p, q in zip(x.tau, y.tau))
        assert all(np.array_equal(x.diagnostics[key], y.diagnostics[key]) for key in y.diagnostics)


@pytest.mark.parametrize("jit", [True, False], ids=["numba", "python"])
@pytest.mark.parametrize("kind", KINDS)
def test_nan_joint_velocity_raises_non_finite_error(kind: str, jit: bool) -> None:
    sc = Scenario(["panda", "panda"], seed=32)
    m = sc.meas(0)
    m.v[1][3] = np.nan
    with pytest.raises(NonFiniteError):
        sc.controller(kind, jit).compute(m)


@pytest.mark.parametrize("jit", [True, False], ids=["numba", "python"])
@pytest.mark.parametrize("kind", KINDS)
def test_nan_object_twist_raises_non_finite_error(kind: str, jit: bool) -> None:
    """Per-arm impedance never reads the object state, yet rejects a non-finite one alike on both paths."""
    sc = Scenario(["panda", "panda"], seed=33)
    m = sc.meas(0)
    m.object_twist = np.array([0.0, 0.0, np.inf, 0.0, 0.0, 0.0])
    with pytest.raises(NonFiniteError):
        sc.controller(kind, jit).compute(m)


# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("contact", [False, True], ids=["demo_task", "wall_contact"])
def test_closed_loop_runs_agree(kind: str, contact: bool) -> None:
    """run_task with make_controller's defaults, compiled against the Python path: every recorded series within
    CLOSED_LOOP_RTOL of its magnitude (:func:`tests.run_compare.assert_wall_task_runs_agree`: the demo's task, or the
    box pushed into the wall)."""
    assert_wall_task_runs_agree(kind, contact, CLOSED_LOOP_RTOL)


# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
def test_backend_python_when_jit_false_or_env(kind: str, monkeypatch: pytest.MonkeyPatch) -> None:
    sc = Scenario(["panda", "panda"], seed=41)
    ctl = sc.controller(kind, False)
    assert (ctl.backend, ctl.backend_reason, ctl.kernel_layout) == ("python", "jit=False", None)
    monkeypatch.setenv("MIC_PIN_JIT", "0")
    ctl = sc.controller(kind, True)
    assert (ctl.backend, ctl.backend_reason) == ("python", "MIC_PIN_JIT=0")


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"estimator": ContactForceOracle(lambda m: np.zeros(6))}, "estimator"),
    ],
    ids=["oracle_estimator"],
)
def test_backend_python_for_oic_layouts_the_kernel_does_not_cover(kw: dict[str, Any], match: str) -> None:
    ctl = Scenario(["panda", "panda"], seed=43).controller("oic", True, **kw)
    assert ctl.backend == "python" and match in ctl.backend_reason


def test_compiled_oic_matches_python_with_task_weights() -> None:
    """OIC's distribution by the weighted G# (18): the compiled tick's constant object-frame map."""
    fast, _ = _run_pair(
        "oic", Scenario(["panda", "panda"], seed=46), diagnostics=True, weights=np.linspace(1.0, 4.0, 12)
    )
    assert fast.backend == "numba"


@pytest.mark.parametrize("kind", KINDS)
def test_compiled_tick_matches_python_with_compliant_grasps(kind: str) -> None:
    """A compliant grasp (its EE at a rest offset from the grasp point) beside a rigid one: OIC moves its Q_f to
    the EE origin as the Python path does; per-arm impedance follows the grasp's EE offset."""
    sc = Scenario(["panda", "panda"], seed=44)
    g = sc.grasps[0]
    sc.grasps[0] = Grasp(
        0,
        g.placement,
        "compliant",
        stiffness=np.full(6, 1e4),
        damping=np.full(6, 10.0),
        free_length=np.array([0.02, 0.0, -0.01]),
    )
    kw: dict[str, Any] = {"diagnostics": True} if kind == "oic" else {}
    fast, _ = _run_pair(kind, sc, **kw)
    if kind == "oic":  # the shift is exercised: moving arm 0's wrench to its EE origin changes its moment
        m = sc.meas(4)
        out = fast.compute(m)
        gm = fast.grasp_map.update(m.object_pose)
        f = gm.from_components(out.diagnostics["F_e_req"])[0, :3]
        r_ee = fast.arms[0].position - m.object_pose.translation
        assert np.linalg.norm(np.cross(gm.levers[0] - r_ee, f)) > 1e-3


def test_replacing_the_oic_solver_switches_the_tick() -> None:
    """A solver other than the minimum-norm one set after construction moves OIC to the two-phase compiled tick,
    and back to the one-kernel tick; both agree with the Python path."""
    sc = Scenario(["panda", "panda"], seed=45)
    ctl = sc.controller("oic", True, diagnostics=True)
    ref = sc.controller("oic", False, diagnostics=True)

    class Other(MinimumNormSolver):
        pass

    ctl.internal_force_solver = Other()
    ref.internal_force_solver = Other()
    worst = _worst(ctl.compute(sc.meas(0)), ref.compute(sc.meas(0)))
    assert ctl.backend == "numba" and ctl.kernel_layout.two_phase and max(worst.values()) <= RTOL
    ctl.internal_force_solver = MinimumNormSolver()
    ref.internal_force_solver = MinimumNormSolver()
    worst = _worst(ctl.compute(sc.meas(1)), ref.compute(sc.meas(1)))
    assert ctl.backend == "numba" and not ctl.kernel_layout.two_phase and max(worst.values()) <= RTOL


@pytest.mark.parametrize(
    "kw",
    [{"internal_force": np.linspace(-3.0, 3.0, 12)}, {"internal_force": lambda t: np.full(12, 10.0 * t)}],
    ids=["constant_internal_force", "internal_force_of_t"],
)
def test_two_phase_oic_matches_python(kw: dict[str, Any]) -> None:
    """An F_int input: MIC's compiled object level, the solver in Python, OIC's compiled EE level; F_int moves
    the grasp wrenches (so the test would see it ignored)."""
    sc = Scenario(["panda", "panda"], seed=47)
    fast, _ = _run_pair("oic", sc, diagnostics=True, **kw)
    assert fast.kernel_layout.two_phase
    plain = sc.controller("oic", True, diagnostics=True).compute(sc.meas(4))
    assert np.abs(fast.compute(sc.meas(4)).diagnostics["F_e_req"] - plain.diagnostics["F_e_req"]).max() > 1e-3


def test_recorded_source_hashes_match_the_mic_kernel_files() -> None:
    """The kernels compile in MIC's compiled phases: their disk cache is on only while the recorded hashes are the
    files' (controllers.derived_kernels); an edit of those files must come with an update of both records."""
    from controllers import impedance_kernel, oic_kernel
    from controllers.derived_kernels import current_hashes

    now = current_hashes()
    assert oic_kernel.SOURCES_SHA256 == now, f"update controllers/oic_kernel.py's SOURCES_SHA256 to {now}"
    assert impedance_kernel.SOURCES_SHA256 == now, f"update controllers/impedance_kernel.py's SOURCES_SHA256 to {now}"
    if hasattr(oic_kernel.oic_tick, "_cache"):  # (not under NUMBA_DISABLE_JIT=1)
        assert type(oic_kernel.oic_tick._cache).__name__ != "NullCache"  # cached on disk


class _Transposed:
    """The same trajectory with each sample's rotation a Fortran-ordered array (a transpose of a transpose)."""

    def __init__(self, base: Any) -> None:
        self.base = base

    def sample(self, t: float) -> Reference:
        r = self.base.sample(t)
        return Reference(r.position, np.asfortranarray(r.rotation), r.twist, r.acceleration)


@pytest.mark.parametrize("kind", KINDS)
def test_one_compiled_specialization_whatever_the_reference_layout_and_n(
    kind: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """1, 2 and 3 arms, and a Fortran-ordered reference rotation, reach the same compiled specialization."""
    monkeypatch.setenv("MIC_PIN_AOT", "0")  # (numba's just-in-time dispatcher counts its specializations)
    from controllers import impedance_kernel, oic_kernel

    fn = oic_kernel.oic_tick if kind == "oic" else impedance_kernel.impedance_tick
    if not hasattr(fn, "signatures"):
        pytest.skip("NUMBA_DISABLE_JIT=1: nothing is compiled")
    for kinds in (["panda"], ["panda", "panda"], ["ur5", "panda", "panda"]):
        sc = Scenario(kinds, seed=5)
        fast, ref = sc.controller(kind, True), sc.controller(kind, False)
        fast.trajectory = _Transposed(sc.trajectory)
        worst = _worst(fast.compute(sc.meas(0)), ref.compute(sc.meas(0)))
        assert max(worst.values()) <= RTOL
    assert len(fn.signatures) == 1


@pytest.mark.parametrize("kind", KINDS)
def test_warm_up_compiles_and_leaves_no_state(kind: str) -> None:
    """warm_up runs one compiled tick and resets: the next tick equals a fresh twin's; 0.0 on the Python path."""
    sc = Scenario(["panda", "panda"], seed=51)
    a, b = sc.controller(kind, True), sc.controller(kind, True)
    assert a.warm_up() > 0.0
    assert sc.controller(kind, False).warm_up() == 0.0
    x, y = a.compute(sc.meas(0)), b.compute(sc.meas(0))
    assert all(np.array_equal(p, q) for p, q in zip(x.tau, y.tau))


@pytest.mark.parametrize("kind", ["mic", "oic"])
def test_closed_loop_runs_agree_with_compliant_grasps(kind: str) -> None:
    """The shipped compliant-wrist task (two Pandas on a box by RCC wrists, pushed into a wall; its first 0.6 s,
    the impact included) under make_controller's defaults: compiled against the Python path, every recorded series
    within CLOSED_LOOP_RTOL of its magnitude (measured worst 3e-13 for MIC, 1.3e-12 for OIC)."""
    from mic_pin.scenarios import compliant_wrist_wall_task, run_task

    task = compliant_wrist_wall_task()
    runs = []
    for jit in (True, False):
        ctl: Any = task.make_controller(kind, jit=jit)
        assert ctl.backend == ("numba" if jit else "python"), ctl.backend_reason
        runs.append(run_task(task, ctl, duration=0.6).result)
    a, b = runs
    assert np.abs(b["contact_force"]).max() > 10.0  # it does hit the wall
    assert_runs_agree(a, b, CLOSED_LOOP_RTOL)


@pytest.mark.parametrize("n", [0, 1, 3])
def test_slicer_returns_one_view_per_slice_for_any_count(n: int) -> None:
    """fast_path.slicer: a tuple of views (an itemgetter alone would return a bare array for one slice)."""
    out = np.arange(12.0)
    slices = [slice(4 * i, 4 * i + 3) for i in range(n)]
    views = fast_path.slicer(slices)(out)
    assert type(views) is tuple and len(views) == n
    for v, s in zip(views, slices):
        np.testing.assert_array_equal(v, out[s])
        assert np.shares_memory(v, out)


@pytest.mark.parametrize("kind", KINDS)
def test_compiled_outputs_are_each_ticks_own(kind: str) -> None:
    """The torques and diagnostics of one tick keep their values through the next tick (and are a dict in the
    layout's order, the same keys as the Python path's)."""
    sc = Scenario(["panda", "panda"], seed=97)
    ctl = sc.controller(kind, True)
    assert ctl.backend == "numba"
    first = ctl.compute(sc.meas(0))
    held = {k: v.copy() for k, v in first.diagnostics.items()}
    taus = [t.copy() for t in first.tau]
    second = ctl.compute(sc.meas(1))
    for k, v in first.diagnostics.items():
        np.testing.assert_array_equal(v, held[k], err_msg=k)
    for t, t0 in zip(first.tau, taus):
        np.testing.assert_array_equal(t, t0)
    assert not any(np.array_equal(a, b) for a, b in zip(second.tau, taus))  # the second tick wrote new torques
    assert list(first.diagnostics) == [name for name, _ in ctl._diag_slices]
    assert set(first.diagnostics) == set(sc.controller(kind, False).compute(sc.meas(0)).diagnostics)


@pytest.mark.parametrize("kind", ["random", "repeated", "diagonal", "graded"])
def test_the_kernels_jacobi_eigendecomposition_matches_lapack(kind: str) -> None:
    from controllers.impedance_kernel import sym_eig

    rng = np.random.default_rng(zlib.crc32(kind.encode()))
    for _ in range(200):
        m = int(rng.integers(1, 7))
        if kind == "random":
            B = rng.normal(size=(m, m))
            A = B + B.T
        elif kind == "repeated":  # two distinct eigenvalues, each repeated: any basis of an eigenspace will do
            Q, _ = np.linalg.qr(rng.normal(size=(m, m)))
            A = (Q * rng.choice([0.5, 2.0], size=m)) @ Q.T
            A = 0.5 * (A + A.T)
        elif kind == "diagonal":
            A = np.diag(rng.normal(size=m))
        else:  # positive definite over six decades, as M_d^-1/2 Lambda M_d^-1/2
            B = rng.normal(size=(m, m)) * 10.0 ** rng.uniform(-3.0, 3.0, size=m)
            A = B @ B.T
        S, V = A.copy(), np.empty((m, m))
        sym_eig(S, V)
        s, norm = np.diag(S), float(np.linalg.norm(A))
        np.testing.assert_allclose(np.sort(s), np.linalg.eigvalsh(A), rtol=0, atol=1e-14 * norm)
        np.testing.assert_allclose((V * s) @ V.T, A, rtol=0, atol=1e-14 * norm)
        np.testing.assert_allclose(V.T @ V, np.eye(m), rtol=0, atol=1e-14)
