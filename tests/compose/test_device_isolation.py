"""The simulated devices' sockets under compose: only the driver of each can reach them.

A simulator's TCP port stands for a serial line: whoever opens sim_follower's port 5770 talks
to the follower's firmware around the bus and its ACL, and sim_leptrino's ports (5760 data,
5761 fault control) feed the leader side forces. compose.yaml binds them to 127.0.0.1 and
runs each driver in its simulator's network namespace (``network_mode: service:...``), so the
driver reaches its device on loopback and nothing else on the network reaches it at all.

The test starts the sim profile, waits for the wheels to turn (sim/truth, as
test_sim_pipeline.py), then starts throwaway containers from the lfr image on the follower
and on the leader network. Each must be refused on the device ports while it does reach the
router on the same network (so the probe itself is on the network and working), and the
wheels must still turn afterwards: the drivers kept their devices.
"""

from __future__ import annotations

import json
import subprocess
import time
from collections.abc import Iterator

import pytest

from schemas.messages import SimTruth
from schemas.topics import SIM_TRUTH
from services.common.bus import Bus, Inbox
from services.common.settings import ZenohSettings
from tests.compose.conftest import Compose

ROBOT = "r1"
MOVING_MPS = 0.02  # |left| + |right| above this is "turning" (test_sim_pipeline.py)
ROUTER = ("router", 7447)
# What each network may not reach: the simulators' device ports, by service name.
DEVICE_PORTS = {
    "follower": [("sim_follower", 5770)],
    "leader": [("sim_leptrino", 5760), ("sim_leptrino", 5761)],
}

# Runs in the throwaway container: one connect per target, the outcome by name.
PROBE = """
import json, socket, sys
out = {}
for target in sys.argv[1:]:
    host, port = target.rsplit(":", 1)
    try:
        socket.create_connection((host, int(port)), timeout=3).close()
        out[target] = "open"
    except ConnectionRefusedError:
        out[target] = "refused"
    except socket.timeout:
        out[target] = "timeout"
    except OSError as exc:
        out[target] = f"error: {exc}"
print(json.dumps(out))
"""


def probe(compose: Compose, network: str, targets: list[tuple[str, int]]) -> dict[str, str]:
    """Connect to each ``(host, port)`` from a new container on ``<project>_<network>``."""
    image = compose.env.get("LFR_IMAGE", "lfr:dev")
    done = subprocess.run(
        [
            "docker",
            "run",
            "--rm",
            "--network",
            f"{compose.project}_{network}",
            image,
            "python",
            "-c",
            PROBE,
            *(f"{host}:{port}" for host, port in targets),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, f"probe on {network} failed: {done.stderr}"
    result: dict[str, str] = json.loads(done.stdout)
    return result


def assert_devices_unreachable(compose: Compose, network: str) -> None:
    devices = DEVICE_PORTS[network]
    seen = probe(compose, network, [ROUTER, *devices])
    # The probe is on the network: it reaches the router there (its bus port).
    assert seen[f"{ROUTER[0]}:{ROUTER[1]}"] == "open", seen
    reached = {t: r for t, r in seen.items() if t != f"{ROUTER[0]}:{ROUTER[1]}" and r == "open"}
    assert not reached, f"a container on the {network} network opened a device port: {seen}"
    # Refused, not timed out or unresolved: the simulator's address answers, the port is shut.
    assert all(r == "refused" for r in seen.values() if r != "open"), seen


@pytest.fixture(scope="module")
def stack(compose_project: Compose) -> Iterator[Compose]:
    try:
        compose_project.up(profiles=["sim"], timeout_s=120)
        yield compose_project
    finally:
        compose_project.down()
        compose_project.profiles.clear()


@pytest.fixture(scope="module")
def truth(stack: Compose) -> Iterator[tuple[Bus, Inbox[SimTruth]]]:
    endpoint = f"tcp/127.0.0.1:{stack.port('router', 7447)}"
    bus = Bus.open(ZenohSettings(mode="client", connect=(endpoint,)), ROBOT, "compose-isolation")
    try:
        yield bus, bus.subscribe(SIM_TRUTH, capacity=100_000)
    finally:
        bus.close()


def wait_until_moving(truth: tuple[Bus, Inbox[SimTruth]], timeout_s: float = 60.0) -> None:
    bus, inbox = truth
    inbox.poll()  # only samples from now on count
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        bus.wait(0.1)
        if any(
            abs(r.msg.left_wheel_mps) + abs(r.msg.right_wheel_mps) > MOVING_MPS
            for r in inbox.poll()
        ):
            return
    raise AssertionError(f"the simulated follower did not move within {timeout_s} s")


@pytest.mark.parametrize("network", ["follower", "leader"])
def test_no_other_container_reaches_the_simulated_devices(
    stack: Compose, truth: tuple[Bus, Inbox[SimTruth]], network: str
) -> None:
    wait_until_moving(truth)
    assert_devices_unreachable(stack, network)
    # The drivers still hold their devices: the pipeline drives the wheels after the probes.
    wait_until_moving(truth)


def test_drivers_share_their_simulators_network(stack: Compose) -> None:
    """The layout the isolation rests on, as Docker runs it (not only as compose.yaml says)."""
    for driver, device in (("gateway", "sim_follower"), ("leader_sensor", "sim_leptrino")):
        done = subprocess.run(
            ["docker", "inspect", "-f", "{{.HostConfig.NetworkMode}}", stack.container_id(driver)],
            capture_output=True,
            text=True,
            timeout=30,
            check=True,
        )
        assert done.stdout.strip() == f"container:{stack.container_id(device)}", done.stdout
