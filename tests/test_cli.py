"""The ``fourws`` command: every subcommand has --help, one spelling per shared flag, and bad
input exits 2 with ``error: ...``."""

from __future__ import annotations

import argparse
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

from agents.cli import COMMANDS, main
from agents.common.cli import parse_seeds

ROOT = Path(__file__).resolve().parent.parent


def parser_of(name: str) -> argparse.ArgumentParser:
    module = importlib.import_module(COMMANDS[name][0])
    if hasattr(module, "build_parser"):
        return module.build_parser(f"fourws {name}")  # type: ignore[no-any-return]
    pytest.fail(f"{COMMANDS[name][0]} has no build_parser(prog): it does not follow agents.common.cli")


def test_fourws_help_lists_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for name in COMMANDS:
        assert f"  {name} " in out
    assert main([]) == 2  # no command: usage, and an error code
    assert main(["no-such-command"]) == 2
    assert "unknown command 'no-such-command'" in capsys.readouterr().err


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_command_has_help(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main([name, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: fourws {name}") and "options:" in out


FORBIDDEN = ("--runs-dir", "--run-root", "--output-dir", "--json", "--search-seed")


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_shared_flags_have_one_spelling(name: str) -> None:
    """--out DIR, --seeds N|A:B, repeatable --agent and --vehicle, --config: the same
    definition in every command that has them, and none of the old spellings."""
    for action in parser_of(name)._actions:
        for opt in action.option_strings:
            assert opt not in FORBIDDEN, f"fourws {name} {opt}"
        if action.dest == "out":
            assert action.option_strings == ["--out"]
        if action.dest == "seeds":
            assert action.type is parse_seeds and action.option_strings == ["--seeds"]
        if action.dest in ("agent", "vehicle"):
            assert isinstance(action, argparse._AppendAction), f"fourws {name} --{action.dest} is not repeatable"
        if action.dest == "config":
            assert action.option_strings == ["--config"]


def test_no_default_writes_into_a_tracked_file() -> None:
    """Every --out default is under runs/ (untracked), never a folder the checkout holds."""
    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True).stdout.split()
    dirs = {str(Path(f).parent) for f in tracked}
    for name in COMMANDS:
        for action in parser_of(name)._actions:
            if action.dest == "out" and action.default is not None:
                default = str(action.default)
                assert default.startswith("runs"), f"fourws {name} --out defaults to {default}"
                assert default not in dirs and default not in tracked


def test_seeds_are_a_count_or_a_range() -> None:
    assert parse_seeds("3") == [0, 1, 2]
    assert parse_seeds("2:5") == [2, 3, 4]
    for bad in ("x", "5:2", "0", "-1:3"):
        with pytest.raises(argparse.ArgumentTypeError, match="--seeds"):
            parse_seeds(bad)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["train"], "give --config CONFIG or --resume RUN_DIR"),
        (["train", "--config", "no_such.yaml"], "no_such.yaml: cannot read"),
        (["heldout"], "give --agent PATH"),
        (["benchmark", "--vehicle", "nope.yaml", "--no-shipped", "--out", "runs/test-cli"], "nope.yaml"),
        (["ship", "--run", "no_such_run", "--name", "x", "--out", "runs/test-cli"], "no_such_run"),
        (["tune-analytic", "--amend", "yaw_deadband=0.01"], "name it with --record"),
        (["headroom", "--vehicle", "nope.yaml", "--quick", "--out", "runs/test-cli"], "nope.yaml"),
        (["rllib"], "give --config CONFIG or --resume RUN_DIR"),
        (["rllib-policy"], "give --checkpoint CKPT --out FILE.pt"),
    ],
)
def test_bad_input_exits_2_with_an_error_line(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err, err


def test_python_m_agents_is_fourws() -> None:
    proc = subprocess.run([sys.executable, "-m", "agents", "--help"], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0 and "fourws <command>" in proc.stdout
