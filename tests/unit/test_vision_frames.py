"""Frame sources: spec parsing, video files, and the simulated camera's pacing (fake clock)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from services.vision.frames import (
    DEMO_SCENARIO,
    CaptureSource,
    FrameSource,
    SimCameraSource,
    SourceOpenError,
    SourceSpecError,
    open_source,
    parse_source,
)
from services.vision.sim_camera import SimCamera, SimCameraParams
from services.vision.step_length import StepLengthParams, measure

SCENARIO = {
    "name": "steps",
    "segments": [
        {
            "label": "small",
            "duration_s": 1.0,
            "intention": "operate_arm",
            "force_n": [0, 0, 0],
            "step_length_mm": 100.0,
        },
        {
            "label": "big",
            "duration_s": 1.0,
            "intention": "move",
            "force_n": [0, 0, 0],
            "step_length_mm": 450.0,
        },
    ],
}


class FakeClock:
    """A monotonic clock that advances only when slept on (or by hand)."""

    def __init__(self) -> None:
        self.now_s = 100.0
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.now_s

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.now_s += seconds


@pytest.fixture
def scenario_file(tmp_path: Path) -> Path:
    path = tmp_path / "steps.yaml"
    path.write_text(yaml.safe_dump(SCENARIO))
    return path


@pytest.fixture
def video_file(tmp_path: Path) -> Path:
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), 30, (64, 48))
    assert writer.isOpened()
    for level in (0, 100, 200):
        writer.write(np.full((48, 64, 3), level, np.uint8))
    writer.release()
    return path


def length_mm(source: FrameSource) -> float | None:
    frame = source.read()
    assert frame is not None
    return measure(frame, StepLengthParams()).step_length_mm


def sim_source(clock: FakeClock, fps: float = 30.0) -> SimCameraSource:
    camera = SimCamera(DEMO_SCENARIO, SimCameraParams(noise_std=0.0))
    return SimCameraSource(camera, fps=fps, clock=clock, sleep=clock.sleep)


def test_sim_source_paces_frames_at_the_frame_period():
    clock = FakeClock()
    source = sim_source(clock, fps=30.0)
    for _ in range(4):
        assert source.read() is not None
    # First frame at once, then one period per frame.
    assert clock.sleeps == pytest.approx([1 / 30] * 3)
    assert source.last_t_s == pytest.approx(3 / 30)


def test_sim_source_skips_frames_when_the_reader_falls_behind():
    clock = FakeClock()
    source = sim_source(clock, fps=10.0)
    source.read()
    clock.now_s += 0.55  # the reader stalled for 5.5 frame periods
    source.read()
    assert source.last_t_s == pytest.approx(0.5)  # frame 5 is due now: no sleep, no backlog
    source.read()
    assert clock.sleeps == pytest.approx([0.05])
    assert source.last_t_s == pytest.approx(0.6)


def test_sim_source_without_realtime_never_sleeps():
    clock = FakeClock()
    camera = SimCamera(DEMO_SCENARIO, SimCameraParams())
    source = SimCameraSource(camera, fps=30, realtime=False, clock=clock, sleep=clock.sleep)
    for _ in range(5):
        source.read()
    assert clock.sleeps == [] and source.last_t_s == pytest.approx(4 / 30)


def test_sim_source_context_manager_closes():
    clock = FakeClock()
    with sim_source(clock) as source:
        assert source.read() is not None
    assert source.read() is None


def test_sim_spec_plays_the_scenario_file(scenario_file):
    with open_source(f"sim:{scenario_file}?fps=2&realtime=0&seed=3") as source:
        lengths = [length_mm(source) for _ in range(4)]
    # t = 0, 0.5 s in "small", then 1.0, 1.5 s in "big".
    assert lengths == pytest.approx([100.0, 100.0, 450.0, 450.0], abs=0.6)


def test_bare_sim_spec_plays_the_demo_sweep():
    source = open_source("sim:?realtime=0&fps=1")
    assert isinstance(source, SimCameraSource)
    first = length_mm(source)  # t = 0 s: 100 mm
    for _ in range(3):
        source.read()
    fourth = length_mm(source)  # t = 4 s: 500 mm
    assert first == pytest.approx(100.0, abs=0.6) and fourth == pytest.approx(500.0, abs=0.6)


@pytest.mark.parametrize("form", ["file://{path}", "{path}"])
def test_video_file_reads_every_frame_then_none(video_file, form):
    with open_source(form.format(path=video_file)) as source:
        levels = []
        while (frame := source.read()) is not None:
            levels.append(int(frame.mean()))
    assert len(levels) == 3 and levels == sorted(levels) and levels[0] < 20 < 180 < levels[2]


def test_video_file_end_is_ended_not_a_lost_device(video_file):
    with open_source(str(video_file)) as source:
        while source.read() is not None:
            assert not source.ended
        assert source.ended


def test_video_file_loops_on_request(video_file):
    with open_source(f"file://{video_file}?loop=1") as source:
        frames = [source.read() for _ in range(7)]
    assert all(frame is not None for frame in frames)


@pytest.mark.parametrize(
    ("spec", "error"),
    [
        ("", SourceSpecError),
        ("rtsp://camera/stream", SourceSpecError),
        ("sim:steps.yaml?fps=fast", SourceSpecError),
        ("sim:steps.yaml?fsp=30", SourceSpecError),
        ("sim:steps.yaml?seed=-1", SourceSpecError),
        ("device:", SourceSpecError),
        ("device:0?width=0", SourceSpecError),
        ("file:///clip.mp4?fps=30", SourceSpecError),
        ("sim:/nonexistent/scenario.yaml", SourceOpenError),
        ("/nonexistent/clip.mp4", SourceOpenError),
        ("file:///nonexistent/clip.mp4", SourceOpenError),
    ],
)
def test_bad_specs_raise(spec, error, scenario_file, monkeypatch):
    monkeypatch.chdir(scenario_file.parent)
    with pytest.raises(error):
        open_source(spec)


@pytest.mark.parametrize(
    ("spec", "kind", "target", "options"),
    [
        ("0", "device", "0", {}),
        (" 2 ", "device", "2", {}),
        ("/dev/video1", "device", "/dev/video1", {}),
        (
            "device:1?width=640&height=480&fps=30",
            "device",
            "1",
            {"width": "640", "height": "480", "fps": "30"},
        ),
        ("file:///data/clip%20one.mp4?loop=1", "file", "/data/clip one.mp4", {"loop": "1"}),
        ("clips/walk.mp4", "file", "clips/walk.mp4", {}),
        ("sim:", "sim", "", {}),
        ("sim:config/scenarios/a.yaml?seed=4", "sim", "config/scenarios/a.yaml", {"seed": "4"}),
    ],
)
def test_parse_source_forms(spec, kind, target, options):
    parsed = parse_source(spec)
    assert (parsed.kind, parsed.target, dict(parsed.options)) == (kind, target, options)


def test_sim_fps_must_be_positive(scenario_file):
    with pytest.raises(SourceSpecError):
        open_source(f"sim:{scenario_file}?fps=0")


def test_capture_source_on_a_missing_device_raises():
    with pytest.raises(SourceOpenError):
        CaptureSource("/dev/video-does-not-exist")
