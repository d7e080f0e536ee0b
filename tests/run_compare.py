"""The compiled-vs-Python differential tests' helpers: two recorded runs series by series, no silent fallback."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np


def assert_runs_agree(
    a: Any, b: Any, rtol: float, floor: float = 1e-3, floors: Mapping[str, float] | None = None
) -> dict[str, float]:
    """Assert every series of run ``a`` is within ``rtol`` of run ``b``'s, relative to its magnitude.

    Per series (``b``'s names; both runs must record the same ones with the same shapes), the worst
    ``max |a - b| / max(max |b|, floor)``, with ``floors[name]`` in place of ``floor`` where given (a series that is
    a small difference of larger ones compares against those).

    Returns:
        The worst relative difference per series.
    """
    assert a.keys() == b.keys()
    worst = {}
    for k in b.keys():
        x, y = np.asarray(a[k], dtype=float), np.asarray(b[k], dtype=float)
        assert x.shape == y.shape, k
        scale = max(float(np.abs(y).max()) if y.size else 0.0, (floors or {}).get(k, floor))
        worst[k] = float(np.abs(x - y).max()) / scale if y.size else 0.0
    bad = {k: v for k, v in worst.items() if v > rtol}
    assert not bad, (bad, max(worst.values()))
    return worst


def no_fallback(ctl: Any) -> None:
    """Fail the test when a tick of ``ctl`` (MIC, OIC or per-arm impedance on its compiled path) is handed back to
    the Python path (a task Cholesky failure, say): a differential test would then compare that path with itself."""
    name = "_compute_compiled" if hasattr(ctl, "_compute_compiled") else "_compiled_tick"
    inner = getattr(ctl, name)

    def checked(*args: Any, **kwargs: Any) -> Any:
        out = inner(*args, **kwargs)
        assert out is not None, f"{type(ctl).__name__}'s compiled tick fell back to the Python path"
        return out

    setattr(ctl, name, checked)


def compiled_and_python_runs(task: Any, kind: str, duration: float | None = None, **make: Any) -> tuple[Any, Any]:
    """``run_task`` of ``task`` with ``task.make_controller(kind, jit=..., **make)``: (compiled run, Python run).

    The compiled controller must be on its compiled tick and never hand a tick back (:func:`no_fallback`).
    """
    from mic_pin.scenarios import run_task

    runs = []
    for jit in (True, False):
        ctl: Any = task.make_controller(kind, jit=jit, **make)
        assert ctl.backend == ("numba" if jit else "python"), ctl.backend_reason
        if jit:
            no_fallback(ctl)
        runs.append(run_task(task, ctl, duration=duration).result)
    return runs[0], runs[1]


def assert_wall_task_runs_agree(kind: str, contact: bool, rtol: float, **make: Any) -> None:
    """The two-Panda wall task compiled against the Python path, every recorded series within ``rtol``.

    ``contact`` False: the demo's task (its first 0.3 s); True: the box starts 2 cm from the wall and is pushed into
    it (checked: it touches). F_c_hat and the internal force are small differences of the measured wrenches (OIC's
    F_c_hat = M xdd - F_o - w nearly cancels in free motion: a few mN out of 25 N): they compare relative to the
    largest measured wrench.
    """
    from mic_pin.scenarios import two_panda_wall_task

    if contact:
        task = two_panda_wall_task(wall_gap=0.02, move_time=0.3, duration=0.4)
    else:
        task = two_panda_wall_task(duration=0.3)
    a, b = compiled_and_python_runs(task, kind, **make)
    if contact:
        assert np.abs(b["contact_force"]).max() > 10.0  # it does hit the wall
    wrench = max(float(np.abs(b[f"wrist_wrench{i}"]).max()) for i in range(2))
    assert_runs_agree(a, b, rtol, floors={"ctrl/F_c_hat": wrench, "ctrl/internal_force": wrench})
