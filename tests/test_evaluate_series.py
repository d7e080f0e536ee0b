"""evaluate_run needs only the series its docstring lists: a result holding just those scores the same."""

from __future__ import annotations

import math

import pytest

from mic_pin.exceptions import UnknownNameError
from mic_pin.scenarios.metrics import evaluate_run
from mic_pin.scenarios.task import run_task
from mic_pin.scenarios.wall_tasks import two_panda_wall_task
from mic_pin.sim import SimResult


def test_evaluate_run_needs_only_the_documented_series() -> None:
    task = two_panda_wall_task(duration=0.2)
    full = run_task(task, "oic").result
    names = ["t", "object_position", "object_quaternion", "object_twist", "contact_force"]
    names += [f"{s}{i}" for i in range(task.n_arms) for s in ("q", "wrist_wrench", "tau_cmd")]
    ws = {"warm_start": full.metadata["simulation"]["warm_start"]}
    lean = SimResult(series={n: full[n] for n in names}, metadata={"completed": True, "simulation": ws})
    a, b = evaluate_run(task, full).as_dict(), evaluate_run(task, lean).as_dict()
    bare = SimResult(series={n: full[n] for n in names}, metadata={"completed": True})
    assert a["warm_start_converged"] is True and evaluate_run(task, bare).warm_start_converged is None
    for key, value in a.items():
        if key == "wall_time":
            continue
        if isinstance(value, float) and math.isnan(value):
            assert math.isnan(b[key]), key
        else:
            assert b[key] == value, key
    with pytest.raises(UnknownNameError):
        evaluate_run(task, SimResult(series={n: full[n] for n in names if n != "tau_cmd1"}, metadata={}))
