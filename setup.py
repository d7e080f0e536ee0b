"""The one build step beyond pyproject.toml: the controllers' compiled ticks, built ahead of time.

``build_ext`` compiles :mod:`controllers.mic_kernel`, :mod:`controllers.oic_kernel` and
:mod:`controllers.impedance_kernel` with numba's ``pycc`` into the extension module ``controllers._aot_kernels_<tag>``
(:mod:`controllers.aot_build`; ``<tag>`` hashes the kernel sources). ``pip install .`` puts it in the wheel,
``pip install -e .`` next to the sources. When the build fails (no C compiler, say) the install goes on without it
and the controllers compile the same ticks just in time (:mod:`controllers.aot`); ``MIC_PIN_AOT_REQUIRED=1`` makes
that failure an error, ``MIC_PIN_AOT=0`` skips the build.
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


def _aot_build() -> Any:
    """:mod:`controllers.aot_build`, imported without running ``controllers/__init__.py`` (which needs Pinocchio)."""
    if "controllers" not in sys.modules:
        pkg = types.ModuleType("controllers")
        pkg.__path__ = [str(ROOT / "controllers")]
        sys.modules["controllers"] = pkg
    import controllers.aot_build as aot_build

    return aot_build


AOT_MODULE = "controllers." + _aot_build().module_name(ROOT / "controllers")


class BuildTicks(build_ext):
    """``build_ext`` that compiles the ticks ahead of time (and any ordinary extension as usual)."""

    def run(self) -> None:
        """Build the ticks (dropped from the extensions when that fails), then any other extension."""
        kept = []
        for ext in self.extensions:
            if ext.name != AOT_MODULE or self._build_ticks(ext):
                kept.append(ext)
        self.extensions = kept
        super().run()

    def build_extension(self, ext: Extension) -> None:
        """Build ``ext`` as setuptools does, except the ticks' module (built in :meth:`run`)."""
        if ext.name != AOT_MODULE:  # (the ticks were built in run())
            super().build_extension(ext)

    def _build_ticks(self, ext: Extension) -> bool:
        if os.environ.get("MIC_PIN_AOT", "1").strip().lower() in _OFF:
            print("mic-pin: MIC_PIN_AOT=0, the compiled ticks are not built ahead of time")
            return False
        inplace, self.inplace = self.inplace, False
        target = Path(self.get_ext_fullpath(ext.name)).parent
        self.inplace = inplace
        print(f"mic-pin: compiling the controllers' ticks ahead of time into {target} (about a minute)")
        try:
            written = _aot_build().build(target)
        except Exception as e:  # a failed build leaves the just-in-time ticks
            if os.environ.get("MIC_PIN_AOT_REQUIRED", "0").strip().lower() not in ("", *_OFF):
                raise
            print(f"mic-pin: WARNING: the ahead-of-time build failed, the ticks will compile on first use: {e}")
            return False
        print(f"mic-pin: wrote {written}")
        return True


setup(
    ext_modules=[Extension(AOT_MODULE, sources=[])],
    cmdclass={"build_ext": BuildTicks},
)
