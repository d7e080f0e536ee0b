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
