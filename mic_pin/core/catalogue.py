"""The robot catalogue: every arm mic-pin knows by name, with its EE (TCP) frame, approach axis and locked joints.

:func:`mic_pin.core.robots.load_robot` reads it; add an entry (or pass a URDF path to ``load_robot``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ROBOTS", "RobotSpec"]


@dataclass(frozen=True)
class RobotSpec:
    """How to load one named robot.

    Attributes:
        urdf: URDF path, relative to example-robot-data's ``robots`` folder (or absolute / project-relative
            when ``source == "project"``).
        srdf: Optional SRDF path (same base folder) holding a "default" reference configuration.
        ee_frame: Default end-effector frame name.
        locked_joints: Joints locked at the reference configuration (e.g. the Panda's fingers).
        source: ``"example-robot-data"``, ``"project"`` (this repository's ``urdf/`` folder) or ``"pybullet_data"``
            (the data folder the ``pybullet`` wheel installs: ``pip install "mic-pin[iiwa]"``).
        q0: Optional default configuration [rad] overriding the SRDF's (one angle per joint: a continuous joint's
            angle is converted to Pinocchio's (cos, sin) pair).
        approach_axis: Unit vector, in the EE frame, along which the tool approaches what it grasps (from the
            wrist towards the tool tip); :func:`mic_pin.core.grasp.face_grasp` aligns it with a face's inward
            normal.
        reference: Name of the SRDF group state used as the default configuration (when ``q0`` is None).
        description: One line for listings.
    """

    urdf: str
    srdf: str | None = None
    ee_frame: str = "tool0"
    locked_joints: tuple[str, ...] = ()
    source: str = "example-robot-data"
    q0: tuple[float, ...] | None = None
    approach_axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    reference: str = "default"
    description: str = ""


_UR_HOME = (0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0)

#: The robots known by name: every arm example-robot-data (6.x) ships that suits cooperative manipulation, and
#: mic-pin's own URDFs. Extend it (or pass a URDF path to :func:`load_robot`). Each entry's EE frame is a TCP (or the
#: flange when the URDF has no tool), its approach axis is documented and checked by forward kinematics in the tests
#: (it is parallel to the last joint's axis and points from the wrist to the tool), and gripper fingers are locked.
#: example-robot-data 6.0 ships no KUKA iiwa: the ``iiwa`` entry loads the LBR iiwa 7 URDF that the ``pybullet``
#: wheel's data folder ships (optional extra ``iiwa``). Its humanoid and mobile arms (Talos, Tiago, Baxter, PR2) are
#: left out.
ROBOTS: dict[str, RobotSpec] = {
    "panda": RobotSpec(
        urdf="panda_description/urdf/panda.urdf",
        srdf="panda_description/srdf/panda.srdf",
        ee_frame="panda_hand_tcp",
        locked_joints=("panda_finger_joint1", "panda_finger_joint2"),
        description="Franka Emika Panda, 7 DOF, TCP between the fingers (locked)",
    ),
    # The UR SRDFs hold no reference pose and the neutral (all-zero) pose is singular (stretched elbow, wrist
    # q5 = 0): default to the usual "home" pose instead.
    "ur3": RobotSpec(urdf="ur_description/urdf/ur3_robot.urdf", q0=_UR_HOME, description="Universal Robots UR3, 6 DOF"),
    "ur5": RobotSpec(
        urdf="ur_description/urdf/ur5_robot.urdf",
        srdf="ur_description/srdf/ur5.srdf",
        q0=_UR_HOME,
        description="Universal Robots UR5, 6 DOF",
    ),
    "ur10": RobotSpec(
        urdf="ur_description/urdf/ur10_robot.urdf", q0=_UR_HOME, description="Universal Robots UR10, 6 DOF"
    ),
    # Kinova Jaco 2 (j2s6s200): its fingers are fixed joints in this URDF; joints 1, 4, 6 are continuous. Default:
    # the SRDF's "arm_up" pose (its joint 3 of -pi/2 is wrapped into the joint's limits, 0.33..5.95 rad).
    "kinova": RobotSpec(
        urdf="kinova_description/robots/kinova.urdf",
        srdf="kinova_description/srdf/kinova.srdf",
        ee_frame="j2s6s200_end_effector",
        approach_axis=(1.0, 0.0, 0.0),
        reference="arm_up",
        description="Kinova Jaco 2 (j2s6s200), 6 DOF, fingers fixed",
    ),
    # xArm7: its zero pose (stretched up) is singular; default to a bent elbow and wrist. link_eef is the flange.
    "xarm7": RobotSpec(
        urdf="xarm_description/urdf/xarm7.urdf",
        srdf="xarm_description/srdf/xarm7.srdf",
        ee_frame="link_eef",
        q0=(0.0, 0.3, 0.0, 1.2, 0.0, 0.9, 0.0),
        description="UFactory xArm7, 7 DOF, flange",
    ),
    # Unitree Z1: the gripper's moving jaw is locked; gripperStator is the gripper's base, the approach axis is +x.
    "z1": RobotSpec(
        urdf="z1_description/urdf/z1.urdf",
        srdf="z1_description/srdf/z1.srdf",
        ee_frame="gripperStator",
        locked_joints=("jointGripper",),
        approach_axis=(1.0, 0.0, 0.0),
        q0=(0.0, 1.0, -1.0, 0.0, 0.0, 0.0),
        description="Unitree Z1, 6 DOF, gripper locked",
    ),
    # SO-101: a 5-DOF arm (pivot grasps only: position rows), gripper locked, gripper_frame_link its TCP.
    "so101": RobotSpec(
        urdf="so_arm_description/urdf/so101.urdf",
        ee_frame="gripper_frame_link",
        locked_joints=("gripper",),
        q0=(0.0, -0.5, 0.5, 0.5, 0.0),
        description="TheRobotStudio SO-101, 5 DOF, gripper locked",
    ),
    # KUKA LBR iiwa 7 R800 (Bullet's URDF: 7 revolute joints, 300 N m, 10 rad/s, damping 0.5 N m s/rad each; no
    # tool): the EE is the flange, link 7, whose z axis is the last joint's. q0: elbow bent, wrist pitched.
    "iiwa": RobotSpec(
        urdf="kuka_iiwa/model.urdf",
        ee_frame="lbr_iiwa_link_7",
        source="pybullet_data",
        q0=(0.0, 0.5, 0.0, -1.2, 0.0, 0.9, 0.0),
        description="KUKA LBR iiwa 7, 7 DOF, flange (needs the iiwa extra: pybullet's data)",
    ),
    # mic-pin's hand-written arms: a 3-DOF positioning arm (pivot grasps) and a 6-DOF arm with a spherical wrist.
    "arm3": RobotSpec(
        urdf="arm3.urdf", source="project", q0=(0.0, -0.6, 1.2), description="mic-pin's 3-DOF arm (yaw, pitch, pitch)"
    ),
    "arm6": RobotSpec(
        urdf="arm6.urdf",
        source="project",
        q0=(0.0, -0.6, 1.2, 0.0, -0.6, 0.0),
        description="mic-pin's 6-DOF arm (spherical wrist)",
    ),
    # The paper's Table 1 planar 2R arms (written by urdf/generate_planar_arms.py); q0 is the paper's initial
    # configuration of Example 2 (the neutral pose, fully stretched, is singular).
    "planar_arm_1": RobotSpec(
        urdf="planar_arm_1.urdf",
        ee_frame="ee",
        source="project",
        q0=(2.7, -2.7),
        approach_axis=(1.0, 0.0, 0.0),
        description="the paper's planar 2R arm 1",
    ),
    "planar_arm_2": RobotSpec(
        urdf="planar_arm_2.urdf",
        ee_frame="ee",
        source="project",
        q0=(1.0, 2.5),
        approach_axis=(1.0, 0.0, 0.0),
        description="the paper's planar 2R arm 2",
    ),
}
