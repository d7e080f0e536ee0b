"""Time series -> Meshcat animation clips (:class:`meshcat.animation.Animation`).

A Meshcat clip stores keyframes in *frame numbers* and a frame rate; the viewer (three.js
``AnimationClip.parse``) divides them by the rate, and a clip lasts until its last keyframe. Here every keyframe
sits at the exact recorded time of the sample it shows, ``frame = (t_k - t_0) fps``, so the clip lasts exactly
``t_{T-1} - t_0`` (the recorded duration) whatever the sample spacing; :func:`sample_indices` picks which recorded
samples become keyframes (about ``fps`` per second, first and last always included).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mic_pin.exceptions import InvalidInputError, NonFiniteError, ShapeError
from mic_pin.validation import as_positive

__all__ = [
    "add_track",
    "check_times",
    "continuous_quaternions",
    "frames_of",
    "sample_indices",
]


def check_times(times: Any, name: str = "times") -> np.ndarray:
    """``times`` as a finite, strictly increasing 1-D float array with at least 2 samples [s].

    Raises:
        ShapeError: not 1-D or fewer than 2 samples.
        NonFiniteError: NaN or inf entries.
        InvalidInputError: not strictly increasing.
    """
    t = np.asarray(times, dtype=float)
    if t.ndim != 1:
        raise ShapeError(name, (-1,), tuple(t.shape))
    if t.shape[0] < 2:
        raise InvalidInputError(f"{name} must hold at least 2 samples to animate, got {t.shape[0]}", name=name, value=t)
    if not np.all(np.isfinite(t)):
        raise NonFiniteError(name, t)
    if np.any(np.diff(t) <= 0.0):
        k = int(np.argmax(np.diff(t) <= 0.0))
        raise InvalidInputError(
            f"{name} must be strictly increasing; {name}[{k + 1}] = {t[k + 1]} <= {name}[{k}] = {t[k]}",
            name=name,
            value=t,
        )
    return t


def sample_indices(times: np.ndarray, fps: float) -> np.ndarray:
    """Indices of the recorded samples shown as keyframes at about ``fps`` frames per second.

    For each instant ``t_0 + k / fps`` (k = 0, 1, ... while inside the record) the nearest recorded sample is
    taken; the last sample is always included so the clip ends at the recorded end. Duplicates are dropped (a
    record sparser than ``fps`` keeps all its samples).

    Args:
        times: Strictly increasing sample times [s], shape (T,).
        fps: Target keyframe rate [1/s], > 0.

    Returns:
        Increasing unique indices into ``times``; the first is 0 and the last is T - 1.
    """
    fps = as_positive(fps, "fps")
    t = np.asarray(times, dtype=float)
    n = int(np.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    grid = t[0] + np.arange(n) / fps
    j = np.clip(np.searchsorted(t, grid), 1, t.shape[0] - 1)
    nearest = np.where(np.abs(t[j - 1] - grid) <= np.abs(t[j] - grid), j - 1, j)
    return np.unique(np.concatenate([[0], nearest, [t.shape[0] - 1]])).astype(int)


def frames_of(times: np.ndarray, fps: float) -> np.ndarray:
    """Keyframe numbers ``(t - t_0) fps`` of sample times ``t`` [s] (what a Meshcat clip at rate ``fps`` stores)."""
    t = np.asarray(times, dtype=float)
    return (t - t[0]) * float(fps)


def continuous_quaternions(quats: np.ndarray) -> np.ndarray:
    """Flip signs so that consecutive unit quaternions (rows, any component order) have a non-negative dot product.

    ``q`` and ``-q`` are the same rotation; interpolating between keyframes of opposite sign would spin the long
    way round.
    """
    q = np.array(quats, dtype=float, copy=True)
    for k in range(1, q.shape[0]):
        if float(q[k] @ q[k - 1]) < 0.0:
            q[k] = -q[k]
    return q


def add_track(animation: Any, path: Any, prop: str, jstype: str, frames: np.ndarray, values: np.ndarray) -> None:
    """Put one keyframe track into ``animation`` (a :class:`meshcat.animation.Animation`).

    Equivalent to calling ``anim.at_frame(vis, f)[...].set_property(prop, jstype, value)`` for every frame, but
    builds the track in one go (no per-key insertion).

    Args:
        animation: The Meshcat animation.
        path: The :class:`meshcat.path.Path` of the animated node (e.g. ``vis["object"].path``).
        prop: three.js property: ``"position"``, ``"quaternion"`` (x, y, z, w), ``"scale"``, ``"visible"``.
        jstype: three.js track type: ``"vector3"``, ``"quaternion"``, ``"boolean"``, ``"number"``.
        frames: Keyframe numbers, increasing, shape (K,).
        values: Values per keyframe, shape (K, ...).
    """
    from meshcat.animation import AnimationClip, AnimationTrack

    if path not in animation.clips:
        animation.clips[path] = AnimationClip(fps=animation.default_framerate)
    clip = animation.clips[path]
    vals = np.asarray(values)
    if vals.shape[0] != len(frames):
        raise ShapeError(f"track {prop} values", (len(frames), *vals.shape[1:]), tuple(vals.shape))
    clip.tracks[prop] = AnimationTrack(
        prop, jstype, frames=[float(f) for f in frames], values=[v for v in vals.tolist()]
    )
