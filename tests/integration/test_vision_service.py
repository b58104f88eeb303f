"""The vision service on loopback zenoh: the real pipeline on simulated frames, status, faults."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import yaml

from schemas.messages import DeviceStatus, StepLength
from schemas.topics import CAMERA_STATUS, STEP_LENGTH
from services.common.bus import Bus
from services.vision import service as vision_service
from services.vision.frames import FrameSource
from services.vision.service import VisionSettings, serve
from services.vision.sim_camera import SimCameraParams, render_frame
from tests.helpers import running, wait_for

#: The sim renders with the pipeline's calibration; over 300 random frames the unit tests
#: measured a worst error of 0.43 mm, so 0.6 mm is the bound here too.
BOUND_MM = 0.6


def scenario(tmp_path: Path, steps_mm: list[float], duration_s: float = 0.6) -> Path:
    path = tmp_path / "steps.yaml"
    segments = [
        {
            "label": f"s{i}",
            "duration_s": duration_s,
            "intention": "move",
            "force_n": [0, 0, 0],
            "step_length_mm": mm,
        }
        for i, mm in enumerate(steps_mm)
    ]
    path.write_text(yaml.safe_dump({"name": "steps", "segments": segments}))
    return path


def settings(robot_id, zenoh_settings, source: str, **kw) -> VisionSettings:
    return VisionSettings(robot_id=robot_id, zenoh=zenoh_settings, source=source, **kw)


def collect(inbox: Any, until: Callable[[list[Any]], bool], timeout_s: float = 8.0) -> list[Any]:
    seen: list[Any] = []

    def more() -> bool:
        seen.extend(r.msg for r in inbox.poll())
        return until(seen)

    wait_for(more, timeout_s)
    return seen


def vision_bus(make_bus: Callable[[str], Bus], *inboxes: Any) -> Bus:
    """The service's bus, once puts from it are known to reach each of ``inboxes``.

    A junk payload is put on each inbox's key until that inbox has received something (the
    junk fails validation, so ``poll`` never returns it), so the service's first messages (initial
    status, the first frames) are not lost to subscription discovery.
    """
    bus = make_bus("vision")
    for inbox in inboxes:
        key = bus.key(inbox.topic)

        def reached(key: str = key, inbox: Any = inbox) -> bool:
            bus.put_raw(key, b"probe", "application/json")
            return bool(inbox.received)

        wait_for(reached)
    return bus


def test_step_lengths_follow_the_simulated_scenario(make_bus, robot_id, zenoh_settings, tmp_path):
    watcher = make_bus("watcher")
    steps = watcher.subscribe(STEP_LENGTH)
    source = f"sim:{scenario(tmp_path, [120.0, 480.0])}"
    cfg = settings(robot_id, zenoh_settings, source)
    with running(serve, cfg, vision_bus(make_bus, steps)):
        seen: list[StepLength] = collect(
            steps,
            lambda s: sum(m.step_length_mm is not None and m.step_length_mm > 400 for m in s) >= 5,
        )
    assert all(m.valid and m.markers_found == 2 for m in seen)
    lengths = [m.step_length_mm for m in seen if m.step_length_mm is not None]
    assert all(min(abs(x - 120.0), abs(x - 480.0)) <= BOUND_MM for x in lengths)
    assert lengths[0] == pytest.approx(120.0, abs=BOUND_MM)
    assert [m.header.source for m in seen] == ["vision"] * len(seen)
    seqs = [m.header.seq for m in seen]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)


def test_frames_arrive_at_the_camera_rate(make_bus, robot_id, zenoh_settings, tmp_path):
    watcher = make_bus("watcher")
    steps = watcher.subscribe(STEP_LENGTH)
    source = f"sim:{scenario(tmp_path, [300.0], duration_s=5.0)}?fps=30"
    cfg = settings(robot_id, zenoh_settings, source)
    with running(serve, cfg, vision_bus(make_bus, steps)):
        seen: list[StepLength] = collect(steps, lambda s: len(s) >= 31)
    stamps_s = np.array([m.header.stamp_ns for m in seen]) / 1e9
    period_s = float(np.median(np.diff(stamps_s)))
    assert period_s == pytest.approx(1 / 30, abs=0.008)


def test_feet_together_is_invalid_without_a_length(make_bus, robot_id, zenoh_settings, tmp_path):
    watcher = make_bus("watcher")
    steps = watcher.subscribe(STEP_LENGTH)
    source = f"sim:{scenario(tmp_path, [10.0])}"  # markers overlap: one blob
    cfg = settings(robot_id, zenoh_settings, source)
    with running(serve, cfg, vision_bus(make_bus, steps)):
        seen: list[StepLength] = collect(steps, lambda s: len(s) >= 5)
    assert {(m.markers_found, m.step_length_mm, m.valid) for m in seen} == {(1, None, False)}


def test_status_reports_ok_with_counters(make_bus, robot_id, zenoh_settings, tmp_path):
    watcher = make_bus("watcher")
    status = watcher.subscribe(CAMERA_STATUS)
    source = f"sim:{scenario(tmp_path, [200.0])}"
    cfg = settings(robot_id, zenoh_settings, source, status_period_s=0.2)
    with running(serve, cfg, vision_bus(make_bus, status)):
        seen: list[DeviceStatus] = collect(
            status, lambda s: any(m.state == "ok" and m.counters["valid"] >= 5 for m in s)
        )
    ok = [m for m in seen if m.state == "ok"]
    assert ok[-1].device == source and ok[-1].counters["invalid"] == 0


def test_video_file_end_is_reported_stopped(make_bus, robot_id, zenoh_settings, tmp_path):
    clip = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(clip), cv2.VideoWriter.fourcc(*"MJPG"), 30, (640, 480))
    for _ in range(4):
        writer.write(render_frame(250.0, 0.0, SimCameraParams()))
    writer.release()
    watcher = make_bus("watcher")
    steps, status = watcher.subscribe(STEP_LENGTH), watcher.subscribe(CAMERA_STATUS)
    cfg = settings(robot_id, zenoh_settings, str(clip))
    with running(serve, cfg, vision_bus(make_bus, steps, status)):
        states: list[DeviceStatus] = collect(status, lambda s: any(m.state == "stopped" for m in s))
        lengths = [r.msg.step_length_mm for r in steps.poll()]
    assert states[-1].detail == "end of video file"
    # MJPG is lossy; the markers survive it to within a pixel.
    assert len(lengths) == 4 and all(abs(x - 250.0) < 1.25 for x in lengths)


def test_missing_source_reconnects_and_publishes_no_lengths(
    make_bus, robot_id, zenoh_settings, tmp_path
):
    watcher = make_bus("watcher")
    steps, status = watcher.subscribe(STEP_LENGTH), watcher.subscribe(CAMERA_STATUS)
    cfg = settings(
        robot_id,
        zenoh_settings,
        f"sim:{tmp_path / 'missing.yaml'}",
        backoff_initial_s=0.05,
        backoff_max_s=0.2,
    )
    with running(serve, cfg, vision_bus(make_bus, steps, status)):
        seen: list[DeviceStatus] = collect(
            status, lambda s: sum(m.state == "reconnecting" for m in s) >= 3
        )
    details = [m.detail for m in seen if m.state == "reconnecting"]
    assert all("open failed" in d for d in details)
    assert "retry in 0.2 s" in details[-1]  # the back-off doubled up to its cap
    assert steps.poll() == []


class FlakyCamera(FrameSource):
    """Delivers ``frames`` frames, then nothing: a camera unplugged mid-stream."""

    opened = 0

    def __init__(self, frames: int) -> None:
        FlakyCamera.opened += 1
        self._left = frames

    def read(self) -> np.ndarray | None:
        if self._left <= 0:
            return None
        self._left -= 1
        return render_frame(300.0, 0.0, SimCameraParams())

    def close(self) -> None:
        self._left = 0


def test_lost_camera_faults_then_reopens(make_bus, robot_id, zenoh_settings, monkeypatch):
    FlakyCamera.opened = 0
    monkeypatch.setattr(vision_service, "open_source", lambda spec, params: FlakyCamera(3))
    watcher = make_bus("watcher")
    steps, status = watcher.subscribe(STEP_LENGTH), watcher.subscribe(CAMERA_STATUS)
    cfg = settings(
        robot_id, zenoh_settings, "0", lost_after_reads=2, backoff_initial_s=0.05, backoff_max_s=0.1
    )
    with running(serve, cfg, vision_bus(make_bus, steps, status)):
        seen: list[DeviceStatus] = collect(
            status, lambda s: sum(m.state == "fault" for m in s) >= 2
        )
        lengths = [r.msg.step_length_mm for r in steps.poll()]
    states = [m.state for m in seen]
    first_fault = states.index("fault")
    second_fault = states.index("fault", first_fault + 1)
    assert states[first_fault + 1] == "reconnecting"
    assert "ok" in states[first_fault + 1 : second_fault]  # reopened and delivering again
    assert FlakyCamera.opened >= 2
    assert len(lengths) >= 6 and all(x == pytest.approx(300.0, abs=BOUND_MM) for x in lengths)
    assert seen[-1].counters["reconnects"] >= 2


def test_bad_source_spec_exits_2_naming_the_field(tmp_path, hub_endpoint, robot_id):
    bad = tmp_path / "vision.yaml"
    bad.write_text('source: "rtsp://camera/stream"\n')
    env = {k: v for k, v in os.environ.items() if not k.startswith(("LFR_", "VISION_"))}
    env.update(LFR_ZENOH__CONNECT=f'["{hub_endpoint}"]', LFR_ROBOT_ID=robot_id)
    proc = subprocess.run(
        [sys.executable, "-m", "services.vision", "--config", str(bad)],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "source" in proc.stderr and "rtsp" in proc.stderr
