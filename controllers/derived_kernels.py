"""The compile options of the kernels built from MIC's compiled blocks (:mod:`controllers.oic_kernel`, ...).

The compiled OIC and per-arm impedance ticks call the compiled phases of :mod:`controllers.mic_kernel` (the object
level, the G# distribution, each arm's operational-space torque) on MIC's buffer layout
(:class:`controllers.mic_layout.KernelLayout`). numba compiles those callees into each caller and its disk cache
tracks only the caller's own source file, so a cached OIC tick would keep an old MIC block after an edit of
:mod:`controllers.mic_kernel` or :mod:`controllers.kernel_blocks`. Each such module therefore records the sha256 of
both files it compiles in and builds its kernels by :func:`derived_kernel`: cached on disk (``cache=True``, where
:mod:`controllers.jit_cache` says) while the recorded hashes match the files, compiled afresh in every process
otherwise (correct, only a slower first tick; ``tests/test_fast_controllers.py`` fails until the hashes are updated).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba

from controllers import kernel_blocks, mic_kernel

__all__ = ["current_hashes", "derived_kernel"]


def current_hashes() -> dict[str, str]:
    """The sha256 of the files a derived kernel compiles in, by file name (``mic_kernel.py``, ``kernel_blocks.py``)."""
    out = {}
    for mod in (mic_kernel, kernel_blocks):
        path = Path(str(mod.__file__))
        out[path.name] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out


def derived_kernel(recorded: dict[str, str]) -> Callable[[Any], Any]:
    """The ``numba.njit`` decorator of a kernel that compiles in MIC's blocks.

    Args:
        recorded: The sha256 of ``mic_kernel.py`` and ``kernel_blocks.py`` the calling module was written against.

    Returns:
        ``njit(cache=True, nogil=True, error_model="numpy")`` when ``recorded`` matches the files, else the same
        without the disk cache.
    """
    cache = recorded == current_hashes()
    return numba.njit(cache=cache, nogil=True, error_model="numpy")
