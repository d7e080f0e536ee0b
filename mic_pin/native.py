"""Loading mic-pin's native modules at run time (built at install when asked, :mod:`mic_pin.native_build`).

A native module is used unless ``MIC_PIN_NATIVE=0`` (or ``false``, ``no``, ``off``) is set at run time, it was not
built (no compiler, headers or build requirements at install: the build only warns), or it was built against
another Pinocchio than the one imported (models cross into C++ as Pinocchio text archives, whose format is
Pinocchio's). :func:`load` answers with the module, or None and the reason, which the users of each module report
(``arm_update_reason`` of the controllers, ``plant_step_reason`` of the simulator).
"""

from __future__ import annotations

import functools
import importlib
import os
import threading
from types import ModuleType

import pinocchio as pin

__all__ = ["disabled", "load", "model_archive"]

_OFF = ("0", "false", "no", "off")

# recent models and their text archives, most recent first (a copy of each model: a later change to the caller's
# model makes it unequal, never stale)
_ARCHIVES: list[tuple[pin.Model, str]] = []
_ARCHIVES_LOCK = threading.Lock()
_ARCHIVES_KEPT = 8


def disabled() -> bool:
    """Whether ``MIC_PIN_NATIVE`` turns the native modules off at run time."""
    return os.environ.get("MIC_PIN_NATIVE", "").strip().lower() in _OFF


def load(module: str, what: str) -> tuple[ModuleType | None, str | None]:
    """The native ``module`` and None, or None and the reason it is not used (see the module doc).

    Args:
        module: Its import name (``"controllers._arm_batch"``, ``"mic_pin.sim._plant_step"``).
        what: What it is, for the reason (``"the native arm update"``).
    """
    return _load(module, what, disabled())


@functools.lru_cache(maxsize=8)
def _load(module: str, what: str, off: bool) -> tuple[ModuleType | None, str | None]:
    if off:
        return None, "MIC_PIN_NATIVE=0"
    try:
        mod = importlib.import_module(module)
    except ImportError as e:
        return None, f"{what} is not built ({e}; MIC_PIN_NATIVE=1 pip install ... builds it)"
    built = str(getattr(mod, "pinocchio_version", "unknown"))
    if built != pin.__version__:
        return None, f"{what} was built against Pinocchio {built}, not {pin.__version__} (rebuild it)"
    return mod, None


def model_archive(model: pin.Model) -> str:
    """``model.saveToString()``: the Pinocchio text archive that carries a model into a native module.

    Taken from a small cache of recent models when one equals ``model`` (Pinocchio's ``==`` compares every field of
    the two models), so building a controller or a simulator again on the same robots does not format the archive
    again (nor, on the C++ side, parse it again: each native module keeps the models of recent archives).
    """
    with _ARCHIVES_LOCK:
        for k, (kept, archive) in enumerate(_ARCHIVES):
            if kept == model:
                if k:
                    _ARCHIVES.insert(0, _ARCHIVES.pop(k))
                return archive
    archive = str(model.saveToString())
    with _ARCHIVES_LOCK:
        _ARCHIVES.insert(0, (pin.Model(model), archive))
        del _ARCHIVES[_ARCHIVES_KEPT:]
    return archive
