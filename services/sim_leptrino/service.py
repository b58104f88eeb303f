"""sim_leptrino: the simulated Leptrino sensor served over TCP, reached by the real driver.

The driver opens ``socket://<host>:<port>`` with pyserial, as it opens ``/dev/ttyACM0`` on
hardware; the data port (the kit's :class:`~services.common.socket_device.SocketDevice`, one
client, a new connection replaces the old one like re-plugging) feeds the bytes to a
:class:`~services.sim_leptrino.sensor.SimSensor` and writes back its replies and, every
``batch_s`` (2 ms), all data frames due by the monotonic clock, in batches as over USB.
Control: a second port (services/sim_leptrino/control.py: ``corrupt N``, ``disconnect``,
``stats``, ...; in-process tests call :meth:`SimServer.control`). ``frames_sent`` counts
intact frames put on the wire (the reference for loss figures), so data writes wait for the
client rather than drop. Scenario clock: a looping session starts where it stands on the
wall clock; with ``scenario_start_ns`` (Unix ns of scenario time 0, shared with the other
simulators) the first frame after the first START shows that moment's wall time minus the
start (:func:`~services.sim_leptrino.sensor.align_to_start`). Publishes nothing on the bus
(it only declares liveliness). Config: config/sim_leptrino.yaml (scenario, host, ports, device).
"""

from __future__ import annotations

import logging
import threading
import time

from pydantic import Field

from services.common.bus import Bus
from services.common.runner import DeviceUnavailable, main_for
from services.common.settings import ConfigError, ServiceSettings, resolve_config_file
from services.common.socket_device import SocketDevice
from services.scenario import ScenarioError, load_scenario, loop_phase_s
from services.sim_leptrino.control import ControlPort
from services.sim_leptrino.sensor import SimSensor, SimSensorParams, align_to_start

NAME = "sim_leptrino"
SUBSCRIBES = ()
PUBLISHES = ()

log = logging.getLogger("lfr.sim_leptrino")
BATCH_S = 0.002  # pacing tick [s]: frames go out in batches of about rate x batch_s


class SimServer:
    """Serves one :class:`SimSensor` on a data port (one client at a time) and a control port."""

    def __init__(
        self,
        device: SimSensor,
        host: str = "127.0.0.1",
        port: int = 0,
        control_port: int = 0,
        batch_s: float = BATCH_S,
        scenario_start_ns: int | None = None,  # Unix ns of scenario time 0; None: keep offset
    ) -> None:
        self.device = device
        self.batch_s = batch_s
        self._start_ns = scenario_start_ns  # None once aligned
        self._lock = threading.Lock()  # the device is shared with in-process control calls
        self._kick = False
        self._data = SocketDevice(host, port, lossy=False, on_drop=self._replugged)
        self._ctl = ControlPort(host, control_port, self.control)
        self.port, self.control_port = self._data.port, self._ctl.port
        self.url = self._data.url  # what the driver opens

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
        self._data.close()
        self._ctl.close()

    def _tick(self) -> None:
        for sock in self._data.wait(self.batch_s, self._ctl.sockets()):
            self._ctl.on_readable(sock)
        with self._lock:
            self._data.accept()
            if data := self._data.read():
                self._on_client_bytes(data)
            if self._kick:
                self._kick = False
                self._data.drop()
            if self._data.client is not None:
                self._data.write(self.device.stream(time.monotonic_ns()))

    def _on_client_bytes(self, data: bytes) -> None:
        was_streaming = self.device.streaming
        self._data.write(self.device.receive(data, time.monotonic_ns()))
        # Only the first START aligns: frame 0 goes out now, so it shows (now - start). Later
        # STARTs continue where the stream stopped, as the device model does.
        if self.device.streaming and not was_streaming and self._start_ns is not None:
            t_s = align_to_start(self.device, self._start_ns, time.time_ns())
            self._start_ns = None
            log.info("scenario time %.3f s at the first frame", t_s)

    def _replugged(self) -> None:
        self.device.streaming = False  # a re-plugged sensor starts idle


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
    batch_s: float = Field(
        default=BATCH_S,
        gt=0,
        le=0.1,
        description="Frames due go out every batch_s [s], in batches as over USB",
    )
    device: SimSensorParams = Field(default_factory=SimSensorParams, description="Device model")


def serve(settings: SimLeptrinoSettings, bus: Bus, stop: threading.Event) -> None:
    """Serve the simulated sensor until ``stop``; the bus (liveliness only) goes unused."""
    try:
        scenario = load_scenario(resolve_config_file(settings.scenario))
    except ScenarioError as exc:
        raise ConfigError(str(exc)) from exc
    try:
        # Start where the looping session stands on the wall clock, like the other simulators.
        device = SimSensor(scenario, settings.device, loop_phase_s(scenario, time.time_ns()))
        s = settings
        server = SimServer(device, s.host, s.port, s.control_port, s.batch_s, s.scenario_start_ns)
    except OSError as exc:
        raise DeviceUnavailable(f"cannot listen on {settings.host}: {exc}") from exc
    log.info("serving %s, control port %d", server.url, server.control_port)
    server.serve(stop)


main = main_for(NAME, SimLeptrinoSettings, serve)

if __name__ == "__main__":
    main()
