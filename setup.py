"""The one build step beyond pyproject.toml: mic-pin's numba kernels, built ahead of time (:mod:`mic_pin.aot`).

``build_ext`` compiles two kernel sets with numba's ``pycc``: the controllers' ticks (:mod:`controllers.aot_build`,
into ``controllers._aot_kernels_<tag>``) and the plant's stage kernels (:mod:`mic_pin.sim.aot_build`, into
``mic_pin.sim._aot_kernels_<tag>``; ``<tag>`` hashes each set's sources). ``pip install .`` puts them in the wheel,
``pip install -e .`` next to the sources. When a build fails (no C compiler, say) the install goes on without it
and the same kernels compile just in time on first use; ``MIC_PIN_AOT_REQUIRED=1`` makes that failure an error,
``MIC_PIN_AOT=0`` skips the builds.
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


KERNEL_SETS = {f"{k.package}.{k.module_name()}": k for k in _kernel_sets()}


class BuildTicks(build_ext):
    """``build_ext`` that compiles the kernel sets ahead of time (and any ordinary extension as usual)."""

    def run(self) -> None:
        """Build the kernel sets (each dropped from the extensions when its build fails), then the others."""
        kept = []
        for ext in self.extensions:
            if ext.name not in KERNEL_SETS or self._build_kernels(ext):
                kept.append(ext)
        self.extensions = kept
        super().run()

    def build_extension(self, ext: Extension) -> None:
        """Build ``ext`` as setuptools does, except the kernel sets' modules (built in :meth:`run`)."""
        if ext.name not in KERNEL_SETS:
            super().build_extension(ext)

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
            if os.environ.get("MIC_PIN_AOT_REQUIRED", "0").strip().lower() not in ("", *_OFF):
                raise
            print(f"mic-pin: WARNING: the ahead-of-time build failed, the kernels will compile on first use: {e}")
            return False
        print(f"mic-pin: wrote {written}")
        return True


setup(
    ext_modules=[Extension(name, sources=[]) for name in KERNEL_SETS],
    cmdclass={"build_ext": BuildTicks},
)
