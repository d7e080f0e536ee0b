"""Scenarios: a cooperative task (scene + reference + controller factories), ready-made scenes and tasks, metrics.

- :mod:`~mic_pin.scenarios.task`: :class:`CooperativeTask`, :func:`run_task` -> :class:`TaskRun`;
- :mod:`~mic_pin.scenarios.checks`: the scene checks a task runs at construction (:func:`check_scene`);
- :mod:`~mic_pin.scenarios.metrics`: :class:`TaskSeries`, :class:`TaskMetrics` and the functions that score a run;
- :mod:`~mic_pin.scenarios.scenes`: ready-made scenes (Example 2, Pandas and a box) with a consistent initial state;
- :mod:`~mic_pin.scenarios.wall_tasks`: ready-made tasks on them (Pandas push a box into a wall);
- :mod:`~mic_pin.scenarios.taskfile`: tasks from TOML files (:func:`load_task`; the shipped ones by name);
- :mod:`~mic_pin.scenarios.gains`: impedance gains from damping ratios and the checks MIC's gains must pass.

This layer sits above :mod:`controllers`, :mod:`mic_pin.sim` and :mod:`mic_pin.viz` and below the applications
(:mod:`mic_pin.apps`): it is where a run is defined and scored, not where it is reported.
"""

from mic_pin.scenarios.bar_tasks import mixed_arm_bar_task
from mic_pin.scenarios.checks import SCENE_CHECKS, CheckTolerances, SceneIssue, check_scene
from mic_pin.scenarios.gains import (
    GainCheck,
    check_gains,
    damping_from_ratio,
    damping_ratio,
    impedance_gains,
    natural_frequency,
)
from mic_pin.scenarios.metrics import (
    ChatterThresholds,
    ChatterVerdict,
    TaskMetrics,
    TaskSeries,
    chatter_verdict,
    ee_positions,
    evaluate_run,
    internal_force_series,
    task_series,
    warm_start_event,
)
from mic_pin.scenarios.scenes import (
    PAPER_EXAMPLE2_INITIAL,
    SceneSetup,
    example2_scene,
    panda_box_scene,
    two_panda_box_scene,
)
from mic_pin.scenarios.task import (
    CONTROLLER_KINDS,
    DEFAULT_CONTROL_PERIOD,
    RUN_WARNING_KINDS,
    ControllerKind,
    CooperativeTask,
    SteadyForcePrediction,
    TaskRun,
    default_gains,
    run_task,
)
from mic_pin.scenarios.taskfile import TaskSpec, load_task, run_spec, shipped_task
from mic_pin.scenarios.wall_tasks import (
    compliant_wrist_wall_task,
    three_panda_wall_task,
    two_panda_wall_task,
    wall_push_goal,
)

__all__ = [
    "CONTROLLER_KINDS",
    "DEFAULT_CONTROL_PERIOD",
    "PAPER_EXAMPLE2_INITIAL",
    "RUN_WARNING_KINDS",
    "SCENE_CHECKS",
    "ChatterThresholds",
    "ChatterVerdict",
    "CheckTolerances",
    "ControllerKind",
    "CooperativeTask",
    "GainCheck",
    "SceneIssue",
    "SceneSetup",
    "SteadyForcePrediction",
    "TaskMetrics",
    "TaskRun",
    "TaskSeries",
    "TaskSpec",
    "chatter_verdict",
    "check_gains",
    "check_scene",
    "compliant_wrist_wall_task",
    "damping_from_ratio",
    "damping_ratio",
    "default_gains",
    "ee_positions",
    "evaluate_run",
    "example2_scene",
    "impedance_gains",
    "internal_force_series",
    "load_task",
    "mixed_arm_bar_task",
    "natural_frequency",
    "panda_box_scene",
    "run_spec",
    "run_task",
    "shipped_task",
    "task_series",
    "three_panda_wall_task",
    "two_panda_box_scene",
    "two_panda_wall_task",
    "wall_push_goal",
    "warm_start_event",
]
