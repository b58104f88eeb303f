"""``lfr``: every command module of this tree loads, and each registers its commands.

tools/cli.py skips a command module that is not installed (a slim image); in the full tree
none may be missing, or a moved module would silently drop its commands.
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys

import pytest

from tools.cli import COMMAND_MODULES, EXIT_BROKEN_PIPE, build_parser, main

COMMANDS = (
    "run",
    "watch",
    "sim",
    "estimate",
    "plot",
    "calibrate-step",
    "recordings",
    "replay",
    "campaign",
    "tune",
)


@pytest.mark.parametrize("name", COMMAND_MODULES)
def test_every_command_module_is_in_the_tree(name: str) -> None:
    assert callable(importlib.import_module(name).register)


def test_the_parser_has_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        build_parser().parse_args(["--help"])
    assert done.value.code == 0
    text = capsys.readouterr().out
    assert [c for c in COMMANDS if f"    {c} " not in text and f"    {c}\n" not in text] == []


def test_run_hands_the_rest_to_the_service(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "intention", "--help"]) == 0
    assert "usage: lfr run intention" in capsys.readouterr().out


# Writes far more than a pipe buffer holds through the real helper, to a reader that has gone.
_FLOOD = """
import sys
from tools.cli import quiet_on_broken_pipe

def flood() -> int:
    for i in range(200_000):
        print(f"line {i}")
    return 0

sys.exit(quiet_on_broken_pipe(flood))
"""


def test_a_reader_that_goes_away_ends_the_command_quietly() -> None:
    read_end, write_end = os.pipe()
    os.close(read_end)  # `| head` that has already read its fill
    done = subprocess.run(
        [sys.executable, "-c", _FLOOD],
        stdout=write_end,
        stderr=subprocess.PIPE,
        text=True,
        timeout=60,
        check=False,
    )
    os.close(write_end)
    assert done.returncode == EXIT_BROKEN_PIPE, done.stderr
    assert done.stderr == "", done.stderr
