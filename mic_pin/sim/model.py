"""One combined Pinocchio model for a scene: every arm at its base plus the object on its own joint.

The object joint is a free-flyer (3-D scenes; q = (p_G, quaternion x y z w), v = body twist at G in the object
frame, LOCAL) or a planar joint (planar scenes; q = (x, y, cos θ, sin θ), v = (v_x, v_y, ω_z) in the object
frame). Its joint frame is the object's CoM frame, so Pinocchio's joint velocity is the CoM twist.

Rigid grasps become ``CONTACT_6D`` and pivot grasps ``CONTACT_3D`` constraint models between the object joint
(joint 1, placement = ``grasp.placement``) and the arm's EE parent joint (joint 2, placement = the EE frame's),
in the ``LOCAL`` frame. With this order ``data.lambda_c`` holds the wrench the constraint applies on the object,
expressed in the grasp frame at the grasp origin (checked in the tests against Newton–Euler).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from mic_pin.exceptions import InvalidInputError
from mic_pin.sim.scene import Scene

__all__ = ["ArmSlice", "PlantModel", "build_plant_model"]

OBJECT_JOINT = "object_joint"
OBJECT_FRAME = "object"


@dataclass(frozen=True)
class ArmSlice:
    """Where arm i lives in the combined model.

    Attributes:
        iq: First configuration index.
        nq: Configuration size.
        iv: First velocity index.
        nv: Velocity size.
        ee_frame_id: EE frame index in the combined model.
        ee_joint_id: The EE frame's parent joint.
    """

    iq: int
    nq: int
    iv: int
    nv: int
    ee_frame_id: int
    ee_joint_id: int

    @property
    def q_index(self) -> slice:
        """The arm's entries of the combined configuration: ``q[arm.q_index]``."""
        return slice(self.iq, self.iq + self.nq)

    @property
    def v_index(self) -> slice:
        """The arm's entries of the combined velocity (and of the stacked joint torques): ``v[arm.v_index]``."""
        return slice(self.iv, self.iv + self.nv)


@dataclass
class PlantModel:
    """The combined model and its bookkeeping.

    Attributes:
        model: Combined Pinocchio model (gravity = the scene's).
        data: Its data.
        arms: One :class:`ArmSlice` per arm.
        object_joint_id: The object joint.
        object_frame_id: The object body frame (at the CoM).
        object_iq: First configuration index of the object joint; ``object_nq`` entries.
        object_iv: First velocity index of the object joint; ``object_nv`` entries.
        planar: Whether the object joint is planar.
        constraint_models: The rigid / pivot grasps as ``RigidConstraintModel`` (in grasp order).
        constraint_datas: Their datas.
        constraint_grasps: Arm index of each constraint model.
        constraint_rows: Start row of each constraint in ``data.lambda_c``.
        compliant_grasps: Arm indices of the compliant grasps.
    """

    model: pin.Model
    data: pin.Data
    arms: list[ArmSlice]
    object_joint_id: int
    object_frame_id: int
    object_iq: int
    object_nq: int
    object_iv: int
    object_nv: int
    planar: bool
    constraint_models: pin.StdVec_RigidConstraintModel
    constraint_datas: pin.StdVec_RigidConstraintData
    constraint_grasps: list[int] = field(default_factory=list)
    constraint_rows: list[int] = field(default_factory=list)
    compliant_grasps: list[int] = field(default_factory=list)

    @property
    def nq(self) -> int:
        """Total configuration size."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Total velocity size."""
        return int(self.model.nv)

    @property
    def object_q_index(self) -> slice:
        """The object joint's entries of the combined configuration."""
        return slice(self.object_iq, self.object_iq + self.object_nq)

    @property
    def object_v_index(self) -> slice:
        """The object joint's entries of the combined velocity."""
        return slice(self.object_iv, self.object_iv + self.object_nv)

    @property
    def n_constraint_rows(self) -> int:
        """Size of ``data.lambda_c``."""
        return int(sum(6 if c.type == pin.ContactType.CONTACT_6D else 3 for c in self.constraint_models))

    def set_baumgarte(self, kp: float, kd: float) -> None:
        """Baumgarte drift-correction gains of every constraint: a_err = -Kp e - Kd ė [1/s^2, 1/s]."""
        for c in self.constraint_models:
            bp = c.m_baumgarte_parameters
            bp.Kp = float(kp)
            bp.Kd = float(kd)
            c.setBaumgarteCorrectorParameters(bp)


def build_plant_model(scene: Scene) -> PlantModel:
    """Build the combined model of ``scene``.

    Raises:
        InvalidInputError: a Pinocchio composition error (e.g. clashing frame names), wrapped.
    """
    robots = scene.robots
    try:
        model = robots[0].model.copy() if robots else pin.Model()
        for r in robots[1:]:
            model = pin.appendModel(model, r.model, 0, pin.SE3.Identity())
    except (RuntimeError, ValueError) as e:
        raise InvalidInputError(f"could not combine the arm models: {e}", name="arms") from e
    if scene.planar:
        jmodel: pin.JointModel = pin.JointModelPlanar()
        jplacement = pin.SE3(np.eye(3), np.array([0.0, 0.0, scene.plane_height]))
    else:
        jmodel = pin.JointModelFreeFlyer()
        jplacement = pin.SE3.Identity()
    jo = model.addJoint(0, jmodel, jplacement, OBJECT_JOINT)
    p = scene.payload
    model.appendBodyToJoint(jo, pin.Inertia(p.mass, np.zeros(3), p.inertia), pin.SE3.Identity())
    fo = model.addFrame(pin.Frame(OBJECT_FRAME, jo, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    for g in scene.grasps:
        model.addFrame(pin.Frame(f"grasp{g.arm}", jo, fo, g.placement, pin.FrameType.OP_FRAME))
    model.gravity = pin.Motion(scene.gravity, np.zeros(3))
    # the free-flyer / planar defaults are fine; keep the arm joint limits as loaded
    arms: list[ArmSlice] = []
    for r in robots:
        first = model.getJointId(r.model.names[1])
        fid = model.getFrameId(r.ee_frame)
        arms.append(
            ArmSlice(
                iq=int(model.idx_qs[first]),
                nq=r.nq,
                iv=int(model.idx_vs[first]),
                nv=r.nv,
                ee_frame_id=int(fid),
                ee_joint_id=int(model.frames[fid].parentJoint),
            )
        )
    cmodels = pin.StdVec_RigidConstraintModel()
    cgrasps: list[int] = []
    rows: list[int] = []
    compliant: list[int] = []
    row = 0
    for g in scene.grasps:
        a = arms[g.arm]
        if g.kind == "compliant":
            compliant.append(int(g.arm))
            continue
        ctype = pin.ContactType.CONTACT_6D if g.kind == "rigid" else pin.ContactType.CONTACT_3D
        c = pin.RigidConstraintModel(
            ctype,
            model,
            jo,
            g.placement,
            a.ee_joint_id,
            model.frames[a.ee_frame_id].placement,
            pin.ReferenceFrame.LOCAL,
        )
        c.name = f"grasp{g.arm}"
        cmodels.append(c)
        cgrasps.append(int(g.arm))
        rows.append(row)
        row += 6 if g.kind == "rigid" else 3
    cdatas = pin.StdVec_RigidConstraintData()
    for c in cmodels:
        cdatas.append(c.createData())
    data = model.createData()
    if len(cmodels):
        pin.initConstraintDynamics(model, data, cmodels, cdatas)
    return PlantModel(
        model=model,
        data=data,
        arms=arms,
        object_joint_id=int(jo),
        object_frame_id=int(fo),
        object_iq=int(model.idx_qs[jo]),
        object_nq=int(model.nqs[jo]),
        object_iv=int(model.idx_vs[jo]),
        object_nv=int(model.nvs[jo]),
        planar=bool(scene.planar),
        constraint_models=cmodels,
        constraint_datas=cdatas,
        constraint_grasps=cgrasps,
        constraint_rows=rows,
        compliant_grasps=compliant,
    )
