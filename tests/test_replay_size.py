"""Replays are small by default (collision meshes) and draw an arm whose URDF has no collision elements."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from mic_pin.core.payload import Payload
from mic_pin.core.robots import load_robot
from mic_pin.viz import MeshcatScene, replay_html

VISUAL_ONLY = """<?xml version="1.0"?>
<robot name="visual_only">
  <link name="base"><visual><geometry><box size="0.1 0.1 0.1"/></geometry></visual></link>
  <link name="l1">
    <inertial><mass value="1"/><inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial>
    <visual><origin xyz="0.2 0 0"/><geometry><box size="0.4 0.05 0.05"/></geometry></visual>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit effort="10" velocity="2" lower="-3" upper="3"/>
  </joint>
</robot>
"""


def test_an_arm_without_collision_elements_is_drawn_from_its_visuals(tmp_path: Path) -> None:
    urdf = tmp_path / "visual_only.urdf"
    urdf.write_text(VISUAL_ONLY, encoding="utf-8")
    robot = load_robot(urdf, ee_frame="l1")
    assert robot.collision_model is not None and robot.collision_model.ngeoms == 0
    pts = MeshcatScene([robot], visual=False).geometry_positions([np.zeros(1)])
    assert len(pts) == len(robot.model.frames) + 2  # every frame origin and the two visual boxes
    assert np.allclose(pts[1], [0.2, 0.0, 0.0])  # the link box's centre
    t = np.linspace(0.0, 0.2, 21)
    page = replay_html([robot], None, t, [np.sin(t)[:, None]], None, tmp_path / "r.html")  # the default path
    assert page.stat().st_size > 0


def test_four_arm_replay_is_under_8_mb_by_default(tmp_path: Path) -> None:
    """Panda, UR5, UR10, UR3, a box, 2 s at 1 kHz: the default page (collision meshes) stays below 8 MB."""
    names = ["panda", "ur5", "ur10", "ur3"]
    robots = [
        load_robot(n, prefix=f"arm{i}_", base=pin.SE3(np.eye(3), np.array([1.0 * i, 0.0, 0.0])))
        for i, n in enumerate(names)
    ]
    t = np.linspace(0.0, 2.0, 2001)
    qs = [np.tile(r.q0, (t.size, 1)) + 0.1 * np.sin(t)[:, None] for r in robots]
    poses = np.tile(np.array([0.5, 0.0, 0.4, 0.0, 0.0, 0.0, 1.0]), (t.size, 1))
    page = replay_html(robots, Payload.box(1.0, np.array([0.2, 0.2, 0.2])), t, qs, poses, tmp_path / "four.html")
    assert page.stat().st_size < 8e6
