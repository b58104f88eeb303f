"""Quality metrics on hand-made behavior sequences, and the quality targets on a small campaign."""

from __future__ import annotations

import numpy as np

from services.intention.behavior_map import (
    AVOID_DURING_ARM_OPERATION,
    AVOID_DURING_MOVEMENT,
    MOVE,
    OPERATE_ARM,
    STOP,
)
from services.intention.params import EstimatorParams
from tools.quality.campaign import Burst, generate_campaign
from tools.quality.metrics import (
    AvoidOutcome,
    avoid_comparison,
    burst_suppressed,
    follow_delay_s,
    harmful,
    score_method,
)
from tools.quality.report import method_params

U8 = np.uint8


def codes(*values: int) -> np.ndarray:
    return np.array(values, dtype=U8)


def test_harmful_is_driving_the_other_part_of_the_robot() -> None:
    behavior = codes(MOVE, AVOID_DURING_MOVEMENT, STOP, OPERATE_ARM, AVOID_DURING_ARM_OPERATION)
    arm = np.full(5, OPERATE_ARM, dtype=U8)
    move = np.full(5, MOVE, dtype=U8)
    assert harmful(behavior, arm).tolist() == [True, True, False, False, False]
    assert harmful(behavior, move).tolist() == [False, False, False, True, True]
    assert not harmful(behavior, np.full(5, STOP, dtype=U8)).any()


def test_a_burst_counts_until_one_second_after_its_end() -> None:
    burst = Burst(start=2, end=4, kind="foot_slip", intention=OPERATE_ARM, since_change_s=1.0)
    harm = np.zeros(12, dtype=bool)
    harm[8] = True  # 4 samples (0.8 s) after the end: inside the window
    assert not burst_suppressed(harm, burst, 0.2)
    harm[8], harm[9] = False, True  # 5 samples (1.0 s) after: outside
    assert burst_suppressed(harm, burst, 0.2)


def test_follow_delay_needs_one_second_of_the_new_behavior() -> None:
    behavior = codes(STOP, MOVE, STOP, MOVE, AVOID_DURING_MOVEMENT, MOVE, MOVE, MOVE, STOP)
    assert follow_delay_s(behavior, 0, 9, MOVE, 0.2) == 3 * 0.2
    assert follow_delay_s(behavior, 0, 7, MOVE, 0.2) is None


def test_avoid_comparison_counts_later_and_never() -> None:
    ref = [AvoidOutcome("fixed", 0.6), AvoidOutcome("moving", 0.8), AvoidOutcome("fixed", None)]
    mine = [AvoidOutcome("fixed", 0.6), AvoidOutcome("moving", None), AvoidOutcome("fixed", 0.3)]
    later, runs, lost = avoid_comparison(mine, ref)
    assert (later, runs) == (1, 2)
    assert lost == 0.4


def test_adaptive_meets_the_quality_targets_and_the_paper_does_not() -> None:
    sessions = generate_campaign(list(range(2000, 2030)))
    base = EstimatorParams()
    adaptive = score_method(method_params("adaptive", base), sessions)
    paper = score_method(method_params("paper", base), sessions)
    raw = score_method(method_params("no_history", base), sessions)
    short, long = adaptive.suppression(0.0, 1.0), adaptive.suppression(1.1, 1.6)
    assert short[1] > 50 and long[1] > 30
    assert short[0] / short[1] >= 0.95 and long[0] / long[1] >= 0.80
    assert adaptive.follow_quantile(0.5) <= 0.6 and adaptive.follow_quantile(0.9) <= 1.2
    assert avoid_comparison(adaptive.avoid, raw.avoid)[0] == 0
    paper_short = paper.suppression(0.0, 1.0)
    assert paper_short[0] / paper_short[1] < 0.95
    assert raw.suppression()[0] == 0
