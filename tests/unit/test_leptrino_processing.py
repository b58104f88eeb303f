"""Host-side zeroing and decimation of Leptrino samples."""

from __future__ import annotations

import pytest

from services.leader_sensor import leptrino as lp
from services.leader_sensor.processing import (
    BadParameter,
    Decimator,
    Pipeline,
    ProcessingParams,
    Sample,
    Zeroer,
)


def six(x: float) -> lp.Six:
    return (x, 2 * x, 3 * x, x / 10, x / 20, x / 30)


def test_zeroer_withholds_output_until_offset_then_subtracts_mean() -> None:
    z = Zeroer(samples=4)
    outs = [z.push(six(v), 0) for v in (1.0, 2.0, 3.0, 6.0)]
    assert outs[:3] == [None, None, None]
    assert z.offset == pytest.approx(six(3.0))
    assert outs[3] == pytest.approx(six(3.0))  # 6 - mean(1,2,3,6)
    assert z.push(six(3.0), 0) == pytest.approx(six(0.0))
    assert not z.collecting


def test_zeroer_skips_samples_with_status_bits() -> None:
    z = Zeroer(samples=2)
    z.push(six(100.0), lp.STATUS_OVER_RATED)
    z.push(six(50.0), lp.STATUS_SENSOR_ERROR)
    assert z.offset is None
    z.push(six(1.0), 0)
    z.push(six(3.0), lp.SensorStatus(0x20).raw)  # external-input bit does not exclude
    assert z.offset == pytest.approx(six(2.0))


def test_rezero_keeps_old_offset_until_new_one_is_complete() -> None:
    z = Zeroer(samples=2)
    z.push(six(1.0), 0)
    z.push(six(1.0), 0)
    z.request()
    assert z.collecting
    assert z.push(six(5.0), 0) == pytest.approx(six(4.0))  # still the old offset
    assert z.push(six(5.0), 0) == pytest.approx(six(0.0))  # new offset 5 in effect
    assert z.offset == pytest.approx(six(5.0))
    z.request(samples=3)
    for _ in range(2):
        z.push(six(8.0), 0)
    assert z.offset == pytest.approx(six(5.0))
    z.push(six(8.0), 0)
    assert z.offset == pytest.approx(six(8.0))
    with pytest.raises(BadParameter):
        z.request(samples=0)


def _samples(n: int, status_at: int | None = None) -> list[Sample]:
    return [
        Sample(1000 * k, k, six(float(k)), lp.STATUS_OVER_RATED if k == status_at else 0)
        for k in range(n)
    ]


def test_decimate_pick_emits_every_kth_with_or_of_status() -> None:
    d = Decimator(3, "pick")
    outs = [o for s in _samples(9, status_at=4) if (o := d.push(s)) is not None]
    assert [o.seq for o in outs] == [2, 5, 8]
    assert [o.values for o in outs] == [six(2.0), six(5.0), six(8.0)]
    assert [o.status for o in outs] == [0, lp.STATUS_OVER_RATED, 0]
    assert [o.stamp_ns for o in outs] == [2000, 5000, 8000]


def test_decimate_mean_averages_window() -> None:
    d = Decimator(4, "mean")
    outs = [o for s in _samples(8) if (o := d.push(s)) is not None]
    assert [o.values for o in outs] == [pytest.approx(six(1.5)), pytest.approx(six(5.5))]


def test_factor_one_is_identity() -> None:
    d = Decimator(1, "mean")
    s = _samples(3)
    assert [d.push(x) for x in s] == s


def test_bad_parameters_rejected() -> None:
    with pytest.raises(BadParameter):
        Zeroer(0)
    with pytest.raises(BadParameter):
        Decimator(0)
    with pytest.raises(ValueError):
        ProcessingParams(decimation=0)


def test_pipeline_zeroes_then_decimates() -> None:
    p = Pipeline(ProcessingParams(zero_samples=2, decimation=2, decimation_mode="mean"))
    raw = [Sample(k, k, six(v), 0) for k, v in enumerate([10.0, 10.0, 11.0, 13.0, 10.0, 10.0])]
    outs = [o for s in raw if (o := p.push(s)) is not None]
    # Offset 10 after two samples; zeroed stream 0(seq1),1,3,0,0 → windows (0,1),(3,0) → 0.5,1.5
    assert [o.seq for o in outs] == [2, 4]
    assert [o.values for o in outs] == [pytest.approx(six(0.5)), pytest.approx(six(1.5))]


def test_restored_offset_applies_at_once() -> None:
    z = Zeroer(samples=100)
    z.restore(six(2.0))
    assert not z.collecting
    assert z.push(six(3.0), 0) == pytest.approx(six(1.0))
