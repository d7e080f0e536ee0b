"""Meshcat playback of recorded runs (offline HTML or live in a notebook) and small matplotlib figure helpers.

Everything heavy (meshcat, Pinocchio's Meshcat visualizer, matplotlib) is imported on first use: ``import
mic_pin.viz`` costs nothing until a name is accessed.

Example:
    >>> from mic_pin.viz import replay_html
    >>> replay_html([left, right], payload, t, [q_left, q_right], object_poses, "out/replay.html", visual=False)

Public names: :func:`replay_html`, :func:`replay_from_result`, :class:`Replay` (notebooks), :class:`MeshcatScene`,
:class:`WallGlyph`, :class:`Arrow`, :class:`RecordingWindow`, :func:`scene_html`, :func:`prepare_replay`,
:func:`series_arrows`, :func:`sample_indices`, :func:`time_series_figure`, :func:`save_figure`,
:func:`screenshot` (headless Chromium, optional).
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "Arrow",
    "BrowserNotFoundError",
    "MeshcatScene",
    "RecordingWindow",
    "Replay",
    "ReplayData",
    "WallGlyph",
    "prepare_replay",
    "replay_from_result",
    "replay_html",
    "sample_indices",
    "save_figure",
    "scene_html",
    "screenshot",
    "series_arrows",
    "time_series_figure",
]

_WHERE = {
    "Arrow": "scene",
    "MeshcatScene": "scene",
    "WallGlyph": "scene",
    "RecordingWindow": "html",
    "scene_html": "html",
    "Replay": "replay",
    "ReplayData": "replay",
    "prepare_replay": "replay",
    "replay_from_result": "replay",
    "replay_html": "replay",
    "series_arrows": "replay",
    "sample_indices": "animation",
    "save_figure": "figures",
    "time_series_figure": "figures",
    "screenshot": "browser",
    "BrowserNotFoundError": "browser",
}


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        value = getattr(importlib.import_module(f"mic_pin.viz.{_WHERE[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'mic_pin.viz' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
