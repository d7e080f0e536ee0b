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
- no module was built for these sources: its ``<tag>`` (:meth:`mic_pin.aot.KernelSet.tag`) hashes the kernel
  files, so after an edit of a kernel the just-in-time kernels run until ``make kernels`` rebuilds it.

``MIC_PIN_AOT=strict`` loads the ahead-of-time module with every function wrapped in a check of each argument's
type (dtype, dimension, C order; :func:`mic_pin.aot.strict`), ``TypeError`` naming the argument otherwise: the
module itself does not check them (it reads the memory as declared) and the test suite runs this way, so that
every call the controllers make is proven to pass the declared types.

Each controller records the choice in ``kernel_build`` (``"aot"``, ``"jit"``, or None on the Python path) and the
reason for ``"jit"`` in ``kernel_build_reason``. Importing this module imports neither numba nor a kernel.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

from controllers.aot_build import KERNELS
from mic_pin import aot

__all__ = ["TickFunctions", "tick_functions"]


class TickFunctions(NamedTuple):
    """The compiled ticks a controller calls, and where they come from.

    Attributes:
        mic_tick: :func:`controllers.mic_kernel.mic_tick`.
        mic_object_tick: :func:`controllers.mic_kernel.mic_object_tick`.
        mic_ee_tick: :func:`controllers.mic_kernel.mic_ee_tick`.
        oic_tick: :func:`controllers.oic_kernel.oic_tick`.
        oic_ee_tick: :func:`controllers.oic_kernel.oic_ee_tick`.
        impedance_tick: :func:`controllers.impedance_kernel.impedance_tick`.
        mic_euler_state: :func:`controllers.mic_kernel.mic_euler_state`.
        build: ``"aot"`` (the extension module) or ``"jit"`` (numba's dispatchers).
        reason: Why ``"jit"`` (None for ``"aot"``).
    """

    mic_tick: Callable[..., Any]
    mic_object_tick: Callable[..., Any]
    mic_ee_tick: Callable[..., Any]
    oic_tick: Callable[..., Any]
    oic_ee_tick: Callable[..., Any]
    impedance_tick: Callable[..., Any]
    mic_euler_state: Callable[..., Any]
    build: str
    reason: str | None


def tick_functions() -> TickFunctions:
    """The compiled ticks to call now: ahead of time when possible (see the module doc), else just in time.

    Raises:
        ImportError: the just-in-time kernels are needed and numba cannot be imported.
    """
    return _functions(aot.disabled_reason(), aot.strict_mode())


@functools.lru_cache(maxsize=8)
def _functions(disabled: str | None, checked: bool) -> TickFunctions:
    names = TickFunctions._fields[:7]
    fns, why = KERNELS.functions(names)
    if fns is not None:
        return TickFunctions._make([*fns, "aot", None])
    from controllers import impedance_kernel, mic_kernel, oic_kernel

    return TickFunctions(
        mic_kernel.mic_tick,
        mic_kernel.mic_object_tick,
        mic_kernel.mic_ee_tick,
        oic_kernel.oic_tick,
        oic_kernel.oic_ee_tick,
        impedance_kernel.impedance_tick,
        mic_kernel.mic_euler_state,
        build="jit",
        reason=why,
    )
