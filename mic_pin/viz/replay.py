"""Play a recorded run back: a Meshcat animation with a time slider, as an offline HTML file or in a notebook.

:func:`replay_html` takes plain arrays; :func:`replay_from_result` takes anything with a ``series`` dict named as
``mic_pin.sim.SimResult`` records it (``docs/ARCHITECTURE.md``); :class:`Replay` is the notebook object (offline
``render_static()`` / ``show()``, or a live Meshcat server with ``live=True`` and ``jupyter_cell()``).

Page size: the viewer's own code, the meshes (``visual=False``: the collision STL meshes; ``visual=True``: the
detailed DAE meshes, an order of magnitude more) and the keyframes (one position + quaternion track per geometry,
growing with the duration). ``mic-pin bench viz`` measures it; benchmarks/README.md records measured sizes.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from mic_pin.exceptions import InvalidInputError, NonFiniteError, ShapeError
from mic_pin.validation import as_positive
from mic_pin.viz.animation import check_times, sample_indices
from mic_pin.viz.html import write_html
from mic_pin.viz.scene import MeshcatScene, WallGlyph, _unit_quaternions, as_wall

if TYPE_CHECKING:
    from mic_pin.core.payload import Payload
    from mic_pin.core.robots import Robot

__all__ = ["Replay", "ReplayData", "prepare_replay", "replay_from_result", "replay_html", "series_arrows"]

#: A wall: :class:`WallGlyph`, ``(point, normal[, (width, height)])``, or anything :func:`as_wall` reads.
WallSpec = WallGlyph | tuple[np.ndarray, np.ndarray] | tuple[np.ndarray, np.ndarray, tuple[float, float]] | Any
#: A fixed obstacle: (placement ``pin.SE3`` or 4x4 [m], ``Box`` / ``Cylinder``).
ObstacleSpec = tuple[Any, Any]
ArrowSeries = Mapping[str, tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class ReplayData:
    """Validated, downsampled series ready to animate.

    Attributes:
        times: Keyframe times [s], shape (K,); ``times[0]`` and ``times[-1]`` are the record's first and last.
        qs: Per arm, joint positions [rad], shape (K, nq_i).
        object_poses: Object CoM position [m] + unit quaternion (x, y, z, w), shape (K, 7), or None.
        arrows: name -> (points [m], forces [N]), shapes (K, 3), world frame.
        duration: Recorded duration ``t_{T-1} - t_0`` [s] (= the clip length).
        n_samples: Number T of recorded samples before downsampling.
    """

    times: np.ndarray
    qs: list[np.ndarray]
    object_poses: np.ndarray | None
    arrows: dict[str, tuple[np.ndarray, np.ndarray]]
    duration: float
    n_samples: int


def _series(value: Any, shape: tuple[int, int], name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise ShapeError(name, shape, tuple(arr.shape))
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(name, f"array of shape {arr.shape} with non-finite entries")
    return arr


def prepare_replay(
    robots: Sequence[Robot],
    times: np.ndarray,
    qs: Sequence[np.ndarray],
    object_poses: np.ndarray | None = None,
    arrows: ArrowSeries | None = None,
    fps: float = 30.0,
) -> ReplayData:
    """Check the series against the robots and keep about ``fps`` samples per second.

    Args:
        robots: The arms; ``qs[i]`` must be (T, ``robots[i].nq``).
        times: Sample times [s], strictly increasing, shape (T,), T >= 2.
        qs: Joint positions [rad] per arm, shape (T, nq_i).
        object_poses: (T, 7) object CoM position [m] + quaternion (x, y, z, w) (normalised here), or None.
        arrows: name -> (points [m], forces [N]) shapes (T, 3), or None.
        fps: Keyframes per second [1/s].

    Returns:
        The validated, downsampled :class:`ReplayData`.

    Raises:
        ShapeError: a series has the wrong shape (wrong T, wrong nq, one configuration list per robot).
        NonFiniteError: NaN or inf in a series.
        InvalidInputError: times not increasing or < 2 samples; zero quaternion; empty arrow name.
        NotPositiveError: ``fps`` <= 0.
    """
    fps = as_positive(fps, "fps")
    t = check_times(times)
    n = t.shape[0]
    if len(qs) != len(robots):
        raise ShapeError("qs (one (T, nq) array per robot)", (len(robots),), (len(qs),))
    q_all = [_series(q, (n, r.nq), f"qs[{i}]") for i, (q, r) in enumerate(zip(qs, robots))]
    poses = None
    if object_poses is not None:
        poses = _series(object_poses, (n, 7), "object_poses")
        poses = np.column_stack([poses[:, :3], _unit_quaternions(poses[:, 3:], "object_poses[:, 3:]")])
    arr: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for name, pair in (arrows or {}).items():
        if not name or "/" in name:
            raise InvalidInputError(f"arrow names must be non-empty without '/', got {name!r}", name="arrows")
        if len(pair) != 2:
            raise InvalidInputError(f"arrows[{name!r}] must be (points, vectors)", name="arrows", value=pair)
        arr[name] = (_series(pair[0], (n, 3), f"arrows[{name!r}] points"), _series(pair[1], (n, 3), name))
    idx = sample_indices(t, fps)
    return ReplayData(
        times=t[idx],
        qs=[q[idx] for q in q_all],
        object_poses=None if poses is None else poses[idx],
        arrows={k: (p[idx], v[idx]) for k, (p, v) in arr.items()},
        duration=float(t[-1] - t[0]),
        n_samples=n,
    )


def _build_scene(
    robots: Sequence[Robot],
    payload: Payload | None,
    data: ReplayData,
    *,
    walls: Sequence[WallSpec],
    obstacles: Sequence[ObstacleSpec] = (),
    wall_size: tuple[float, float] = (1.0, 1.0),
    arrow_scale: float,
    fps: float,
    visual: bool,
    viewer: Any = None,
    camera: tuple[np.ndarray, np.ndarray] | None = None,
    colors: Sequence[Sequence[float] | None] | None = None,
    play: bool = True,
    title: str = "mic-pin replay",
) -> MeshcatScene:
    wall_list = [as_wall(w, wall_size) for w in walls]
    if data.object_poses is not None:  # draw walls around where the object goes
        middle = 0.5 * (data.object_poses[:, :3].min(axis=0) + data.object_poses[:, :3].max(axis=0))
        wall_list = [w if w.center is not None else w.centered_at(middle) for w in wall_list]
    scene = MeshcatScene(
        robots,
        payload,
        walls=wall_list,
        obstacles=obstacles,
        arrows=list(data.arrows),
        visual=visual,
        colors=colors,
        viewer=viewer,
        title=title,
    )
    first = data.object_poses[0] if data.object_poses is not None else None
    scene.display([q[0] for q in data.qs], first)
    if camera is not None:
        scene.set_camera(np.asarray(camera[0]), np.asarray(camera[1]))
    else:
        step = max(1, len(data.times) // 10)
        pts = [scene.geometry_positions([q[k] for q in data.qs]) for k in range(0, len(data.times), step)]
        if data.object_poses is not None:
            pts.append(data.object_poses[:, :3])
        pts.extend(w.point[None, :] for w in scene.walls)
        pts.extend(np.asarray(m.translation)[None, :] for m, _ in scene.obstacles)
        scene.auto_camera(np.vstack(pts))
    scene.animate(data.times, data.qs, data.object_poses, data.arrows, arrow_scale=arrow_scale, fps=fps, play=play)
    if scene.window is not None:
        scene.window.info.update(
            title=title,
            duration=data.duration,
            t0=float(data.times[0]),
            fps=float(fps),
            keyframes=len(data.times),
            samples=data.n_samples,
            robots=scene.names,
            arrows=list(data.arrows),
            arrow_scale=float(arrow_scale),
            camera_position=None if scene.camera_position is None else scene.camera_position.tolist(),
            camera_target=None if scene.camera_target is None else scene.camera_target.tolist(),
        )
        scene.window.caption = (
            f"{title} · {data.duration:.3f} s · {len(robots)} arm(s)"
            + (f" · arrows {arrow_scale:g} m/N" if data.arrows else "")
            + " · Open Controls > Animations to scrub"
        )
    return scene


def replay_html(
    robots: Sequence[Robot],
    payload: Payload | None,
    times: np.ndarray,
    qs: Sequence[np.ndarray],
    object_poses: np.ndarray | None,
    path: str | os.PathLike[str],
    *,
    walls: Sequence[WallSpec] = (),
    arrows: ArrowSeries | None = None,
    arrow_scale: float = 0.01,
    fps: float = 30.0,
    visual: bool = False,
    obstacles: Sequence[ObstacleSpec] = (),
    wall_size: tuple[float, float] = (1.0, 1.0),
    camera: tuple[np.ndarray, np.ndarray] | None = None,
    colors: Sequence[Sequence[float] | None] | None = None,
    title: str = "mic-pin replay",
    play: bool = True,
) -> Path:
    """Write a recorded run as a self-contained offline HTML page with a Meshcat animation and time slider.

    The page needs no server and no network (the viewer's JavaScript and the meshes are inlined). It exposes
    ``window.viewer`` (the Meshcat viewer; ``viewer.animator.seek(t)`` then ``viewer.render()`` scrubs) and
    ``window.micPinReplay`` (``duration``, ``fps``, ``robots``, ...). The clip lasts exactly the recorded
    duration ``times[-1] - times[0]``; keyframes are the recorded samples nearest to a ``fps`` grid.

    Size: by default (``visual=False``) the arms are drawn from their collision meshes (STL for the Pandas and
    URs; a URDF without ``<collision>`` elements falls back to its visual geometry), an order of magnitude smaller
    than ``visual=True``'s detailed DAE meshes (measured sizes in benchmarks/README.md). The planar arms are
    primitives either way.

    Args:
        robots: The arms (loaded with geometry).
        payload: The object, drawn from its ``shape``; None for none.
        times: Sample times [s], strictly increasing, shape (T,), T >= 2.
        qs: Joint positions [rad] per arm, ``qs[i]`` of shape (T, ``robots[i].nq``).
        object_poses: Object CoM position [m] + quaternion (x, y, z, w), shape (T, 7), or None.
        path: Output file (folders created).
        walls: Planes, :class:`WallGlyph` or ``(point, normal[, (width, height)])`` in the world frame [m] (also
            ``mic_pin.sim.Wall`` objects or their metadata dicts, see :func:`~mic_pin.viz.scene.as_wall`).
        arrows: Force arrows, name -> (points [m], forces [N]) of shapes (T, 3), world frame; names starting with
            "contact" are red, "wrist" blue, others orange.
        arrow_scale: Arrow length per newton [m/N].
        fps: Keyframes per second of the animation [1/s].
        visual: Visual meshes (True) or collision meshes (False, default; the visual ones for an arm without
            collision geometry) for the arms.
        obstacles: Fixed solids, ``(placement, Box | Cylinder)`` in the world frame.
        wall_size: (width, height) [m] of walls given without a size.
        camera: (position, target) in the world frame [m]; by default the run's bounding box is framed.
        colors: Per-arm RGBA overriding model colours (see :class:`MeshcatScene`).
        title: Page title and caption.
        play: Start playing once when the page opens.

    Returns:
        The written path.

    Raises:
        ShapeError: ``qs`` / ``object_poses`` / arrow series do not match ``times`` or the robots' ``nq``.
        NonFiniteError: NaN or inf in a series.
        InvalidInputError: ``times`` not strictly increasing or shorter than 2; a zero quaternion; a robot
            without geometry; a malformed wall.
        NotPositiveError: ``fps`` or ``arrow_scale`` <= 0.
    """
    scale = as_positive(arrow_scale, "arrow_scale")
    data = prepare_replay(robots, times, qs, object_poses, arrows, fps)
    scene = _build_scene(
        robots,
        payload,
        data,
        walls=walls,
        obstacles=obstacles,
        wall_size=wall_size,
        arrow_scale=scale,
        fps=fps,
        visual=visual,
        camera=camera,
        colors=colors,
        title=title,
        play=play,
    )
    return write_html(scene.html(), path)


def _ee_positions(robot: Robot, q: np.ndarray) -> np.ndarray:
    """End-effector frame origins [m] in the world frame, for each row of ``q``."""
    data = robot.model.createData()
    out = np.zeros((q.shape[0], 3))
    for k in range(q.shape[0]):
        pin.forwardKinematics(robot.model, data, q[k])
        out[k] = pin.updateFramePlacement(robot.model, data, robot.ee_frame_id).translation
    return out


def series_arrows(
    series: Mapping[str, np.ndarray],
    robots: Sequence[Robot],
    *,
    contact_points: Sequence[np.ndarray] | None = None,
    wrist: bool = True,
    contact: bool = True,
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Force arrows from recorded series (names of ``docs/ARCHITECTURE.md``).

    * ``wrist{i}``: force part of ``wrist_wrench{i}`` (on the object, world-aligned [N]) at arm i's end-effector
      frame origin (forward kinematics of ``q{i}``).
    * ``contact{k}``: ``contact_force_point{k}`` [N] at the contact point: the world series ``contact_point{k}``
      [m] when recorded, else ``contact_points[k]`` (object frame [m]) moved with the object pose, else the
      object CoM. Contact points whose force is zero over the whole record get no arrow.

    Raises:
        ShapeError: ``contact_points`` entries are not 3-vectors.
    """
    t = np.asarray(series["t"])
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    if wrist:
        for i, robot in enumerate(robots):
            key = f"wrist_wrench{i}"
            if key in series and f"q{i}" in series:
                w = np.asarray(series[key], dtype=float)
                out[f"wrist{i}"] = (_ee_positions(robot, np.asarray(series[f"q{i}"], dtype=float)), w[:, :3])
    if contact:
        pos = series.get("object_position")
        quat = series.get("object_quaternion")
        k = 0
        while f"contact_force_point{k}" in series:
            f = np.asarray(series[f"contact_force_point{k}"], dtype=float)
            if not np.any(f[:, :3]):  # never in contact: no arrow
                k += 1
                continue
            if f"contact_point{k}" in series:
                p = np.asarray(series[f"contact_point{k}"], dtype=float)
            elif contact_points is not None and k < len(contact_points) and pos is not None and quat is not None:
                c = np.asarray(contact_points[k], dtype=float)
                if c.shape != (3,):
                    raise ShapeError(f"contact_points[{k}]", (3,), tuple(c.shape))
                qn = _unit_quaternions(np.asarray(quat, dtype=float), "object_quaternion")
                p = np.array([pin.Quaternion(qq[3], *qq[:3]).toRotationMatrix() @ c for qq in qn]) + np.asarray(
                    pos, dtype=float
                )
            elif pos is not None:
                p = np.asarray(pos, dtype=float)
            else:
                p = np.zeros((t.shape[0], 3))
            out[f"contact{k}"] = (p, f[:, :3])
            k += 1
    return out


@dataclass(frozen=True)
class _ResultInputs:
    times: np.ndarray
    qs: list[np.ndarray]
    object_poses: np.ndarray | None
    arrows: dict[str, tuple[np.ndarray, np.ndarray]]
    walls: list[Any]


def _scene_metadata(result: Any) -> Mapping[str, Any]:
    meta = getattr(result, "metadata", None)
    scene = meta.get("scene") if isinstance(meta, Mapping) else None
    return scene if isinstance(scene, Mapping) else {}


def _result_inputs(
    result: Any,
    robots: Sequence[Robot],
    contact_points: Sequence[np.ndarray] | None,
    forces: bool,
    walls: Sequence[WallSpec] | None,
) -> _ResultInputs:
    series = getattr(result, "series", None)
    if not isinstance(series, Mapping):
        raise InvalidInputError(
            f"result must have a .series dict (like mic_pin.sim.SimResult), got {type(result).__name__}",
            name="result",
        )
    missing = [k for k in ["t", *(f"q{i}" for i in range(len(robots)))] if k not in series]
    if missing:
        raise InvalidInputError(
            f"result.series lacks {missing} (has {sorted(series)[:20]}); one q<i> per robot is needed",
            name="result",
        )
    scene_meta = _scene_metadata(result)
    if contact_points is None and scene_meta.get("contact_points") is not None:
        contact_points = [np.asarray(c, dtype=float) for c in scene_meta["contact_points"]]
    if walls is None:
        walls = list(scene_meta.get("walls") or [])
    poses = None
    if "object_position" in series and "object_quaternion" in series:
        poses = np.column_stack([np.asarray(series["object_position"]), np.asarray(series["object_quaternion"])])
    arrows = series_arrows(series, robots, contact_points=contact_points) if forces else {}
    qs = [np.asarray(series[f"q{i}"]) for i in range(len(robots))]
    return _ResultInputs(np.asarray(series["t"]), qs, poses, arrows, list(walls))


def replay_from_result(
    result: Any,
    robots: Sequence[Robot],
    payload: Payload | None,
    path: str | os.PathLike[str],
    walls: Sequence[WallSpec] | None = None,
    *,
    forces: bool = True,
    contact_points: Sequence[np.ndarray] | None = None,
    **kwargs: Any,
) -> Path:
    """:func:`replay_html` of a recorded run (anything with a ``series`` dict named like ``SimResult``'s).

    Uses ``t``, ``q0``, ``q1``, ..., ``object_position`` + ``object_quaternion`` and, when ``forces``, arrows
    from ``wrist_wrench{i}`` and ``contact_force_point{k}`` (see :func:`series_arrows`). Walls and contact
    points default to ``result.metadata["scene"]["walls"]`` / ``["contact_points"]`` when recorded (as
    ``mic_pin.sim`` does).

    Args:
        result: The run (``result.series[name]`` arrays with time along axis 0; optional ``metadata``).
        robots: The arms, in the order of ``q0``, ``q1``, ...
        payload: The object (for its shape), or None.
        path: Output HTML file.
        walls: Planes (see :func:`replay_html`); None: the result's scene walls, if any; ``()`` for none.
        forces: Draw wrist and contact force arrows when their series exist.
        contact_points: Contact points in the object frame [m] (one per ``contact_force_point{k}``), used when
            ``contact_point{k}`` is not recorded; None: the result's scene contact points, if any.
        **kwargs: Passed to :func:`replay_html` (``arrow_scale``, ``fps``, ``visual``, ``camera``, ``title``,
            ``wall_size``, ``obstacles``...).

    Raises:
        InvalidInputError: ``result`` has no ``series`` or lacks ``t`` / a ``q{i}``; and what
            :func:`replay_html` raises.
    """
    r = _result_inputs(result, robots, contact_points, forces, walls)
    return replay_html(
        robots, payload, r.times, r.qs, r.object_poses, path, walls=r.walls, arrows=r.arrows or None, **kwargs
    )


class Replay:
    """A replay for notebooks: an animated Meshcat scene, offline by default, or on a live Meshcat server.

    Offline (default): :meth:`render_static` / :meth:`show` embed the self-contained page in the notebook
    (it keeps working once the kernel is gone); :meth:`save` writes it. Live (``live=True``): a
    ``meshcat.Visualizer()`` server is started and :meth:`jupyter_cell` shows its viewer (blank
    once the kernel stops); :meth:`render_static` then asks the server for the page.

    Args:
        robots, payload, times, qs, object_poses, walls, arrows, arrow_scale, fps, visual, camera, colors, title,
        obstacles, wall_size: As :func:`replay_html`. ``visual`` defaults to False here (light pages in notebooks).
        live: Use a live Meshcat server instead of the offline recorder.
        viewer: An existing ``meshcat.Visualizer`` to draw into (implies live).

    Attributes:
        scene: The :class:`MeshcatScene`.
        data: The validated, downsampled :class:`ReplayData`.
        duration: The recorded duration [s] (= the animation length).
    """

    def __init__(
        self,
        robots: Sequence[Robot],
        payload: Payload | None,
        times: np.ndarray,
        qs: Sequence[np.ndarray],
        object_poses: np.ndarray | None = None,
        *,
        walls: Sequence[WallSpec] = (),
        arrows: ArrowSeries | None = None,
        arrow_scale: float = 0.01,
        fps: float = 30.0,
        visual: bool = False,
        camera: tuple[np.ndarray, np.ndarray] | None = None,
        colors: Sequence[Sequence[float] | None] | None = None,
        title: str = "mic-pin replay",
        obstacles: Sequence[ObstacleSpec] = (),
        wall_size: tuple[float, float] = (1.0, 1.0),
        live: bool = False,
        viewer: Any = None,
    ) -> None:
        scale = as_positive(arrow_scale, "arrow_scale")
        self.data = prepare_replay(robots, times, qs, object_poses, arrows, fps)
        if viewer is None and live:
            import meshcat

            viewer = meshcat.Visualizer()
        self.scene = _build_scene(
            robots,
            payload,
            self.data,
            walls=walls,
            obstacles=obstacles,
            wall_size=wall_size,
            arrow_scale=scale,
            fps=fps,
            visual=visual,
            viewer=viewer,
            camera=camera,
            colors=colors,
            title=title,
        )
        self.duration = self.data.duration

    @classmethod
    def from_result(
        cls,
        result: Any,
        robots: Sequence[Robot],
        payload: Payload | None,
        walls: Sequence[WallSpec] | None = None,
        *,
        forces: bool = True,
        contact_points: Sequence[np.ndarray] | None = None,
        **kwargs: Any,
    ) -> Replay:
        """A :class:`Replay` of a recorded run (arguments as :func:`replay_from_result`)."""
        r = _result_inputs(result, robots, contact_points, forces, walls)
        return cls(robots, payload, r.times, r.qs, r.object_poses, walls=r.walls, arrows=r.arrows or None, **kwargs)

    @property
    def live(self) -> bool:
        """True when drawing on a Meshcat server."""
        return self.scene.window is None

    def html(self) -> str:
        """The self-contained page."""
        return self.scene.html()

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the self-contained page to ``path``."""
        return write_html(self.html(), path)

    def render_static(self, height: int = 480) -> Any:
        """An ``IPython.display.HTML`` embedding the page (an iframe ``srcdoc``): works offline, after the kernel."""
        from html import escape

        from IPython.display import HTML

        return HTML(
            f'<div style="height: {int(height)}px; width: 100%; overflow: hidden; resize: both">'
            f'<iframe srcdoc="{escape(self.html(), quote=True)}" style="width: 100%; height: 100%; border: none">'
            "</iframe></div>"
        )

    show = render_static

    def jupyter_cell(self, height: int = 480) -> Any:
        """The live viewer in a notebook cell (needs ``live=True``; blank once the kernel is gone).

        Raises:
            InvalidInputError: the replay is offline (use :meth:`render_static`).
        """
        if not self.live:
            raise InvalidInputError("jupyter_cell() needs Replay(..., live=True); use render_static() offline")
        return self.scene.vis.jupyter_cell(height=height)

    def url(self) -> str | None:
        """The live viewer's URL (None offline)."""
        return None if not self.live else str(self.scene.vis.url())

    def _repr_html_(self) -> str:
        return str(self.render_static().data)
