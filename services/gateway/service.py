"""gateway: the bus <-> follower serial link (protocol in docs/protocol.md).

Subscribes: motion/command (MotionCommand). Forwards each one still within its deadline as a
MOTION_COMMAND frame, drops late and out-of-order ones, and sends STOP when the stream ends
or goes stale (services/gateway/link.py).
Publishes: follower/ranges, follower/state, follower/obstacle from each TELEMETRY frame;
follower/link (DeviceStatus) on every link change and every ``status_period_s``.
Config: config/gateway.yaml — ``port_url`` (``/dev/ttyACM0`` at 115200 on hardware,
``socket://host:port`` in the sim), timing (``link``) and the obstacle filter (``obstacle``).

The serial port is opened non-blocking (``timeout=0``) and polled from the service thread,
which otherwise sleeps in ``bus.wait`` until a command arrives or ``poll_s`` passes; a lost
port is closed and reopened with back-off, the link status saying why.
"""

from __future__ import annotations

import logging
import socket
import threading
from dataclasses import dataclass, field
from typing import cast

import serial
from pydantic import Field

from schemas.messages import (
    DeviceState,
    DeviceStatus,
    FollowerState,
    Header,
    MotionCommand,
    ObstacleReading,
    ObstacleState,
    RangeReading,
    RangeReadings,
    SensorPosition,
)
from schemas.topics import FOLLOWER_LINK, FOLLOWER_STATE, MOTION_COMMAND, OBSTACLE, RANGES
from services.common.bus import Bus, Inbox, Publisher
from services.common.clock import now_ns
from services.common.runner import main_for
from services.common.settings import ServiceSettings
from services.gateway import link as lk
from services.gateway import obstacle as ob
from services.gateway import protocol as pr

NAME = "gateway"
SUBSCRIBES = (MOTION_COMMAND,)
PUBLISHES = (RANGES, FOLLOWER_STATE, OBSTACLE, FOLLOWER_LINK)

log = logging.getLogger("lfr.gateway")

_OUTRIGGER = {"hold": pr.Outrigger.HOLD, "retract": pr.Outrigger.RETRACT,
              "deploy": pr.Outrigger.DEPLOY}  # fmt: skip
_STATE: dict[lk.Phase, DeviceState] = {
    lk.Phase.WAITING_FOR_READY: "starting",
    lk.Phase.RUNNING: "ok",
    lk.Phase.LOST: "fault",
    lk.Phase.RECONNECTING: "reconnecting",
}


class GatewaySettings(ServiceSettings):
    port_url: str = Field(default="/dev/ttyACM0", description="pyserial URL of the follower")
    baudrate: int = Field(default=115200, gt=0, description="Serial speed [bd]")
    # pyserial's socket:// write raises "Write timeout" after a *successful* send if the
    # thread was descheduled longer than this, so keep it well above scheduling stalls.
    write_timeout_s: float = Field(default=0.5, gt=0, description="Serial write timeout [s]")
    poll_s: float = Field(default=0.002, gt=0, le=0.05, description="Serial poll period [s]")
    status_period_s: float = Field(default=1.0, gt=0, description="follower/link period [s]")
    link: lk.LinkParams = Field(default_factory=lk.LinkParams, description="Link timing")
    obstacle: ob.ObstacleParams = Field(
        default_factory=ob.ObstacleParams, description="Approach-velocity filter"
    )


def frame_from_command(msg: MotionCommand) -> pr.MotionFrame:
    """Bus set-points [m/s] to the wire frame [mm/s]."""
    flags = pr.CommandFlags.EMERGENCY_STOP if msg.emergency_stop else pr.CommandFlags.NONE
    return pr.MotionFrame(msg.left_wheel_mps * 1000.0, msg.right_wheel_mps * 1000.0,
                          msg.lift_mps * 1000.0, msg.arm_mps * 1000.0,
                          _OUTRIGGER[msg.outrigger], flags)  # fmt: skip


def range_readings(t: pr.TelemetryFrame) -> tuple[RangeReading, ...]:
    return tuple(
        RangeReading(
            position=cast(SensorPosition, pos),
            range_mm=r,
            range_status=s,
            distance_m=r / 1000.0 if ob.is_valid_range(r, s) else None,
        )
        for pos, r, s in zip(pr.SENSOR_POSITIONS, t.ranges_mm, t.range_status, strict=True)
    )


def follower_state(t: pr.TelemetryFrame, header: Header) -> FollowerState:
    """TELEMETRY [mm, mm/s] to the bus state [m, m/s], fault bits also by name."""
    names = tuple(f.name for f in pr.Fault if f and f in t.faults and f.name)
    return FollowerState(
        header=header,
        left_wheel_mps=t.left_wheel_mm_s / 1000.0,
        right_wheel_mps=t.right_wheel_mm_s / 1000.0,
        lift_position_m=t.lift_position_mm / 1000.0,
        arm_position_m=t.arm_position_mm / 1000.0,
        outriggers_deployed=t.outrigger is pr.OutriggerState.DEPLOYED,
        watchdog_tripped=pr.Fault.WATCHDOG_TRIPPED in t.faults,
        fault_bits=int(t.faults),
        faults=names,
        uptime_ms=t.uptime_ms,
    )


def obstacle_readings(est: tuple[ob.SensorEstimate, ...]) -> tuple[ObstacleReading, ...]:
    return tuple(
        ObstacleReading(
            position=cast(SensorPosition, e.position),
            distance_m=e.distance_m,
            approach_velocity_mps=e.approach_velocity_mps,
        )
        for e in est
    )


def _no_delay(port: serial.SerialBase) -> None:
    """Turn Nagle off on a ``socket://`` port (the simulator; a tty has no such thing).

    Nagle holds a small write until the previous one is acknowledged, and the follower's own
    TELEMETRY stream puts the receiver into delayed-ACK mode, so without this a command can
    wait ~10-40 ms on loopback. pyserial offers no option for it, hence its ``_socket``.
    """
    sock = getattr(port, "_socket", None)
    if isinstance(sock, socket.socket):
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)


@dataclass
class _Gateway:
    """The shell's mutable holder: the port, the codec and the pure states."""

    settings: GatewaySettings
    bus: Bus
    port: serial.SerialBase | None = None
    decoder: pr.Decoder = field(default_factory=pr.Decoder)
    link: lk.Link = field(default_factory=lk.Link)
    fw: lk.Forwarder = field(default_factory=lk.Forwarder)
    tracker: ob.ObstacleTracker = field(default_factory=ob.ObstacleTracker)
    seq: int = 0
    last_status_ns: int = 0
    telemetry_frames: int = 0
    write_errors: int = 0
    dropped_link_down: int = 0  # commands that came while the link was not running

    def __post_init__(self) -> None:
        self.ranges: Publisher[RangeReadings] = self.bus.publisher(RANGES)
        self.state: Publisher[FollowerState] = self.bus.publisher(FOLLOWER_STATE)
        self.obstacle: Publisher[ObstacleState] = self.bus.publisher(OBSTACLE)
        self.status: Publisher[DeviceStatus] = self.bus.publisher(FOLLOWER_LINK)

    # --- serial ---------------------------------------------------------------------

    def open_port(self, now: int) -> None:
        s = self.settings
        try:
            self.port = serial.serial_for_url(s.port_url, baudrate=s.baudrate, timeout=0,
                                              write_timeout=s.write_timeout_s)  # fmt: skip
        except (serial.SerialException, OSError, ValueError) as exc:
            self.link = lk.on_open_failed(self.link, now, s.link, f"open failed: {exc}")
            self.publish_status(now)
            return
        _no_delay(self.port)
        self.decoder = pr.Decoder()
        self.tracker = ob.ObstacleTracker()
        self.link = lk.on_opened(self.link, now)
        self.publish_status(now)

    def close_port(self, now: int) -> None:
        if self.port is not None:
            try:
                self.port.close()
            except (serial.SerialException, OSError) as exc:
                log.warning("closing %s: %s", self.settings.port_url, exc)
            self.port = None
        self.link = lk.on_closed(self.link, now, self.settings.link)
        self.publish_status(now)

    def send(self, frame: pr.Frame, now: int) -> bool:
        if self.port is None or self.link.phase is not lk.Phase.RUNNING:
            return False
        try:
            self.port.write(pr.encode(frame, self.seq))
        except (serial.SerialException, OSError) as exc:
            self.write_errors += 1
            self.fail(now, f"write failed: {exc}")
            return False
        self.seq = pr.next_seq(self.seq)
        return True

    def read(self, now: int) -> None:
        if self.port is None:
            return
        try:
            data = self.port.read(4096)
        except (serial.SerialException, OSError) as exc:
            self.fail(now, f"read failed: {exc}")
            return
        for decoded in self.decoder.feed(data) if data else ():
            self.on_frame(decoded.frame, now)

    def fail(self, now: int, reason: str) -> None:
        self.link = lk.on_io_error(self.link, now, reason)
        log.warning("link to %s lost: %s", self.settings.port_url, reason)
        self.publish_status(now)

    # --- frames in ------------------------------------------------------------------

    def on_frame(self, frame: pr.Frame, now: int) -> None:
        if isinstance(frame, pr.ReadyFrame):
            self.link = lk.on_ready(self.link, now, frame.protocol_version)
            self.publish_status(now)
        elif isinstance(frame, pr.TelemetryFrame) and self.link.phase is lk.Phase.RUNNING:
            self.link = lk.on_telemetry(self.link, now)
            self.publish_telemetry(frame, now)

    def publish_telemetry(self, t: pr.TelemetryFrame, now: int) -> None:
        self.telemetry_frames += 1
        self.ranges.put(RangeReadings(header=self.ranges.header(now), sensors=range_readings(t)))
        self.state.put(follower_state(t, self.state.header(now)))
        self.tracker, est = ob.update(self.tracker, t.ranges_mm, t.range_status, t.uptime_ms,
                                      self.settings.obstacle)  # fmt: skip
        sensors = obstacle_readings(est)
        self.obstacle.put(ObstacleState(header=self.obstacle.header(now), sensors=sensors))

    # --- commands -------------------------------------------------------------------

    def on_command(self, msg: MotionCommand, now: int) -> None:
        if self.port is None or self.link.phase is not lk.Phase.RUNNING:
            # Not "forwarded": nothing is written before READY, and the count must say so.
            self.dropped_link_down += 1
            return
        self.fw, forward = lk.on_command(
            self.fw, msg.header.stamp_ns, msg.deadline_ns, now, self.settings.link
        )
        if forward:
            self.send(frame_from_command(msg), now)

    def tick(self, now: int) -> None:
        was = self.link.phase
        self.link = lk.on_check(self.link, now, self.settings.link)
        if self.link.phase is lk.Phase.LOST:
            if was is not lk.Phase.LOST:
                # Say so before closing: closing a socket:// port can sleep for 0.3 s.
                self.publish_status(now)
            self.close_port(now)
        if lk.should_open(self.link, now):
            self.open_port(now)
        if self.link.phase is lk.Phase.RUNNING:
            self.fw, stop = lk.on_tick(self.fw, now, self.settings.link)
            if stop:
                self.send(pr.StopFrame(pr.StopReason.STREAM_STALE), now)
        if now - self.last_status_ns >= self.settings.status_period_s * 1e9:
            self.publish_status(now)

    # --- status ---------------------------------------------------------------------

    def counters(self) -> dict[str, int]:
        c = {f"rejected_{r.value}": n for r, n in self.decoder.rejected.items()}
        return c | {
            "frames_accepted": self.decoder.accepted, "telemetry": self.telemetry_frames,
            "forwarded": self.fw.forwarded, "dropped_late": self.fw.dropped_late,
            "dropped_stale": self.fw.dropped_stale, "dropped_future": self.fw.dropped_future,
            "dropped_reordered": self.fw.dropped_reordered, "stops_sent": self.fw.stops_sent,
            "reconnects": self.link.reconnects, "write_errors": self.write_errors,
            "dropped_link_down": self.dropped_link_down,
        }  # fmt: skip

    def publish_status(self, now: int, state: DeviceState | None = None) -> None:
        self.last_status_ns = now
        self.status.put(DeviceStatus(
            header=self.status.header(now), device=self.settings.port_url,
            state=state or _STATE[self.link.phase], detail=self.link.reason[:512],
            counters=self.counters(),
        ))  # fmt: skip

    def shutdown(self) -> None:
        now = now_ns()
        self.send(pr.StopFrame(pr.StopReason.SHUTDOWN), now)
        if self.port is not None:
            self.port.close()
        self.publish_status(now, "stopped")


def serve(settings: GatewaySettings, bus: Bus, stop: threading.Event) -> None:
    commands: Inbox[MotionCommand] = bus.subscribe(MOTION_COMMAND)
    gw = _Gateway(settings, bus)
    try:
        while not stop.is_set():
            bus.wait(settings.poll_s)
            now = now_ns()
            for received in commands.poll():
                gw.on_command(received.msg, now)
            gw.read(now)
            gw.tick(now)
    finally:
        gw.shutdown()


main = main_for(NAME, GatewaySettings, serve)

if __name__ == "__main__":
    main()
