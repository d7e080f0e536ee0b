"""Studies: parameter sweeps and Monte-Carlo runs of task files, on Dask (a local cluster by default).

This layer sits above :mod:`mic_pin.scenarios` (a run is a task file with overrides) and below the applications
(``mic-pin sweep``). It needs the ``studies`` extra (``pip install mic-pin[studies]``: dask.distributed, pandas,
pyarrow); ``distributed`` and ``pandas`` are imported only when a sweep runs.

Example (a sweep file, see :mod:`mic_pin.studies.sweep`; a local cluster on this machine's cores):
    >>> from mic_pin.studies import run_sweep
    >>> result = run_sweep("stiffness.toml", "out/stiffness")  # doctest: +SKIP
    >>> result.table[["gains.k_p.linear", "contact_force_peak", "stable"]]  # doctest: +SKIP
"""

from mic_pin.studies.engine import DONE_STATUSES, META_COLUMNS, SweepResult, run_point, run_sweep, warm_up
from mic_pin.studies.sweep import (
    DISTRIBUTIONS,
    SHIPPED_SWEEPS,
    RunPoint,
    SweepSpec,
    load_sweep,
    shipped_sweep_path,
    sweep_points,
)

__all__ = [
    "DISTRIBUTIONS",
    "DONE_STATUSES",
    "META_COLUMNS",
    "SHIPPED_SWEEPS",
    "RunPoint",
    "SweepResult",
    "SweepSpec",
    "load_sweep",
    "run_point",
    "run_sweep",
    "shipped_sweep_path",
    "sweep_points",
    "warm_up",
]
