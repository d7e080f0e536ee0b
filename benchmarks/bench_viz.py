"""Cost and size of exporting a replay page: two Pandas and a box, a recorded run of 1 kHz samples.

Run: ``.venv/bin/python benchmarks/bench_viz.py [--reps N] [--duration S]``.

Prints, for collision meshes (``visual=False``, the demo's choice) and visual meshes (``visual=True``), the
median wall time of :func:`mic_pin.viz.replay_html` [s] and the page size [MB], and for the collision case the
split: validation + downsampling (``prepare_replay``), scene (mesh loading), animation (forward kinematics per
keyframe) and HTML encoding. Robot loading (with meshes) is excluded and printed separately. A progress bar over the
repetitions shows on stderr when it is a terminal; the results go to stdout.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
from tqdm import tqdm

_CHECKOUT = Path(__file__).resolve().parent.parent
if (_CHECKOUT / "mic_pin" / "__init__.py").is_file():  # a source checkout (from the wheel: mic_pin/benchmarks/)
    sys.path.insert(0, str(_CHECKOUT))

from mic_pin.core.payload import Payload
from mic_pin.core.robots import load_robot
from mic_pin.viz import MeshcatScene, prepare_replay, replay_html


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--duration", type=float, default=10.0, help="recorded run length [s]")
    args = ap.parse_args()

    t0 = time.perf_counter()
    left = load_robot("panda", base=pin.SE3(np.eye(3), np.array([0.0, -0.5, 0.0])), prefix="left_")
    right = load_robot("panda", base=pin.SE3(np.eye(3), np.array([0.0, 0.5, 0.0])), prefix="right_")
    print(f"load 2 Pandas with meshes: {time.perf_counter() - t0:.2f} s")
    robots = [left, right]
    t = np.arange(0.0, args.duration + 5e-4, 1e-3)
    qs = [r.q0 + 0.4 * np.sin(2 * np.pi * 0.3 * t)[:, None] * np.ones(7) for r in robots]
    poses = np.zeros((t.shape[0], 7))
    poses[:, :3] = [0.45, 0.0, 0.4]
    poses[:, 6] = 1.0
    box = Payload.box(1.0, [0.2, 0.2, 0.2])
    arrows = {"contact0": (poses[:, :3], np.column_stack([-10.0 * np.ones_like(t), 0 * t, 0 * t]))}
    print(f"run: {args.duration:g} s at 1 kHz ({t.shape[0]} samples), 30 fps keyframes")

    sys.stdout.flush()
    bar = tqdm(
        total=3 * args.reps,
        desc="bench viz",
        unit="page",
        file=sys.stderr,
        leave=False,
        disable=not sys.stderr.isatty(),
    )  # a bar on a terminal only; the results go to stdout
    with tempfile.TemporaryDirectory() as d:
        for visual in (False, True):
            times, size = [], 0.0
            bar.set_postfix_str(f"replay_html visual={visual}")
            for k in range(args.reps):
                t1 = time.perf_counter()
                p = replay_html(robots, box, t, qs, poses, Path(d) / f"r{k}.html", arrows=arrows, visual=visual)
                times.append(time.perf_counter() - t1)
                size = p.stat().st_size / 1e6
                bar.update(1)
            bar.write(
                f"replay_html visual={visual!s:5}: median {statistics.median(times):.2f} s, page {size:.2f} MB",
                file=sys.stdout,
            )

    parts: dict[str, list[float]] = {"prepare": [], "scene": [], "animate": [], "html": []}
    bar.set_postfix_str("split")
    for _ in range(args.reps):
        a = time.perf_counter()
        data = prepare_replay(robots, t, qs, poses, arrows, 30.0)
        b = time.perf_counter()
        scene = MeshcatScene(robots, box, arrows=list(data.arrows), visual=False)
        c = time.perf_counter()
        scene.animate(data.times, data.qs, data.object_poses, data.arrows)
        e = time.perf_counter()
        scene.html()
        f = time.perf_counter()
        for key, dt in zip(parts, (b - a, c - b, e - c, f - e)):
            parts[key].append(dt)
        bar.update(1)
    bar.close()
    print("split (visual=False), medians: " + ", ".join(f"{k} {statistics.median(v):.3f} s" for k, v in parts.items()))


if __name__ == "__main__":
    main()
