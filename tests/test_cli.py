"""The command line: help that names the files each subcommand writes, progress bars, benchmarks, errors."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

import mic_pin.apps.cli as cli
from mic_pin.apps.cli import BENCHMARKS, FILES, build_parser, main
from mic_pin.exceptions import NotPositiveError

BAR = re.compile(r"\d+%\|")  # a tqdm bar: "  40%|████      | 4/10 [...]"
HELP_ARGV = {
    "example1": ["paper", "example1", "--help"],
    "rootlocus": ["paper", "rootlocus", "--help"],
    "example2": ["paper", "example2", "--help"],
    "demo": ["demo", "--help"],
    "friction": ["friction", "--help"],
    "stiffness": ["stiffness", "--help"],
}


@pytest.mark.parametrize("argv", [["--help"], ["paper", "--help"], ["bench", "--help"], *HELP_ARGV.values()])
def test_help_exits_zero(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 0
    assert "usage: mic-pin" in capsys.readouterr().out


@pytest.mark.parametrize("command", list(HELP_ARGV))
def test_help_lists_every_file_the_command_writes(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(HELP_ARGV[command])
    text = capsys.readouterr().out
    assert "writes into --out" in text
    for name in FILES[command]:
        assert name in text, name
    assert "metrics.json" in FILES[command]


def test_bench_help_lists_every_benchmark(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["bench", "--help"])
    text = capsys.readouterr().out
    for name in BENCHMARKS:
        assert name in text


def test_unknown_subcommand_is_refused() -> None:
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args(["nope"])
    assert e.value.code == 2


def test_unknown_benchmark_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        main(["bench", "nope"])
    assert e.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


@pytest.mark.parametrize("name", list(BENCHMARKS))
def test_every_benchmark_script_exists_and_parses_its_own_arguments(
    name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.benchmark_script(name).is_file()
    argv_before = list(sys.argv)
    # --help reaches the script's own parser (not mic-pin's): it exits 0 after printing the script's usage
    assert main(["bench", name, "--help"]) == 0
    out = capsys.readouterr().out
    assert f"bench_{name}.py" in out and "usage:" in out
    assert sys.argv == argv_before


def test_bench_passes_arguments_to_the_script(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    script = tmp_path / "bench_fake.py"
    script.write_text("import sys\nprint('ARGV', sys.argv[1:])\n")
    monkeypatch.setattr(cli, "benchmark_script", lambda name: script)
    assert main(["bench", "arm", "--reps", "7", "x"]) == 0
    assert "ARGV ['--reps', '7', 'x']" in capsys.readouterr().out


def test_bench_arm_runs(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "arm", "--reps", "3"]) == 0
    out = capsys.readouterr().out
    assert "Arm.update" in out and "panda" in out
    # the user's figures, not the project's internal targets
    assert "target" not in out.lower() and "MISSES" not in out and "meets" not in out


def test_missing_benchmark_script_is_reported(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(cli, "benchmark_script", lambda name: tmp_path / "absent.py")
    assert main(["bench", "qp"]) == 2
    assert "benchmark script not found" in capsys.readouterr().err


def _refused(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """Run ``mic-pin argv``, expect exit code 2; return stderr."""
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    return capsys.readouterr().err


def test_out_that_is_a_file_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "taken"
    f.write_text("x")
    err = _refused(["paper", "rootlocus", "--fast", "--no-progress", "--out", str(f)], capsys)
    assert "usage: mic-pin paper rootlocus" in err and "exists and is not a folder" in err


@pytest.mark.parametrize("kp", ["-5", "0", "nan", "inf", "abc"])
def test_bad_kp_is_refused_with_the_subcommand_usage(
    kp: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "e1"
    err = _refused(["paper", "example1", "--kp", kp, "--fast", "--no-progress", "--out", str(out)], capsys)
    assert "usage: mic-pin paper example1" in err and "argument --kp" in err
    assert not out.exists()  # nothing ran, nothing written


@pytest.mark.parametrize(
    ("argv", "usage"),
    [
        (["demo", "--bogus"], "usage: mic-pin demo"),
        (["friction", "--fast", "extra"], "usage: mic-pin friction"),
        (["paper", "example2", "--kp", "5"], "usage: mic-pin paper example2"),
        (["paper", "rootlocus", "--bogus"], "usage: mic-pin paper rootlocus"),
    ],
)
def test_unknown_argument_shows_the_subcommand_usage(
    argv: list[str], usage: str, capsys: pytest.CaptureFixture[str]
) -> None:
    err = _refused(argv, capsys)
    assert usage in err and "unrecognized arguments" in err
    assert "usage: mic-pin [-h] COMMAND" not in err


def test_bench_without_a_name_asks_for_one(capsys: pytest.CaptureFixture[str]) -> None:
    err = _refused(["bench"], capsys)
    assert "usage: mic-pin bench" in err and "a benchmark NAME is required" in err
    assert "ARGS" not in err.splitlines()[-1]
    for name in BENCHMARKS:
        assert name in err


@pytest.mark.parametrize("command", list(HELP_ARGV))
def test_help_names_only_files_the_command_writes(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    """No help text promises a file the command does not write (e.g. rootlocus writes no replay.html)."""
    with pytest.raises(SystemExit):
        main(HELP_ARGV[command])
    named = set(re.findall(r"[\w.]+\.(?:png|json|html|md)\b", capsys.readouterr().out))
    assert named <= set(FILES[command]), named - set(FILES[command])


def _raising_runner(args: object) -> None:
    raise NotPositiveError("duration", -1.0)


def test_library_error_is_one_line_and_exit_code_1(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(cli._RUNNERS, "demo", (__name__, "_raising_runner"))
    assert main(["demo", "--out", str(tmp_path / "d")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mic-pin: error: NotPositiveError")


@pytest.mark.parametrize("argv", [["paper", "rootlocus", "--fast"], ["demo", "--fast"]])
def test_progress_bar_shows_while_it_runs(argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert main([*argv, "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert BAR.search(captured.err), captured.err[-300:]  # tqdm's bar on stderr
    written = captured.out.strip().splitlines()[-1]
    assert written.startswith(f"wrote {out}/") and "metrics.json" in written
    key = argv[1] if argv[0] == "paper" else argv[0]
    produced = {p.name for p in out.iterdir()}
    assert produced <= set(FILES[key]), f"written but not documented in --help: {produced - set(FILES[key])}"


def test_no_progress_hides_the_bar(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["paper", "rootlocus", "--fast", "--no-progress", "--out", str(tmp_path)]) == 0
    assert not BAR.search(capsys.readouterr().err)
