"""Tasks from TOML files: the shipped files reproduce the Python-built tasks; errors name the file and the key."""

from pathlib import Path

import numpy as np
import pytest

from mic_pin.exceptions import TaskFileError
from mic_pin.scenarios import run_task, three_panda_wall_task, two_panda_wall_task
from mic_pin.scenarios.taskfile import (
    SHIPPED_TASKS,
    apply_overrides,
    build_task,
    load_task,
    read_toml,
    run_spec,
    shipped_task,
    shipped_task_path,
)

SHORT = {"duration": 0.15, "integrator": "euler"}


def _same_run(a, b) -> None:  # type: ignore[no-untyped-def]
    for key in ("t", "object_position", "object_quaternion", "contact_force", "tau_cmd0", "q1"):
        np.testing.assert_allclose(np.asarray(a.result[key]), np.asarray(b.result[key]), rtol=1e-12, atol=1e-12)
    ma, mb = a.metrics.as_dict(), b.metrics.as_dict()
    ma.pop("wall_time"), mb.pop("wall_time")
    assert ma.keys() == mb.keys()
    for k in ma:
        if isinstance(ma[k], float):
            assert ma[k] == pytest.approx(mb[k], rel=1e-12, abs=1e-12, nan_ok=True), k
        else:
            assert ma[k] == mb[k], k


@pytest.mark.parametrize(
    ("name", "factory", "kind"),
    [("two_panda_wall", two_panda_wall_task, "mic"), ("three_panda_wall", three_panda_wall_task, "oic")],
)
def test_shipped_file_equals_python_task(name, factory, kind) -> None:  # type: ignore[no-untyped-def]
    spec = shipped_task(name, {"controller.kind": kind})
    py = factory()
    assert spec.task.name == py.name and spec.task.description == py.description
    for qa, qb in zip(spec.task.initial_state.q, py.initial_state.q):
        np.testing.assert_array_equal(qa, qb)
    assert spec.task.wall_depth == py.wall_depth
    for attr in ("M_des", "k_d", "k_p"):
        np.testing.assert_array_equal(getattr(spec.task.gains, attr), getattr(py.gains, attr))
    _same_run(run_spec(spec, **SHORT), run_task(py, kind, **SHORT))  # type: ignore[arg-type]


def test_shipped_list_and_paths() -> None:
    for name in SHIPPED_TASKS:
        assert shipped_task_path(name).is_file()
    with pytest.raises(TaskFileError, match="valid: two_panda_wall"):
        shipped_task_path("nope")


def test_overrides_by_dotted_key() -> None:
    doc = read_toml(shipped_task_path("two_panda_wall"))
    out = apply_overrides(doc, {"payload.mass": 3.0, "robots.1.base.position.1": 0.6, "gains.k_p.linear": 500.0})
    assert out["payload"]["mass"] == 3.0 and doc["payload"]["mass"] == 2.5
    assert out["robots"][1]["base"]["position"] == [0.0, 0.6, 0.0]
    assert out["gains"]["k_p"]["linear"] == 500.0
    value = {"noise": {"force": 1.0}}
    apply_overrides(doc, {"plant": value})["plant"]["noise"]["seed"] = 1
    assert value == {"noise": {"force": 1.0}}  # overrides are copied, never aliased
    with pytest.raises(TaskFileError, match=r"robots\.5.*0\.\.1"):
        apply_overrides(doc, {"robots.5.name": "x"})
    with pytest.raises(TaskFileError, match="nosuch"):
        apply_overrides(doc, {"nosuch.key": 1})


@pytest.mark.parametrize(
    ("override", "match"),
    [
        (
            {"grasps.1.kind": "glued"},
            r"f\.toml: grasps\.1\.kind: 'glued' is not valid \(valid: rigid, pivot, compliant\)",
        ),
        ({"controller.kind": "pid"}, r"controller\.kind.*valid: mic, oic, impedance"),
        ({"payload.mass": -1.0}, r"payload\.mass: must be > 0"),
        ({"simulation.integrator": "rk45"}, r"simulation\.integrator.*euler, rk2, rk4"),
        ({"walls.0.colour": "red"}, r"walls\.0\.colour: unknown key \(valid: point, normal"),
        ({"robots.0.name": "no_such_robot"}, r"robots\.0\.name: cannot load the robot"),
        ({"reference.kind": "spline"}, r"reference\.kind.*wall_push, point_to_point, exponential, hold"),
        ({"gains.k_p": [1.0, 2.0]}, r"gains\.k_p: must be 6 finite numbers"),
    ],
)
def test_errors_name_file_key_and_valid(override, match) -> None:  # type: ignore[no-untyped-def]
    doc = apply_overrides(read_toml(shipped_task_path("two_panda_wall")), override)
    with pytest.raises(TaskFileError, match=match):
        build_task(doc, source=Path("f.toml"))


def test_missing_and_broken_files(tmp_path: Path) -> None:
    with pytest.raises(TaskFileError, match="no such file"):
        load_task(tmp_path / "absent.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [unclosed\n")
    with pytest.raises(TaskFileError, match="not valid TOML"):
        load_task(bad)


def test_damping_ratio_and_point_to_point() -> None:
    doc = read_toml(shipped_task_path("two_panda_wall"))
    doc["gains"] = {"M_des": {"linear": 5.0, "angular": 0.5}, "k_p": {"linear": 400.0, "angular": 40.0}}
    doc["gains"]["damping_ratio"] = 1.0
    doc["reference"] = {"kind": "point_to_point", "goal": [0.5, 0.0, 0.4], "move_time": 0.5}
    spec = build_task(doc)
    np.testing.assert_allclose(np.diag(spec.task.gains.k_d)[0], 2.0 * np.sqrt(2000.0), rtol=1e-15)
    assert spec.task.wall_depth is None
    np.testing.assert_allclose(spec.task.trajectory.sample(1.0).position, [0.5, 0.0, 0.4])


def test_task_and_sweep_files_are_package_data() -> None:
    import sys

    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    root = Path(__file__).resolve().parents[1]
    data = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    for package, folder in (("mic_pin.scenarios", "mic_pin/scenarios"), ("mic_pin.studies", "mic_pin/studies")):
        shipped = {p for pattern in data[package] for p in (root / folder).glob(pattern)}
        assert shipped and shipped == set((root / folder).glob("*/*.toml"))


def test_stiffness_scale_keeps_ratios_and_broken_gains_warn() -> None:
    import warnings

    from mic_pin.exceptions import GainWarning

    doc = read_toml(shipped_task_path("two_panda_wall"))
    doc["gains"] = {"M_des": {"linear": 5.0, "angular": 0.5}, "k_p": {"linear": 400.0, "angular": 40.0}}
    doc["gains"].update(damping_ratio=0.5, stiffness_scale=4.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", GainWarning)
        g = build_task(doc).task.gains
    np.testing.assert_allclose(np.diag(g.k_p), [1600.0] * 3 + [160.0] * 3)
    np.testing.assert_allclose(np.diag(g.k_d)[[0, 3]], [2 * 0.5 * np.sqrt(1600 * 5.0), 2 * 0.5 * np.sqrt(160 * 0.5)])
    doc["gains"]["k_p"] = {"linear": 800.0, "angular": 40.0}
    with pytest.warns(GainWarning, match="rigid image"):
        build_task(doc)


def test_compliant_wrist_task_runs() -> None:
    spec = shipped_task("two_panda_compliant_wall")
    g = spec.task.scene.grasps
    assert [x.kind for x in g] == ["rigid", "compliant"]
    np.testing.assert_array_equal(g[1].stiffness[:3], [2e4, 2e4, 2e4])
    run = run_spec(spec, **SHORT)  # type: ignore[arg-type]
    assert run.metrics.completed


def test_plant_noise_is_seeded() -> None:
    doc = read_toml(shipped_task_path("two_panda_wall"))
    doc["plant"] = {"noise": {"force": 0.5, "q": 1e-4, "seed": 3}}
    short = {"duration": 0.05, "integrator": "euler"}
    a, b = run_spec(build_task(doc), **short), run_spec(build_task(doc), **short)  # type: ignore[arg-type]
    np.testing.assert_array_equal(a.result["tau_cmd0"], b.result["tau_cmd0"])
    doc["plant"]["noise"]["seed"] = 4
    c = run_spec(build_task(doc), **short)  # type: ignore[arg-type]
    assert not np.array_equal(a.result["tau_cmd0"], c.result["tau_cmd0"])
    doc["plant"]["noise"]["bogus"] = 1.0
    with pytest.raises(TaskFileError, match=r"plant\.noise\.bogus: unknown key"):
        build_task(doc)
