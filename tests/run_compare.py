"""Comparing two recorded runs series by series (the compiled-vs-Python closed-loop tests)."""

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
