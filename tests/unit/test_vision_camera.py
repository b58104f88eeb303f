"""vision's camera watch: states, the back-off, counters; the StepLength conversion."""

from __future__ import annotations

from schemas.messages import Header
from services import supervisor as sv
from services.vision.camera import CameraWatch, sim_params, step_message
from services.vision.sim_camera import SimCameraParams
from services.vision.step_length import StepLengthParams, StepMeasurement

S = 1_000_000_000


def watch() -> CameraWatch:
    return CameraWatch(sv.Backoff(0.5, 2.0), lost_after_reads=3)


def test_open_failures_back_off_and_say_when_the_retry_is() -> None:
    cam = watch()
    assert cam.should_open(0)
    details = [cam.open_failed(i * 10 * S, "open failed: busy")[1] for i in range(4)]
    assert details == [
        "open failed: busy; retry in 0.5 s",
        "open failed: busy; retry in 1 s",
        "open failed: busy; retry in 2 s",
        "open failed: busy; retry in 2 s",
    ]
    assert not cam.should_open(30 * S + 2 * S - 1) and cam.should_open(32 * S)


def test_a_silent_camera_faults_then_reconnects_and_a_frame_resets_the_back_off() -> None:
    cam = watch()
    assert cam.opened(0) == ("ok", "")
    assert cam.empty_read(1, False) is None and cam.empty_read(2, False) is None
    assert cam.empty_read(3, False) == ("fault", "no frame in 3 reads")
    assert cam.closed(3) == ("reconnecting", "camera lost; retry in 0.5 s")
    assert cam.counts["reconnects"] == 1 and cam.counts["empty_reads"] == 3
    cam.opened(S)
    for _ in range(3):
        cam.empty_read(S, False)
    assert cam.closed(S)[1].endswith("retry in 1 s")  # never delivered: the delay grows
    cam.opened(3 * S)
    cam.frame(3 * S)
    for _ in range(3):
        cam.empty_read(4 * S, False)
    assert cam.closed(4 * S)[1].endswith("retry in 0.5 s")  # a frame came: it started over


def test_an_ended_video_file_stops_for_good() -> None:
    cam = watch()
    cam.opened(0)
    assert cam.empty_read(1, True) == ("stopped", "end of video file")
    assert cam.ended and not cam.should_open(10 * S)


def test_counts_and_the_wire_message() -> None:
    cam = watch()
    cam.measured(True)
    cam.measured(False)
    assert (cam.counts["frames"], cam.counts["valid"], cam.counts["invalid"]) == (2, 1, 1)
    header = Header(stamp_ns=5, seq=1, source="vision")
    msg = step_message(StepMeasurement(1, None, ((3.0, 4.0),), False), header)
    assert msg.header == header and not msg.valid and msg.step_length_mm is None


def test_the_renderer_follows_the_calibration_unless_set_apart() -> None:
    steps = StepLengthParams(mm_per_px=0.7)
    assert sim_params(SimCameraParams(), steps).mm_per_px == 0.7
    assert sim_params(SimCameraParams(mm_per_px=0.9), steps).mm_per_px == 0.9
