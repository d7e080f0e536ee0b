"""The plant's physics step in one native (C++) call, or the Python step.

The simulator's Runge–Kutta steps (:func:`mic_pin.sim.integrators.rk4_step`, ``rk2_step``) on a closed chain spend
about as long in Python (the calls into Pinocchio's binding, the stage kernels, the glue) as in Pinocchio itself.
``mic_pin.sim._plant_step.PlantStep`` (C++, built at install when asked: ``MIC_PIN_NATIVE=1 pip install ...``, see
:mod:`mic_pin.native_build`) runs one step in one call: the first stage's constrained dynamics (unless given), then
per later stage ``pinocchio::integrate``, the stage's generalised force (a port of the plant's force kernel,
:func:`mic_pin.sim.kernels.object_forces_packed`, without springs: the joints' limit and friction torques and the
walls' contacts) and ``pinocchio::constraintDynamics``, with the stage and final combinations of
:mod:`mic_pin.sim.kernels` written out operation by operation. ``PlantStep.tick`` is the control tick's constrained
dynamics with the sensed constraint wrenches (a port of :func:`mic_pin.sim.kernels.constraint_wrenches`); the step
that follows from the same state re-solves its factorisation for the new torque (Pinocchio's proximal loop on the
tick's factorisation: the doubles a fresh call computes). Its own copy of the combined model (a Pinocchio text
archive), of the grasps' constraint models (rebuilt as :func:`mic_pin.sim.model.build_plant_model` builds them,
with the simulator's Baumgarte gains), of the proximal settings and of the force settings: the same doubles as the
Python step (``tests/test_native_plant.py``).

It applies when the integrator is RK2 or RK4, the scene has rigid or pivot grasps and no compliant one, and the force
kernel is compiled (:attr:`mic_pin.sim.forces.InteractionModel.compiled`); and it is used unless the native modules
are off or missing (:func:`mic_pin.native.load`). The simulator reports the choice in ``plant_step`` (``"native"``,
``"python"``) and the reason for ``"python"`` in ``plant_step_reason``; both go into a run's metadata.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin

import mic_pin.native
from mic_pin.sim.forces import InteractionModel
from mic_pin.sim.measurement import WrenchConstants
from mic_pin.sim.model import PlantModel

__all__ = ["NativeStep", "native_step"]

#: (q, v, τ₀ or None, a₀ or None, τ_held) -> (q, v): one step (``PlantStep.step``); τ₀ is the first stage's
#: generalised force, used when a₀ (dv/dt at (q, v)) is None.
NativeStep = Callable[..., tuple[np.ndarray, np.ndarray]]

_ORDER = {"rk2": 2, "rk4": 4}


def _constraint_specs(plant: PlantModel) -> list[tuple[Any, ...]]:
    """Each grasp constraint as ``PlantStep`` rebuilds it: (6-D, joint1, placement1, joint2, placement2, Kp, Kd)."""
    specs = []
    for c in plant.constraint_models:
        bp = c.m_baumgarte_parameters
        specs.append(
            (
                c.type == pin.ContactType.CONTACT_6D,
                int(c.joint1_id),
                c.joint1_placement.homogeneous.ravel().tolist(),
                int(c.joint2_id),
                c.joint2_placement.homogeneous.ravel().tolist(),
                float(bp.Kp),
                float(bp.Kd),
            )
        )
    return specs


def native_step(
    plant: PlantModel,
    prox: pin.ProximalSettings,
    dt: float,
    integrator: str,
    forces: InteractionModel,
    wrenches: WrenchConstants,
    *,
    native: bool = True,
) -> tuple[Any, str | None]:
    """The native ``PlantStep`` for this plant and None, or None and why the Python step stays.

    Args:
        plant: The combined model, its grasp constraints with their Baumgarte gains already set.
        prox: The proximal settings of the constrained dynamics.
        dt: The physics step [s].
        integrator: ``"euler"``, ``"rk2"`` or ``"rk4"``.
        forces: The plant's interaction model (its compiled force kernel's settings).
        wrenches: The constants of the sensed constraint wrenches
            (:attr:`mic_pin.sim.measurement.MeasurementModel.wrench_constants`).
        native: False: the Python step (reason ``"native=False"``).
    """
    springs, compiled = len(forces.springs), forces.compiled
    if not native:
        return None, "native=False"
    if integrator not in _ORDER:
        return None, f"the {integrator} integrator (the native step is RK2 / RK4)"
    if not len(plant.constraint_models):
        return None, "no rigid or pivot grasp (the native step integrates the constrained dynamics)"
    if springs:
        return None, "compliant grasps (their springs need the kinematics pass of the Python step)"
    if not compiled:
        return None, "the force kernel is not compiled"
    mod, why = mic_pin.native.load("mic_pin.sim._plant_step", "the native plant step")
    if mod is None:
        return None, why
    step = mod.PlantStep(
        mic_pin.native.model_archive(plant.model),
        _constraint_specs(plant),
        float(prox.absolute_accuracy),
        float(prox.mu),
        int(prox.max_iter),
        float(dt),
        _ORDER[integrator],
        int(plant.object_iv),
        bool(plant.planar),
        forces.force_settings.tolist(),
        [tuple(r) for r in wrenches.grasp_rotations.tolist()],
        [bool(x) for x in wrenches.rotated],
        [bool(x) for x in wrenches.six_d],
        [int(x) for x in wrenches.rows],
    )
    return step, None
