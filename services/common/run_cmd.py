"""``lfr run NAME [--config FILE]``: start a service in the foreground."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

# Service name (also its config file stem and liveliness name) → module with ``main``.
SERVICES = {
    "leader_sensor": "services.leader_sensor.service",
    "sim_leptrino": "services.leader_sensor.sim_device",
    "vision": "services.vision.service",
    "intention": "services.intention.service",
    "motion": "services.motion.service",
    "gateway": "services.gateway.service",
    "sim_follower": "services.sim_follower.service",
    "recorder": "services.recorder.service",
    "replay": "services.replay.service",
}


def resolve(name: str) -> str:
    """Module holding the service's ``main``: from SERVICES, else ``services.<name>[.service]``."""
    if name in SERVICES:
        return SERVICES[name]
    for candidate in (f"services.{name}.service", f"services.{name}"):
        try:
            importlib.import_module(candidate)
        except ModuleNotFoundError as exc:
            if exc.name is not None and candidate.startswith(exc.name):
                continue
            raise
        return candidate
    raise LookupError(name)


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
    run.add_argument("name", help="service name, e.g. intention, gateway, leader_sensor.sim_device")
    run.add_argument("rest", nargs=argparse.REMAINDER, help="arguments for the service")
    run.set_defaults(func=lambda args: run_named([args.name, *args.rest]))
