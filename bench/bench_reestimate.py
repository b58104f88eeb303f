"""``lfr estimate FILE.mcap`` over a generated one-hour recording at the sim rates: × real time.

The recording: 1.2 kHz leader/force, 30 Hz leader/step_length, 30 Hz follower/obstacle (four
sensors), 5 Hz intention/estimate naming the input stamps it used, and 50 Hz motion/command
(not read by the estimator, there to be skipped), written through McapSink with its defaults
(zstd, 1 MiB / 1 s chunks). Payloads are the JSON the pydantic models dump (rendered from
templates so that generating an hour takes seconds, checked against the models at start-up).
The operator cycles through walking, arm work and standing still, the step length drops
out for 2 s every 5 minutes (a stale gap) and one force payload in 100 000 is garbage.

Timed, in the same run:
- ``lfr estimate REC.mcap --output OUT.csv`` and ``--output OUT.mcap`` (the CLI's main, in process);
- baseline: the bare ``make_reader(...).iter_messages()`` loop over the same file (every channel,
  no decoding), which is what a reader built on the mcap library alone would pay before parsing;
- baseline: that loop plus pydantic ``model_validate_json`` of the three input channels and
  the estimates (the straightforward implementation).

    .venv/bin/python bench/bench_reestimate.py [--minutes M] [--keep FILE]
"""

from __future__ import annotations

import argparse
import contextlib
import heapq
import io
import json
import math
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

from mcap.reader import make_reader

from mcapkit.sink import McapSink, SchemaSpec, SinkParams
from schemas.messages import (
    ForceSample,
    IntentionEstimate,
    Message,
    MotionCommand,
    ObstacleState,
    StepLength,
)
from schemas.topics import ESTIMATE, FORCE, MOTION_COMMAND, OBSTACLE, STEP_LENGTH
from tools.estimate.cli import main as lfr

T0_NS = 1_767_225_600_000_000_000
ROBOT = "r1"
HOP_NS = 150_000  # publish → recorder receive on loopback
RATES_HZ = {"force": 1200, "step": 30, "obstacle": 30, "estimate": 5, "command": 50}
GAP_EVERY_S, GAP_S = 300, 2.0  # step length lost for 2 s every 5 min
GARBAGE_EVERY = 100_000

FORCE_T = (
    '{{"header":{{"stamp_ns":{s},"seq":{q},"source":"leader_sensor"}},"fx_n":{fx!r},'
    '"fy_n":{fy!r},"fz_n":{fz!r},"mx_nm":0.01,"my_nm":-0.002,"mz_nm":0.0005,"status":'
    '{{"calibration_error":false,"sensor_error":false,"over_rated_load":false}},'
    '"valid":true,"samples_averaged":1}}'
)
STEP_T = (
    '{{"header":{{"stamp_ns":{s},"seq":{q},"source":"vision"}},"step_length_mm":{mm},'
    '"markers_found":{n},"valid":{v}}}'
)
READING_T = '{{"position":"{p}","distance_m":{d},"approach_velocity_mps":{v!r}}}'
OBSTACLE_T = '{{"header":{{"stamp_ns":{s},"seq":{q},"source":"gateway"}},"sensors":[{r}]}}'
ESTIMATE_T = (
    '{{"header":{{"stamp_ns":{s},"seq":{q},"source":"intention"}},"movement":0.5,"arm":-0.5,'
    '"risk":-0.5,"movement_corrected":0.5,"arm_corrected":-0.5,"risk_corrected":-0.5,'
    '"behavior":"move","raw_behavior":"move","stale":false,"stale_reason":"",'
    '"method":"paper","force_stamp_ns":{f},"step_length_stamp_ns":{st},'
    '"obstacle_stamp_ns":{o},"oldest_input_age_s":0.02}}'
)
COMMAND_T = (
    '{{"header":{{"stamp_ns":{s},"seq":{q},"source":"motion"}},"left_wheel_mps":0.1,'
    '"right_wheel_mps":0.1,"lift_mps":0.0,"arm_mps":0.0,"outrigger":"hold","behavior":"move",'
    '"deadline_ns":{s},"estimate_seq":{q},"emergency_stop":false}}'
)


def _phase(t_s: float) -> int:
    return int(t_s // 20) % 3  # 0 walk, 1 arm work, 2 stand still


def _stamps(rate_hz: int, seconds: float) -> Iterator[tuple[int, int]]:
    for i in range(int(seconds * rate_hz)):
        yield T0_NS + round(i * 1e9 / rate_hz), i


def _forces(seconds: float) -> Iterator[tuple[int, str, str]]:
    for stamp_ns, i in _stamps(RATES_HZ["force"], seconds):
        t_s = (stamp_ns - T0_NS) / 1e9
        if i % GARBAGE_EVERY == GARBAGE_EVERY - 1:
            yield stamp_ns, "force", '{"fx_n": "NaN"}'
            continue
        phase, wobble = _phase(t_s), math.sin(t_s * 3.1)
        fx = (9.0, 6.0, 0.2)[phase] + wobble
        fz = (0.0, 8.0, 0.1)[phase] + 0.5 * wobble
        yield stamp_ns, "force", FORCE_T.format(s=stamp_ns, q=i, fx=fx, fy=0.3 * wobble, fz=fz)


def _steps(seconds: float) -> Iterator[tuple[int, str, str]]:
    for stamp_ns, i in _stamps(RATES_HZ["step"], seconds):
        t_s = (stamp_ns - T0_NS) / 1e9
        if t_s % GAP_EVERY_S > GAP_EVERY_S - GAP_S:
            continue  # markers out of view: the camera publishes nothing
        mm = (420.0, 90.0, 250.0)[_phase(t_s)] + 20 * math.sin(t_s)
        yield stamp_ns, "step", STEP_T.format(s=stamp_ns, q=i, mm=repr(mm), n=2, v="true")


def _obstacles(seconds: float) -> Iterator[tuple[int, str, str]]:
    for stamp_ns, i in _stamps(RATES_HZ["obstacle"], seconds):
        t_s = (stamp_ns - T0_NS) / 1e9
        front = 0.3 + 0.9 * abs(math.sin(t_s / 7))
        readings = ",".join(
            READING_T.format(p=p, d=repr(front) if p == "front" else "null", v=0.05)
            for p in ("front", "back", "left", "right")
        )
        yield stamp_ns, "obstacle", OBSTACLE_T.format(s=stamp_ns, q=i, r=readings)


def _commands(seconds: float) -> Iterator[tuple[int, str, str]]:
    for stamp_ns, i in _stamps(RATES_HZ["command"], seconds):
        yield stamp_ns, "command", COMMAND_T.format(s=stamp_ns, q=i)


def _newest(rate_hz: int, now_ns: int) -> int:
    return T0_NS + round(math.floor((now_ns - T0_NS) * rate_hz / 1e9) * 1e9 / rate_hz)


def _estimates(seconds: float) -> Iterator[tuple[int, str, str]]:
    # Ticks offset by 0.4 ms so they fall between force samples, as a real loop's would.
    for stamp_ns, i in _stamps(RATES_HZ["estimate"], seconds):
        now_ns = stamp_ns + 400_000
        yield (
            now_ns,
            "estimate",
            ESTIMATE_T.format(
                s=now_ns,
                q=i,
                f=_newest(RATES_HZ["force"], now_ns),
                st=_newest(RATES_HZ["step"], now_ns),
                o=_newest(RATES_HZ["obstacle"], now_ns),
            ),
        )


MODELS: dict[str, type[Message]] = {
    "force": ForceSample,
    "step": StepLength,
    "obstacle": ObstacleState,
    "estimate": IntentionEstimate,
    "command": MotionCommand,
}
KEYS = {
    "force": FORCE.key(ROBOT),
    "step": STEP_LENGTH.key(ROBOT),
    "obstacle": OBSTACLE.key(ROBOT),
    "estimate": ESTIMATE.key(ROBOT),
    "command": MOTION_COMMAND.key(ROBOT),
}


def check_templates() -> None:
    """Each template renders a payload its model accepts (so the bench decodes real messages)."""
    for stream in (_forces(0.01), _steps(0.1), _obstacles(0.1), _estimates(0.5), _commands(0.1)):
        _stamp, kind, payload = next(stream)
        MODELS[kind].model_validate_json(payload)


def write_recording(directory: Path, seconds: float) -> Path:
    sink = McapSink(SinkParams(directory=directory, label="bench"))
    schemas = {
        kind: SchemaSpec(m.__name__, json.dumps(m.model_json_schema()))
        for kind, m in MODELS.items()
    }
    streams = (
        _forces(seconds),
        _steps(seconds),
        _obstacles(seconds),
        _estimates(seconds),
        _commands(seconds),
    )
    seqs = dict.fromkeys(MODELS, 0)
    for stamp_ns, kind, payload in heapq.merge(*streams):
        sink.write(
            KEYS[kind],
            payload.encode(),
            log_time_ns=stamp_ns + HOP_NS,
            publish_time_ns=stamp_ns,
            sequence=seqs[kind],
            schema=schemas[kind],
        )
        seqs[kind] += 1
    sink.close()
    return sink.stats.files[0]


def _time_cli(path: Path, output: Path) -> float:
    start_s = time.perf_counter()
    with contextlib.redirect_stderr(io.StringIO()):
        code = lfr(["estimate", str(path), "--output", str(output)])
    elapsed_s = time.perf_counter() - start_s
    assert code == 0, f"lfr estimate exited {code}"
    return elapsed_s


def _time_bare(path: Path) -> tuple[float, int]:
    start_s, count = time.perf_counter(), 0
    with path.open("rb") as stream:
        for _ in make_reader(stream).iter_messages():
            count += 1
    return time.perf_counter() - start_s, count


def _time_bare_validate(path: Path) -> tuple[float, int]:
    models = {KEYS[k]: MODELS[k] for k in ("force", "step", "obstacle", "estimate")}
    start_s, count = time.perf_counter(), 0
    with path.open("rb") as stream:
        for _schema, channel, message in make_reader(stream).iter_messages():
            model = models.get(channel.topic)
            if model is not None:
                with contextlib.suppress(ValueError):
                    model.model_validate_json(message.data)
                count += 1
    return time.perf_counter() - start_s, count


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0, help="recording length")
    parser.add_argument("--keep", type=Path, help="use/keep the recording at this path")
    args = parser.parse_args()
    seconds = args.minutes * 60
    check_templates()
    with tempfile.TemporaryDirectory() as tmp:
        path = args.keep
        if path is None or not path.exists():
            start_s = time.perf_counter()
            written = write_recording(Path(tmp), seconds)
            print(f"generated {seconds:.0f} s recording in {time.perf_counter() - start_s:.1f} s")
            if path is not None:
                written.replace(path)
            path = path or written
        print(f"recording: {path.stat().st_size / 1e6:.1f} MB")
        csv_s = _time_cli(path, Path(tmp) / "out.csv")
        mcap_s = _time_cli(path, Path(tmp) / "out.mcap")
        rows = sum(1 for _ in (Path(tmp) / "out.csv").open()) - 1
        bare_s, bare_n = _time_bare(path)
        validate_s, validate_n = _time_bare_validate(path)
    print(f"messages: {bare_n} in all, {validate_n} on the estimator's channels; {rows} samples")
    for name, elapsed_s in (
        ("lfr estimate -> CSV", csv_s),
        ("lfr estimate -> MCAP", mcap_s),
        ("baseline: bare iter_messages", bare_s),
        ("baseline: iter_messages + pydantic", validate_s),
    ):
        print(f"{name:36s} {elapsed_s:8.2f} s = {seconds / elapsed_s:7.1f}x real time")
    print(
        f"lfr estimate -> CSV is {bare_s / csv_s:.2f}x the bare reader's speed and "
        f"{validate_s / csv_s:.2f}x the straightforward decoder's"
    )


if __name__ == "__main__":
    main()
