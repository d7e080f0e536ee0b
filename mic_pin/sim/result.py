"""A recorded run: named time series plus metadata, saved to / loaded from one ``.npz`` file.

Series names follow docs/ARCHITECTURE.md (``t``, ``q{i}``, ``v{i}``, ``tau_cmd{i}``, ``tau{i}``,
``object_position``, ``object_quaternion``, ``object_twist``, ``wrist_wrench{i}``, ``contact_force``,
``contact_force_point{k}``, ``ctrl/<name>``) with time along axis 0. The plant adds ``wrist_wrench_true{i}``
(noise-free), ``energy`` (total mechanical energy [J]) and ``constraint_residual`` (max grasp residual [m]).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mic_pin.core.events import EventSummary, RunEvent, event_from_dict, summarise_events
from mic_pin.exceptions import InvalidInputError, UnknownNameError

__all__ = ["SimResult", "library_versions"]

_META_KEY = "__metadata_json__"


def library_versions() -> dict[str, str]:
    """Versions of the libraries a run depends on."""
    import platform

    import pinocchio as pin

    import mic_pin

    out = {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pinocchio": str(pin.__version__),
        "mic_pin": mic_pin.__version__,
    }
    try:
        import scipy

        out["scipy"] = scipy.__version__
    except ImportError:  # pragma: no cover
        pass
    return out


@dataclass
class SimResult:
    """Time series of one run and its parameters.

    Attributes:
        series: Name -> array with time along axis 0 (see the module docstring).
        metadata: JSON-serialisable scene / simulation parameters, library versions, status.
        events: What happened during the run (saturation, joint limits, QP fallbacks...), in time order; see
            :mod:`mic_pin.core.events`. Saved in the file's metadata under ``"events"``.
    """

    series: dict[str, np.ndarray] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)
    events: list[RunEvent] = field(default_factory=list)

    def __getitem__(self, key: str) -> np.ndarray:
        """The series ``key``.

        Raises:
            UnknownNameError: no such series (also a KeyError; names the available ones).
        """
        try:
            return self.series[key]
        except (KeyError, TypeError):  # TypeError: an unhashable key
            raise UnknownNameError("series", key, self.series) from None

    def __contains__(self, key: object) -> bool:
        return key in self.series

    def keys(self) -> list[str]:
        """Series names, sorted."""
        return sorted(self.series)

    @property
    def t(self) -> np.ndarray:
        """Time [s]."""
        return self["t"]

    @property
    def n_arms(self) -> int:
        """Number of arms recorded."""
        return sum(1 for k in self.series if k.startswith("q") and k[1:].isdigit())

    @property
    def completed(self) -> bool:
        """Whether the run reached its end (False for the partial record of a failed run)."""
        return bool(self.metadata.get("completed", False))

    def event_summary(self) -> dict[str, EventSummary]:
        """Per event kind: count, first time and first message (see :func:`mic_pin.core.events.summarise_events`)."""
        return summarise_events(self.events)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write one ``.npz`` (series as arrays, metadata as JSON). Returns the path written."""
        p = Path(path)
        if p.suffix != ".npz":
            p = p.with_suffix(p.suffix + ".npz") if p.suffix else p.with_suffix(".npz")
        arrays = {k: np.asarray(v) for k, v in self.series.items()}
        if _META_KEY in arrays:
            raise InvalidInputError(f"series name {_META_KEY!r} is reserved", name="series")
        meta = {**self.metadata, "events": [e.to_dict() for e in self.events]}
        arrays[_META_KEY] = np.array(json.dumps(meta, default=_json_default))
        np.savez(p, **arrays)  # type: ignore[arg-type]
        return p

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> SimResult:
        """Read a file written by :meth:`save`."""
        with np.load(Path(path), allow_pickle=False) as f:
            series = {k: np.array(f[k]) for k in f.files if k != _META_KEY}
            meta = json.loads(str(f[_META_KEY])) if _META_KEY in f.files else {}
        events = [event_from_dict(d) for d in meta.pop("events", [])]
        return cls(series=series, metadata=meta, events=events)


def _json_default(o: object) -> object:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    return repr(o)
