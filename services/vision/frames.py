"""Frame sources behind one interface: a camera device, a video file, the simulated camera.

This is the I/O edge of the vision service (it opens devices and, for the simulated camera,
paces on a clock); the measurement itself is in :mod:`services.vision.step_length`.

Source specifications accepted by :func:`open_source`:

=================================  ==========================================================
``0``, ``2``, ``device:0``         camera device index for ``cv2.VideoCapture(int)``
``/dev/video0``, ``device:/dev/…`` a V4L2 device path
``file:///abs/clip.mp4``           a video file (``?loop=1`` restarts at the end)
``clip.mp4`` (any other string)    a video file path, relative or absolute
``sim:SCENARIO.yaml``              the simulated camera playing that scenario at 30 fps;
                                   query keys ``fps`` (frame rate, Hz), ``seed`` (noise seed),
                                   ``realtime`` (0 renders as fast as read, for tests)
``sim:``                           the simulated camera on :data:`DEMO_SCENARIO`, a looping
                                   100→500→100 mm sweep
=================================  ==========================================================

``read()`` returns an H×W×3 ``uint8`` BGR frame, or None when there is no frame: the end of
a file, a camera that stopped delivering. Opening a source that cannot be opened raises
:class:`SourceOpenError` (the service maps it to exit code 3).
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from urllib.parse import parse_qs, unquote, urlparse

import cv2
import numpy as np

from services.scenario import Scenario, ScenarioError, load_scenario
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
    """A ``cv2.VideoCapture`` on a device index, a device path or a video file."""

    def __init__(self, target: int | str, loop: bool = False) -> None:
        self._target = target
        self._loop = loop
        self._capture = cv2.VideoCapture(target)
        if not self._capture.isOpened():
            self._capture.release()
            raise SourceOpenError(f"cannot open video source {target!r}")

    def read(self) -> np.ndarray | None:
        ok, frame = self._capture.read()
        if not ok and self._loop:
            # A file at its end: rewind once and retry; a device does not loop.
            self._capture.set(cv2.CAP_PROP_POS_FRAMES, 0)
            ok, frame = self._capture.read()
        return frame if ok else None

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
    ) -> None:
        if not fps > 0:
            raise SourceSpecError(f"fps must be positive, got {fps}")
        self._camera = camera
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
        return self._camera.frame_at(index * self._period_s).frame_bgr

    def close(self) -> None:
        self._closed = True


def _flag(query: dict[str, list[str]], key: str, default: bool) -> bool:
    values = query.get(key)
    if not values:
        return default
    return values[-1].lower() not in ("0", "false", "no", "off")


def _number(query: dict[str, list[str]], key: str, default: float) -> float:
    values = query.get(key)
    if not values:
        return default
    try:
        return float(values[-1])
    except ValueError as exc:
        raise SourceSpecError(f"{key}={values[-1]!r} is not a number") from exc


def _open_sim(path: str, query: dict[str, list[str]], params: SimCameraParams) -> SimCameraSource:
    try:
        scenario = load_scenario(path) if path else DEMO_SCENARIO
    except ScenarioError as exc:
        raise SourceOpenError(str(exc)) from exc
    seed = int(_number(query, "seed", 0))
    camera = SimCamera(scenario, params, seed=seed)
    fps = _number(query, "fps", DEFAULT_SIM_FPS)
    return SimCameraSource(camera, fps=fps, realtime=_flag(query, "realtime", True))


def _device_target(text: str) -> int | str:
    return int(text) if text.isdigit() else text


def open_source(spec: str, sim_params: SimCameraParams | None = None) -> FrameSource:
    """Open the frame source named by ``spec`` (see the module docstring for the forms)."""
    spec = spec.strip()
    if not spec:
        raise SourceSpecError("empty frame source")
    if spec.isdigit():
        return CaptureSource(int(spec))
    url = urlparse(spec)
    query = parse_qs(url.query)
    if url.scheme == "sim":
        return _open_sim(unquote(url.path), query, sim_params or SimCameraParams())
    if url.scheme == "device":
        return CaptureSource(_device_target(unquote(url.path)))
    if url.scheme == "file":
        return CaptureSource(unquote(url.path), loop=_flag(query, "loop", False))
    if spec.startswith("/dev/"):
        return CaptureSource(spec)
    if url.scheme and len(url.scheme) > 1:  # "C:" style drive letters are paths
        raise SourceSpecError(f"unknown frame source scheme {url.scheme!r} in {spec!r}")
    return CaptureSource(str(Path(spec)))
