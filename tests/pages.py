"""Read back what an exported offline Meshcat page carries (shared by the viz, example and CLI tests)."""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path
from typing import Any

import numpy as np


def page_commands(path: Path) -> list[dict[str, Any]]:
    """Decode the meshcat commands embedded in an exported page (base64 -> msgpack)."""
    import umsgpack

    text = path.read_text(encoding="utf-8")
    m = re.search(r"var commands = (\[.*?\]);\n", text, flags=re.S)
    assert m is not None, "no command list in the page"
    return [umsgpack.unpackb(base64.b64decode(c)) for c in json.loads(m.group(1))]


def page_info(path: Path) -> dict[str, Any]:
    """The ``window.micPinReplay`` summary (duration, fps, robots, arrows) of an exported page."""
    m = re.search(r"window\.micPinReplay = (\{.*?\});\n", path.read_text(encoding="utf-8"))
    assert m is not None
    return dict(json.loads(m.group(1)))


def clip_tracks(cmds: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """path -> {"fps", "tracks": {name: (times, values)}} from the page's set_animation command."""
    anims = [c for c in cmds if c["type"] == "set_animation"]
    assert len(anims) == 1
    out = {}
    for a in anims[0]["animations"]:
        tracks = {
            t["name"]: (np.array([k["time"] for k in t["keys"]]), np.array([k["value"] for k in t["keys"]]))
            for t in a["clip"]["tracks"]
        }
        out[a["path"]] = {"fps": a["clip"]["fps"], "tracks": tracks}
    return out
