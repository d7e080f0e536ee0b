"""Packaging: the wheel's package list covers the tree, ships urdf/ and benchmarks/, one version source.

The full check (the wheel installed into a fresh venv outside the checkout, running ``load_robot`` for every robot,
``mic-pin paper example2 --fast``, ``mic-pin demo --fast`` and ``mic-pin bench arm``) is ``.ci/wheel_smoke.sh``,
which CI runs; here the wheel is only built and its file list checked.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import pytest

import mic_pin
from mic_pin.apps.cli import BENCHMARKS, benchmark_script
from mic_pin.core.robots import ROBOTS, project_urdf_dir

tomllib = pytest.importorskip("tomllib")

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def pyproject() -> dict[str, Any]:
    data: dict[str, Any] = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    return data


def _package_dirs(pyproject: dict[str, Any]) -> dict[str, Path]:
    """Package name -> its source folder, as setuptools maps it."""
    setup = pyproject["tool"]["setuptools"]
    mapping = setup.get("package-dir", {})
    return {p: ROOT / mapping.get(p, p.replace(".", "/")) for p in setup["packages"]}


def test_every_package_folder_is_listed(pyproject: dict[str, Any]) -> None:
    listed = set(pyproject["tool"]["setuptools"]["packages"])
    found = {
        ".".join(init.parent.relative_to(ROOT).parts)
        for top in ("mic_pin", "controllers")
        for init in (ROOT / top).rglob("__init__.py")
        if "__pycache__" not in init.parts
    }
    assert found - listed == set(), "packages missing from [tool.setuptools] packages in pyproject.toml"
    for name, folder in _package_dirs(pyproject).items():
        assert folder.is_dir(), f"{name} -> {folder} does not exist"


def test_urdf_and_benchmarks_are_package_data(pyproject: dict[str, Any]) -> None:
    dirs = _package_dirs(pyproject)
    assert dirs["mic_pin.urdf"] == ROOT / "urdf" and dirs["mic_pin.benchmarks"] == ROOT / "benchmarks"
    data = pyproject["tool"]["setuptools"]["package-data"]
    assert "*.urdf" in data["mic_pin.urdf"]
    project_urdfs = {spec.urdf for spec in ROBOTS.values() if spec.source == "project"}
    assert project_urdfs and all((ROOT / "urdf" / u).is_file() for u in project_urdfs)
    for name in BENCHMARKS:  # `mic-pin bench NAME` finds every script it offers (the checkout's, here)
        assert benchmark_script(name).is_file()
        assert (ROOT / "benchmarks" / f"bench_{name}.py").is_file()


def test_checkout_finds_its_own_urdf_folder() -> None:
    assert project_urdf_dir().resolve() == (ROOT / "urdf").resolve()


def test_one_version_source(pyproject: dict[str, Any]) -> None:
    project = pyproject["project"]
    assert "version" not in project and "version" in project["dynamic"]
    assert pyproject["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "mic_pin.__version__"}
    assert re.fullmatch(r"\d+\.\d+\.\d+(\.dev\d+|rc\d+)?", mic_pin.__version__)
    changelog = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    release = mic_pin.__version__.split(".dev")[0]
    assert f"## [{release}]" in changelog


def test_license_file_is_shipped(pyproject: dict[str, Any]) -> None:
    assert pyproject["project"]["license"] == "BSD-3-Clause"
    assert "LICENSE" in pyproject["project"]["license-files"]
    assert "BSD 3-Clause License" in (ROOT / "LICENSE").read_text(encoding="utf-8")


def test_core_dependencies_are_imported(pyproject: dict[str, Any]) -> None:
    """Every core dependency is imported by the library (mic_pin/, controllers/) or is data it loads."""
    imports = {
        "pin": "pinocchio",
        "numpy": "numpy",
        "scipy": "scipy",
        "qpsolvers[osqp]": "qpsolvers",
        "osqp": "osqp",
        "meshcat": "meshcat",
        "matplotlib": "matplotlib",
        "tqdm": "tqdm",
        "numba": "numba",
        "pin-pink": "pink",  # mic_pin.core.ik
        "tomli": "tomli",  # Python 3.10 only (tomllib from 3.11): task and sweep files
    }
    data_only = {"example-robot-data"}  # robot descriptions found by mic_pin.core.robots, no Python import
    data_only |= {"daqp"}  # the IK's QP backend, called by name through qpsolvers (mic_pin.core.ik._SOLVERS)
    text = "\n".join(
        p.read_text(encoding="utf-8") for top in ("mic_pin", "controllers") for p in (ROOT / top).rglob("*.py")
    )
    for dep in pyproject["project"]["dependencies"]:
        name = re.split(r"[<>=!~ ]", dep, maxsplit=1)[0]
        if name in data_only:
            continue
        assert name in imports, f"unexpected core dependency {dep}"
        module = imports[name]
        assert re.search(rf"^\s*(import|from) {module}\b", text, re.M), f"{dep}: {module} is never imported"


@pytest.mark.slow
def test_wheel_ships_urdf_and_benchmarks(tmp_path: Path) -> None:
    pytest.importorskip("build")
    staging = ROOT / "build"  # setuptools' staging folder in the checkout: removed again unless it was there
    had_staging = staging.exists()
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "build", "--wheel", "--outdir", str(tmp_path), str(ROOT)],
            capture_output=True,
            text=True,
            check=False,
        )
    finally:
        if not had_staging:
            shutil.rmtree(staging, ignore_errors=True)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    (wheel,) = tmp_path.glob("mic_pin-*.whl")
    assert wheel.name.startswith(f"mic_pin-{mic_pin.__version__}-")
    names = set(zipfile.ZipFile(wheel).namelist())
    for u in ("planar_arm_1.urdf", "planar_arm_2.urdf"):
        assert f"mic_pin/urdf/{u}" in names
    for b in BENCHMARKS:
        assert f"mic_pin/benchmarks/bench_{b}.py" in names
    assert "controllers/mic_kernel.py" in names and "mic_pin/py.typed" in names
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    assert not any(n.startswith(("tests/", "notebooks/")) for n in names)


def test_pre_commit_runs_the_lint_checks() -> None:
    yaml = pytest.importorskip("yaml")
    config = yaml.safe_load((ROOT / ".pre-commit-config.yaml").read_text(encoding="utf-8"))
    hooks = {h["id"]: h for repo in config["repos"] for h in repo["hooks"]}
    assert {"ruff-check", "ruff-format", "mypy", "lint-imports"} <= set(hooks)
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    for command in ("ruff check", "ruff format --check", "mypy", "lint-imports"):
        assert command in makefile, f"make lint does not run {command}"
