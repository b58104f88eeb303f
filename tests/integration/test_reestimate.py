"""The same estimate from a recording and from the live service.

On loopback zenoh: an operator publishes the three inputs, the live intention service
estimates at 50 Hz, the recorder service writes everything to MCAP, and a watcher keeps what
the service published. The recording is then re-estimated offline with the same parameters
(``lfr estimate REC.mcap``) and must equal the live estimates sample for sample: indices to
1e-12, behaviors, staleness and the misoperation episodes. The session has history holding a
behavior through a slip (a misoperation episode), invalid payloads, lost markers and a gap in
all inputs longer than the stale limit.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

from mcap.reader import make_reader

from mcapkit.sink import SinkParams
from schemas.messages import IntentionEstimate, MisoperationEpisode
from schemas.topics import ESTIMATE, MISOPERATION
from services.intention.params import EstimatorParams
from services.intention.service import IntentionSettings
from services.intention.service import serve as intention
from services.recorder.service import RecorderSettings
from services.recorder.service import serve as record
from tests.helpers import running, wait_for
from tests.integration.test_intention_service import Operator
from tools.estimate.cli import main as lfr
from tools.estimate.sampling import RecordingSampler, Sampling, reestimate

PARAMS = EstimatorParams(history_length=10)
MAX_AGE_S = 0.3


def _run_session(op: Operator, estimates, bus, seen: list[IntentionEstimate]) -> None:
    """Arm work, a slip to walking (history holds the arm), garbage, lost markers, a gap."""

    def drive(fx: float, fz: float, step_mm: float | None, until, timeout_s: float = 5.0):
        def tick() -> bool:
            op.send(fx, fz, step_mm)
            seen.extend(r.msg for r in estimates.poll())
            time.sleep(0.005)
            return any(map(until, seen[-20:]))

        wait_for(tick, timeout_s)

    def hold(fx: float, fz: float, step_mm: float | None, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            op.send(fx, fz, step_mm)
            time.sleep(0.005)

    drive(8.0, 8.0, 80.0, lambda m: m.behavior == "operate_arm")
    hold(8.0, 8.0, 80.0, 0.5)
    drive(8.0, 0.0, 450.0, lambda m: m.raw_behavior == "move")  # the slip
    drive(8.0, 8.0, 80.0, lambda m: m.raw_behavior == "operate_arm")
    for payload in (b"{", b'{"fx_n": "NaN"}', b"null"):
        bus.put_raw(op.force.key, payload, "application/json")
    hold(8.0, 8.0, 80.0, 0.3)
    drive(8.0, 8.0, None, lambda m: m.stale and "markers" in m.stale_reason)
    time.sleep(0.6)  # nothing at all: stale by age
    drive(8.0, 0.0, 450.0, lambda m: m.behavior == "move")
    hold(8.0, 0.0, 450.0, 0.5)


def test_offline_reestimate_equals_the_live_service(
    make_bus, robot_id, zenoh_settings, tmp_path: Path
) -> None:
    watcher, operator_bus = make_bus("watcher"), make_bus("operator")
    live_estimates, live_episodes = watcher.subscribe(ESTIMATE), watcher.subscribe(MISOPERATION)
    op = Operator(operator_bus)
    recorder = RecorderSettings(
        robot_id=robot_id,
        zenoh=zenoh_settings,
        sink=SinkParams(directory=tmp_path / "rec", label="eq"),
    )
    service = IntentionSettings(
        robot_id=robot_id,
        zenoh=zenoh_settings,
        rate_hz=50.0,
        max_input_age_s=MAX_AGE_S,
        estimator=PARAMS,
    )
    published: list[IntentionEstimate] = []
    with running(record, recorder, make_bus("recorder")):
        service_bus = make_bus("intention")
        with running(intention, service, service_bus):

            def some_published() -> bool:
                published.extend(r.msg for r in live_estimates.poll())
                return len(published) > 10

            wait_for(some_published)  # the recorder hears the service before inputs flow
            probe = make_bus("probe").subscribe(ESTIMATE)
            wait_for(lambda: probe.poll())
            _run_session(op, live_estimates, operator_bus, published)
        time.sleep(0.5)  # the last estimates reach the recorder
    published.extend(r.msg for r in live_estimates.poll())
    episodes_live: list[MisoperationEpisode] = [r.msg for r in live_episodes.poll()]
    (path,) = (tmp_path / "rec").glob("*.mcap")

    with path.open("rb") as stream:
        sampling = Sampling(max_input_age_s=MAX_AGE_S, validate_all=True)
        sampler = RecordingSampler(stream, sampling)
        offline = list(reestimate(sampler, PARAMS))
    by_stamp = {e.sample.now_ns: e for e in offline}

    # The session holds what the test is about.
    assert any(m.stale and "old" in m.stale_reason for m in published)
    assert any(m.stale and "markers" in m.stale_reason for m in published)
    assert any(not m.stale and m.behavior != m.raw_behavior for m in published)
    assert any(e.raw_behavior == "move" and e.kept_behavior == "operate_arm" for e in episodes_live)
    # With validate_all every payload is checked: the same invalid count as the live inboxes.
    assert sampler.stats.channels["force"].invalid == 3
    assert (
        sum(c.invalid for c in sampler.stats.channels.values())
        == (service_bus.counters()["invalid"])
    )
    assert sampler.stats.unaligned == 0

    # Every live estimate the recording holds is re-estimated identically.
    recorded = [m for m in published if m.header.stamp_ns in by_stamp]
    assert len(recorded) >= len(published) - 12  # at most the ones before the recorder heard
    assert all(
        not m.stale or "none received" in m.stale_reason
        for m in published
        if m.header.stamp_ns not in by_stamp
    )
    assert len(offline) == len(recorded)
    for live in recorded:
        mine = by_stamp[live.header.stamp_ns].result
        assert (mine.behavior, mine.raw_behavior, mine.stale) == (
            live.behavior,
            live.raw_behavior,
            live.stale,
        )
        for name in (
            "movement",
            "arm",
            "risk",
            "movement_corrected",
            "arm_corrected",
            "risk_corrected",
        ):
            value, expected = getattr(mine, name), getattr(live, name)
            if expected is None:
                assert math.isnan(value), name
            else:
                assert abs(value - expected) <= 1e-12, (name, value, expected)
    mine_episodes = [
        (
            e.result.episode.start_ns,
            e.result.episode.end_ns,
            e.result.episode.samples,
            e.result.episode.raw_behavior,
            e.result.episode.kept_behavior,
        )
        for e in offline
        if e.result.episode is not None
    ]
    first_ns = offline[0].sample.now_ns
    assert mine_episodes == [
        (e.start_stamp_ns, e.end_stamp_ns, e.samples, e.raw_behavior, e.kept_behavior)
        for e in episodes_live
        if e.start_stamp_ns >= first_ns
    ]

    # The CLI path writes the same estimates into an MCAP file.
    (tmp_path / "est.yaml").write_text("history_length: 10\n")
    out = tmp_path / "again.mcap"
    assert (
        lfr(
            [
                "estimate",
                str(path),
                "--output",
                str(out),
                "--config",
                str(tmp_path / "est.yaml"),
                "--max-input-age-s",
                str(MAX_AGE_S),
            ]
        )
        == 0
    )
    with out.open("rb") as stream:
        again = [
            IntentionEstimate.model_validate_json(m.data)
            for _s, c, m in make_reader(stream).iter_messages()
            if c.topic.endswith("intention/estimate")
        ]
    assert [(m.header.stamp_ns, m.behavior, m.movement_corrected) for m in again] == [
        (m.header.stamp_ns, m.behavior, m.movement_corrected) for m in recorded
    ]
