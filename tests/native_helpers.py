"""The native modules' test helpers: load one, and the skip mark for a checkout where it is not built."""

from __future__ import annotations

import os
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
