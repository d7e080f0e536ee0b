"""Tests for mic_pin.viz without a browser: the offline HTML page, the animation it carries, input validation.

The page's commands are decoded back (base64 -> msgpack) and compared with Pinocchio's forward kinematics, so the
animation is checked for content, not only presence. The browser rendering is in tests/test_browser.py.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.payload import Cylinder, Payload
from mic_pin.core.robots import Robot, load_robot
from mic_pin.exceptions import InvalidInputError, NonFiniteError, NotPositiveError, ShapeError
from mic_pin.viz import (
    MeshcatScene,
    RecordingWindow,
    Replay,
    WallGlyph,
    replay_from_result,
    replay_html,
    sample_indices,
)
from mic_pin.viz.animation import continuous_quaternions
from mic_pin.viz.figures import save_figure, time_series_figure
from mic_pin.viz.scene import as_wall
from tests.pages import clip_tracks, page_commands, page_info


@pytest.fixture(scope="module")
def arm() -> Robot:
    return load_robot("planar_arm_1")


@pytest.fixture(scope="module")
def arm2() -> Robot:
    return load_robot("planar_arm_2", base=pin.SE3(np.eye(3), np.array([2.0, 0.0, 0.0])))


def sine_run(robot: Robot, duration: float = 1.3, rate: float = 1000.0) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(0.0, duration + 0.5 / rate, 1.0 / rate)
    q = robot.q0 + 0.4 * np.sin(2.0 * np.pi * 0.7 * t)[:, None] * np.ones(robot.nq)
    return t, q


def box_poses(t: np.ndarray) -> np.ndarray:
    poses = np.zeros((t.shape[0], 7))
    poses[:, 0] = 1.0 + 0.1 * t
    poses[:, 2] = 0.3
    half = 0.5 * 0.8 * t  # rotation by 0.8 t [rad] about z
    poses[:, 5], poses[:, 6] = np.sin(half), np.cos(half)
    return poses


# ----------------------------------------------------------------------------------------------- sampling
def test_sample_indices_follow_the_fps_grid_and_keep_both_ends() -> None:
    t = np.linspace(0.0, 1.234, 1235)  # 1 kHz
    idx = sample_indices(t, 30.0)
    assert idx[0] == 0 and idx[-1] == t.shape[0] - 1
    assert np.all(np.diff(idx) > 0)
    grid = np.arange(int(1.234 * 30) + 1) / 30.0
    assert np.max(np.abs(t[idx[:-1]] - grid)) <= 0.5e-3 + 1e-12  # nearest sample, half a sample period
    assert len(idx) == len(grid) + 1  # the end (1.234 s) is off the grid and added


def test_sample_indices_keep_every_sample_of_a_sparse_record() -> None:
    t = np.array([0.0, 0.1, 0.25, 0.7])
    assert sample_indices(t, 30.0).tolist() == [0, 1, 2, 3]


def test_continuous_quaternions_removes_sign_flips() -> None:
    q = np.array([[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, -0.1, -0.995], [0.0, 0.0, 0.2, 0.98]])
    c = continuous_quaternions(q)
    assert np.all(np.sum(c[1:] * c[:-1], axis=1) > 0)
    assert np.allclose(np.abs(c), np.abs(q))


# ----------------------------------------------------------------------------------------------- page
def test_html_is_self_contained_and_sized(tmp_path: Path, arm: Robot) -> None:
    t, q = sine_run(arm)
    path = replay_html([arm], Payload.box(1.0, [0.2, 0.2, 0.2]), t, [q], box_poses(t), tmp_path / "r.html")
    text = path.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>")
    assert not re.search(r"<script[^>]*\bsrc\s*=", text, flags=re.I), "external script"
    assert not re.search(r"""<(link|img|iframe)[^>]*(href|src)\s*=\s*["']?https?:""", text, flags=re.I)
    assert "new MeshCat.Viewer" in text and "handle_command_bytearray" in text
    # three.js viewer (~0.85 MB) + two boxes + 40 keyframes: under 1.2 MB; the viewer alone is over 0.8 MB.
    assert 0.8e6 < path.stat().st_size < 1.2e6
    info = page_info(path)
    assert info["duration"] == pytest.approx(t[-1] - t[0], abs=1e-12)
    assert info["robots"] == ["planar_arm_1"]


def test_animation_reproduces_forward_kinematics_at_the_recorded_times(tmp_path: Path, arm: Robot) -> None:
    t, q = sine_run(arm)
    poses = box_poses(t)
    path = replay_html([arm], Payload.box(1.0, [0.2, 0.2, 0.2]), t, [q], poses, tmp_path / "r.html", fps=25.0)
    clips = clip_tracks(page_commands(path))
    link2 = clips["/meshcat/robots/planar_arm_1/visuals/link2_0"]
    assert link2["fps"] == 25.0
    times, pos = link2["tracks"][".position"]
    _, quat = link2["tracks"][".quaternion"]
    # Keyframe times (frame numbers / fps) land on recorded samples; the clip ends at the recorded end.
    secs = times / 25.0
    assert secs[-1] == pytest.approx(t[-1] - t[0], abs=1e-9)
    k = np.rint(secs * 1000.0).astype(int)
    assert np.allclose(t[k], secs, atol=1e-9)
    data = arm.model.createData()
    vm = arm.visual_model
    assert vm is not None
    gid = vm.getGeometryId("link2_0")
    gdata = vm.createData()
    for j in (0, len(k) // 2, len(k) - 1):
        pin.forwardKinematics(arm.model, data, q[k[j]])
        pin.updateGeometryPlacements(arm.model, data, vm, gdata)
        m = gdata.oMg[gid]
        assert np.allclose(pos[j], m.translation, atol=1e-12)
        r = pin.Quaternion(quat[j, 3], *quat[j, :3]).toRotationMatrix()
        assert np.allclose(r, m.rotation, atol=1e-9)
    obj = clips["/meshcat/object"]["tracks"]
    assert np.allclose(obj[".position"][1], poses[k, :3], atol=1e-12)
    assert np.allclose(np.abs(np.sum(obj[".quaternion"][1] * poses[k, 3:], axis=1)), 1.0, atol=1e-9)


@pytest.mark.parametrize(("name", "tail_at_point"), [("force0", True), ("contact0", False)])
def test_arrows_span_point_to_point_plus_scaled_force(
    tmp_path: Path, arm: Robot, name: str, tail_at_point: bool
) -> None:
    """Tail at the point and tip at point + scale * f; contact arrows are shifted to end at the point."""
    t, q = sine_run(arm, duration=0.5)
    n = t.shape[0]
    pts = np.column_stack([np.full(n, 1.0), np.zeros(n), np.full(n, 0.3)])
    force = np.column_stack([-20.0 * (1.0 + t), 5.0 * np.ones(n), np.zeros(n)])
    force[: n // 4] = 0.0  # no contact at first
    path = replay_html([arm], None, t, [q], None, tmp_path / "a.html", arrows={name: (pts, force)}, arrow_scale=0.01)
    clips = clip_tracks(page_commands(path))
    shaft = clips[f"/meshcat/arrows/{name}/shaft"]["tracks"]
    head = clips[f"/meshcat/arrows/{name}/head"]["tracks"]
    secs = shaft[".position"][0] / 30.0
    k = np.rint(secs * 1000.0).astype(int)
    hq = head[".quaternion"][1]
    tips = []
    for j in range(len(k)):
        u = pin.Quaternion(hq[j, 3], *hq[j, :3]).toRotationMatrix()[:, 2]
        head_len = head[".scale"][1][j, 2] * 0.04  # Arrow.head_length
        tips.append(head[".position"][1][j] + head_len * u)
    tips_arr, tails = np.array(tips), shaft[".position"][1]
    on = np.linalg.norm(force[k], axis=1) > 0
    assert on.any() and (~on).any()
    tail = pts[k] if tail_at_point else pts[k] - 0.01 * force[k]
    assert np.allclose(tails, tail, atol=1e-12)
    assert np.allclose(tips_arr[on], tail[on] + 0.01 * force[k][on], atol=1e-9)
    assert np.all(shaft[".scale"][1][~on] < 1e-5)  # zero force: the arrow collapses


def test_two_copies_of_one_robot_get_their_own_nodes(tmp_path: Path, arm: Robot) -> None:
    other = load_robot("planar_arm_1", base=pin.SE3(np.eye(3), np.array([0.0, 1.0, 0.0])))
    scene = MeshcatScene([arm, other], visual=False)
    assert scene.names == ["planar_arm_1", "planar_arm_1_2"]
    assert scene.window is not None
    paths = {c["path"] for c in map(_unpack, scene.window.commands()) if c["type"] == "set_object"}
    assert {"/meshcat/robots/planar_arm_1/visuals/link1_0", "/meshcat/robots/planar_arm_1_2/visuals/link1_0"} <= paths


def _unpack(b: bytes) -> dict[str, Any]:
    import umsgpack

    return dict(umsgpack.unpackb(b))


def test_recording_window_follows_meshcat_server_semantics() -> None:
    import meshcat
    import meshcat.geometry as mg

    win = RecordingWindow()
    vis = meshcat.Visualizer(window=win)
    vis["a/b"].set_object(mg.Box([1, 1, 1]))
    vis["a/b"].set_property("visible", False)
    vis["a/b"].set_transform(np.eye(4))
    vis["a/b"].set_object(mg.Sphere(0.1))  # replaces the object and drops its properties
    vis["c"].set_object(mg.Box([1, 2, 3]))
    vis["c"].delete()
    cmds = [_unpack(b) for b in win.commands()]
    assert [(c["type"], c["path"]) for c in cmds] == [("set_object", "/meshcat/a/b"), ("set_transform", "/meshcat/a/b")]
    assert cmds[0]["object"]["geometries"][0]["type"] == "SphereGeometry"
    assert "<!DOCTYPE html>" in vis.static_html()


def test_wall_placement_puts_the_front_face_on_the_point() -> None:
    w = as_wall((np.array([0.8, 0.1, 0.4]), np.array([-2.0, 0.0, 0.0]), (1.0, 0.5)))
    m = w.placement()
    assert np.allclose(m.rotation[:, 2], [-1.0, 0.0, 0.0])
    assert np.allclose(m.rotation[:, 1], [0.0, 0.0, 1.0])  # height along the world vertical
    assert np.allclose(m.rotation.T @ m.rotation, np.eye(3)) and np.linalg.det(m.rotation) > 0
    assert np.allclose(m.translation + 0.5 * w.thickness * w.normal, w.point)
    assert w.size == (1.0, 0.5)
    c = w.centered_at(np.array([0.2, 0.3, 0.6])).placement().translation + 0.5 * w.thickness * w.normal
    assert np.allclose(c, [0.8, 0.3, 0.6])  # projected on the plane x = 0.8


def test_walls_from_sim_objects_and_metadata_dicts() -> None:
    floor = as_wall(SimpleNamespace(point=np.zeros(3), normal=np.array([0.0, 0.0, 3.0])), size=(2.0, 3.0))
    assert np.allclose(floor.normal, [0.0, 0.0, 1.0]) and floor.size == (2.0, 3.0)
    assert np.allclose(floor.placement().rotation, np.eye(3))
    meta = as_wall({"name": "wall", "point": [0.65, 0.0, 0.0], "normal": [-1.0, 0.0, 0.0], "stiffness": 1e5})
    assert np.allclose(meta.point, [0.65, 0.0, 0.0]) and meta.size == (1.0, 1.0)
    with pytest.raises(InvalidInputError, match="a wall is"):
        as_wall(42)


def test_auto_camera_looks_from_the_free_side_of_a_wall(arm: Robot) -> None:
    scene = MeshcatScene([arm], walls=[(np.array([1.5, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0]))])
    pts = np.array([[0.0, 0.0, 0.0], [1.0, 0.5, 0.8]])
    scene.auto_camera(pts)
    assert scene.camera_position is not None and scene.camera_target is not None
    assert scene.camera_position[0] < scene.camera_target[0]  # in front of the wall (x < 1.5 side), not behind
    assert np.allclose(scene.camera_target, [0.5, 0.25, 0.4])
    scene.auto_camera(np.array([[0.0, 0.0, 0.0], [2.0, 1.0, 0.01]]))  # flat: nearly top-down
    d = scene.camera_position - scene.camera_target
    assert d[2] > 0.8 * np.linalg.norm(d)


def test_cylinder_payload_and_walls_are_drawn(tmp_path: Path, arm: Robot) -> None:
    t, q = sine_run(arm, duration=0.2)
    payload = Payload(mass=1.0, inertia=np.eye(3) * 0.01, shape=Cylinder(radius=0.05, length=0.3))
    path = replay_html(
        [arm], payload, t, [q], box_poses(t), tmp_path / "c.html", walls=[WallGlyph(np.zeros(3), np.array([0, 0, 1.0]))]
    )
    objs = {c["path"]: c for c in page_commands(path) if c["type"] == "set_object"}
    assert objs["/meshcat/object/shape"]["object"]["geometries"][0]["type"] == "CylinderGeometry"
    assert objs["/meshcat/walls/wall0"]["object"]["geometries"][0]["type"] == "BoxGeometry"


def test_replay_from_result_uses_series_names(tmp_path: Path, arm: Robot, arm2: Robot) -> None:
    t, q0 = sine_run(arm, duration=0.4)
    _, q1 = sine_run(arm2, duration=0.4)
    n = t.shape[0]
    series = {
        "t": t,
        "q0": q0,
        "q1": q1,
        "object_position": np.tile([1.0, 0.5, 0.0], (n, 1)),
        "object_quaternion": np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)),
        "wrist_wrench0": np.tile([1.0, 2.0, 3.0, 0.0, 0.0, 0.0], (n, 1)),
        "contact_force_point0": np.tile([0.0, -10.0, 0.0], (n, 1)),
        "contact_force_point1": np.zeros((n, 3)),  # never touches: no arrow
    }
    walls = [{"point": [1.5, 0, 0], "normal": [-1, 0, 0]}]
    metadata = {"scene": {"contact_points": [[0.2, 0.0, 0.0], [-0.2, 0.0, 0.0]], "walls": walls}}
    path = replay_from_result(
        SimpleNamespace(series=series, metadata=metadata),
        [arm, arm2],
        Payload.box(1.0, [0.4, 0.2, 0.1]),
        tmp_path / "res.html",
        obstacles=[(pin.SE3(np.eye(3), np.array([0.0, 1.0, 0.0])), Cylinder(radius=0.1, length=0.5))],
    )
    objs = {c["path"] for c in page_commands(path) if c["type"] == "set_object"}
    assert "/meshcat/walls/wall0" in objs and "/meshcat/obstacles/obstacle0/shape" in objs
    info = page_info(path)
    assert info["robots"] == ["planar_arm_1", "planar_arm_2"]
    assert sorted(info["arrows"]) == ["contact0", "wrist0"]
    clips = clip_tracks(page_commands(path))
    # The wrist arrow starts at arm 0's end effector.
    start = clips["/meshcat/arrows/wrist0/shaft"]["tracks"][".position"][1][0]
    data = arm.model.createData()
    pin.forwardKinematics(arm.model, data, q0[0])
    assert np.allclose(start, pin.updateFramePlacement(arm.model, data, arm.ee_frame_id).translation)
    # The contact arrow ends at the object-frame contact point moved with the (fixed) object pose.
    tail = clips["/meshcat/arrows/contact0/shaft"]["tracks"][".position"][1][0]
    assert np.allclose(tail + 0.01 * np.array([0.0, -10.0, 0.0]), [1.2, 0.5, 0.0])


def test_free_object_and_empty_runs_export(tmp_path: Path) -> None:
    t = np.linspace(0.0, 1.0, 11)
    poses = np.zeros((11, 7))
    poses[:, 2], poses[:, 6] = 1.0 - 0.5 * t**2, 1.0
    path = replay_html([], Payload.box(1.0, [0.1, 0.1, 0.1]), t, [], poses, tmp_path / "free.html")
    z = clip_tracks(page_commands(path))["/meshcat/object"]["tracks"][".position"][1][:, 2]
    assert np.allclose(z, poses[:, 2])  # 11 samples at 10 Hz: every one is a keyframe
    assert page_info(replay_html([], None, t, [], None, tmp_path / "none.html"))["duration"] == 1.0


def test_replay_offline_for_notebooks(arm: Robot) -> None:
    t, q = sine_run(arm, duration=0.3)
    rep = Replay([arm], None, t, [q])
    assert rep.duration == pytest.approx(t[-1] - t[0])
    assert not rep.live and rep.url() is None
    shown = rep.render_static(height=300).data
    assert "<iframe srcdoc=" in shown and "&lt;!DOCTYPE html&gt;" in shown
    with pytest.raises(InvalidInputError, match="live=True"):
        rep.jupyter_cell()


def test_replay_from_result_saves_the_same_page(tmp_path: Path, arm: Robot) -> None:
    t, q = sine_run(arm, duration=0.3)
    rep = Replay.from_result(SimpleNamespace(series={"t": t, "q0": q}), [arm], None, visual=True)
    path = rep.save(tmp_path / "nb.html")
    assert page_info(path)["duration"] == pytest.approx(0.3)
    assert path.read_text(encoding="utf-8") == rep.html()


# ----------------------------------------------------------------------------------------------- validation
@pytest.fixture(scope="module")
def run(arm: Robot) -> tuple[np.ndarray, np.ndarray]:
    return sine_run(arm, duration=0.1)


def test_mismatched_sample_count_raises_shape_error(tmp_path: Path, arm: Robot, run: Any) -> None:
    t, q = run
    with pytest.raises(ShapeError, match=r"qs\[0\] must have shape \(101, 2\), got \(100, 2\)"):
        replay_html([arm], None, t, [q[:-1]], None, tmp_path / "x.html")


def test_wrong_nq_raises_shape_error(tmp_path: Path, arm: Robot, run: Any) -> None:
    t, q = run
    with pytest.raises(ShapeError, match=r"qs\[0\] must have shape \(101, 2\), got \(101, 3\)"):
        replay_html([arm], None, t, [np.column_stack([q, q[:, 0]])], None, tmp_path / "x.html")


def test_one_configuration_series_per_robot(tmp_path: Path, arm: Robot, run: Any) -> None:
    t, q = run
    with pytest.raises(ShapeError, match="one"):
        replay_html([arm, arm], None, t, [q], None, tmp_path / "x.html")


def test_object_poses_shape(tmp_path: Path, arm: Robot, run: Any) -> None:
    t, q = run
    with pytest.raises(ShapeError, match=r"object_poses must have shape \(101, 7\)"):
        replay_html([arm], None, t, [q], np.zeros((101, 6)), tmp_path / "x.html")


def test_zero_quaternion_raises(tmp_path: Path, arm: Robot, run: Any) -> None:
    t, q = run
    with pytest.raises(InvalidInputError, match="non-zero quaternions"):
        replay_html([arm], None, t, [q], np.zeros((101, 7)), tmp_path / "x.html")


def test_arrow_series_shape(tmp_path: Path, arm: Robot, run: Any) -> None:
    t, q = run
    with pytest.raises(ShapeError, match=r"contact0 must have shape \(101, 3\)"):
        replay_html([arm], None, t, [q], None, tmp_path / "x.html", arrows={"contact0": (np.zeros((101, 3)), [1.0])})


def test_non_increasing_times_raise(tmp_path: Path, arm: Robot, run: Any) -> None:
    t, q = run
    t_bad = t.copy()
    t_bad[50] = t_bad[49]
    with pytest.raises(InvalidInputError, match="strictly increasing"):
        replay_html([arm], None, t_bad, [q], None, tmp_path / "x.html")


def test_single_sample_raises(tmp_path: Path, arm: Robot, run: Any) -> None:
    t, q = run
    with pytest.raises(InvalidInputError, match="at least 2 samples"):
        replay_html([arm], None, t[:1], [q[:1]], None, tmp_path / "x.html")


def test_nan_configuration_raises(tmp_path: Path, arm: Robot, run: Any) -> None:
    t, q = run
    q_bad = q.copy()
    q_bad[3, 1] = np.nan
    with pytest.raises(NonFiniteError, match=r"qs\[0\]"):
        replay_html([arm], None, t, [q_bad], None, tmp_path / "x.html")


def test_non_positive_fps_raises(tmp_path: Path, arm: Robot, run: Any) -> None:
    t, q = run
    with pytest.raises(NotPositiveError, match="fps"):
        replay_html([arm], None, t, [q], None, tmp_path / "x.html", fps=0.0)


def test_non_positive_arrow_scale_raises(tmp_path: Path, arm: Robot, run: Any) -> None:
    t, q = run
    with pytest.raises(NotPositiveError, match="arrow_scale"):
        replay_html([arm], None, t, [q], None, tmp_path / "x.html", arrow_scale=-1.0)


def test_robot_without_geometry_is_reloaded_with_it() -> None:
    base = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, 0.5), np.array([0.3, -0.2, 0.0]))
    bare = load_robot("planar_arm_2", with_geometry=False, base=base, prefix="arm1_")
    scene = MeshcatScene([bare])
    assert scene.window is not None
    placed = {c["path"]: c["matrix"] for c in map(_unpack, scene.window.commands()) if c["type"] == "set_transform"}
    drawn = np.array(placed["/meshcat/robots/arm1_planar_arm_2/visuals/arm1_link1_0"]).reshape(4, 4).T
    full = load_robot("planar_arm_2", base=base, prefix="arm1_")
    assert full.visual_model is not None
    data, gdata = full.model.createData(), full.visual_model.createData()
    pin.forwardKinematics(full.model, data, full.q0)
    pin.updateGeometryPlacements(full.model, data, full.visual_model, gdata)
    assert np.allclose(drawn, gdata.oMg[full.visual_model.getGeometryId("arm1_link1_0")].homogeneous)


def test_robot_without_geometry_that_cannot_be_reloaded_raises() -> None:
    import dataclasses

    bare = dataclasses.replace(load_robot("planar_arm_1", with_geometry=False), name="handmade", urdf_path=None)
    with pytest.raises(InvalidInputError, match="with_geometry=True"):
        MeshcatScene([bare])


def test_bad_obstacle_shape_raises(arm: Robot) -> None:
    with pytest.raises(InvalidInputError, match="Box or Cylinder"):
        MeshcatScene([arm], obstacles=[(pin.SE3.Identity(), "sphere")])


def test_colors_length_raises(arm: Robot) -> None:
    with pytest.raises(InvalidInputError, match="one RGBA"):
        MeshcatScene([arm], colors=[None, None])


def test_zero_wall_normal_raises() -> None:
    with pytest.raises(InvalidInputError, match="non-zero"):
        WallGlyph(np.zeros(3), np.zeros(3))


def test_malformed_wall_tuple_raises() -> None:
    with pytest.raises(InvalidInputError, match="point, normal"):
        as_wall((np.zeros(3),))


def test_bad_arrow_anchor_raises() -> None:
    from mic_pin.viz import Arrow

    with pytest.raises(InvalidInputError, match="'tail' or 'tip'"):
        Arrow(anchor="middle")


def test_unknown_arrow_in_display_raises(arm: Robot) -> None:
    scene = MeshcatScene([arm], arrows=["contact0"])
    with pytest.raises(InvalidInputError, match="unknown arrow 'wrist0'"):
        scene.display([arm.q0], arrows={"wrist0": (np.zeros(3), np.ones(3))})


def test_result_without_series_raises(tmp_path: Path, arm: Robot) -> None:
    with pytest.raises(InvalidInputError, match=r"\.series"):
        replay_from_result(object(), [arm], None, tmp_path / "x.html")


def test_result_missing_robot_series_raises(tmp_path: Path, arm: Robot, run: Any) -> None:
    t, q = run
    with pytest.raises(InvalidInputError, match=r"lacks \['q1'\]"):
        replay_from_result(SimpleNamespace(series={"t": t, "q0": q}), [arm, arm], None, tmp_path / "x.html")


# ----------------------------------------------------------------------------------------------- figures, imports
def test_time_series_figure_writes_png(tmp_path: Path) -> None:
    t = np.linspace(0.0, 1.0, 50)
    fig = time_series_figure(t, [{"x": np.sin(t)}, {"f": np.column_stack([t, 2 * t])}], ylabels=["[m]", "[N]"])
    assert len(fig.axes) == 2 and len(fig.axes[1].lines) == 2
    p = save_figure(fig, tmp_path / "f.png")
    assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_time_series_figure_shape_error() -> None:
    with pytest.raises(ShapeError, match="panel 0"):
        time_series_figure(np.zeros(5), [{"x": np.zeros(4)}])


def test_importing_viz_stays_light() -> None:
    code = (
        "import sys, mic_pin, mic_pin.viz; "
        "print(sorted(m for m in ('meshcat', 'matplotlib', 'pinocchio') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_replay_of_a_simulated_run(tmp_path: Path) -> None:
    """End to end with the plant: Example 2's scene (arms loaded without meshes), 50 ms under zero torque."""
    from mic_pin.scenarios.scenes import example2_scene
    from mic_pin.sim.simulator import Simulator

    setup = example2_scene()
    result = Simulator(setup.scene, dt=1e-3).run(None, 0.05, setup.state)
    path = replay_from_result(result, setup.scene.robots, setup.scene.payload, tmp_path / "ex2.html")
    info = page_info(path)
    assert info["duration"] == pytest.approx(float(result.t[-1] - result.t[0]))
    assert info["robots"] == [r.model.name for r in setup.scene.robots]
    n_points = len(np.asarray(setup.scene.contact_points))
    touching = [k for k in range(n_points) if np.any(result[f"contact_force_point{k}"])]
    assert info["arrows"] == [*(f"wrist{i}" for i in range(2)), *(f"contact{k}" for k in touching)]
    clips = clip_tracks(page_commands(path))
    obj = clips["/meshcat/object"]["tracks"][".position"][1]
    assert np.allclose(obj[-1], result.series["object_position"][-1])
    assert any(p.startswith("/meshcat/walls/") for p in (c["path"] for c in page_commands(path)))
