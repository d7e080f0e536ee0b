"""Kernels compiled ahead of time: one extension module per kernel set, built at install, loaded when current.

mic-pin's numba kernels (the controllers' ticks, :mod:`controllers.aot_build`; the plant's stage arithmetic,
:mod:`mic_pin.sim.aot_build`) are compiled at install time by numba's ``pycc`` (``setup.py``'s ``build_ext``
calls :meth:`KernelSet.build`) into an extension module ``<package>/_aot_kernels_<tag>``, which needs neither numba
nor LLVM to load: a process's first call compiles nothing. ``<tag>`` hashes the kernel set's source files and this
one (:meth:`KernelSet.tag`), so :meth:`KernelSet.load` finds a module only for the sources beside it; after an edit
(or without a build) the callers use numba's just-in-time dispatchers, as before (``make kernels`` rebuilds).

Each exported function has one signature (:class:`Export`, argument codes of :data:`ARG_TYPES`) and is compiled
with the just-in-time kernels' options: NumPy's error model (a division by zero gives inf or NaN, which the callers'
finiteness checks catch), no bounds checks, and code for the building machine's CPU, as numba's JIT would make
(``MIC_PIN_AOT_CPU=generic`` for a wheel that other machines of the architecture will run). The module's name
carries its CPU (:func:`cpu_suffix`: a host build is loaded only on a machine with the same CPU name and
features; a generic one anywhere), so a shared install on machines of other CPUs falls back to the JIT instead of
running instructions the CPU lacks. An exported function does not check its arguments (it reads the memory as
declared): callers pass only their own buffers, and ``MIC_PIN_AOT=strict`` (the test suite's mode) wraps each
in a check of every argument (:func:`strict`).

Environment (:func:`disabled_reason`): ``MIC_PIN_AOT=0`` turns the modules off; numba's ``NUMBA_DISABLE_JIT=1`` and
``NUMBA_BOUNDSCHECK=1`` (modes for testing the kernels, which a module built ahead of time does not have) too.
Importing this module imports neither numba nor a kernel.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "ARG_TYPES",
    "CPU_ENV",
    "ENV",
    "MODULE_PREFIX",
    "Export",
    "KernelSet",
    "arg_code",
    "cpu_suffix",
    "disabled_reason",
    "strict",
    "strict_mode",
]

#: The environment variable that turns the ahead-of-time modules off (``0``) or checks their calls (``strict``).
ENV = "MIC_PIN_AOT"
#: The environment variable naming the CPU a build targets: unset or ``host`` (this machine's CPU, the default),
#: ``generic`` (the architecture's generic CPU: a wheel for other machines), or an LLVM CPU name (``skylake``, ...).
CPU_ENV = "MIC_PIN_AOT_CPU"
#: An extension module's name, before its source tag.
MODULE_PREFIX = "_aot_kernels_"

#: numba's type of each argument code (arrays C-contiguous; ``f``, ``i``, ``b`` scalars; ``t9`` a 9-tuple of floats).
ARG_TYPES = {
    "f1": "f8[::1]",
    "f2": "f8[:, ::1]",
    "f3": "f8[:, :, ::1]",
    "f4": "f8[:, :, :, ::1]",
    "i1": "i8[::1]",
    "b1": "b1[::1]",
    "f": "f8",
    "i": "i8",
    "b": "b1",
    "t9": "UniTuple(f8, 9)",
}

_OFF = ("0", "false", "no", "off")
_ARRAYS = {
    (np.dtype(np.float64), 1): "f1",
    (np.dtype(np.float64), 2): "f2",
    (np.dtype(np.float64), 3): "f3",
    (np.dtype(np.float64), 4): "f4",
    (np.dtype(np.int64), 1): "i1",
    (np.dtype(np.bool_), 1): "b1",
}


@dataclass(frozen=True)
class Export:
    """One function of a kernel set's module.

    Attributes:
        module: The kernel's module, relative to the set's package (``"mic_kernel"``).
        function: The kernel's name there (a numba dispatcher).
        returns: numba's return type (``"i8"``, ``"none"``, ``"Tuple((f8[::1], i8))"``).
        args: The argument codes (keys of :data:`ARG_TYPES`).
    """

    module: str
    function: str
    returns: str
    args: tuple[str, ...]

    def signature(self) -> str:
        """Numba's signature string."""
        return f"{self.returns}({', '.join(ARG_TYPES[a] for a in self.args)})"


def arg_code(x: Any) -> str | None:
    """The :data:`ARG_TYPES` code of a value (None for a type no export takes; a bool is ``b``, never ``i``)."""
    if isinstance(x, np.ndarray):
        return _ARRAYS.get((x.dtype, x.ndim)) if x.flags.c_contiguous else None
    if isinstance(x, (bool, np.bool_)):
        return "b"
    if isinstance(x, (int, np.integer)):
        return "i"
    if isinstance(x, (float, np.floating)):
        return "f"
    if isinstance(x, tuple) and len(x) == 9 and all(isinstance(e, (float, np.floating)) for e in x):
        return "t9"
    return None


def cpu_suffix(cpu: str | None = None) -> str:
    """The module-name suffix of a build for ``cpu`` (default: :data:`CPU_ENV`, unset meaning ``host``).

    ``generic``, an LLVM CPU name as given, or for ``host`` ``host`` and 8 hex digits of a hash of this machine's
    CPU name and features (LLVM's, as numba sees them): a module built for one machine's CPU is never loaded on
    another's (its code could use instructions that one lacks).
    """
    name = (cpu if cpu is not None else os.environ.get(CPU_ENV, "")).strip() or "host"
    if name != "host":
        return "".join(c if c.isalnum() else "_" for c in name)
    return "host" + _host_cpu_hash()


@functools.lru_cache(maxsize=1)
def _host_cpu_hash() -> str:
    from llvmlite import binding as llvm

    what = f"{llvm.get_host_cpu_name()}:{llvm.get_host_cpu_features().flatten()}"
    return hashlib.sha256(what.encode()).hexdigest()[:8]


def strict_mode() -> bool:
    """True with ``MIC_PIN_AOT=strict``."""
    return os.environ.get(ENV, "").strip().lower() == "strict"


def disabled_reason() -> str | None:
    """Why the environment rules the ahead-of-time modules out (see the module doc), else None."""
    if os.environ.get(ENV, "1").strip().lower() in _OFF:
        return f"{ENV}=0"
    for var, what in (("NUMBA_DISABLE_JIT", "the kernels run as Python"), ("NUMBA_BOUNDSCHECK", "bounds-checked")):
        if os.environ.get(var, "0").strip() not in ("", "0"):
            return f"{var}={os.environ[var].strip()} ({what})"
    return None


def strict(function: Callable[..., Any], export: Export) -> Callable[..., Any]:
    """``function`` behind a check of every argument against ``export``'s declared codes.

    Raises (the wrapper):
        TypeError: a wrong number of arguments, or one of another type (naming its position and both types).
    """
    codes, name = export.args, export.function

    def checked(*args: Any) -> Any:
        if len(args) != len(codes):
            raise TypeError(f"{name}: {len(args)} arguments, declared {len(codes)}")
        for k, (a, code) in enumerate(zip(args, codes)):
            got = arg_code(a)
            if got != code:
                what = (
                    f"{a.dtype} {a.ndim}-D C={a.flags.c_contiguous}" if isinstance(a, np.ndarray) else type(a).__name__
                )
                raise TypeError(f"{name}: argument {k} is {what}, declared {ARG_TYPES[code]}")
        return function(*args)

    return checked


@dataclass(frozen=True)
class KernelSet:
    """A package's kernels compiled into one ahead-of-time module.

    Attributes:
        package: The package (``"controllers"``, ``"mic_pin.sim"``); the module lives in it.
        directory: The package's directory.
        files: The source files (in ``directory``) whose code the module compiles in; with this file they make the
            tag.
        exports: The exported functions.
    """

    package: str
    directory: Path
    files: tuple[str, ...]
    exports: tuple[Export, ...]

    def tag(self, directory: str | os.PathLike[str] | None = None) -> str:
        """The first 16 hex digits of the sha256 over the set's files and this one.

        Args:
            directory: Where the set's :attr:`files` are (default :attr:`directory`).
        """
        root = Path(directory) if directory is not None else self.directory
        h = hashlib.sha256()
        for path in [root / name for name in self.files] + [Path(__file__)]:
            h.update(path.name.encode())
            h.update(b"\0")
            h.update(path.read_bytes())
        return h.hexdigest()[:16]

    def module_name(self, cpu: str | None = None) -> str:
        """The module's name for the sources in :attr:`directory` and a CPU (``_aot_kernels_<tag>_<cpu>``).

        Args:
            cpu: :func:`cpu_suffix`'s value (default: the one :data:`CPU_ENV` asks for).
        """
        return f"{MODULE_PREFIX}{self.tag()}_{cpu or cpu_suffix()}"

    def export(self, function: str) -> Export:
        """The export of ``function``."""
        for e in self.exports:
            if e.function == function:
                return e
        raise KeyError(function)

    def build(self, output_dir: str | os.PathLike[str] | None = None, *, verbose: bool = False) -> Path:
        """Compile every export into ``output_dir`` (default :attr:`directory`), removing its older modules first.

        Returns:
            The path of the module written.

        Raises:
            RuntimeError: numba's ahead-of-time compiler failed (its error chained).
        """
        os.environ.pop("NUMBA_DISABLE_JIT", None)  # (the kernels must be compiled, not run as Python)
        os.environ.pop("NUMBA_BOUNDSCHECK", None)
        import numba.pycc.compiler as pycc_compiler
        from numba.core.compiler import Flags
        from numba.pycc import CC

        class KernelFlags(Flags):  # the kernels' error model (pycc's default is Python's: raising on x / 0)
            def __init__(self, *args: Any, **kwargs: Any) -> None:
                super().__init__(*args, **kwargs)
                self.error_model = "numpy"  # type: ignore[assignment]

        out = Path(output_dir) if output_dir is not None else self.directory
        out.mkdir(parents=True, exist_ok=True)
        name = self.module_name()
        for old in out.glob(MODULE_PREFIX + "*"):
            if old.name.split(".")[0] != name:
                old.unlink()
        cc = CC(name)
        cc.output_dir = str(out)
        cc.verbose = verbose
        cpu = os.environ.get(CPU_ENV, "").strip() or "host"
        if cpu != "generic":
            cc.target_cpu = cpu
        for e in self.exports:
            kernel = getattr(importlib.import_module(f"{self.package}.{e.module}"), e.function)
            cc.export(e.function, e.signature())(kernel.py_func)
        flags = pycc_compiler.Flags
        pycc_compiler.Flags = KernelFlags  # type: ignore[misc]
        try:
            cc.compile()
        except Exception as err:  # numba's errors and the C compiler's
            raise RuntimeError(f"ahead-of-time build of {self.package}'s kernels failed: {err}") from err
        finally:
            pycc_compiler.Flags = flags  # type: ignore[misc]
        written = sorted(out.glob(name + ".*"))
        if not written:
            raise RuntimeError(f"ahead-of-time build wrote no module {name} into {out}")
        return written[0]

    def load(self) -> tuple[Any, str | None]:
        """(the module, None) when one matches the sources, else (None, why not). Cached per process."""
        return _load(self)

    def functions(self, names: Sequence[str]) -> tuple[list[Callable[..., Any]] | None, str | None]:
        """The module's functions ``names`` (behind :func:`strict` with ``MIC_PIN_AOT=strict``), or (None, why not).

        Honours :func:`disabled_reason`.
        """
        why = disabled_reason()
        if why is not None:
            return None, why
        module, why = self.load()
        if module is None:
            return None, why
        fns = [getattr(module, n) for n in names]
        if strict_mode():
            fns = [strict(f, self.export(n)) for f, n in zip(fns, names)]
        return fns, None


@functools.lru_cache(maxsize=8)
def _load(kset: KernelSet) -> tuple[Any, str | None]:
    """This CPU's build of the set (:func:`cpu_suffix`), else its generic build, else (None, why not)."""
    try:
        names = [kset.module_name(), kset.module_name("generic")]
    except OSError as e:  # a kernel source missing (an install without sources)
        return None, f"kernel sources unreadable ({e})"
    why = ""
    for name in dict.fromkeys(names):
        full = f"{kset.package}.{name}"
        try:
            return importlib.import_module(full), None
        except ImportError as e:
            if getattr(e, "name", None) != full:
                return None, f"ahead-of-time module {full} unloadable ({e})"
            why = why or full
    return None, f"no ahead-of-time build of these kernel sources for this CPU ({why}; `make kernels` builds it)"
