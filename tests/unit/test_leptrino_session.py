"""Start-up state machine against the simulated sensor core, on a virtual clock (no I/O)."""

from __future__ import annotations

import pytest

from services.leader_sensor import leptrino as lp
from services.leader_sensor.session import (
    Phase,
    SensorSession,
    SessionParams,
    StartupFailed,
    StreamStalled,
)
from services.scenario import Scenario
from services.sim_leptrino.sensor import SimSensor

MS = 1_000_000

SCENARIO = Scenario.model_validate(
    {
        "name": "push",
        "segments": [
            {
                "label": "push",
                "duration_s": 1.0,
                "intention": "move",
                "force_n": [100.0, -20.0, 0.0],
                "step_length_mm": 0.0,
            }
        ],
    }
)


class Link:
    """Session and simulated sensor joined by a perfect wire, 1 ms per step."""

    def __init__(self, session: SensorSession, device: SimSensor) -> None:
        self.session, self.device, self.now = session, device, 0
        self.frames: list[lp.DataFrame] = []
        self.sent: list[bytes] = []

    def step(self, extra_rx: bytes = b"") -> None:
        self.now += MS
        tx = self.session.data_to_send()
        if tx:
            self.sent.append(tx)
        rx = self.device.receive(tx, self.now) + self.device.stream(self.now) + extra_rx
        self.frames += self.session.receive(rx, self.now)
        self.session.poll(self.now)

    def run_until(self, phase: Phase, max_steps: int = 5000) -> None:
        if self.session.phase == Phase.IDLE:
            self.session.begin(self.now)
        for _ in range(max_steps):
            if self.session.phase == phase:
                return
            self.step()
        raise AssertionError(f"stuck in {self.session.phase}")

    def run_until_streaming(self) -> None:
        self.run_until(Phase.STREAMING)


def test_startup_sequence_reads_info_and_rated_values_then_streams() -> None:
    link = Link(SensorSession(), SimSensor(SCENARIO))
    link.run_until_streaming()
    cmds = [lp.FrameDecoder().feed(tx)[0] for tx in link.sent]
    order = [f.body[2] for f in cmds if isinstance(f, lp.Message)]
    assert order == [0x33, 0x2A, 0x2B, 0x32]
    assert link.session.product_info == lp.ProductInfo("FFS055YA501U6", "SIM00001", "1.31", "1200")
    assert link.session.rated_values == lp.RatedValues((500.0,) * 3, (4.0,) * 3)
    for _ in range(100):
        link.step()
    # 100 ms at 1.2 kHz: 120 frames, give or take the one in flight.
    assert 119 <= len(link.frames) <= 121
    si = lp.counts_to_si(link.frames[-1].counts, link.session.rated_values)
    assert si[0] == pytest.approx(100.0, abs=0.1) and si[1] == pytest.approx(-20.0, abs=0.1)
    assert si[3] == pytest.approx(0.1, abs=1e-3)  # Mx = -h·Fy with h = 5 mm


def test_stale_stream_is_drained_before_queries() -> None:
    device = SimSensor(SCENARIO)
    device.receive(lp.request(lp.Command.START), 0)  # left streaming by an earlier run
    session = SensorSession()
    link = Link(session, device)
    link.now = 50 * MS
    link.run_until_streaming()
    assert session.stats.drained_bytes > 0
    assert session.product_info is not None and session.stats.ignored_frames == 0


def test_nak_and_bad_state_are_retried() -> None:
    device = SimSensor(SCENARIO)
    link = Link(SensorSession(), device)
    link.run_until(Phase.PRODUCT_INFO)
    device.faults.nak = 1  # the product-info request is NAK-ed once → resent at once
    link.run_until(Phase.RATED_VALUES)
    device.faults.bad_state = 1  # the rated-values request meets result 04 → resent later
    link.run_until_streaming()
    s = link.session.stats
    assert s.naks == 1 and s.bad_state == 1 and s.resends == 2
    assert link.session.rated_values is not None


def test_fatal_result_code_fails_startup() -> None:
    session = SensorSession()
    session.begin(0)
    session.poll(100 * MS)  # drain over: product info requested
    assert session.phase == Phase.PRODUCT_INFO
    with pytest.raises(StartupFailed, match="0x02"):
        session.receive(lp.encode_ack(0x2A, lp.Result.UNDEFINED_COMMAND), 101 * MS)


def test_silent_sensor_fails_after_max_attempts() -> None:
    session = SensorSession(SessionParams(max_attempts=3, reply_timeout_s=0.1))
    session.begin(0)
    t = 0
    with pytest.raises(StartupFailed, match="product_info"):
        for _ in range(100):
            t += 60 * MS
            session.poll(t)
    assert session.stats.resends == 2


def test_stall_while_streaming_raises() -> None:
    device = SimSensor(SCENARIO)
    link = Link(SensorSession(SessionParams(stall_timeout_s=0.05)), device)
    link.run_until_streaming()
    device.streaming = False  # sensor goes quiet (unplugged, crashed)
    with pytest.raises(StreamStalled):
        for _ in range(100):
            link.step()


def test_zero_rated_values_rejected() -> None:
    session = SensorSession()
    session.begin(0)
    session.poll(100 * MS)
    session.receive(lp.encode_product_info(lp.ProductInfo("m", "s", "f")), 101 * MS)
    assert session.phase == Phase.RATED_VALUES
    bad = lp.RatedValues((500.0, 0.0, 500.0), (4.0, 4.0, 4.0))
    with pytest.raises(StartupFailed, match="not positive"):
        session.receive(lp.encode_rated_values(bad), 102 * MS)


def test_unrelated_replies_are_ignored_not_taken_as_answers() -> None:
    session = SensorSession()
    session.begin(0)
    session.poll(100 * MS)
    session.receive(lp.encode_rated_values(lp.RatedValues((1.0,) * 3, (1.0,) * 3)), 101 * MS)
    session.receive(lp.encode_data_frame((1, 2, 3, 4, 5, 6)), 101 * MS)
    assert session.phase == Phase.PRODUCT_INFO and session.stats.ignored_frames == 2
