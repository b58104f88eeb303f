"""Labelled recordings as scored sessions (``lfr tune --recordings``), and scenario alignment.

A recording becomes a ``campaign.Session`` so that ``metrics.score_method`` scores it as it
scores the generated ones:

- inputs: the recording sampled by ``tools.estimate.sampling`` on a grid at the recorded
  intention rate (``config/intention`` metadata, else 5 Hz), each sample's inputs gathered as
  the live service gathers them. Leading and trailing stale samples (inputs not yet or no
  longer arriving) are cut; a stale sample in between is kept as stale (``Session.stale``)
  and scored as the live service answers it: a stop that resets the history
  (``metrics.estimate_session``). Obstacle sensors missing in a sample count as far
  (nothing in range, 0 m/s).
- truth: per sample the intention in force (``labels.intention_at``); a misoperation label
  is a burst over the samples whose instants fall in [start, end) (kind ``labelled``); a
  change label is a change at its first sample, its segment running to the next change.
  Obstacle runs are not labelled: avoid engagement is not scored.

``scenario_start_s`` finds where a scenario's time 0 falls in a recording made with
``lfr sim --scenario`` (the recording does not say): the offset whose scenario inputs
(noise-free; before the start no grip force and the first segment's step, as the simulators
play it) best fit the recorded force and step length, in least squares with force in units of
5 N and step length in units of 100 mm, searched every 10 ms.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
from mcap.summary import Summary
from pydantic import ValidationError

from mcapkit.reader import ReaderError, iter_messages, read_summary
from schemas.messages import Behavior, ForceSample, StepLength
from services.intention.behavior_map import BEHAVIORS
from services.intention.estimator import BatchInputs, EstimatorInputs
from services.scenario import Scenario, inputs_at
from tools.estimate.sampling import RecordingError, RecordingSampler, Sampling
from tools.quality.campaign import Burst, Change, Session
from tools.quality.labels import Label, intention_at

FloatArray = npt.NDArray[np.float64]
FORCE_UNIT_N = 5.0
STEP_UNIT_MM = 100.0
ALIGN_STEP_S = 0.01


class RecordingSessionError(ValueError):
    """A recording that cannot be turned into a scored session."""


@dataclass(frozen=True, slots=True)
class RecordingSpan:
    """A recording's log-time range [ns] and its duration [s]."""

    start_ns: int
    end_ns: int

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9


def span_of(summary: Summary) -> RecordingSpan:
    """The log-time range of the recording's messages."""
    stats = summary.statistics
    if stats is None or stats.message_count == 0:
        raise RecordingSessionError("the recording holds no messages")
    return RecordingSpan(stats.message_start_time, stats.message_end_time)


def read_span(path: Path) -> RecordingSpan:
    """The log-time range of the recording at ``path``."""
    try:
        with path.open("rb") as stream:
            return span_of(read_summary(stream))
    except ReaderError as exc:
        raise RecordingSessionError(f"{path}: {exc}") from exc


def _obstacle_arrays(
    obstacles: Sequence[Sequence[tuple[float | None, float]]],
) -> tuple[FloatArray, FloatArray]:
    width = max((len(o) for o in obstacles), default=0) or 1
    distance = np.full((len(obstacles), width), np.inf)
    velocity = np.zeros((len(obstacles), width))
    for i, sensors in enumerate(obstacles):
        for j, (d, v) in enumerate(sensors):
            distance[i, j] = np.inf if d is None else d
            velocity[i, j] = v
    if width == 1:
        return distance[:, 0].copy(), velocity[:, 0].copy()
    return distance, velocity


def session_from_recording(path: Path, labels: Sequence[Label], seed: int = 0) -> Session:
    """The recording at ``path`` with its labels as a session (see the module docstring)."""
    try:
        with path.open("rb") as stream:
            sampler = RecordingSampler(stream, Sampling(sample_at="grid"))
            start_ns = span_of(sampler.summary).start_ns
            period_s = 1.0 / sampler.resolved.rate_hz
            samples = [(s.now_ns, s.gathered.inputs) for s in sampler]
    except (ReaderError, RecordingError) as exc:
        raise RecordingSessionError(f"{path}: {exc}") from exc
    fresh = [i for i, (_, inputs) in enumerate(samples) if inputs is not None]
    if not fresh:
        raise RecordingSessionError(f"{path}: no sample has fresh inputs")
    kept = samples[fresh[0] : fresh[-1] + 1]
    times_s = np.array([(now - start_ns) / 1e9 for now, _ in kept])
    stale = np.array([inputs is None for _, inputs in kept], dtype=np.bool_)
    rows = [EstimatorInputs(0.0, 0.0, 0.0, 0.0) if x is None else x for _, x in kept]
    distance, velocity = _obstacle_arrays([r.obstacles for r in rows])
    batch = BatchInputs(
        fx_n=np.array([r.fx_n for r in rows], dtype=np.float64),
        fy_n=np.array([r.fy_n for r in rows], dtype=np.float64),
        fz_n=np.array([r.fz_n for r in rows], dtype=np.float64),
        step_length_mm=np.array([r.step_length_mm for r in rows], dtype=np.float64),
        distance_m=distance,
        velocity_mps=velocity,
    )
    session = labelled_session(times_s, batch, labels, period_s, seed)
    return dataclasses.replace(session, stale=stale if stale.any() else None)


def _code(behavior: Behavior) -> int:
    return BEHAVIORS.index(behavior)


def labelled_session(
    times_s: FloatArray, inputs: BatchInputs, labels: Sequence[Label], period_s: float, seed: int
) -> Session:
    """A session from samples at ``times_s`` [s from the recording start] and their labels."""
    count = int(times_s.shape[0])
    intention = np.array([_code(intention_at(labels, float(t))) for t in times_s], dtype=np.uint8)
    changes_at = sorted((x for x in labels if x.kind == "change"), key=lambda x: x.start_s)
    indexes = [int(np.searchsorted(times_s, x.start_s - 1e-9)) for x in changes_at]
    changes: list[Change] = []
    for k, (label, index) in enumerate(zip(changes_at, indexes, strict=True)):
        if index >= count:
            continue
        end = indexes[k + 1] if k + 1 < len(indexes) else count
        previous = changes_at[k - 1].intention if k else intention_at((), 0.0)
        changes.append(Change(index, min(end, count), _code(label.intention), _code(previous)))
    bursts: list[Burst] = []
    for label in sorted((x for x in labels if x.kind == "misoperation"), key=lambda x: x.start_s):
        assert label.end_s is not None
        start = int(np.searchsorted(times_s, label.start_s - 1e-9))
        end = int(np.searchsorted(times_s, label.end_s - 1e-9))
        if end <= start:
            continue  # shorter than a sample period and between two samples
        before = [x.start_s for x in changes_at if x.start_s <= label.start_s]
        since = label.start_s - before[-1] if before else label.start_s
        bursts.append(Burst(start, end, "labelled", _code(label.intention), since))
    return Session(
        seed=seed,
        period_s=period_s,
        inputs=inputs,
        intention=intention,
        bursts=tuple(bursts),
        changes=tuple(changes),
        obstacles=(),
    )


def _recorded_inputs(path: Path) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """(force times [s], |f| per axis stacked (N, 3), step times [s], step [mm]) by log time."""
    with path.open("rb") as stream:
        summary = read_summary(stream)
        start_ns = span_of(summary).start_ns
        force_ids = {c.id for c in summary.channels.values() if c.topic.endswith("/leader/force")}
        step_ids = {
            c.id for c in summary.channels.values() if c.topic.endswith("/leader/step_length")
        }
        force_t: list[float] = []
        force: list[tuple[float, float, float]] = []
        step_t: list[float] = []
        step: list[float] = []
        for log_ns, channel, _pub, _seq, data in iter_messages(
            stream, summary, force_ids | step_ids
        ):
            t_s = (log_ns - start_ns) / 1e9
            try:
                if channel in force_ids:
                    f = ForceSample.model_validate_json(data)
                    if f.valid:
                        force_t.append(t_s)
                        force.append((f.fx_n, f.fy_n, f.fz_n))
                else:
                    s = StepLength.model_validate_json(data)
                    if s.valid and s.step_length_mm is not None:
                        step_t.append(t_s)
                        step.append(s.step_length_mm)
            except ValidationError:
                continue  # skipped, as the live inbox skips it
    return (
        np.array(force_t),
        np.array(force, dtype=np.float64).reshape(-1, 3),
        np.array(step_t),
        np.array(step, dtype=np.float64),
    )


def _scenario_table(scenario: Scenario, step_s: float) -> tuple[FloatArray, FloatArray]:
    """Noise-free force (M, 3) and step (M,) every ``step_s`` over the scenario, plus one
    sample standing for "before the start" at index 0."""
    count = math.ceil(scenario.duration_s / step_s) + 1
    force = np.zeros((count + 1, 3))
    step = np.zeros(count + 1)
    step[0] = scenario.segments[0].step_length_mm
    for k in range(count):
        at = inputs_at(scenario, k * step_s)
        force[k + 1] = at.force_n
        step[k + 1] = at.step_length_mm
    return force, step


def scenario_start_s(path: Path, scenario: Scenario) -> tuple[float, float]:
    """(where the scenario's time 0 falls [s from the recording start], rms misfit [units])."""
    try:
        force_t, force, step_t, step = _recorded_inputs(path)
        duration_s = read_span(path).duration_s
    except (ReaderError, ValueError) as exc:
        raise RecordingSessionError(f"{path}: {exc}") from exc
    if force_t.shape[0] == 0 or step_t.shape[0] == 0:
        raise RecordingSessionError(f"{path}: no valid force or step length to align with")
    table_force, table_step = _scenario_table(scenario, ALIGN_STEP_S)
    last = table_step.shape[0] - 1
    best = (math.inf, 0.0)
    for k in range(int(duration_s / ALIGN_STEP_S) + 1):
        offset = k * ALIGN_STEP_S
        fi = np.clip(np.floor((force_t - offset) / ALIGN_STEP_S).astype(np.int64) + 1, 0, last)
        si = np.clip(np.floor((step_t - offset) / ALIGN_STEP_S).astype(np.int64) + 1, 0, last)
        misfit = float(
            np.sum(((force - table_force[fi]) / FORCE_UNIT_N) ** 2)
            + np.sum(((step - table_step[si]) / STEP_UNIT_MM) ** 2)
        )
        if misfit < best[0] - 1e-12:
            best = (misfit, offset)
    rms = math.sqrt(best[0] / (force_t.shape[0] + step_t.shape[0]))
    return round(best[1], 3), rms
