"""Re-estimation from MCAP recordings: sampling as the live service does, outputs, the CLI."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from mcapkit.reader import NotIndexedError
from mcapkit.sink import McapSink, SchemaSpec, SinkParams
from schemas.messages import (
    Behavior,
    IntentionEstimate,
    Message,
    MisoperationEpisode,
)
from schemas.topics import ESTIMATE, FORCE, MISOPERATION, OBSTACLE, STEP_LENGTH
from services.intention.estimator import LiveEstimator
from services.intention.inputs import Gathered, gather
from services.intention.params import EstimatorParams
from tests.messages import (
    force_sample,
    header,
    intention_estimate,
    obstacle_reading,
    obstacle_state,
    step_length,
)
from tools.estimate.cli import main
from tools.estimate.csv_io import OUTPUT_HEADER
from tools.estimate.sampling import (
    ALIGN_LAG_NS,
    Estimated,
    RecordingSampler,
    RobotChoiceError,
    Sample,
    Sampling,
    SamplingError,
    reestimate,
)

T0 = 1_767_225_600_000_000_000
MS = 1_000_000
GARBAGE = b'{"fx_n": "NaN"}'


@dataclass
class Event:
    log_ns: int
    key: str
    payload: bytes
    stamp_ns: int


def estimate(
    stamp_ns: int, seq: int, stamps: tuple[int | None, int | None, int | None]
) -> IntentionEstimate:
    """A stale stop estimate naming the force, step length and obstacle stamps it used."""
    return intention_estimate(
        header(stamp_ns, seq=seq),
        movement=None,
        arm=None,
        risk=None,
        movement_corrected=None,
        arm_corrected=None,
        risk_corrected=None,
        behavior=Behavior.STOP,
        raw_behavior=Behavior.STOP,
        stale=True,
        force_stamp_ns=stamps[0],
        step_length_stamp_ns=stamps[1],
        obstacle_stamp_ns=stamps[2],
        oldest_input_age_s=None,
    )


def event(log_ns: int, msg: Message, key: str) -> Event:
    return Event(log_ns, key, msg.model_dump_json().encode(), msg.header.stamp_ns)  # type: ignore[attr-defined]


def write(
    path: Path,
    events: list[Event],
    metadata: dict[str, dict[str, str]] | None = None,
    compression: str = "zstd",
    chunk_bytes: int = 4096,
) -> Path:
    sink = McapSink(
        SinkParams(
            directory=path.parent,
            label=path.stem,
            compression=compression,
            chunk_size_bytes=chunk_bytes,
        ),
        metadata,
    )
    schema = SchemaSpec("Any", "{}")
    for e in sorted(events, key=lambda e: e.log_ns):
        sink.write(
            e.key,
            e.payload,
            log_time_ns=e.log_ns,
            publish_time_ns=e.stamp_ns,
            sequence=0,
            schema=schema,
        )
    sink.close()
    sink.stats.files[0].replace(path)
    return path


def samples_of(path: Path, sampling: Sampling) -> tuple[list[Sample], RecordingSampler]:
    with path.open("rb") as stream:
        sampler = RecordingSampler(stream, sampling)
        return list(sampler), sampler


# --- a random session and a brute-force reference --------------------------------------


@dataclass
class Session:
    events: list[Event]
    inputs: dict[str, list[tuple[int, int, Message | None]]]  # name -> (log, order, msg|invalid)
    estimates: list[tuple[int, IntentionEstimate]]  # (log, msg)


def random_session(seed: int, robot: str = "r1", seconds: float = 6.0) -> Session:
    """Inputs at jittery rates with gaps, invalid payloads and invalid sensor states."""
    rng = np.random.default_rng(seed)
    keys = {
        "force": FORCE.key(robot),
        "step_length": STEP_LENGTH.key(robot),
        "obstacle": OBSTACLE.key(robot),
    }
    periods_ms = {"force": 5.0, "step_length": 33.0, "obstacle": 33.0}
    events: list[Event] = []
    inputs: dict[str, list[tuple[int, int, Message | None]]] = {k: [] for k in keys}
    gap = (T0 + int(2.0e9), T0 + int(2.9e9))  # the step length stops for 0.9 s
    order = 0
    for name, period in periods_ms.items():
        t = T0 + int(rng.uniform(0, 20) * MS)
        seq = 0
        while t < T0 + seconds * 1e9:
            t += int(period * MS * rng.uniform(0.5, 1.5))
            if name == "step_length" and gap[0] < t < gap[1]:
                continue
            phase = int((t - T0) // 700_000_000) % 3
            log = t + int(rng.uniform(0.05, 3.0) * MS)
            msg: Message
            if name == "force":
                msg = force_sample(
                    header(t, seq=seq),
                    fx_n=(9.0, 5.0, -2.0)[phase] + rng.normal(0, 1),
                    fy_n=0.5,
                    fz_n=(0.0, 8.0, 1.0)[phase],
                    valid=rng.random() > 0.01,
                )
            elif name == "step_length":
                mm = None if rng.random() < 0.03 else (420.0, 90.0, 250.0)[phase]
                found = 2 if mm is not None else 1
                msg = step_length(
                    header(t, seq=seq), step_length_mm=mm, markers_found=found, valid=found == 2
                )
            else:
                d = None if rng.random() < 0.3 else rng.uniform(0.1, 1.5)
                front = obstacle_reading("front", d, approach_velocity_mps=0.1)
                msg = obstacle_state(header(t, seq=seq), sensors=(front,))
            seq += 1
            if rng.random() < 0.02:  # garbage on the wire
                events.append(Event(log, keys[name], GARBAGE, log))
                inputs[name].append((log, order, None))
            else:
                events.append(event(log, msg, keys[name]))
                inputs[name].append((log, order, msg))
            order += 1
    for v in inputs.values():
        v.sort(key=lambda x: (x[0], x[1]))
    # Live estimates at 20 Hz naming what a live inbox would have held (or a neighbour).
    estimates = []
    k, now = 0, T0 + 7 * MS
    while now < T0 + seconds * 1e9:
        named = []
        for name in keys:
            ref = arrival(inputs[name], now)
            choice = rng.random()
            later = [m for log, _o, m in inputs[name] if now < log < now + 2 * MS and m]
            if choice < 0.2 and later:
                named.append(later[0].header.stamp_ns)  # type: ignore[attr-defined]
            elif choice < 0.25:
                named.append(12345)  # a stamp the recording does not hold
            else:
                named.append(None if ref is None else ref.header.stamp_ns)  # type: ignore[attr-defined]
        msg_e = estimate(now, k, (named[0], named[1], named[2]))
        log_e = now + int(rng.uniform(0.1, 2.0) * MS)
        events.append(event(log_e, msg_e, ESTIMATE.key(robot)))
        estimates.append((log_e, msg_e))
        k += 1
        now += 50 * MS + int(rng.uniform(-1, 1) * MS)
    return Session(events, inputs, estimates)


def arrival(stream: list[tuple[int, int, Message | None]], now_ns: int) -> Message | None:
    """Brute force: the newest valid message whose log time is ≤ now."""
    found = None
    for log, _order, msg in stream:
        if log <= now_ns and msg is not None:
            found = msg
    return found


def by_stamp(
    stream: list[tuple[int, int, Message | None]], stamp: int, until_ns: int
) -> Message | None:
    found = None
    for log, _order, msg in stream:
        if log <= until_ns and msg is not None and msg.header.stamp_ns == stamp:  # type: ignore[attr-defined]
            found = msg
    return found


def reference(
    session: Session,
    instants: Sequence[tuple[int, int, IntentionEstimate | None]],
    age_s: float,
    align: bool,
) -> list[Gathered]:
    out = []
    for now, log_e, recorded in instants:
        picked = []
        for name, stamp_field in (
            ("force", "force_stamp_ns"),
            ("step_length", "step_length_stamp_ns"),
            ("obstacle", "obstacle_stamp_ns"),
        ):
            stream = session.inputs[name]
            if align and recorded is not None:
                stamp = getattr(recorded, stamp_field)
                msg = (
                    None
                    if stamp is None
                    else (by_stamp(stream, stamp, log_e + ALIGN_LAG_NS) or arrival(stream, now))
                )
            else:
                msg = arrival(stream, now)
            picked.append(msg)
        out.append(gather(picked[0], picked[1], picked[2], now, age_s))  # type: ignore[arg-type]
    return out


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("align", [True, False])
def test_samples_at_recorded_estimates_match_a_brute_force_reference(
    tmp_path: Path, seed: int, align: bool
) -> None:
    session = random_session(seed)
    path = write(tmp_path / "rec.mcap", session.events)
    got, sampler = samples_of(path, Sampling(max_input_age_s=0.3, align=align))
    instants = [(m.header.stamp_ns, log, m) for log, m in session.estimates]
    expected = reference(session, instants, 0.3, align)
    assert sampler.resolved.sample_at == "estimates"
    assert [s.now_ns for s in got] == [i[0] for i in instants]
    assert [s.gathered for s in got] == expected
    reasons = {g.stale_reason.split(":")[0] for g in expected if g.inputs is None}
    assert {"step_length", "force"} <= reasons, "the session must include stale samples"
    if align:
        assert sampler.stats.unaligned > 0 and sampler.stats.aligned > 0


@pytest.mark.parametrize("seed", [4, 5])
def test_grid_samples_match_the_reference_at_the_rate_from_the_first_input(
    tmp_path: Path, seed: int
) -> None:
    session = random_session(seed)
    path = write(tmp_path / "rec.mcap", session.events, compression="lz4")
    got, _sampler = samples_of(path, Sampling(sample_at="grid", rate_hz=7.0, max_input_age_s=0.3))
    first = min(v[0][0] for v in session.inputs.values())
    last = max(v[-1][0] for v in session.inputs.values())
    instants = []
    k = 0
    while (t := first + round(k * 1e9 / 7.0)) <= last:
        instants.append((t, t, None))
        k += 1
    assert [s.now_ns for s in got] == [i[0] for i in instants]
    assert [s.gathered for s in got] == reference(session, instants, 0.3, align=False)
    assert got[0].gathered.stale_reason.endswith("none received")


def test_invalid_payloads_are_skipped_and_counted(tmp_path: Path) -> None:
    f = FORCE.key("r1")
    events = [
        event(T0 + 1 * MS, force_sample(header(T0), fx_n=9.0), f),
        Event(T0 + 2 * MS, f, GARBAGE, T0 + 2 * MS),
        Event(T0 + 3 * MS, f, b"{", T0 + 3 * MS),
        event(T0 + 4 * MS, step_length(header(T0), step_length_mm=400.0), STEP_LENGTH.key("r1")),
        event(T0 + 5 * MS, obstacle_state(header(T0)), OBSTACLE.key("r1")),
    ]
    path = write(tmp_path / "rec.mcap", events)
    got, sampler = samples_of(path, Sampling(sample_at="grid", rate_hz=250.0))
    last = got[-1].gathered
    assert last.inputs is not None and last.force_stamp_ns == T0  # the valid one, not garbage
    counts = sampler.stats.channels["force"]
    assert (counts.messages, counts.invalid) == (3, 2)
    _, full = samples_of(path, Sampling(sample_at="grid", rate_hz=1.0, validate_all=True))
    assert full.stats.channels["force"].invalid == 2
    assert full.stats.channels["force"].examined == 3


def test_reestimate_is_the_live_estimator_stale_stop_resets_history(tmp_path: Path) -> None:
    session = random_session(7)
    path = write(tmp_path / "rec.mcap", session.events)
    got, _ = samples_of(path, Sampling(max_input_age_s=0.3))
    params = EstimatorParams(history_length=8)
    results = [e.result for e in reestimate(got, params)]
    live = LiveEstimator(params)
    assert results == [live.step(s.gathered.inputs, s.now_ns) for s in got]
    stale = [k for k, r in enumerate(results) if r.stale]
    first_after = next(k for k in range(stale[0], len(results)) if not results[k].stale)
    fresh = LiveEstimator(params).step(got[first_after].gathered.inputs, got[first_after].now_ns)
    assert results[first_after].movement_corrected == fresh.movement_corrected  # history reset
    assert results[first_after - 1].behavior == "stop"


def test_robot_choice_metadata_defaults_and_bad_files(tmp_path: Path) -> None:
    events = [
        event(T0 + MS, force_sample(header(T0), fx_n=1.0), FORCE.key("r1")),
        event(T0 + MS, force_sample(header(T0), fx_n=1.0), FORCE.key("r2")),
    ]
    meta = {"config/intention": {"rate_hz": "2.5", "max_input_age_s": "0.25"}}
    path = write(tmp_path / "two.mcap", events, metadata=meta)
    with pytest.raises(RobotChoiceError, match="--robot"):
        samples_of(path, Sampling())
    with pytest.raises(RobotChoiceError, match="r3"):
        samples_of(path, Sampling(robot_id="r3"))
    _, sampler = samples_of(path, Sampling(robot_id="r2"))
    assert (sampler.resolved.rate_hz, sampler.resolved.max_input_age_s) == (2.5, 0.25)
    assert sampler.resolved.sample_at == "grid"
    with pytest.raises(SamplingError):
        samples_of(path, Sampling(robot_id="r2", sample_at="estimates"))
    truncated = tmp_path / "cut.mcap"
    truncated.write_bytes(path.read_bytes()[:-200])
    with pytest.raises(NotIndexedError, match="recover"):
        samples_of(truncated, Sampling(robot_id="r2"))


# --- the CLI ----------------------------------------------------------------------------


def session_file(tmp_path: Path) -> tuple[Path, list[Estimated]]:
    session = random_session(11)
    path = write(tmp_path / "rec.mcap", session.events)
    got, _ = samples_of(path, Sampling(max_input_age_s=0.3))
    return path, list(reestimate(got, EstimatorParams(history_length=6)))


def test_cli_estimate_to_csv(tmp_path: Path) -> None:
    path, expected = session_file(tmp_path)
    (tmp_path / "est.yaml").write_text("history_length: 6\n")
    out = tmp_path / "out.csv"
    args = [
        "estimate",
        str(path),
        "--output",
        str(out),
        "--config",
        str(tmp_path / "est.yaml"),
        "--max-input-age-s",
        "0.3",
    ]
    assert main(args) == 0
    with out.open(newline="") as f:
        assert f.readline().rstrip("\n") == OUTPUT_HEADER
        f.seek(0)
        rows = list(csv.DictReader(f))
    assert len(rows) == len(expected)
    first = expected[0].sample.now_ns
    for row, e in zip(rows, expected, strict=True):
        assert row["t"] == repr((e.sample.now_ns - first) / 1e9)
        assert row["behavior"] == e.result.behavior
        assert row["raw_behavior"] == e.result.raw_behavior
        for name in ("movement", "arm", "risk", "movement_corrected"):
            value = getattr(e.result, name)
            assert row[name] == ("nan" if math.isnan(value) else repr(value))
    assert any(row["movement"] == "nan" for row in rows)


def test_cli_estimate_to_mcap_is_a_valid_recording(tmp_path: Path) -> None:
    path, expected = session_file(tmp_path)
    (tmp_path / "est.yaml").write_text("history_length: 6\n")
    out = tmp_path / "out.mcap"
    args = [
        "estimate",
        str(path),
        "--output",
        str(out),
        "--config",
        str(tmp_path / "est.yaml"),
        "--max-input-age-s",
        "0.3",
    ]
    assert main(args) == 0
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out.mcap")]
    with out.open("rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None
        topics = {c.topic for c in summary.channels.values()}
        assert topics <= {ESTIMATE.key("r1"), MISOPERATION.key("r1")}
        for schema in summary.schemas.values():
            assert schema.encoding == "jsonschema"
            assert json.loads(schema.data)["title"] in {"IntentionEstimate", "MisoperationEpisode"}
        messages = [(c.topic, m) for _s, c, m in reader.iter_messages()]
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    estimates = [
        IntentionEstimate.model_validate_json(m.data)
        for t, m in messages
        if t == ESTIMATE.key("r1")
    ]
    episodes = [
        MisoperationEpisode.model_validate_json(m.data)
        for t, m in messages
        if t == MISOPERATION.key("r1")
    ]
    assert len(estimates) == len(expected)
    for msg, e in zip(estimates, expected, strict=True):
        assert msg.header.stamp_ns == e.sample.now_ns
        assert msg.behavior == e.result.behavior and msg.stale == e.result.stale
        assert (msg.movement is None) == e.result.stale
        if msg.movement is not None:
            assert msg.movement == e.result.movement
    closed = [e.result.episode for e in expected if e.result.episode is not None]
    assert [(p.start_stamp_ns, p.samples) for p in episodes] == [
        (c.start_ns, c.samples) for c in closed
    ]
    assert json.loads(metadata["lfr-estimate"]["estimator.history_length"]) == 6


def test_cli_refuses_bad_recordings_and_misused_options(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    assert main(["estimate", str(bad), "--output", str(tmp_path / "o.csv")]) == 2
    assert "recover" in capsys.readouterr().err
    assert not (tmp_path / "o.csv").exists()
    (tmp_path / "in.csv").write_text("t,fx,fy,fz,step_length,distance,velocity\n0,1,1,1,300,,0\n")
    assert (
        main(
            [
                "estimate",
                str(tmp_path / "in.csv"),
                "--output",
                str(tmp_path / "o.csv"),
                "--robot",
                "r1",
            ]
        )
        == 2
    )
    assert "only for an MCAP input" in capsys.readouterr().err
    assert main(["estimate", str(tmp_path / "in.csv"), "--output", str(tmp_path / "o.mcap")]) == 2
    assert main(["estimate", str(bad), "--output", str(tmp_path / "o.csv"), "--rate-hz", "-1"]) == 2


def test_cli_plot_from_a_recording(tmp_path: Path) -> None:
    path, _ = session_file(tmp_path)
    out = tmp_path / "locus.png"
    assert main(["plot", str(path), "--output", str(out), "--axes", "movement,risk"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_alignment_finds_an_input_the_recorder_heard_after_the_estimate(tmp_path: Path) -> None:
    r = "r1"
    # live used it at 100 ms; the recorder got it at 160 ms
    late = force_sample(header(T0 + 99 * MS, seq=1), fx_n=9.0)
    events = [
        event(T0 + 1 * MS, force_sample(header(T0), fx_n=-9.0), FORCE.key(r)),
        event(T0 + 2 * MS, step_length(header(T0), step_length_mm=400.0), STEP_LENGTH.key(r)),
        event(T0 + 3 * MS, obstacle_state(header(T0)), OBSTACLE.key(r)),
        event(
            T0 + 101 * MS,
            estimate(T0 + 100 * MS, 0, (late.header.stamp_ns, T0, T0)),
            ESTIMATE.key(r),
        ),
        event(T0 + 160 * MS, late, FORCE.key(r)),
    ]
    path = write(tmp_path / "rec.mcap", events)
    (aligned,), sampler = samples_of(path, Sampling())
    assert aligned.gathered.force_stamp_ns == late.header.stamp_ns
    assert aligned.gathered.inputs is not None and aligned.gathered.inputs.fx_n == 9.0
    assert (sampler.stats.aligned, sampler.stats.unaligned) == (1, 0)
    (by_arrival,), _ = samples_of(path, Sampling(align=False))
    assert by_arrival.gathered.force_stamp_ns == T0
