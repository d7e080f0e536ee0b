"""Which compiled ticks the controllers call: the ahead-of-time build when it matches the sources, else numba's JIT.

The compiled MIC, OIC and per-arm impedance ticks exist twice:

- **ahead of time** (``aot``): ``controllers/_aot_kernels_<tag>``, the extension module ``pip install`` builds
  (:mod:`controllers.aot_build`); loading it compiles nothing, so a process's first tick costs what any other does;
- **just in time** (``jit``): the same functions of :mod:`controllers.mic_kernel`, :mod:`controllers.oic_kernel` and
  :mod:`controllers.impedance_kernel`, compiled by numba on a process's first tick (or loaded from numba's disk
  cache, :mod:`controllers.jit_cache`).

Both are compiled from the same source with the same options and give the same numbers bit for bit
(``tests/test_aot.py``). :func:`tick_functions` picks the ahead-of-time module unless

- ``MIC_PIN_AOT=0`` (or ``false``, ``no``, ``off``) asks for the just-in-time kernels;
- numba's ``NUMBA_DISABLE_JIT=1`` or ``NUMBA_BOUNDSCHECK=1`` is set (the kernels run as Python, or bounds-checked:
  modes for testing the kernels, which an ahead-of-time build does not have);
- no module was built for these sources: its ``<tag>`` (:func:`controllers.aot_build.source_tag`) hashes the kernel
  files, so after an edit of a kernel the just-in-time kernels run until ``make kernels`` rebuilds it.

``MIC_PIN_AOT=strict`` loads the ahead-of-time module with every function wrapped in a check of each argument's
type (dtype, dimension, C order; :func:`strict`), ``TypeError`` naming the argument otherwise: the module itself
does not check them (it reads the memory as declared) and the test suite runs this way, so that every call the
controllers make is proven to pass the declared types.

Each controller records the choice in ``kernel_build`` (``"aot"``, ``"jit"``, or None on the Python path) and the
reason for ``"jit"`` in ``kernel_build_reason``. Importing this module imports neither numba nor a kernel.
"""

from __future__ import annotations

import functools
import importlib
import os
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

__all__ = ["ENV", "TickFunctions", "aot_disabled_reason", "strict", "tick_functions"]

#: The environment variable that turns the ahead-of-time ticks off (``MIC_PIN_AOT=0``).
ENV = "MIC_PIN_AOT"

_OFF = ("0", "false", "no", "off")


class TickFunctions(NamedTuple):
    """The compiled ticks a controller calls, and where they come from.

    Attributes:
        mic_tick: :func:`controllers.mic_kernel.mic_tick`.
        mic_object_tick: :func:`controllers.mic_kernel.mic_object_tick`.
        mic_ee_tick: :func:`controllers.mic_kernel.mic_ee_tick`.
        oic_tick: :func:`controllers.oic_kernel.oic_tick`.
        oic_ee_tick: :func:`controllers.oic_kernel.oic_ee_tick`.
        impedance_tick: :func:`controllers.impedance_kernel.impedance_tick`.
        build: ``"aot"`` (the extension module) or ``"jit"`` (numba's dispatchers).
        reason: Why ``"jit"`` (None for ``"aot"``).
    """

    mic_tick: Callable[..., Any]
    mic_object_tick: Callable[..., Any]
    mic_ee_tick: Callable[..., Any]
    oic_tick: Callable[..., Any]
    oic_ee_tick: Callable[..., Any]
    impedance_tick: Callable[..., Any]
    build: str
    reason: str | None


def aot_disabled_reason() -> str | None:
    """Why the environment rules the ahead-of-time ticks out (see the module doc), else None."""
    if os.environ.get(ENV, "1").strip().lower() in _OFF:
        return f"{ENV}=0"
    for var, what in (("NUMBA_DISABLE_JIT", "the kernels run as Python"), ("NUMBA_BOUNDSCHECK", "bounds-checked")):
        if os.environ.get(var, "0").strip() not in ("", "0"):
            return f"{var}={os.environ[var].strip()} ({what})"
    return None


@functools.lru_cache(maxsize=1)
def _aot_module() -> tuple[Any, str | None]:
    """(the ahead-of-time module, None) when one matches the sources, else (None, why not)."""
    from controllers import aot_build

    try:
        name = aot_build.module_name()
    except OSError as e:  # a kernel source missing (an install without sources)
        return None, f"kernel sources unreadable ({e})"
    try:
        return importlib.import_module(f"{__name__.rpartition('.')[0]}.{name}"), None
    except ImportError as e:
        missing = getattr(e, "name", None) == f"{__name__.rpartition('.')[0]}.{name}"
        why = "no ahead-of-time build of these kernel sources" if missing else f"ahead-of-time module unloadable ({e})"
        return None, f"{why} ({name}; `make kernels` or `python -m controllers.aot_build` builds it)"


def strict(function: Callable[..., Any], name: str) -> Callable[..., Any]:
    """``function`` (the exported tick ``name``) behind a check of every argument against its declared type.

    Raises (the wrapper):
        TypeError: an argument that is not of its declared type (naming its position and both types).
    """
    from controllers.aot_build import EXPORTS

    codes = next(args for _, fn, _, args in EXPORTS if fn == name)
    wanted = {"f1": ("float64", 1), "f2": ("float64", 2), "f4": ("float64", 4), "i1": ("int64", 1)}

    def checked(*args: Any) -> Any:
        if len(args) != len(codes):
            raise TypeError(f"{name}: {len(args)} arguments, declared {len(codes)}")
        for k, (a, code) in enumerate(zip(args, codes)):
            if code == "b":
                if not isinstance(a, (bool, np.bool_)):
                    raise TypeError(f"{name}: argument {k} is {type(a).__name__}, declared a bool")
                continue
            dtype, ndim = wanted[code]
            if not (isinstance(a, np.ndarray) and a.dtype == dtype and a.ndim == ndim and a.flags.c_contiguous):
                got = f"{a.dtype} {a.ndim}-D C={a.flags.c_contiguous}" if isinstance(a, np.ndarray) else type(a)
                raise TypeError(f"{name}: argument {k} is {got}, declared a C-contiguous {ndim}-D {dtype} array")
        return function(*args)

    return checked


@functools.lru_cache(maxsize=8)
def _functions(disabled: str | None, checked: bool) -> TickFunctions:
    module, why = (None, disabled) if disabled is not None else _aot_module()
    if module is not None:
        names = TickFunctions._fields[:6]
        fns = [getattr(module, n) for n in names]
        if checked:
            fns = [strict(f, n) for f, n in zip(fns, names)]
        return TickFunctions._make([*fns, "aot", None])
    from controllers import impedance_kernel, mic_kernel, oic_kernel

    return TickFunctions(
        mic_kernel.mic_tick,
        mic_kernel.mic_object_tick,
        mic_kernel.mic_ee_tick,
        oic_kernel.oic_tick,
        oic_kernel.oic_ee_tick,
        impedance_kernel.impedance_tick,
        build="jit",
        reason=why,
    )


def tick_functions() -> TickFunctions:
    """The compiled ticks to call now: ahead of time when possible (see the module doc), else just in time.

    Raises:
        ImportError: the just-in-time kernels are needed and numba cannot be imported.
    """
    return _functions(aot_disabled_reason(), os.environ.get(ENV, "").strip().lower() == "strict")
