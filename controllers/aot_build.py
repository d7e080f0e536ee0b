"""Build the controllers' compiled ticks ahead of time into one extension module (numba's ``pycc``).

The ticks of :mod:`controllers.mic_kernel`, :mod:`controllers.oic_kernel` and :mod:`controllers.impedance_kernel`
are compiled at install time (``pip install``, ``make install``: ``setup.py``'s ``build_ext`` calls :func:`build`)
into ``controllers/_aot_kernels_<tag>`` (a CPython extension that needs neither numba nor LLVM to load), so the
first tick of a process costs no compilation. ``<tag>`` is a hash of the kernel sources and of this file
(:func:`source_tag`): :mod:`controllers.aot` loads the module only when its tag is that of the sources beside it;
after an edit of a kernel (or without a build) the controllers compile the same functions just in time, as before.

Each tick has one signature whatever the number of arms (:data:`EXPORTS`, the types the controllers call the
just-in-time kernels with: C-contiguous float64 arrays, an int64 table, flags). An exported function does not
check its arguments' types (numba's dispatcher would pick or compile a specialization; the module's wrapper reads
the memory as declared): the controllers hand it only their own buffers and checked inputs, and
``MIC_PIN_AOT=strict`` wraps each function in a check of every argument (:mod:`controllers.aot`; the test suite
runs with it). The functions are compiled with
the just-in-time kernels' options: NumPy's error model (a division by zero gives inf or NaN, which the tick's
finiteness check catches) and no bounds checks; code for the architecture's generic CPU, so a wheel runs on any
machine of that architecture.

Run ``python -m controllers.aot_build [OUTPUT_DIR]`` (``make kernels``) to rebuild in place after editing a kernel.
This module imports only numba, NumPy and the kernel modules (never Pinocchio): the build environment of a wheel
has nothing else.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path
from typing import Any

__all__ = [
    "ARG_TYPES",
    "CPU_ENV",
    "EXPORTS",
    "KERNEL_FILES",
    "MODULE_PREFIX",
    "build",
    "module_name",
    "signature",
    "source_tag",
]

#: The files whose code the ahead-of-time module compiles in (this one: its signatures and compile options).
KERNEL_FILES = ("mic_kernel.py", "kernel_blocks.py", "oic_kernel.py", "impedance_kernel.py", "aot_build.py")

#: The environment variable naming the CPU the build targets (LLVM's name: ``host``, ``skylake``, ...); unset:
#: the architecture's generic CPU (what a wheel for other machines needs).
CPU_ENV = "MIC_PIN_AOT_CPU"

#: The extension module's name, before its source tag.
MODULE_PREFIX = "_aot_kernels_"

#: numba's type of each argument code of :data:`EXPORTS` (``b``: a flag; the rest C-contiguous arrays).
ARG_TYPES = {"f1": "f8[::1]", "f2": "f8[:, ::1]", "f4": "f8[:, :, :, ::1]", "i1": "i8[::1]", "b": "b1"}

_REF = ("f1", "f2", "f1", "f1")  # the reference: position, rotation, twist, acceleration
_OBJ = ("f2", "f1", "f1", "f1", "f2", "f1", "f2")  # H_obj, object twist, xdd_hat, x, M6, F6, I_W
_TICK = "Tuple((f8[::1], i8))"

#: (module, function, numba return type, argument codes) of every exported tick: the types the controllers call
#: the just-in-time kernels with (one specialization whatever the number of arms).
EXPORTS: tuple[tuple[str, str, str, tuple[str, ...]], ...] = (
    ("mic_kernel", "mic_tick", _TICK, (*_REF, *_OBJ, "b", "f1", "i1")),
    ("mic_kernel", "mic_object_tick", "Tuple((f8[::1], f8[::1]))", (*_REF, *_OBJ, "f1", "i1")),
    ("mic_kernel", "mic_ee_tick", "i8", (*_REF, "f2", "f1", "b", "f1", "i1", "f1", "f1")),
    ("oic_kernel", "oic_tick", _TICK, (*_REF, *_OBJ, "b", "f1", "i1")),
    ("oic_kernel", "oic_ee_tick", "i8", ("f2", "f1", "f1", "b", "f1", "i1", "f1", "f1")),
    ("impedance_kernel", "impedance_tick", _TICK, (*_REF, "f1", "b", "f1", "i1", "f4", "b")),
)


def signature(function: str) -> str:
    """Numba's signature of an exported tick (by :data:`EXPORTS`' function name)."""
    for _, fn, ret, args in EXPORTS:
        if fn == function:
            return f"{ret}({', '.join(ARG_TYPES[a] for a in args)})"
    raise KeyError(function)


def source_tag(package_dir: str | os.PathLike[str] | None = None) -> str:
    """The first 16 hex digits of the sha256 over :data:`KERNEL_FILES` (in order) in ``package_dir``.

    Args:
        package_dir: The ``controllers`` package directory (default: this file's).
    """
    root = Path(package_dir) if package_dir is not None else Path(__file__).resolve().parent
    h = hashlib.sha256()
    for name in KERNEL_FILES:
        h.update(name.encode())
        h.update(b"\0")
        h.update((root / name).read_bytes())
    return h.hexdigest()[:16]


def module_name(package_dir: str | os.PathLike[str] | None = None) -> str:
    """The extension module's name for the sources in ``package_dir`` (``_aot_kernels_<tag>``)."""
    return MODULE_PREFIX + source_tag(package_dir)


def _numpy_error_model_flags() -> Any:
    """The compile flags with the kernels' error model (pycc's own default is Python's: raising on x / 0)."""
    from numba.core.compiler import Flags

    class KernelFlags(Flags):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            self.error_model = "numpy"  # type: ignore[assignment]

    return KernelFlags


def build(output_dir: str | os.PathLike[str] | None = None, *, verbose: bool = False) -> Path:
    """Compile every tick of :data:`EXPORTS` into ``output_dir`` (default: the package directory).

    Removes the directory's older ``_aot_kernels_*`` modules first (each is tied to the sources it was built from).

    Returns:
        The path of the extension module written.

    Raises:
        RuntimeError: numba's ahead-of-time compiler failed (its error chained).
    """
    from importlib import import_module

    os.environ.pop("NUMBA_DISABLE_JIT", None)  # (the kernels must be compiled, not run as Python)
    os.environ.pop("NUMBA_BOUNDSCHECK", None)
    import numba.pycc.compiler as pycc_compiler
    from numba.pycc import CC

    package_dir = Path(__file__).resolve().parent
    out = Path(output_dir) if output_dir is not None else package_dir
    out.mkdir(parents=True, exist_ok=True)
    name = module_name(package_dir)
    for old in out.glob(MODULE_PREFIX + "*"):
        if old.name.split(".")[0] != name:
            old.unlink()
    cc = CC(name)
    cc.output_dir = str(out)
    cc.verbose = verbose
    cpu = os.environ.get(CPU_ENV, "").strip()
    if cpu:
        cc.target_cpu = cpu
    pkg = __name__.rpartition(".")[0] or "controllers"
    for mod, fn, _, _ in EXPORTS:
        kernel = getattr(import_module(f"{pkg}.{mod}"), fn)
        cc.export(fn, signature(fn))(kernel.py_func)
    flags = pycc_compiler.Flags
    pycc_compiler.Flags = _numpy_error_model_flags()  # type: ignore[misc]
    try:
        cc.compile()
    except Exception as e:  # numba's errors and the C compiler's
        raise RuntimeError(f"ahead-of-time build of the controllers' ticks failed: {e}") from e
    finally:
        pycc_compiler.Flags = flags  # type: ignore[misc]
    written = sorted(out.glob(name + ".*"))
    if not written:
        raise RuntimeError(f"ahead-of-time build wrote no module {name} into {out}")
    return written[0]


def _main(argv: list[str]) -> int:
    target = build(argv[0] if argv else None, verbose=False)
    print(target)
    return 0


if __name__ == "__main__":  # python -m controllers.aot_build [OUTPUT_DIR]
    sys.exit(_main(sys.argv[1:]))
