"""gateway: the bus <-> follower serial link (protocol in docs/protocol.md).

Subscribes: motion/command (MotionCommand), forwarded as MOTION_COMMAND frames while within
deadline and in order; STOP when the stream ends or goes stale (services/gateway/link.py).
Publishes: follower/ranges, follower/state, follower/obstacle per TELEMETRY frame
(services/gateway/telemetry.py); follower/link (DeviceStatus) on every link change and every
``status_period_s``. Config: config/gateway.yaml — ``port_url`` (``/dev/ttyACM0`` at 115200
on hardware, ``socket://host:port`` in the sim), ``link`` timing, ``obstacle`` filter. The
port (port.py) is polled between ``bus.wait(poll_s)`` calls; the decisions are session.py's.
"""

from __future__ import annotations

import threading
from functools import partial

import serial
from pydantic import Field

from schemas.messages import DeviceState, MotionCommand
from schemas.topics import FOLLOWER_LINK, FOLLOWER_STATE, MOTION_COMMAND, OBSTACLE, RANGES
from services import supervisor as sv
from services.common.bus import Bus, Inbox
from services.common.clock import now_ns
from services.common.device_status import StatusPublisher
from services.common.runner import main_for
from services.common.settings import ServiceSettings
from services.gateway import link as lk
from services.gateway import obstacle as ob
from services.gateway import protocol as pr
from services.gateway import telemetry as tm
from services.gateway.port import OPEN_ERRORS, PORT_ERRORS, close_port, open_port
from services.gateway.session import GatewaySession

NAME = "gateway"
SUBSCRIBES = (MOTION_COMMAND,)
PUBLISHES = (RANGES, FOLLOWER_STATE, OBSTACLE, FOLLOWER_LINK)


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


class _Gateway:
    """The shell's mutable holder: the port, the publishers and the sans-IO session."""

    def __init__(self, settings: GatewaySettings, bus: Bus) -> None:
        self.settings = s = settings
        self.port: serial.SerialBase | None = None
        self.session = GatewaySession(settings.link, settings.obstacle)
        self.ranges = bus.publisher(RANGES)
        self.state = bus.publisher(FOLLOWER_STATE)
        self.obstacle = bus.publisher(OBSTACLE)
        self.status = StatusPublisher(bus, FOLLOWER_LINK, s.port_url, s.status_period_s)
        self.opener = partial(open_port, s.port_url, s.baudrate, s.write_timeout_s)

    def open_port(self, now: int) -> None:
        try:
            self.port = self.opener()
            self.session.opened(now)
        except OPEN_ERRORS as exc:
            self.session.open_failed(now, f"open failed: {exc}")
        self.publish_status(now)

    def send(self, frame: pr.Frame, now: int) -> None:
        wire = self.session.wire(frame)
        if self.port is None or wire is None:
            return
        try:
            self.port.write(wire)
        except PORT_ERRORS as exc:
            self.session.write_failed(now, f"write failed: {exc}")
            return self.publish_status(now)
        self.session.wrote()

    def read(self, now: int) -> None:
        if self.port is None:
            return
        try:
            data = self.port.read(4096)
        except PORT_ERRORS as exc:
            self.session.lost(now, f"read failed: {exc}")
            return self.publish_status(now)
        telemetry, changed = self.session.receive(data, now)
        if changed:
            self.publish_status(now)
        for t, est in telemetry:
            self.ranges.put(tm.ranges_message(t, self.ranges.header(now)))
            self.state.put(tm.follower_state(t, self.state.header(now)))
            self.obstacle.put(tm.obstacle_message(est, self.obstacle.header(now)))

    def tick(self, now: int) -> None:
        close, announce = self.session.check(now)
        if announce:
            self.publish_status(now)
        if close:
            if self.port is not None:
                close_port(self.port, self.settings.port_url)
                self.port = None
            self.session.closed(now)
            self.publish_status(now)
        if sv.should_open(self.session.link, now):
            self.open_port(now)
        if (stop := self.session.stale_stop(now)) is not None:
            self.send(stop, now)
        if self.status.due(now):
            self.publish_status(now)

    def publish_status(self, now: int, state: DeviceState | None = None) -> None:
        s = self.session
        self.status.put(state or s.state, s.link.reason, s.counters(), now)

    def shutdown(self) -> None:
        self.send(pr.StopFrame(pr.StopReason.SHUTDOWN), now := now_ns())
        if self.port is not None:
            close_port(self.port, self.settings.port_url)
        self.publish_status(now, "stopped")


def serve(settings: GatewaySettings, bus: Bus, stop: threading.Event) -> None:
    commands: Inbox[MotionCommand] = bus.subscribe(MOTION_COMMAND)
    gw = _Gateway(settings, bus)
    try:
        while not stop.is_set():
            bus.wait(settings.poll_s)
            now = now_ns()
            for received in commands.poll():
                if (frame := gw.session.command(received.msg, now)) is not None:
                    gw.send(frame, now)
            gw.read(now)
            gw.tick(now)
    finally:
        gw.shutdown()


main = main_for(NAME, GatewaySettings, serve)

if __name__ == "__main__":
    main()
