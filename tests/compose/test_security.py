"""The secure bus under compose: mutual TLS and default-deny access control.

One stack per module: compose.yaml with compose.secure.yaml on top, running the router with
config/zenoh/secure/router.json5, the simulated follower and the real gateway between them
(sim profile), each container holding only its own key from certificates that
scripts/make-certs.sh makes for this run in a temporary directory. The router's TLS port is
published on loopback, the way the robot publishes it to the leader PC across the network.

The test joins as the other host would, with the committed client file
(config/zenoh/secure/client.json5) and a certificate of its choosing:

* ``monitor`` (read-only everything) is the legitimate subscriber: it sees motion/command and
  the follower's ground truth, sim/truth, whose ``commands_received`` counts every motion
  frame the simulated firmware accepted from the gateway over its serial link.
* ``motion``: its commands reach the monitor and, through the gateway, the follower's wheels.
* rogues put well-formed, fresh motion commands: no certificate; a certificate with CN
  ``motion`` from another CA; the valid ``vision`` certificate (wrong identity, also with
  wildcard keys); plain TCP. None reaches the monitor, none is counted by the firmware, the
  wheels never turn. A rogue that keeps retrying (peer mode: open succeeds, no router) is
  as deaf as one whose open fails.
* a client with the right certificate but the wrong CA (it cannot verify the router) moves
  no data either; nor does a legitimate client dialling a name the router's certificate
  does not carry.
* a ``vision`` session cannot eavesdrop motion/command nor declare another service's
  liveliness token.
* a certificate of the project's CA without clientAuth in its extendedKeyUsage does not
  authenticate a client (make-certs.sh gives services clientAuth only).
* the keys: each container's is mode 0600, owned by the container user, who reads it.
* bindings: with no LFR_ROUTER_LAN_BIND the LAN port is published on 127.0.0.1 only, and no
  container on the follower network reaches the simulated firmware's port (the sim
  rehearsal keeps compose.yaml's device isolation, test_device_isolation.py).

Without the secure file, compose.yaml publishes the router on 127.0.0.1 only: the last test
checks the published binding and that the port refuses connections on the host's other
addresses.
"""

from __future__ import annotations

import json
import os
import queue
import socket
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
import zenoh

from schemas.messages import Behavior, MotionCommand, SimTruth
from schemas.topics import MOTION_COMMAND, SIM_TRUTH, alive_key
from services.common.bus import Bus, Inbox, Publisher
from tests.compose.conftest import COMPOSE_FILE, REPO_ROOT, Compose
from tests.compose.test_device_isolation import assert_devices_unreachable
from tests.helpers import free_tcp_port

SECURE_FILE = REPO_ROOT / "compose.secure.yaml"
CLIENT_FILE = REPO_ROOT / "config" / "zenoh" / "secure" / "client.json5"
MAKE_CERTS = REPO_ROOT / "scripts" / "make-certs.sh"
ROBOT_ID = "r1"
ROUTER_PORT = 7447
# Commands at 50 Hz, each valid for 200 ms (the gateway forwards only before the deadline).
COMMAND_PERIOD_S = 0.02
DEADLINE_S = 0.2
DRIVE_MPS = 0.3
# Wheels slower than this are at rest (the sim's speeds are exact zeros when stopped).
MOVING_MPS = 0.02
# How long each client keeps putting: many times the 2 s it takes a declaration to settle.
SEND_S = 3.0
# At least a third of the nominal 150 puts, or the test did not really try (slow host).
MIN_SENT = 50


@dataclass(frozen=True)
class Pki:
    """The run's certificates (``good``) and a rogue CA's certificates with our CNs."""

    good: Path
    rogue: Path


@dataclass(frozen=True)
class Stack:
    compose: Compose
    endpoint: str
    pki: Pki


# The identities this test holds on the host, as the other host would: owned by the test's
# user. The containers' identities are made --for-containers (owned by uid 10001, still 0600).
HOST_IDENTITIES = ("motion", "vision", "monitor")
CONTAINER_IDENTITIES = ("router", "gateway", "sim_follower")
CONTAINER_UID = 10001  # the Dockerfile's user lfr


@pytest.fixture(scope="module")
def pki(tmp_path_factory: pytest.TempPathFactory) -> Pki:
    if os.geteuid() != 0:
        pytest.skip("make-certs.sh --for-containers gives keys to uid 10001 (chown): needs root")
    base = tmp_path_factory.mktemp("pki")
    good, rogue = base / "certs", base / "rogue"
    runs = [
        (good, ("--for-containers", *CONTAINER_IDENTITIES)),
        (good, HOST_IDENTITIES),  # the same CA: make-certs.sh reuses DIR/ca
        (rogue, ("motion", "vision")),
    ]
    for out, args in runs:
        subprocess.run(
            [str(MAKE_CERTS), "--out", str(out), *args],
            check=True,
            capture_output=True,
            timeout=60,
        )
    return Pki(good=good, rogue=rogue)


@pytest.fixture(scope="module")
def stack(lfr_image: str, pki: Pki) -> Iterator[Stack]:
    lan_port = free_tcp_port()
    compose = Compose(
        project=f"lfrsec{uuid.uuid4().hex[:8]}",
        env={
            "LFR_IMAGE": lfr_image,
            "LFR_ROUTER_PORT": str(free_tcp_port()),
            # Empty is unset for compose: the file's default binding is what is tested.
            "LFR_ROUTER_LAN_BIND": "",
            "LFR_ROUTER_LAN_PORT": str(lan_port),
            "LFR_CERTS_DIR": str(pki.good),
        },
        files=(COMPOSE_FILE, SECURE_FILE),
    )
    try:
        compose.up("router", "sim_follower", "gateway", profiles=["sim"], timeout_s=120)
        yield Stack(compose, f"tls/127.0.0.1:{lan_port}", pki)
    finally:
        # Shown only when a test of this module fails (pytest captures teardown output).
        print(f"--- compose logs ({compose.project}) ---\n{compose.logs()}")
        compose.down()


# --- sessions ------------------------------------------------------------------------------


def tls_config(
    endpoint: str, ca: Path, cert_dir: Path | None, *, mode: str = "client"
) -> zenoh.Config:
    """The committed client file with this run's paths; ``cert_dir=None``: no certificate.

    ``mode="peer"`` is a rogue that keeps retrying in the background: open returns at once
    (peer defaults: no connect timeout, no exit on failure), linked or not.
    """
    config = zenoh.Config.from_file(str(CLIENT_FILE))
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    config.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(str(ca)))
    if cert_dir is None:
        config.insert_json5("transport/link/tls/enable_mtls", "false")
        config.insert_json5("transport/link/tls/connect_certificate", "null")
        config.insert_json5("transport/link/tls/connect_private_key", "null")
    else:
        config.insert_json5(
            "transport/link/tls/connect_certificate", json.dumps(str(cert_dir / "cert.pem"))
        )
        config.insert_json5(
            "transport/link/tls/connect_private_key", json.dumps(str(cert_dir / "key.pem"))
        )
    if mode == "peer":
        config.insert_json5("listen/endpoints", json.dumps(["tcp/127.0.0.1:0"]))
    return config


def open_bus(config: zenoh.Config, source: str) -> Bus:
    return Bus(zenoh.open(config), ROBOT_ID, source)


def identity_bus(stack: Stack, identity: str) -> Bus:
    """A client session to the router with this run's certificate for ``identity``."""
    good = stack.pki.good
    return open_bus(tls_config(stack.endpoint, good / "ca" / "ca.crt", good / identity), identity)


def plain_tcp_config(endpoint: str) -> zenoh.Config:
    address = endpoint.split("/", 1)[1]
    return zenoh.Config.from_json5(
        json.dumps(
            {
                "mode": "client",
                "connect": {"endpoints": [f"tcp/{address}"]},
                "scouting": {"multicast": {"enabled": False}},
            }
        )
    )


# --- observing and commanding ----------------------------------------------------------------


class Monitor:
    """The legitimate subscriber: motion commands seen, and the follower's ground truth."""

    def __init__(self, bus: Bus) -> None:
        self.bus = bus
        self.commands: Inbox[MotionCommand] = bus.subscribe(MOTION_COMMAND, capacity=100_000)
        self.truth: Inbox[SimTruth] = bus.subscribe(SIM_TRUTH, capacity=100_000)
        self.seen_commands: list[MotionCommand] = []
        self.truths: list[SimTruth] = []

    def drain(self) -> None:
        self.seen_commands += [r.msg for r in self.commands.poll()]
        self.truths += [r.msg for r in self.truth.poll()]

    def watch(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.bus.wait(0.05)
            self.drain()

    def latest_truth(self, timeout_s: float = 10.0) -> SimTruth:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self.watch(0.1)
            if self.truths:
                return self.truths[-1]
        raise AssertionError("no sim/truth within {timeout_s} s: the monitor sees nothing")

    def wait_at_rest(self, timeout_s: float = 5.0) -> SimTruth:
        """Until the follower's wheels are still (the watchdog stops them after 250 ms)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            truth = self.latest_truth()
            if not moving(truth):
                return truth
        raise AssertionError(f"the follower still moves {timeout_s} s after the last command")


def moving(truth: SimTruth) -> bool:
    return abs(truth.left_wheel_mps) + abs(truth.right_wheel_mps) > MOVING_MPS


def drive(pub: Publisher[MotionCommand], monitor: Monitor, seconds: float) -> int:
    """Put fresh forward-drive commands at 50 Hz while draining the monitor; returns puts."""
    sent = 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        header = pub.header()
        pub.put(
            MotionCommand(
                header=header,
                left_wheel_mps=DRIVE_MPS,
                right_wheel_mps=DRIVE_MPS,
                lift_mps=0.0,
                arm_mps=0.0,
                outrigger="hold",
                behavior=Behavior.MOVE,
                deadline_ns=header.stamp_ns + round(DEADLINE_S * 1e9),
                estimate_seq=None,
            )
        )
        sent += 1
        monitor.watch(COMMAND_PERIOD_S)
    return sent


@pytest.fixture(scope="module")
def monitor(stack: Stack) -> Iterator[Monitor]:
    bus = identity_bus(stack, "monitor")
    try:
        yield Monitor(bus)
    finally:
        bus.close()


@dataclass
class Attempt:
    """What one client's puts achieved, as the monitor and the follower saw it."""

    sent: int
    commands_seen: int
    moved: bool
    accepted_by_firmware: int


def attempt(bus: Bus, monitor: Monitor) -> Attempt:
    """Drive for SEND_S with ``bus``'s identity, from rest; judge by what arrived."""
    before = monitor.wait_at_rest()
    monitor.drain()
    monitor.seen_commands.clear()
    monitor.truths.clear()
    sent = drive(bus.publisher(MOTION_COMMAND), monitor, SEND_S)
    monitor.watch(0.5)
    after = monitor.latest_truth()
    return Attempt(
        sent=sent,
        commands_seen=sum(c.header.source == bus.source for c in monitor.seen_commands),
        moved=any(moving(t) for t in monitor.truths),
        accepted_by_firmware=after.commands_received - before.commands_received,
    )


def assert_reaches_nobody(result: Attempt, who: str) -> None:
    assert result.sent >= MIN_SENT, f"{who}: the test itself sent too little ({result.sent})"
    assert result.commands_seen == 0, f"{who}: {result.commands_seen} commands reached the monitor"
    assert result.accepted_by_firmware == 0, (
        f"{who}: the follower accepted {result.accepted_by_firmware} commands"
    )
    assert not result.moved, f"{who}: the follower's wheels turned"


# --- the tests -------------------------------------------------------------------------------


def test_motion_identity_drives_the_follower_and_vision_cannot_eavesdrop(
    stack: Stack, monitor: Monitor
) -> None:
    eavesdropper = identity_bus(stack, "vision")
    heard: queue.Queue[bytes] = queue.Queue()
    # Held until the end: a dropped subscriber object may be undeclared.
    _sub = eavesdropper.session.declare_subscriber(
        MOTION_COMMAND.key(ROBOT_ID), lambda sample: heard.put(sample.payload.to_bytes())
    )
    motion = identity_bus(stack, "motion")
    try:
        assert motion.session.info.routers_zid(), "the motion client is not linked to the router"
        result = attempt(motion, monitor)
    finally:
        motion.close()
        eavesdropper.close()
    assert result.commands_seen >= 0.9 * result.sent, result
    assert result.moved, f"the follower did not move on the motion identity's commands: {result}"
    assert result.accepted_by_firmware >= 0.5 * result.sent, result
    assert heard.qsize() == 0, f"vision heard {heard.qsize()} motion commands"


@pytest.mark.parametrize(
    "rogue",
    [
        "no_cert",
        "no_cert_retrying",
        "other_ca_motion",
        "other_ca_motion_retrying",
        "vision_cert",
        "plain_tcp",
    ],
)
def test_rogue_commands_reach_nobody(stack: Stack, monitor: Monitor, rogue: str) -> None:
    good, bad = stack.pki.good / "ca" / "ca.crt", stack.pki.rogue
    configs = {
        "no_cert": tls_config(stack.endpoint, good, None),
        "no_cert_retrying": tls_config(stack.endpoint, good, None, mode="peer"),
        "other_ca_motion": tls_config(stack.endpoint, good, bad / "motion"),
        "other_ca_motion_retrying": tls_config(stack.endpoint, good, bad / "motion", mode="peer"),
        "vision_cert": tls_config(stack.endpoint, good, stack.pki.good / "vision"),
        "plain_tcp": plain_tcp_config(stack.endpoint),
    }
    retrying = rogue.endswith("_retrying")
    if not retrying and rogue != "vision_cert":
        # A client (connect timeout 0, exit on failure) is refused at once: no link at all.
        with pytest.raises(zenoh.ZError):
            zenoh.open(configs[rogue])
        return
    bus = open_bus(configs[rogue], f"rogue_{rogue}")
    try:
        routers = bus.session.info.routers_zid()
        peers = bus.session.info.peers_zid()
        # vision holds a valid certificate: it is linked, and the ACL must stop it.
        assert bool(routers) == (rogue == "vision_cert"), routers
        assert not peers, f"{rogue} linked to a peer: {peers}"
        result = attempt(bus, monitor)
    finally:
        bus.close()
    assert_reaches_nobody(result, rogue)


def test_vision_identity_cannot_use_wildcards_on_motion_command(
    stack: Stack, monitor: Monitor
) -> None:
    """Wildcard puts match the subscribers' keys: they must be denied like the exact key."""
    bus = identity_bus(stack, "vision")
    try:
        monitor.wait_at_rest()
        monitor.drain()
        monitor.seen_commands.clear()
        publisher = bus.publisher(MOTION_COMMAND)
        sent = 0
        end = time.monotonic() + SEND_S
        while time.monotonic() < end:
            header = publisher.header()
            payload = (
                MotionCommand(
                    header=header,
                    left_wheel_mps=DRIVE_MPS,
                    right_wheel_mps=DRIVE_MPS,
                    lift_mps=0.0,
                    arm_mps=0.0,
                    outrigger="hold",
                    behavior=Behavior.MOVE,
                    deadline_ns=header.stamp_ns + round(DEADLINE_S * 1e9),
                    estimate_seq=None,
                )
                .model_dump_json()
                .encode()
            )
            for key in ("lfr/*/motion/command", "lfr/r1/motion/*", "lfr/**", "**"):
                bus.put_raw(key, payload, "application/json;MotionCommand")
                sent += 1
            monitor.watch(COMMAND_PERIOD_S)
        monitor.watch(0.5)
    finally:
        bus.close()
    assert sent >= 4 * MIN_SENT
    assert monitor.seen_commands == [], f"{len(monitor.seen_commands)} wildcard puts arrived"
    assert not any(moving(t) for t in monitor.truths)


def test_wrong_ca_on_the_client_side_moves_no_data(stack: Stack, monitor: Monitor) -> None:
    """The right certificate, but trusting another CA: the router cannot be verified."""
    good = stack.pki.good
    wrong_ca = stack.pki.rogue / "ca" / "ca.crt"
    with pytest.raises(zenoh.ZError):
        zenoh.open(tls_config(stack.endpoint, wrong_ca, good / "motion"))
    bus = open_bus(tls_config(stack.endpoint, wrong_ca, good / "motion", mode="peer"), "motion")
    try:
        assert not bus.session.info.routers_zid()
        result = attempt(bus, monitor)
    finally:
        bus.close()
    assert_reaches_nobody(result, "motion trusting another CA")


def _sign(pki: Pki, out: Path, cn: str, usage: str) -> Path:
    """A key and a certificate like make-certs.sh's, signed by the run's CA, with ``usage``."""
    ca = pki.good / "ca"
    out.mkdir()
    ext = out / "ext.cnf"
    ext.write_text(
        f"basicConstraints=critical,CA:FALSE\nkeyUsage=critical,digitalSignature\n"
        f"extendedKeyUsage={usage}\nsubjectAltName=DNS:{cn}\n"
    )
    steps = [
        [
            "genpkey",
            "-algorithm",
            "EC",
            "-pkeyopt",
            "ec_paramgen_curve:P-256",
            "-out",
            str(out / "key.pem"),
        ],
        [
            "req",
            "-new",
            "-key",
            str(out / "key.pem"),
            "-subj",
            f"/O=lfr/CN={cn}",
            "-out",
            str(out / "cert.csr"),
        ],
        [
            "x509",
            "-req",
            "-in",
            str(out / "cert.csr"),
            "-CA",
            str(ca / "ca.crt"),
            "-CAkey",
            str(ca / "ca.key"),
            "-CAserial",
            str(out / "ca.srl"),
            "-CAcreateserial",
            "-days",
            "1",
            "-sha256",
            "-extfile",
            str(ext),
            "-out",
            str(out / "cert.pem"),
        ],
    ]
    for step in steps:
        subprocess.run(["openssl", *step], check=True, capture_output=True, timeout=30)
    return out


def test_router_checks_the_client_certificates_usage(stack: Stack, tmp_path: Path) -> None:
    """Only clientAuth authenticates a client: the CA's own ``motion`` with serverAuth is refused.

    The same certificate with clientAuth links, so the usage is what decides.
    """
    ca = stack.pki.good / "ca" / "ca.crt"
    server_only = _sign(stack.pki, tmp_path / "server_only", "motion", "serverAuth")
    with pytest.raises(zenoh.ZError):
        zenoh.open(tls_config(stack.endpoint, ca, server_only))
    client = _sign(stack.pki, tmp_path / "client", "motion", "clientAuth")
    bus = open_bus(tls_config(stack.endpoint, ca, client), "motion")
    try:
        assert bus.session.info.routers_zid(), "a clientAuth certificate of the CA did not link"
    finally:
        bus.close()


def test_router_name_is_verified(stack: Stack) -> None:
    """127.0.0.2 reaches the same port (all of 127/8 is loopback) but is not in the SAN."""
    port = stack.endpoint.rsplit(":", 1)[1]
    good = stack.pki.good
    with pytest.raises(zenoh.ZError):
        zenoh.open(tls_config(f"tls/127.0.0.2:{port}", good / "ca" / "ca.crt", good / "motion"))


def test_vision_cannot_declare_another_services_liveliness(stack: Stack, monitor: Monitor) -> None:
    seen: queue.Queue[tuple[str, str]] = queue.Queue()
    _sub = monitor.bus.session.liveliness().declare_subscriber(
        f"lfr/{ROBOT_ID}/alive/**",
        lambda s: seen.put((str(s.kind), str(s.key_expr))),
        history=True,
    )
    vision = identity_bus(stack, "vision")
    try:
        tokens = [
            vision.session.liveliness().declare_token(alive_key(name, ROBOT_ID))
            for name in ("motion", "vision")
        ]
        end = time.monotonic() + 3.0
        keys: set[str] = set()
        while time.monotonic() < end:
            try:
                keys.add(seen.get(timeout=0.1)[1])
            except queue.Empty:
                continue
    finally:
        del tokens
        vision.close()
    # Its own token arrives (so the check is live), and the running gateway's too.
    assert alive_key("vision", ROBOT_ID) in keys, keys
    assert alive_key("gateway", ROBOT_ID) in keys, keys
    assert alive_key("motion", ROBOT_ID) not in keys, keys


def test_router_accepts_legitimate_clients_after_the_rogues(stack: Stack) -> None:
    """Failed handshakes (zenoh#2685 throttles accepts after each) leave the router serving."""
    for _ in range(5):
        with pytest.raises(zenoh.ZError):
            zenoh.open(tls_config(stack.endpoint, stack.pki.good / "ca" / "ca.crt", None))
    bus = identity_bus(stack, "motion")
    try:
        assert bus.session.info.routers_zid()
    finally:
        bus.close()


def test_lan_port_is_published_on_loopback_unless_an_address_is_named(stack: Stack) -> None:
    """Started without LFR_ROUTER_LAN_BIND: both of the router's ports bind 127.0.0.1 only."""
    published = _published(stack.compose, "router")[f"{ROUTER_PORT}/tcp"]
    assert {b["HostIp"] for b in published} == {"127.0.0.1"}, published
    lan_port = int(stack.endpoint.rsplit(":", 1)[1])
    assert lan_port in {int(b["HostPort"]) for b in published}, published
    address = _non_loopback_address()
    if address is None:
        pytest.skip("this host has no non-loopback IPv4 address to try")
    with pytest.raises(OSError):
        socket.create_connection((address, lan_port), timeout=2).close()


def test_containers_read_their_own_0600_key(stack: Stack) -> None:
    """The key in each container: mode 0600, owned by the container user, who can read it."""
    show = (
        "import os; s = os.stat('/run/lfr/tls/key.pem');"
        " print(oct(s.st_mode & 0o777), s.st_uid, os.getuid(),"
        " b'PRIVATE KEY' in open('/run/lfr/tls/key.pem', 'rb').read())"
    )
    for service in CONTAINER_IDENTITIES:
        shown = stack.compose.exec(service, "python", "-c", show).stdout.split()
        assert shown == ["0o600", str(CONTAINER_UID), str(CONTAINER_UID), "True"], (service, shown)
        # And in use: the router's check handshakes with it, the others' with the router.
        assert stack.compose.state(service)["Health"]["Status"] == "healthy"  # type: ignore[index]


def test_sim_rehearsal_keeps_the_follower_device_off_the_network(stack: Stack) -> None:
    """Around TLS and the ACL: no container on the follower network opens the firmware port."""
    assert_devices_unreachable(stack.compose, "follower")


# --- the sim profile without the secure file ------------------------------------------------


def _non_loopback_address() -> str | None:
    """The host's address on its default route (no packet is sent by a UDP connect)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            sock.connect(("192.0.2.254", 9))
        except OSError:
            return None
        address = str(sock.getsockname()[0])
    return None if address.startswith("127.") else address


def _published(compose: Compose, service: str) -> dict[str, list[dict[str, str]]]:
    """The container's port bindings as Docker applied them."""
    bindings: dict[str, list[dict[str, str]]] = json.loads(
        subprocess.run(
            [
                "docker",
                "inspect",
                "-f",
                "{{json .NetworkSettings.Ports}}",
                compose.container_id(service),
            ],
            capture_output=True,
            text=True,
            check=True,
            timeout=30,
        ).stdout
    )
    return bindings


def test_plain_router_listens_on_loopback_only(compose: Compose) -> None:
    compose.up("router")
    published = _published(compose, "router")[f"{ROUTER_PORT}/tcp"]
    assert [b["HostIp"] for b in published] == ["127.0.0.1"], published
    port = int(published[0]["HostPort"])
    socket.create_connection(("127.0.0.1", port), timeout=2).close()
    address = _non_loopback_address()
    if address is None:
        pytest.skip("this host has no non-loopback IPv4 address to try")
    with pytest.raises(OSError):
        socket.create_connection((address, port), timeout=2).close()


def test_lfr_watch_joins_with_a_monitor_certificate(stack: Stack, tmp_path: Path) -> None:
    """The operator's view across hosts: ``lfr watch --zenoh-config`` with the monitor key."""
    client = tmp_path / "monitor-client.json5"
    monitor_dir = stack.pki.good / "monitor"
    client.write_text(CLIENT_FILE.read_text().replace("/run/lfr/tls/", f"{monitor_dir}/"))
    base = [sys.executable, "-m", "tools.cli", "watch", "sim/truth", "--count", "3"]
    bus_args = ["--mode", "client", "--connect", stack.endpoint, "--timeout", "20"]
    done = subprocess.run(
        [*base, *bus_args, "--zenoh-config", str(client)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO_ROOT,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert len(done.stdout.strip().splitlines()) == 3, done.stdout
    # Without the file it is a plain-TCP client of a TLS-only router: refused.
    plain = subprocess.run(
        [*base, *bus_args],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO_ROOT,
        check=False,
    )
    assert plain.returncode != 0 and not plain.stdout.strip(), plain.stdout
