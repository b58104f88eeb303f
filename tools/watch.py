"""``lfr watch [KEY]``: look at a running robot.

Without KEY: a compact live line per intention estimate (behavior, raw behavior, the three
indices raw and corrected, the age of the oldest input, the lag from the estimate's stamp to
its display, stale flag). With KEY (relative to
``lfr/<robot>/``, wildcards allowed, or a full key starting with ``lfr/``): every message
on it, one JSON line each, prefixed by its key.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time

from schemas.messages import IntentionEstimate
from schemas.topics import ESTIMATE, robot_prefix
from services.common.bus import Bus, BusError, RawSample
from services.common.clock import now_ns
from services.common.settings import ZenohSettings

HEADER = (
    f"{'seq':>6} {'behavior':<27} {'raw_behavior':<27} "
    "  M      A      R   |  M'     A'     R'   | input age | lag"
)
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
# How long a fresh session may take to reach a peer or router before the endpoint is wrong.
REACH_WAIT_S = 3.0
# "<protocol>/<address>", the form zenoh takes (tcp/host:port, tls/..., udp/..., unixsock-stream/).
_ENDPOINT = re.compile(r"^[a-z][a-z0-9-]*/\S+$")
# zenoh's errors end in the Rust source location they were raised at: noise to a user.
_RUST_LOCATION = re.compile(r" at \S+\.rs:\d+\.?")


def format_estimate(msg: IntentionEstimate, now: int) -> str:
    """One fixed-width line for an estimate, ``now`` in Unix ns: the oldest input's age in s,
    then the lag from the estimate's stamp to ``now`` in ms."""
    age = "  -    " if msg.oldest_input_age_s is None else f"{msg.oldest_input_age_s:5.2f} s"
    lag_s = (now - msg.header.stamp_ns) / 1e9
    flag = f" STALE({msg.stale_reason})" if msg.stale else ""
    raw = "  ".join(_index(v) for v in (msg.movement, msg.arm, msg.risk))
    kept = "  ".join(
        _index(v) for v in (msg.movement_corrected, msg.arm_corrected, msg.risk_corrected)
    )
    return (
        f"{msg.header.seq:6d} {msg.behavior:<27} {msg.raw_behavior:<27} "
        f"{raw} | {kept} |   {age} | {lag_s * 1000:+.0f} ms{flag}"
    )


def _index(value: float | None) -> str:
    return "  -  " if value is None else f"{value:+.2f}"


def format_raw(sample: RawSample) -> str:
    try:
        body = json.dumps(json.loads(sample.payload), separators=(",", ":"))
    except ValueError:
        body = repr(sample.payload[:200])
    return f"{sample.key} {body}"


def _key_expr(key: str, robot_id: str) -> str:
    return key if key.startswith("lfr/") else f"{robot_prefix(robot_id)}/{key}"


def _watch(args: argparse.Namespace, bus: Bus) -> int:
    shown = 0
    deadline = None if args.timeout is None else time.monotonic() + args.timeout
    if args.key is None:
        inbox = bus.subscribe(ESTIMATE)
        print(HEADER, flush=True)
    else:
        raw = bus.subscribe_raw(_key_expr(args.key, args.robot))
    while args.count is None or shown < args.count:
        if deadline is not None and time.monotonic() > deadline:
            break
        bus.wait(0.2)
        if args.key is None:
            lines = [format_estimate(r.msg, now_ns()) for r in inbox.poll()]
        else:
            lines = [format_raw(s) for s in raw.poll()]
        for line in lines[: None if args.count is None else args.count - shown]:
            print(line, flush=True)
            shown += 1
    return 0 if shown or args.count is None else 1


def endpoint_problem(endpoints: list[str]) -> str | None:
    """Why ``--connect`` cannot name a zenoh endpoint, or None when each one can."""
    for endpoint in endpoints:
        if not _ENDPOINT.match(endpoint):
            return (
                f"--connect {endpoint} is not a zenoh endpoint: write <protocol>/<address>, "
                f"e.g. {DEFAULT_ENDPOINT}"
            )
    return None


def without_rust_location(text: str) -> str:
    return _RUST_LOCATION.sub("", text)


def _reached(bus: Bus, wait_s: float) -> bool:
    """Whether the session reaches a peer or a router within ``wait_s``."""
    deadline = time.monotonic() + wait_s
    while True:
        info = bus.session.info
        if info.routers_zid() or info.peers_zid():
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.05)


def run(args: argparse.Namespace) -> int:
    problem = endpoint_problem(args.connect)
    if problem is not None:
        print(f"lfr watch: {problem}", file=sys.stderr)
        return 2
    settings = ZenohSettings(
        mode=args.mode,
        connect=tuple(args.connect),
        listen=("tcp/127.0.0.1:0",),
        config_file=args.zenoh_config,
    )
    where = ", ".join(args.connect)
    try:
        bus = Bus.open(settings, args.robot, source="watch")
    except BusError as exc:
        print(
            f"lfr watch: cannot join the bus at {where}: {without_rust_location(str(exc))}",
            file=sys.stderr,
        )
        return 3
    try:
        if not _reached(bus, REACH_WAIT_S):
            print(
                f"lfr watch: nothing answers at {where} within {REACH_WAIT_S:g} s "
                "(is lfr sim or the router running there? --connect names another endpoint)",
                file=sys.stderr,
            )
            return 3
        return _watch(args, bus)
    except KeyboardInterrupt:
        return 0
    finally:
        bus.close()


def add_bus_arguments(parser: argparse.ArgumentParser) -> None:
    """--robot, --connect, --mode: how a CLI tool joins a running robot's bus."""
    parser.add_argument("--robot", default="r1", help="robot id (key prefix lfr/<robot>/)")
    parser.add_argument(
        "--connect",
        action="append",
        default=None,
        help=f"zenoh endpoint to connect to (repeatable; default {DEFAULT_ENDPOINT})",
    )
    parser.add_argument("--mode", choices=("peer", "client"), default="peer", help="session mode")
    parser.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help="zenoh JSON5 file applied first, e.g. a copy of config/zenoh/secure/client.json5"
        " with a monitor certificate (docs/security.md)",
    )


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    parser = subparsers.add_parser("watch", help="print live messages (default: estimates)")
    parser.add_argument("key", nargs="?", help="key under lfr/<robot>/, wildcards allowed")
    add_bus_arguments(parser)
    parser.add_argument("--count", type=int, help="exit after this many messages")
    parser.add_argument("--timeout", type=float, help="exit after this many seconds")
    parser.set_defaults(func=_run_with_defaults)


def _run_with_defaults(args: argparse.Namespace) -> int:
    args.connect = args.connect or [DEFAULT_ENDPOINT]
    return run(args)
