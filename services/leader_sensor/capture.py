"""What the leader_sensor shell keeps across connections, and the wire conversion (pure).

:class:`Capture` counts frames, publications and zero requests, sums the link counters of
every connection so far (each driver starts from zero), and keeps the zero offset across a
reconnect when the same sensor (same serial number) comes back: the operator may be holding
the grip, and zeroing under load would hide the push. A different sensor, or the first
connection, zeroes afresh. :func:`force_sample` turns a processed sample into the message.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from schemas.messages import ForceSample, Header, SensorStatus
from services.leader_sensor import leptrino as lp
from services.leader_sensor.processing import Pipeline, ProcessingParams, Sample
from services.leader_sensor.session import SensorSession


def force_sample(header: Header, s: Sample, n: int) -> ForceSample:
    """A zeroed, decimated sample as the wire message (``n`` raw frames behind it)."""
    st = lp.SensorStatus(s.status)
    return ForceSample(
        header=header,
        fx_n=s.values[0],
        fy_n=s.values[1],
        fz_n=s.values[2],
        mx_nm=s.values[3],
        my_nm=s.values[4],
        mz_nm=s.values[5],
        status=SensorStatus(
            calibration_error=st.calibration_error,
            sensor_error=st.sensor_error,
            over_rated_load=st.over_rated,
        ),
        valid=not st.fault,
        samples_averaged=n,
    )


def link_counts(session: SensorSession) -> dict[str, int]:
    """One connection's line and start-up counters."""
    d, ss = session.decoder.stats, session.stats
    return {
        "rejected_bcc": d.bad_bcc,
        "rejected_length": d.bad_length,
        "rejected_escape": d.bad_escape,
        "truncated": d.truncated,
        "overlong": d.overlong,
        "garbage_bytes": d.garbage_bytes,
        "ignored_frames": ss.ignored_frames,
        "naks": ss.naks,
        "resends": ss.resends,
    }


def started_detail(info: lp.ProductInfo, rated: lp.RatedValues) -> str:
    """The ``ok`` status detail once a sensor streams."""
    return (
        f"{info.model} {info.serial} fw {info.firmware}, "
        f"rated {rated.all}, output {info.output_rate}"
    )


@dataclass
class Capture:
    """Counters and the kept zero offset; see the module docstring."""

    params: ProcessingParams = field(default_factory=ProcessingParams)
    counters: dict[str, int] = field(
        default_factory=lambda: dict.fromkeys(("frames", "published", "zero_requests"), 0)
    )
    closed: dict[str, int] = field(default_factory=dict)  # link counters of past connections
    zero: tuple[str, lp.Six] | None = None  # (sensor serial, offset) kept across reconnects

    @property
    def per_sample(self) -> int:
        """Raw frames behind each published sample."""
        return self.params.decimation if self.params.decimation_mode == "mean" else 1

    def pipeline(self, serial: str) -> Pipeline:
        """A fresh pipeline for a new connection to sensor ``serial``."""
        pipeline = Pipeline(self.params)
        if self.zero is not None and self.zero[0] == serial:
            pipeline.zeroer.restore(self.zero[1])
        return pipeline

    def keep_zero(self, serial: str, pipeline: Pipeline) -> None:
        """Remember the connection's offset, if it got one, for the same sensor's return."""
        if pipeline.zeroer.offset is not None:
            self.zero = (serial, pipeline.zeroer.offset)

    def frame(
        self, pipeline: Pipeline, mono_ns: int, frame: lp.DataFrame, rated: lp.RatedValues
    ) -> Sample | None:
        """One raw frame through the pipeline: the sample to publish, if one is due."""
        self.counters["frames"] += 1
        values = lp.counts_to_si(frame.counts, rated)
        out = pipeline.push(Sample(mono_ns, self.counters["frames"], values, frame.status.raw))
        if out is not None:
            self.counters["published"] += 1
        return out

    def zero_request(self, pipeline: Pipeline, samples: int) -> None:
        self.counters["zero_requests"] += 1
        pipeline.zeroer.request(samples)

    def merged(self, session: SensorSession | None) -> dict[str, int]:
        """Every counter, the open connection's (if any) link counters added to the past."""
        if session is None:
            return self.counters | self.closed
        link = link_counts(session)
        return self.counters | {k: self.closed.get(k, 0) + v for k, v in link.items()}

    def connection_closed(self, session: SensorSession) -> None:
        """Fold a closed connection's link counters into the past ones."""
        link = link_counts(session)
        self.closed = {k: self.closed.get(k, 0) + v for k, v in link.items()}
