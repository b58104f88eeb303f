"""Campaign sessions: seeded, shaped as documented, with bursts that contradict the intention."""

from __future__ import annotations

import numpy as np
import pytest

from services.intention.behavior_map import MOVE, OPERATE_ARM, STOP
from services.intention.estimator import BatchEstimator
from services.intention.params import EstimatorParams
from tools.quality.campaign import (
    CampaignConfig,
    CampaignConfigError,
    generate_campaign,
    generate_session,
)

SESSIONS = generate_campaign(list(range(20)))


def test_the_same_seed_gives_the_same_session() -> None:
    a, b = generate_session(3), generate_session(3)
    assert a.bursts == b.bursts and a.changes == b.changes and a.obstacles == b.obstacles
    assert np.array_equal(a.inputs.fx_n, b.inputs.fx_n)
    assert not np.array_equal(a.inputs.fx_n[:50], generate_session(4).inputs.fx_n[:50])


def test_bursts_sit_inside_one_driving_segment_with_the_scoring_margins() -> None:
    for s in SESSIONS:
        margin = round(1.0 / s.period_s)
        for burst in s.bursts:
            length = burst.end - burst.start
            assert 1 <= length <= 8
            segment = s.intention[burst.start - margin : burst.end + margin]
            assert set(segment.tolist()) == {burst.intention}
            assert burst.intention in (MOVE, OPERATE_ARM)
            assert burst.since_change_s >= 1.0 - 1e-9


def test_every_burst_makes_the_raw_behavior_contradict_the_intention() -> None:
    raw_params = EstimatorParams(use_history=False)
    for s in SESSIONS:
        raw = BatchEstimator(raw_params).run(s.inputs).behavior
        for burst in s.bursts:
            codes = raw[burst.start : burst.end]
            wrong = {MOVE, 1} if burst.intention == OPERATE_ARM else {OPERATE_ARM, 3}
            assert np.isin(codes, list(wrong)).mean() > 0.8, burst


def test_segments_are_genuine_changes_with_the_documented_lengths() -> None:
    for s in SESSIONS:
        assert s.intention[0] == STOP
        for change in s.changes:
            assert change.intention != change.previous
            assert 3.0 - 1e-9 <= (change.end - change.index) * s.period_s <= 12.0 + 1e-9
            assert s.intention[change.index - 1] == change.previous


def test_obstacles_approach_and_stop_at_a_tenth_of_a_metre() -> None:
    runs = [(s, r) for s in SESSIONS for r in s.obstacles]
    assert runs
    for s, run in runs:
        d = s.inputs.distance_m[run.start : run.end]
        assert np.all(np.isfinite(d)) and d[0] > 1.4 and d.min() > 0.05
        assert np.all(s.intention[run.start : run.end] != STOP)
    assert {r.kind for _, r in runs} == {"fixed", "moving"}


def test_a_bad_config_is_rejected() -> None:
    with pytest.raises(CampaignConfigError):
        CampaignConfig(segment_min_s=5.0, segment_max_s=2.0)
