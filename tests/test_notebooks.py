"""Every notebook in ``notebooks/`` runs headless, and the committed notebooks carry no outputs.

Each ``notebooks/*.ipynb`` (found by glob, so new notebooks are picked up) is executed with nbclient in a fresh
kernel, in a temporary working directory, with ``MIC_PIN_FAST=1`` in the kernel's environment (the notebooks'
shorter runs) and a per-notebook timeout. A cell that raises fails the test with the cell's source and traceback.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
TIMEOUT = 120  # [s] per cell; a FAST notebook takes well under a minute in all


def _ids(paths: list[Path]) -> list[str]:
    return [p.stem for p in paths]


def test_there_are_notebooks() -> None:
    names = {p.name for p in NOTEBOOKS}
    assert {"01_linear_benchmark.ipynb", "02_example2_rcc.ipynb", "03_two_pandas_wall.ipynb"} <= names


@pytest.mark.parametrize("path", NOTEBOOKS, ids=_ids(NOTEBOOKS))
def test_committed_notebook_is_stripped(path: Path) -> None:
    nb = json.loads(path.read_text(encoding="utf-8"))
    assert nb["nbformat"] == 4
    for k, cell in enumerate(nb["cells"]):
        if cell["cell_type"] != "code":
            continue
        assert cell.get("outputs") == [], f"{path.name} cell {k} has outputs: strip them before committing"
        assert cell.get("execution_count") is None, f"{path.name} cell {k} has an execution count"


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=_ids(NOTEBOOKS))
def test_notebook_runs(path: Path, tmp_path: Path) -> None:
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    from nbclient.exceptions import CellExecutionError

    nb = nbformat.read(path, as_version=4)
    # The kernel is the interpreter running the tests (the venv's, where mic_pin is installed).
    client = nbclient.NotebookClient(
        nb, timeout=TIMEOUT, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    env = dict(os.environ, MIC_PIN_FAST="1", MPLBACKEND="module://matplotlib_inline.backend_inline")
    start = time.perf_counter()
    try:
        client.execute(env=env)
    except CellExecutionError as e:
        pytest.fail(f"{path.name} failed:\n{e}")
    elapsed = time.perf_counter() - start
    print(f"{path.name}: {elapsed:.1f} s", file=sys.stderr)
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors
    # every notebook shows something: at least one figure or one embedded page
    rich = [
        o
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.outputs
        if o.output_type in ("display_data", "execute_result") and ({"image/png", "text/html"} & set(o.get("data", {})))
    ]
    assert rich, f"{path.name} displayed no figure and no page"
    # embedded replays must be self-contained (an iframe srcdoc holding the whole page), not a live server's URL,
    # so that they still show once the kernel is gone
    for o in rich:
        page = o["data"].get("text/html", "")
        page = "".join(page) if isinstance(page, list) else page
        if "<iframe" in page:
            assert "srcdoc=" in page and "micPinReplay" in page, f"{path.name}: an embedded viewer needs a server"
            assert "127.0.0.1" not in page and "localhost:" not in page
