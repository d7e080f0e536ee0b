"""Ready-made scenes (with a consistent initial state) reused by the examples, demos, tests and benchmarks.

- :func:`example2_scene`: the paper's Example 2 (Fig. 7, Appendix C): two planar 2R arms, pivoted grasps, an RCC
  on arm 2, a wall at x = 1.2 m, no gravity.
- :func:`panda_box_scene`: two Pandas facing each other across a box held by rigid grasps on its ±y faces,
  optionally a third one behind it on its top face, a wall ahead (+x), gravity on; :func:`two_panda_box_scene` is
  the two-arm case.
- :func:`mixed_arm_bar_scene`: a Panda, a UR5 and a UR10 hold a 0.9 m bar from above (rigid grasps), no wall.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from mic_pin.core.grasp import Grasp
from mic_pin.core.payload import Box, Payload
from mic_pin.core.robots import load_robot
from mic_pin.sim.initial import solve_grasp_configuration
from mic_pin.sim.scene import Actuator, ArmSpec, Scene, Wall
from mic_pin.sim.state import State

__all__ = [
    "PAPER_EXAMPLE2_INITIAL",
    "SceneSetup",
    "example2_scene",
    "mixed_arm_bar_scene",
    "panda_box_scene",
    "two_panda_box_scene",
]

#: The paper's printed initial (q11, q12, q21, q22) [rad] (Appendix C). Arm 1's pair is kept; arm 2's does not
#: put its EE on the grasp (see :func:`example2_scene`).
PAPER_EXAMPLE2_INITIAL = (2.7, -2.7, 1.0, 2.5)


class SceneSetup(NamedTuple):
    """A scene and a consistent initial state.

    Attributes:
        scene: The scene.
        state: Initial state on the grasp constraints (springs at rest), at rest unless stated.
        notes: How the initial state was chosen.
    """

    scene: Scene
    state: State
    notes: str


def example2_scene(
    *,
    rcc_stiffness: float = 2e4,
    rcc_damping: float = 5e2,
    wall_x: float = 1.2,
    wall_stiffness: float = 1e5,
    wall_damping: float = 0.0,
    object_mass: float = 3.0,
    object_inertia: float = 0.5,
    grasp_offset: float = 0.3,
    torque_limit: float | None = 100.0,
    cutoff: float | None = None,
    arm1_q: tuple[float, float] = (2.7, -2.7),
    arm2_guess: tuple[float, float] = (1.0, 2.5),
    theta0: float = 0.0,
) -> SceneSetup:
    """The paper's Example 2 (Appendix C, Table 1).

    Arm 1 (``planar_arm_1``) at the origin, arm 2 (``planar_arm_2``) at (1.2, 0) m; the object (m = 3 kg,
    I_zz = 0.5 kg m^2) held by pivots at ∓``grasp_offset`` on its x axis; arm 2's grasp is an RCC (compliant,
    translational k, b, initially relaxed); the obstacle is a wall at x = ``wall_x`` (normal -x) met by the
    object's point (+``grasp_offset``, 0) — the paper's point contact at x_G + r_e(2). Planar, no gravity.

    Initial state: the printed angles are not consistent with the grasp geometry (arm 1's EE at (0.096, 0.427),
    arm 2's at (0.804, 0.490): 0.108 m / 0.063 m away from a horizontal 0.6 m object, so the RCC would not be
    "initially relaxed"). We keep arm 1's printed angles and θ0, put the object where arm 1's pivot holds it
    (x_G = x_e(1) − r_e(1), eq. 37), and solve arm 2 by IK (from the printed angles as a guess) so its RCC is at
    rest. Everything starts at rest.
    """
    base2 = pin.SE3(np.eye(3), np.array([1.2, 0.0, 0.0]))
    payload = Payload(
        mass=object_mass,
        inertia=np.diag([object_inertia, object_inertia, object_inertia]),
        shape=Box(np.array([2 * grasp_offset, 0.1, 0.05])),
        name="object",
    )
    g1 = Grasp(arm=0, placement=pin.SE3(np.eye(3), np.array([-grasp_offset, 0.0, 0.0])), kind="pivot")
    g2 = Grasp(
        arm=1,
        placement=pin.SE3(np.eye(3), np.array([grasp_offset, 0.0, 0.0])),
        kind="compliant",
        stiffness=np.array([rcc_stiffness, rcc_stiffness, rcc_stiffness]),
        damping=np.array([rcc_damping, rcc_damping, rcc_damping]),
    )
    scene = Scene(
        arms=[ArmSpec("planar_arm_1"), ArmSpec("planar_arm_2", base=base2)],
        payload=payload,
        grasps=[g1, g2],
        walls=[Wall.at_x(wall_x, stiffness=wall_stiffness, damping=wall_damping, name="obstacle")],
        contact_points=np.array([[grasp_offset, 0.0, 0.0]]),
        gravity=np.zeros(3),
        planar=True,
        actuators=Actuator(torque_limit=torque_limit, cutoff=cutoff),
        name="example2",
    )
    r1 = scene.robots[0]
    data = r1.model.createData()
    q1 = np.array(arm1_q, dtype=float)
    pin.framesForwardKinematics(r1.model, data, q1)
    p_e1 = data.oMf[r1.ee_frame_id].translation
    R = pin.utils.rotate("z", theta0)
    p_G = p_e1 - R @ g1.placement.translation
    oMo = pin.SE3(R, np.array([p_G[0], p_G[1], 0.0]))
    state = solve_grasp_configuration(scene, oMo, q_guess=[q1, np.array(arm2_guess, dtype=float)])
    notes = (
        f"arm 1 at the printed ({arm1_q[0]}, {arm1_q[1]}) rad; object at x_G = x_e(1) - r_e(1) = "
        f"({p_G[0]:.4f}, {p_G[1]:.4f}) m, theta = {theta0}; arm 2 by IK: q = "
        f"({state.q[1][0]:.4f}, {state.q[1][1]:.4f}) rad (printed {arm2_guess}); all at rest"
    )
    return SceneSetup(scene=scene, state=state, notes=notes)


def panda_box_scene(
    *,
    box_size: tuple[float, float, float] = (0.2, 0.2, 0.2),
    box_mass: float = 1.0,
    box_position: tuple[float, float, float] = (0.45, 0.0, 0.4),
    base_separation: float = 1.0,
    third_base_x: float | None = None,
    wall_gap: float = 0.1,
    wall_stiffness: float = 1e5,
    wall_damping: float = 200.0,
    wall_friction: float = 0.0,
    gravity: float = 9.81,
    with_geometry: bool = False,
    wrist_stiffness: float | None = None,
    wrist_damping: float = 0.0,
    wrist_rotational_stiffness: float = 0.0,
    wrist_rotational_damping: float = 0.0,
) -> SceneSetup:
    """Two Pandas facing each other across a box, a wall ahead (+x), gravity on; optionally a third Panda behind it.

    The two hold the box by rigid grasps on its ±y faces, the third one (with ``third_base_x``) its top face.
    Arm 0's base is at (0, -base_separation/2, 0) facing +y, arm 1's at (0, +base_separation/2, 0) facing -y
    (rotated ±90° about z). The box (homogeneous, ``box_size`` [m], ``box_mass`` [kg]) sits at ``box_position``;
    each side hand's TCP frame is welded to the centre of a ±y face, its approach axis (z) pointing into the box and
    its x axis forward (+x). With ``third_base_x`` [m], arm 2's base is at (``third_base_x``, 0, 0) facing +x, behind
    the box, its hand on the centre of the top face pointing down (the Panda's home orientation). The wall is the
    plane x = box front + ``wall_gap`` (outward normal -x, penalty ``wall_stiffness`` [N/m], ``wall_damping``
    [N s/m] and Coulomb ``wall_friction`` per contact point), touched by the box corners; gravity ``gravity``
    [m/s^2] along -z. Initial state: IK (from each Panda's default pose), at rest.

    With ``wrist_stiffness`` [N/m], the two side hands hold the box through compliant wrists instead (a spring of
    that stiffness and a damper of ``wrist_damping`` [N s/m] per axis of the grasp frame, initially relaxed: an RCC
    as in the paper's Example 2), with ``wrist_rotational_stiffness`` [N m/rad] and ``wrist_rotational_damping``
    [N m s/rad] about each axis (two side grasps that pass forces only cannot turn the box about the line between
    them, so a 3-D task needs a positive rotational stiffness).

    Scene name: ``"two_panda_box"``, or ``"three_panda_box"`` with the third arm.
    """
    s = np.asarray(box_size, dtype=float)
    payload = Payload.box(box_mass, s, name="box")
    hx, hy, hz = 0.5 * s
    wrist_rotation = (float(wrist_rotational_stiffness), float(wrist_rotational_damping))
    # grasp frames in the box frame: columns are the TCP's x, y, z axes; z (approach) points into the box
    R0 = np.column_stack([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # on the -y face, z = +y
    R1 = np.column_stack([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # on the +y face, z = -y
    grasps = [
        _side_grasp(i, pin.SE3(R, np.array([0.0, sy * hy, 0.0])), wrist_stiffness, wrist_damping, wrist_rotation)
        for i, (R, sy) in enumerate(((R0, -1.0), (R1, 1.0)))
    ]
    d = 0.5 * base_separation
    bases = [
        pin.SE3(pin.utils.rotate("z", np.pi / 2), np.array([0.0, -d, 0.0])),
        pin.SE3(pin.utils.rotate("z", -np.pi / 2), np.array([0.0, d, 0.0])),
    ]
    if third_base_x is not None:
        R2 = np.column_stack([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # on the top face, z = -z
        grasps.append(Grasp(arm=2, placement=pin.SE3(R2, np.array([0.0, 0.0, hz])), kind="rigid"))
        bases.append(pin.SE3(np.eye(3), np.array([float(third_base_x), 0.0, 0.0])))
    robots = [load_robot("panda", base=b, prefix=f"arm{i}_", with_geometry=with_geometry) for i, b in enumerate(bases)]
    p = np.asarray(box_position, dtype=float)
    scene = Scene(
        arms=robots,
        payload=payload,
        grasps=grasps,
        walls=[
            Wall(
                point=np.array([p[0] + hx + wall_gap, 0.0, 0.0]),
                normal=np.array([-1.0, 0.0, 0.0]),
                stiffness=wall_stiffness,
                damping=wall_damping,
                friction=wall_friction,
                name="wall",
            )
        ],
        gravity=np.array([0.0, 0.0, -gravity]),
        name="two_panda_box" if third_base_x is None else "three_panda_box",
    )
    state = solve_grasp_configuration(scene, pin.SE3(np.eye(3), p))
    notes = f"box at {p.tolist()} m, Pandas by IK from their default pose, at rest"
    return SceneSetup(scene=scene, state=state, notes=notes)


def _side_grasp(
    arm: int, placement: pin.SE3, stiffness: float | None, damping: float, rotation: tuple[float, float]
) -> Grasp:
    """A rigid grasp, or with ``stiffness`` [N/m] a compliant one (per axis; ``rotation``: (k_r, b_r) per axis)."""
    if stiffness is None:
        return Grasp(arm=arm, placement=placement, kind="rigid")
    k, b = float(stiffness), float(damping)
    return Grasp(
        arm=arm,
        placement=placement,
        kind="compliant",
        stiffness=np.array([k, k, k, rotation[0], rotation[0], rotation[0]]),
        damping=np.array([b, b, b, rotation[1], rotation[1], rotation[1]]),
    )


def two_panda_box_scene(
    *,
    box_size: tuple[float, float, float] = (0.2, 0.2, 0.2),
    box_mass: float = 1.0,
    box_position: tuple[float, float, float] = (0.45, 0.0, 0.4),
    base_separation: float = 1.0,
    wall_gap: float = 0.1,
    wall_stiffness: float = 1e5,
    wall_damping: float = 200.0,
    wall_friction: float = 0.0,
    gravity: float = 9.81,
    with_geometry: bool = False,
) -> SceneSetup:
    """Two Pandas facing each other across a box, rigid grasps on its ±y faces, a wall ahead, gravity on.

    :func:`panda_box_scene` without the third arm: arm 0's base is at (0, -base_separation/2, 0) facing +y, arm 1's
    at (0, +base_separation/2, 0) facing -y (rotated ±90° about z). The box (homogeneous, ``box_size`` [m],
    ``box_mass`` [kg]) sits at ``box_position``; each hand's TCP frame is welded to the centre of a ±y face, its
    approach axis (z) pointing into the box and its x axis forward (+x). The wall is the plane x = box front +
    ``wall_gap`` (outward normal -x), touched by the box corners. Initial state: IK (from each Panda's default
    pose), at rest.
    """
    return panda_box_scene(
        box_size=box_size,
        box_mass=box_mass,
        box_position=box_position,
        base_separation=base_separation,
        wall_gap=wall_gap,
        wall_stiffness=wall_stiffness,
        wall_damping=wall_damping,
        wall_friction=wall_friction,
        gravity=gravity,
        with_geometry=with_geometry,
    )


def mixed_arm_bar_scene(
    *,
    bar_length: float = 0.9,
    bar_mass: float = 2.0,
    bar_position: tuple[float, float, float] = (0.5, 0.0, 0.35),
    grasp_spacing: float = 0.4,
    gravity: float = 9.81,
    with_geometry: bool = False,
) -> SceneSetup:
    """A Panda, a UR5 and a UR10 hold one bar from above by rigid grasps (three different arms on one object).

    The bar (a box of ``bar_length`` x 5 cm x 5 cm along y, ``bar_mass`` [kg]) lies at ``bar_position``; the hands
    hold its top face at y = -``grasp_spacing``, 0, +``grasp_spacing`` [m], pointing down. Bases: the Panda (arm 0)
    at (0, -0.45, 0) and the UR10 (arm 2) at (0, 0.45, 0), both facing +x; the UR5 (arm 1) across the bar at
    (1, 0, 0), facing -x. No wall; gravity ``gravity`` [m/s^2] along -z. Initial state: IK, at rest.
    """
    R_down = np.column_stack([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # TCP z pointing down
    size = np.array([0.05, float(bar_length), 0.05])
    payload = Payload.box(bar_mass, size, name="bar")
    ys = (-grasp_spacing, 0.0, grasp_spacing)
    grasps = [
        Grasp(arm=i, placement=pin.SE3(R_down, np.array([0.0, y, 0.5 * size[2]])), kind="rigid")
        for i, y in enumerate(ys)
    ]
    bases = [
        pin.SE3(np.eye(3), np.array([0.0, -0.45, 0.0])),
        pin.SE3(pin.utils.rotate("z", np.pi), np.array([1.0, 0.0, 0.0])),
        pin.SE3(np.eye(3), np.array([0.0, 0.45, 0.0])),
    ]
    robots = [
        load_robot(name, base=b, prefix=f"arm{i}_", with_geometry=with_geometry)
        for i, (name, b) in enumerate(zip(("panda", "ur5", "ur10"), bases))
    ]
    scene = Scene(
        arms=robots,
        payload=payload,
        grasps=grasps,
        walls=[],
        gravity=np.array([0.0, 0.0, -gravity]),
        name="mixed_arm_bar",
    )
    p = np.asarray(bar_position, dtype=float)
    state = solve_grasp_configuration(scene, pin.SE3(np.eye(3), p))
    return SceneSetup(scene=scene, state=state, notes=f"bar at {p.tolist()} m, arms by IK from their home poses")
