"""Simulated Leptrino FFS055YA501U6, the device model: bytes and ``now_ns`` in, bytes out (pure).

:class:`SimSensor` It decodes
commands with the real codec and answers them as SPEC113 §4–7 describe: STOP/START acks,
product info (v1.31 layout with an output-rate field), rated values, filter read/set, the
handshake sample, result 02 for an unknown command, result 01 for a wrong length, and
``DLE NAK`` for a command with a bad BCC. Product info, rated values and filter reads while
streaming are answered with result 04 (bad state) — an assumption consistent with KATAYAMA
retrying on 04; the real unit may behave differently.

Streaming. After START it emits 20-byte data frames at ``rate_hz`` (1.2 kHz, SPEC-PFS080),
frame ``k`` carrying the scenario's operator force at ``t = k / rate_hz`` [s] from the first
START (``services.scenario.noisy_inputs_at``: force plus Gaussian noise and tremor). Forces
become counts through the rated values (500 N, 4 N·m: OPENRDC's figures for this model;
±10000 counts = rated, saturating at ±32000, bit2 set beyond rated). Moments are those of
the grip force applied ``grip_height_m`` above the sensor origin, M = r × F with
r = (0, 0, h): Mx = −h·Fy, My = h·Fx, Mz = 0. The caller paces :meth:`SimSensor.stream`
with a monotonic clock; it returns every frame due since the last call, so frames come in
batches as they do over USB.

Faults (:class:`Faults`, set in-process or over the control channel): ``corrupt`` the next
N frames (one count byte changed after the BCC was computed, so the BCC no longer matches),
``drop`` the next N frames (never sent), ``garbage`` N random non-DLE bytes before the next
batch, ``overload`` / ``sensor_error`` status bits on every frame, ``freeze`` (repeat the last
counts), ``nak`` / ``bad_state`` the next N commands, and ``disconnect`` the client (server).

Scenario clock: :func:`align_to_start` sets where frame 0 stands in the scenario. The TCP
server and process entry point are in ``service``, the control channel in ``control``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from schemas.messages import Behavior
from services.leader_sensor import leptrino as lp
from services.scenario import Scenario, Segment, noisy_inputs_at


class SimDeviceError(Exception):
    """Base of errors raised by the simulated sensor."""


class ControlError(SimDeviceError):
    """A control-channel command that cannot be understood."""


class SimSensorParams(BaseModel):
    """What the simulated unit reports about itself and how it plays the scenario."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    rate_hz: float = Field(default=1200.0, gt=0, le=5000, description="Data frame rate [Hz]")
    rated_force_n: float = Field(default=500.0, gt=0, description="Rated force, all axes [N]")
    rated_moment_nm: float = Field(default=4.0, gt=0, description="Rated moment, all axes [N·m]")
    grip_height_m: float = Field(default=0.005, description="Grip height above origin [m]")
    model: str = Field(default="FFS055YA501U6", max_length=16, description="Product model")
    serial: str = Field(default="SIM00001", max_length=8, description="Serial number")
    firmware: str = Field(default="1.31", max_length=4, description="Firmware version")
    filter_code: int = Field(default=2, ge=0, le=255, description="Digital filter code")
    hands_off_after_start_s: float = Field(
        default=0.0,
        ge=0,
        description="After each START the operator's hands stay off the grip this long (noise "
        "only): the host zeroes over its first frames, as an operator lets go while the "
        "sensor connects [s]",
    )
    seed: int = Field(default=0, description="Noise RNG seed")


@dataclass(slots=True)
class Faults:
    """Fault injection state; counts decrease as faults are applied."""

    corrupt: int = 0
    drop: int = 0
    garbage: int = 0
    nak: int = 0
    bad_state: int = 0
    overload: bool = False
    sensor_error: bool = False
    freeze: bool = False


@dataclass(slots=True)
class SimStats:
    """Counters of what the simulated sensor did."""

    frames_sent: int = 0
    frames_corrupted: int = 0
    frames_dropped: int = 0
    garbage_bytes: int = 0
    commands: int = 0
    naks_sent: int = 0


class SimSensor:
    """The device model: answers commands and produces paced data frames."""

    def __init__(
        self, scenario: Scenario, params: SimSensorParams | None = None, t_offset_s: float = 0.0
    ) -> None:
        self.scenario = scenario
        self.params = params or SimSensorParams()
        self.t_offset_s = t_offset_s  # scenario time of frame 0 [s]
        self.faults = Faults()
        self.stats = SimStats()
        self.rated = lp.RatedValues(
            (self.params.rated_force_n,) * 3, (self.params.rated_moment_nm,) * 3
        )
        self.streaming = False
        self._rng = np.random.default_rng(self.params.seed)
        self._decoder = lp.FrameDecoder()
        self._index = 0  # next frame number k (scenario time k / rate)
        self._hands_on_index = 0  # first frame of this stream with the operator's force
        self._t0_ns: int | None = None
        self._last_counts: lp.Counts = (0, 0, 0, 0, 0, 0)
        self._filter_code = self.params.filter_code

    # ------------------------------------------------------------------ commands

    def receive(self, data: bytes, now_ns: int) -> bytes:
        """Host bytes in; reply bytes out (NAK for each command that failed its BCC)."""
        bad_before = self._decoder.stats.bad_bcc
        frames = self._decoder.feed(data)
        bad_bcc = self._decoder.stats.bad_bcc - bad_before
        out = bytearray(b"\x10\x15" * bad_bcc)  # SPEC113 §2.4.3: NAK a command with bad BCC
        self.stats.naks_sent += bad_bcc
        for frame in frames:
            if isinstance(frame, lp.Message):
                out += self._answer(frame.body, now_ns)
        return bytes(out)

    def _answer(self, body: bytes, now_ns: int) -> bytes:
        self.stats.commands += 1
        cmd = body[2]
        if self.faults.nak:
            self.faults.nak -= 1
            self.stats.naks_sent += 1
            return b"\x10\x15"
        if self.faults.bad_state:
            self.faults.bad_state -= 1
            return lp.encode_ack(cmd, lp.Result.BAD_STATE)
        expected = 8 if cmd == lp.Command.SET_FILTER else 4
        if cmd in _HANDLED and len(body) != expected:
            return lp.encode_ack(cmd, lp.Result.BAD_LENGTH)
        return self._dispatch(cmd, body, now_ns)

    def _dispatch(self, cmd: int, body: bytes, now_ns: int) -> bytes:
        if cmd == lp.Command.STOP:
            self.streaming = False
            return lp.encode_ack(cmd)
        if cmd == lp.Command.START:
            self._start(now_ns)
            return lp.encode_ack(cmd)
        if cmd == lp.Command.SET_FILTER:
            return lp.encode_ack(cmd)  # takes effect after a power cycle (SPEC113)
        if cmd not in _HANDLED:
            return lp.encode_ack(cmd, lp.Result.UNDEFINED_COMMAND)
        if self.streaming:
            return lp.encode_ack(cmd, lp.Result.BAD_STATE)
        return self._query(cmd)

    def _query(self, cmd: int) -> bytes:
        if cmd == lp.Command.PRODUCT_INFO:
            p = self.params
            rate = f"{p.rate_hz:g}"
            return lp.encode_product_info(lp.ProductInfo(p.model, p.serial, p.firmware, rate))
        if cmd == lp.Command.RATED_VALUES:
            return lp.encode_rated_values(self.rated)
        if cmd == lp.Command.READ_FILTER:
            return lp.encode_filter_setting(self._filter_code)
        counts, status = self._counts_at(self._index)
        return lp.encode_data_frame(counts, status, lp.Command.HANDSHAKE)

    def _start(self, now_ns: int) -> None:
        # Continue scenario time where the last stream stopped.
        self._t0_ns = now_ns - round(self._index * 1e9 / self.params.rate_hz)
        self._hands_on_index = self._index + round(
            self.params.hands_off_after_start_s * self.params.rate_hz
        )
        self.streaming = True

    # ------------------------------------------------------------------ streaming

    def frames_due(self, now_ns: int) -> int:
        """How many data frames are due at ``now_ns`` and not yet produced."""
        if not self.streaming or self._t0_ns is None:
            return 0
        due = int((now_ns - self._t0_ns) * self.params.rate_hz // 1_000_000_000)
        return max(0, due - self._index)

    def stream(self, now_ns: int) -> bytes:
        """Wire bytes of every data frame due since the last call (with faults applied)."""
        n = self.frames_due(now_ns)
        out = bytearray(self._garbage() if n else b"")
        for _ in range(n):
            out += self._next_frame()
        return bytes(out)

    def _garbage(self) -> bytes:
        if not self.faults.garbage:
            return b""
        raw = self._rng.integers(0, 256, size=self.faults.garbage, dtype=np.uint8).tobytes()
        self.faults.garbage = 0
        junk = raw.replace(b"\x10", b"\x11")  # no DLE: garbage must not swallow a frame start
        self.stats.garbage_bytes += len(junk)
        return junk

    def _next_frame(self) -> bytes:
        counts, status = self._counts_at(self._index)
        self._index += 1
        if self.faults.drop:
            self.faults.drop -= 1
            self.stats.frames_dropped += 1
            return b""
        body = lp.encode_data_body(counts, status)
        if self.faults.corrupt:
            self.faults.corrupt -= 1
            self.stats.frames_corrupted += 1
            return _corrupt(body, int(self._rng.integers(4, 16)))
        self.stats.frames_sent += 1
        return lp.encode_frame(body)

    def _counts_at(self, k: int) -> tuple[lp.Counts, int]:
        if self.faults.freeze:
            counts, status = self._last_counts, 0
        else:
            t_s = self.t_offset_s + k / self.params.rate_hz
            fx, fy, fz = noisy_inputs_at(self.scenario, t_s, self._rng).force_n
            if k < self._hands_on_index:
                fx, fy, fz = self._rng.normal(0.0, self.scenario.noise.force_n, 3)
            h = self.params.grip_height_m
            counts, status = lp.si_to_counts((fx, fy, fz, -h * fy, h * fx, 0.0), self.rated)
            self._last_counts = counts
        if self.faults.overload:
            status |= lp.STATUS_OVER_RATED
        if self.faults.sensor_error:
            status |= lp.STATUS_SENSOR_ERROR
        return counts, status

    # ------------------------------------------------------------------ control

    def control(self, line: str) -> dict[str, object]:
        """Apply one control command (see ``service``); the counters after it."""
        words = line.split()
        if not words:
            raise ControlError("empty command")
        name, args = words[0].lower(), words[1:]
        if name in _COUNTED and len(args) == 1 and args[0].isdigit():
            setattr(self.faults, name, int(args[0]))
        elif name in _SWITCHES and len(args) == 1 and args[0] in ("on", "off"):
            setattr(self.faults, name, args[0] == "on")
        elif name != "stats" or args:
            raise ControlError(f"unknown control command {line!r}")
        return self.report()

    def report(self) -> dict[str, object]:
        """Counters and fault state as plain data."""
        return {**asdict(self.stats), "streaming": self.streaming, "faults": asdict(self.faults)}


_HANDLED = frozenset(
    (
        lp.Command.PRODUCT_INFO,
        lp.Command.RATED_VALUES,
        lp.Command.HANDSHAKE,
        lp.Command.START,
        lp.Command.STOP,
        lp.Command.SET_FILTER,
        lp.Command.READ_FILTER,
    )
)
_COUNTED = ("corrupt", "drop", "garbage", "nak", "bad_state")
_SWITCHES = ("overload", "sensor_error", "freeze")


def _corrupt(body: bytes, offset: int) -> bytes:
    """Frame ``body`` with the right BCC, then change one count byte: a line bit error."""
    check = lp.bcc(body)
    damaged = bytearray(body)
    damaged[offset] ^= 0x01 if damaged[offset] not in (0x10, 0x11) else 0x04
    return b"\x10\x02" + lp.stuff(bytes(damaged)) + bytes((lp.DLE, lp.ETX, check))


def not_gripped_before(scenario: Scenario, lead_s: float) -> Scenario:
    """``scenario`` after ``lead_s`` [s] of no grip force (the operator not holding on yet)."""
    idle = Segment(
        label="not_gripped",
        duration_s=lead_s,
        intention=Behavior.STOP,
        force_n=(0.0, 0.0, 0.0),
        step_length_mm=scenario.segments[0].step_length_mm,
    )
    return scenario.model_copy(update={"segments": (idle, *scenario.segments)})


def align_to_start(device: SimSensor, start_ns: int, wall_ns: int) -> float:
    """Make the next frame 0 show the scenario at ``wall_ns - start_ns`` (Unix ns) [s].

    Before the start of a scenario that does not loop nobody holds the grip, so the host's
    zero offset, taken over its first frames, cannot swallow the first segment's force.
    Returns that scenario time [s].
    """
    t_s = (wall_ns - start_ns) / 1e9
    if t_s < 0 and not device.scenario.loop:
        device.scenario = not_gripped_before(device.scenario, -t_s)
        device.t_offset_s = 0.0
    else:
        device.t_offset_s = t_s
    return t_s
