"""vision: the leader camera's step length (paper section 2.3, Figure 8).

Subscribes: nothing. Publishes: leader/step_length (StepLength) once per frame — the step
length [mm], the markers found (0–2) and validity (fewer than two: ``valid=false`` and a
null length, never a made-up one); leader/camera_status (DeviceStatus) on every state change
and every ``status_period_s``, with counters. Config: config/vision.yaml — ``source`` (a
frame source spec, services/vision/frames.py: ``0`` or ``/dev/video0`` on hardware,
``sim:config/scenarios/<x>.yaml`` in the sim), ``step_length`` (HSV range, morphology, area
floor, ``mm_per_px`` from ``lfr calibrate-step``), ``sim_camera`` (the ``sim:`` renderer;
its ``mm_per_px`` follows ``step_length.mm_per_px`` unless set).

The thread blocks in ``source.read()``, released once per frame by the camera (or the
simulated camera's pacing); each message is stamped when its frame was read. A source that
stops delivering is closed and reopened with back-off, the status saying why
(services/vision/camera.py); no step lengths meanwhile, so downstream goes stale.
"""

from __future__ import annotations

import logging
import threading

import numpy as np
from pydantic import Field

from schemas.topics import CAMERA_STATUS, STEP_LENGTH
from services import supervisor as sv
from services.common.bus import Bus, RateLimitedLog
from services.common.clock import now_ns
from services.common.device_status import StatusPublisher
from services.common.runner import main_for
from services.common.settings import ServiceSettings
from services.vision.camera import CameraWatch, Status, sim_params, step_message
from services.vision.frames import FrameSource, FrameSourceError, SourceSpecStr, open_source
from services.vision.sim_camera import SimCameraParams
from services.vision.step_length import InvalidFrameError, StepLengthParams, measure

NAME = "vision"
SUBSCRIBES = ()
PUBLISHES = (STEP_LENGTH, CAMERA_STATUS)

log = logging.getLogger("lfr.vision")


class VisionSettings(ServiceSettings):
    source: SourceSpecStr = Field(
        default="0", description="Frame source: device index/path, video file or sim:<scenario>"
    )
    step_length: StepLengthParams = Field(
        default_factory=StepLengthParams, description="Marker segmentation and calibration"
    )
    sim_camera: SimCameraParams = Field(
        default_factory=SimCameraParams, description="Simulated camera (sim: sources only)"
    )
    status_period_s: float = Field(default=1.0, gt=0, description="camera_status period [s]")
    lost_after_reads: int = Field(
        default=5, ge=1, description="Consecutive empty reads before the source counts as lost"
    )
    backoff_initial_s: float = Field(default=0.5, gt=0, description="First reopen delay [s]")
    backoff_max_s: float = Field(default=8.0, gt=0, description="Longest reopen delay [s]")


class _Vision:
    """The shell's mutable holder: the open source, the publishers and the camera watch."""

    def __init__(self, settings: VisionSettings, bus: Bus) -> None:
        self.settings = s = settings
        self.source: FrameSource | None = None
        self.camera = CameraWatch(
            sv.Backoff(s.backoff_initial_s, s.backoff_max_s), s.lost_after_reads
        )
        self.steps = bus.publisher(STEP_LENGTH)
        self.status = StatusPublisher(bus, CAMERA_STATUS, s.source, s.status_period_s)
        self.bad_log = RateLimitedLog(log)

    def announce(self, status: Status, now: int) -> None:
        if self.status.change(*status, self.camera.counts, now):
            log.info("camera %s: %s %s", self.settings.source, *status)

    def open(self, now: int) -> None:
        s = self.settings
        try:
            self.source = open_source(s.source, sim_params(s.sim_camera, s.step_length))
        except FrameSourceError as exc:
            return self.announce(self.camera.open_failed(now, f"open failed: {exc}"), now)
        self.announce(self.camera.opened(now), now)

    def close(self) -> None:
        if self.source is not None:
            self.source.close()
            self.source = None

    def on_empty_read(self, source: FrameSource, now: int) -> None:
        status = self.camera.empty_read(now, source.ended)
        if status is not None:
            # The fault leaves when it is seen; releasing a camera can take a while.
            self.announce(status, now)
            self.close()
            if not self.camera.ended:
                self.announce(self.camera.closed(now), now)

    def on_frame(self, frame_bgr: np.ndarray, now: int) -> None:
        self.camera.frame(now)
        try:
            result = measure(frame_bgr, self.settings.step_length)
        except InvalidFrameError as exc:
            self.camera.counts["bad_frames"] += 1
            n = self.camera.counts["bad_frames"]
            return self.bad_log.warning(f"frame skipped: {exc} (so far: {n})")
        self.camera.measured(result.valid)
        self.steps.put(step_message(result, self.steps.header(now)))

    def step(self, stop: threading.Event) -> None:
        """One turn of the loop: read and publish a frame, or wait to reopen."""
        if self.source is None:
            if self.camera.should_open(now_ns()):
                self.open(now_ns())
            else:
                stop.wait(min(0.05, self.settings.status_period_s))
        elif (frame := self.source.read()) is None:
            self.on_empty_read(self.source, now_ns())
        else:
            self.on_frame(frame, now_ns())
        if self.status.due(now := now_ns()):
            self.status.repeat(self.camera.counts, now)

    def shutdown(self) -> None:
        self.close()
        self.status.put("stopped", self.status.detail, self.camera.counts)


def serve(settings: VisionSettings, bus: Bus, stop: threading.Event) -> None:
    vision = _Vision(settings, bus)
    vision.status.put("starting", "", vision.camera.counts)
    try:
        while not stop.is_set():
            vision.step(stop)
    finally:
        vision.shutdown()


main = main_for(NAME, VisionSettings, serve)

if __name__ == "__main__":
    main()
