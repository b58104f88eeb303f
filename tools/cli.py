"""``lfr``: one command line for running services and working with estimates and recordings.

Subcommands come from the modules in COMMAND_MODULES, each exposing
``register(subparsers)``; every handler returns its exit code.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Callable, Sequence

# What a shell reports for a command killed by SIGPIPE (128 + 13): `lfr watch | head` ends so.
EXIT_BROKEN_PIPE = 141

COMMAND_MODULES = (
    "tools.run",
    "tools.watch",
    "tools.sim",
    "tools.estimate.cli",
    "tools.calibrate",
    "tools.recordings",
    "services.replay.cli",
    "tools.quality.cli",
    "tools.quality.label_cli",
)


def fail(command: str, message: str, code: int) -> int:
    """Report ``lfr COMMAND: message`` on stderr and return the exit code ``code``."""
    print(f"lfr {command}: {message}", file=sys.stderr)
    return code


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="lfr", description="Leader-follower robot: intention estimation over Zenoh"
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name is None or not name.startswith(exc.name):
                raise
            continue  # a subsystem not installed in this build
        module.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    return quiet_on_broken_pipe(lambda: _dispatch(argv))


def quiet_on_broken_pipe(command: Callable[[], int]) -> int:
    """Run ``command``; when its reader goes away (``| head``), end quietly as SIGPIPE would."""
    try:
        code = command()
        sys.stdout.flush()  # inside the try: a late write to a closed pipe surfaces here
        return code
    except BrokenPipeError:
        # Point stdout at /dev/null, so the interpreter's own flush at exit cannot raise again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE


def _dispatch(argv: Sequence[str] | None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    if args_list[:1] == ["run"]:
        # `lfr run NAME ARGS...` hands ARGS to the service's own parser untouched.
        from tools.run import run_named

        return run_named(args_list[1:])
    args = build_parser().parse_args(args_list)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
