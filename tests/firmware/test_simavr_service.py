"""sim_follower with ``firmware: simavr`` behind its TCP port, without a gateway: READY on
every connection (a port open resets the Mega), and a host flooding the port faster than the
line can carry neither stalls the service nor gets past the firmware's receiver."""

from __future__ import annotations

import contextlib
import socket
import time
from pathlib import Path

import pytest

from schemas.topics import SIM_TRUTH
from services.common.bus import Bus
from services.common.settings import ZenohSettings
from services.gateway import protocol as pr
from services.sim_follower.service import SimFollowerSettings, serve
from tests.firmware.simavr_helpers import HARNESS, build_firmware, build_harness
from tests.helpers import free_tcp_port, peer_settings, running, wait_for, write_open_world


@pytest.fixture(scope="module")
def elf() -> Path:
    build_harness()
    return build_firmware()


def connect(port: int) -> tuple[socket.socket, pr.Decoder, list[pr.Decoded]]:
    sock = wait_for(lambda: _try(port), timeout_s=10.0)
    sock.settimeout(0.05)
    return sock, pr.Decoder(), []


def _try(port: int) -> socket.socket | None:
    try:
        return socket.create_connection(("127.0.0.1", port), timeout=1.0)
    except OSError:
        return None


def pump(sock: socket.socket, dec: pr.Decoder, out: list[pr.Decoded], seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        with contextlib.suppress(TimeoutError):
            out.extend(dec.feed(sock.recv(65536)))


def test_ready_per_connection_and_a_flood_is_dropped_not_obeyed(elf: Path, tmp_path: Path) -> None:
    scenario = write_open_world(tmp_path)
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    hub = Bus.open(ZenohSettings(mode="peer", connect=(), listen=(endpoint,)), source="hub")
    zs = peer_settings(endpoint)
    robot = f"f{time.monotonic_ns() % 10**8}"
    port = free_tcp_port()
    s = SimFollowerSettings(
        robot_id=robot,
        zenoh=zs,
        scenario=str(scenario),
        port=port,
        truth_hz=100.0,
        firmware="simavr",
        simavr={"elf": str(elf), "harness": str(HARNESS)},
    )
    listener = Bus.open(zs, robot, source="listener")
    truth = listener.subscribe(SIM_TRUTH, capacity=10_000)
    try:
        with running(serve, s, Bus.open(zs, robot, source="sim_follower")):
            for _ in range(2):  # every connection is a reset: READY (seq 0) each time
                sock, dec, frames = connect(port)
                pump(sock, dec, frames, 0.8)
                sock.close()
                assert isinstance(frames[0].frame, pr.ReadyFrame) and frames[0].seq == 0
            sock, dec, frames = connect(port)
            pump(sock, dec, frames, 0.5)
            truth.poll()
            t0 = time.monotonic()
            noise = bytes((i * 37 + 11) % 255 + 1 for i in range(65536))  # no delimiter
            sock.setblocking(False)
            sent = 0
            while time.monotonic() - t0 < 2.0:  # as fast as TCP takes it
                try:
                    sent += sock.send(noise)
                except BlockingIOError:
                    time.sleep(0.001)
            flood_truth = [r.msg for r in truth.poll()]
            during = len(flood_truth)
            sock.settimeout(10.0)  # TCP still holds megabytes of the flood: wait for room
            # Then a valid stream: once the flood has drained out of the bridge's buffer (what
            # overflowed it was lost), the receiver is back and the wheels turn.
            seq, moving = 0, None
            end = time.monotonic() + 15.0
            while moving is None and time.monotonic() < end:
                sock.sendall(b"\x00" + pr.encode(pr.MotionFrame(150.0, 150.0, 0, 0), seq))
                seq += 1
                sock.settimeout(0.02)
                pump(sock, dec, frames, 0.02)
                sock.settimeout(10.0)
                r = truth.latest()
                moving = r if r is not None and r.msg.left_wheel_mps > 0.1 else None
            back_s = time.monotonic() - t0 - 2.0
            sock.close()
    finally:
        listener.close()
        hub.close()
    print(
        f"\nflood: {sent} bytes in 2 s into the port; {during} sim/truth samples meanwhile;"
        f" wheels driven {back_s:.1f} s after it ended"
    )
    assert moving is not None
    assert sent > 200_000  # far beyond the 23 kB the line carries in 2 s
    assert during >= 100  # the service kept publishing (100 Hz) through the flood
    assert moving.msg.commands_received >= 1
    assert all(t.left_wheel_mps == 0.0 and t.commands_received == 0 for t in flood_truth)
