"""Cooperative-manipulation control laws on one interface: ``reset()``, ``compute(Measurement) -> ControlOutput``.

- :class:`MIC`: Multiple Impedance Control (the paper's (19)-(24));
- :class:`OIC`: Object Impedance Control (Schneider and Cannon), object-level feedforward, no EE feedback;
- :class:`PerArmImpedance`: each arm its own Cartesian impedance, no object model.

Controllers depend on :mod:`mic_pin` (never on :mod:`mic_pin.sim`) and hold their own models.
"""

from controllers.base import (
    ImpedanceGains,
    InternalForceRequest,
    InternalForceSolver,
    MinimumNormSolver,
    PostureTask,
)
from controllers.impedance import PerArmImpedance
from controllers.mic import MIC
from controllers.object_level import ObjectLevelController, ObjectTick
from controllers.oic import OIC

__all__ = [
    "MIC",
    "OIC",
    "ImpedanceGains",
    "InternalForceRequest",
    "InternalForceSolver",
    "MinimumNormSolver",
    "ObjectLevelController",
    "ObjectTick",
    "PerArmImpedance",
    "PostureTask",
]
