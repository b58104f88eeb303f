"""router: a Zenoh router from the eclipse-zenoh Python wheel (no separate zenohd image).

Subscribes and publishes nothing itself; it routes between the services, which join as
clients (``tcp/router:7447`` under compose). Declares the liveliness token
``lfr/<robot>/alive/router``. Config: ``--config`` / ``ROUTER_CONFIG_FILE`` (a zenoh JSON5
file, e.g. config/zenoh/router.json5) and ``--listen`` / ``ROUTER_LISTEN``; see
:mod:`services.router.config` for precedence.

Exit codes as for every service (DESIGN.md §3): 0 after SIGTERM/SIGINT, 2 on bad
configuration, 3 when the router cannot open (for example its port is taken).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
import threading
from collections.abc import Mapping, Sequence
from types import FrameType
from typing import Any

import zenoh

from schemas.topics import alive_key
from services.common.runner import EXIT_CONFIG, EXIT_DEVICE, EXIT_OK, configure_logging
from services.router.config import (
    SERVICE_NAME,
    RouterConfigError,
    RouterSettings,
    config_overrides,
    parse_endpoints,
    resolve_settings,
)

log = logging.getLogger("lfr.router")

# How often the main thread re-checks the stop flag; bounds shutdown latency.
_STOP_POLL_S = 0.5


def _parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m services.router", description=__doc__)
    parser.add_argument("--config", dest="config_file", help="zenoh JSON5 config file")
    parser.add_argument(
        "--listen", action="append", help="listen endpoint (repeatable), e.g. tcp/0.0.0.0:7447"
    )
    return parser.parse_args(argv)


def _overrides(args: argparse.Namespace) -> dict[str, object]:
    listen = parse_endpoints(",".join(args.listen)) if args.listen else None
    return {"config_file": args.config_file, "listen": listen}


def zenoh_config(settings: RouterSettings) -> zenoh.Config:
    """The file (if any) with the router keys on top. Raises zenoh.ZError on a bad file."""
    path = settings.config_file
    config = zenoh.Config.from_file(path) if path else zenoh.Config()
    for key, value in config_overrides(settings).items():
        config.insert_json5(key, value)
    return config


def _install_signals(stop: threading.Event) -> dict[int, Any]:
    def handler(signum: int, _frame: FrameType | None) -> None:
        log.info("signal %s: stopping", signal.Signals(signum).name)
        stop.set()

    return {s: signal.signal(s, handler) for s in (signal.SIGTERM, signal.SIGINT)}


def _serve(config: zenoh.Config, settings: RouterSettings, stop: threading.Event) -> int:
    try:
        session = zenoh.open(config)
    except zenoh.ZError as exc:
        log.error("cannot open zenoh router: %s", exc)
        return EXIT_DEVICE
    try:
        token = session.liveliness().declare_token(alive_key(SERVICE_NAME, settings.robot_id))
        endpoints = json.loads(config.get_json("listen/endpoints"))
        log.info("zenoh router %s listening on %s", session.info.zid(), endpoints)
        while not stop.wait(_STOP_POLL_S):
            pass
        token.undeclare()  # type: ignore[no-untyped-call]  # zenoh stubs lack hints
    finally:
        session.close()  # type: ignore[no-untyped-call]
    log.info("router stopped cleanly")
    return EXIT_OK


def run(argv: Sequence[str] | None, environ: Mapping[str, str]) -> int:
    """Run the router until SIGTERM/SIGINT; returns the process exit code."""
    args = _parse_args(argv)
    try:
        settings = resolve_settings(environ, _overrides(args))
    except RouterConfigError as exc:
        print(f"router: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    configure_logging(settings.log_level)
    # Zenoh's own (Rust) log: RUST_LOG wins, else warnings only.
    zenoh.init_log_from_env_or("warn")
    log.info("router settings: %s", settings.model_dump_json())
    try:
        config = zenoh_config(settings)
    except zenoh.ZError as exc:
        log.error("bad zenoh config %s: %s", settings.config_file, exc)
        return EXIT_CONFIG
    stop = threading.Event()
    previous = _install_signals(stop)
    try:
        return _serve(config, settings, stop)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def main(argv: Sequence[str] | None = None) -> None:
    """Entry point of ``python -m services.router``."""
    sys.exit(run(argv, os.environ))
