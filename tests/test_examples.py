"""The example scripts in examples/ run (short, virtual clock: reproducible)."""

from __future__ import annotations

import re
import runpy
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def test_deploy_fake_robot_example(capsys: pytest.CaptureFixture[str]) -> None:
    main = runpy.run_path(str(EXAMPLES / "deploy_fake_robot.py"))["main"]
    assert main(["--ticks", "300", "--controller", "oic", "--virtual"]) == 0
    out = capsys.readouterr().out
    rejected = int(re.search(r"(\d+) rejected", out).group(1))  # type: ignore[union-attr]
    dropped, corrupt = (int(x) for x in re.search(r"(\d+) dropped and (\d+) corrupt", out).groups())  # type: ignore[union-attr]
    assert rejected == dropped + corrupt > 0  # every bad packet rejected, no good one
    assert "1 deadline misses" in out and "0 controller errors" in out  # the stall at tick 100
    assert "after 0.300 s of plant time" in out
