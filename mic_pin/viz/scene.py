"""A Meshcat scene of a cooperative-manipulation task: arms, the held object, walls and force arrows.

Layout of the Meshcat tree (all under the visualizer's root ``/meshcat``)::

    robots/<name>/visuals/<geometry>   each arm from its Pinocchio geometry model, one <name> per arm
    object/shape                       the payload's box or cylinder; ``object`` carries its pose
    walls/wall<k>                      thin boxes: the surface passes through the given point
    obstacles/obstacle<k>              fixed boxes / cylinders
    arrows/<name>/{shaft,head}         force arrows (cylinder + cone), scaled per frame

Arm names come from the model names (``prefix + name``, see :func:`mic_pin.core.robots.load_robot`); repeats get
``_2``, ``_3``, ... so several copies of one robot coexist even without prefixes.

Camera: Meshcat 0.3.2's orbit controls always look at the viewer's world origin and Pinocchio's camera helpers
fail with it (``set_cam_pos`` is missing). So :meth:`MeshcatScene.set_camera` moves the *scene* (``/meshcat``, the
grid and the axes) by ``-target`` and puts the camera at ``position - target``: the view is the requested one and
the grid stays on the floor ``z = 0`` of the scene.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from mic_pin.core.payload import Box, Cylinder, Payload
from mic_pin.exceptions import InvalidInputError, ShapeError
from mic_pin.validation import as_positive, as_unit_vector, as_vector
from mic_pin.viz.animation import add_track, continuous_quaternions, frames_of

if TYPE_CHECKING:
    from mic_pin.core.robots import Robot
    from mic_pin.viz.html import RecordingWindow

__all__ = ["PALETTE", "Arrow", "MeshcatScene", "WallGlyph", "as_wall"]

#: Colours (RGBA in [0, 1]) given to arms drawn from collision meshes or plain primitives, one per arm.
PALETTE: tuple[tuple[float, float, float, float], ...] = (
    (0.85, 0.85, 0.88, 1.0),
    (0.55, 0.70, 0.90, 1.0),
    (0.90, 0.75, 0.50, 1.0),
    (0.60, 0.85, 0.60, 1.0),
    (0.85, 0.60, 0.80, 1.0),
)
_DEFAULT_MESH_COLOR = np.array([0.9, 0.9, 0.9, 1.0])  # Pinocchio's colour for geometry without a material
_EZ = np.array([0.0, 0.0, 1.0])
# Meshcat (three.js) cylinders and cones run along y; this turns y into z.
_Y_TO_Z = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


def _rgb_int(rgba: Sequence[float]) -> int:
    r, g, b = (round(255 * float(np.clip(c, 0.0, 1.0))) for c in rgba[:3])
    return r * 256**2 + g * 256 + b


@dataclass(frozen=True)
class WallGlyph:
    """A wall as drawn: a thin box whose front face is the plane through ``point`` with normal ``normal``.

    Only a picture; the plant's contact plane is :class:`mic_pin.sim.Wall` (:func:`as_wall` draws one).

    Attributes:
        point: A point of the wall surface in the world frame [m], shape (3,).
        normal: Outward normal (towards free space), normalised on construction, shape (3,).
        size: Extent of the drawn face (width, height) [m]; see :meth:`placement` for the axes.
        thickness: Depth of the drawn box behind the surface [m].
        color: RGBA in [0, 1].
        center: Where the drawn face is centred: this point projected on the plane (None: ``point``) [m].
    """

    point: np.ndarray
    normal: np.ndarray
    size: tuple[float, float] = (1.0, 1.0)
    thickness: float = 0.01
    color: tuple[float, float, float, float] = (0.6, 0.6, 0.65, 0.6)
    center: np.ndarray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "point", as_vector(self.point, 3, "WallGlyph.point"))
        object.__setattr__(self, "normal", as_unit_vector(self.normal, 3, "WallGlyph.normal", field="normal"))
        size = as_vector(self.size, 2, "WallGlyph.size")
        object.__setattr__(
            self, "size", (as_positive(size[0], "WallGlyph.size[0]"), as_positive(size[1], "WallGlyph.size[1]"))
        )
        object.__setattr__(self, "thickness", as_positive(self.thickness, "WallGlyph.thickness"))
        if self.center is not None:
            c = as_vector(self.center, 3, "WallGlyph.center")
            object.__setattr__(self, "center", c - float((c - self.point) @ self.normal) * self.normal)

    def placement(self) -> pin.SE3:
        """Placement of the drawn box's centre, ``thickness / 2`` behind the surface.

        Axes: z along the normal; y ("height") along the world z axis projected on the plane (the world y axis
        for horizontal planes); x ("width") = y × z, horizontal for a vertical wall.
        """
        n = self.normal
        up = _EZ - float(_EZ @ n) * n
        if np.linalg.norm(up) < 1e-9:  # a floor or a ceiling
            up = np.array([0.0, 1.0, 0.0]) - float(n[1]) * n
        e2 = up / np.linalg.norm(up)
        rot = np.column_stack([np.cross(e2, n), e2, n])
        on_plane = self.point if self.center is None else self.center
        return pin.SE3(rot, on_plane - 0.5 * self.thickness * n)

    def centered_at(self, point: np.ndarray) -> WallGlyph:
        """The same wall drawn centred on the projection of ``point`` [m] onto its plane."""
        return dataclasses.replace(self, center=np.asarray(point, dtype=float))


def as_wall(spec: Any, size: tuple[float, float] = (1.0, 1.0)) -> WallGlyph:
    """A :class:`WallGlyph` from any of the ways a wall is given.

    A WallGlyph, a tuple ``(point, normal)`` / ``(point, normal, (width, height))``, a mapping with ``"point"`` and
    ``"normal"`` (as in ``SimResult.metadata["scene"]["walls"]``), or any object with ``point`` and ``normal``
    attributes (e.g. ``mic_pin.sim.Wall``, same convention: the normal points to the
    free side).

    Args:
        spec: The wall description.
        size: (width, height) [m] used when ``spec`` gives none.

    Raises:
        InvalidInputError: the tuple has another length, or ``spec`` is none of the above.
    """
    if isinstance(spec, WallGlyph):
        return spec
    if isinstance(spec, Mapping) and "point" in spec and "normal" in spec:
        return WallGlyph(np.asarray(spec["point"]), np.asarray(spec["normal"]), tuple(spec.get("size", size)))
    if hasattr(spec, "point") and hasattr(spec, "normal"):
        return WallGlyph(np.asarray(spec.point), np.asarray(spec.normal), tuple(getattr(spec, "size", size)))
    if isinstance(spec, str) or not isinstance(spec, Sequence):
        raise InvalidInputError(
            "a wall is a WallGlyph, (point, normal[, (width, height)]) or has .point/.normal; "
            f"got {type(spec).__name__}",
            name="walls",
            value=spec,
        )
    items = tuple(spec)
    if len(items) == 2:
        return WallGlyph(np.asarray(items[0]), np.asarray(items[1]), size)
    if len(items) == 3:
        return WallGlyph(np.asarray(items[0]), np.asarray(items[1]), tuple(items[2]))
    raise InvalidInputError(
        f"a wall is (point, normal) or (point, normal, (width, height)); got {len(items)} items",
        name="walls",
        value=spec,
    )


@dataclass(frozen=True)
class Arrow:
    """Drawing parameters of one force arrow.

    Attributes:
        color: RGBA in [0, 1].
        radius: Shaft radius [m].
        head_radius: Cone base radius [m].
        head_length: Cone length [m] (shorter arrows shrink the cone with them).
        anchor: ``"tail"``: the arrow starts at the application point; ``"tip"``: it ends there, drawn on the side
            the force comes from (a push seen from outside the pushed body).
        on_top: Draw over everything (no depth test), so arrows inside links or the object stay visible.
    """

    color: tuple[float, float, float, float] = (0.9, 0.2, 0.1, 1.0)
    radius: float = 0.006
    head_radius: float = 0.016
    head_length: float = 0.04
    anchor: str = "tail"
    on_top: bool = True

    def __post_init__(self) -> None:
        if self.anchor not in ("tail", "tip"):
            raise InvalidInputError(f"Arrow.anchor must be 'tail' or 'tip', got {self.anchor!r}", name="anchor")


def default_arrow(name: str) -> Arrow:
    """The colour and anchoring of a force arrow, from its name.

    Contact forces (names starting with "contact"): red, tip at the contact point (the environment pushes the
    object, so the arrow stays outside it); wrist wrenches ("wrist..."): blue, from the end effector; others:
    orange, from the point.
    """
    if name.startswith("contact"):
        return Arrow(color=(0.9, 0.15, 0.1, 1.0), anchor="tip")
    if name.startswith("wrist"):
        return Arrow(color=(0.15, 0.35, 0.95, 1.0))
    return Arrow(color=(0.95, 0.6, 0.1, 1.0))


def with_geometry(robot: Robot) -> Robot:
    """``robot`` itself if it has geometry, else the same arm reloaded with its meshes (same base and prefix).

    The reload is checked: same joint names and the same end-effector placement at ``robot.q0``.

    Raises:
        InvalidInputError: the robot cannot be reloaded identically (e.g. a model built or edited in code).
    """
    if robot.visual_model is not None and robot.collision_model is not None:
        return robot
    from mic_pin.core.robots import ROBOTS, load_robot

    source = robot.name if robot.name in ROBOTS else robot.urdf_path
    problem = "no registry name or URDF path"
    if source is not None:
        try:
            ee = robot.ee_frame[len(robot.prefix) :] if robot.ee_frame.startswith(robot.prefix) else robot.ee_frame
            loaded = load_robot(
                source,
                base=robot.base,
                prefix=robot.prefix,
                ee_frame=ee,
                locked_joints=list(robot.locked_joints),
                approach_axis=robot.approach_axis,
            )
        except Exception as e:  # any loading problem means: cannot draw this robot
            problem = f"reloading failed: {e}"
        else:
            same = list(loaded.model.names) == list(robot.model.names) and loaded.nq == robot.nq
            if same:
                d0, d1 = robot.model.createData(), loaded.model.createData()
                pin.framesForwardKinematics(robot.model, d0, robot.q0)
                pin.framesForwardKinematics(loaded.model, d1, robot.q0)
                fid = loaded.model.getFrameId(robot.ee_frame)
                same = fid < len(loaded.model.frames) and d0.oMf[robot.ee_frame_id].isApprox(d1.oMf[fid], 1e-9)
            if same:
                return loaded
            problem = "the reloaded model differs from the given one"
    raise InvalidInputError(
        f"robot {robot.model.name!r} has no geometry and cannot be reloaded with it ({problem}): "
        "load it with load_robot(..., with_geometry=True)",
        name="robots",
        value=robot.model.name,
    )


def _node_name(raw: str, taken: set[str]) -> str:
    base = (raw or "robot").replace("/", "_").strip() or "robot"
    name, k = base, 2
    while name in taken:
        name, k = f"{base}_{k}", k + 1
    taken.add(name)
    return name


class MeshcatScene:
    """Arms, object, walls and force arrows in one Meshcat visualizer; static poses or an animation.

    Args:
        robots: The arms (:class:`mic_pin.core.robots.Robot`); arms loaded without geometry are reloaded with it (see
            :func:`with_geometry`).
        payload: The held object (drawn from ``payload.shape``; nothing drawn when None or without shape).
        walls: Planes: :class:`WallGlyph`, ``(point, normal[, (width, height)])`` tuples, or objects / mappings with
            ``point`` and ``normal`` (see :func:`as_wall`), world frame [m].
        obstacles: Fixed solids: ``(placement, shape)`` with a ``pin.SE3`` (or 4x4 matrix) in the world frame and
            a :class:`~mic_pin.core.payload.Box` or :class:`~mic_pin.core.payload.Cylinder` (axis along local z).
        wall_size: (width, height) [m] of walls given without a size.
        arrows: Names of the force arrows to create (or name -> :class:`Arrow` for custom looks).
        visual: Draw the arms from their visual models (Panda: detailed DAE meshes, a large page) or, when
            False, from their collision models (Panda: STL meshes, an order of magnitude smaller); an arm whose
            chosen model has no geometry (a URDF without ``<collision>`` elements) is drawn from the other one.
        colors: One RGBA per arm overriding the model colours (None: the URDF's visual colours; collision meshes
            and visual models without any material get :data:`PALETTE` colours, one per arm).
        viewer: A ``meshcat.Visualizer`` to draw into (e.g. a live one, ``meshcat.Visualizer()``); by default an
            offline one on a :class:`~mic_pin.viz.html.RecordingWindow` (no server, no zmq).
        title: Page title for :meth:`html`.

    Raises:
        InvalidInputError: a robot has no geometry model, or ``colors`` has the wrong length.
    """

    def __init__(
        self,
        robots: Sequence[Robot],
        payload: Payload | None = None,
        *,
        walls: Sequence[Any] = (),
        obstacles: Sequence[tuple[Any, Box | Cylinder]] = (),
        wall_size: tuple[float, float] = (1.0, 1.0),
        arrows: Sequence[str] | Mapping[str, Arrow] = (),
        visual: bool = True,
        colors: Sequence[Sequence[float] | None] | None = None,
        viewer: Any = None,
        title: str = "mic-pin replay",
    ) -> None:
        import meshcat
        from pinocchio.visualize.meshcat_visualizer import MeshcatVisualizer

        from mic_pin.viz.html import RecordingWindow

        self.robots = list(robots)
        self.payload = payload
        self.walls = [as_wall(w, wall_size) for w in walls]
        self.visual = bool(visual)
        if colors is not None and len(colors) != len(self.robots):
            raise InvalidInputError(
                f"colors must give one RGBA (or None) per robot: {len(self.robots)}, got {len(colors)}",
                name="colors",
                value=colors,
            )
        self.window: RecordingWindow | None = None
        if viewer is None:
            self.window = RecordingWindow(title=title)
            viewer = meshcat.Visualizer(window=self.window)
        self.vis: Any = viewer
        self._mg = meshcat.geometry

        taken: set[str] = set()
        self.names: list[str] = []
        self._viz: list[Any] = []
        self._node_paths: list[list[Any]] = []
        for i, robot in enumerate(self.robots):
            src, geom = robot, robot.visual_model if self.visual else robot.collision_model
            if geom is None:
                src = with_geometry(robot)
                geom = src.visual_model if self.visual else src.collision_model
            if geom is not None and geom.ngeoms == 0:  # e.g. a URDF without <collision>: draw the other model
                other = src.collision_model if self.visual else src.visual_model
                geom = other if other is not None and other.ngeoms else geom
            if geom is None:
                kind = "visual" if self.visual else "collision"
                raise InvalidInputError(
                    f"robot {i} ({robot.model.name!r}) has no {kind} model: load it with "
                    "load_robot(..., with_geometry=True)",
                    name="robots",
                    value=robot.model.name,
                )
            name = _node_name(str(robot.model.name), taken)
            color = None if colors is None else colors[i]
            plain = all(np.allclose(o.meshColor, _DEFAULT_MESH_COLOR) for o in geom.geometryObjects) and not any(
                str(o.meshPath).lower().endswith(".dae") for o in geom.geometryObjects
            )
            if color is None and (not self.visual or plain):  # collision meshes' URDF colours mean nothing
                color = PALETTE[i % len(PALETTE)]
            viz = MeshcatVisualizer(robot.model, None, geom)
            viz.initViewer(viewer=self.vis)
            viz.loadViewerModel(rootNodeName=f"robots/{name}", visual_color=None if color is None else list(color))
            self.names.append(name)
            self._viz.append(viz)
            self._node_paths.append(
                [self.vis[viz.getViewerNodeName(o, pin.GeometryType.VISUAL)].path for o in geom.geometryObjects]
            )
            viz.display(robot.q0)

        self._draw_object()
        for k, wall in enumerate(self.walls):
            node = self.vis[f"walls/wall{k}"]
            mat = self._mg.MeshLambertMaterial(color=_rgb_int(wall.color), opacity=float(wall.color[3]))
            node.set_object(self._mg.Box([wall.size[0], wall.size[1], wall.thickness]), mat)
            node.set_transform(wall.placement().homogeneous)
        self.obstacles: list[tuple[pin.SE3, Box | Cylinder]] = []
        for k, (placement, shape) in enumerate(obstacles):
            m = placement if isinstance(placement, pin.SE3) else pin.SE3(np.asarray(placement, dtype=float))
            self._draw_solid(f"obstacles/obstacle{k}", shape, (0.55, 0.55, 0.6), 1.0)
            self.vis[f"obstacles/obstacle{k}"].set_transform(m.homogeneous)
            self.obstacles.append((m, shape))

        self.arrows: dict[str, Arrow] = (
            dict(arrows) if isinstance(arrows, Mapping) else {n: default_arrow(n) for n in arrows}
        )
        for name, style in self.arrows.items():
            self._draw_arrow(name, style)
        self.camera_position: np.ndarray | None = None
        self.camera_target: np.ndarray | None = None

    # ----------------------------------------------------------------------------------------------- drawing
    def _draw_object(self) -> None:
        shape = None if self.payload is None else self.payload.shape
        if shape is not None:
            self._draw_solid("object", shape, (0.95, 0.55, 0.15), 0.9)

    def _draw_solid(self, path: str, shape: Any, rgb: tuple[float, float, float], opacity: float) -> None:
        """A box or a cylinder (axis z) centred on node ``path`` (geometry in ``path/shape``)."""
        mat = self._mg.MeshLambertMaterial(color=_rgb_int(rgb), opacity=opacity)
        node = self.vis[f"{path}/shape"]
        if isinstance(shape, Box):
            node.set_object(self._mg.Box([float(s) for s in shape.size]), mat)
        elif isinstance(shape, Cylinder):
            node.set_object(self._mg.Cylinder(float(shape.length), float(shape.radius)), mat)
            node.set_transform(_Y_TO_Z)
        else:
            raise InvalidInputError(
                f"cannot draw {type(shape).__name__} at {path}: use a mic_pin.core.payload.Box or Cylinder",
                name="shape",
                value=shape,
            )

    def _draw_arrow(self, name: str, style: Arrow) -> None:
        extra = {"transparent": True, "depthTest": False} if style.on_top else {}  # transparent: drawn last
        mat = self._mg.MeshLambertMaterial(color=_rgb_int(style.color), opacity=float(style.color[3]), **extra)
        shaft = self.vis[f"arrows/{name}/shaft/geom"]
        shaft.set_object(self._mg.Cylinder(1.0, style.radius), mat)
        t_shaft = _Y_TO_Z.copy()
        t_shaft[2, 3] = 0.5  # unit shaft from z = 0 to z = 1
        shaft.set_transform(t_shaft)
        head = self.vis[f"arrows/{name}/head/geom"]
        head.set_object(self._mg.Cylinder(style.head_length, radiusTop=0.0, radiusBottom=style.head_radius), mat)
        t_head = _Y_TO_Z.copy()
        t_head[2, 3] = 0.5 * style.head_length  # base at z = 0, tip at z = head_length
        head.set_transform(t_head)
        self._set_arrow_static(name, np.zeros(3), np.zeros(3))

    def _arrow_keys(
        self, name: str, points: np.ndarray, vectors: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per-sample shaft scale, head position / scale and the common quaternion of arrow ``name``.

        ``vectors`` are already scaled to lengths [m]. Returns shaft_scale (K,3), head_pos (K,3), head_scale (K,3),
        quat (K,4) xyzw, and the shaft (tail) position: ``points``, or ``points - vectors`` for ``anchor="tip"``.
        """
        style = self.arrows[name]
        lengths = np.linalg.norm(vectors, axis=1)
        if style.anchor == "tip":
            points = points - vectors
        quats = np.zeros((points.shape[0], 4))
        u_prev = _EZ
        dirs = np.zeros_like(points)
        for k in range(points.shape[0]):
            u = vectors[k] / lengths[k] if lengths[k] > 1e-12 else u_prev
            dirs[k] = u
            quats[k] = pin.Quaternion.FromTwoVectors(_EZ, u).coeffs()
            u_prev = u
        quats = continuous_quaternions(quats)
        hs = np.clip(lengths / (2.0 * style.head_length), 1e-6, 1.0)  # the cone takes at most half the arrow
        head_len = hs * style.head_length
        shaft_len = np.maximum(lengths - head_len, 1e-6)
        shaft_scale = np.column_stack([np.ones_like(lengths), np.ones_like(lengths), shaft_len])
        shaft_scale[lengths <= 1e-12, :2] = 1e-6  # zero force: nothing visible
        head_pos = points + dirs * shaft_len[:, None]
        head_scale = np.repeat(hs[:, None], 3, axis=1)
        return shaft_scale, head_pos, head_scale, quats, points

    def _set_arrow_static(self, name: str, point: np.ndarray, vector: np.ndarray) -> None:
        shaft_scale, head_pos, head_scale, quats, pts = self._arrow_keys(name, point[None, :], vector[None, :])
        rot = pin.Quaternion(quats[0, 3], *quats[0, :3]).toRotationMatrix()
        for part, pos, scale in (("shaft", pts[0], shaft_scale[0]), ("head", head_pos[0], head_scale[0])):
            m = np.eye(4)
            m[:3, :3] = rot @ np.diag(scale)
            m[:3, 3] = pos
            self.vis[f"arrows/{name}/{part}"].set_transform(m)

    # ----------------------------------------------------------------------------------------------- state
    def display(
        self,
        qs: Sequence[np.ndarray],
        object_pose: np.ndarray | None = None,
        arrows: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
        arrow_scale: float = 0.01,
    ) -> None:
        """Show one instant: arm configurations, object pose and arrows (static, no animation).

        Args:
            qs: One configuration per arm [rad], shapes (nq_i,).
            object_pose: Object CoM position [m] and quaternion (x, y, z, w), shape (7,).
            arrows: name -> (application point [m], force [N]) in the world frame, shapes (3,), (3,).
            arrow_scale: Arrow length per newton [m/N].

        Raises:
            ShapeError: wrong number of configurations or wrong sizes.
        """
        if len(qs) != len(self.robots):
            raise ShapeError("qs (one configuration per robot)", (len(self.robots),), (len(qs),))
        for i, (viz, robot) in enumerate(zip(self._viz, self.robots)):
            viz.display(as_vector(qs[i], robot.nq, f"qs[{i}]"))
        if object_pose is not None:
            pose = as_vector(object_pose, 7, "object_pose")
            quat = _unit_quaternions(pose[None, 3:], "object_pose[3:]")[0]
            self.vis["object"].set_transform(pin.SE3(pin.Quaternion(quat[3], *quat[:3]), pose[:3]).homogeneous)
        scale = as_positive(arrow_scale, "arrow_scale")
        for name, (p, f) in (arrows or {}).items():
            if name not in self.arrows:
                raise InvalidInputError(f"unknown arrow {name!r}; this scene has {sorted(self.arrows)}", name=name)
            self._set_arrow_static(name, as_vector(p, 3, f"arrows[{name!r}] point"), scale * as_vector(f, 3, name))

    def set_camera(self, position: np.ndarray, target: np.ndarray) -> None:
        """Look from ``position`` at ``target`` (world frame [m]).

        Meshcat 0.3.2's orbit controls always aim at the viewer's origin, so the scene (``/meshcat``, the grid, the
        axes) is moved by ``-target`` and the camera placed at ``position - target``.
        """
        pos = as_vector(position, 3, "camera position")
        tgt = as_vector(target, 3, "camera target")
        shift = np.eye(4)
        shift[:3, 3] = -tgt
        for node in ("/meshcat", "/Grid", "/Axes"):
            self.vis[node].set_transform(shift)
        x, y, z = pos - tgt
        # The default camera sits in a y-up frame rotated +90 deg about x: world (x, y, z) is (x, z, -y) there.
        self.vis["/Cameras/default/rotated/<object>"].set_property("position", [float(x), float(z), float(-y)])
        self.camera_position, self.camera_target = pos, tgt

    def auto_camera(self, points: np.ndarray, direction: Sequence[float] | None = None) -> None:
        """Frame the given world points [m] (shape (N, 3)): aim at their bounding-box centre from ``direction``.

        The default direction is (1, 0.45, 0.5) (front, right, above), or (0.15, -0.45, 1) (nearly top-down) when
        the points are flat (z extent below 5 % of the horizontal one: planar arms). The distance,
        1.25 r / tan(37.5 deg) for the radius r of the sphere about the centre holding every point (plus 0.1 m for
        the links' thickness), fits it in Meshcat's 75 deg vertical field of view. When the direction would put
        the camera behind a wall, its horizontal part is mirrored through the wall so the camera looks from the
        free side.
        """
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        if pts.shape[0] == 0:  # nothing to frame: the origin
            pts = np.zeros((1, 3))
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        centre = 0.5 * (lo + hi)
        radius = max(float(np.max(np.linalg.norm(pts - centre, axis=1))) + 0.1, 0.3)  # + 0.1 m: link thickness
        if direction is None:
            flat = (hi[2] - lo[2]) < 0.05 * max(float(np.linalg.norm((hi - lo)[:2])), 1e-9)
            direction = (0.15, -0.45, 1.0) if flat else (1.0, 0.45, 0.5)
        d = np.asarray(direction, dtype=float)
        d = d / np.linalg.norm(d)
        for wall in self.walls:
            n_h = wall.normal * np.array([1.0, 1.0, 0.0])
            if float(d @ wall.normal) < 0.0 and np.linalg.norm(n_h) > 1e-9:
                n_h = n_h / np.linalg.norm(n_h)
                d = d - 2.0 * float(d @ n_h) * n_h
        dist = 1.25 * radius / np.tan(np.deg2rad(37.5))
        self.set_camera(centre + dist * d, centre)

    def geometry_positions(self, qs: Sequence[np.ndarray]) -> np.ndarray:
        """World positions [m] of every arm geometry origin and every frame origin at configurations ``qs``."""
        out: list[np.ndarray] = []
        for i, (viz, robot) in enumerate(zip(self._viz, self.robots)):
            q = as_vector(qs[i], robot.nq, f"qs[{i}]")
            pin.framesForwardKinematics(viz.model, viz.data, q)
            pin.updateGeometryPlacements(viz.model, viz.data, viz.visual_model, viz.visual_data)
            out.extend(np.array(m.translation) for m in viz.visual_data.oMg)
            out.extend(np.array(m.translation) for m in viz.data.oMf)
        return np.array(out).reshape(-1, 3)

    # ----------------------------------------------------------------------------------------------- animation
    def animate(
        self,
        times: np.ndarray,
        qs: Sequence[np.ndarray],
        object_poses: np.ndarray | None = None,
        arrows: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
        *,
        arrow_scale: float = 0.01,
        fps: float = 30.0,
        play: bool = True,
    ) -> Any:
        """Build and set the Meshcat animation of already-validated keyframe samples.

        Every row is one keyframe at its own time (``times[k] - times[0]`` seconds into the clip), so the clip
        lasts ``times[-1] - times[0]``. Use :func:`mic_pin.viz.replay_html` for recorded runs: it validates and
        downsamples first.

        Args:
            times: Keyframe times [s], strictly increasing, shape (K,).
            qs: Per arm, configurations [rad], shape (K, nq_i).
            object_poses: Object position [m] + quaternion (x, y, z, w), shape (K, 7), or None.
            arrows: name -> (points [m], forces [N]), shapes (K, 3), world frame.
            arrow_scale: Arrow length per newton [m/N].
            fps: Clip frame rate (keyframe numbers are ``(t - t_0) fps``).
            play: Start playing when the page loads.

        Returns:
            The :class:`meshcat.animation.Animation` (already sent to the viewer).
        """
        from meshcat.animation import Animation

        frames = frames_of(times, fps)
        anim = Animation(default_framerate=float(fps))
        for i, viz in enumerate(self._viz):
            gm, gd = viz.visual_model, viz.visual_data
            # Geometry fixed to the world (the base link) keeps its static placement: no track.
            moving = [j for j, o in enumerate(gm.geometryObjects) if o.parentJoint != 0]
            pos = np.zeros((len(moving), len(frames), 3))
            quat = np.zeros((len(moving), len(frames), 4))
            for k in range(len(frames)):
                pin.forwardKinematics(viz.model, viz.data, qs[i][k])
                pin.updateGeometryPlacements(viz.model, viz.data, gm, gd)
                for a, j in enumerate(moving):
                    m = gd.oMg[j]
                    pos[a, k] = m.translation
                    quat[a, k] = pin.Quaternion(m.rotation).coeffs()
            for a, j in enumerate(moving):
                path = self._node_paths[i][j]
                add_track(anim, path, "position", "vector3", frames, pos[a])
                add_track(anim, path, "quaternion", "quaternion", frames, continuous_quaternions(quat[a]))
        if object_poses is not None and self.payload is not None and self.payload.shape is not None:
            path = self.vis["object"].path
            add_track(anim, path, "position", "vector3", frames, object_poses[:, :3])
            add_track(anim, path, "quaternion", "quaternion", frames, continuous_quaternions(object_poses[:, 3:]))
        for name, (pts, vecs) in (arrows or {}).items():
            shaft_scale, head_pos, head_scale, quats, p = self._arrow_keys(name, pts, arrow_scale * vecs)
            shaft, head = self.vis[f"arrows/{name}/shaft"].path, self.vis[f"arrows/{name}/head"].path
            add_track(anim, shaft, "position", "vector3", frames, p)
            add_track(anim, shaft, "quaternion", "quaternion", frames, quats)
            add_track(anim, shaft, "scale", "vector3", frames, shaft_scale)
            add_track(anim, head, "position", "vector3", frames, head_pos)
            add_track(anim, head, "quaternion", "quaternion", frames, quats)
            add_track(anim, head, "scale", "vector3", frames, head_scale)
        self.vis.set_animation(anim, play=play, repetitions=1)
        return anim

    # ----------------------------------------------------------------------------------------------- export
    def html(self) -> str:
        """The scene as a self-contained HTML page (works offline from ``file://``).

        With the default offline viewer this needs no server; with a live ``meshcat.Visualizer`` it asks the
        server (``static_html()``).
        """
        if self.window is not None:
            return self.window.get_scene()
        return str(self.vis.static_html())


def _unit_quaternions(quats: np.ndarray, name: str) -> np.ndarray:
    """Rows normalised to unit length; raises InvalidInputError for (near-)zero rows."""
    q = np.asarray(quats, dtype=float)
    norms = np.linalg.norm(q, axis=1)
    bad = np.flatnonzero(norms < 1e-9)
    if bad.size:
        raise InvalidInputError(
            f"{name} must be non-zero quaternions (x, y, z, w); row {int(bad[0])} is {q[bad[0]]}", name=name, value=q
        )
    return q / norms[:, None]
