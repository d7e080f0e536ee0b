"""Tasks from a TOML file: robots, payload, grasps, walls, reference, gains, controller and simulation settings.

A task file describes a :class:`~mic_pin.scenarios.CooperativeTask` and how to run it; :func:`load_task` reads
it into a :class:`TaskSpec` and :func:`run_spec` runs it. Every entry is checked: a wrong one raises
:class:`mic_pin.exceptions.TaskFileError` naming the file, the dotted key (``grasps.1.kind``) and what is valid.
The shipped tasks (:func:`shipped_task`, folder ``mic_pin/scenarios/tasks/``, :data:`SHIPPED_TASKS`) reproduce
:func:`~mic_pin.scenarios.two_panda_wall_task`, :func:`~mic_pin.scenarios.three_panda_wall_task` and the paper's
Example 2 (``mic-pin paper example2``) and :func:`~mic_pin.scenarios.compliant_wrist_wall_task` exactly;
``two_panda_compliant_wall`` has one compliant wrist.

The tables (units in brackets; ``?`` optional)::

    name = "..."            description? = "..."
    [payload]               mass [kg], one shape: box = [sx, sy, sz] [m] | cylinder = {radius, length} [m]
                            (axis z) | bar = {length, width, height?, axis? = x} [m] (homogeneous), inertia?
                            = [Ixx, Iyy, Izz] or 3x3 [kg m^2] (replaces the shape's), name?, position = CoM [m],
                            rotation? (see below)
    [[robots]]              name = catalogue name (:data:`mic_pin.core.robots.ROBOTS`) | urdf = path (relative
                            to the file) with ee_frame (required for a path), prefix?, ee_frame?,
                            with_geometry? = false, base? = {position, rotation}, grasp? = a grasp table (below,
                            without arm) for this robot
    [[grasps]]              arm, kind = rigid | pivot | compliant; the placement either by face (face = +x | -x
                            | +y | -y | +z | -z, offset? = [u, v] [m], standoff? [m], side_axis?, toward?:
                            :func:`mic_pin.core.grasp.face_grasp` with the robot's approach axis) or position [m]
                            and rotation in the object frame; stiffness? (3 or 6 values) [N/m, N m/rad],
                            damping? [N s/m, N m s/rad], free_length? [m]
    [[walls]]               point [m], normal, stiffness [N/m], damping? [N s/m], friction?, name?
    [scene]                 name?, gravity? [m/s^2], planar?, contact_points? [m], torque_limit? [N m], cutoff?,
                            checks? = strict | warn | off (:mod:`mic_pin.scenarios.checks`, at construction)
    [reference]             kind = wall_push (depth [m] beyond walls[0], move_time [s]) | point_to_point
                            (goal = [x, y, z] [m], move_time) | exponential (start? = [x, y, z] [m], default the
                            object's, goal, tau [s]: the paper's x_f - (x_f - x_0) e^(-t/tau)) | hold
    [gains]                 M_des, k_p and k_d (or damping_ratio), each 6 values (x y z rx ry rz) or
                            {linear, angular}; stiffness_scale? multiplies k_p (with damping_ratio; keeps MIC's
                            rigid-image ratios); absent: :func:`~mic_pin.scenarios.default_gains`. A planar scene
                            (scene.planar): 3 values (x y theta_z), and required.
                            Gains that break (32) or those ratios warn (:class:`~mic_pin.exceptions.GainWarning`)
    [controller]            kind = mic | oic | impedance, estimator?, object_mass_scale?, arm_mass_scale?,
                            posture_kp?, posture_kd?
    [simulation]            duration [s], dt [s], control_period? [s], integrator = euler | rk2 | rk4, warm_start?,
                            steady_window? [s], rest_speed? [m/s]
    [plant.noise]           sensor-noise standard deviations (q [rad], v [rad/s], position [m], orientation
                            [rad], linear_velocity [m/s], angular_velocity [rad/s], force [N], torque [N m]) and
                            seed (in a sweep: the run's seed when absent)
    [initial]               q_guess? = per arm a joint vector [rad]

A rotation is ``{axis = "x" | "y" | "z", angle = [rad]}``, ``{axes = {x = [...], y = [...], z = [...]}}`` (the
frame's axes as columns) or ``{rpy = [r, p, y]}`` [rad]; absent: identity.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from mic_pin.exceptions import MicPinError, TaskFileError
from mic_pin.scenarios.checks import CHECK_MODES
from mic_pin.scenarios.tomldoc import TableReader, apply_overrides, pose, read_toml, rotation

if TYPE_CHECKING:
    from controllers import ImpedanceGains
    from mic_pin.scenarios.task import CooperativeTask, TaskRun

__all__ = [
    "SHIPPED_TASKS",
    "ControllerSettings",
    "SimulationSettings",
    "TaskSpec",
    "apply_overrides",
    "build_task",
    "load_task",
    "read_toml",
    "run_spec",
    "shipped_task",
    "shipped_task_path",
]

#: The task files shipped in ``mic_pin/scenarios/tasks/`` (stem -> what they are).
SHIPPED_TASKS: dict[str, str] = {
    "two_panda_wall": "two Pandas, rigid grasps, a 2.5 kg box pushed into a wall (= two_panda_wall_task())",
    "three_panda_wall": "three Pandas (sides + top), a 3 kg box pushed into a wall (= three_panda_wall_task())",
    "two_panda_compliant_wall": "two_panda_wall, arm 1 holding the box through a compliant wrist (translational)",
    "compliant_wrist_wall": "two Pandas, both hands through compliant wrists (RCCs), into a wall",
    "example2": "the paper's Example 2: two planar 2R arms, a pivot and an RCC, into a wall (= mic-pin paper example2)",
}

_TOP: tuple[str, ...] = ("name", "description", "payload", "robots", "grasps", "walls", "scene", "reference")
_TOP += ("gains", "controller", "simulation", "plant", "initial")
_NOISE = ("q", "v", "position", "orientation", "linear_velocity", "angular_velocity", "force", "torque", "seed")
_INTEGRATORS = ("euler", "rk2", "rk4")
_SCENE_KEYS = ("name", "gravity", "planar", "contact_points", "torque_limit", "cutoff", "checks")


@dataclass(frozen=True)
class ControllerSettings:
    """Which controller a task file runs.

    Attributes:
        kind: ``"mic"``, ``"oic"`` or ``"impedance"``.
        estimator: Contact-force estimator name (None: the controller's default).
        object_mass_scale: The controller's object mass and inertia over the truth.
        arm_mass_scale: The controller's link masses over the truth.
    """

    kind: str = "mic"
    estimator: str | None = None
    object_mass_scale: float = 1.0
    arm_mass_scale: float = 1.0


@dataclass(frozen=True)
class SimulationSettings:
    """How a task file is simulated.

    Attributes:
        duration: Run length [s].
        dt: Physics step [s].
        control_period: Controller period [s] (None: :func:`~mic_pin.scenarios.run_task`'s default, 1 ms).
        integrator: ``"euler"``, ``"rk2"`` or ``"rk4"``.
        warm_start: Start as if the controller had been running (see :func:`~mic_pin.scenarios.run_task`).
        steady_window: Final window of the steady metrics [s].
        rest_speed: Object speed below which it is at rest [m/s].
        noise: Sensor-noise standard deviations and seed (:class:`mic_pin.sim.SensorNoise` fields), or None.
    """

    duration: float = 2.0
    dt: float = 1e-3
    control_period: float | None = None
    integrator: str = "rk4"
    warm_start: bool = True
    steady_window: float = 0.3
    rest_speed: float = 5e-3
    noise: dict[str, float] | None = None


@dataclass
class TaskSpec:
    """A loaded task file: the task and how to run it.

    Attributes:
        task: The :class:`~mic_pin.scenarios.CooperativeTask`.
        controller: The controller settings.
        simulation: The simulation settings.
        source: The file it came from (None when built from a mapping).
        document: The (overridden) TOML document it was built from.
    """

    task: CooperativeTask
    controller: ControllerSettings
    simulation: SimulationSettings
    source: Path | None = None
    document: dict[str, Any] = field(default_factory=dict)


# ----------------------------------------------------------------------------------------------------------------
# Building
# ----------------------------------------------------------------------------------------------------------------


def _robots(top: TableReader, base_dir: Path | None) -> list[Any]:
    from mic_pin.core.robots import ROBOTS, load_robot
    from mic_pin.exceptions import EndEffectorFrameError

    out = []
    allowed = ("name", "urdf", "prefix", "ee_frame", "with_geometry", "base", "grasp")
    for i, r in enumerate(top.items("robots", allowed)):
        if r.has("name") == r.has("urdf"):
            raise r.error("name", "give exactly one of name (registry) or urdf (path)")
        target: str | Path = r.text("name") if r.has("name") else Path(r.text("urdf"))
        if isinstance(target, Path) and not target.is_absolute() and base_dir is not None:
            target = base_dir / target
        ee = r.text("ee_frame") if r.has("ee_frame") else None
        try:
            out.append(
                load_robot(
                    target,
                    base=pose(r, "base"),
                    ee_frame=ee,
                    prefix=r.text("prefix", f"arm{i}_"),
                    with_geometry=r.flag("with_geometry", False),
                )
            )
        except EndEffectorFrameError as e:
            raise r.error("ee_frame", f"required for a robot loaded by URDF path: {e}") from e
        except MicPinError as e:
            valid = ", ".join(ROBOTS) if r.has("name") else "an existing .urdf file"
            raise r.error("name" if r.has("name") else "urdf", f"cannot load the robot: {e}", valid=valid) from e
    return out


_GRASP_KEYS = ("kind", "position", "rotation", "stiffness", "damping", "free_length")
_FACE_KEYS = ("face", "offset", "standoff", "side_axis", "toward")


def _grasp_readers(top: TableReader) -> list[tuple[int, TableReader]]:
    """(arm, reader) of every grasp: the ``[[grasps]]`` entries and each robot's ``grasp`` table."""
    items: list[tuple[int, TableReader]] = []
    robots = top.table.get("robots") or []
    for i, r in enumerate(robots):
        if isinstance(r, Mapping) and "grasp" in r:
            items.append((i, TableReader(top.source, r["grasp"], f"robots.{i}.grasp", _GRASP_KEYS + _FACE_KEYS)))
    listed = top.items("grasps", ("arm", *_GRASP_KEYS, *_FACE_KEYS), required=not items)
    for g in listed:
        arm = g.integer("arm")
        if not 0 <= arm < len(robots):
            raise g.error("arm", f"no robot {arm}", valid=f"0..{len(robots) - 1}")
        if any(a == arm for a, _ in items):
            raise g.error("arm", f"robot {arm} already has a grasp (robots.{arm}.grasp): give one of the two")
        items.append((arm, g))
    return items


def _grasps(top: TableReader, robots: list[Any], payload: Any) -> list[Any]:
    from mic_pin.core.grasp import FACES, GRASP_KINDS, Grasp, face_grasp

    out = []
    for arm, g in _grasp_readers(top):
        kind = g.text("kind", "rigid", choices=tuple(GRASP_KINDS))
        extra: dict[str, Any] = {k: g.vector(k) for k in ("stiffness", "damping", "free_length") if g.has(k)}
        try:
            if g.has("face"):
                for k in ("position", "rotation"):
                    if g.has(k):
                        raise g.error(k, "the face gives the placement", valid="face or position/rotation, not both")
                face = g.text("face", choices=tuple(FACES))
                opts: dict[str, Any] = {k: g.vector(k, 3) for k in ("side_axis", "toward") if g.has(k)}
                out.append(
                    face_grasp(
                        arm,
                        payload,
                        face,
                        approach_axis=robots[arm].approach_axis,
                        offset=g.vector("offset", 2, default=[0.0, 0.0]),
                        standoff=g.number("standoff", 0.0),
                        kind=kind,  # type: ignore[arg-type]
                        **opts,
                        **extra,
                    )
                )
                continue
            for k in ("offset", "standoff", "side_axis", "toward"):
                if g.has(k):
                    raise g.error(k, "only with a face", valid="face = " + " | ".join(FACES))
            placement = pin.SE3(rotation(g, "rotation"), g.vector("position", 3, default=[0.0, 0.0, 0.0]))
            out.append(Grasp(arm=arm, placement=placement, kind=kind, **extra))  # type: ignore[arg-type]
        except TaskFileError:
            raise
        except MicPinError as e:
            raise g.error("face" if g.has("face") else "kind", str(e)) from e
    return sorted(out, key=lambda grasp: grasp.arm)


def _walls(top: TableReader) -> list[Any]:
    from mic_pin.sim import Wall

    return [
        Wall(
            point=w.vector("point", 3),
            normal=w.vector("normal", 3),
            stiffness=w.number("stiffness", positive=True),
            damping=w.number("damping", 0.0, minimum=0.0),
            friction=w.number("friction", 0.0, minimum=0.0),
            name=w.text("name", "wall"),
        )
        for w in top.items("walls", ("point", "normal", "stiffness", "damping", "friction", "name"), required=False)
    ]


def _gain_block(g: TableReader, name: str, planar: bool) -> np.ndarray | None:
    if not g.has(name):
        return None
    if isinstance(g.table[name], Mapping):
        s = g.sub(name, ("linear", "angular"))
        lin, ang = s.number("linear", positive=True), s.number("angular", positive=True)
        return np.array([lin, lin, ang] if planar else [lin, lin, lin, ang, ang, ang])
    return g.vector(name, 3 if planar else 6)


def _gains(top: TableReader, planar: bool) -> ImpedanceGains:
    from controllers import ImpedanceGains
    from mic_pin.scenarios.gains import check_gains, damping_from_ratio
    from mic_pin.scenarios.task import default_gains

    if not top.has("gains"):
        if planar:
            raise top.error("gains", "missing: a planar scene has no default gains", valid="M_des, k_p, k_d")
        return default_gains()
    g = top.sub("gains", ("M_des", "k_d", "k_p", "damping_ratio", "stiffness_scale"))
    m, kp, kd = (_gain_block(g, k, planar) for k in ("M_des", "k_p", "k_d"))
    rows = "3 numbers (x, y, theta_z)" if planar else "6 numbers"
    if m is None or kp is None:
        raise g.error("M_des" if m is None else "k_p", "missing", valid=f"{rows} or {{linear, angular}}")
    if g.has("stiffness_scale"):
        if kd is not None:
            raise g.error("stiffness_scale", "scales k_p with k_d from damping_ratio: give damping_ratio, not k_d")
        kp = kp * g.number("stiffness_scale", positive=True)
    if kd is None:
        if not g.has("damping_ratio"):
            raise g.error("k_d", "missing", valid=f"k_d ({rows} or {{linear, angular}}) or damping_ratio")
        kd = damping_from_ratio(kp, m, g.number("damping_ratio", positive=True))
    elif g.has("damping_ratio"):
        raise g.error("damping_ratio", "give k_d or damping_ratio, not both")
    check_gains(m, kd, kp, warn=True)  # a GainWarning when (32) or the rigid-image ratios break
    try:
        return ImpedanceGains(M_des=np.diag(m), k_d=np.diag(kd), k_p=np.diag(kp))
    except MicPinError as e:
        raise g.error("k_p", str(e), valid="positive gains (32)") from e


def _payload(top: TableReader) -> Any:
    from mic_pin.core.payload import Payload

    p = top.sub("payload", ("mass", "box", "cylinder", "bar", "inertia", "name", "position", "rotation"), True)
    shapes = [k for k in ("box", "cylinder", "bar") if p.has(k)]
    if len(shapes) != 1:
        raise p.error(shapes[1] if shapes else "box", "give exactly one shape", valid="box, cylinder, bar")
    mass, name = p.number("mass", positive=True), p.text("name", shapes[0])
    try:
        if shapes[0] == "box":
            payload = Payload.box(mass, p.vector("box", 3), name=name)
        elif shapes[0] == "cylinder":
            c = p.sub("cylinder", ("radius", "length"))
            payload = Payload.cylinder(mass, c.number("radius", positive=True), c.number("length", positive=True), name)
        else:
            b = p.sub("bar", ("length", "width", "height", "axis"))
            height = b.number("height", positive=True) if b.has("height") else None
            axis = b.text("axis", "x", choices=("x", "y", "z"))
            width = b.number("width", positive=True)
            payload = Payload.bar(mass, b.number("length", positive=True), width, height, axis, name)  # type: ignore[arg-type]
        if p.has("inertia"):  # a non-homogeneous body: its own inertia about the CoM, the shape for contacts
            v = np.array(p.table["inertia"], dtype=float)
            inertia = np.diag(p.vector("inertia", 3)) if v.ndim == 1 else v
            payload = Payload(mass=mass, inertia=inertia, shape=payload.shape, name=name)
    except TaskFileError:
        raise
    except (TypeError, ValueError) as e:
        raise p.error("inertia", f"not a matrix: {e}", valid="[Ixx, Iyy, Izz] or a 3x3 list [kg m^2]") from e
    except MicPinError as e:
        raise p.error("inertia" if p.has("inertia") else shapes[0], str(e)) from e
    return payload


def _scene(top: TableReader, robots: list[Any], payload: Any, grasps: list[Any], walls: list[Any]) -> Any:
    from mic_pin.sim import Actuator, Scene

    s = top.sub("scene", _SCENE_KEYS)
    cp = None
    if s.has("contact_points"):
        cp = np.array(s.table["contact_points"], dtype=float).reshape(-1, 3)
    act = Actuator(
        torque_limit=s.number("torque_limit", positive=True) if s.has("torque_limit") else None,
        cutoff=s.number("cutoff", positive=True) if s.has("cutoff") else None,
    )
    try:
        return Scene(
            arms=robots,
            payload=payload,
            grasps=grasps,
            walls=walls,
            contact_points=cp,
            gravity=s.vector("gravity", 3, default=[0.0, 0.0, -9.81]),
            planar=s.flag("planar", False),
            actuators=act,
            name=s.text("name", "scene"),
        )
    except MicPinError as e:
        raise TaskFileError(top.source, "scene", str(e)) from e


def _reference(top: TableReader, x0: pin.SE3, scene: Any) -> tuple[Any, float | None]:
    from mic_pin.core.trajectory import ExponentialApproach, Hold, PointToPoint
    from mic_pin.scenarios.wall_tasks import wall_push_goal

    r = top.sub("reference", ("kind", "depth", "move_time", "goal", "start", "tau"), required=True)
    kind = r.text("kind", choices=("wall_push", "point_to_point", "exponential", "hold"))
    if kind == "hold":
        return Hold(x0), None
    if kind == "exponential":
        start = pin.SE3(x0.rotation.copy(), r.vector("start", 3, default=x0.translation.tolist()))
        goal = pin.SE3(x0.rotation.copy(), r.vector("goal", 3))
        return ExponentialApproach(start, goal, tau=r.number("tau", 1.0, positive=True)), None
    move_time = r.number("move_time", positive=True)
    if kind == "point_to_point":
        return PointToPoint(x0, pin.SE3(x0.rotation.copy(), r.vector("goal", 3)), move_time), None
    if not scene.walls:
        raise r.error("kind", "wall_push needs a [[walls]] entry", valid="point_to_point, hold")
    depth = r.number("depth")
    goal = wall_push_goal(x0, scene.walls[0], np.asarray(scene.contact_points), depth)
    return PointToPoint(x0, goal, move_time), depth


def _noise(top: TableReader) -> dict[str, float] | None:
    plant = top.sub("plant", ("noise",))
    if not plant.has("noise"):
        return None
    n = plant.sub("noise", _NOISE)
    out: dict[str, float] = {k: n.number(k, minimum=0.0) for k in _NOISE[:-1] if n.has(k)}
    if n.has("seed"):
        out["seed"] = n.integer("seed")
    return out


def _settings(top: TableReader) -> tuple[ControllerSettings, SimulationSettings, float, float]:
    from mic_pin.scenarios.task import CONTROLLER_KINDS

    c = top.sub("controller", ("kind", "estimator", "object_mass_scale", "arm_mass_scale", "posture_kp", "posture_kd"))
    ctl = ControllerSettings(
        kind=c.text("kind", "mic", choices=CONTROLLER_KINDS),
        estimator=c.text("estimator") if c.has("estimator") else None,
        object_mass_scale=c.number("object_mass_scale", 1.0, positive=True),
        arm_mass_scale=c.number("arm_mass_scale", 1.0, positive=True),
    )
    s = top.sub(
        "simulation", ("duration", "dt", "control_period", "integrator", "warm_start", "steady_window", "rest_speed")
    )
    sim = SimulationSettings(
        duration=s.number("duration", 2.0, positive=True),
        dt=s.number("dt", 1e-3, positive=True),
        control_period=s.number("control_period", positive=True) if s.has("control_period") else None,
        integrator=s.text("integrator", "rk4", choices=_INTEGRATORS),
        warm_start=s.flag("warm_start", True),
        steady_window=s.number("steady_window", 0.3, positive=True),
        rest_speed=s.number("rest_speed", 5e-3, positive=True),
        noise=_noise(top),
    )
    return ctl, sim, c.number("posture_kp", 5.0, minimum=0.0), c.number("posture_kd", 1.0, minimum=0.0)


def build_task(doc: Mapping[str, Any], source: str | Path | None = None) -> TaskSpec:
    """Build a :class:`TaskSpec` from a task document (the parsed TOML; see the module docstring).

    Args:
        doc: The document.
        source: The file it came from (named in errors; relative URDF paths are relative to its folder).

    Raises:
        TaskFileError: an invalid entry (the message names the file, the dotted key and what is valid).
    """
    from mic_pin.scenarios.task import CooperativeTask
    from mic_pin.sim import solve_grasp_configuration

    label = source if source is not None else "<task>"
    top = TableReader(label, doc, "", _TOP)
    base_dir = Path(source).parent if source is not None else None
    payload = _payload(top)
    p = top.sub("payload", ("mass", "box", "cylinder", "bar", "inertia", "name", "position", "rotation"))
    robots = _robots(top, base_dir)
    grasps, walls = _grasps(top, robots, payload), _walls(top)
    scene = _scene(top, robots, payload, grasps, walls)
    pose = pin.SE3(rotation(p, "rotation"), p.vector("position", 3))
    ini = top.sub("initial", ("q_guess",))
    guess = None
    if ini.has("q_guess"):
        guess = [np.array(q, dtype=float) for q in ini.table["q_guess"]]
    try:
        state = solve_grasp_configuration(scene, pose, q_guess=guess)
    except MicPinError as e:
        raise TaskFileError(label, "payload.position", f"no arm configuration closes the grasps: {e}") from e
    trajectory, depth = _reference(top, state.object_pose, scene)
    ctl, sim, posture_kp, posture_kd = _settings(top)
    gains = _gains(top, scene.planar)
    checks = top.sub("scene", _SCENE_KEYS).text("checks", "strict", choices=CHECK_MODES)
    try:
        task = CooperativeTask(
            name=top.text("name", "task"),
            scene=scene,
            initial_state=state,
            trajectory=trajectory,
            gains=gains,
            duration=sim.duration,
            posture_kp=posture_kp,
            posture_kd=posture_kd,
            wall_depth=depth,
            description=top.text("description", ""),
            checks=checks,
        )
    except MicPinError as e:  # a scene check of severity "error" (checks = "strict")
        raise TaskFileError(label, "scene.checks", str(e), valid="a scene that passes, or checks = warn | off") from e
    return TaskSpec(
        task=task,
        controller=ctl,
        simulation=sim,
        source=Path(source) if source is not None else None,
        document=dict(doc),
    )


def load_task(path: str | Path, overrides: Mapping[str, Any] | None = None) -> TaskSpec:
    """Read the task file at ``path`` (a path or a shipped task's stem), apply ``overrides`` and build it.

    Raises:
        TaskFileError: a missing or invalid file (the message names the file, the key and what is valid).
    """
    p = Path(path)
    if not p.exists() and str(path) in SHIPPED_TASKS:
        p = shipped_task_path(str(path))
    doc = read_toml(p)
    if overrides:
        doc = apply_overrides(doc, overrides, source=p)
    return build_task(doc, source=p)


def shipped_task_path(name: str) -> Path:
    """Path of a shipped task file (``"two_panda_wall"``, ...; see :data:`SHIPPED_TASKS`).

    Raises:
        TaskFileError: an unknown name.
    """
    if name not in SHIPPED_TASKS:
        raise TaskFileError(name, "", "no such shipped task", valid=", ".join(SHIPPED_TASKS))
    return Path(str(resources.files("mic_pin.scenarios") / "tasks" / f"{name}.toml"))


def shipped_task(name: str, overrides: Mapping[str, Any] | None = None) -> TaskSpec:
    """A shipped task file, loaded (see :data:`SHIPPED_TASKS`)."""
    return load_task(shipped_task_path(name), overrides)


def run_spec(
    spec: TaskSpec, *, duration: float | None = None, integrator: str | None = None, progress: bool = False
) -> TaskRun:
    """Run a loaded task file with its controller and simulation settings (``duration`` / ``integrator`` override)."""
    from mic_pin.scenarios.task import run_task

    c, s = spec.controller, spec.simulation
    kwargs: dict[str, Any] = {}
    if c.estimator is not None:
        kwargs["estimator"] = c.estimator
    if c.arm_mass_scale != 1.0:
        kwargs["arm_mass_scale"] = c.arm_mass_scale
    if s.noise:
        from mic_pin.sim import SensorNoise

        kwargs["simulator_options"] = {"noise": SensorNoise(**s.noise)}  # type: ignore[arg-type]
    return run_task(
        spec.task,
        c.kind,
        duration=duration if duration is not None else s.duration,
        dt=s.dt,
        control_period=s.control_period,
        integrator=(integrator or s.integrator),  # type: ignore[arg-type]
        object_mass_scale=c.object_mass_scale,
        progress=progress,
        warm_start=s.warm_start,
        steady_window=s.steady_window,
        rest_speed=s.rest_speed,
        **kwargs,
    )
