"""The command line parses and explains itself."""

from __future__ import annotations

import pytest

from mic_pin.cli import build_parser, main


@pytest.mark.parametrize("argv", [["--help"], ["paper", "--help"], ["paper", "example1", "--help"], ["demo", "--help"]])
def test_help_exits_zero(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 0
    assert "usage: mic-pin" in capsys.readouterr().out


def test_unknown_subcommand_is_refused() -> None:
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args(["nope"])
    assert e.value.code == 2
