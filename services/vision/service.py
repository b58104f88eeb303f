"""vision: the leader camera's step length (paper section 2.3, Figure 8).

Subscribes: nothing.
Publishes: leader/step_length (StepLength) once per frame — the step length [mm] with the
markers found (0–2) and validity; fewer than two markers gives ``valid=false`` and a null
length, never a made-up one. leader/camera_status (DeviceStatus) on every state change and
every ``status_period_s``, with counters.
Config: config/vision.yaml — ``source`` (a frame source spec, see services/vision/frames.py:
``0`` or ``/dev/video0`` on hardware, ``sim:config/scenarios/<x>.yaml`` in the sim),
``step_length`` (HSV range, morphology, area floor, ``mm_per_px`` from
``lfr calibrate-step``) and ``sim_camera`` (the renderer, used by ``sim:`` sources only;
its ``mm_per_px`` follows ``step_length.mm_per_px`` unless set).

The service thread blocks in ``source.read()``, which the camera (or the simulated
camera's pacing) releases once per frame, so the frame rate is the source's. Each message
is stamped with the time the frame was read. A source that stops delivering is closed
after ``lost_after_reads`` empty reads and reopened with exponential back-off while the
status says why; no step lengths are published meanwhile, so downstream goes stale. A video
file that ends is reported ``stopped`` and not reopened.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass, field

import numpy as np
from pydantic import Field, field_validator

from schemas.messages import DeviceState, DeviceStatus, StepLength
from schemas.topics import CAMERA_STATUS, STEP_LENGTH
from services.common.bus import Bus, Publisher, RateLimitedLog
from services.common.clock import now_ns
from services.common.runner import main_for
from services.common.settings import ServiceSettings
from services.vision.frames import (
    FrameSource,
    FrameSourceError,
    SourceSpecError,
    open_source,
    parse_source,
)
from services.vision.sim_camera import SimCameraParams
from services.vision.step_length import InvalidFrameError, StepLengthParams, measure

NAME = "vision"
SUBSCRIBES = ()
PUBLISHES = (STEP_LENGTH, CAMERA_STATUS)

log = logging.getLogger("lfr.vision")


class VisionSettings(ServiceSettings):
    source: str = Field(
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

    @field_validator("source")
    @classmethod
    def _source_parses(cls, value: str) -> str:
        # Reject a malformed spec at start (exit 2), before any device is touched.
        try:
            parse_source(value)
        except SourceSpecError as exc:
            raise ValueError(str(exc)) from exc
        return value


def sim_params(settings: VisionSettings) -> SimCameraParams:
    """The renderer's params, drawing with the pipeline's calibration unless set apart."""
    if "mm_per_px" in settings.sim_camera.model_fields_set:
        return settings.sim_camera
    return settings.sim_camera.model_copy(update={"mm_per_px": settings.step_length.mm_per_px})


def step_message(frame_bgr: np.ndarray, params: StepLengthParams, pub: Publisher[StepLength],
                 stamp_ns: int) -> StepLength:  # fmt: skip
    """Measure one frame and wrap the result for the bus."""
    result = measure(frame_bgr, params)
    return StepLength(
        header=pub.header(stamp_ns),
        step_length_mm=result.step_length_mm,
        markers_found=result.markers_found,
        valid=result.valid,
    )


@dataclass
class _Vision:
    """The shell's mutable holder: the open source, its state and the counters."""

    settings: VisionSettings
    bus: Bus
    source: FrameSource | None = None
    state: DeviceState = "starting"
    detail: str = ""
    empty_reads: int = 0
    backoff_s: float = 0.0
    reopen_at_ns: int = 0
    last_status_ns: int = 0
    counts: dict[str, int] = field(
        default_factory=lambda: dict.fromkeys(
            ("frames", "valid", "invalid", "bad_frames", "empty_reads", "reconnects"), 0
        )
    )

    def __post_init__(self) -> None:
        self.steps: Publisher[StepLength] = self.bus.publisher(STEP_LENGTH)
        self.status: Publisher[DeviceStatus] = self.bus.publisher(CAMERA_STATUS)
        self.bad_log = RateLimitedLog(log)

    def set_state(self, state: DeviceState, detail: str, now: int) -> None:
        changed = (state, detail) != (self.state, self.detail)
        self.state, self.detail = state, detail
        if changed:
            log.info("camera %s: %s %s", self.settings.source, state, detail)
            self.publish_status(now)

    def publish_status(self, now: int) -> None:
        self.last_status_ns = now
        self.status.put(DeviceStatus(
            header=self.status.header(now), device=self.settings.source[:128],
            state=self.state, detail=self.detail[:512], counters=dict(self.counts),
        ))  # fmt: skip

    # --- the source -----------------------------------------------------------------

    def open(self, now: int) -> None:
        try:
            self.source = open_source(self.settings.source, sim_params(self.settings))
        except FrameSourceError as exc:
            self.schedule_reopen(now, f"open failed: {exc}")
            return
        self.empty_reads = 0
        self.set_state("ok", "", now)

    def schedule_reopen(self, now: int, reason: str) -> None:
        s = self.settings
        self.backoff_s = min(max(self.backoff_s * 2, s.backoff_initial_s), s.backoff_max_s)
        self.reopen_at_ns = now + int(self.backoff_s * 1e9)
        self.set_state("reconnecting", f"{reason}; retry in {self.backoff_s:g} s", now)

    def close(self) -> None:
        if self.source is not None:
            self.source.close()
            self.source = None

    def on_empty_read(self, now: int) -> None:
        assert self.source is not None
        self.counts["empty_reads"] += 1
        if self.source.ended:
            self.close()
            self.set_state("stopped", "end of video file", now)
            return
        self.empty_reads += 1
        if self.empty_reads >= self.settings.lost_after_reads:
            self.counts["reconnects"] += 1
            # The fault leaves when it is seen; releasing a camera can take a while.
            self.set_state("fault", f"no frame in {self.empty_reads} reads", now)
            self.close()
            self.schedule_reopen(now, "camera lost")

    # --- frames ---------------------------------------------------------------------

    def on_frame(self, frame_bgr: np.ndarray, now: int) -> None:
        self.empty_reads, self.backoff_s = 0, 0.0
        try:
            msg = step_message(frame_bgr, self.settings.step_length, self.steps, now)
        except InvalidFrameError as exc:
            self.counts["bad_frames"] += 1
            self.bad_log.warning(f"frame skipped: {exc} (so far: {self.counts['bad_frames']})")
            return
        self.counts["frames"] += 1
        self.counts["valid" if msg.valid else "invalid"] += 1
        self.steps.put(msg)

    def step(self, stop: threading.Event) -> None:
        """One turn of the loop: read and publish a frame, or wait to reopen."""
        if self.source is None:
            if self.state != "stopped" and now_ns() >= self.reopen_at_ns:
                self.open(now_ns())
            else:
                stop.wait(min(0.05, self.settings.status_period_s))
        else:
            frame = self.source.read()
            if frame is None:
                self.on_empty_read(now_ns())
            else:
                self.on_frame(frame, now_ns())
        now = now_ns()
        if now - self.last_status_ns >= self.settings.status_period_s * 1e9:
            self.publish_status(now)

    def shutdown(self) -> None:
        self.close()
        self.state = "stopped"
        self.publish_status(now_ns())


def serve(settings: VisionSettings, bus: Bus, stop: threading.Event) -> None:
    vision = _Vision(settings, bus)
    vision.publish_status(now_ns())
    try:
        while not stop.is_set():
            vision.step(stop)
    finally:
        vision.shutdown()


main = main_for(NAME, VisionSettings, serve)

if __name__ == "__main__":
    main()
