"""The core model: what every controller and the plant share, and nothing that runs a loop.

One concept per module, in the order data flows:

- :mod:`~mic_pin.core.robots`: find and load arms from URDF (example-robot-data or files), base placement, EE frame;
  the catalogue :data:`ROBOTS` (:mod:`~mic_pin.core.catalogue`: EE frames, approach axes, locked joints);
- :mod:`~mic_pin.core.ik`: one arm's inverse kinematics on pink (joint limits as constraints, restarts);
- :mod:`~mic_pin.core.arm`: :class:`Arm`, one arm's Pinocchio model/data and its task-space terms, refreshed by
  one ``update(q, v)``; :func:`grasp_task`, the task rows a grasp needs;
- :mod:`~mic_pin.core.payload`: the manipulated object (:class:`Payload`, :class:`Box`, :class:`Cylinder`) and the
  controller's :class:`ObjectModel` of it;
- :mod:`~mic_pin.core.grasp` and :mod:`~mic_pin.core.grasp_matrix`: grasps (rigid, pivot, compliant; on a face:
  :func:`face_grasp`) and the grasp matrix G, its weighted pseudo-inverse G# and null-space projector;
- :mod:`~mic_pin.core.trajectory`: object references and the EE references the grasps imply;
- :mod:`~mic_pin.core.estimation`: contact-force estimators (the paper's Appendix A);
- :mod:`~mic_pin.core.control`: :class:`Measurement` / :class:`ControlOutput`, the plant <-> controller contract;
- :mod:`~mic_pin.core.events`: :class:`RunEvent`, what happened during a run (saturation, QP fallback, ...);
- measurements from other plants and real robots (docs/deploy.md): :mod:`~mic_pin.core.frames` (wrench / twist
  conventions, MuJoCo layouts, quaternion orders), :mod:`~mic_pin.core.object_state` (the object from the arms'
  kinematics), :mod:`~mic_pin.core.ft_sensor` (:class:`FTSensor`, calibration),
  :mod:`~mic_pin.core.measurement_builder` (:class:`MeasurementBuilder`), :mod:`~mic_pin.core.frame_check`
  (:func:`check_frame_consistency`) and :mod:`~mic_pin.core.warm_start` (:func:`warm_start`).

Nothing here imports :mod:`controllers`, :mod:`mic_pin.sim`, :mod:`mic_pin.viz`, :mod:`mic_pin.scenarios` or
:mod:`mic_pin.apps` (``make lint`` checks it).
"""

from mic_pin.core.arm import Arm, grasp_task
from mic_pin.core.control import Controller, ControlOutput, Measurement
from mic_pin.core.estimation import ContactForceEstimator, make_estimator
from mic_pin.core.events import EventSummary, RunEvent, summarise_events
from mic_pin.core.frame_check import FrameConsistencyReport, check_frame_consistency
from mic_pin.core.ft_sensor import FTSensor, calibrate_ft_sensor
from mic_pin.core.grasp import Grasp, face_grasp
from mic_pin.core.grasp_matrix import GraspMap, GraspMatrix
from mic_pin.core.ik import IKSettings, solve_arm_ik
from mic_pin.core.measurement_builder import MeasurementBuilder
from mic_pin.core.object_state import ObjectState, object_state_from_arms, object_state_from_ee
from mic_pin.core.payload import Box, Cylinder, ObjectModel, Payload
from mic_pin.core.robots import ROBOTS, Robot, load_robot
from mic_pin.core.trajectory import ExponentialApproach, Hold, PointToPoint, Reference, Trajectory
from mic_pin.core.warm_start import WarmStart, warm_start

__all__ = [
    "ROBOTS",
    "Arm",
    "Box",
    "ContactForceEstimator",
    "ControlOutput",
    "Controller",
    "Cylinder",
    "EventSummary",
    "ExponentialApproach",
    "FTSensor",
    "FrameConsistencyReport",
    "Grasp",
    "GraspMap",
    "GraspMatrix",
    "Hold",
    "IKSettings",
    "Measurement",
    "MeasurementBuilder",
    "ObjectModel",
    "ObjectState",
    "Payload",
    "PointToPoint",
    "Reference",
    "Robot",
    "RunEvent",
    "Trajectory",
    "WarmStart",
    "calibrate_ft_sensor",
    "check_frame_consistency",
    "face_grasp",
    "grasp_task",
    "load_robot",
    "make_estimator",
    "object_state_from_arms",
    "object_state_from_ee",
    "solve_arm_ik",
    "summarise_events",
    "warm_start",
]
