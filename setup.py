"""The one build step beyond pyproject.toml: mic-pin's numba kernels, built ahead of time (:mod:`mic_pin.aot`).

``build_ext`` compiles two kernel sets with numba's ``pycc``: the controllers' ticks (:mod:`controllers.aot_build`,
into ``controllers._aot_kernels_<tag>``) and the plant's stage kernels (:mod:`mic_pin.sim.aot_build`, into
``mic_pin.sim._aot_kernels_<tag>``; ``<tag>`` hashes each set's sources). ``pip install .`` puts them in the wheel,
``pip install -e .`` next to the sources. When a build fails (no C compiler, say) the install goes on without it
and the same kernels compile just in time on first use; ``MIC_PIN_AOT_REQUIRED=1`` makes that failure an error,
``MIC_PIN_AOT=0`` skips the builds.

``MIC_PIN_NATIVE=1`` (``make install`` sets it) also builds the native modules (C++ against the ``pin`` wheel's
headers, :mod:`mic_pin.native_build`; a few minutes and a few GB of compiler memory each): the arm update
``controllers._arm_batch`` and the plant step ``mic_pin.sim._plant_step``, adding their build requirements
(pybind11, cmeel-eigen, pin) to the build environment. A failed build only warns (the controllers keep the Python arm
update, :mod:`controllers.native`; the plant its Python step, :mod:`mic_pin.sim.native`);
``MIC_PIN_NATIVE_REQUIRED=1`` makes it an error.
"""

from __future__ import annotations

import os
import sys
import types
from pathlib import Path
from typing import Any

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

ROOT = Path(__file__).resolve().parent
_OFF = ("0", "false", "no", "off")


def _kernel_sets() -> list[Any]:
    """The kernel sets (:data:`controllers.aot_build.KERNELS`, :data:`mic_pin.sim.aot_build.KERNELS`).

    Imported without running ``controllers/__init__.py`` or ``mic_pin/sim/__init__.py`` (which need Pinocchio).
    """
    for name, folder in (("controllers", ROOT / "controllers"), ("mic_pin.sim", ROOT / "mic_pin" / "sim")):
        if name not in sys.modules:
            pkg = types.ModuleType(name)
            pkg.__path__ = [str(folder)]
            sys.modules[name] = pkg
    sys.path.insert(0, str(ROOT))  # (mic_pin itself: its __init__ imports only its exceptions)
    from importlib import import_module

    return [import_module(f"{name}.aot_build").KERNELS for name in ("controllers", "mic_pin.sim")]


def _on(name: str) -> bool:
    return os.environ.get(name, "0").strip().lower() not in ("", *_OFF)


KERNEL_SETS = {f"{k.package}.{k.module_name()}": k for k in _kernel_sets()}
NATIVE = _on("MIC_PIN_NATIVE")
# the native module's build requirements (setuptools' build backend adds setup_requires to the build environment);
# pin: the run time's own (the models cross as Pinocchio text archives: controllers.native refuses another version)
NATIVE_REQUIRES = ["pybind11>=2.12", "cmeel-eigen>=3.4", "pin>=3.0"]


def _native_build() -> Any:
    """:mod:`mic_pin.native_build` (imports neither Pinocchio nor NumPy)."""
    from importlib import import_module

    return import_module("mic_pin.native_build")


NATIVE_MODULES = list(_native_build().MODULES)


def _native_extension(module: str) -> Extension:
    """The native ``module`` (:func:`mic_pin.native_build.extension_kwargs`), or a placeholder to report.

    A placeholder (no sources) when a build requirement is missing: :meth:`BuildTicks.build_extension` warns.
    """
    try:
        return Extension(module, **_native_build().extension_kwargs(module))
    except (ImportError, FileNotFoundError) as e:
        ext = Extension(module, sources=[])
        ext.missing = str(e)  # type: ignore[attr-defined]
        return ext


class BuildTicks(build_ext):
    """``build_ext`` that compiles the kernel sets ahead of time (and any ordinary extension as usual)."""

    def run(self) -> None:
        """Build the kernel sets (each dropped from the extensions when its build fails), then the others."""
        kept = []
        for ext in self.extensions:
            if ext.name not in KERNEL_SETS or self._build_kernels(ext):
                kept.append(ext)
        self.extensions = kept
        if self.parallel is None and NATIVE:  # the native modules' compilers side by side (one per core)
            self.parallel = min(len(NATIVE_MODULES), os.cpu_count() or 1)
        super().run()

    def build_extension(self, ext: Extension) -> None:
        """Build ``ext`` as setuptools does, except the kernel sets' modules (built in :meth:`run`).

        A native module's failure only warns, unless ``MIC_PIN_NATIVE_REQUIRED=1``.
        """
        if ext.name in KERNEL_SETS:
            return
        if ext.name not in NATIVE_MODULES:
            super().build_extension(ext)
            return
        print(f"mic-pin: compiling the native module {ext.name} (C++ against pin's headers: a few minutes)")
        try:
            missing = getattr(ext, "missing", None)
            if missing is not None:
                raise RuntimeError(f"a build requirement is missing: {missing}")
            super().build_extension(ext)
        except Exception as e:  # (no C++ compiler, say): the Python arm update stays
            if _on("MIC_PIN_NATIVE_REQUIRED"):
                raise
            print(f"mic-pin: WARNING: the native module {ext.name} is not built, its Python path stays: {e}")

    def _build_kernels(self, ext: Extension) -> bool:
        kset = KERNEL_SETS[ext.name]
        if os.environ.get("MIC_PIN_AOT", "1").strip().lower() in _OFF:
            print(f"mic-pin: MIC_PIN_AOT=0, {kset.package}'s kernels are not built ahead of time")
            return False
        inplace, self.inplace = self.inplace, False
        target = Path(self.get_ext_fullpath(ext.name)).parent
        self.inplace = inplace
        print(f"mic-pin: compiling {kset.package}'s kernels ahead of time into {target} (about a minute)")
        try:
            written = kset.build(target)
        except Exception as e:  # a failed build leaves the just-in-time kernels
            if _on("MIC_PIN_AOT_REQUIRED"):
                raise
            print(f"mic-pin: WARNING: the ahead-of-time build failed, the kernels will compile on first use: {e}")
            return False
        print(f"mic-pin: wrote {written}")
        return True


setup(
    ext_modules=[Extension(name, sources=[]) for name in KERNEL_SETS]
    + ([_native_extension(m) for m in NATIVE_MODULES] if NATIVE else []),
    cmdclass={"build_ext": BuildTicks},
    setup_requires=NATIVE_REQUIRES if NATIVE else [],
)
