"""Build of the native arm update, ``controllers._arm_batch`` (C++ against the ``pin`` wheel's headers; optional).

``setup.py`` builds it when ``MIC_PIN_NATIVE=1`` (``make install`` sets it) from :func:`extension_kwargs`; a failed
build only warns (``MIC_PIN_NATIVE_REQUIRED=1``: fails), and the controllers keep the Python arm update
(:mod:`controllers.native`). ``python -m controllers.native_build`` (``make native``) builds it in place, after
editing ``controllers/cpp/arm_batch.cpp`` or upgrading ``pin``.

What the build needs (the ``native`` build requirements in ``setup.py``): a C++17 compiler, ``pybind11``, Eigen's
headers (``cmeel-eigen``, which installs them into the same ``cmeel.prefix`` as ``pin``: the ``pin`` wheel ships
Pinocchio's and Boost's headers but not Eigen's; or Debian's ``libeigen3-dev``), and the same ``pin`` as at run time
(the arms' models cross into C++ as Pinocchio text archives: :mod:`controllers.native` refuses a module built
against another Pinocchio). Pinocchio is used header-only (its algorithms are instantiated in the module, so its
Model/Data layout never has to match the wheel's libraries); the one library linked is ``libboost_serialization``
from ``cmeel.prefix/lib``, which ``import pinocchio`` has loaded already. The translation unit instantiates
Pinocchio's joint variant, algorithms and serialisation: minutes of compile time and a few GB of compiler memory.

This module imports neither Pinocchio nor NumPy (the build environment may hold only the build requirements).
"""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import time
from pathlib import Path
from typing import Any

__all__ = ["MODULE", "PIN_DEFINES", "SOURCE", "cmeel_prefix", "command", "eigen_include", "extension_kwargs"]

#: The extension module's import name.
MODULE = "controllers._arm_batch"

#: The C++ source, relative to the checkout (setuptools refuses absolute source paths).
SOURCE = "controllers/cpp/arm_batch.cpp"

# pinocchio::pinocchio_headers' INTERFACE_COMPILE_DEFINITIONS (cmeel.prefix/lib/cmake/pinocchio/pinocchioTargets.cmake):
# the joint variant has more than 20 alternatives, so Boost's MPL/Fusion limits must be raised as the wheel's are
PIN_DEFINES = (
    "BOOST_MPL_LIMIT_LIST_SIZE=30",
    "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
    "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
    "BOOST_FUSION_INVOKE_MAX_ARITY=12",
)

_FLAGS = ("-std=c++17", "-O3", "-g0", "-fvisibility=hidden", "-w")  # (-g0 after Python's own -g: no debug info)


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


def extension_kwargs() -> dict[str, Any]:
    """The module's build as setuptools ``Extension`` keyword arguments (``setup.py``).

    Raises:
        ImportError, FileNotFoundError: a build requirement is missing (:func:`_paths`).
    """
    pyb, prefix, eigen = _paths()
    lib = str(prefix / "lib")
    return {
        "sources": [SOURCE],
        "include_dirs": [pyb, str(prefix / "include"), str(eigen)],
        "define_macros": [(*d.split("=", 1),) if "=" in d else (d, None) for d in PIN_DEFINES] + [("NDEBUG", None)],
        "libraries": ["boost_serialization"],
        "library_dirs": [lib],
        "runtime_library_dirs": [lib],
        "extra_compile_args": list(_FLAGS),
        "language": "c++",
    }


def command(out: Path) -> list[str]:
    """The one compiler command that builds the module at ``out`` (what :func:`extension_kwargs` asks setuptools)."""
    pyb, prefix, eigen = _paths()
    lib = prefix / "lib"
    root = Path(__file__).resolve().parent.parent
    cmd = [os.environ.get("CXX", "c++"), *_FLAGS, "-DNDEBUG", "-shared", "-fPIC"]
    cmd += [f"-D{d}" for d in PIN_DEFINES]
    cmd += [f"-I{pyb}", f"-I{sysconfig.get_paths()['include']}", f"-isystem{prefix / 'include'}", f"-isystem{eigen}"]
    cmd += [str(root / SOURCE), "-o", str(out), f"-L{lib}", "-lboost_serialization", f"-Wl,-rpath,{lib}"]
    return cmd


def main() -> None:
    """Build the module in place (``controllers/_arm_batch<EXT_SUFFIX>``); prints the command and the wall time."""
    out = Path(__file__).resolve().parent / ("_arm_batch" + str(sysconfig.get_config_var("EXT_SUFFIX")))
    cmd = command(out)
    print(" ".join(cmd))
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    print(f"built {out} in {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":  # python -m controllers.native_build
    main()
