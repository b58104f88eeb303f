"""Frame sources behind one interface: a camera device, a video file, the simulated camera.

This is the I/O edge of the vision service (it opens devices and, for the simulated camera,
paces on a clock); the measurement itself is in :mod:`services.vision.step_length`.

Source specifications accepted by :func:`open_source`:

=================================  ==========================================================
``0``, ``2``, ``device:0``         camera device index for ``cv2.VideoCapture(int)``
``/dev/video0``, ``device:/dev/…`` a V4L2 device path; ``device:`` forms take query keys
                                   ``width``, ``height`` [px] and ``fps`` [Hz] to request
``file:///abs/clip.mp4``           a video file (``?loop=1`` restarts at the end)
``clip.mp4`` (any other string)    a video file path, relative or absolute
``sim:SCENARIO.yaml``              the simulated camera playing that scenario at 30 fps;
                                   query keys ``fps`` (frame rate, Hz), ``seed`` (noise seed),
                                   ``realtime`` (0 renders as fast as read, for tests),
                                   ``start_ns`` (Unix time [ns] of scenario time 0, shared
                                   with the other simulators; default: the loop phase)
``sim:``                           the simulated camera on :data:`DEMO_SCENARIO`, a looping
                                   100→500→100 mm sweep
=================================  ==========================================================

Unknown query keys are an error (a typo should not be silently ignored). :func:`parse_source`
checks a spec without opening anything, so settings can reject a bad one at start.

``read()`` returns an H×W×3 ``uint8`` BGR frame, or None when there is no frame: the end of
a file (then ``ended`` is True), a camera that stopped delivering. A source that cannot be
opened raises :class:`SourceOpenError`.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Annotated, Literal
from urllib.parse import parse_qs, unquote, urlparse

import cv2
import numpy as np
from pydantic import AfterValidator

from services.scenario import Scenario, ScenarioError, load_scenario, loop_phase_s
from services.vision.sim_camera import SimCamera, SimCameraParams

DEFAULT_SIM_FPS = 30.0

#: Played by ``sim:`` without a scenario file: step length sweeping 100 → 500 → 100 mm
#: over 8 s, looping, so a bare simulated camera shows both "small" and "big" steps.
DEMO_SCENARIO = Scenario.model_validate(
    {
        "name": "vision_demo_sweep",
        "description": "Step length sweep for the simulated camera when no scenario is given",
        "loop": True,
        "segments": [
            {
                "label": "open_legs",
                "duration_s": 4.0,
                "intention": "move",
                "force_n": (0.0, 0.0, 0.0),
                "step_length_mm": 100.0,
                "step_length_end_mm": 500.0,
            },
            {
                "label": "close_legs",
                "duration_s": 4.0,
                "intention": "operate_arm",
                "force_n": (0.0, 0.0, 0.0),
                "step_length_mm": 500.0,
                "step_length_end_mm": 100.0,
            },
        ],
    }
)


class FrameSourceError(Exception):
    """Base of every error raised by this module."""


class SourceSpecError(FrameSourceError):
    """A source specification string that cannot be parsed."""


class SourceOpenError(FrameSourceError):
    """A device, file or scenario that cannot be opened."""


class FrameSource(ABC):
    """Something that yields BGR frames; use as a context manager to release it."""

    @abstractmethod
    def read(self) -> np.ndarray | None:
        """The next frame, or None when no frame is available (end of file, lost device)."""

    @abstractmethod
    def close(self) -> None:
        """Release the device or file; further reads return None."""

    @property
    def ended(self) -> bool:
        """True once a finite source (a video file) has delivered its last frame."""
        return False

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class CaptureSource(FrameSource):
    """A ``cv2.VideoCapture`` on a device index, a device path or a video file.

    ``finite`` marks a file: a failed read there is the end of the clip (``ended``), not a
    lost device. ``properties`` are ``cv2.CAP_PROP_*`` values requested after opening
    (frame size, rate); a camera may ignore them.
    """

    def __init__(
        self,
        target: int | str,
        loop: bool = False,
        finite: bool = False,
        properties: dict[int, float] | None = None,
    ) -> None:
        self._loop = loop
        self._finite = finite
        self._ended = False
        self._capture = cv2.VideoCapture(target)
        if not self._capture.isOpened():
            self._capture.release()
            raise SourceOpenError(f"cannot open video source {target!r}")
        for prop, value in (properties or {}).items():
            self._capture.set(prop, value)

    @property
    def ended(self) -> bool:
        return self._ended

    def read(self) -> np.ndarray | None:
        ok, frame = self._capture.read()
        if not ok and self._loop:
            # A file at its end: rewind once and retry; a device does not loop.
            self._capture.set(cv2.CAP_PROP_POS_FRAMES, 0)
            ok, frame = self._capture.read()
        if not ok:
            self._ended = self._finite
            return None
        return frame

    def close(self) -> None:
        self._capture.release()


class SimCameraSource(FrameSource):
    """The simulated camera, paced at ``fps`` on a monotonic clock.

    Frame ``k`` shows the scenario at ``t = k / fps`` and is returned no earlier than
    ``start + k / fps``. A reader that falls behind skips frames rather than drifting, so
    scenario time stays on the wall clock like the other simulated devices. With
    ``realtime=False`` frames come back-to-back at ``t = k / fps`` (tests, benchmarks).
    """

    def __init__(
        self,
        camera: SimCamera,
        fps: float = DEFAULT_SIM_FPS,
        realtime: bool = True,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        t_offset_s: float = 0.0,
    ) -> None:
        if not fps > 0:
            raise SourceSpecError(f"fps must be positive, got {fps}")
        self._camera = camera
        self._t_offset_s = t_offset_s  # scenario time of frame 0 [s]
        self._period_s = 1.0 / fps
        self._realtime = realtime
        self._clock = clock
        self._sleep = sleep
        self._start_s: float | None = None
        self._next_index = 0
        self._closed = False

    @property
    def last_t_s(self) -> float:
        """Scenario time of the most recent frame [s]."""
        return max(self._next_index - 1, 0) * self._period_s

    def _due_index(self) -> int:
        """Index of the next frame to show, sleeping until it is due (real time only)."""
        if not self._realtime:
            return self._next_index
        now_s = self._clock()
        if self._start_s is None:
            self._start_s = now_s
        behind = int((now_s - self._start_s) / self._period_s)
        index = max(self._next_index, behind)
        wait_s = self._start_s + index * self._period_s - now_s
        if wait_s > 0:
            self._sleep(wait_s)
        return index

    def read(self) -> np.ndarray | None:
        if self._closed:
            return None
        index = self._due_index()
        self._next_index = index + 1
        return self._camera.frame_at(self._t_offset_s + index * self._period_s).frame_bgr

    def close(self) -> None:
        self._closed = True


SourceKind = Literal["device", "file", "sim"]

_QUERY_KEYS: dict[SourceKind, frozenset[str]] = {
    "device": frozenset({"width", "height", "fps"}),
    "file": frozenset({"loop"}),
    "sim": frozenset({"fps", "seed", "realtime", "start_ns"}),
}


@dataclass(frozen=True, slots=True)
class SourceSpec:
    """A parsed frame source specification (see the module docstring)."""

    kind: SourceKind
    target: str  # device index or path, video file path, scenario path ("" = demo)
    options: tuple[tuple[str, str], ...] = ()

    def option(self, key: str) -> str | None:
        return dict(self.options).get(key)

    def number(self, key: str, default: float) -> float:
        text = self.option(key)
        if text is None:
            return default
        try:
            value = float(text)
        except ValueError as exc:
            raise SourceSpecError(f"{key}={text!r} is not a number") from exc
        if not (value >= 0 if key == "seed" else value > 0):
            raise SourceSpecError(f"{key} must be positive, got {text!r}")
        return value

    def flag(self, key: str, default: bool) -> bool:
        text = self.option(key)
        return default if text is None else text.lower() not in ("0", "false", "no", "off")

    def integer(self, key: str) -> int | None:
        """An integer option (``start_ns``: a float would lose the nanoseconds), or None."""
        text = self.option(key)
        if text is None:
            return None
        try:
            return int(text)
        except ValueError as exc:
            raise SourceSpecError(f"{key}={text!r} is not an integer") from exc


def _with_options(kind: SourceKind, target: str, query: str, spec: str) -> SourceSpec:
    options = tuple((k, v[-1]) for k, v in parse_qs(query, keep_blank_values=True).items())
    unknown = {k for k, _ in options} - _QUERY_KEYS[kind]
    if unknown:
        allowed = ", ".join(sorted(_QUERY_KEYS[kind]))
        raise SourceSpecError(f"unknown option(s) {sorted(unknown)} in {spec!r}; {kind}: {allowed}")
    parsed = SourceSpec(kind, target, options)
    for key in ("width", "height", "fps", "seed"):
        parsed.number(key, 1.0)  # validate numbers now, not at open time
    parsed.integer("start_ns")
    return parsed


def parse_source(spec: str) -> SourceSpec:
    """Parse ``spec`` without opening anything; raises :class:`SourceSpecError`."""
    spec = spec.strip()
    if not spec:
        raise SourceSpecError("empty frame source")
    if spec.isdigit() or spec.startswith("/dev/"):
        return SourceSpec("device", spec)
    url = urlparse(spec)
    if url.scheme in ("sim", "device", "file"):
        kind: SourceKind = url.scheme  # type: ignore[assignment]
        return _with_options(kind, unquote(url.path), url.query, spec)
    if url.scheme and len(url.scheme) > 1:  # "C:" style drive letters are paths
        raise SourceSpecError(f"unknown frame source scheme {url.scheme!r} in {spec!r}")
    return SourceSpec("file", spec)


def _check_spec(value: str) -> str:
    try:
        parse_source(value)
    except SourceSpecError as exc:
        raise ValueError(str(exc)) from exc
    return value


# A settings field holding a source spec: a malformed one is rejected when the settings load
# (exit 2), before any device is touched.
SourceSpecStr = Annotated[str, AfterValidator(_check_spec)]


def _open_sim(spec: SourceSpec, params: SimCameraParams) -> SimCameraSource:
    try:
        scenario = load_scenario(spec.target) if spec.target else DEMO_SCENARIO
    except ScenarioError as exc:
        raise SourceOpenError(str(exc)) from exc
    camera = SimCamera(scenario, params, seed=int(spec.number("seed", 0)))
    fps = spec.number("fps", DEFAULT_SIM_FPS)
    realtime = spec.flag("realtime", True)
    offset_s = (
        _sim_offset_s(scenario, spec.integer("start_ns"), time.time_ns()) if realtime else 0.0
    )
    return SimCameraSource(camera, fps=fps, realtime=realtime, t_offset_s=offset_s)


def _sim_offset_s(scenario: Scenario, start_ns: int | None, wall_ns: int) -> float:
    """Scenario time [s] of the first frame, read right after opening.

    With ``start_ns`` every simulator counts scenario time from that shared Unix instant (a
    negative time before it holds the first segment); without it a looping session starts
    where it stands on the wall clock (services.scenario.loop_phase_s), like the force sensor.
    """
    if start_ns is None:
        return loop_phase_s(scenario, wall_ns)
    return (wall_ns - start_ns) / 1e9


def _open_device(spec: SourceSpec) -> CaptureSource:
    if not spec.target:
        raise SourceSpecError("device: needs an index or a path, e.g. device:0")
    props = {
        prop: spec.number(key, 0.0)
        for key, prop in (
            ("width", cv2.CAP_PROP_FRAME_WIDTH),
            ("height", cv2.CAP_PROP_FRAME_HEIGHT),
            ("fps", cv2.CAP_PROP_FPS),
        )
        if spec.option(key) is not None
    }
    target: int | str = int(spec.target) if spec.target.isdigit() else spec.target
    return CaptureSource(target, properties=props)


def open_source(spec: str | SourceSpec, sim_params: SimCameraParams | None = None) -> FrameSource:
    """Open the frame source named by ``spec`` (see the module docstring for the forms)."""
    parsed = parse_source(spec) if isinstance(spec, str) else spec
    if parsed.kind == "sim":
        return _open_sim(parsed, sim_params or SimCameraParams())
    if parsed.kind == "device":
        return _open_device(parsed)
    return CaptureSource(str(Path(parsed.target)), loop=parsed.flag("loop", False), finite=True)
