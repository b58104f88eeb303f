"""leader_sensor service over loopback zenoh, talking to the simulated sensor via socket://."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml

from schemas.messages import DeviceStatus, ForceSample, ZeroRequest
from schemas.topics import FORCE, FORCE_STATUS, ZERO_FORCE
from services.leader_sensor.processing import ProcessingParams
from services.leader_sensor.service import NAME, LeaderSensorSettings, serve
from services.scenario import load_scenario
from services.sim_leptrino.sensor import SimSensor
from services.sim_leptrino.service import SimServer
from tests.helpers import free_tcp_port, running, wait_for

# Hands off for the zeroing window, then a steady push of 100 N forward and 20 N left.
SCENARIO = {
    "name": "push",
    "segments": [
        {
            "label": "rest",
            "duration_s": 0.4,
            "intention": "stop",
            "force_n": [0.0, 0.0, 0.0],
            "step_length_mm": 0.0,
        },
        {
            "label": "push",
            "duration_s": 60.0,
            "intention": "move",
            "force_n": [100.0, 20.0, 0.0],
            "step_length_mm": 300.0,
        },
    ],
}


@pytest.fixture
def sim(tmp_path: Path) -> Iterator[SimServer]:
    path = tmp_path / "push.yaml"
    path.write_text(yaml.safe_dump(SCENARIO))
    server = SimServer(SimSensor(load_scenario(path)))
    stop = threading.Event()
    thread = threading.Thread(target=server.serve, args=(stop,), daemon=True)
    thread.start()
    yield server
    stop.set()
    thread.join(5)


def settings_for(robot_id, zenoh_settings, port: str, **kw) -> LeaderSensorSettings:
    return LeaderSensorSettings(
        robot_id=robot_id,
        zenoh=zenoh_settings,
        port=port,
        status_period_s=0.2,
        backoff_initial_s=0.05,
        backoff_max_s=0.2,
        **kw,
    )


class Listener:
    def __init__(self, bus) -> None:
        self.forces = bus.subscribe(FORCE, capacity=100_000)
        self.status = bus.subscribe(FORCE_STATUS)
        self.got: list[ForceSample] = []
        self.states: list[DeviceStatus] = []

    def pump(self) -> None:
        self.got += [r.msg for r in self.forces.poll()]
        self.states += [r.msg for r in self.status.poll()]

    def wait_force(self, pred, timeout_s: float = 5.0) -> ForceSample:
        def check():
            self.pump()
            return next((m for m in reversed(self.got) if pred(m)), None)

        found: ForceSample = wait_for(check, timeout_s)
        return found

    def wait_state(self, state: str, timeout_s: float = 5.0) -> DeviceStatus:
        def check():
            self.pump()
            return next((s for s in reversed(self.states) if s.state == state), None)

        found: DeviceStatus = wait_for(check, timeout_s)
        return found


def test_forces_published_zeroed_at_sensor_rate(make_bus, robot_id, zenoh_settings, sim):
    listen = Listener(make_bus("listener"))
    settings = settings_for(robot_id, zenoh_settings, sim.url)
    with running(serve, settings, make_bus(NAME)):
        ok = listen.wait_state("ok")
        assert "FFS055YA501U6" in ok.detail
        listen.wait_force(lambda m: m.fx_n > 99.0)
        n0, t0 = len(listen.got), time.monotonic()
        time.sleep(1.0)
        listen.pump()
        rate_hz = (len(listen.got) - n0) / (time.monotonic() - t0)
    last = listen.got[-1]
    assert last.fx_n == pytest.approx(100.0, abs=0.2) and last.fy_n == pytest.approx(20.0, abs=0.2)
    assert last.mx_nm == pytest.approx(-0.1, abs=0.01)  # Mx = -h·Fy, h = 5 mm in the sim
    assert last.valid and not last.status.over_rated_load and last.header.source == NAME
    assert 1000 < rate_hz < 1400  # 1.2 kHz sensor rate
    seqs = [m.header.seq for m in listen.got]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # nothing lost on the bus


def test_decimation_by_mean(make_bus, robot_id, zenoh_settings, sim):
    listen = Listener(make_bus("listener"))
    proc = ProcessingParams(decimation=12, decimation_mode="mean")
    settings = settings_for(robot_id, zenoh_settings, sim.url, processing=proc)
    with running(serve, settings, make_bus(NAME)):
        listen.wait_force(lambda m: m.fx_n > 99.0)
        n0, t0 = len(listen.got), time.monotonic()
        time.sleep(1.0)
        listen.pump()
        rate_hz = (len(listen.got) - n0) / (time.monotonic() - t0)
    assert 80 < rate_hz < 120 and listen.got[-1].samples_averaged == 12


def test_zero_request_and_malformed_payloads(make_bus, robot_id, zenoh_settings, sim):
    listen = Listener(make_bus("listener"))
    operator = make_bus("operator")
    zero = operator.publisher(ZERO_FORCE)
    with running(serve, settings_for(robot_id, zenoh_settings, sim.url), make_bus(NAME)):
        listen.wait_force(lambda m: m.fx_n > 99.0)
        for payload in (b"{bad", b'{"header": 1}', b"\xff"):
            operator.put_raw(ZERO_FORCE.key(robot_id), payload, "application/json")
        zero.put(ZeroRequest(header=zero.header(), samples=50))
        zeroed = listen.wait_force(lambda m: abs(m.fx_n) < 1.0 and abs(m.fy_n) < 1.0)
        assert zeroed.valid  # forces kept flowing through the bad payloads and the re-zero

        def invalid_counted() -> bool:
            listen.pump()
            return listen.states[-1].counters.get("invalid_bus_messages") == 3

        wait_for(invalid_counted)
        assert listen.states[-1].counters["zero_requests"] == 1


def test_faults_counted_and_status_bits_carried(make_bus, robot_id, zenoh_settings, sim):
    listen = Listener(make_bus("listener"))
    with running(serve, settings_for(robot_id, zenoh_settings, sim.url), make_bus(NAME)):
        listen.wait_force(lambda m: m.fx_n > 99.0)
        sim.control("corrupt 5")
        sim.control("garbage 40")
        sim.control("overload on")
        listen.wait_force(lambda m: m.status.over_rated_load and m.valid)
        sim.control("sensor_error on")
        listen.wait_force(lambda m: m.status.sensor_error and not m.valid)

        def counted():
            listen.pump()
            c = listen.states[-1].counters if listen.states else {}
            return c.get("rejected_bcc") == 5 and c.get("garbage_bytes") == 40

        wait_for(counted)


def test_lost_port_stops_forces_then_recovers(make_bus, robot_id, zenoh_settings, sim):
    listen = Listener(make_bus("listener"))
    with running(serve, settings_for(robot_id, zenoh_settings, sim.url), make_bus(NAME)):
        listen.wait_force(lambda m: m.fx_n > 99.0)
        sim.control("disconnect")
        down = listen.wait_state("reconnecting")
        assert "PortLost" in down.detail or "Stalled" in down.detail
        listen.wait_force(lambda m: m.header.stamp_ns > down.header.stamp_ns and m.fx_n > 99.0)
        assert listen.states[-1].counters["reconnects"] >= 1


def test_reconnecting_leaves_within_50_ms_of_the_last_force_when_the_link_drops(
    make_bus, robot_id, zenoh_settings, sim
):
    """The status goes out when the fault is seen, not after the port is closed (closing a
    socket:// port sleeps 0.3 s in pyserial)."""
    listen = Listener(make_bus("listener"))
    with running(serve, settings_for(robot_id, zenoh_settings, sim.url), make_bus(NAME)):
        listen.wait_force(lambda m: m.fx_n > 99.0)
        sim.control("disconnect")
        down = listen.wait_state("reconnecting")
    before = [m.header.stamp_ns for m in listen.got if m.header.stamp_ns <= down.header.stamp_ns]
    gap_ms = (down.header.stamp_ns - max(before)) / 1e6
    print(f"reconnecting stamped {gap_ms:.1f} ms after the last force ({down.detail})")
    assert "PortLost" in down.detail
    assert 0 <= gap_ms <= 50.0
    assert down.counters["reconnects"] == 1


def test_missing_device_publishes_reconnecting_and_no_forces(make_bus, robot_id, zenoh_settings):
    listen = Listener(make_bus("listener"))
    url = f"socket://127.0.0.1:{free_tcp_port()}"
    with running(serve, settings_for(robot_id, zenoh_settings, url), make_bus(NAME)):
        listen.wait_state("reconnecting")
        time.sleep(0.3)
    listen.wait_state("stopped")
    assert listen.got == []
    assert any(s.counters.get("reconnects", 0) >= 2 for s in listen.states)
