"""The paper's three scenarios (section 5) on the committed scenario files.

Conclusions asserted (the paper's, which this project must reproduce):
- Scenario 1 (foot slip while operating the arm): with history the estimate never enters
  ``move``; without history it does.
- Scenario 2 (legs closed while moving): with history it never enters ``operate_arm``;
  without history it does.
- Scenario 3 (moving at an obstacle): history delays ``avoid_during_movement``; the
  conservative risk history removes the delay.
Each runs on several noise seeds, through the live path (the batch path is bit-identical).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from services.intention.estimator import EstimateResult, EstimatorInputs, LiveEstimator
from services.intention.params import load_params
from services.scenario import OperatorInputs, load_scenario, sample

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "config" / "scenarios"
PARAMS = load_params(ROOT / "config" / "estimator.yaml")
SEEDS = (0, 1, 2, 3)


def run(name: str, seed: int, **overrides: object) -> list[tuple[OperatorInputs, EstimateResult]]:
    scenario = load_scenario(SCENARIOS / name)
    est = LiveEstimator(PARAMS.model_copy(update=overrides))
    out = []
    for k, x in enumerate(sample(scenario, period_s=0.2, seed=seed)):
        inputs = EstimatorInputs(
            *x.force_n, x.step_length_mm, ((x.obstacle_distance_m, x.obstacle_velocity_mps),)
        )
        out.append((x, est.step(inputs, k * 200_000_000)))
    return out


def behaviors(results: list[tuple[OperatorInputs, EstimateResult]]) -> list[str]:
    return [r.behavior for _, r in results]


def test_history_fills_before_each_misoperation() -> None:
    for name in ("scenario1_foot_slip.yaml", "scenario2_legs_closed.yaml"):
        segments = load_scenario(SCENARIOS / name).segments
        slip = next(i for i, s in enumerate(segments) if s.misoperation)
        assert segments[slip - 1].duration_s >= 0.2 * PARAMS.history_length
        assert segments[slip].duration_s == 1.0  # "each misoperation was performed for 1 s"


@pytest.mark.parametrize("seed", SEEDS)
def test_scenario1_history_never_enters_move(seed: int) -> None:
    with_history = run("scenario1_foot_slip.yaml", seed)
    without = run("scenario1_foot_slip.yaml", seed, use_history=False)
    assert "move" in behaviors(without)
    assert "move" not in behaviors(with_history)
    slip = [r for x, r in with_history if x.misoperation]
    assert len(slip) == 5 and all(r.raw_behavior == "move" for r in slip)
    assert all(r.behavior == "operate_arm" for r in slip)
    episodes = [r.episode for _, r in with_history if r.episode is not None]
    assert [(e.raw_behavior, e.kept_behavior, e.samples) for e in episodes] == [
        ("move", "operate_arm", 5)
    ]
    assert episodes[0].duration_s == pytest.approx(1.0)


@pytest.mark.parametrize("seed", SEEDS)
def test_scenario2_history_never_enters_operate_arm(seed: int) -> None:
    with_history = run("scenario2_legs_closed.yaml", seed)
    without = run("scenario2_legs_closed.yaml", seed, use_history=False)
    assert "operate_arm" in behaviors(without)
    assert "operate_arm" not in behaviors(with_history)
    closed = [r for x, r in with_history if x.misoperation]
    assert all(r.raw_behavior == "operate_arm" for r in closed)
    # Before and after the misoperation the operator's intention (move) is estimated.
    steady = [r.behavior for x, r in with_history if x.label == "move"]
    assert steady and all(b == "move" for b in steady)


def first_avoid(results: list[tuple[OperatorInputs, EstimateResult]]) -> float:
    return next(x.t_s for x, r in results if r.behavior == "avoid_during_movement")


@pytest.mark.parametrize("seed", SEEDS)
def test_scenario3_history_delays_avoid_and_conservative_removes_the_delay(seed: int) -> None:
    without = run("scenario3_obstacle.yaml", seed, use_history=False)
    paper = run("scenario3_obstacle.yaml", seed)
    conservative = run("scenario3_obstacle.yaml", seed, risk_history="conservative")
    # Without history the locus first moves, then avoids as the obstacle nears (Fig. 18).
    assert behaviors(without)[0] == "move"
    t_raw = first_avoid(without)
    # With history it stays in move longer, then avoids all the same (Fig. 19).
    t_paper = first_avoid(paper)
    assert t_paper > t_raw
    assert paper[-1][1].behavior == "avoid_during_movement"
    # Conservative: history may raise risk, never lower it, so no delay.
    assert first_avoid(conservative) == t_raw
    assert all(r.risk_corrected >= r.risk for _, r in conservative)
