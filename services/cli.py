"""``lfr``: one command line for running services and working with estimates and recordings.

Subcommands come from the modules in COMMAND_MODULES, each exposing
``register(subparsers)``; every handler returns its exit code.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

COMMAND_MODULES = (
    "services.common.run_cmd",
    "services.common.watch",
    "services.common.sim_cmd",
    "services.intention.cli",
    "services.vision.cli",
    "services.recorder.cli",
    "services.replay.cli",
    "services.quality.cli",
)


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
    args_list = list(sys.argv[1:] if argv is None else argv)
    if args_list[:1] == ["run"]:
        # `lfr run NAME ARGS...` hands ARGS to the service's own parser untouched.
        from services.common.run_cmd import run_named

        return run_named(args_list[1:])
    args = build_parser().parse_args(args_list)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
