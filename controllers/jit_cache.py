"""Where numba keeps MIC's compiled tick on disk: the ``MIC_PIN_CACHE_DIR`` setting.

The kernels of :mod:`controllers.mic_kernel` are compiled with ``cache=True``: the first process that needs them
compiles them and writes the machine code to numba's disk cache; every later process (a new run, each worker of a
sweep) loads it instead (a warm first tick). numba decides where each function's cache lives when the function is
defined, from ``NUMBA_CACHE_DIR`` (default: a ``__pycache__`` directory next to the source file, when writable).

``MIC_PIN_CACHE_DIR=/some/dir`` sets that directory for mic-pin without the user touching numba: when
``NUMBA_CACHE_DIR`` is not set, :func:`configure_cache_dir` (called by :mod:`controllers.kernel_blocks` before it
defines any kernel) sets ``NUMBA_CACHE_DIR`` to it for the process (it is numba's own, process-wide setting, so
other numba code in the process caches there too). An explicit ``NUMBA_CACHE_DIR`` wins. Set either before the
first :class:`~controllers.mic.MIC` is built (for sweep workers: in the parent's environment, which they inherit).

Concurrent processes may share one directory: numba writes each index and data file to a unique temporary name and
renames it into place, so a reader sees a whole file or none, and two workers that compile at once both write
the same entries (the tick has one specialization whatever the number of arms).
"""

from __future__ import annotations

import os
import sys

__all__ = ["ENV", "cache_dir", "configure_cache_dir"]

#: The environment variable naming mic-pin's numba cache directory.
ENV = "MIC_PIN_CACHE_DIR"


def configure_cache_dir() -> str | None:
    """Apply ``MIC_PIN_CACHE_DIR`` (see the module doc); returns the cache directory in effect (see :func:`cache_dir`).

    Kernels defined before the call keep the location they were defined with.
    """
    path = os.environ.get(ENV, "").strip()
    if path and not os.environ.get("NUMBA_CACHE_DIR", "").strip():
        os.environ["NUMBA_CACHE_DIR"] = os.path.abspath(os.path.expanduser(path))
        if "numba" in sys.modules:  # numba already imported: have it read the environment again
            from numba.core import config

            config.reload_config()
    return cache_dir()


def cache_dir() -> str | None:
    """The directory numba caches new kernels in (``NUMBA_CACHE_DIR``), or None (next to their source files)."""
    path = os.environ.get("NUMBA_CACHE_DIR", "").strip()
    return os.path.abspath(os.path.expanduser(path)) if path else None
