"""The real driver against the simulated sensor over ``socket://`` (pyserial), no bus."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

import pytest

from services.leader_sensor import leptrino as lp
from services.leader_sensor.driver import LeptrinoDriver, PortLost, open_port
from services.scenario import Scenario
from services.sim_leptrino.control import control_command
from services.sim_leptrino.sensor import SimSensor
from services.sim_leptrino.service import SimServer

SCENARIO = Scenario.model_validate(
    {
        "name": "hold",
        "segments": [
            {
                "label": "push",
                "duration_s": 10.0,
                "intention": "move",
                "force_n": [50.0, 0.0, -10.0],
                "step_length_mm": 0.0,
            },
        ],
    }
)


@contextmanager
def sim_server() -> Iterator[SimServer]:
    server = SimServer(SimSensor(SCENARIO))
    stop = threading.Event()
    thread = threading.Thread(target=server.serve, args=(stop,), daemon=True)
    thread.start()
    try:
        yield server
    finally:
        stop.set()
        thread.join(5)


def read_for(driver: LeptrinoDriver, seconds: float) -> list[lp.DataFrame]:
    frames: list[lp.DataFrame] = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        frames += [f.frame for f in driver.read()]
    return frames


def stop_and_drain(driver: LeptrinoDriver) -> list[lp.DataFrame]:
    """Send STOP and collect the frames still in flight."""
    driver.session.stop()
    driver.port.write(driver.session.data_to_send())
    return read_for(driver, 0.1)


def test_driver_starts_and_receives_every_frame_sent() -> None:
    with sim_server() as server:
        driver = LeptrinoDriver(open_port(server.url, 0.005))
        info, rated = driver.start(5.0)
        assert info.model == "FFS055YA501U6" and info.output_rate_hz == 1200.0
        frames = read_for(driver, 0.5)
        frames += stop_and_drain(driver)
        sent = server.device.stats.frames_sent
        driver.port.close()
    assert len(frames) == sent and 500 <= sent <= 700  # 0.5 s at 1.2 kHz plus start-up
    fx = lp.counts_to_si(frames[-1].counts, rated)[0]
    assert fx == pytest.approx(50.0, abs=0.1)
    assert driver.session.decoder.stats.rejected == 0


def test_injected_corruption_is_rejected_and_stream_continues() -> None:
    with sim_server() as server:
        driver = LeptrinoDriver(open_port(server.url, 0.005))
        driver.start(5.0)
        reply = control_command("127.0.0.1", server.control_port, "corrupt 7")
        assert reply["ok"] is True
        bad = control_command("127.0.0.1", server.control_port, "explode")
        assert bad["ok"] is False and "explode" in str(bad["error"])
        read_for(driver, 0.2)
        stop_and_drain(driver)
        driver.port.close()
    stats = driver.session.decoder.stats
    assert stats.bad_bcc == 7 and server.device.stats.frames_corrupted == 7
    assert driver.session.stats.data_frames == server.device.stats.frames_sent


def test_disconnect_surfaces_as_port_lost() -> None:
    with sim_server() as server:
        driver = LeptrinoDriver(open_port(server.url, 0.005))
        driver.start(5.0)
        server.control("disconnect")
        with pytest.raises(PortLost):
            read_for(driver, 1.0)
        driver.port.close()


def test_unreachable_port_raises_port_lost() -> None:
    with pytest.raises(PortLost):
        open_port("socket://127.0.0.1:1", 0.005)
    with pytest.raises(PortLost):
        open_port("/dev/does-not-exist-leptrino", 0.005)
