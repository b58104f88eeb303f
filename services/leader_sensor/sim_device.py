"""sim_leptrino: the simulated Leptrino sensor served over TCP, reached by the real driver.

The driver opens ``socket://<host>:<port>`` with pyserial, exactly as it opens
``/dev/ttyACM0`` on hardware; this server feeds the bytes to a
:class:`~services.leader_sensor.sim_sensor.SimSensor` and writes its replies and paced data
frames back (one client at a time; a new connection replaces the old one, like re-plugging).
Pacing: every ``batch_s`` (2 ms) the server sends all frames due by the monotonic clock, so
frames arrive in batches as they do over USB.

Control channel: a second TCP port taking one ASCII command per line and answering one JSON
line: ``corrupt N``, ``drop N``, ``garbage N``, ``nak N``, ``bad_state N``,
``overload on|off``, ``sensor_error on|off``, ``freeze on|off``, ``disconnect``, ``stats``.
Every reply carries the counters; ``frames_sent`` counts intact data frames put on the wire
(the reference for end-to-end loss figures). In-process tests call :meth:`SimServer.control`.

Scenario clock: by default a looping session starts where it stands on the wall clock
(services.scenario.loop_phase_s). With ``scenario_start_ns`` (Unix time [ns] of scenario time
0, shared with the other simulators) the first data frame after the first START shows the
scenario at that moment's wall time minus the start, so the force sensor, the camera and the
follower play the same moment however late each process came up. Until the start of a
scenario that does not loop nobody holds the grip (zero force plus the scenario's noise): the
driver's host-side zero offset, taken over its first frames, must not swallow the first
segment's force, as it would not on a real sensor zeroed before the operator takes hold.

Publishes nothing on the bus (it only declares liveliness through the runner).
Config: config/sim_leptrino.yaml (scenario file, host, ports, device parameters).
"""

from __future__ import annotations

import json
import logging
import select
import socket
import threading
import time
from dataclasses import dataclass, field

from pydantic import Field

from services.common.bus import Bus
from services.common.runner import DeviceUnavailable, main_for
from services.common.settings import ConfigError, ServiceSettings, resolve_config_file
from services.leader_sensor.sim_sensor import ControlError, SimSensor, SimSensorParams
from services.scenario import Scenario, ScenarioError, Segment, load_scenario, loop_phase_s

NAME = "sim_leptrino"
SUBSCRIBES = ()
PUBLISHES = ()

log = logging.getLogger("lfr.sim_leptrino")


@dataclass
class SimServer:
    """Serves one :class:`SimSensor` on a data port (one client at a time) and a control port."""

    device: SimSensor
    host: str = "127.0.0.1"
    port: int = 0
    control_port: int = 0
    batch_s: float = 0.002  # pacing tick: frames go out in batches of about rate × batch_s
    scenario_start_ns: int | None = None  # Unix ns of scenario time 0; None: keep the offset
    _data: socket.socket = field(init=False)
    _ctl: socket.socket = field(init=False)
    _client: socket.socket | None = field(init=False, default=None)
    _ctl_clients: dict[socket.socket, bytearray] = field(init=False, default_factory=dict)
    _lock: threading.Lock = field(init=False, default_factory=threading.Lock)
    _kick: bool = field(init=False, default=False)
    _aligned: bool = field(init=False, default=False)

    def __post_init__(self) -> None:
        self._data = _listen(self.host, self.port)
        self._ctl = _listen(self.host, self.control_port)
        self.port = self._data.getsockname()[1]
        self.control_port = self._ctl.getsockname()[1]

    @property
    def url(self) -> str:
        """The pyserial URL the driver opens."""
        return f"socket://{self.host}:{self.port}"

    def control(self, line: str) -> dict[str, object]:
        """Apply a control command from this process (thread-safe)."""
        with self._lock:
            if line.strip() == "disconnect":
                self._kick = True  # done by the server thread, which owns the sockets
                return self.device.report()
            return self.device.control(line)

    def serve(self, stop: threading.Event) -> None:
        """Run until ``stop`` is set; closes every socket on the way out."""
        try:
            while not stop.is_set():
                self._tick()
        finally:
            self.close()

    def close(self) -> None:
        """Close all sockets."""
        self._drop_client()
        for sock in (self._data, self._ctl, *self._ctl_clients):
            sock.close()
        self._ctl_clients.clear()

    def _tick(self) -> None:
        readers = [self._data, self._ctl, *self._ctl_clients]
        if self._client is not None:
            readers.append(self._client)
        ready, _, _ = select.select(readers, [], [], self.batch_s)
        for sock in ready:
            self._on_readable(sock)
        with self._lock:
            if self._kick:
                self._kick = False
                self._drop_client()
            if self._client is not None:
                self._send(self.device.stream(time.monotonic_ns()))

    def _on_readable(self, sock: socket.socket) -> None:
        if sock is self._data:
            self._accept_client()
        elif sock is self._ctl:
            conn, _ = self._ctl.accept()
            self._ctl_clients[conn] = bytearray()
        elif sock is self._client:
            self._on_client_bytes()
        elif sock in self._ctl_clients:
            self._on_control_bytes(sock)
        # else: a client replaced earlier in this tick; nothing to read from it.

    def _accept_client(self) -> None:
        conn, peer = self._data.accept()
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        with self._lock:
            self._drop_client()  # one serial port, one user: the newest wins
            self._client = conn
        log.info("client %s connected", peer)

    def _on_client_bytes(self) -> None:
        assert self._client is not None
        try:
            data = self._client.recv(4096)
        except OSError:
            data = b""
        with self._lock:
            if not data:
                self._drop_client()
                return
            was_streaming = self.device.streaming
            self._send(self.device.receive(data, time.monotonic_ns()))
            if self.device.streaming and not was_streaming:
                self._align_scenario(time.time_ns())

    def _align_scenario(self, wall_ns: int) -> None:
        # Only the first START: frame 0 goes out now, so it shows (now - start). Later STARTs
        # continue where the stream stopped, as the device model does.
        if self.scenario_start_ns is None or self._aligned:
            return
        self._aligned = True
        t_s = (wall_ns - self.scenario_start_ns) / 1e9
        if t_s < 0 and not self.device.scenario.loop:
            self.device.scenario = not_gripped_before(self.device.scenario, -t_s)
            self.device.t_offset_s = 0.0
        else:
            self.device.t_offset_s = t_s
        log.info("scenario time %.3f s at the first frame", t_s)

    def _on_control_bytes(self, sock: socket.socket) -> None:
        buf = self._ctl_clients[sock]
        try:
            data = sock.recv(4096)
        except OSError:
            data = b""
        if not data:
            del self._ctl_clients[sock]
            sock.close()
            return
        buf += data
        while b"\n" in buf:
            line, _, rest = bytes(buf).partition(b"\n")
            buf[:] = rest
            sock.sendall((json.dumps(self._control_reply(line)) + "\n").encode())

    def _control_reply(self, line: bytes) -> dict[str, object]:
        try:
            return {"ok": True, **self.control(line.decode("ascii", errors="replace"))}
        except ControlError as exc:
            return {"ok": False, "error": str(exc)}

    def _send(self, data: bytes) -> None:
        if not data or self._client is None:
            return
        try:
            self._client.sendall(data)
        except OSError:
            self._drop_client()

    def _drop_client(self) -> None:
        # Caller holds the lock (or is single-threaded at close).
        if self._client is not None:
            self._client.close()
            self._client = None
            self.device.streaming = False  # a re-plugged sensor starts idle


def not_gripped_before(scenario: Scenario, lead_s: float) -> Scenario:
    """``scenario`` after ``lead_s`` [s] of no grip force (the operator not holding on yet)."""
    idle = Segment(
        label="not_gripped",
        duration_s=lead_s,
        intention="stop",
        force_n=(0.0, 0.0, 0.0),
        step_length_mm=scenario.segments[0].step_length_mm,
    )
    return scenario.model_copy(update={"segments": (idle, *scenario.segments)})


def _listen(host: str, port: int) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind((host, port))
    sock.listen(4)
    return sock


def control_command(host: str, port: int, line: str, timeout_s: float = 2.0) -> dict[str, object]:
    """Send one control line to a running server and return its JSON reply."""
    with socket.create_connection((host, port), timeout=timeout_s) as sock:
        sock.sendall(line.encode("ascii") + b"\n")
        reply = b""
        while not reply.endswith(b"\n"):
            chunk = sock.recv(4096)
            if not chunk:
                break
            reply += chunk
    result: dict[str, object] = json.loads(reply)
    return result


class SimLeptrinoSettings(ServiceSettings):
    """Where the simulated sensor listens and what it plays."""

    scenario: str = Field(
        default="scenarios/sim_default.yaml",
        description="Scenario YAML played as the grip force; relative to the config dir",
    )
    host: str = Field(default="127.0.0.1", description="Listen address (0.0.0.0 under compose)")
    port: int = Field(default=5760, ge=0, le=65535, description="Data (serial) port")
    control_port: int = Field(default=5761, ge=0, le=65535, description="Fault-control port")
    scenario_start_ns: int | None = Field(
        default=None,
        ge=0,
        description="Unix time [ns] of scenario time 0, shared by the simulators; None: loop phase",
    )
    device: SimSensorParams = Field(default_factory=SimSensorParams, description="Device model")


def serve(settings: SimLeptrinoSettings, bus: Bus, stop: threading.Event) -> None:
    """Serve the simulated sensor until ``stop``; the bus is only used for liveliness."""
    del bus
    try:
        scenario = load_scenario(resolve_config_file(settings.scenario))
    except ScenarioError as exc:
        raise ConfigError(str(exc)) from exc
    try:
        # Start where the looping session stands on the wall clock, like the other simulators.
        device = SimSensor(scenario, settings.device, loop_phase_s(scenario, time.time_ns()))
        server = SimServer(
            device,
            settings.host,
            settings.port,
            settings.control_port,
            scenario_start_ns=settings.scenario_start_ns,
        )
    except OSError as exc:
        raise DeviceUnavailable(f"cannot listen on {settings.host}: {exc}") from exc
    log.info("serving %s, control port %d", server.url, server.control_port)
    server.serve(stop)


main = main_for(NAME, SimLeptrinoSettings, serve)

if __name__ == "__main__":
    main()
