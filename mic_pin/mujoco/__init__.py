"""A MuJoCo plant for mic-pin: the same scene, controller timing, warm start and recorded series on MuJoCo.

Needs the optional extra ``mic-pin[mujoco]`` (the ``mujoco`` package). Like :mod:`mic_pin.sim`, this package never
imports a controller; it reuses mic-pin's plant pieces (the scene, the Pinocchio model it writes MuJoCo's from, the
interaction laws, actuators, sensors, recorder), so it sits one layer above :mod:`mic_pin.sim`.

- :func:`build_mujoco_model` (:mod:`mic_pin.mujoco.model`): a ``mujoco.MjModel`` of a :class:`mic_pin.sim.Scene`
  and the state conversions (quaternion order, the free joint's velocity); walls as mic-pin's penalty law
  (default) or as MuJoCo rigid contacts (``walls="contact"``, :class:`ContactSettings`);
- :class:`MujocoSimulator` (:mod:`mic_pin.mujoco.plant`): ``run(controller, duration, state, warm_start=...)`` ->
  :class:`mic_pin.sim.SimResult`, also reached by ``mic_pin.scenarios.run_task(task, kind, plant="mujoco")``.

Example:
    >>> from mic_pin.mujoco import MujocoSimulator
    >>> from mic_pin.scenarios import two_panda_box_scene
    >>> setup = two_panda_box_scene()
    >>> sim = MujocoSimulator(setup.scene, dt=1e-3)
    >>> sim.run(None, 0.01, setup.state)["object_position"].shape  # zero torque
    (11, 3)
"""

try:
    import mujoco as _mujoco  # noqa: F401
except ImportError as e:  # pragma: no cover - the extra is installed in dev
    raise ImportError("mic_pin.mujoco needs MuJoCo: pip install 'mic-pin[mujoco]'") from e

from mic_pin.mujoco.model import (
    CONDIMS,
    INTEGRATOR_NAMES,
    WALL_MODES,
    ContactSettings,
    MujocoModel,
    WeldSettings,
    build_mujoco_model,
)
from mic_pin.mujoco.plant import INTERACTION_MODES, MujocoSimulator, WristReading

__all__ = [
    "CONDIMS",
    "INTEGRATOR_NAMES",
    "INTERACTION_MODES",
    "WALL_MODES",
    "ContactSettings",
    "MujocoModel",
    "MujocoSimulator",
    "WeldSettings",
    "WristReading",
    "build_mujoco_model",
]
