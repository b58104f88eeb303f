"""services.intention.wire: the estimate and episode messages, live and offline alike."""

from __future__ import annotations

import math

from schemas.messages import Behavior, Header
from services.intention.estimator import Episode, EstimateResult, EstimatorInputs
from services.intention.inputs import Gathered
from services.intention.wire import episode_message, estimate_message

HEADER = Header(stamp_ns=5_000_000_000, seq=7, source="test")
MOVE, STOP = Behavior.MOVE, Behavior.STOP


def _used(stale_reason: str = "") -> Gathered:
    inputs = EstimatorInputs(fx_n=1.0, fy_n=0.0, fz_n=0.0, step_length_mm=300.0, obstacles=())
    return Gathered(inputs, stale_reason, 1, 2, None, 0.02)


def test_estimate_carries_the_result_and_the_inputs_it_used() -> None:
    result = EstimateResult(5_000_000_000, 0.5, -0.5, -0.2, 0.4, -0.4, -0.1, MOVE, MOVE, False)
    msg = estimate_message(HEADER, result, _used())
    assert msg.header == HEADER
    assert (msg.movement, msg.arm_corrected, msg.behavior, msg.stale) == (0.5, -0.4, "move", False)
    assert (msg.force_stamp_ns, msg.step_length_stamp_ns, msg.obstacle_stamp_ns) == (1, 2, None)
    assert msg.oldest_input_age_s == 0.02


def test_a_stale_stop_sends_null_indices_and_its_reason() -> None:
    nan = math.nan
    result = EstimateResult(5_000_000_000, nan, nan, nan, nan, nan, nan, STOP, STOP, True)
    msg = estimate_message(HEADER, result, _used("force: too old"))
    assert (msg.movement, msg.risk_corrected, msg.stale) == (None, None, True)
    assert msg.stale_reason == "force: too old"


def test_episode_message() -> None:
    episode = Episode(1_000_000_000, 2_500_000_000, 8, MOVE, STOP)
    msg = episode_message(HEADER, episode)
    assert (msg.start_stamp_ns, msg.end_stamp_ns, msg.duration_s) == (10**9, 25 * 10**8, 1.5)
    assert (msg.raw_behavior, msg.kept_behavior, msg.samples) == ("move", "stop", 8)
