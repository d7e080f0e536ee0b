"""Self-contained offline HTML pages of a Meshcat scene, built without a server.

:class:`RecordingWindow` is a drop-in "window" for ``meshcat.Visualizer(window=...)``: instead of sending each
command over zmq to a meshcat server, it records it into meshcat's own :class:`meshcat.servers.tree.SceneTree`,
exactly as the server would (objects, properties, transforms and animations per node, later commands replacing
earlier ones). :func:`scene_html` then writes the page meshcat's server would have written for
``Visualizer.static_html()``: the viewer's JavaScript (three.js included) inlined, then every recorded command as
base64 msgpack. No zmq, no tornado, no network: the page opens from ``file://`` offline.

Differences from meshcat's own ``static_html()``: the commands are decoded and applied synchronously (meshcat uses
one ``fetch(data:...)`` promise per command), so the scene and its animation are complete when the page's
scripts have run, and ``window.micPinReplay`` (title, duration, fps, ...) plus an optional caption are added.
"""

from __future__ import annotations

import base64
import html as html_lib
import json
import os
from pathlib import Path
from typing import Any

__all__ = ["RecordingWindow", "scene_html", "viewer_js"]

_MESHCAT_COMMANDS = ("set_transform", "set_object", "delete", "set_property", "set_animation")


def viewer_js() -> str:
    """The Meshcat viewer's minified JavaScript bundle (three.js, dat.gui, msgpack included), as text."""
    import meshcat

    path = Path(meshcat.__file__).resolve().parent / "viewer" / "dist" / "main.min.js"
    return path.read_text(encoding="utf-8")


class RecordingWindow:
    """A Meshcat window that records commands into a :class:`~meshcat.servers.tree.SceneTree` (no server).

    Use it as ``meshcat.Visualizer(window=RecordingWindow())``; every ``set_object`` / ``set_transform`` /
    ``set_property`` / ``set_animation`` / ``delete`` lands in :attr:`tree` with the zmq server's semantics, and
    :meth:`get_scene` (hence ``Visualizer.static_html()``) returns a self-contained page.

    Attributes:
        tree: The recorded scene (meshcat's ``SceneTree``; node payloads are msgpack bytes).
        web_url: Always None (there is no server to visit).
        title: Page title used by :meth:`get_scene`.
        info: Extra JSON-serialisable data exposed in the page as ``window.micPinReplay``.
        caption: Optional text shown over the scene (HTML-escaped).
    """

    web_url: str | None = None

    def __init__(self, title: str = "mic-pin", info: dict[str, Any] | None = None, caption: str = "") -> None:
        from meshcat.servers.tree import SceneTree

        self._scene_tree_factory = SceneTree
        self.tree: Any = SceneTree()
        self.title = title
        self.info: dict[str, Any] = dict(info or {})
        self.caption = caption

    def send(self, command: Any) -> None:
        """Record one meshcat command (anything with a ``lower()`` giving ``{"type", "path", ...}``)."""
        import umsgpack
        from meshcat.servers.tree import find_node

        data = command.lower()
        cmd = data["type"]
        if cmd not in _MESHCAT_COMMANDS:  # capture_image and the like need a browser: ignore them
            return
        path = [p for p in str(data.get("path", "")).split("/") if p]
        packed = umsgpack.packb(data)
        if cmd == "set_transform":
            find_node(self.tree, path).transform = packed
        elif cmd == "set_object":
            node = find_node(self.tree, path)
            node.object = packed
            node.properties = []
        elif cmd == "set_property":
            find_node(self.tree, path).properties.append(packed)
        elif cmd == "set_animation":
            find_node(self.tree, path).animation = packed
        elif cmd == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                if path[-1] in parent:
                    del parent[path[-1]]
            else:
                self.tree = self._scene_tree_factory()

    def commands(self) -> list[bytes]:
        """The recorded commands (msgpack bytes) in replay order: per node object, properties, transform, animation.

        Animations come last, after every object exists (the viewer binds each clip to its node when it loads).
        """
        from meshcat.servers.tree import walk

        out: list[bytes] = []
        anims: list[bytes] = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
            if node.animation is not None:
                anims.append(node.animation)
        return out + anims

    def get_scene(self) -> str:
        """The self-contained HTML page of the recorded scene (what ``Visualizer.static_html()`` returns)."""
        return scene_html(self.commands(), title=self.title, info=self.info, caption=self.caption)

    # The rest of meshcat's window interface: things that need a live browser.
    def open(self) -> RecordingWindow:
        """No-op (a recording window has no browser to open); write the page with :meth:`get_scene` instead."""
        return self

    def wait(self) -> str:
        """No-op: nothing connects to a recording window."""
        return "ok"

    def get_image(self) -> Any:
        """Not available offline: render the saved page in a browser (see ``tests/test_browser.py``)."""
        raise NotImplementedError("RecordingWindow has no browser; open the exported HTML to get an image")

    def close(self) -> None:
        """No-op."""

    def __repr__(self) -> str:
        return f"<RecordingWindow {self.title!r}: {len(self.commands())} commands>"


_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#mic-pin-caption {{ position: absolute; left: 8px; bottom: 8px; padding: 4px 8px; border-radius: 4px;
  font: 13px sans-serif; color: #fff; background: rgba(0, 0, 0, 0.45); pointer-events: none; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
{caption}
<script>
{viewer_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
window.viewer = viewer;
window.micPinReplay = {info};
(function () {{
  var commands = {commands};
  for (var i = 0; i < commands.length; i++) {{
    var s = atob(commands[i]);
    var bytes = new Uint8Array(s.length);
    for (var j = 0; j < s.length; j++) {{ bytes[j] = s.charCodeAt(j); }}
    viewer.handle_command_bytearray(bytes);
  }}
  window.micPinReplay.loaded = true;
}})();
</script>
</body>
</html>
"""


def scene_html(
    commands: list[bytes], *, title: str = "mic-pin", info: dict[str, Any] | None = None, caption: str = ""
) -> str:
    """A self-contained page that rebuilds a Meshcat scene from recorded commands.

    Args:
        commands: msgpack-encoded meshcat commands, applied in order (see :meth:`RecordingWindow.commands`).
        title: Page title.
        info: JSON-serialisable data exposed as ``window.micPinReplay`` (``loaded`` is set to true once every
            command has been applied).
        caption: Text shown in the bottom-left corner ("" for none).

    Returns:
        The HTML text (the viewer's JavaScript inlined; meshes and textures are data inside the commands).
    """
    enc = [base64.b64encode(c).decode("ascii") for c in commands]
    cap = f'<div id="mic-pin-caption">{html_lib.escape(caption)}</div>' if caption else ""
    # JSON in a <script>: escape "</" so that no string can close the script element.
    info_js = json.dumps(dict(info or {}, loaded=False)).replace("</", "<\\/")
    return _PAGE.format(
        title=html_lib.escape(title),
        caption=cap,
        viewer_js=viewer_js(),
        info=info_js,
        commands=json.dumps(enc),
    )


def write_html(text: str, path: str | os.PathLike[str]) -> Path:
    """Write ``text`` to ``path`` (parent folders created) and return the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text, encoding="utf-8")
    return p
