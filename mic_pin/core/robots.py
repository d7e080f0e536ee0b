"""Robot descriptions: find example-robot-data's files, load an arm by name or URDF path into Pinocchio.

example-robot-data (6.x) ships data only, no Python loader. Its files live under a ``share`` folder installed by
cmeel; :func:`example_robot_data_share` finds it from the distribution's own file list, which is robust to layered
virtual environments.

Example:
    >>> from mic_pin.core.robots import load_robot
    >>> import pinocchio as pin
    >>> panda = load_robot("panda", base=pin.SE3(np.eye(3), np.array([0.0, -0.4, 0.0])), prefix="left_")
    >>> panda.model.nv  # fingers locked
    7
"""

from __future__ import annotations

import functools
import importlib.metadata
import importlib.util
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from mic_pin.core.catalogue import ROBOTS, RobotSpec
from mic_pin.exceptions import EndEffectorFrameError, RobotLoadError, UnknownFrameError, UnknownRobotError

__all__ = [
    "ROBOTS",
    "Robot",
    "RobotSpec",
    "ee_frame_candidates",
    "example_robot_data_share",
    "load_robot",
    "project_urdf_dir",
    "pybullet_data_dir",
    "scaled_copy",
]


@dataclass
class Robot:
    """One loaded arm: Pinocchio models, its base placement in the world and its end-effector frame.

    The base placement is folded into the model (every joint and frame attached to the universe is moved), so
    world-frame quantities of the model are world-frame quantities of the scene.

    Attributes:
        name: Registry name or URDF stem.
        model: Kinematic/dynamic model (fixed base at ``base``).
        visual_model: Visual geometry (meshes) or None when loaded without geometry.
        collision_model: Collision geometry or None.
        ee_frame: Name of the end-effector frame.
        ee_frame_id: Its index in ``model.frames``.
        base: Placement of the robot base in the world frame.
        q0: Default (reference) configuration [rad].
        prefix: Prefix added to every joint, frame and geometry name ("" for none).
        urdf_path: The URDF file loaded.
        package_dirs: Folders used to resolve ``package://`` mesh URIs.
        approach_axis: Unit vector in the EE frame along which the tool approaches (from the wrist to the tool).
        locked_joints: The joints locked out of the model (URDF names, without ``prefix``) and the value [rad or m]
            (Pinocchio's configuration entries: a continuous joint has two) each is locked at.
    """

    name: str
    model: pin.Model
    visual_model: pin.GeometryModel | None
    collision_model: pin.GeometryModel | None
    ee_frame: str
    ee_frame_id: int
    base: pin.SE3
    q0: np.ndarray
    prefix: str = ""
    urdf_path: Path | None = None
    package_dirs: list[str] = field(default_factory=list)
    approach_axis: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    locked_joints: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def tcp_frame(self) -> str:
        """The tool centre point frame: the EE frame the controllers and grasps use (an alias of ``ee_frame``)."""
        return self.ee_frame

    @property
    def tcp_placement(self) -> pin.SE3:
        """The TCP (EE) frame's placement in its parent joint's frame (the flange offset), a copy."""
        return self.model.frames[self.ee_frame_id].placement.copy()

    @property
    def tcp_joint(self) -> str:
        """Name of the joint that carries the TCP frame (the last joint before the tool)."""
        return str(self.model.names[self.model.frames[self.ee_frame_id].parentJoint])

    @property
    def nq(self) -> int:
        """Configuration size."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Velocity (and torque) size."""
        return int(self.model.nv)

    @property
    def torque_limits(self) -> np.ndarray:
        """Per-joint torque limits [N m] from the URDF's ``effort`` (inf where unset or zero)."""
        lim = np.asarray(self.model.effortLimit, dtype=float).copy()
        lim[~(lim > 0)] = np.inf
        return lim

    def frame_names(self) -> list[str]:
        """All frame names of the model."""
        return [f.name for f in self.model.frames]


@functools.lru_cache(maxsize=1)
def example_robot_data_share() -> Path:
    """The ``share`` folder that holds ``example-robot-data/robots/...``.

    Found from the distribution's recorded file list (``package.xml``), so it works in any venv layout.
    ``$EXAMPLE_ROBOT_DATA_SHARE`` overrides it.

    Raises:
        RobotLoadError: example-robot-data is not installed or its files are missing.
    """
    env = os.environ.get("EXAMPLE_ROBOT_DATA_SHARE")
    if env:
        return Path(env)
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as e:
        raise RobotLoadError("example-robot-data is not installed: pip install example-robot-data") from e
    for f in dist.files or ():
        if str(f).replace("\\", "/").endswith("example-robot-data/package.xml"):
            share = Path(str(dist.locate_file(f))).resolve().parent.parent
            if (share / "example-robot-data" / "robots").is_dir():
                return share
    raise RobotLoadError(
        f"example-robot-data {dist.version} is installed but its package.xml / robots folder was not found"
    )


def pybullet_data_dir() -> Path:
    """The data folder the ``pybullet`` wheel installs (``pybullet_data``), found without importing pybullet.

    Raises:
        RobotLoadError: pybullet is not installed (``pip install "mic-pin[iiwa]"``).
    """
    spec = importlib.util.find_spec("pybullet_data")
    if spec is None or spec.origin is None:
        raise RobotLoadError(
            "this robot's URDF comes with pybullet's data folder, which is not installed: "
            'pip install "mic-pin[iiwa]" (or pip install pybullet)'
        )
    return Path(spec.origin).resolve().parent


def project_urdf_dir() -> Path:
    """The folder of the URDFs mic-pin ships (the paper's planar arms); ``$MIC_PIN_URDF_DIR`` overrides it.

    Installed from a wheel, that is the package data ``mic_pin/urdf/``; in a source checkout (editable install or
    ``PYTHONPATH``) it is the checkout's ``urdf/`` folder, the source of truth the wheel copies.
    """
    env = os.environ.get("MIC_PIN_URDF_DIR")
    if env:
        return Path(env)
    package = Path(__file__).resolve().parents[1]
    shipped = package / "urdf"
    return shipped if shipped.is_dir() else package.parent / "urdf"


def _apply_base(model: pin.Model, geoms: Sequence[pin.GeometryModel | None], base: pin.SE3) -> None:
    """Move everything attached to the universe by ``base`` (in place)."""
    for j in range(1, model.njoints):
        if model.parents[j] == 0:
            model.jointPlacements[j] = base * model.jointPlacements[j]
    for i in range(1, len(model.frames)):
        f = model.frames[i]
        if f.parentJoint == 0:
            f.placement = base * f.placement
            model.frames[i] = f
    for g in geoms:
        if g is None:
            continue
        for o in g.geometryObjects:
            if o.parentJoint == 0:
                o.placement = base * o.placement


def _apply_prefix(model: pin.Model, geoms: Sequence[pin.GeometryModel | None], prefix: str) -> None:
    """Prefix every joint, frame (except "universe") and geometry name (in place)."""
    for j in range(1, model.njoints):
        model.names[j] = prefix + model.names[j]
    for i in range(1, len(model.frames)):
        f = model.frames[i]
        f.name = prefix + f.name
        model.frames[i] = f
    for g in geoms:
        if g is None:
            continue
        for o in g.geometryObjects:
            o.name = prefix + o.name


def _resolve(name_or_path: str | os.PathLike[str]) -> tuple[str, Path, Path | None, RobotSpec | None, list[str]]:
    s = str(name_or_path)
    if s in ROBOTS:
        spec = ROBOTS[s]
        if spec.source == "project":
            root = project_urdf_dir()
            pkg = [str(root)]
        elif spec.source == "pybullet_data":
            root = pybullet_data_dir()
            pkg = [str((root / spec.urdf).parent), str(root)]
        else:
            share = example_robot_data_share()
            root = share / "example-robot-data" / "robots"
            pkg = [str(share)]
        srdf = root / spec.srdf if spec.srdf else None
        return s, root / spec.urdf, srdf, spec, pkg
    p = Path(s)
    if p.suffix.lower() == ".urdf" or p.exists():
        if not p.is_file():
            raise RobotLoadError(f"URDF file not found: {p}")
        pkg = [str(p.resolve().parent), str(p.resolve().parent.parent)]
        try:
            pkg.append(str(example_robot_data_share()))
        except RobotLoadError:
            pass
        return p.stem, p, None, None, pkg
    raise UnknownRobotError(s, list(ROBOTS))


def _read_urdf(
    urdf: Path, pkg: list[str], with_geometry: bool
) -> tuple[pin.Model, pin.GeometryModel | None, pin.GeometryModel | None]:
    """Parse ``urdf`` into (model, collision, visual); the file's existence is checked first.

    Checking first keeps urdfdom's own C++ messages about a missing file off stderr.
    """
    if not urdf.is_file():
        hint = (
            f" (the folder of mic-pin's own URDFs is {project_urdf_dir()}; $MIC_PIN_URDF_DIR overrides it)"
            if urdf.parent == project_urdf_dir()
            else ""
        )
        raise RobotLoadError(f"URDF file not found: {urdf}{hint}")
    try:
        if with_geometry:
            model, collision, visual = pin.buildModelsFromUrdf(str(urdf), package_dirs=pkg)
        else:
            model = pin.buildModelFromUrdf(str(urdf))
            collision = visual = None
    except (ValueError, RuntimeError, OSError) as e:
        raise RobotLoadError(f"could not load URDF {urdf}: {e}") from e
    return model, collision, visual


def _reference_configuration(model: pin.Model, srdf: Path | None, reference: str = "default") -> np.ndarray:
    """The SRDF's group state ``reference`` when there is one, else the neutral configuration.

    Revolute joints outside their limits are wrapped by whole turns into them where that helps (SRDFs often give
    angles in (-pi, pi] for joints limited to (0, 2 pi)).
    """
    q_ref = pin.neutral(model)
    if srdf is not None and srdf.is_file():
        try:
            pin.loadReferenceConfigurations(model, str(srdf), False)
            if reference in model.referenceConfigurations:
                q_ref = np.array(model.referenceConfigurations[reference], dtype=float)
        except (ValueError, RuntimeError) as e:  # pragma: no cover - backend quirk
            raise RobotLoadError(f"could not read SRDF {srdf}: {e}") from e
    return wrap_into_limits(model, q_ref)


def wrap_into_limits(model: pin.Model, q: np.ndarray) -> np.ndarray:
    """``q`` with each 1-DOF revolute joint outside its limits moved by whole turns (2 pi) into them, if possible.

    Other joints, and revolute joints no whole turn brings inside, are left as they are.
    """
    q = np.array(q, dtype=float)
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nq != 1 or not jm.shortname().startswith("JointModelR"):
            continue
        i = jm.idx_q
        if lo[i] <= q[i] <= hi[i] or not (np.isfinite(lo[i]) and np.isfinite(hi[i])):
            continue
        k = np.ceil((lo[i] - q[i]) / (2.0 * np.pi))
        if q[i] + 2.0 * np.pi * k <= hi[i]:
            q[i] += 2.0 * np.pi * k
    return q


def _angles_to_configuration(model: pin.Model, angles: Sequence[float]) -> np.ndarray:
    """One value per joint DOF (angles [rad] for continuous joints) as a Pinocchio configuration (cos, sin pairs)."""
    a = np.asarray(angles, dtype=float)
    if a.shape == (model.nq,):
        return a
    if a.shape != (model.nv,):
        from mic_pin.exceptions import ShapeError

        raise ShapeError("q0", (model.nv,), tuple(a.shape))
    return np.asarray(pin.integrate(model, pin.neutral(model), a))


def _frame_id(model: pin.Model, name: str) -> int:
    """The index of frame ``name``; where several frames share it (a link and its fixed joint), the body's.

    Raises:
        UnknownFrameError: no frame has that name (lists the valid names).
    """
    ids = [i for i, f in enumerate(model.frames) if f.name == name]
    if not ids:
        raise UnknownFrameError(name, sorted({f.name for f in model.frames}))
    order = (pin.FrameType.OP_FRAME, pin.FrameType.BODY, pin.FrameType.FIXED_JOINT, pin.FrameType.JOINT)
    return min(ids, key=lambda i: order.index(model.frames[i].type) if model.frames[i].type in order else 9)


def ee_frame_candidates(model: pin.Model) -> list[str]:
    """Frames that could be an arm's end effector: those carried by a joint that has no child joint (a leaf).

    With a gripper, that lists the hand, the TCP (when the URDF has one) and the finger frames: choose one.
    """
    parents = set(model.parents[1:])
    leaves = [j for j in range(1, model.njoints) if j not in parents]
    names: list[str] = []
    for f in model.frames:
        if f.parentJoint in leaves and f.type != pin.FrameType.JOINT and f.name not in names:
            names.append(f.name)
    return names


def _lock_joints(
    model: pin.Model,
    visual: pin.GeometryModel | None,
    collision: pin.GeometryModel | None,
    lock: Sequence[str],
    q_ref: np.ndarray,
) -> tuple[pin.Model, pin.GeometryModel | None, pin.GeometryModel | None, np.ndarray, dict[str, np.ndarray]]:
    """The model (and geometry) reduced with the joints ``lock`` fixed at ``q_ref``.

    Returns the reduced models, the kept entries of ``q_ref`` and the locked joints' values (by name).

    Raises:
        UnknownFrameError: a joint of ``lock`` is not in the model.
    """
    joint_names = list(model.names)[1:]
    ids = []
    for jn in lock:
        if not model.existJointName(jn):
            raise UnknownFrameError(jn, joint_names, kind="joint")
        ids.append(model.getJointId(jn))
    values = {
        jn: np.array(q_ref[model.idx_qs[j] : model.idx_qs[j] + model.nqs[j]], dtype=float) for jn, j in zip(lock, ids)
    }
    q_kept = np.concatenate(
        [q_ref[model.idx_qs[j] : model.idx_qs[j] + model.nqs[j]] for j in range(1, model.njoints) if j not in ids]
        or [np.zeros(0)]
    )
    geoms = [g for g in (visual, collision) if g is not None]
    if geoms:
        model, reduced = pin.buildReducedModel(model, geoms, ids, q_ref)
        if visual is not None and collision is not None:
            visual, collision = reduced[0], reduced[1]
        elif visual is not None:
            visual = reduced[0]
        else:
            collision = reduced[0]
    else:
        model = pin.buildReducedModel(model, ids, q_ref)
    return model, visual, collision, q_kept, values


def load_robot(
    name_or_path: str | os.PathLike[str],
    *,
    base: pin.SE3 | None = None,
    ee_frame: str | None = None,
    prefix: str = "",
    with_geometry: bool = True,
    locked_joints: Sequence[str] | None = None,
    package_dirs: Sequence[str] = (),
    approach_axis: Sequence[float] | np.ndarray | None = None,
) -> Robot:
    """Load an arm by registry name (see :data:`ROBOTS`) or by URDF path.

    Args:
        name_or_path: A name in :data:`ROBOTS` (``"panda"``, ``"ur5"``, ``"planar_arm_1"``, ...) or a ``.urdf``
            path.
        base: Placement of the robot base in the world frame (identity by default).
        ee_frame: End-effector (TCP) frame name as in the URDF (without ``prefix``); the registry default when
            omitted. Required for a URDF loaded by path (:func:`ee_frame_candidates` lists the likely ones). Where a
            link and its fixed joint share the name, the link's frame.
        prefix: Prefix for every joint, frame and geometry name, so that several copies of one robot coexist in
            one scene or one combined model.
        with_geometry: Load visual and collision models (meshes) too.
        locked_joints: Joints to lock at the reference configuration; the registry default when omitted.
        package_dirs: Extra folders to resolve ``package://`` URIs.
        approach_axis: The EE frame's approach axis (a unit vector, EE frame); the registry default when omitted,
            else +z.

    Returns:
        The loaded :class:`Robot`.

    Raises:
        UnknownRobotError: ``name_or_path`` is neither a known name nor an existing URDF file.
        UnknownFrameError: ``ee_frame`` or a locked joint is not in the model (lists the valid names).
        EndEffectorFrameError: a URDF loaded by path without ``ee_frame`` (names the candidate frames: the last
            frame of a URDF is often a finger tip).
        RobotLoadError: The URDF file does not exist (the message names the path), or Pinocchio could not parse it
            or resolve its meshes.
    """
    name, urdf, srdf, spec, pkg = _resolve(name_or_path)
    pkg = [*pkg, *package_dirs]
    model, collision, visual = _read_urdf(urdf, pkg, with_geometry)
    if ee_frame is None and spec is None:
        raise EndEffectorFrameError(urdf, ee_frame_candidates(model))
    q_ref = _reference_configuration(model, srdf, spec.reference if spec is not None else "default")
    lock = list(spec.locked_joints if (spec and locked_joints is None) else (locked_joints or ()))
    locked: dict[str, np.ndarray] = {}
    if lock:
        model, visual, collision, q_ref, locked = _lock_joints(model, visual, collision, lock, q_ref)
    # a registry q0 is given for the model with the registry's joints locked (used when its size fits)
    if spec is not None and spec.q0 is not None and len(spec.q0) in (model.nq, model.nv):
        q_ref = wrap_into_limits(model, _angles_to_configuration(model, spec.q0))

    if ee_frame is None:
        ee_frame = spec.ee_frame if spec is not None else ""
    fid = _frame_id(model, ee_frame)
    axis = _unit_axis(approach_axis if approach_axis is not None else (spec.approach_axis if spec else (0, 0, 1)))

    if base is None:
        base = pin.SE3.Identity()
    elif not isinstance(base, pin.SE3):
        raise RobotLoadError(f"base must be a pinocchio.SE3, got {type(base).__name__}")
    _apply_base(model, (visual, collision), base)
    if prefix:
        _apply_prefix(model, (visual, collision), prefix)
        ee_frame = prefix + ee_frame
    model.name = prefix + name
    return Robot(
        name=name,
        model=model,
        visual_model=visual,
        collision_model=collision,
        ee_frame=ee_frame,
        ee_frame_id=fid,
        base=base.copy(),
        q0=np.asarray(q_ref, dtype=float).copy(),
        prefix=prefix,
        urdf_path=Path(urdf),
        package_dirs=pkg,
        approach_axis=axis,
        locked_joints=locked,
    )


def _unit_axis(axis: Sequence[float] | np.ndarray) -> np.ndarray:
    """``axis`` as a unit 3-vector.

    Raises:
        InvalidInputError: not 3 finite numbers, or zero.
    """
    from mic_pin.exceptions import InvalidInputError

    a = np.asarray(axis, dtype=float).reshape(-1)
    n = float(np.linalg.norm(a)) if a.shape == (3,) else 0.0
    if a.shape != (3,) or not np.isfinite(n) or n < 1e-9:
        raise InvalidInputError(
            f"approach_axis must be a non-zero 3-vector, got {axis!r}", name="approach_axis", value=axis
        )
    return a / n


def scaled_copy(robot: Robot, mass_scale: float | Sequence[float] | np.ndarray) -> Robot:
    """A copy of ``robot`` whose body masses and rotational inertias are scaled (a controller's wrong model).

    Each body keeps its centre of mass; mass and rotational inertia about the CoM are multiplied by the same
    factor (a uniform change of density), so the inertia stays physical. Geometry models are shared, not copied.

    Args:
        robot: The arm to copy.
        mass_scale: One factor for every body, or one per joint body (``model.njoints - 1`` values), each > 0.

    Returns:
        A new :class:`Robot` with its own ``pin.Model``; everything else as in ``robot``.

    Raises:
        ShapeError: ``mass_scale`` has the wrong number of entries.
        NotPositiveError: a factor is not > 0 (or not finite).
    """
    from mic_pin.exceptions import NotPositiveError, ShapeError

    nb = robot.model.njoints - 1
    s = np.atleast_1d(np.asarray(mass_scale, dtype=float))
    if s.ndim != 1 or s.size not in (1, nb):
        raise ShapeError("mass_scale", (nb,), tuple(s.shape))
    if not np.all(np.isfinite(s)) or np.any(s <= 0.0):
        raise NotPositiveError("mass_scale", mass_scale)
    s = np.broadcast_to(s, (nb,))
    model = pin.Model(robot.model)
    for j in range(1, model.njoints):
        inertia = model.inertias[j]
        k = float(s[j - 1])
        model.inertias[j] = pin.Inertia(k * inertia.mass, inertia.lever.copy(), k * inertia.inertia)
    return Robot(
        name=robot.name,
        model=model,
        visual_model=robot.visual_model,
        collision_model=robot.collision_model,
        ee_frame=robot.ee_frame,
        ee_frame_id=robot.ee_frame_id,
        base=robot.base.copy(),
        q0=robot.q0.copy(),
        prefix=robot.prefix,
        urdf_path=robot.urdf_path,
        package_dirs=list(robot.package_dirs),
        approach_axis=robot.approach_axis.copy(),
        locked_joints={k: v.copy() for k, v in robot.locked_joints.items()},
    )
