"""The vision shell's camera supervision and the StepLength conversion (pure).

:class:`CameraWatch` decides, on the shared device supervisor (services/supervisor.py), what
the camera's status is: ``ok`` once a source opens, ``reconnecting`` with the retry delay
when it will not, ``fault`` after ``lost_after_reads`` consecutive empty reads (the shell
closes the source, then it is ``reconnecting`` for "camera lost"), ``stopped`` when a video
file ends (never reopened). The back-off starts over at the first frame after an open. It
keeps the status counters too. Each decision returns the ``(state, detail)`` to announce.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from schemas.messages import DeviceState, Header, StepLength
from services import supervisor as sv
from services.vision.sim_camera import SimCameraParams
from services.vision.step_length import StepLengthParams, StepMeasurement

Status = tuple[DeviceState, str]
_COUNTS = ("frames", "valid", "invalid", "bad_frames", "empty_reads", "reconnects")


def step_message(result: StepMeasurement, header: Header) -> StepLength:
    """One frame's measurement on the wire (a null length unless two markers were found)."""
    return StepLength(
        header=header,
        step_length_mm=result.step_length_mm,
        markers_found=result.markers_found,
        valid=result.valid,
    )


def sim_params(sim_camera: SimCameraParams, step_length: StepLengthParams) -> SimCameraParams:
    """The renderer's params, drawing with the pipeline's calibration unless set apart."""
    if "mm_per_px" in sim_camera.model_fields_set:
        return sim_camera
    return sim_camera.model_copy(update={"mm_per_px": step_length.mm_per_px})


@dataclass
class CameraWatch:
    """One camera's link state and counters; see the module docstring."""

    backoff: sv.Backoff
    lost_after_reads: int = 5
    link: sv.Link = field(default_factory=sv.Link)
    empty_reads: int = 0  # consecutive, on the open source
    ended: bool = False  # a video file ran out: never reopened
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(_COUNTS, 0))

    def should_open(self, now_ns: int) -> bool:
        return not self.ended and sv.should_open(self.link, now_ns)

    def opened(self, now_ns: int) -> Status:
        self.link = sv.on_opened(self.link, now_ns)
        self.empty_reads = 0
        return "ok", ""

    def open_failed(self, now_ns: int, reason: str) -> Status:
        self.link = sv.on_open_failed(self.link, now_ns, self.backoff, reason)
        return "reconnecting", self._retry_detail()

    def empty_read(self, now_ns: int, source_ended: bool) -> Status | None:
        """A read without a frame: the status to announce before closing the source, or None
        while the source may still deliver."""
        self.counts["empty_reads"] += 1
        if source_ended:
            self.ended = True
            return "stopped", "end of video file"
        self.empty_reads += 1
        if self.empty_reads < self.lost_after_reads:
            return None
        self.counts["reconnects"] += 1
        self.link = sv.on_lost(self.link, now_ns, f"no frame in {self.empty_reads} reads")
        return "fault", self.link.reason

    def closed(self, now_ns: int) -> Status:
        """The shell closed a lost source: reopen after the back-off."""
        self.link = sv.on_closed(self.link, now_ns, self.backoff, "camera lost")
        return "reconnecting", self._retry_detail()

    def frame(self, now_ns: int) -> None:
        """A frame arrived: the source works, the back-off starts over."""
        self.empty_reads = 0
        if self.link.phase is not sv.Phase.RUNNING:
            self.link = sv.on_running(self.link, now_ns)

    def measured(self, valid: bool) -> None:
        self.counts["frames"] += 1
        self.counts["valid" if valid else "invalid"] += 1

    def _retry_detail(self) -> str:
        return f"{self.link.reason}; retry in {self.backoff.delay_s(self.link.failures):g} s"
