"""The plant: a closed-chain simulator of n arms holding one object, on Pinocchio's constrained dynamics.

Controllers never import this package; they receive :class:`mic_pin.core.control.Measurement` objects from it.

- :class:`Scene` (arms, :class:`~mic_pin.core.payload.Payload`, :class:`~mic_pin.core.grasp.Grasp` per arm,
  :class:`Wall`, gravity, :class:`Actuator`), built into one Pinocchio model by :func:`build_plant_model`;
- :class:`Simulator` (``run(controller, duration, state)`` -> :class:`SimResult`; ``evaluate()`` for the
  accelerations and interaction forces at the current state), the run loop of :mod:`mic_pin.sim.simulator` on
  the force model (:mod:`mic_pin.sim.forces`), the integrators (:mod:`mic_pin.sim.integrators`: :data:`Integrator`),
  the measurement (:mod:`mic_pin.sim.measurement`), the recorder (:mod:`mic_pin.sim.recorder`) and the plant
  :class:`State` (:mod:`mic_pin.sim.state`); the arms' URDF joint limits, damping and friction
  (:class:`JointLaw`, :mod:`mic_pin.sim.limits`) and the plant's events (:mod:`mic_pin.sim.plant_events`);
- :func:`solve_grasp_configuration` (closed-chain initial states by IK). Ready-made scenes (Example 2, Pandas and
  a box) live one layer up, in :mod:`mic_pin.scenarios`.

Example:
    >>> from mic_pin.sim import Simulator
    >>> from mic_pin.scenarios import example2_scene
    >>> setup = example2_scene()
    >>> sim = Simulator(setup.scene, dt=1e-3)
    >>> result = sim.run(None, 0.1, setup.state)  # zero torque
    >>> result["object_position"].shape
    (101, 3)
"""

from mic_pin.sim.actuators import ActuatorBank, butterworth2_step
from mic_pin.sim.initial import (
    GraspIKSolution,
    InitialConfigurationError,
    consistent_velocities,
    solve_grasp_configuration,
    solve_grasp_ik,
)
from mic_pin.sim.integrators import Integrator
from mic_pin.sim.limits import JointLaw
from mic_pin.sim.model import ArmSlice, PlantModel, build_plant_model
from mic_pin.sim.result import SimResult, library_versions
from mic_pin.sim.scene import Actuator, ArmSpec, Scene, Wall, points_in_world
from mic_pin.sim.sensors import SensorNoise, Sensors
from mic_pin.sim.simulator import Evaluation, Simulator, ZeroTorque
from mic_pin.sim.state import State

__all__ = [
    "Actuator",
    "ActuatorBank",
    "ArmSlice",
    "ArmSpec",
    "Evaluation",
    "GraspIKSolution",
    "InitialConfigurationError",
    "Integrator",
    "JointLaw",
    "PlantModel",
    "Scene",
    "SensorNoise",
    "Sensors",
    "SimResult",
    "Simulator",
    "State",
    "Wall",
    "ZeroTorque",
    "build_plant_model",
    "butterworth2_step",
    "consistent_velocities",
    "library_versions",
    "points_in_world",
    "solve_grasp_configuration",
    "solve_grasp_ik",
]
