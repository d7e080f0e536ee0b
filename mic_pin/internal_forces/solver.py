"""What an internal-force solver is given and what it returns: the seam between a controller and the QP.

An object-level controller (MIC, OIC) computes the object wrench ``w`` it needs and hands an
:class:`InternalForceRequest` to its :class:`InternalForceSolver`, which returns the stacked EE wrenches ``F_e`` with
``G F_e = w``. :class:`MinimumNormSolver` is the paper's (20);
:class:`~mic_pin.internal_forces.mic_solver.FrictionQPSolver` adds friction cones, normal-force bounds and torque
limits.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from mic_pin.core.arm import Arm
from mic_pin.core.control import Measurement
from mic_pin.core.grasp_matrix import GraspMatrix
from mic_pin.core.payload import ObjectModel

__all__ = ["InternalForceRequest", "InternalForceSolver", "MinimumNormSolver"]


@dataclass
class InternalForceRequest:
    """What an internal-force solver is given at one tick.

    Attributes:
        wrench: Required object wrench w (task rows, object coordinates): the solver must return F_e with
            G F_e = w.
        grasp: The grasp matrix at this tick (G, G#, projector, per-grasp bases and lever arms).
        f_int: The controller's requested internal force F_int (stacked grasp components) or None.
        arms: The controller's arm models (updated at this tick), e.g. for torque limits.
        object_model: The controller's object model (updated).
        measurement: The raw measurement.
    """

    wrench: np.ndarray
    grasp: GraspMatrix
    f_int: np.ndarray | None
    arms: Sequence[Arm]
    object_model: ObjectModel
    measurement: Measurement


@runtime_checkable
class InternalForceSolver(Protocol):
    """Chooses the EE wrenches F_e (stacked grasp components, grasp frames) that produce the object wrench."""

    def solve(self, request: InternalForceRequest) -> np.ndarray:
        """F_e with G F_e = request.wrench."""
        ...


class MinimumNormSolver:
    """The paper's (20): F_e = G# w + (1 - G# G) F_int (F_int = 0 when not given)."""

    def solve(self, request: InternalForceRequest) -> np.ndarray:
        """Weighted minimum-norm F_e plus the projected internal force."""
        gm = request.grasp
        f = gm.solve(request.wrench)
        if request.f_int is not None:
            f = f + gm.project(request.f_int)
        return f
