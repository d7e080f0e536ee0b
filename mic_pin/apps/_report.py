"""What the applications write beside their figures: strict JSON metrics and the wall task's replay page.

One place for the report helpers of :mod:`mic_pin.apps.demo`, :mod:`mic_pin.apps.friction_demo` and the paper's
reproductions, so that every ``metrics.json`` follows the same rules: strict JSON (RFC 8259), non-finite numbers
written as ``null``, numpy scalars and arrays as Python numbers and lists. :func:`run_events` and
:func:`events_markdown` put a run's events (:mod:`mic_pin.core.events`) into ``metrics.json`` and ``report.md``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from mic_pin.scenarios import TaskRun

__all__ = ["events_markdown", "json_clean", "run_events", "task_replay", "write_json"]


def json_clean(x: Any) -> Any:
    """``x`` made JSON-safe, recursively.

    Mappings become dicts with string keys, lists / tuples / arrays become lists, NaN and inf (Python or numpy
    floats) become None, numpy integers and booleans become ``int`` and ``bool``; anything else is returned as is.
    """
    if isinstance(x, Mapping):
        return {str(k): json_clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return [json_clean(v) for v in x.tolist()]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.generic):
        return json_clean(x.item())
    return x


def write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` (cleaned by :func:`json_clean`) as indented strict JSON to ``path``; returns the path.

    Raises:
        TypeError: ``data`` holds something JSON cannot represent (after cleaning).
    """
    p = Path(path)
    p.write_text(json.dumps(json_clean(data), indent=2, allow_nan=False) + "\n", encoding="utf-8")
    return p


def run_events(run: TaskRun) -> dict[str, dict[str, Any]]:
    """The run's events per kind for ``metrics.json``: ``{kind: {"count", "first_time" [s], "first_message"}}``."""
    return {k: s.to_dict() for k, s in run.events.items()}


def events_markdown(events: Mapping[str, Mapping[str, Mapping[str, Any]]]) -> list[str]:
    """A Markdown section of the runs' events (``{run label: run_events(...)}``, as in ``metrics.json``)."""
    lines = ["", "**Run-time events** (plant and controller; one per entry into a condition):", ""]
    rows = [(label, kind, e) for label, ev in events.items() for kind, e in ev.items()]
    if not rows:
        return [*lines, "None in any run.", ""]
    lines += ["| run | event | count | first at [s] | first message |", "|---|---|---|---|---|"]
    for label, kind, e in rows:
        msg = str(e.get("first_message", "")).replace("|", "/")
        lines.append(f"| {label} | {kind} | {e.get('count')} | {float(e.get('first_time', 0.0)):.4g} | {msg} |")
    quiet = [label for label, ev in events.items() if not ev]
    if quiet:
        lines += ["", f"No events: {', '.join(quiet)}."]
    return [*lines, ""]


def task_replay(run: TaskRun, path: Path, title: str | None = None) -> Path:
    """Write the offline Meshcat page of a wall task's ``run`` to ``path`` (returned).

    The page shows the arms, the box, the task's first wall, the total contact force (drawn where the box meets
    the wall) and the wrist forces, seen from above and behind one arm.
    """
    from mic_pin.viz import WallGlyph, replay_html, series_arrows

    task = run.task
    r = run.result
    pos = np.asarray(r["object_position"], dtype=float)
    quat = np.asarray(r["object_quaternion"], dtype=float)
    wall = task.scene.walls[0]
    # the total contact force drawn where the box meets the wall: its front-face centre projected on the wall
    front = pos - ((pos - wall.point) @ wall.normal)[:, None] * wall.normal[None, :]
    arrows = {"contact": (front, np.asarray(r["contact_force"], dtype=float)[:, :3])}
    arrows.update(series_arrows(r.series, task.scene.robots, wrist=True, contact=False))
    # look down at the box from above and behind one arm, so that forces along the wall normal are not
    # foreshortened (the default camera looks along the normal from the free side)
    target = pos[-1] + np.array([0.05, 0.0, -0.05])
    camera = (target + 1.3 * np.array([-0.75, -0.3, 1.05]), target)
    # a lighter wall than the default, so the contact arrow (drawn on the wall's side of the contact) shows through
    drawn = WallGlyph(
        point=wall.point, normal=wall.normal, size=(1.0, 0.8), color=(0.6, 0.6, 0.65, 0.3), center=pos[-1]
    )
    return replay_html(
        task.scene.robots,
        task.scene.payload,
        r["t"],
        [r[f"q{i}"] for i in range(task.n_arms)],
        np.column_stack([pos, quat]),
        path,
        walls=[drawn],
        arrows=arrows,
        arrow_scale=0.008,
        visual=False,
        camera=camera,
        title=title or f"mic-pin demo: MIC, {task.description}",
    )
