"""leader_sensor's capture core: the ForceSample conversion, counters, the kept zero offset."""

from __future__ import annotations

import pytest

from schemas.messages import Header
from services.leader_sensor import leptrino as lp
from services.leader_sensor.capture import Capture, force_sample, link_counts
from services.leader_sensor.processing import ProcessingParams, Sample
from services.leader_sensor.session import SensorSession

RATED = lp.RatedValues((500.0, 500.0, 500.0), (4.0, 4.0, 4.0))
HEADER = Header(stamp_ns=123, seq=7, source="leader_sensor")


def frame(fx_counts: int, status: int = 0) -> lp.DataFrame:
    return lp.DataFrame((fx_counts, 0, 0, 0, 0, 0), lp.SensorStatus(status))


def test_force_sample_carries_the_header_values_and_status() -> None:
    s = Sample(5, 1, (1.0, 2.0, 3.0, 0.1, 0.2, 0.3), lp.STATUS_OVER_RATED)
    msg = force_sample(HEADER, s, 12)
    assert msg.header == HEADER and (msg.fx_n, msg.mz_nm) == (1.0, 0.3)
    assert msg.status.over_rated_load and msg.valid and msg.samples_averaged == 12
    faulty = force_sample(HEADER, Sample(5, 1, (0.0,) * 6, lp.STATUS_SENSOR_ERROR), 1)
    assert faulty.status.sensor_error and not faulty.valid


def test_same_sensor_keeps_its_zero_a_different_one_zeroes_afresh() -> None:
    cap = Capture(ProcessingParams(zero_samples=2, decimation=1))
    pipe = cap.pipeline("SN1")
    outs = [cap.frame(pipe, i, frame(1000), RATED) for i in range(3)]
    assert outs[0] is None and outs[2] is not None  # zeroing over the first two frames
    assert outs[2].values[0] == pytest.approx(0.0)
    cap.keep_zero("SN1", pipe)
    again = cap.pipeline("SN1")
    out = cap.frame(again, 10, frame(2000), RATED)
    assert out is not None and out.values[0] == pytest.approx(50.0)  # 1000 counts = 50 N
    assert cap.frame(cap.pipeline("SN2"), 11, frame(2000), RATED) is None  # zeroing anew
    assert cap.counters["frames"] == 5 and cap.counters["published"] == 3


def test_link_counters_add_up_over_connections() -> None:
    cap = Capture()
    first = SensorSession()
    first.stats.naks = 2
    assert cap.merged(first)["naks"] == 2
    cap.connection_closed(first)
    second = SensorSession()
    second.stats.naks = 3
    assert cap.merged(second)["naks"] == 5 and cap.merged(None)["naks"] == 2
    assert set(link_counts(second)) <= set(cap.merged(second))


def test_zero_requests_are_counted_and_start_a_new_mean() -> None:
    cap = Capture(ProcessingParams(zero_samples=1, decimation=1))
    pipe = cap.pipeline("SN1")
    cap.zero_request(pipe, 3)
    assert cap.counters["zero_requests"] == 1 and pipe.zeroer.collecting
