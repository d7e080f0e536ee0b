"""A sweep description: a task file, fixed overrides, a grid and/or seeded random draws over dotted keys.

A sweep file (TOML)::

    task = "two_panda_wall"                 # a task file (relative to this file) or a shipped task's name
    [fixed]                                 # overrides applied to every run (dotted keys of the task file)
    "simulation.duration" = 1.5
    [grid]                                  # the cartesian product of these values
    "gains.k_p.linear" = [200.0, 400.0, 800.0]
    "controller.kind" = ["mic", "oic"]
    [random]                                # n seeded draws (per grid point: the same n draws at each)
    n = 8
    seed = 1
    [random.params]
    "payload.mass" = { uniform = [1.5, 3.5] }   # or normal = [mean, sd], loguniform = [lo, hi], choice = [...]
    [figures]                               # optional
    metrics = ["contact_force_peak", "object_error_rms"]
    map = ["gains.k_p.linear", "payload.mass"]   # the stability map's two axes

Each run is a :class:`RunPoint`: its parameters (grid values and draws), its seed (from
``numpy.random.SeedSequence(seed)``, one child per run, so draws do not depend on the order runs execute) and a
``run_id`` that hashes the parameters and the seed (a rerun skips the ids already done).
"""

from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from mic_pin.exceptions import TaskFileError
from mic_pin.scenarios.taskfile import SHIPPED_TASKS, shipped_task_path
from mic_pin.scenarios.tomldoc import read_toml

__all__ = [
    "DISTRIBUTIONS",
    "SHIPPED_SWEEPS",
    "RunPoint",
    "SweepSpec",
    "load_sweep",
    "shipped_sweep_path",
    "sweep_points",
]

#: The sweep files shipped in ``mic_pin/studies/sweeps/`` (stem -> what they vary).
SHIPPED_SWEEPS: dict[str, str] = {
    "two_panda_stiffness": "two_panda_wall under MIC: stiffness scale x damping ratio of the object impedance, 20 runs",
    "arm_models": "two_panda_wall with arm 1 swapped for each catalogue robot x each controller, 21 runs",
}

#: Random draws a sweep may ask for (name -> what its list holds).
DISTRIBUTIONS: dict[str, str] = {
    "uniform": "[low, high]",
    "loguniform": "[low, high], both > 0",
    "normal": "[mean, standard deviation]",
    "choice": "the values to pick from",
}

_DEFAULT_METRICS = ("stable", "contact_force_peak", "contact_force_steady", "object_error_rms", "internal_force_peak")


@dataclass(frozen=True)
class RunPoint:
    """One run of a sweep.

    Attributes:
        index: Position in the sweep (grid-major, then draw).
        run_id: Hash of the parameters and the seed (stable across reruns).
        params: Dotted key -> value.
        seed: The run's seed (its random draws come from it).
    """

    index: int
    run_id: str
    params: dict[str, Any]
    seed: int


@dataclass(frozen=True)
class SweepSpec:
    """A sweep: what to run and what to plot.

    Attributes:
        task: The task file.
        fixed: Overrides applied to every run.
        grid: Dotted key -> values (cartesian product).
        random: Dotted key -> (distribution, arguments).
        n_random: Number of draws per grid point (0: no draws).
        seed: The sweep's seed.
        metrics: Metrics plotted against each parameter.
        map_axes: The two parameters of the stability map (None: the first two parameters, if any).
        source: The sweep file (None when built in Python).
    """

    task: Path
    fixed: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, list[Any]] = field(default_factory=dict)
    random: dict[str, tuple[str, list[Any]]] = field(default_factory=dict)
    n_random: int = 0
    seed: int = 0
    metrics: tuple[str, ...] = _DEFAULT_METRICS
    map_axes: tuple[str, str] | None = None
    source: Path | None = None

    @property
    def parameters(self) -> list[str]:
        """The swept parameters (grid keys, then random keys)."""
        return [*self.grid, *self.random]


def _task_path(value: Any, source: Path) -> Path:
    if not isinstance(value, str):
        raise TaskFileError(source, "task", "missing or not a string", valid="a task file path or a shipped name")
    p = Path(value)
    if not p.is_absolute():
        p = source.parent / p
    if p.is_file():
        return p
    if value in SHIPPED_TASKS:
        return shipped_task_path(value)
    raise TaskFileError(source, "task", f"no task file {p}", valid=f"a path, or one of {', '.join(SHIPPED_TASKS)}")


def _random(doc: Mapping[str, Any], source: Path) -> tuple[dict[str, tuple[str, list[Any]]], int, int]:
    r = doc.get("random", {})
    unknown = sorted(set(r) - {"n", "seed", "params"})
    if unknown:
        raise TaskFileError(source, f"random.{unknown[0]}", "unknown key", valid="n, seed, params")
    out: dict[str, tuple[str, list[Any]]] = {}
    for key, d in r.get("params", {}).items():
        where = f"random.params.{key}"
        if not isinstance(d, Mapping) or len(d) != 1 or next(iter(d)) not in DISTRIBUTIONS:
            valid = "; ".join(f"{{{k} = {v}}}" for k, v in DISTRIBUTIONS.items())
            raise TaskFileError(source, where, f"not a distribution: {d!r}", valid=valid)
        name, args = next(iter(d.items()))
        ok = isinstance(args, list) and ((name == "choice" and len(args) > 0) or len(args) == 2)
        if not ok or (name == "loguniform" and min(args) <= 0):
            raise TaskFileError(source, where, f"bad arguments {args!r}", valid=f"{name} = {DISTRIBUTIONS[name]}")
        out[str(key)] = (name, list(args))
    n, seed = r.get("n", 0), doc.get("seed", r.get("seed", 0))
    if isinstance(n, bool) or not isinstance(n, int) or n < 0 or (out and n == 0):
        raise TaskFileError(source, "random.n", f"must be an integer >= 1 with random.params, got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise TaskFileError(source, "random.seed", f"must be an integer >= 0, got {seed!r}")
    return out, n, seed


def shipped_sweep_path(name: str) -> Path:
    """Path of a shipped sweep file (see :data:`SHIPPED_SWEEPS`).

    Raises:
        TaskFileError: an unknown name.
    """
    if name not in SHIPPED_SWEEPS:
        raise TaskFileError(name, "", "no such shipped sweep", valid=", ".join(SHIPPED_SWEEPS))
    return Path(str(resources.files("mic_pin.studies") / "sweeps" / f"{name}.toml"))


def load_sweep(path: str | Path) -> SweepSpec:
    """Read a sweep file (a path, or a shipped sweep's stem; see the module docstring).

    Raises:
        TaskFileError: a missing file, an unknown key, an empty grid entry, a bad distribution.
    """
    source = Path(path)
    if not source.exists() and str(path) in SHIPPED_SWEEPS:
        source = shipped_sweep_path(str(path))
    doc = read_toml(source)
    allowed = ("task", "fixed", "grid", "random", "figures", "seed")
    unknown = sorted(set(doc) - set(allowed))
    if unknown:
        raise TaskFileError(source, unknown[0], "unknown key", valid=", ".join(allowed))
    grid: dict[str, list[Any]] = {}
    for key, values in doc.get("grid", {}).items():
        if not isinstance(values, list) or not values:
            raise TaskFileError(source, f"grid.{key}", "must be a non-empty list of values")
        grid[str(key)] = values
    random, n, seed = _random(doc, source)
    fig = doc.get("figures", {})
    metrics = tuple(fig.get("metrics", _DEFAULT_METRICS))
    axes = fig.get("map")
    if axes is not None and (not isinstance(axes, list) or len(axes) != 2 or not set(axes) <= {*grid, *random}):
        raise TaskFileError(source, "figures.map", f"bad axes {axes!r}", valid="two swept parameters")
    return SweepSpec(
        task=_task_path(doc.get("task"), source),
        fixed=dict(doc.get("fixed", {})),
        grid=grid,
        random=random,
        n_random=n,
        seed=seed,
        metrics=metrics,
        map_axes=(str(axes[0]), str(axes[1])) if axes else None,
        source=source,
    )


def _draw(rng: np.random.Generator, name: str, args: Sequence[Any]) -> Any:
    if name == "uniform":
        return float(rng.uniform(args[0], args[1]))
    if name == "loguniform":
        return float(np.exp(rng.uniform(np.log(args[0]), np.log(args[1]))))
    if name == "normal":
        return float(rng.normal(args[0], args[1]))
    return args[int(rng.integers(len(args)))]


def _run_id(params: Mapping[str, Any], seed: int) -> str:
    text = json.dumps({"params": dict(params), "seed": seed}, sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def sweep_points(spec: SweepSpec) -> list[RunPoint]:
    """Every run of ``spec``: the grid's cartesian product, each with ``n_random`` seeded draws (or one run).

    Draw j uses the seed of child j of ``SeedSequence(spec.seed)`` at every grid point (common random numbers).
    Identical points (a value repeated in the grid) are run once.
    """
    keys = list(spec.grid)
    combos = list(itertools.product(*(spec.grid[k] for k in keys))) if keys else [()]
    n_draws = max(1, spec.n_random)
    seeds = [int(c.generate_state(1)[0]) for c in np.random.SeedSequence(spec.seed).spawn(n_draws)]
    points: list[RunPoint] = []
    seen: set[str] = set()
    for combo in combos:
        for j in range(n_draws):
            params: dict[str, Any] = dict(zip(keys, combo))
            rng = np.random.default_rng(seeds[j])
            for key in sorted(spec.random):
                name, args = spec.random[key]
                params[key] = _draw(rng, name, args)
            run_id = _run_id(params, seeds[j])
            if run_id not in seen:  # a repeated grid value is one run, not two rows with one id
                seen.add(run_id)
                points.append(RunPoint(len(points), run_id, params, seeds[j]))
    return points
