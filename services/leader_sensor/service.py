"""leader_sensor: Leptrino grip force/torque capture (the paper's section 2.3 force input).

Subscribes: operator/zero_force (ZeroRequest) — re-zero over the requested sample count.
Publishes: leader/force (ForceSample) for every sensor frame (1.2 kHz) or one per
``processing.decimation`` frames, zeroed on the host, status bits carried, ``valid`` false on
a calibration or sensor error; leader/force_status (DeviceStatus) on every link change and
every ``status_period_s``, with the decoder and session counters. Config:
config/leader_sensor.yaml — ``port`` (pyserial URL: ``/dev/ttyACM0``, in the sim
``socket://sim_leptrino:5760``), ``session`` (start-up), ``processing``, back-off limits.

A lost port, a refused start-up or a stalled stream publishes ``reconnecting`` with the
reason the moment it is seen, then closes the port (closing a ``socket://`` port sleeps
0.3 s inside pyserial, which must not delay the news), and retries with back-off
(services/supervisor.py); no forces meanwhile, so downstream inputs go stale and the
estimator stops the robot. The same sensor coming back keeps its zero offset (capture.py).
Header stamps are Unix-epoch times derived from the driver's monotonic frame stamps.
"""

from __future__ import annotations

import logging
import threading
import time

from pydantic import Field

from schemas.messages import DeviceState, ZeroRequest
from schemas.topics import FORCE, FORCE_STATUS, ZERO_FORCE
from services import supervisor as sv
from services.common.bus import Bus, Inbox
from services.common.clock import now_ns
from services.common.device_status import StatusPublisher
from services.common.runner import main_for
from services.common.settings import ServiceSettings
from services.leader_sensor import leptrino as lp
from services.leader_sensor.capture import Capture, force_sample, started_detail
from services.leader_sensor.driver import LeptrinoDriver, PortLost, StartCancelled, open_port
from services.leader_sensor.processing import ProcessingParams
from services.leader_sensor.session import SensorSession, SessionError, SessionParams

NAME = "leader_sensor"
SUBSCRIBES = (ZERO_FORCE,)
PUBLISHES = (FORCE, FORCE_STATUS)

log = logging.getLogger("lfr.leader_sensor")


class LeaderSensorSettings(ServiceSettings):
    """Port, timing and processing of the force capture."""

    port: str = Field(default="/dev/ttyACM0", description="pyserial URL of the Leptrino sensor")
    read_timeout_s: float = Field(default=0.005, gt=0, le=0.1, description="Port read wait [s]")
    startup_timeout_s: float = Field(default=10.0, gt=0, description="Whole start-up limit [s]")
    status_period_s: float = Field(default=1.0, gt=0, description="force_status period [s]")
    backoff_initial_s: float = Field(default=0.2, gt=0, description="First reconnect delay [s]")
    backoff_max_s: float = Field(default=5.0, gt=0, description="Longest reconnect delay [s]")
    session: SessionParams = Field(default_factory=SessionParams, description="Start-up")
    processing: ProcessingParams = Field(
        default_factory=ProcessingParams, description="Zeroing and decimation"
    )


class _Leader:
    """The shell's mutable holder: bus ends, the link supervisor and the capture core."""

    def __init__(self, settings: LeaderSensorSettings, bus: Bus) -> None:
        self.settings = s = settings
        self.zero_in: Inbox[ZeroRequest] = bus.subscribe(ZERO_FORCE)
        self.force = bus.publisher(FORCE)
        self.status = StatusPublisher(bus, FORCE_STATUS, s.port, s.status_period_s)
        self.capture = Capture(s.processing)
        self.backoff = sv.Backoff(s.backoff_initial_s, s.backoff_max_s)
        self.link = sv.Link()
        self.session: SensorSession | None = None  # the open connection's, for its counters

    def publish_status(self, state: DeviceState, detail: str = "") -> None:
        extra = {"reconnects": self.link.reconnects, "invalid_bus_messages": self.zero_in.invalid}
        self.status.put(state, detail, self.capture.merged(self.session) | extra)

    def run_connection(self, stop: threading.Event) -> None:
        """Open, start and stream until ``stop`` or a fault (raised to the caller)."""
        s = self.settings
        self.link = sv.on_opened(self.link, now_ns())
        self.publish_status("starting", f"opening {s.port}")
        driver = LeptrinoDriver(open_port(s.port, s.read_timeout_s), s.session)
        self.session = driver.session
        try:
            try:
                info, rated = driver.start(s.startup_timeout_s, stop.is_set)
                self.link = sv.on_running(self.link, now_ns())
                self.publish_status("ok", started_detail(info, rated))
                self._stream(driver, info.serial, rated, stop)
            except (PortLost, SessionError) as exc:
                # Say so when it is seen; the port closes after (see the module docstring).
                self.link_down(exc)
                raise
        finally:
            driver.close()
            self.capture.connection_closed(driver.session)
            self.session = None

    def link_down(self, exc: BaseException) -> None:
        """Count a link fault and publish ``reconnecting`` for it, once."""
        if self.link.phase is not sv.Phase.LOST:
            self.link = sv.on_lost(self.link, now_ns(), f"{type(exc).__name__}: {exc}")
            self.publish_status("reconnecting", self.link.reason)

    def _stream(
        self, driver: LeptrinoDriver, serial: str, rated: lp.RatedValues, stop: threading.Event
    ) -> None:
        pipeline = self.capture.pipeline(serial)
        offset_ns = now_ns() - time.monotonic_ns()  # monotonic frame stamps → epoch
        try:
            while not stop.is_set():
                for f in driver.read():
                    out = self.capture.frame(pipeline, f.mono_ns, f.frame, rated)
                    if out is not None:
                        header = self.force.header(out.stamp_ns + offset_ns)
                        self.force.put(force_sample(header, out, self.capture.per_sample))
                for received in self.zero_in.poll():
                    self.capture.zero_request(pipeline, received.msg.samples)
                if self.status.due(now_ns()):
                    self.publish_status("ok")
        finally:
            self.capture.keep_zero(serial, pipeline)


def serve(settings: LeaderSensorSettings, bus: Bus, stop: threading.Event) -> None:
    """Capture forces until ``stop``, reconnecting with back-off on any link fault."""
    leader = _Leader(settings, bus)
    while not stop.is_set():
        try:
            leader.run_connection(stop)
        except StartCancelled:
            break
        except (PortLost, SessionError) as exc:
            leader.link_down(exc)  # a no-op when run_connection announced it already
            leader.link = sv.on_closed(leader.link, now_ns(), leader.backoff)
            delay = sv.retry_in_s(leader.link, now_ns())
            log.warning("force sensor link down (%s); retry in %.1f s", exc, delay)
            stop.wait(delay)
    leader.publish_status("stopped")


main = main_for(NAME, LeaderSensorSettings, serve)

if __name__ == "__main__":
    main()
