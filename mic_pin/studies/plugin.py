"""The worker plugin that warms each dask worker up once (imports ``distributed``; loaded only by the engine)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from distributed import WorkerPlugin

__all__ = ["WarmUp"]


class WarmUp(WorkerPlugin):
    """Run :func:`mic_pin.studies.engine.warm_up` once on each worker when it starts (or joins).

    numba then compiles (or loads its cache) and the robots load once per worker process, not per run; a task that
    fails to load is ignored here (each of its runs reports the error as its row).

    Args:
        task: The task file.
        fixed: The sweep's fixed overrides.
    """

    name = "mic-pin-warm-up"

    def __init__(self, task: str, fixed: Mapping[str, Any] | None = None) -> None:
        self.task, self.fixed = task, dict(fixed or {})

    def setup(self, worker: Any) -> None:
        """Called by the worker when the plugin is registered or the worker starts."""
        from mic_pin.studies.engine import warm_up

        try:
            warm_up(self.task, self.fixed)
        except Exception:  # a run reports the same error as its row
            return
