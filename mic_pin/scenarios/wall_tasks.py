"""Ready-made wall-push tasks: n Pandas carry a box into a wall (on the scenes of :mod:`mic_pin.scenarios.scenes`).

- :func:`two_panda_wall_task`: two Pandas, rigid grasps on the box's ±y faces;
- :func:`three_panda_wall_task`: the same with a third Panda behind the box, on its top face;
- :func:`compliant_wrist_wall_task`: two Pandas holding the box through compliant wrists (an RCC each);
- :func:`wall_push_goal`: the object pose that puts its leading contact point a given depth beyond a wall.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from mic_pin.core.trajectory import PointToPoint
from mic_pin.exceptions import InvalidInputError
from mic_pin.scenarios.scenes import SceneSetup, panda_box_scene
from mic_pin.scenarios.task import CooperativeTask, default_gains
from mic_pin.sim.scene import points_in_world

if TYPE_CHECKING:
    from controllers import ImpedanceGains
    from mic_pin.sim import Wall

__all__ = ["compliant_wrist_wall_task", "three_panda_wall_task", "two_panda_wall_task", "wall_push_goal"]


def wall_push_goal(start: pin.SE3, wall: Wall, contact_points: np.ndarray, depth: float) -> pin.SE3:
    """The object pose that puts its leading contact point ``depth`` [m] beyond ``wall`` (same orientation).

    The object translates along -normal by the gap between its leading point and the wall plus ``depth``.
    """
    pts = np.asarray(contact_points, dtype=float).reshape(-1, 3)
    if pts.shape[0] == 0:
        raise InvalidInputError("wall_push_goal needs contact points", name="contact_points")
    penetration = float(np.max(wall.penetration(points_in_world(start, pts))))  # < 0: a gap
    shift = (-penetration + float(depth)) * (-wall.normal)
    return pin.SE3(start.rotation.copy(), start.translation + shift)


def _wall_push_task(
    setup: SceneSetup,
    name: str,
    depth: float,
    move_time: float,
    duration: float,
    gains: ImpedanceGains | None,
    describe: Callable[[pin.SE3, pin.SE3], str],
) -> CooperativeTask:
    """The task of pushing the object of ``setup`` from its initial pose into the scene's first wall.

    A point-to-point reference of ``move_time`` [s] ending ``depth`` [m] beyond it (:func:`wall_push_goal`), then
    a hold; ``describe(start, goal)`` gives the description.
    """
    scene = setup.scene
    x0 = setup.state.object_pose
    goal = wall_push_goal(x0, scene.walls[0], np.asarray(scene.contact_points), depth)
    return CooperativeTask(
        name=name,
        scene=scene,
        initial_state=setup.state,
        trajectory=PointToPoint(x0, goal, move_time),
        gains=gains or default_gains(),
        duration=duration,
        wall_depth=depth,
        description=describe(x0, goal),
    )


def two_panda_wall_task(
    *,
    box_mass: float = 2.5,
    box_size: tuple[float, float, float] = (0.2, 0.2, 0.2),
    box_position: tuple[float, float, float] = (0.45, 0.0, 0.4),
    wall_gap: float = 0.1,
    depth: float = 0.08,
    move_time: float = 1.0,
    duration: float = 2.0,
    wall_stiffness: float = 1e5,
    wall_damping: float = 200.0,
    gains: ImpedanceGains | None = None,
    with_geometry: bool = False,
) -> CooperativeTask:
    """Two Pandas with rigid grasps carry a box into a wall (:func:`mic_pin.scenarios.scenes.two_panda_box_scene`).

    The box starts ``wall_gap`` [m] from the wall; a minimum-jerk segment of ``move_time`` [s] ends with its front
    face ``depth`` [m] beyond the wall plane (the object never gets there: it hits the wall and settles against
    it), then the reference holds.

    Args:
        box_mass: Box mass [kg].
        box_size: Box edge lengths [m].
        box_position: Initial box CoM [m].
        wall_gap: Initial gap between the box front and the wall [m].
        depth: Where the reference ends beyond the wall [m].
        move_time: Duration of the point-to-point segment [s].
        duration: Default run length [s].
        wall_stiffness: Penalty stiffness per contact point [N/m].
        wall_damping: Penalty damping per contact point [N s/m].
        gains: Impedance (default :func:`default_gains`).
        with_geometry: Load meshes (for replays).
    """
    setup = panda_box_scene(
        box_size=box_size,
        box_mass=box_mass,
        box_position=box_position,
        wall_gap=wall_gap,
        wall_stiffness=wall_stiffness,
        wall_damping=wall_damping,
        with_geometry=with_geometry,
    )
    return _wall_push_task(
        setup,
        "two_panda_wall",
        depth,
        move_time,
        duration,
        gains,
        lambda x0, goal: (
            f"two Pandas, rigid grasps, {box_mass:g} kg box moved "
            f"{goal.translation[0] - x0.translation[0]:.3g} m in {move_time:g} s into a wall "
            f"{wall_gap:g} m ahead (reference {depth:g} m beyond it)"
        ),
    )


def three_panda_wall_task(
    *,
    box_mass: float = 3.0,
    box_size: tuple[float, float, float] = (0.2, 0.2, 0.2),
    box_position: tuple[float, float, float] = (0.45, 0.0, 0.4),
    side_separation: float = 1.0,
    third_base_x: float = 0.0,
    wall_gap: float = 0.1,
    depth: float = 0.08,
    move_time: float = 1.0,
    duration: float = 2.0,
    wall_stiffness: float = 1e5,
    wall_damping: float = 200.0,
    gains: ImpedanceGains | None = None,
    with_geometry: bool = False,
) -> CooperativeTask:
    """Three Pandas with rigid grasps (on the box's -y, +y and top faces) push it into a wall at +x.

    Arms 0 and 1 stand as in :func:`two_panda_wall_task`; arm 2's base is at (``third_base_x``, 0, 0) facing +x,
    behind the box, its hand on the top face pointing down (the Panda's home orientation). (A hand on the rear face
    pointing +x does not fit: the Panda cannot fold its wrist that close to its base.) The scene is
    :func:`mic_pin.scenarios.scenes.panda_box_scene` with its third arm (built with the :class:`mic_pin.sim.Scene` API).
    Other arguments as :func:`two_panda_wall_task`.
    """
    setup = panda_box_scene(
        box_size=box_size,
        box_mass=box_mass,
        box_position=box_position,
        base_separation=side_separation,
        third_base_x=third_base_x,
        wall_gap=wall_gap,
        wall_stiffness=wall_stiffness,
        wall_damping=wall_damping,
        with_geometry=with_geometry,
    )
    return _wall_push_task(
        setup,
        "three_panda_wall",
        depth,
        move_time,
        duration,
        gains,
        lambda x0, goal: (
            f"three Pandas (two at the sides, one behind on the top face), rigid grasps, {box_mass:g} kg "
            f"box pushed into a wall {wall_gap:g} m ahead (reference {depth:g} m beyond it)"
        ),
    )


def compliant_wrist_wall_task(
    *,
    wrist_stiffness: float = 2e4,
    wrist_damping: float = 50.0,
    wrist_rotational_stiffness: float = 200.0,
    wrist_rotational_damping: float = 5.0,
    box_mass: float = 2.5,
    box_position: tuple[float, float, float] = (0.45, 0.0, 0.4),
    wall_gap: float = 0.1,
    depth: float = 0.08,
    move_time: float = 1.0,
    duration: float = 2.0,
    wall_stiffness: float = 1e5,
    wall_damping: float = 200.0,
    gains: ImpedanceGains | None = None,
    with_geometry: bool = False,
) -> CooperativeTask:
    """Two Pandas push the box into a wall, each holding it through a compliant wrist (the paper's claim in 3-D).

    :func:`two_panda_wall_task` with both side grasps compliant (:func:`mic_pin.scenarios.scenes.panda_box_scene`'s
    ``wrist_stiffness``): a spring-damper between each hand and the box, initially relaxed. The default wrist is
    Example 2's RCC stiffness (2e4 N/m, 50 times the impedance's k_p = 400 N/m) with light damping (50 N s/m, a
    damping ratio of 0.16 against half the box): the flexibility between arm and object of the paper's Example 1,
    where object impedance control, which has no feedback of the end-effectors' motion, cannot damp it and MIC can.
    Example 2's own damping is 500 N s/m. The rotational stiffness keeps the box's rotation about the line between
    the hands controllable (two force-only grasps cannot turn it).

    Args:
        wrist_stiffness: Per axis [N/m].
        wrist_damping: Per axis [N s/m].
        wrist_rotational_stiffness: About each axis [N m/rad].
        wrist_rotational_damping: [N m s/rad].
        box_mass: Box mass [kg].
        box_position: Initial box CoM [m].
        wall_gap: Initial gap between the box front and the wall [m].
        depth: Where the reference ends beyond the wall [m].
        move_time: Duration of the point-to-point segment [s].
        duration: Default run length [s].
        wall_stiffness: Penalty stiffness per contact point [N/m].
        wall_damping: Penalty damping per contact point [N s/m].
        gains: Impedance (default :func:`default_gains`).
        with_geometry: Load meshes (for replays).
    """
    setup = panda_box_scene(
        box_mass=box_mass,
        box_position=box_position,
        wall_gap=wall_gap,
        wall_stiffness=wall_stiffness,
        wall_damping=wall_damping,
        with_geometry=with_geometry,
        wrist_stiffness=wrist_stiffness,
        wrist_damping=wrist_damping,
        wrist_rotational_stiffness=wrist_rotational_stiffness,
        wrist_rotational_damping=wrist_rotational_damping,
    )
    return _wall_push_task(
        setup,
        "compliant_wrist_wall",
        depth,
        move_time,
        duration,
        gains,
        lambda x0, goal: (
            f"two Pandas, compliant wrists ({wrist_stiffness:g} N/m, {wrist_damping:g} N s/m), {box_mass:g} kg box "
            f"moved {goal.translation[0] - x0.translation[0]:.3g} m in {move_time:g} s into a wall {wall_gap:g} m "
            f"ahead (reference {depth:g} m beyond it)"
        ),
    )
