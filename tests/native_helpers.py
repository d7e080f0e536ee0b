"""The native modules' test helpers: load one, and the skip mark for a checkout where it is not built."""

from __future__ import annotations

import os
import sys
import types
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import ModuleType
from typing import Any

import pytest

import mic_pin.native

#: CI builds the native modules and requires them (``MIC_PIN_NATIVE_REQUIRED=1`` in .ci/run).
REQUIRED = os.environ.get("MIC_PIN_NATIVE_REQUIRED", "").strip().lower() in ("1", "true", "yes", "on")


def native_module(module: str, what: str) -> tuple[ModuleType | None, str | None, Any]:
    """The module (or None), why not, and a mark skipping a test without it (unless CI requires it: then it fails)."""
    mod, why = mic_pin.native.load(module, what)
    return mod, why, pytest.mark.skipif(mod is None and not REQUIRED, reason=f"{what} not built: {why}")


def assert_built_where_required(mod: ModuleType | None, why: str | None) -> None:
    """With ``MIC_PIN_NATIVE_REQUIRED`` (CI) the module loads, built against the imported Pinocchio; else skip."""
    import pinocchio as pin

    if not REQUIRED:
        pytest.skip("MIC_PIN_NATIVE_REQUIRED is not set")
    assert mod is not None, why
    assert mod.pinocchio_version == pin.__version__


@contextmanager
def built_against_another_pinocchio(monkeypatch: pytest.MonkeyPatch, module: str) -> Iterator[None]:
    """Within: ``module`` imports as a stand-in built against Pinocchio 0.0.1 (the loader's cache cleared around)."""
    fake = types.ModuleType(module)
    fake.pinocchio_version = "0.0.1"  # type: ignore[attr-defined]
    real = sys.modules.get(module)
    mic_pin.native._load.cache_clear()
    monkeypatch.setitem(sys.modules, module, fake)
    try:
        yield
    finally:  # the real module back (monkeypatch's own undo restores the same at teardown)
        if real is None:
            sys.modules.pop(module, None)
        else:
            sys.modules[module] = real
        mic_pin.native._load.cache_clear()


def check_loader_reasons(monkeypatch: pytest.MonkeyPatch, module: str, reason: Callable[[], str | None]) -> None:
    """``reason()`` (a user's report of why the native module is not used) says MIC_PIN_NATIVE=0 when the variable
    turns it off, and names the Pinocchio version when the module was built against another one."""
    monkeypatch.setenv("MIC_PIN_NATIVE", "off")
    assert reason() == "MIC_PIN_NATIVE=0"
    monkeypatch.delenv("MIC_PIN_NATIVE")
    with built_against_another_pinocchio(monkeypatch, module):
        assert "built against Pinocchio 0.0.1" in str(reason())
