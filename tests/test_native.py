"""The native arm update (controllers.native, controllers._arm_batch) against the Python one, bit for bit.

The module is optional (built with ``MIC_PIN_NATIVE=1`` at install); where it is not built its tests skip, unless
``MIC_PIN_NATIVE_REQUIRED=1`` (CI) makes that a failure. The deferred arm (``Arm.defer_update``) and the loader's
reasons are tested whether it is built or not.
"""

from __future__ import annotations

import zlib
from typing import Any, cast, get_args

import numpy as np
import pinocchio as pin
import pytest

from controllers import native
from controllers.native import ArmPacker
from mic_pin.core.arm import TASK_ROWS, Arm, TaskSelection
from mic_pin.core.robots import ROBOTS, load_robot
from mic_pin.scenarios.wall_tasks import two_panda_wall_task
from tests.native_helpers import assert_built_where_required, check_loader_reasons, native_module

MODULE, WHY, needs_native = native_module("controllers._arm_batch", "the native arm update")


def test_the_native_module_loads_where_ci_requires_it() -> None:
    assert_built_where_required(MODULE, WHY)


class _Slot:
    def __init__(self, arm: Arm) -> None:
        self.arm = arm


class _Inputs:
    """A layout like KernelLayout.inputs: W{i}, then per arm HE, J, C, HI, DJ, Q, V, then FILTER."""

    def __init__(self, arms: list[Arm]) -> None:
        self.slots: dict[str, slice] = {}
        pos = 0
        for i in range(len(arms)):
            self.slots[f"W{i}"], pos = slice(pos, pos + 6), pos + 6
        for i, a in enumerate(arms):
            for name, k in zip(native.FIELDS, (16, a.m * a.nv, a.nv, a.nv * a.nv, a.m, a.nq, a.nv)):
                self.slots[f"{name}{i}"], pos = slice(pos, pos + k), pos + k
        self.slots["FILTER"] = slice(pos, pos + 8)
        self.size = pos + 8

    def __getitem__(self, name: str) -> slice:
        return self.slots[name]


class _CM:
    """The fields of a CheckedMeasurement that ArmPacker.pack reads."""

    def __init__(self, q: list[np.ndarray], v: list[np.ndarray], w: list[np.ndarray]) -> None:
        self.q, self.v, self.wrist_wrenches = q, v, w


def _catalogue_arms() -> list[Arm]:
    arms = []
    for name in ROBOTS:
        robot = load_robot(name, with_geometry=False)
        arms += [Arm(robot, task) for task in get_args(TaskSelection) if robot.nv >= len(TASK_ROWS[task])]
    return arms


def _random_state(arm: Arm, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = arm.model.lowerPositionLimit.copy(), arm.model.upperPositionLimit.copy()
    lo[~np.isfinite(lo)], hi[~np.isfinite(hi)] = -np.pi, np.pi
    return pin.normalize(arm.model, lo + (hi - lo) * rng.uniform(size=arm.nq)), rng.normal(size=arm.nv)


@needs_native
def test_packed_fields_equal_the_python_update_for_every_robot_and_task() -> None:
    arms = _catalogue_arms()
    twins = [Arm(a.robot, a.task) for a in arms]
    inputs = _Inputs(arms)
    x_nat, x_py = np.full(inputs.size, np.nan), np.full(inputs.size, np.nan)
    nat = ArmPacker([_Slot(a) for a in arms], inputs, x_nat)
    py = ArmPacker([_Slot(a) for a in twins], inputs, x_py, native=False)
    assert (nat.backend, py.backend, py.reason) == ("native", "python", "native=False")
    rng = np.random.default_rng(zlib.crc32(b"catalogue"))
    for _ in range(20):
        qs, vs = zip(*(_random_state(a, rng) for a in arms))
        ws = [rng.normal(size=6) for _ in arms]
        nat.pack(cast(Any, _CM(list(qs), list(vs), ws)))
        py.pack(cast(Any, _CM(list(qs), list(vs), ws)))
        main = slice(0, inputs["FILTER"].start)
        np.testing.assert_array_equal(x_nat[main], x_py[main])  # bit for bit, every field of every arm
    # the deferred arms, read afterwards, are the Python ones
    for a, b in zip(arms, twins):
        np.testing.assert_array_equal(a.J, b.J)
        np.testing.assert_array_equal(a.H, b.H)
        np.testing.assert_array_equal(a.Lambda, b.Lambda)
        assert a.pose == b.pose


def _pair(kind: str, monkeypatch: pytest.MonkeyPatch, **kw: Any) -> tuple[Any, tuple[Any, Any]]:
    task = two_panda_wall_task()
    ctl: Any = task.make_controller(kind, **kw)
    monkeypatch.setenv("MIC_PIN_NATIVE", "0")
    ref: Any = task.make_controller(kind, **kw)
    monkeypatch.delenv("MIC_PIN_NATIVE")
    assert ctl.backend == ref.backend == "numba"
    assert (ctl.arm_update, ref.arm_update, ref.arm_update_reason) == ("native", "python", "MIC_PIN_NATIVE=0")
    return task, (ctl, ref)


@needs_native
@pytest.mark.parametrize("kind", ["mic", "oic", "impedance"])
def test_controllers_on_the_native_update_equal_the_python_update_over_a_run(
    kind: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    from mic_pin.scenarios import run_task

    task, (ctl, ref) = _pair(kind, monkeypatch)
    a = run_task(task, ctl, duration=0.05)
    b = run_task(task, ref, duration=0.05)
    assert a.result.series.keys() == b.result.series.keys()
    for name, series in a.result.series.items():
        np.testing.assert_array_equal(series, b.result.series[name], err_msg=name)


@needs_native
def test_a_reader_of_the_arms_between_ticks_sees_the_ticks_state(monkeypatch: pytest.MonkeyPatch) -> None:
    task, (ctl, ref) = _pair("mic", monkeypatch)
    from mic_pin.scenarios import run_task

    seen: list[np.ndarray] = []

    class Reader:
        """Reads arm 0's Jacobian after each tick, as a torque-limited solver or a user's diagnostics would."""

        def __init__(self, inner: Any) -> None:
            self.inner = inner

        def __getattr__(self, name: str) -> Any:
            return getattr(self.inner, name)

        def compute(self, m: Any) -> Any:
            out = self.inner.compute(m)
            seen.append(self.inner.arms[0].J.copy())
            return out

    run_task(task, Reader(ctl), duration=0.01)
    n = len(seen)
    seen_native, seen[:] = list(seen), []
    run_task(task, Reader(ref), duration=0.01)
    assert n == len(seen) > 5
    for a, b in zip(seen_native, seen):
        np.testing.assert_array_equal(a, b)


def test_defer_update_computes_on_first_read_and_equals_update() -> None:
    robot = load_robot("panda", with_geometry=False)
    a, b = Arm(robot), Arm(robot)
    rng = np.random.default_rng(zlib.crc32(b"defer"))
    q, v = _random_state(a, rng)
    a.defer_update(q, v)
    assert "J" not in a.__dict__ and "data" not in a.__dict__  # nothing computed yet
    b.update(q, v)
    np.testing.assert_array_equal(a.Hinv, b.Hinv)  # the first read runs the update
    assert "J" in a.__dict__ and a.deferred is None
    np.testing.assert_array_equal(a.J, b.J)
    np.testing.assert_array_equal(a.data.M, b.data.M)
    np.testing.assert_array_equal(a.q, q)
    assert a.q is not q  # update's own copy


def test_update_after_defer_update_replaces_the_deferred_state() -> None:
    robot = load_robot("ur5", with_geometry=False)
    a, b = Arm(robot), Arm(robot)
    rng = np.random.default_rng(zlib.crc32(b"replace"))
    (q1, v1), (q2, v2) = _random_state(a, rng), _random_state(a, rng)
    a.defer_update(q1, v1)
    a.defer_update(q1 + 0.1, v1)  # a second deferral replaces the first
    a.update(q2, v2)
    b.update(q2, v2)
    np.testing.assert_array_equal(a.J, b.J)
    np.testing.assert_array_equal(a.C, b.C)
    assert a.pose == b.pose


def test_a_missing_attribute_of_a_deferred_arm_is_still_an_attribute_error() -> None:
    a = Arm(load_robot("panda", with_geometry=False))
    a.defer_update(a.robot.q0, np.zeros(a.nv))
    with pytest.raises(AttributeError, match="no attribute 'Jacobian'"):
        getattr(a, "Jacobian")  # noqa: B009
    assert a.deferred is not None  # (that read computed nothing)


def test_loader_reasons(monkeypatch: pytest.MonkeyPatch) -> None:
    check_loader_reasons(monkeypatch, "controllers._arm_batch", lambda: native.load()[1])


def test_packer_without_the_module_falls_back_to_the_python_update(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MIC_PIN_NATIVE", "0")
    arm = Arm(load_robot("panda", with_geometry=False))
    inputs = _Inputs([arm])
    x = np.zeros(inputs.size)
    p = ArmPacker([_Slot(arm)], inputs, x)
    assert (p.backend, p.reason) == ("python", "MIC_PIN_NATIVE=0")
    w = np.arange(6.0)
    p.pack(cast(Any, _CM([arm.robot.q0], [np.zeros(arm.nv)], [w])))
    np.testing.assert_array_equal(x[inputs["W0"]], w)
    np.testing.assert_array_equal(x[inputs["J0"]], arm.J.ravel())


def _measurement(task: Any, t: float) -> Any:
    from mic_pin.core.control import Measurement

    st = task.initial_state
    rng = np.random.default_rng(zlib.crc32(b"measurement"))
    return Measurement(
        t=t,
        q=[np.array(q, dtype=float) for q in st.q],
        v=[0.1 * rng.normal(size=len(v)) for v in st.v],
        object_pose=st.object_pose,
        object_twist=0.05 * rng.normal(size=6),
        wrist_wrenches=[rng.normal(size=6) for _ in st.q],
    )


def _bad_rotation(m: Any) -> None:
    R = m.object_pose.rotation.copy()
    R[0] *= 1.001  # a row 0.1 % too long
    m.object_pose = pin.SE3(R, m.object_pose.translation)


def _nan_rotation(m: Any) -> None:
    R = m.object_pose.rotation.copy()
    R[1, 1] = np.nan
    m.object_pose = pin.SE3(R, m.object_pose.translation)


#: measurements off the plain case: each is checked by the full contract (which converts or raises) on both updates
_OFF_PLAIN = {
    "q as lists": lambda m: setattr(m, "q", [list(q) for q in m.q]),
    "v as a tuple of float32": lambda m: setattr(m, "v", tuple(v.astype(np.float32) for v in m.v)),
    "strided wrench": lambda m: setattr(m, "wrist_wrenches", [np.repeat(w, 2)[::2] for w in m.wrist_wrenches]),
    "wrench of 5": lambda m: setattr(m, "wrist_wrenches", [m.wrist_wrenches[0][:5], m.wrist_wrenches[1]]),
    "one arm too few": lambda m: setattr(m, "q", m.q[:1]),
    "q too long": lambda m: setattr(m, "q", [np.append(m.q[0], 0.0), m.q[1]]),
    "rotation off": _bad_rotation,
    "rotation NaN": _nan_rotation,
    "NaN velocity": lambda m: m.v[1].__setitem__(2, np.nan),
    "integer time": lambda m: setattr(m, "t", 1),
    "twist as a list": lambda m: setattr(m, "object_twist", list(m.object_twist)),
}


@needs_native
@pytest.mark.parametrize("kind", ["mic", "oic", "impedance"])
@pytest.mark.parametrize("case", sorted(_OFF_PLAIN))
def test_off_plain_measurements_give_what_the_python_update_gives(
    kind: str, case: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    task, (ctl, ref) = _pair(kind, monkeypatch)
    results = []
    for c in (ctl, ref):
        c.compute(_measurement(task, 0.0))  # an accepted tick first: the plain case needs one
        m = _measurement(task, 1e-3)
        _OFF_PLAIN[case](m)
        try:
            out = c.compute(m)
        except Exception as e:  # (compared below)
            results.append((type(e), str(e)))
            assert c.checker.last_time == 0.0  # a rejected tick changes no state
        else:
            results.append(out)
    a, b = results
    if isinstance(a, tuple):
        assert a == b
        return
    for ta, tb in zip(a.tau, b.tau):
        np.testing.assert_array_equal(ta, tb)
    for name, value in a.diagnostics.items():
        np.testing.assert_array_equal(value, b.diagnostics[name], err_msg=name)


@needs_native
def test_the_plain_case_is_checked_natively() -> None:
    task = two_panda_wall_task()
    ctl: Any = task.make_controller("mic")
    ctl.compute(_measurement(task, 0.0))
    m = _measurement(task, 1e-3)
    cm = ctl.checker.check_plain(m)
    assert cm is not None and cm.q is m.q  # passed through: the native call checks them
    assert ctl.arm_packer.check_and_pack(ctl.checker, m).q is m.q
    m.q = [list(q) for q in m.q]
    assert ctl.arm_packer.check_and_pack(ctl.checker, m).q is not m.q  # converted by the full check


@needs_native
def test_an_arm_deferred_over_several_ticks_reads_the_last_ticks_state() -> None:
    arms = [Arm(load_robot("panda", with_geometry=False)), Arm(load_robot("kinova", with_geometry=False))]
    inputs = _Inputs(arms)
    x = np.zeros(inputs.size)
    packer = ArmPacker([_Slot(a) for a in arms], inputs, x)
    rng = np.random.default_rng(zlib.crc32(b"several"))
    for _ in range(3):  # nobody reads in between: the arms stay deferred to the packer's views of x
        qs, vs = zip(*(_random_state(a, rng) for a in arms))
        packer.pack(cast(Any, _CM(list(qs), list(vs), [np.zeros(6), np.zeros(6)])))
        assert all(a.deferred is not None for a in arms)
    for a, q, v in zip(arms, qs, vs):
        twin = Arm(a.robot, a.task)
        twin.update(q, v)
        np.testing.assert_array_equal(a.J, twin.J)
        np.testing.assert_array_equal(a.v, v)
