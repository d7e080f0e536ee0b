"""Build of mic-pin's native modules (C++ against the ``pin`` wheel's headers; optional).

Two pybind11 modules, each one translation unit (:data:`MODULES`):

- ``controllers._arm_batch`` (``controllers/cpp/arm_batch.cpp``): the native arm update of the compiled ticks
  (:mod:`controllers.native`);
- ``mic_pin.sim._plant_step`` (``mic_pin/sim/cpp/plant_step.cpp``): the native plant step of the simulator's run
  loop (:mod:`mic_pin.sim.native`).

``setup.py`` builds them when ``MIC_PIN_NATIVE=1`` (``make install`` sets it) from :func:`extension_kwargs`; a failed
build only warns (``MIC_PIN_NATIVE_REQUIRED=1``: fails), and the controllers and the plant keep their Python paths.
``python -m mic_pin.native_build`` (``make native``) builds both in place, side by side (one compiler process
each), after editing a source or upgrading ``pin``; ``--only controllers._arm_batch`` builds one.

What the build needs (the ``native`` build requirements in ``setup.py``): a C++17 compiler, ``pybind11``, Eigen's
headers (``cmeel-eigen``, which installs them into the same ``cmeel.prefix`` as ``pin``: the ``pin`` wheel ships
Pinocchio's and Boost's headers but not Eigen's; or Debian's ``libeigen3-dev``), and the same ``pin`` as at run time
(models cross into C++ as Pinocchio text archives: the glue refuses a module built against another Pinocchio).
Pinocchio is used header-only (its algorithms are instantiated in the module, so its Model/Data layout never has to
match the wheel's libraries); the one library linked is ``libboost_serialization`` from ``cmeel.prefix/lib``, which
``import pinocchio`` has loaded already. Each translation unit instantiates Pinocchio's joint variant, algorithms
and serialisation: minutes of compile time and a few GB of compiler memory.

This module imports neither Pinocchio nor NumPy (the build environment may hold only the build requirements).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import sysconfig
import time
from pathlib import Path
from typing import Any

__all__ = [
    "MODULES",
    "PIN_DEFINES",
    "SHARED_INCLUDE",
    "cmeel_prefix",
    "command",
    "eigen_include",
    "extension_kwargs",
    "output_path",
]

#: Each native module's import name and its C++ source, relative to the checkout (setuptools refuses absolute
#: source paths).
MODULES = {
    "controllers._arm_batch": "controllers/cpp/arm_batch.cpp",
    "mic_pin.sim._plant_step": "mic_pin/sim/cpp/plant_step.cpp",
}

# pinocchio::pinocchio_headers' INTERFACE_COMPILE_DEFINITIONS (cmeel.prefix/lib/cmake/pinocchio/pinocchioTargets.cmake):
# the joint variant has more than 20 alternatives, so Boost's MPL/Fusion limits must be raised as the wheel's are
PIN_DEFINES = (
    "BOOST_MPL_LIMIT_LIST_SIZE=30",
    "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
    "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
    "BOOST_FUSION_INVOKE_MAX_ARITY=12",
)

_FLAGS = ("-std=c++17", "-O3", "-g0", "-fvisibility=hidden", "-w")  # (-g0 after Python's own -g: no debug info)
_ROOT = Path(__file__).resolve().parent.parent

#: The modules' shared header folder (``model_cache.hpp``), relative to the checkout.
SHARED_INCLUDE = "mic_pin/cpp"


def cmeel_prefix() -> Path:
    """``site-packages/cmeel.prefix`` on ``sys.path`` where ``pin`` put its headers.

    Raises:
        FileNotFoundError: no ``cmeel.prefix/include/pinocchio`` (``pin`` not installed).
    """
    for p in map(Path, sys.path):
        c = p / "cmeel.prefix"
        if (c / "include" / "pinocchio").is_dir():
            return c
    raise FileNotFoundError("cmeel.prefix/include/pinocchio not found on sys.path: is the pip package `pin` installed?")


def eigen_include(prefix: Path) -> Path:
    """Eigen's headers: ``cmeel-eigen``'s (in ``prefix``) first, then the system's.

    Raises:
        FileNotFoundError: neither has ``Eigen/Core``.
    """
    for c in (prefix / "include" / "eigen3", Path("/usr/include/eigen3")):
        if (c / "Eigen" / "Core").is_file():
            return c
    raise FileNotFoundError("Eigen's headers not found: pip install cmeel-eigen (or apt-get install libeigen3-dev)")


def _paths() -> tuple[str, Path, Path]:
    """pybind11's include directory, ``cmeel.prefix`` and Eigen's include directory.

    Raises:
        ImportError: pybind11 missing.
        FileNotFoundError: Pinocchio's or Eigen's headers missing.
    """
    import pybind11

    prefix = cmeel_prefix()
    return pybind11.get_include(), prefix, eigen_include(prefix)


def _source(module: str) -> str:
    """``module``'s source (:data:`MODULES`).

    Raises:
        KeyError: not one of mic-pin's native modules (names them).
    """
    try:
        return MODULES[module]
    except KeyError:
        raise KeyError(f"unknown native module {module!r}; valid: {sorted(MODULES)}") from None


def extension_kwargs(module: str) -> dict[str, Any]:
    """``module``'s build as setuptools ``Extension`` keyword arguments (``setup.py``).

    Raises:
        KeyError: not one of :data:`MODULES`.
        ImportError, FileNotFoundError: a build requirement is missing (:func:`_paths`).
    """
    source = _source(module)
    pyb, prefix, eigen = _paths()
    lib = str(prefix / "lib")
    return {
        "sources": [source],
        "depends": [f"{SHARED_INCLUDE}/model_cache.hpp"],
        "include_dirs": [SHARED_INCLUDE, pyb, str(prefix / "include"), str(eigen)],
        "define_macros": [(*d.split("=", 1),) if "=" in d else (d, None) for d in PIN_DEFINES] + [("NDEBUG", None)],
        "libraries": ["boost_serialization"],
        "library_dirs": [lib],
        "runtime_library_dirs": [lib],
        "extra_compile_args": list(_FLAGS),
        "language": "c++",
    }


def command(module: str, out: Path) -> list[str]:
    """The one compiler command that builds ``module`` at ``out`` (what :func:`extension_kwargs` asks setuptools)."""
    source = _source(module)
    pyb, prefix, eigen = _paths()
    lib = prefix / "lib"
    cmd = [os.environ.get("CXX", "c++"), *_FLAGS, "-DNDEBUG", "-shared", "-fPIC"]
    cmd += [f"-D{d}" for d in PIN_DEFINES]
    cmd += [f"-I{_ROOT / SHARED_INCLUDE}", f"-I{pyb}", f"-I{sysconfig.get_paths()['include']}"]
    cmd += [f"-isystem{prefix / 'include'}", f"-isystem{eigen}"]
    cmd += [str(_ROOT / source), "-o", str(out), f"-L{lib}", "-lboost_serialization", f"-Wl,-rpath,{lib}"]
    return cmd


def output_path(module: str) -> Path:
    """Where an in-place build puts ``module`` (next to its package's sources)."""
    *package, name = module.split(".")
    return _ROOT.joinpath(*package) / (name + str(sysconfig.get_config_var("EXT_SUFFIX")))


def main(argv: list[str] | None = None) -> None:
    """Build the native modules in place, side by side; prints each command and wall time.

    Raises:
        SystemExit: a compiler failed (its exit status).
    """
    ap = argparse.ArgumentParser(prog="python -m mic_pin.native_build", description=__doc__.split("\n")[0])
    ap.add_argument("--only", action="append", choices=sorted(MODULES), help="build only this module (repeatable)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    running = []
    for module in args.only or list(MODULES):
        cmd = command(module, output_path(module))
        print(" ".join(cmd), flush=True)
        running.append((module, subprocess.Popen(cmd)))
    failed = 0
    for module, proc in running:
        rc = proc.wait()
        print(f"{module}: {'built' if rc == 0 else f'FAILED ({rc})'} after {time.perf_counter() - t0:.1f} s")
        failed = failed or rc
    if failed:
        raise SystemExit(failed)


if __name__ == "__main__":  # python -m mic_pin.native_build
    main()
