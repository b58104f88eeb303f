"""leader_sensor: Leptrino grip force/torque capture (the paper's section 2.3 force input).

Subscribes: operator/zero_force (ZeroRequest) — re-zero over the requested sample count.
Publishes: leader/force (ForceSample) for every sensor frame (1.2 kHz) or one per
``processing.decimation`` frames, zeroed on the host, status bits carried and ``valid``
false on a calibration or sensor error; leader/force_status (DeviceStatus) on every link
change and every ``status_period_s``, with the decoder and session counters.
Config: config/leader_sensor.yaml — ``port`` (a pyserial URL: ``/dev/ttyACM0`` on hardware,
``socket://sim_leptrino:5760`` in the sim), ``session`` (start-up timing, retries),
``processing`` (zeroing, decimation), back-off limits.

A lost port, a refused start-up or a stalled stream publishes ``reconnecting`` with the
reason the moment it is seen, then closes the port (closing a ``socket://`` port sleeps
0.3 s inside pyserial, which must not delay the news), and retries with exponential back-off;
no forces are published meanwhile, so downstream inputs go stale and the estimator stops the
robot. When the same sensor (same serial number) comes back, its zero offset is kept: the
operator may be holding the grip, and zeroing under load would hide the push. A different
sensor, or the first connection, zeroes afresh; so does a request on operator/zero_force.
Header stamps are Unix-epoch times derived from the driver's monotonic frame stamps.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field

from pydantic import Field

from schemas.messages import DeviceState, DeviceStatus, ForceSample, SensorStatus, ZeroRequest
from schemas.topics import FORCE, FORCE_STATUS, ZERO_FORCE
from services.common.bus import Bus, Inbox, Publisher
from services.common.clock import now_ns
from services.common.runner import main_for
from services.common.settings import ServiceSettings
from services.leader_sensor import leptrino as lp
from services.leader_sensor.driver import (
    LeptrinoDriver,
    PortLost,
    StampedFrame,
    StartCancelled,
    open_port,
)
from services.leader_sensor.processing import Pipeline, ProcessingParams, Sample
from services.leader_sensor.session import Backoff, SessionError, SessionParams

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


def force_sample(pub: Publisher[ForceSample], s: Sample, stamp_ns: int, n: int) -> ForceSample:
    """A zeroed, decimated sample as the wire message (``n`` raw frames behind it)."""
    st = lp.SensorStatus(s.status)
    return ForceSample(
        header=pub.header(stamp_ns),
        fx_n=s.values[0], fy_n=s.values[1], fz_n=s.values[2],
        mx_nm=s.values[3], my_nm=s.values[4], mz_nm=s.values[5],
        status=SensorStatus(
            calibration_error=st.calibration_error,
            sensor_error=st.sensor_error,
            over_rated_load=st.over_rated,
        ),
        valid=not st.fault,
        samples_averaged=n,
    )  # fmt: skip


@dataclass
class _Capture:
    """The shell's mutable holder: publishers, counters and the per-connection pipeline."""

    settings: LeaderSensorSettings
    bus: Bus
    counters: dict[str, int] = field(default_factory=dict)
    closed: dict[str, int] = field(default_factory=dict)  # link counters of past connections
    zero: tuple[str, lp.Six] | None = None  # (sensor serial, offset) kept across reconnects
    last_status_ns: int = 0
    reported: BaseException | None = None  # the fault already announced as reconnecting

    def __post_init__(self) -> None:
        self.zero_in: Inbox[ZeroRequest] = self.bus.subscribe(ZERO_FORCE)
        self.force: Publisher[ForceSample] = self.bus.publisher(FORCE)
        self.status: Publisher[DeviceStatus] = self.bus.publisher(FORCE_STATUS)
        self.counters = dict.fromkeys(("frames", "published", "reconnects", "zero_requests"), 0)
        p = self.settings.processing
        self.per_sample = p.decimation if p.decimation_mode == "mean" else 1

    def publish_status(self, state: DeviceState, detail: str = "") -> None:
        self.last_status_ns = now_ns()
        msg = DeviceStatus(header=self.status.header(self.last_status_ns),
                           device=self.settings.port[:128], state=state,
                           detail=detail[:512], counters=dict(self.counters))  # fmt: skip
        self.status.put(msg)

    def run_connection(self, stop: threading.Event, backoff: Backoff) -> None:
        """Open, start and stream until ``stop`` or a fault (raised to the caller)."""
        s = self.settings
        self.publish_status("starting", f"opening {s.port}")
        driver = LeptrinoDriver(open_port(s.port, s.read_timeout_s), s.session)
        try:
            try:
                info, rated = driver.start(s.startup_timeout_s, stop.is_set)
                backoff.reset()
                self.publish_status("ok", f"{info.model} {info.serial} fw {info.firmware}, "
                                    f"rated {rated.all}, output {info.output_rate}")  # fmt: skip
                self._stream(driver, info.serial, rated, stop)
            except (PortLost, SessionError) as exc:
                # Say so when it is seen; the port closes after (see the module docstring).
                self._merge_counters(driver)
                self.link_down(exc)
                raise
        finally:
            driver.close()
            link = _link_counts(driver)
            self.closed = {k: self.closed.get(k, 0) + v for k, v in link.items()}
            self.counters.update(self.closed)

    def link_down(self, exc: BaseException) -> None:
        """Count a link fault and publish ``reconnecting`` for it, once."""
        if exc is self.reported:
            return
        self.reported = exc
        self.counters["reconnects"] += 1
        self.publish_status("reconnecting", f"{type(exc).__name__}: {exc}")

    def _stream(
        self, driver: LeptrinoDriver, serial: str, rated: lp.RatedValues, stop: threading.Event
    ) -> None:
        pipeline = Pipeline(self.settings.processing)
        if self.zero is not None and self.zero[0] == serial:
            pipeline.zeroer.restore(self.zero[1])
        offset_ns = now_ns() - time.monotonic_ns()  # monotonic frame stamps → epoch
        try:
            while not stop.is_set():
                for stamped in driver.read():
                    self._on_frame(pipeline, stamped, rated, offset_ns)
                self._on_zero_requests(pipeline)
                if now_ns() - self.last_status_ns > self.settings.status_period_s * 1e9:
                    self._merge_counters(driver)
                    self.publish_status("ok")
        finally:
            if pipeline.zeroer.offset is not None:
                self.zero = (serial, pipeline.zeroer.offset)

    def _on_frame(
        self, pipeline: Pipeline, f: StampedFrame, rated: lp.RatedValues, offset_ns: int
    ) -> None:
        self.counters["frames"] += 1
        values = lp.counts_to_si(f.frame.counts, rated)
        raw = Sample(f.mono_ns, self.counters["frames"], values, f.frame.status.raw)
        out = pipeline.push(raw)
        if out is not None:
            self.force.put(force_sample(self.force, out, out.stamp_ns + offset_ns, self.per_sample))
            self.counters["published"] += 1

    def _on_zero_requests(self, pipeline: Pipeline) -> None:
        for received in self.zero_in.poll():
            self.counters["zero_requests"] += 1
            pipeline.zeroer.request(received.msg.samples)

    def _merge_counters(self, driver: LeptrinoDriver) -> None:
        link = _link_counts(driver)
        self.counters.update({k: self.closed.get(k, 0) + v for k, v in link.items()})
        self.counters["invalid_bus_messages"] = self.zero_in.invalid


def _link_counts(driver: LeptrinoDriver) -> dict[str, int]:
    d, ss = driver.session.decoder.stats, driver.session.stats
    return {"rejected_bcc": d.bad_bcc, "rejected_length": d.bad_length,
            "rejected_escape": d.bad_escape, "truncated": d.truncated, "overlong": d.overlong,
            "garbage_bytes": d.garbage_bytes, "ignored_frames": ss.ignored_frames,
            "naks": ss.naks, "resends": ss.resends}  # fmt: skip


def serve(settings: LeaderSensorSettings, bus: Bus, stop: threading.Event) -> None:
    """Capture forces until ``stop``, reconnecting with back-off on any link fault."""
    cap = _Capture(settings, bus)
    backoff = Backoff(settings.backoff_initial_s, settings.backoff_max_s)
    while not stop.is_set():
        try:
            cap.run_connection(stop, backoff)
        except StartCancelled:
            break
        except (PortLost, SessionError) as exc:
            cap.link_down(exc)  # a no-op when run_connection announced it already
            delay = backoff.next_delay()
            log.warning("force sensor link down (%s); retry in %.1f s", exc, delay)
            stop.wait(delay)
    cap.publish_status("stopped")


main = main_for(NAME, LeaderSensorSettings, serve)

if __name__ == "__main__":
    main()
