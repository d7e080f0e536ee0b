"""The plant's stage kernels, built ahead of time into one extension module (:mod:`mic_pin.aot`).

:mod:`mic_pin.sim.kernels`' entry points (:func:`~mic_pin.sim.kernels.entry_point`: the force kernels of a dynamics
evaluation and the integrators' stage arithmetic, called with the plant's own C-contiguous arrays) are compiled at
install time (``setup.py``'s ``build_ext`` builds :data:`KERNELS`) into ``mic_pin/sim/_aot_kernels_<tag>``, so
that a process's first simulated step compiles none of them. ``entry_point`` returns the module's function when
the module matches the sources and the call's argument types are the export's, numba's compiled specialisation
otherwise (``MIC_PIN_AOT=0``, an edited kernel until ``make kernels``). The kernels called with arrays the plant
does not own go through :func:`~mic_pin.sim.kernels.checked_call`, which checks each call's types.

This module imports only :mod:`mic_pin.aot` (numba and the kernels only when building, never Pinocchio).
"""

from __future__ import annotations

from pathlib import Path

from mic_pin.aot import Export, KernelSet

__all__ = ["EXPORTS", "KERNELS", "KERNEL_FILES"]

#: The files whose code the module compiles in (this one: its signatures).
KERNEL_FILES = ("kernels.py", "aot_build.py")

_F8 = ("f1",) * 8

#: Every exported kernel, with the argument types the plant calls its entry point with.
EXPORTS = (
    Export("kernels", "object_forces_packed", "i8", ("f1", "f1", "f1", "f2", "f3", "f1", "f1", "f1")),
    Export("kernels", "object_forces_one", "i8", ("f1", "f1", "f1", "f2", "f2", "f1", "f1", "f1")),
    Export("kernels", "euler_kernel", "void", ("f1", "f1", "f", "f1", "f1")),
    Export("kernels", "rk_first", "void", ("f1", "f1", "f", "f1", "f1")),
    Export("kernels", "rk_next", "void", ("f1", "f1", "f1", "f1", "f", "i", "b", "f1", "f1", "f1")),
    Export("kernels", "rk4_final", "void", (*_F8, "f1", "f", "i", "b", "f1", "f1", "f1")),
    # called through kernels.checked_call (each call's types checked)
    Export("kernels", "constraint_wrenches", "UniTuple(f8, 2)", ("f1", "t9", "f2", "b1", "b1", "i1", "f2", "f2")),
    Export("kernels", "watch_flags", "i8", ("f1", "f1", "f1", "i1", "f2", "f1", "i1", "f1")),
)

#: The plant's kernel set.
KERNELS = KernelSet("mic_pin.sim", Path(__file__).resolve().parent, KERNEL_FILES, EXPORTS)


if __name__ == "__main__":  # python -m mic_pin.sim.aot_build [OUTPUT_DIR]
    import sys

    print(KERNELS.build(sys.argv[1] if len(sys.argv) > 1 else None))
