"""The controllers' compiled ticks, built ahead of time into one extension module (:mod:`mic_pin.aot`).

The ticks of :mod:`controllers.mic_kernel`, :mod:`controllers.oic_kernel` and :mod:`controllers.impedance_kernel`
are compiled at install time (``pip install``, ``make install``: ``setup.py``'s ``build_ext`` builds
:data:`KERNELS`) into ``controllers/_aot_kernels_<tag>``, so that a process's first tick compiles nothing;
:mod:`controllers.aot` picks them when the module matches the sources beside it.

Each tick has one signature whatever the number of arms (:data:`EXPORTS`: the types the controllers call the
just-in-time kernels with: C-contiguous float64 arrays, an int64 table, flags). The controllers hand them only
their own buffers and checked inputs; ``MIC_PIN_AOT=strict`` (the test suite's mode) checks every argument. The
caller allocates each tick's output and owns the scratch (which holds the object state): a tick allocates nothing
and returns a bare status, which spares the allocation and the boxing of a tuple on every call.

Run ``python -m controllers.aot_build [OUTPUT_DIR]`` (``make kernels``) to rebuild in place after editing a kernel.
This module imports only :mod:`mic_pin.aot` (numba, NumPy and the kernel modules when building, never Pinocchio):
the build environment of a wheel has nothing else.
"""

from __future__ import annotations

import sys
from pathlib import Path

from mic_pin.aot import Export, KernelSet

__all__ = ["EXPORTS", "KERNELS", "KERNEL_FILES"]

#: The files whose code the module compiles in (this one: its signatures).
KERNEL_FILES = ("mic_kernel.py", "kernel_blocks.py", "oic_kernel.py", "impedance_kernel.py", "aot_build.py")

_OBJ = ("f2", "f1", "f1", "f1")  # H_obj, object twist, xdd_hat, x
_BUF = ("f1", "f1")  # the caller's output and scratch (out, w)

#: Every exported tick.
EXPORTS = (
    Export("mic_kernel", "mic_tick", "i8", (*_OBJ, "b", "f1", "i1", *_BUF)),
    Export("mic_kernel", "mic_object_tick", "void", (*_OBJ, "f1", "i1", *_BUF)),
    Export("mic_kernel", "mic_ee_tick", "i8", ("f2", "f1", "b", "f1", "i1", *_BUF)),
    Export("mic_kernel", "mic_euler_state", "i8", ("f2", "f1", "f1", "f1", "i1", "f1")),
    Export("oic_kernel", "oic_tick", "i8", (*_OBJ, "b", "f1", "i1", *_BUF)),
    Export("oic_kernel", "oic_ee_tick", "i8", ("f2", "f1", "f1", "b", "f1", "i1", *_BUF)),
    Export("impedance_kernel", "impedance_tick", "i8", ("f1", "b", "f1", "i1", "f4", "b", *_BUF)),
)

#: The controllers' kernel set.
KERNELS = KernelSet("controllers", Path(__file__).resolve().parent, KERNEL_FILES, EXPORTS)


if __name__ == "__main__":  # python -m controllers.aot_build [OUTPUT_DIR]
    print(KERNELS.build(sys.argv[1] if len(sys.argv) > 1 else None))
