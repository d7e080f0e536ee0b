"""The committed planar-arm URDFs equal the generating script's output and Pinocchio reads Table 1 back."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.robots import project_urdf_dir

URDF_DIR = project_urdf_dir()
# Table 1: (masses [kg], link inertias about the CoM [kg m^2])
TABLE1 = {"planar_arm_1": ((10.0, 6.0), (1.5, 0.8)), "planar_arm_2": ((10.0, 8.0), (1.5, 0.8))}


@pytest.fixture(scope="module")
def generator() -> ModuleType:
    spec = importlib.util.spec_from_file_location("generate_planar_arms", URDF_DIR / "generate_planar_arms.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name", list(TABLE1))
def test_committed_urdf_equals_script_output(generator: ModuleType, name: str) -> None:
    assert (URDF_DIR / f"{name}.urdf").read_text() == generator.render(name)


def test_script_writes_both_files(generator: ModuleType, tmp_path: Path) -> None:
    written = generator.main(tmp_path)
    assert sorted(p.name for p in written) == ["planar_arm_1.urdf", "planar_arm_2.urdf"]
    for p in written:
        assert p.read_text() == (URDF_DIR / p.name).read_text()


@pytest.mark.parametrize("name", list(TABLE1))
def test_pinocchio_reads_table1_back(name: str) -> None:
    model = pin.buildModelFromUrdf(str(URDF_DIR / f"{name}.urdf"))
    masses, izz = TABLE1[name]
    assert model.nq == model.nv == 2 and list(model.names)[1:] == ["joint1", "joint2"]
    for k in range(2):
        inertia = model.inertias[k + 1]
        assert inertia.mass == masses[k]
        np.testing.assert_array_equal(inertia.lever, [0.5, 0.0, 0.0])  # CoM 0.5 m along the link
        assert inertia.inertia[2, 2] == izz[k]  # about z at the CoM
        np.testing.assert_array_equal(inertia.inertia - np.diag(np.diag(inertia.inertia)), 0.0)
        # revolute about z
        assert model.joints[k + 1].shortname() == "JointModelRZ"
    np.testing.assert_array_equal(model.jointPlacements[2].translation, [1.0, 0.0, 0.0])  # link 1 is 1 m
    np.testing.assert_array_equal(model.effortLimit, [100.0, 100.0])
    ee = model.getFrameId("ee")
    d = model.createData()
    pin.framesForwardKinematics(model, d, np.array([0.0, np.pi / 2]))
    np.testing.assert_allclose(d.oMf[ee].translation, [1.0, 1.0, 0.0], atol=1e-15)  # link 2 is 1 m


@pytest.mark.parametrize("name", list(TABLE1))
def test_inertias_are_physical(name: str) -> None:
    """Principal moments obey the triangle inequality (a real rigid body)."""
    model = pin.buildModelFromUrdf(str(URDF_DIR / f"{name}.urdf"))
    for k in (1, 2):
        a, b, c = np.sort(np.linalg.eigvalsh(model.inertias[k].inertia))
        assert a > 0 and a + b >= c
