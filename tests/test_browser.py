"""The exported replay.html in headless Chromium (Debian's ``chromium`` via playwright; never ``playwright install``).

Checks, on a synthetic 2 s run of a Panda moving every joint sinusoidally while holding up a box:

(a) the robot is drawn where it should be: against an empty scene seen from the same camera, pixels change inside
    the region where the arm's links project (computed here with a pinhole model, itself checked against
    three.js) and not elsewhere;
(b) the animation (the viewer's clip duration and time-slider range) lasts as long as the recorded run;
(c) seeking to two times shows two different poses, each equal to Pinocchio's forward kinematics there.

Skipped when chromium is missing, unless ``$CI`` is set: then it fails (CI must really run it).
"""

from __future__ import annotations

import base64
import io
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.payload import Payload
from mic_pin.core.robots import Robot, load_robot
from mic_pin.viz import MeshcatScene, replay_html
from mic_pin.viz.browser import CHROMIUM_ARGS, find_chromium  # the measured headless flags

pytestmark = pytest.mark.browser

W, H = 640, 480
FOV_DEG = 75.0  # Meshcat's default perspective camera
CAMERA = (np.array([1.3, 1.0, 0.9]), np.array([0.2, 0.0, 0.45]))
DURATION = 2.007  # [s]: off the 30 fps grid on purpose, the clip must still end exactly there
RATE = 1000.0  # [Hz] recording rate
BOX = [0.2, 0.15, 0.1]  # [m]
DIFF = 40  # a pixel "changed" when a channel differs by more than this (of 255)


def _in_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def _need(what: str) -> None:
    if _in_ci():
        pytest.fail(f"CI is set but {what}: .ci/run must install Debian's chromium (apt-get install chromium)")
    pytest.skip(f"{what} (apt-get install chromium); CI runs this test")


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    exe = find_chromium()
    if exe is None:
        _need("chromium is not installed")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _need("playwright is not installed")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, args=list(CHROMIUM_ARGS), headless=True)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture(scope="module")
def panda() -> Robot:
    return load_robot("panda")


@pytest.fixture(scope="module")
def run(panda: Robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(0.0, DURATION + 0.5 / RATE, 1.0 / RATE)
    amp = np.array([0.8, 0.5, 0.6, 0.5, 0.8, 0.6, 0.8])
    q = panda.q0 + amp * np.sin(2.0 * np.pi * 0.5 * t)[:, None]  # +amp at 0.5 s, -amp at 1.5 s
    poses = np.zeros((t.shape[0], 7))
    poses[:, :3] = [0.5, -0.35, 0.3]
    poses[:, 6] = 1.0
    return t, q, poses


@pytest.fixture(scope="module")
def pages(tmp_path_factory: pytest.TempPathFactory, panda: Robot, run: Any) -> dict[str, Path]:
    t, q, poses = run
    d = tmp_path_factory.mktemp("browser")
    box = Payload.box(1.0, BOX)
    replay = replay_html([panda], box, t, [q], poses, d / "replay.html", camera=CAMERA)
    collision = replay_html([panda], box, t, [q], poses, d / "collision.html", camera=CAMERA, visual=False)
    empty = MeshcatScene([])
    empty.set_camera(*CAMERA)
    (d / "empty.html").write_text(empty.html(), encoding="utf-8")
    return {"replay": replay, "collision": collision, "empty": d / "empty.html"}


@pytest.fixture(scope="module")
def tabs(browser: Any, pages: dict[str, Path]) -> Iterator[dict[str, Any]]:
    """Each page opened once for the whole module (the 15 MB replay takes seconds to load); tests seek explicitly."""
    opened = {name: _open(browser, path) for name, path in pages.items()}
    yield opened
    for page in opened.values():
        page.close()


def _open(browser: Any, path: Path) -> Any:
    page = browser.new_page(viewport={"width": W, "height": H})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(path.as_uri())
    page.wait_for_function("window.micPinReplay && window.micPinReplay.loaded === true", timeout=30_000)
    assert not errors, errors
    return page


def _shot(page: Any, seek: float | None = None) -> np.ndarray:
    """Render the WebGL canvas (at animation time ``seek`` [s] when given) and return it as (H, W, 3) uint8."""
    from PIL import Image

    js = "t => { if (t !== null) { viewer.animator.pause(); viewer.animator.seek(t); } return viewer.capture_image(); }"
    url = page.evaluate(js, seek)
    img = Image.open(io.BytesIO(base64.b64decode(url.split(",", 1)[1]))).convert("RGB")
    assert img.size == (W, H)
    return np.asarray(img)


def _changed(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.max(np.abs(a.astype(int) - b.astype(int)), axis=2) > DIFF


def _project(points: np.ndarray) -> np.ndarray:
    """Pixel coordinates (u right, v down) of world points [m] through Meshcat's camera at ``CAMERA``."""
    eye, target = CAMERA
    f = (target - eye) / np.linalg.norm(target - eye)
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    d = np.asarray(points) - eye
    z = d @ f
    th = np.tan(np.deg2rad(FOV_DEG) / 2.0)
    x_ndc = (d @ r) / (z * th * W / H)
    y_ndc = (d @ u) / (z * th)
    return np.column_stack([W / 2.0 * (1.0 + x_ndc), H / 2.0 * (1.0 - y_ndc)])


def _link_points(robot: Robot, q: np.ndarray) -> np.ndarray:
    """World positions [m] of the visual geometry origins and the end-effector frame at ``q``."""
    data = robot.model.createData()
    vm = robot.visual_model
    assert vm is not None
    gdata = vm.createData()
    pin.forwardKinematics(robot.model, data, q)
    pin.updateGeometryPlacements(robot.model, data, vm, gdata)
    ee = pin.updateFramePlacement(robot.model, data, robot.ee_frame_id).translation
    return np.vstack([np.array([m.translation for m in gdata.oMg]), ee])


def _box_mask(pixels: np.ndarray, margin: float) -> np.ndarray:
    lo, hi = pixels.min(axis=0) - margin, pixels.max(axis=0) + margin
    vv, uu = np.mgrid[0:H, 0:W]
    return (uu >= lo[0]) & (uu <= hi[0]) & (vv >= lo[1]) & (vv <= hi[1])


def _sample(t: np.ndarray, time: float) -> int:
    return int(np.argmin(np.abs(t - time)))


@pytest.mark.parametrize("which", ["replay", "collision"])
def test_robot_is_drawn_in_its_projected_region(tabs: dict[str, Any], panda: Robot, run: Any, which: str) -> None:
    _, q, poses = run
    empty = _shot(tabs["empty"])
    page = tabs[which]
    scene = _shot(page, seek=0.0)
    changed = _changed(scene, empty)

    # Our pinhole model agrees with three.js on where the hand goes (so the regions below are the right ones).
    hand_world = _link_points(panda, q[0])[-1]
    js = """p => { const V = viewer.camera.position.constructor;
        const root = viewer.scene_tree.find(["meshcat"]).object; const c = viewer.renderer.domElement;
        root.updateWorldMatrix(true, true); viewer.camera.updateWorldMatrix(true, false);
        const s = root.localToWorld(new V(p[0], p[1], p[2])).project(viewer.camera);
        return [(1 + s.x) * c.width / 2, (1 - s.y) * c.height / 2]; }"""
    assert np.allclose(page.evaluate(js, hand_world.tolist()), _project(hand_world[None])[0], atol=1.5)

    arm_px = _project(_link_points(panda, q[0]))
    box_px = _project(poses[0, :3] + Payload.box(1.0, BOX).shape.corners())  # type: ignore[union-attr]
    arm_region = _box_mask(arm_px, 25.0)
    inside = changed[arm_region].mean()
    outside = changed[~(_box_mask(arm_px, 60.0) | _box_mask(box_px, 30.0))].mean()
    assert inside > 0.15, f"only {inside:.1%} of the arm's region differs from the empty scene"
    assert outside < 0.01, f"{outside:.1%} of the image away from the arm and the box changed"
    assert changed[_box_mask(box_px, 0.0)].mean() > 0.5  # the box is drawn too


def test_animation_lasts_the_recorded_duration(tabs: dict[str, Any], run: Any) -> None:
    t, _, _ = run
    anim = tabs["replay"].evaluate(
        """() => ({duration: viewer.animator.duration, slider: viewer.animator.time_scrubber.__max,
                   clips: viewer.animator.actions.map(a => a.getClip().duration),
                   end: (viewer.animator.pause(), viewer.animator.seek(1e6), viewer.animator.actions[0].time),
                   info: window.micPinReplay.duration})"""
    )
    recorded = float(t[-1] - t[0])
    assert anim["duration"] == pytest.approx(recorded, abs=1e-6)
    assert anim["slider"] == pytest.approx(recorded, abs=1e-6)
    assert max(anim["clips"]) == pytest.approx(recorded, abs=1e-6)
    assert anim["end"] == pytest.approx(recorded, abs=1e-6)
    assert anim["info"] == pytest.approx(recorded, abs=1e-12)


def test_two_times_show_two_poses(tabs: dict[str, Any], panda: Robot, run: Any) -> None:
    t, q, _ = run
    page = tabs["replay"]
    t_a, t_b = 0.5, 1.5  # keyframes (frames 15 and 45 at 30 fps) holding recorded samples
    a = _shot(page, seek=t_a)
    b = _shot(page, seek=t_b)
    a_again = _shot(page, seek=t_a)
    assert _changed(a, a_again).mean() < 1e-3  # rendering is deterministic: differences below come from the pose

    region = _box_mask(_project(_link_points(panda, q[_sample(t, t_a)])), 20.0) | _box_mask(
        _project(_link_points(panda, q[_sample(t, t_b)])), 20.0
    )
    moved = _changed(a, b)[region].mean()
    assert moved > 0.05, f"only {moved:.1%} of the arm's region changed between {t_a} s and {t_b} s"

    # The drawn hand sits where Pinocchio puts it at each time (scene coordinates of the mesh node).
    js = """ t => { viewer.animator.seek(t); viewer.render();
        const V = viewer.camera.position.constructor; const root = viewer.scene_tree.find(["meshcat"]).object;
        const node = viewer.scene_tree.find(["meshcat", "robots", "panda", "visuals", "panda_hand_0"]).object;
        root.updateWorldMatrix(true, true); const w = node.getWorldPosition(new V());
        return root.worldToLocal(w).toArray(); }"""
    vm = panda.visual_model
    assert vm is not None
    gid = vm.getGeometryId("panda_hand_0")
    for time in (t_a, t_b):
        data, gdata = panda.model.createData(), vm.createData()
        pin.forwardKinematics(panda.model, data, q[_sample(t, time)])
        pin.updateGeometryPlacements(panda.model, data, vm, gdata)
        assert np.allclose(page.evaluate(js, time), gdata.oMg[gid].translation, atol=1e-5)


def test_screenshot_helper_shows_the_requested_time(
    browser: Any, tabs: dict[str, Any], pages: dict[str, Path], tmp_path: Path
) -> None:
    from PIL import Image

    from mic_pin.viz import screenshot

    expected = _shot(tabs["collision"], seek=1.0)
    png = screenshot(pages["collision"], tmp_path / "shot.png", time=1.0, size=(W, H), browser=browser)
    got = np.asarray(Image.open(png).convert("RGB"))
    assert got.shape == (H, W, 3)
    assert _changed(got, expected).mean() < 1e-3
