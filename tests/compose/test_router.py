"""The router container under compose carries real Zenoh traffic between client sessions.

The test process opens zenoh sessions in client mode to the router's published loopback port
(multicast scouting off, as in the containers), so every sample crosses the container's TCP
endpoint and the router's routing tables; nothing can short-cut through a peer link.
"""

from __future__ import annotations

import json
import queue
import re
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager

import zenoh

from tests.compose.conftest import Compose

ROUTER_PORT = 7447


def client_config(endpoint: str) -> zenoh.Config:
    return zenoh.Config.from_json5(
        json.dumps(
            {
                "mode": "client",
                "connect": {"endpoints": [endpoint]},
                "scouting": {"multicast": {"enabled": False}},
            }
        )
    )


@contextmanager
def client_session(endpoint: str) -> Iterator[zenoh.Session]:
    session = zenoh.open(client_config(endpoint))
    try:
        yield session
    finally:
        session.close()


def router_endpoint(compose: Compose) -> str:
    return f"tcp/127.0.0.1:{compose.port('router', ROUTER_PORT)}"


def logged_router_zid(compose: Compose) -> str:
    match = re.search(r"zenoh router ([0-9a-f]+) listening on", compose.logs("router"))
    assert match, f"router did not log its zid and endpoints:\n{compose.logs('router')}"
    return match.group(1)


def test_router_relays_put_from_one_client_to_another(compose: Compose) -> None:
    compose.up("router")
    endpoint = router_endpoint(compose)
    key = f"lfrtest/{uuid.uuid4().hex}/ping"
    received: queue.Queue[bytes] = queue.Queue()
    with client_session(endpoint) as listener, client_session(endpoint) as talker:
        # Both are connected to our router, the one whose zid the container logged.
        router_zid = logged_router_zid(compose)
        assert [str(z) for z in listener.info.routers_zid()] == [router_zid]
        assert [str(z) for z in talker.info.routers_zid()] == [router_zid]
        # The callback only enqueues (zenoh forbids blocking in callbacks).
        subscriber = listener.declare_subscriber(
            key, lambda sample: received.put(sample.payload.to_bytes())
        )
        # Declaration reaches the router asynchronously: put until the first one arrives.
        deadline = time.monotonic() + 10.0
        got: bytes | None = None
        seq = 0
        while got is None and time.monotonic() < deadline:
            talker.put(key, f"ping {seq}".encode())
            seq += 1
            try:
                got = received.get(timeout=0.2)
            except queue.Empty:
                continue
        subscriber.undeclare()
    assert got is not None, f"no sample through the router after {seq} puts"
    assert re.fullmatch(rb"ping \d+", got)


def test_router_declares_its_liveliness_token(compose: Compose) -> None:
    compose.up("router")
    with client_session(router_endpoint(compose)) as session:
        replies = list(session.liveliness().get("lfr/r1/alive/router", timeout=5.0))
    keys = [str(reply.ok.key_expr) for reply in replies if reply.ok is not None]
    assert keys == ["lfr/r1/alive/router"]


def test_router_exits_zero_on_sigterm(compose: Compose) -> None:
    compose.up("router")
    compose.stop("router", timeout_s=10)
    state = compose.state("router")
    assert state["Status"] == "exited"
    assert state["ExitCode"] == 0, compose.logs("router")
    assert "router stopped cleanly" in compose.logs("router")


# Kill the router's python from inside the container: a crash, not a `docker kill` (which
# Docker counts as a manual stop and never restarts). PID 1 is tini (init: true).
CRASH_ROUTER = """
import os, signal
for pid in filter(str.isdigit, os.listdir("/proc")):
    with open(f"/proc/{pid}/cmdline", "rb") as f:
        if b"services.router" in f.read() and int(pid) != os.getpid():
            os.kill(int(pid), signal.SIGKILL)
"""


def test_router_restarts_after_a_crash_and_carries_traffic_again(compose: Compose) -> None:
    compose.up("router")
    first_zid = logged_router_zid(compose)
    # The router's death ends the container, and with it this exec: 137 when that wins the race.
    crash = compose.run("exec", "-T", "router", "python", "-c", CRASH_ROUTER, check=False)
    assert crash.returncode in (0, 137), crash.stderr
    deadline = time.monotonic() + 30.0
    while compose.restart_count("router") == 0 and time.monotonic() < deadline:
        time.sleep(0.2)
    assert compose.restart_count("router") == 1, compose.logs("router")
    compose.wait_healthy("router", timeout_s=30.0)
    zids = re.findall(r"zenoh router ([0-9a-f]+) listening on", compose.logs("router"))
    assert len(zids) == 2 and zids[0] == first_zid and zids[1] != first_zid
    with client_session(router_endpoint(compose)) as session:
        assert [str(z) for z in session.info.routers_zid()] == [zids[1]]
