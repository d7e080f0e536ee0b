"""controllers.aot / controllers.aot_build: the ahead-of-time ticks against numba's just-in-time ones.

The two builds compile the same source with the same options: every tick's output must be the same bit for bit,
tick by tick on every layout the kernels cover and in closed loop through the simulator. Then the selection rules
(``MIC_PIN_AOT=0``, numba's checking modes, a build for other sources, the strict argument check).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from controllers import OIC, PerArmImpedance, PostureTask, aot, aot_build
from mic_pin import aot as aot_core
from mic_pin.core.arm import Arm
from mic_pin.core.control import ControlOutput
from mic_pin.sim import aot_build as sim_aot_build
from tests.run_compare import assert_runs_agree, no_fallback
from tests.test_mic_kernel import GAINS, PAYLOAD, Scenario
from tests.test_mic_kernel_layouts import _LAYOUTS, COUPLED


@pytest.fixture(autouse=True)
def _compiled(monkeypatch: pytest.MonkeyPatch) -> None:
    """These tests choose the build themselves: independent of the caller's MIC_PIN_JIT / MIC_PIN_AOT."""
    for var in ("MIC_PIN_JIT", "MIC_PIN_AOT", "NUMBA_DISABLE_JIT", "NUMBA_BOUNDSCHECK"):
        monkeypatch.delenv(var, raising=False)


def _build(monkeypatch: pytest.MonkeyPatch, build: str, make: Callable[[], Any]) -> Any:
    """``make()`` with the ticks of ``build`` (``"aot"`` or ``"jit"``), asserting it got them."""
    if build == "jit":
        monkeypatch.setenv("MIC_PIN_AOT", "0")
    ctl = make()
    monkeypatch.delenv("MIC_PIN_AOT", raising=False)
    assert (ctl.backend, ctl.kernel_build) == ("numba", build), ctl.kernel_build_reason
    no_fallback(ctl)
    return ctl


def _same(a: ControlOutput, b: ControlOutput) -> None:
    for x, y in zip(a.tau, b.tau):
        assert np.array_equal(x, y), (x, y)
    assert a.diagnostics.keys() == b.diagnostics.keys()
    for k in a.diagnostics:
        assert np.array_equal(a.diagnostics[k], b.diagnostics[k]), k


def test_the_ahead_of_time_build_matches_these_sources() -> None:
    """The install built the module for the kernel sources beside it (else: `make kernels`)."""
    fns = aot.tick_functions()
    assert fns.build == "aot", fns.reason
    assert {e.function for e in aot_build.EXPORTS} == set(aot.TickFunctions._fields[:7])
    module, why = sim_aot_build.KERNELS.load()
    assert module is not None, why


_MIC_CASES: dict[str, tuple[str, dict[str, Any]]] = {
    "full": ("full_and_position", {}),
    "pivots": ("position_pivots", {"ee_contact_term": "object"}),
    "three_arms": ("ur5_position_three", {"diagnostics": True}),
    "compliant_two_phase": ("compliant", {"internal_force": np.linspace(-3.0, 3.0, 9)}),  # (k = 6 + 3 rows)
    "planar": ("planar_pandas", {"diagnostics": True}),
    "planar_compliant": ("planar_compliant", {}),
}


@pytest.mark.parametrize("case", list(_MIC_CASES))
def test_mic_ticks_equal_bit_for_bit(case: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Four ticks of MIC (one-phase and two-phase, full and planar layouts, compliant grasps, coupled gains)."""
    layout, kw = _MIC_CASES[case]
    kinds, tasks, grasp_kinds, planar = _LAYOUTS[layout]
    sc = Scenario(kinds, seed=400 + len(case), ticks=4, grasp_kinds=grasp_kinds, tasks=tasks, planar=planar)
    gains = COUPLED.restrict(np.array([0, 1, 5])) if planar else COUPLED
    a, b = (_build(monkeypatch, x, lambda: sc.controller(True, gains=gains, **kw)) for x in ("aot", "jit"))
    for k in range(4):
        _same(a.compute(sc.meas(k)), b.compute(sc.meas(k)))


def _other(kind: str, sc: Scenario, **kw: Any) -> Any:
    arms = [Arm(r, task=t) for r, t in zip(sc.robots, sc.tasks)]
    post = [PostureTask(q0=r.q0, kp=7.0, kd=1.5) for r in sc.robots]
    if kind == "oic":
        return OIC(arms, PAYLOAD, sc.grasps, sc.trajectory, GAINS, posture=post, **kw)
    return PerArmImpedance(arms, sc.grasps, sc.trajectory, GAINS, posture=post, **kw)


@pytest.mark.parametrize(
    ("kind", "kw"),
    [
        ("oic", {}),
        ("oic", {"internal_force": np.linspace(-2.0, 2.0, 12), "diagnostics": True}),
        ("oic", {"coordinates": "euler", "diagnostics": True}),
        ("impedance", {}),
        ("impedance", {"apparent_inertia": "bounded"}),
    ],
    ids=["oic", "oic_two_phase", "oic_euler", "impedance", "impedance_bounded"],
)
def test_oic_and_impedance_ticks_equal_bit_for_bit(
    kind: str, kw: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    sc = Scenario(["panda", "panda"], seed=431, ticks=4)
    a, b = (_build(monkeypatch, x, lambda: _other(kind, sc, **kw)) for x in ("aot", "jit"))
    for k in range(4):
        _same(a.compute(sc.meas(k)), b.compute(sc.meas(k)))


@pytest.mark.parametrize("kind", ["mic", "oic", "impedance"])
def test_closed_loop_runs_equal_bit_for_bit(kind: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """The two-Panda wall task for 0.7 s (the box hits the wall at 0.53 s): the controller's ticks and the plant's
    stage kernels ahead of time against both just in time (``MIC_PIN_AOT=0``): every recorded series equal."""
    from mic_pin.scenarios import run_task, two_panda_wall_task

    task = two_panda_wall_task()
    runs = []
    for build in ("aot", "jit"):
        if build == "jit":
            monkeypatch.setenv("MIC_PIN_AOT", "0")
        ctl: Any = task.make_controller(kind)
        assert (ctl.backend, ctl.kernel_build) == ("numba", build), ctl.kernel_build_reason
        no_fallback(ctl)
        runs.append(run_task(task, ctl, duration=0.7, warn=False).result)
        monkeypatch.delenv("MIC_PIN_AOT", raising=False)
    assert np.abs(runs[1]["contact_force"]).max() > 1.0  # it touches the wall
    assert_runs_agree(runs[0], runs[1], 0.0)


def test_the_plant_takes_the_ahead_of_time_kernels() -> None:
    """kernels.entry_point hands out the module's functions for the exported types, numba's otherwise."""
    from mic_pin.sim import kernels

    module, why = sim_aot_build.KERNELS.load()
    assert module is not None, why
    z = np.zeros(3)
    assert kernels.entry_point(kernels.rk_first, z, z, 0.5, z, z) is module.rk_first
    other = kernels.entry_point(kernels.rk_first, z, z, 0.5, z, np.zeros(3, dtype=np.float32))  # not exported
    assert other is not module.rk_first
    th, vs = np.zeros(3), np.zeros(3)
    module.rk_first(np.ones(3), np.ones(3), 0.5, th, vs)
    th2, vs2 = np.zeros(3), np.zeros(3)
    kernels.rk_first(np.ones(3), np.ones(3), 0.5, th2, vs2)
    assert th.tolist() == th2.tolist() == [0.5] * 3 and vs.tolist() == vs2.tolist() == [1.5] * 3


# ----------------------------------------------------------------------------------------------- selection rules
def test_env_mic_pin_aot_0_selects_the_jit_kernels(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MIC_PIN_AOT", "0")
    fns = aot.tick_functions()
    assert (fns.build, fns.reason) == ("jit", "MIC_PIN_AOT=0")
    from controllers import mic_kernel

    assert fns.mic_tick is mic_kernel.mic_tick


@pytest.mark.parametrize("var", ["NUMBA_DISABLE_JIT", "NUMBA_BOUNDSCHECK"])
def test_numba_checking_modes_select_the_jit_kernels(var: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(var, "1")
    fns = aot.tick_functions()
    assert fns.build == "jit" and fns.reason is not None and fns.reason.startswith(f"{var}=1")


def test_a_build_for_other_sources_is_not_loaded(monkeypatch: pytest.MonkeyPatch) -> None:
    """An edited kernel (here: a tag no module has) leaves the JIT kernels, with the reason and the fix."""
    monkeypatch.setattr(aot_core.KernelSet, "module_name", lambda self, cpu=None: aot_core.MODULE_PREFIX + "0" * 16)
    aot_core._load.cache_clear()
    aot._functions.cache_clear()
    try:
        fns = aot.tick_functions()
        assert fns.build == "jit"
        assert fns.reason is not None and "no ahead-of-time build" in fns.reason and "make kernels" in fns.reason
        ctl = Scenario(["panda", "panda"], seed=1).controller(True)
        assert (ctl.backend, ctl.kernel_build) == ("numba", "jit")
        assert ctl.kernel_build_reason == fns.reason
    finally:
        monkeypatch.undo()
        aot_core._load.cache_clear()
        aot._functions.cache_clear()


def test_the_python_path_has_no_kernel_build() -> None:
    ctl = Scenario(["panda"], seed=2).controller(False)
    assert (ctl.backend, ctl.kernel_build, ctl.kernel_build_reason) == ("python", None, None)


@pytest.mark.parametrize("kset", [aot_build.KERNELS, sim_aot_build.KERNELS], ids=["controllers", "sim"])
def test_source_tag_changes_with_any_kernel_source(kset: aot_core.KernelSet, tmp_path: Any) -> None:
    """The tag hashes every file of the set: one byte more in any of them gives another module name."""
    for name in kset.files:
        (tmp_path / name).write_bytes((kset.directory / name).read_bytes())
    base = kset.tag(tmp_path)
    assert base == kset.tag()
    for name in kset.files:
        f = tmp_path / name
        text = f.read_bytes()
        f.write_bytes(text + b"\n")
        assert kset.tag(tmp_path) != base, name
        f.write_bytes(text)


@pytest.mark.parametrize(
    ("index", "bad", "match"),
    [
        (1, np.zeros(3, dtype=np.float32), r"argument 1 is float32 1-D C=True, declared f8\[::1\]"),
        (0, np.zeros((3, 6))[:, ::2], r"argument 0 is float64 2-D C=False"),
        (6, np.zeros(3), r"argument 6 is float64 1-D C=True, declared i8\[::1\]"),
        (4, 1, "argument 4 is int, declared b1"),
    ],
    ids=["dtype", "order", "int_table", "flag"],
)
def test_strict_mode_rejects_a_mistyped_argument(index: int, bad: Any, match: str) -> None:
    """MIC_PIN_AOT=strict's wrapper names the argument the module would have misread (it checks none itself)."""
    calls = []
    fn = aot_core.strict(lambda *a: calls.append(a), aot_build.KERNELS.export("mic_tick"))
    v, m = np.zeros(3), np.zeros((3, 3))
    good: list[Any] = [m, v, v, v, True, v, np.zeros(3, dtype=np.int64), v, v]
    fn(*good)
    assert len(calls) == 1
    args = list(good)
    args[index] = bad
    with pytest.raises(TypeError, match=match):
        fn(*args)
    with pytest.raises(TypeError, match="8 arguments, declared 9"):
        fn(*good[:-1])
    assert len(calls) == 1


def test_strict_mode_wraps_the_loaded_module(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MIC_PIN_AOT", "strict")
    fns = aot.tick_functions()
    assert fns.build == "aot"
    sc = Scenario(["panda", "panda"], seed=7)
    ctl = sc.controller(True)
    monkeypatch.delenv("MIC_PIN_AOT")
    twin = sc.controller(True)
    with pytest.raises(TypeError, match="argument 0"):
        fns.mic_tick(np.zeros(3, dtype=np.float32), *([None] * 8))
    _same(ctl.compute(sc.meas(0)), twin.compute(sc.meas(0)))


def test_checked_call_routes_each_call_by_its_types(monkeypatch: pytest.MonkeyPatch) -> None:
    """kernels.checked_call: a call with the export's types runs the module's function, another numba's (same
    numbers); the choice of module is made at the first call."""
    from mic_pin.sim import kernels

    module, why = sim_aot_build.KERNELS.load()
    assert module is not None, why
    seen: list[str] = []

    def fake(*args: Any) -> int:
        seen.append("aot")
        return 0

    monkeypatch.setattr(module, "watch_flags", fake, raising=False)
    aot_core._load.cache_clear()
    try:
        monkeypatch.setattr(sim_aot_build.KERNELS.__class__, "load", lambda self: (module, None))
        call = kernels.checked_call(kernels.watch_flags)
        z, i = np.zeros(2), np.zeros(2, dtype=np.int64)
        args = (z, np.ones(2), z, i, np.zeros((2, 2)), z, i, np.ones(2))
        assert call(*args) == 0 and seen == ["aot"]
        odd = (z, np.ones(2), z, i, np.zeros((2, 2)), z, i, np.ones(2, dtype=np.float32))  # not the export's types
        assert call(*odd) == kernels.watch_flags(*args)
        assert seen == ["aot"]
    finally:
        monkeypatch.undo()
        aot_core._load.cache_clear()


def test_a_build_for_another_cpu_is_not_loaded(monkeypatch: pytest.MonkeyPatch) -> None:
    """The module's name carries its CPU: on a machine whose CPU name or features differ (here: another hash), the
    host build is not imported (its code could use instructions this CPU lacks); the JIT kernels run instead."""
    assert aot_core.cpu_suffix("generic") == "generic"
    assert aot_core.cpu_suffix("skylake-avx512") == "skylake_avx512"
    host = aot_core.cpu_suffix("host")
    assert host.startswith("host") and len(host) == 12 and aot_build.KERNELS.module_name().endswith("_" + host)
    monkeypatch.setattr(aot_core, "_host_cpu_hash", lambda: "0badc0de")
    aot_core._load.cache_clear()
    aot._functions.cache_clear()
    try:
        fns = aot.tick_functions()
        assert fns.build == "jit" and fns.reason is not None and "for this CPU" in fns.reason
        assert "host0badc0de" in fns.reason
    finally:
        monkeypatch.undo()
        aot_core._load.cache_clear()
        aot._functions.cache_clear()
