"""``lfr run NAME [--config FILE]``: start a service in the foreground.

NAME is a service of services/registry.py; the rest of the line goes to its own parser.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from services.registry import BY_NAME


def resolve(name: str) -> str:
    """The module holding the service's ``main``; LookupError for an unknown name."""
    try:
        return BY_NAME[name].main_module
    except KeyError:
        raise LookupError(name) from None


def run_named(argv: Sequence[str]) -> int:
    if not argv or argv[0].startswith("-"):
        print("usage: lfr run NAME [--config FILE]", file=sys.stderr)
        return 2
    name, rest = argv[0], list(argv[1:])
    try:
        module = importlib.import_module(resolve(name))
    except LookupError:
        print(f"lfr run: no service named {name!r}", file=sys.stderr)
        return 2
    main = getattr(module, "main", None)
    if main is None:
        print(f"lfr run: {name!r} has no main()", file=sys.stderr)
        return 2
    try:
        main(rest)
    except SystemExit as exc:
        return int(exc.code or 0) if not isinstance(exc.code, str) else 1
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    run = subparsers.add_parser("run", help="run a service: lfr run NAME [--config FILE]")
    run.add_argument("name", help="service name, e.g. intention, gateway, sim_leptrino")
    run.add_argument("rest", nargs=argparse.REMAINDER, help="arguments for the service")
    run.set_defaults(func=lambda args: run_named([args.name, *args.rest]))
