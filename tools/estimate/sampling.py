"""Offline re-estimation from an MCAP recording, sampled as the live intention service samples.

What is read. For one robot (``lfr/<robot>/…``): ``leader/force``, ``leader/step_length``,
``follower/obstacle`` (the estimator's inputs) and ``intention/estimate`` (the live service's
sample instants). Other channels are skipped by channel id without decoding. The file must be
indexed (a summary with chunk indexes); it is read in log-time order by :mod:`mcapkit.reader`,
which refuses a crashed recording with a pointer to ``lfr recordings check FILE --recover OUT``.

Validation is the live inbox's: every payload of the four channels goes through the same
``model_validate_json`` as ``services.common.bus.Inbox``; an invalid one is skipped and counted
(:class:`SamplingStats`), never used, so "the newest valid message" means what it means live.

Time. Log time is the recorder's receive time [ns] (mcapkit/sink.py) and stands for
each input's arrival at the live service. Publish time is the message header's ``stamp_ns``.

Sample instants (``Sampling.sample_at``):

- ``estimates`` (``auto`` picks it when the recording holds estimates for the robot): one sample
  per recorded estimate, at its header ``stamp_ns``. The live loop calls
  ``estimator.step(inputs, now)`` and stamps the estimate with that same ``now``
  (service.py), so the stamp *is* the live sampling instant; the estimate's log time is later by
  one bus hop, and using it as "now" would let in inputs that arrived after the live tick.
- ``grid``: every ``1/rate_hz`` from the log time of the first input message up to the last one
  (for recordings without estimates, or to ask what another rate would have done).

Inputs of a sample at instant ``now``:

- arrival rule: per input, the newest valid message with log time ≤ ``now`` — what
  ``inbox.latest()`` returns to the live loop at that instant.
- alignment (``estimates`` with ``align=True``, the default): each recorded estimate names
  the header stamps of the inputs it used (``force_stamp_ns``, …); the message carrying that
  stamp is used, and a stamp of None (nothing received yet) means no message. Why: the recorder
  and the live service are two subscribers whose receive times differ by the hop jitter
  (0.1–1 ms on loopback), and a 1.2 kHz force stream puts a message inside that window near a
  sizeable share of the instants, so the arrival rule alone may take the neighbouring sample.
  A named message missing from the recording falls back to the arrival rule, counted in
  ``SamplingStats.unaligned``. An estimate is resolved once the recording has run
  ``ALIGN_LAG_NS`` of log time past it, so an input the recorder heard after the estimate
  is still found.

The sample is then ``gather(force, step, obstacle, now, max_input_age_s)`` — the live service's
own function, so missing, old and invalid inputs give the same stop with the same reason — and
:func:`reestimate` runs it through a :class:`LiveEstimator`: a stale sample is a stop and resets
the history, and misoperation episodes are closed by the same tracker. Per-sample estimation is
cheap (5 Hz: 18 000 samples per hour); reading and validating the inputs dominates.

Defaults for ``rate_hz`` and ``max_input_age_s`` come from the recording's ``config/intention``
metadata (the YAML the recorder saw) when present, else the service defaults (5 Hz, 0.5 s).
This module reads an open binary stream; it never opens files or reads a clock.
"""

from __future__ import annotations

import bisect
import json
import math
from collections import deque
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import IO, Generic, Literal, NamedTuple, TypeVar

import numpy as np
from mcap.summary import Summary
from pydantic import ValidationError

from mcapkit.reader import MessageRecord, iter_messages, read_metadata, read_summary
from schemas.messages import (
    ForceSample,
    Header,
    IntentionEstimate,
    Message,
    MisoperationEpisode,
    ObstacleState,
    StepLength,
)
from schemas.topics import ESTIMATE, FORCE, MISOPERATION, OBSTACLE, STEP_LENGTH, Topic
from services.intention.behavior_map import BEHAVIORS
from services.intention.estimator import BatchResult, EstimateResult, FloatArray, LiveEstimator
from services.intention.inputs import FreezeWatch, Gathered, gather
from services.intention.params import EstimatorParams
from services.intention.wire import episode_message, estimate_message

M = TypeVar("M", ForceSample, StepLength, ObstacleState)
SampleAt = Literal["auto", "estimates", "grid"]

# The intention service's defaults (services/intention/service.py IntentionSettings); not
# imported from there: a tool never imports a service shell (and that one loads zenoh).
DEFAULT_RATE_HZ = 5.0
DEFAULT_MAX_INPUT_AGE_S = 0.5
# How far past an estimate's log time the recording is read before the estimate is resolved.
ALIGN_LAG_NS = 200_000_000
# Messages older than this before the last sample instant are forgotten (the newest one
# before it is always kept: live, the last valid message never expires from the inbox).
KEEP_NS = 1_000_000_000
FORCE_ROLE, STEP_ROLE, OBSTACLE_ROLE, ESTIMATE_ROLE = 0, 1, 2, 3
_ROLE_TOPICS: tuple[Topic[Message], ...] = (FORCE, STEP_LENGTH, OBSTACLE, ESTIMATE)  # type: ignore[assignment]
INPUT_NAMES = ("force", "step_length", "obstacle")
OUTPUT_SOURCE = "lfr-estimate"


class RecordingError(Exception):
    """Base of the errors of this module (reading errors are ``mcapkit.reader.ReaderError``)."""


class NoInputsError(RecordingError):
    """The recording holds none of the estimator's input channels for the robot."""


class RobotChoiceError(RecordingError):
    """Several robots (or not the requested one) in the recording."""


class SamplingError(RecordingError):
    """Sampling options that cannot be used with this recording."""


@dataclass(frozen=True, slots=True)
class Sampling:
    """How to sample a recording; None fields take the recording's metadata or the defaults."""

    rate_hz: float | None = None
    max_input_age_s: float | None = None
    sample_at: SampleAt = "auto"
    align: bool = True
    robot_id: str | None = None
    validate_all: bool = False
    frozen_force_after_s: float | None = None

    def __post_init__(self) -> None:
        if self.rate_hz is not None and not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise SamplingError(f"rate must be a positive number of Hz, got {self.rate_hz}")
        age = self.max_input_age_s
        if age is not None and not (math.isfinite(age) and age > 0):
            raise SamplingError(f"max input age must be a positive number of s, got {age}")


@dataclass(frozen=True, slots=True)
class Resolved:
    """The effective sampling of one recording."""

    robot_id: str
    sample_at: Literal["estimates", "grid"]
    rate_hz: float
    max_input_age_s: float
    align: bool
    validate_all: bool
    frozen_force_after_s: float | None = None


@dataclass
class _Counts:
    """One channel: messages read, payloads validated, invalid among them."""

    messages: int = 0
    examined: int = 0
    invalid: int = 0


@dataclass
class SamplingStats:
    """Counters of one pass. ``channels`` is keyed by ``INPUT_NAMES`` and ``"estimate"``.

    Without ``validate_all`` only the payloads some sample could use are validated
    (``examined``); ``invalid`` counts the invalid among those.
    """

    channels: dict[str, _Counts] = field(
        default_factory=lambda: {name: _Counts() for name in (*INPUT_NAMES, "estimate")}
    )
    samples: int = 0
    aligned: int = 0
    unaligned: int = 0


class Sample(NamedTuple):
    """One sample instant [ns], the gathered inputs, and the live estimate there (if any)."""

    now_ns: int
    gathered: Gathered
    recorded: IntentionEstimate | None


class Estimated(NamedTuple):
    """A sample and the re-estimate at it."""

    sample: Sample
    result: EstimateResult


class _Unseen:
    """Marks a payload not validated yet."""


_UNSEEN = _Unseen()


class _Window(Generic[M]):
    """One input's messages in log-time order, validated when first needed.

    Parallel lists from ``start`` on: log time, publish time (= header stamp), payload, and
    the decoded message (``_UNSEEN``, None when invalid, or the model). Entries before
    ``start`` are forgotten; :meth:`forget_before` never drops the newest valid message
    before the last instant, which live stays in the inbox forever.
    """

    __slots__ = ("decoded", "log_ns", "model", "payloads", "stamps", "start", "stats")

    def __init__(self, model: type[M], stats: _Counts) -> None:
        self.model: type[M] = model
        self.stats = stats
        self.log_ns: list[int] = []
        self.stamps: list[int] = []
        self.payloads: list[bytes] = []
        self.decoded: list[M | _Unseen | None] = []
        self.start = 0

    def append(self, log_ns: int, stamp_ns: int, payload: bytes) -> None:
        self.log_ns.append(log_ns)
        self.stamps.append(stamp_ns)
        self.payloads.append(payload)
        self.decoded.append(_UNSEEN)
        self.stats.messages += 1

    def validate_all(self) -> None:
        """Decode every pending payload now (exact invalid counts; slower)."""
        for k in range(self.start, len(self.decoded)):
            self._get(k)

    def _get(self, k: int) -> M | None:
        found = self.decoded[k]
        if not isinstance(found, _Unseen):
            return found
        self.stats.examined += 1
        msg: M | None
        try:
            msg = self.model.model_validate_json(self.payloads[k])
        except ValidationError:
            self.stats.invalid += 1
            msg = None
        self.decoded[k] = msg
        return msg

    def _newest_valid(self, now_ns: int) -> int:
        """Index of the newest valid message with log time ≤ ``now_ns``; -1 if none."""
        k = bisect.bisect_right(self.log_ns, now_ns, lo=self.start) - 1
        while k >= self.start and self._get(k) is None:
            k -= 1
        return k if k >= self.start else -1

    def newest_at(self, now_ns: int) -> M | None:
        """Arrival rule: what ``inbox.latest()`` returns at ``now_ns``."""
        k = self._newest_valid(now_ns)
        return None if k < 0 else self._get(k)

    def with_stamp(self, stamp_ns: int) -> M | None:
        """The newest kept valid message whose header stamp is ``stamp_ns``."""
        stamps = self.stamps
        try:
            k = stamps.index(stamp_ns, self.start)
        except ValueError:
            return None
        # Equal stamps are possible in principle (a coarse clock); live took the newest.
        while k + 1 < len(stamps) and stamps[k + 1] == stamp_ns:
            k += 1
        msg = self._get(k)
        # Publish time is the header stamp in our recordings; check it for any other writer's.
        return msg if msg is not None and msg.header.stamp_ns == stamp_ns else None

    def forget_before(self, now_ns: int) -> None:
        """Drop what no instant at or after ``now_ns`` can use (older than ``KEEP_NS``)."""
        keep = bisect.bisect_right(self.log_ns, now_ns - KEEP_NS, lo=self.start)
        newest = self._newest_valid(now_ns)
        start = keep if newest < 0 else min(keep, newest)
        if start > self.start:
            self.start = start
        if self.start > 4096 and self.start * 2 > len(self.log_ns):
            for items in (self.log_ns, self.stamps, self.payloads, self.decoded):
                del items[: self.start]
            self.start = 0


class _Tick(NamedTuple):
    now_ns: int
    ready_ns: int
    recorded: IntentionEstimate | None


# --- reading ---------------------------------------------------------------------------


def robots(summary: Summary) -> list[str]:
    """Robot ids with at least one estimator input channel, sorted."""
    found = set()
    for channel in summary.channels.values():
        for topic in _ROLE_TOPICS[:3]:
            parts = channel.topic.split("/", 2)
            if len(parts) == 3 and parts[0] == "lfr" and parts[2] == topic.suffix:
                found.add(parts[1])
    return sorted(found)


def choose_robot(summary: Summary, robot_id: str | None) -> str:
    """The requested robot, or the only one in the recording."""
    present = robots(summary)
    if robot_id is not None:
        if robot_id not in present:
            shown = ", ".join(present) or "none"
            raise RobotChoiceError(f"no inputs for robot {robot_id!r} (robots: {shown})")
        return robot_id
    if not present:
        raise NoInputsError(
            "no leader/force, leader/step_length or follower/obstacle channel in the recording"
        )
    if len(present) > 1:
        raise RobotChoiceError(f"several robots ({', '.join(present)}): choose one with --robot")
    return present[0]


def _role_ids(summary: Summary, robot_id: str) -> dict[int, int]:
    keys = {topic.key(robot_id): role for role, topic in enumerate(_ROLE_TOPICS)}
    return {cid: keys[ch.topic] for cid, ch in summary.channels.items() if ch.topic in keys}


def _float_setting(record: Mapping[str, str], name: str, default: float) -> float:
    try:
        value = float(json.loads(record[name]))
    except (KeyError, ValueError, TypeError):
        return default
    return value if math.isfinite(value) and value > 0 else default


def resolve(
    summary: Summary, metadata: Mapping[str, Mapping[str, str]], sampling: Sampling
) -> Resolved:
    """Fill the unset sampling options from the recording (see the module docstring)."""
    robot_id = choose_robot(summary, sampling.robot_id)
    record = metadata.get("config/intention", {})
    rate_hz = sampling.rate_hz or _float_setting(record, "rate_hz", DEFAULT_RATE_HZ)
    age_s = sampling.max_input_age_s or _float_setting(
        record, "max_input_age_s", DEFAULT_MAX_INPUT_AGE_S
    )
    estimates = _estimate_count(summary, robot_id)
    sample_at: Literal["estimates", "grid"]
    if sampling.sample_at == "auto":
        sample_at = "estimates" if estimates else "grid"
    elif sampling.sample_at == "estimates" and not estimates:
        raise SamplingError(f"no intention/estimate messages for robot {robot_id}: use grid")
    else:
        sample_at = sampling.sample_at
    frozen_s = sampling.frozen_force_after_s
    if frozen_s is None and record.get("frozen_force_after_s") not in (None, "", "None", "null"):
        frozen_s = _float_setting(record, "frozen_force_after_s", 0.0)
    return Resolved(
        robot_id, sample_at, rate_hz, age_s, sampling.align, sampling.validate_all, frozen_s
    )


def _estimate_count(summary: Summary, robot_id: str) -> int:
    key = ESTIMATE.key(robot_id)
    ids = [cid for cid, ch in summary.channels.items() if ch.topic == key]
    counts = {} if summary.statistics is None else summary.statistics.channel_message_counts
    if summary.statistics is None:
        return len(ids)  # no statistics: assume the channel has messages
    return sum(counts.get(cid, 0) for cid in ids)


# --- sampling ---------------------------------------------------------------------------


class RecordingSampler:
    """Iterate the samples of one recording; ``stats`` fills in as the iteration proceeds."""

    def __init__(self, stream: IO[bytes], sampling: Sampling | None = None) -> None:
        self._stream = stream
        self.summary = read_summary(stream)
        self.metadata = read_metadata(stream)
        self.resolved = resolve(self.summary, self.metadata, sampling or Sampling())
        self.stats = SamplingStats()
        counts = self.stats.channels
        self._freeze = FreezeWatch()
        self._force = _Window(ForceSample, counts["force"])
        self._step = _Window(StepLength, counts["step_length"])
        self._obstacle = _Window(ObstacleState, counts["obstacle"])
        self._windows: tuple[_Window[ForceSample], _Window[StepLength], _Window[ObstacleState]] = (
            self._force,
            self._step,
            self._obstacle,
        )

    def __iter__(self) -> Iterator[Sample]:
        roles = _role_ids(self.summary, self.resolved.robot_id)
        records = iter_messages(self._stream, self.summary, roles.keys())
        if self.resolved.sample_at == "grid":
            return self._grid(records, roles)
        return self._at_estimates(records, roles)

    def _estimate(self, payload: bytes) -> IntentionEstimate | None:
        counts = self.stats.channels["estimate"]
        counts.messages += 1
        counts.examined += 1
        try:
            return IntentionEstimate.model_validate_json(payload)
        except ValidationError:
            counts.invalid += 1
            return None

    def _grid(self, records: Iterator[MessageRecord], roles: Mapping[int, int]) -> Iterator[Sample]:
        period_ns = 1e9 / self.resolved.rate_hz
        first_ns: int | None = None
        last_ns = k = next_ns = 0
        for log_ns, channel_id, pub_ns, _seq, payload in records:
            role = roles[channel_id]
            if role == ESTIMATE_ROLE:
                continue
            if first_ns is None:
                first_ns = next_ns = log_ns
            while next_ns < log_ns:
                yield self._sample(_Tick(next_ns, next_ns, None))
                k += 1
                next_ns = first_ns + round(k * period_ns)
            self._windows[role].append(log_ns, pub_ns, payload)
            last_ns = log_ns
        while first_ns is not None and next_ns <= last_ns:
            yield self._sample(_Tick(next_ns, next_ns, None))
            k += 1
            next_ns = first_ns + round(k * period_ns)
        self._finish()

    def _at_estimates(
        self, records: Iterator[MessageRecord], roles: Mapping[int, int]
    ) -> Iterator[Sample]:
        pending: deque[_Tick] = deque()
        lag_ns = ALIGN_LAG_NS if self.resolved.align else 0
        windows = self._windows
        for log_ns, channel_id, pub_ns, _seq, payload in records:
            role = roles[channel_id]
            while pending and pending[0].ready_ns < log_ns:
                yield self._sample(pending.popleft())
            if role != ESTIMATE_ROLE:
                windows[role].append(log_ns, pub_ns, payload)
                continue
            estimate = self._estimate(payload)
            if estimate is not None:
                pending.append(_Tick(estimate.header.stamp_ns, log_ns + lag_ns, estimate))
        while pending:
            yield self._sample(pending.popleft())
        self._finish()

    def _finish(self) -> None:
        if self.resolved.validate_all:  # the messages after the last instant count too
            for window in self._windows:
                window.validate_all()

    def _sample(self, tick: _Tick) -> Sample:
        now_ns = tick.now_ns
        if self.resolved.validate_all:
            for window in self._windows:
                window.validate_all()
        if tick.recorded is not None and self.resolved.align:
            force, step, obstacle = self._aligned(tick.recorded, now_ns)
        else:
            force = self._force.newest_at(now_ns)
            step = self._step.newest_at(now_ns)
            obstacle = self._obstacle.newest_at(now_ns)
        for window in self._windows:
            window.forget_before(now_ns)
        self.stats.samples += 1
        # The frozen-force watch sees the force of each sample, as the live loop's does.
        self._freeze = self._freeze.update(force)
        used = gather(
            force,
            step,
            obstacle,
            now_ns,
            self.resolved.max_input_age_s,
            unchanged_s=self._freeze.unchanged_s(force),
            frozen_after_s=self.resolved.frozen_force_after_s,
        )
        return Sample(now_ns, used, tick.recorded)

    def _aligned(
        self, recorded: IntentionEstimate, now_ns: int
    ) -> tuple[ForceSample | None, StepLength | None, ObstacleState | None]:
        missed = False

        def pick(window: _Window[M], stamp_ns: int | None) -> M | None:
            nonlocal missed
            if stamp_ns is None:
                return None  # live had received nothing valid yet
            found = window.with_stamp(stamp_ns)
            if found is None:
                missed = True
                found = window.newest_at(now_ns)
            return found

        force = pick(self._force, recorded.force_stamp_ns)
        step = pick(self._step, recorded.step_length_stamp_ns)
        obstacle = pick(self._obstacle, recorded.obstacle_stamp_ns)
        if missed:
            self.stats.unaligned += 1
        else:
            self.stats.aligned += 1
        return force, step, obstacle


def reestimate(samples: Iterable[Sample], params: EstimatorParams) -> Iterator[Estimated]:
    """Run the samples through a LiveEstimator: stale → stop and history reset, as live."""
    estimator = LiveEstimator(params)
    for sample in samples:
        yield Estimated(sample, estimator.step(sample.gathered.inputs, sample.now_ns))


# --- outputs ----------------------------------------------------------------------------


def batch_result(results: Sequence[EstimateResult]) -> BatchResult:
    """Per-sample results as the arrays the CSV writer and the plot take (stale: NaN)."""
    codes = {name: code for code, name in enumerate(BEHAVIORS)}
    n = len(results)

    def floats(name: str) -> FloatArray:
        return np.fromiter((getattr(r, name) for r in results), dtype=np.float64, count=n)

    return BatchResult(
        floats("movement"),
        floats("arm"),
        floats("risk"),
        floats("movement_corrected"),
        floats("arm_corrected"),
        floats("risk_corrected"),
        np.fromiter((codes[r.behavior] for r in results), dtype=np.uint8, count=n),
        np.fromiter((codes[r.raw_behavior] for r in results), dtype=np.uint8, count=n),
    )


class OutputMessage(NamedTuple):
    """One message of the output recording: key, model, and its time [ns] (log = publish)."""

    key: str
    message: IntentionEstimate | MisoperationEpisode
    time_ns: int


def output_messages(estimated: Iterable[Estimated], robot_id: str) -> Iterator[OutputMessage]:
    """intention/estimate and intention/misoperation messages under the robot's prefix."""
    estimate_key, episode_key = ESTIMATE.key(robot_id), MISOPERATION.key(robot_id)
    episodes = 0
    for seq, (sample, result) in enumerate(estimated):
        header = Header(stamp_ns=result.stamp_ns, seq=seq, source=OUTPUT_SOURCE)
        yield OutputMessage(
            estimate_key, estimate_message(header, result, sample.gathered), result.stamp_ns
        )
        if result.episode is not None:
            end_ns = result.episode.end_ns
            header = Header(stamp_ns=end_ns, seq=episodes, source=OUTPUT_SOURCE)
            yield OutputMessage(episode_key, episode_message(header, result.episode), end_ns)
            episodes += 1
