"""Screenshots of exported replay pages in headless Chromium (for READMEs and reports; optional).

Uses the system's ``chromium`` (Debian's package) through playwright's Python API with
``executable_path`` - never ``playwright install``. The flags are the ones measured on this project's machines
(software WebGL through SwiftShader, nothing phoning home).

Quirk (SwiftShader): grid lines whose segments pass behind the camera are dropped, so the floor grid shows only
far lines; the robots, object and walls render correctly.
"""

from __future__ import annotations

import base64
import os
import shutil
from pathlib import Path
from typing import Any

from mic_pin.exceptions import MicPinError

__all__ = ["CHROMIUM_ARGS", "BrowserNotFoundError", "find_chromium", "screenshot"]

#: Headless Chromium flags for rendering Meshcat pages (WebGL on the CPU).
CHROMIUM_ARGS: tuple[str, ...] = (
    "--no-sandbox",
    "--enable-unsafe-swiftshader",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-quic",
)


class BrowserNotFoundError(MicPinError):
    """Chromium or playwright is not installed (``apt-get install chromium``; playwright is a dev dependency)."""


def find_chromium() -> str | None:
    """Path of the system Chromium (``$MIC_PIN_CHROMIUM`` overrides), or None."""
    env = os.environ.get("MIC_PIN_CHROMIUM")
    if env:
        return env
    return shutil.which("chromium") or shutil.which("chromium-browser")


def screenshot(
    html_path: str | os.PathLike[str],
    png_path: str | os.PathLike[str],
    *,
    time: float | None = None,
    size: tuple[int, int] = (1024, 768),
    timeout: float = 60.0,
    browser: Any = None,
) -> Path:
    """Render a replay page (from :func:`mic_pin.viz.replay_html`) to a PNG of its 3-D view.

    Args:
        html_path: The page.
        png_path: Output PNG (folders created).
        time: Animation time [s] to show (the animation is paused there); None: as loaded (t = 0).
        size: Viewport (width, height) [px].
        timeout: Page-load timeout [s].
        browser: An open playwright ``Browser`` to reuse (playwright's sync API cannot be nested); None: launch
            the system Chromium for this one shot.

    Returns:
        The PNG path.

    Raises:
        BrowserNotFoundError: no chromium or no playwright.
    """
    out = Path(png_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    if browser is not None:
        out.write_bytes(_capture(browser, Path(html_path), time, size, timeout))
        return out
    exe = find_chromium()
    if exe is None:
        raise BrowserNotFoundError("chromium not found: apt-get install chromium (or set $MIC_PIN_CHROMIUM)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as e:
        raise BrowserNotFoundError("playwright is not installed: pip install playwright (no browser download)") from e
    with sync_playwright() as p:
        launched = p.chromium.launch(executable_path=exe, args=list(CHROMIUM_ARGS), headless=True)
        try:
            out.write_bytes(_capture(launched, Path(html_path), time, size, timeout))
        finally:
            launched.close()
    return out


def _capture(browser: Any, html_path: Path, time: float | None, size: tuple[int, int], timeout: float) -> bytes:
    page = browser.new_page(viewport={"width": int(size[0]), "height": int(size[1])})
    try:
        page.goto(html_path.resolve().as_uri())
        page.wait_for_function(
            "window.viewer !== undefined && (!window.micPinReplay || window.micPinReplay.loaded === true)",
            timeout=timeout * 1000.0,
        )
        url = page.evaluate(
            "t => { const a = viewer.animator; a.pause(); a.seek(t === null ? 0 : t); return viewer.capture_image(); }",
            time,
        )
    finally:
        page.close()
    return base64.b64decode(str(url).split(",", 1)[1])
