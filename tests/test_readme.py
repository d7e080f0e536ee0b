"""The README's Python example runs (in a shorter form), its links and images exist, and its command table matches
what the commands write."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from mic_pin.apps.cli import BENCHMARKS, FILES

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text(encoding="utf-8")
FAST = ("duration=2.0", "duration=0.3")  # the README's 2 s runs, shortened: same code path, a tenth of the time


def _python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_readme_has_a_python_example() -> None:
    blocks = _python_blocks(README)
    assert blocks, "README.md has no ```python block"
    assert any(FAST[0] in b for b in blocks), f"the test shortens the example by replacing {FAST[0]!r}"


@pytest.mark.slow
def test_readme_python_example_runs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {"__name__": "__readme__"}
    for block in _python_blocks(README):
        exec(compile(block.replace(*FAST), "README.md", "exec"), namespace)
    out = capsys.readouterr().out
    for kind in ("mic", "oic", "impedance"):
        assert re.search(rf"^{kind}\s+stable", out, flags=re.M), out
    run = namespace["run"]
    assert run.metrics.completed  # type: ignore[attr-defined]
    result = namespace["result"]
    assert np.all(np.isfinite(result["contact_force"]))  # type: ignore[index]
    page = tmp_path / "out" / "three_pandas.html"
    assert page.stat().st_size > 100_000
    assert "micPinReplay" in page.read_text(encoding="utf-8")


def test_readme_links_and_images_exist() -> None:
    targets = re.findall(r"\]\(([^)#\s]+)\)", README)
    local = [t for t in targets if not re.match(r"[a-z]+://", t)]
    assert local, "no local links found"
    for t in local:
        assert (ROOT / t).exists(), f"README links to missing {t}"
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", README)
    assert len(images) >= 2  # a figure and a replay screenshot
    for img in images:
        p = ROOT / img
        assert p.suffix == ".png" and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", img
        assert p.stat().st_size < 300_000, f"{img} is {p.stat().st_size} bytes; keep README images < 300 KB"


def test_readme_command_table_matches_the_cli() -> None:
    rows = {line.split("|")[1].strip(): line for line in README.splitlines() if line.startswith("| `mic-pin ")}
    commands = {
        "example1": "`mic-pin paper example1",
        "rootlocus": "`mic-pin paper rootlocus",
        "example2": "`mic-pin paper example2",
        "demo": "`mic-pin demo",
        "friction": "`mic-pin friction",
    }
    for key, prefix in commands.items():
        row = next((line for cell, line in rows.items() if cell.startswith(prefix)), None)
        assert row is not None, f"README's command table has no row for {prefix}`"
        files_cell = row.split("|")[3]
        listed = set(re.findall(r"`([^`]+)`", files_cell))
        assert listed == set(FILES[key]), f"{key}: README lists {sorted(listed)}, the CLI writes {sorted(FILES[key])}"
    for name in BENCHMARKS:
        assert f"mic-pin bench {name}" in README


def test_readme_prose_quotes_no_measured_timings() -> None:
    """Timings and sizes live in the benchmark-written docs (benchmarks/README.md, docs/demo_results.md), which say
    which command produced them; the README points there instead of quoting numbers that go stale."""
    prose = re.sub(r"```.*?```", "", README, flags=re.S)
    stale = re.findall(
        r"(?:about|~|under)\s*\d+(?:\.\d+)?\s*(?:s|ms|us|µs|MB|x)\b|\b\d+(?:\.\d+)?\s*(?:us|µs)\b", prose
    )
    assert not stale, f"README quotes measured figures: {stale}"
    assert "benchmarks/README.md" in README and "docs/demo_results.md" in README
