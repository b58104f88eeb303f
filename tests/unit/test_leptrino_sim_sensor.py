"""The simulated Leptrino device model: command answers, pacing, scenario playback, faults."""

from __future__ import annotations

import json

import pytest

from services.leader_sensor import leptrino as lp
from services.scenario import Scenario
from services.sim_leptrino.control import reply_line
from services.sim_leptrino.sensor import ControlError, SimSensor, SimSensorParams, align_to_start

MS = 1_000_000


def scenario(noise: dict[str, float] | None = None) -> Scenario:
    return Scenario.model_validate(
        {
            "name": "ramp",
            "segments": [
                {
                    "label": "ramp",
                    "duration_s": 1.0,
                    "intention": "move",
                    "force_n": [0.0, 0.0, 0.0],
                    "force_end_n": [600.0, 0.0, -100.0],
                    "step_length_mm": 0.0,
                }
            ],
            "noise": noise or {},
        }
    )


def replies(wire: bytes) -> list[lp.Reply | lp.Nak]:
    out: list[lp.Reply | lp.Nak] = []
    for f in lp.FrameDecoder().feed(wire):
        out.append(f if isinstance(f, lp.Nak) else lp.parse_reply(f.body))
    return out


def data_frames(dec: lp.FrameDecoder, wire: bytes) -> list[lp.DataFrame | None]:
    return [lp.parse_data_body(f.body) for f in dec.feed(wire) if isinstance(f, lp.Message)]


def started(device: SimSensor) -> SimSensor:
    assert replies(device.receive(lp.request(lp.Command.START), 0)) == [lp.Ack(0x32)]
    return device


def test_answers_queries_and_refuses_them_while_streaming() -> None:
    dev = SimSensor(scenario())
    out = replies(
        dev.receive(
            lp.request(lp.Command.PRODUCT_INFO)
            + lp.request(lp.Command.RATED_VALUES)
            + lp.request(lp.Command.READ_FILTER)
            + lp.set_filter_request(1)
            + lp.encode_message(0x99),
            0,
        )
    )
    assert out[0] == lp.ProductInfo("FFS055YA501U6", "SIM00001", "1.31", "1200")
    assert out[1] == lp.RatedValues((500.0,) * 3, (4.0,) * 3)
    assert out[2:] == [lp.FilterSetting(2), lp.Ack(0xA6), lp.ErrorReply(0x99, 2)]
    started(dev)
    assert replies(dev.receive(lp.request(lp.Command.RATED_VALUES), 0)) == [
        lp.ErrorReply(0x2B, lp.Result.BAD_STATE)
    ]


def test_bad_bcc_command_gets_nak_and_wrong_length_gets_result_01() -> None:
    dev = SimSensor(scenario())
    bad = bytearray(lp.request(lp.Command.START))
    bad[-1] ^= 0xFF
    assert replies(dev.receive(bytes(bad), 0)) == [lp.Nak()]
    assert not dev.streaming
    assert replies(dev.receive(lp.encode_message(0x2A, 0, b"\x00"), 0)) == [
        lp.ErrorReply(0x2A, lp.Result.BAD_LENGTH)
    ]


def test_paces_frames_at_rate_in_batches() -> None:
    dev = started(SimSensor(scenario()))
    assert dev.stream(0) == b""
    batch = dev.stream(10 * MS)
    assert len(lp.FrameDecoder().feed(batch)) == 12  # 10 ms at 1.2 kHz
    total = 12 + len(lp.FrameDecoder().feed(dev.stream(1000 * MS)))
    assert total == 1200 == dev.stats.frames_sent


def test_plays_scenario_force_through_rated_values() -> None:
    dev = started(SimSensor(scenario(), SimSensorParams(grip_height_m=0.0)))
    frames = data_frames(lp.FrameDecoder(), dev.stream(1000 * MS))
    mid = frames[600]
    assert mid is not None
    # t = 0.5 s: Fx = 300 N → 6000 counts, Fz = -50 N → -1000 counts.
    assert mid.counts == (6000, 0, -1000, 0, 0, 0) and not mid.status.over_rated
    last = frames[-1]
    assert last is not None and last.status.over_rated  # ramp ends at 600 N > 500 N rated


def test_noise_is_seeded_and_reproducible() -> None:
    noisy = scenario({"force_n": 2.0, "tremor_n": 1.0})
    a = started(SimSensor(noisy)).stream(100 * MS)
    b = started(SimSensor(noisy)).stream(100 * MS)
    c = started(SimSensor(noisy, SimSensorParams(seed=1))).stream(100 * MS)
    assert a == b and a != c


def test_corrupt_and_drop_faults_are_rejected_downstream_and_counted() -> None:
    dev = started(SimSensor(scenario()))
    dev.control("corrupt 3")
    dev.control("drop 2")
    dec = lp.FrameDecoder()
    frames = dec.feed(dev.stream(100 * MS))
    assert dev.stats.frames_corrupted == 3 and dev.stats.frames_dropped == 2
    assert len(frames) == dev.stats.frames_sent == 120 - 5
    assert dec.stats.bad_bcc == 3


def test_freeze_overload_sensor_error_and_garbage() -> None:
    dev = started(SimSensor(scenario()))
    dev.stream(100 * MS)
    report = dev.control("freeze on")
    assert report["faults"]["freeze"] is True  # type: ignore[index]
    dev.control("overload on")
    dev.control("sensor_error on")
    dev.control("garbage 50")
    dec = lp.FrameDecoder()
    frames = data_frames(dec, dev.stream(200 * MS))
    assert dec.stats.garbage_bytes == 50 and len(frames) == 120
    assert len({f.counts for f in frames if f is not None}) == 1
    assert all(f is not None and f.status.over_rated and f.status.sensor_error for f in frames)


def test_bad_control_commands_raise() -> None:
    dev = SimSensor(scenario())
    for line in ("", "explode", "corrupt x", "freeze maybe", "stats now"):
        with pytest.raises(ControlError):
            dev.control(line)


def test_hands_off_the_grip_after_each_start() -> None:
    """For hands_off_after_start_s after a START the force is zero; then the scenario's."""
    params = SimSensorParams(grip_height_m=0.0, hands_off_after_start_s=0.25)
    dev = started(SimSensor(scenario(), params))
    dec = lp.FrameDecoder()
    frames = data_frames(dec, dev.stream(500 * MS))
    held = [f for f in frames[:300] if f is not None]
    assert len(held) == 300 and all(f.counts[0] == 0 for f in held)
    assert frames[420] is not None and frames[420].counts[0] == 4200  # t = 0.35 s: 210 N
    dev.receive(lp.request(lp.Command.STOP), 500 * MS)
    dev.receive(lp.request(lp.Command.START), 600 * MS)  # a reconnected host zeroes again
    again = data_frames(dec, dev.stream(700 * MS))
    assert again and all(f is not None and f.counts[0] == 0 for f in again[:100])


def test_align_to_start_plays_the_shared_moment_or_holds_off_the_grip() -> None:
    dev = SimSensor(scenario())
    assert align_to_start(dev, start_ns=1_000 * MS, wall_ns=1_250 * MS) == pytest.approx(0.25)
    assert dev.t_offset_s == pytest.approx(0.25)
    early = SimSensor(scenario())  # the scenario starts 2 s from now and does not loop
    assert align_to_start(early, start_ns=3_000 * MS, wall_ns=1_000 * MS) == pytest.approx(-2.0)
    assert early.t_offset_s == 0.0
    assert early.scenario.segments[0].label == "not_gripped"
    assert early.scenario.segments[0].duration_s == pytest.approx(2.0)


def test_control_reply_lines_are_json_with_ok() -> None:
    dev = SimSensor(scenario())
    good = json.loads(reply_line(dev.control, b"corrupt 3"))
    assert good["ok"] is True and "frames_sent" in good
    bad = json.loads(reply_line(dev.control, b"explode"))
    assert bad["ok"] is False and bad["error"]
