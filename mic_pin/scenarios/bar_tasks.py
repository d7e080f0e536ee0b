"""A task of three different arms: a Panda, a UR5 and a UR10 move a bar (:func:`mixed_arm_bar_task`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from mic_pin.core.trajectory import PointToPoint
from mic_pin.scenarios.scenes import mixed_arm_bar_scene
from mic_pin.scenarios.task import CooperativeTask, default_gains

if TYPE_CHECKING:
    from controllers import ImpedanceGains

__all__ = ["mixed_arm_bar_task"]


def mixed_arm_bar_task(
    *,
    shift: float = 0.06,
    yaw: float = np.deg2rad(25.0),
    move_time: float = 1.0,
    duration: float = 2.0,
    bar_mass: float = 2.0,
    gains: ImpedanceGains | None = None,
    with_geometry: bool = False,
) -> CooperativeTask:
    """Three different arms move a bar: a shift along +x and a turn about z, then a hold; no wall.

    The bar of :func:`mic_pin.scenarios.scenes.mixed_arm_bar_scene` is moved ``shift`` [m] along +x and turned by
    ``yaw`` [rad] about z in ``move_time`` [s] (minimum jerk).

    The arms differ (a UR10's end-effector inertia is several times the Panda's), which is what a per-arm impedance
    with one target inertia for all arms must cope with (:class:`controllers.PerArmImpedance`).
    """
    setup = mixed_arm_bar_scene(bar_mass=bar_mass, with_geometry=with_geometry)
    x0 = setup.state.object_pose
    goal = pin.SE3(pin.utils.rotate("z", float(yaw)) @ x0.rotation, x0.translation + np.array([float(shift), 0, 0]))
    return CooperativeTask(
        name="mixed_arm_bar",
        scene=setup.scene,
        initial_state=setup.state,
        trajectory=PointToPoint(x0, goal, move_time),
        gains=gains or default_gains(),
        duration=duration,
        description=(
            f"a Panda, a UR5 and a UR10 move a {bar_mass:g} kg, 0.9 m bar {100 * shift:g} cm and "
            f"{np.rad2deg(yaw):g} deg in yaw in {move_time:g} s"
        ),
    )
