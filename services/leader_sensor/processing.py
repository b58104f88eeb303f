"""Host-side processing of Leptrino samples: zero offset and decimation (pure, no I/O).

Zeroing. The sensor has no tare command (SPEC113; the vendor's "zero reset" only zeros its
own display), so the host subtracts an offset: the mean of the first ``zero_samples`` readings
[N, N·m] after start, as OPENRDC (200 samples), aky-u and the Rust driver do. Samples carrying
any status bit (calibration error, sensor error, over rated load) are left out of the mean,
because an offset taken while loaded or faulty would bias every later reading. A re-zero
request collects a fresh mean while the old offset stays in use, so output never pauses.

Decimation. The sensor streams at 1.2 kHz (SPEC-PFS080 output rate); downstream may want
less. Every ``factor`` samples one is emitted: either the last one of the window (``pick``)
or the mean of the window (``mean``, a boxcar that also lowers noise by √factor). In both
modes the status bits are OR-ed over the window so that a single over-load frame is never
hidden by the rate reduction. The emitted stamp and sequence are those of the window's last
sample.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from services.leader_sensor.leptrino import (
    STATUS_CALIBRATION_ERROR,
    STATUS_OVER_RATED,
    STATUS_SENSOR_ERROR,
    Six,
)

_ZERO_EXCLUDES = STATUS_CALIBRATION_ERROR | STATUS_SENSOR_ERROR | STATUS_OVER_RATED
DecimationMode = Literal["pick", "mean"]


class ProcessingError(Exception):
    """Base of errors raised by this module."""


class BadParameter(ProcessingError):
    """A processing parameter outside its valid range."""


class ProcessingParams(BaseModel):
    """Zeroing and decimation settings."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    zero_samples: int = Field(default=200, ge=1, description="Samples averaged for the offset")
    decimation: int = Field(default=1, ge=1, description="Emit one sample per this many")
    decimation_mode: DecimationMode = Field(
        default="pick", description="'pick' the window's last sample or 'mean' over the window"
    )


@dataclass(frozen=True, slots=True)
class Sample:
    """One force/torque reading in SI units."""

    stamp_ns: int  # host receive time [ns]
    seq: int  # running count of data frames decoded since start
    values: Six  # Fx Fy Fz [N], Mx My Mz [N·m]
    status: int  # raw Leptrino status byte


_ZERO6: Six = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def _add(a: Six, b: Six) -> Six:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3], a[4] + b[4], a[5] + b[5])


def _sub(a: Six, b: Six) -> Six:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2], a[3] - b[3], a[4] - b[4], a[5] - b[5])


def _scale(a: Six, k: float) -> Six:
    return (a[0] * k, a[1] * k, a[2] * k, a[3] * k, a[4] * k, a[5] * k)


@dataclass(slots=True)
class Zeroer:
    """Offset estimation and subtraction; starts collecting at construction."""

    samples: int
    offset: Six | None = None
    _sum: Six = _ZERO6
    _count: int = 0
    _collecting: bool = True

    def __post_init__(self) -> None:
        if self.samples < 1:
            raise BadParameter(f"zero_samples {self.samples} < 1")

    @property
    def collecting(self) -> bool:
        """True while a new offset is being averaged."""
        return self._collecting

    def request(self, samples: int | None = None) -> None:
        """Begin a new offset average (over ``samples``, default as configured).

        The current offset stays in use until the new average completes.
        """
        if samples is not None:
            if samples < 1:
                raise BadParameter(f"zero samples {samples} < 1")
            self.samples = samples
        self._sum, self._count, self._collecting = _ZERO6, 0, True

    def restore(self, offset: Six) -> None:
        """Use a previously measured offset and stop collecting (same sensor reconnected)."""
        self.offset, self._collecting = offset, False

    def push(self, values: Six, status: int) -> Six | None:
        """Feed one raw reading; the zeroed reading, or ``None`` before the first offset."""
        if self._collecting and not status & _ZERO_EXCLUDES:
            self._accumulate(values)
        return None if self.offset is None else _sub(values, self.offset)

    def _accumulate(self, values: Six) -> None:
        self._sum = _add(self._sum, values)
        self._count += 1
        if self._count >= self.samples:
            self.offset = _scale(self._sum, 1.0 / self._count)
            self._collecting = False


@dataclass(slots=True)
class Decimator:
    """Rate reduction by an integer factor, ``pick`` or ``mean``; status OR-ed over the window."""

    factor: int
    mode: DecimationMode = "pick"
    _sum: Six = _ZERO6
    _status: int = 0
    _count: int = 0

    def __post_init__(self) -> None:
        if self.factor < 1:
            raise BadParameter(f"decimation {self.factor} < 1")

    def push(self, sample: Sample) -> Sample | None:
        """Feed one sample; a decimated sample at the end of each window, else ``None``."""
        if self.factor == 1:
            return sample
        self._sum = _add(self._sum, sample.values)
        self._status |= sample.status
        self._count += 1
        if self._count < self.factor:
            return None
        values = _scale(self._sum, 1.0 / self._count) if self.mode == "mean" else sample.values
        out = Sample(sample.stamp_ns, sample.seq, values, self._status)
        self._sum, self._status, self._count = _ZERO6, 0, 0
        return out


@dataclass(slots=True)
class Pipeline:
    """Zeroing then decimation, configured by :class:`ProcessingParams`."""

    params: ProcessingParams
    zeroer: Zeroer = field(init=False)
    decimator: Decimator = field(init=False)

    def __post_init__(self) -> None:
        self.zeroer = Zeroer(self.params.zero_samples)
        self.decimator = Decimator(self.params.decimation, self.params.decimation_mode)

    def push(self, sample: Sample) -> Sample | None:
        """Raw SI sample in; a zeroed, decimated sample out when one is due."""
        zeroed = self.zeroer.push(sample.values, sample.status)
        if zeroed is None:
            return None
        return self.decimator.push(Sample(sample.stamp_ns, sample.seq, zeroed, sample.status))
