"""Campaign sessions through the simulated follower (tools/quality/closed_loop.py).

Hand-built sessions (no noise, short) so each test can say exactly what must happen; one
campaign session checks the loop is deterministic and its figures are consistent.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest

from services.intention.behavior_map import MOVE, OPERATE_ARM, STOP
from services.intention.estimator import BatchInputs
from services.intention.params import EstimatorParams
from services.motion.generator import MotionParams
from services.sim_follower.world import Pose2D
from tools.quality import cli
from tools.quality.campaign import (
    Burst,
    Change,
    ObstacleKind,
    ObstacleRun,
    Session,
    generate_campaign,
)
from tools.quality.closed_loop import (
    EFFECT_THRESHOLDS,
    QUANTITIES,
    BurstEffect,
    ClosedLoopConfig,
    LoopConfigError,
    ObstacleOutcome,
    SimScore,
    Trace,
    arc_pose,
    burst_effect,
    run_session,
    score_methods_sim,
    score_session_sim,
)
from tools.quality.families import FAMILIES, FamilyName
from tools.quality.report import method_params, sim_burst_table, sim_families_table

PERIOD_S = 0.2
BASE = EstimatorParams()
# The generator's guards off as well as avoid: nothing but the estimator between the
# operator's push and the box (a 1 µs TTC never fires; no keep-out distance).
UNGUARDED = ClosedLoopConfig(avoid=False, motion=MotionParams(keep_out_m=0.0, ttc_stop_s=1e-6))


def samples(seconds: float) -> int:
    return round(seconds / PERIOD_S)


def arm_work_with_slip(slip_s: float, slipped: bool = True) -> Session:
    """2 s standing, then arm work (fx = fz = 8 N, legs together) with a foot slip at 9 s.

    ``slipped=False`` keeps the burst's record but not its inputs: a window with no
    misoperation in it.
    """
    n, start = samples(16.0), samples(2.0)
    first = samples(9.0)
    last = first + samples(slip_s)
    working = np.arange(n) >= start
    fx = np.where(working, 8.0, 0.0)
    step = np.full(n, 90.0)
    if slipped:
        step[first:last] = 430.0  # the feet slide apart: the step length says "move"
    intention = np.where(working, OPERATE_ARM, STOP).astype(np.uint8)
    inputs = BatchInputs(fx, np.zeros(n), fx.copy(), step, np.full(n, np.inf), np.zeros(n))
    burst = Burst(first, last, "foot_slip", OPERATE_ARM, (first - start) * PERIOD_S)
    return Session(1, PERIOD_S, inputs, intention, (burst,), (Change(start, n, MOVE, STOP),), ())


def drive_at(kind: ObstacleKind, distance_m: float, speed_mps: float, fy_n: float) -> Session:
    """1 s standing, then moving (fx 14 N, legs apart) with an obstacle from 3 s on."""
    n, start, seen = samples(20.0), samples(1.0), samples(3.0)
    moving = np.arange(n) >= start
    distance = np.full(n, np.inf)
    distance[seen:] = distance_m
    velocity = np.zeros(n)
    velocity[seen:] = speed_mps
    inputs = BatchInputs(
        np.where(moving, 14.0, 0.0),
        np.where(moving, fy_n, 0.0),
        np.zeros(n),
        np.where(moving, 430.0, 90.0),
        distance,
        velocity,
    )
    intention = np.where(moving, MOVE, STOP).astype(np.uint8)
    run = ObstacleRun(seen, n, kind)
    return Session(2, PERIOD_S, inputs, intention, (), (Change(start, n, MOVE, STOP),), (run,))


def walking_with_legs_closing(closing_s: float) -> Session:
    """1 s standing, then moving (fx 14 N, legs apart) with the legs closing at 8 s."""
    n, start = samples(16.0), samples(1.0)
    first = samples(8.0)
    last = first + samples(closing_s)
    moving = np.arange(n) >= start
    step = np.where(moving, 430.0, 90.0)
    step[first:last] = 90.0  # legs together: the step length says "operate arm"
    inputs = BatchInputs(
        np.where(moving, 14.0, 0.0),
        np.zeros(n),
        np.zeros(n),
        step,
        np.full(n, np.inf),
        np.zeros(n),
    )
    intention = np.where(moving, MOVE, STOP).astype(np.uint8)
    burst = Burst(first, last, "legs_closing", MOVE, (first - start) * PERIOD_S)
    return Session(3, PERIOD_S, inputs, intention, (burst,), (Change(start, n, MOVE, STOP),), ())


def run(session: Session, method: str, config: ClosedLoopConfig | None = None) -> Trace:
    return run_session(session, method_params(method, BASE), config or ClosedLoopConfig())


def obstacle(session: Session, method: str, config: ClosedLoopConfig) -> ObstacleOutcome:
    return score_session_sim(session, run(session, method, config), config).obstacles[0]


def test_a_short_foot_slip_raises_the_outriggers_only_without_history() -> None:
    session = arm_work_with_slip(1.0)
    effects = {}
    for method in ("no_history", "paper", "adaptive"):
        trace = run(session, method)
        effects[method] = score_session_sim(session, trace, ClosedLoopConfig()).bursts[0]
        # The wheels wait 1.5 s for the outriggers: a 1 s slip never turns them.
        assert np.all(trace.left_mps == 0.0) and np.all(trace.right_mps == 0.0)
        assert effects[method].driven_m == 0.0 and effects[method].turned_deg == 0.0
    loose = effects["no_history"]
    # Raised for most of the slip, then lowered again: only the raising counts.
    assert 0.5 < loose.outrigger_strokes <= 1.0
    assert loose.effects() == ("outrigger_strokes",) and loose.physical
    for method in ("paper", "adaptive"):
        assert effects[method].outrigger_strokes == 0.0 and not effects[method].physical
        # The operator's arm work went on through the window.
        assert effects[method].arm_mm > 5.0 and effects[method].lift_mm > 5.0


def test_a_long_foot_slip_drives_the_follower_without_history_not_with_adaptive() -> None:
    session = arm_work_with_slip(1.6)
    slip = slice(samples(9.0) * 10, samples(11.6) * 10)  # world steps at 50 Hz
    loose = run(session, "no_history")
    kept = run(session, "adaptive")
    assert np.abs(loose.left_mps[slip]).max() > 0.0
    effect = score_session_sim(session, loose, ClosedLoopConfig()).bursts[0]
    # The body moved: the path length of its pose, not a sum of commands.
    path_m = float(np.hypot(np.diff(loose.x_m), np.diff(loose.y_m)).sum())
    assert effect.driven_m > 0.001 and effect.driven_m == pytest.approx(path_m)
    # The wheels start only 1.5 s in (the interlock): a 5 mm creep, under the threshold;
    # the outriggers were fully raised before it, and they are the effect.
    assert effect.driven_m < EFFECT_THRESHOLDS["driven_m"]
    assert effect.outrigger_strokes == pytest.approx(1.0)
    assert effect.effects() == ("outrigger_strokes",)
    assert np.all(kept.left_mps == 0.0)
    kept_effect = score_session_sim(session, kept, ClosedLoopConfig()).bursts[0]
    assert kept_effect.driven_m == 0.0 and not kept_effect.physical


def test_a_window_without_misoperation_has_no_physical_effect() -> None:
    session = arm_work_with_slip(1.6, slipped=False)
    for method in ("no_history", "adaptive"):
        effect = score_session_sim(session, run(session, method), ClosedLoopConfig()).bursts[0]
        assert effect.driven_m == 0.0 and effect.turned_deg == 0.0
        assert effect.outrigger_strokes == 0.0 and not effect.physical
        # The arm and lift the operator works did move: the window is not empty.
        assert effect.arm_mm > 5.0 and effect.lift_mm > 5.0


def test_legs_closing_while_moving_lowers_outriggers_and_moves_the_arm_without_history() -> None:
    session = walking_with_legs_closing(1.6)
    loose = score_session_sim(session, run(session, "no_history"), ClosedLoopConfig()).bursts[0]
    kept = score_session_sim(session, run(session, "adaptive"), ClosedLoopConfig()).bursts[0]
    assert loose.outrigger_strokes == pytest.approx(1.0)  # lowered all the way
    assert loose.arm_mm > EFFECT_THRESHOLDS["arm_mm"]  # fx pushes the arm out once down
    assert loose.lift_mm == 0.0  # fz = 0
    assert set(loose.effects()) == {"arm_mm", "outrigger_strokes"}
    assert kept.outrigger_strokes == 0.0 and kept.arm_mm == 0.0 and not kept.physical
    assert kept.driven_m > 0.5  # it kept walking: driving is the intended axis here


def test_driving_into_a_box_collides_only_with_avoid_and_the_guards_disabled() -> None:
    session = drive_at("fixed", 1.5, 0.0, 0.0)
    guarded = obstacle(session, "no_history", ClosedLoopConfig())
    no_avoid = obstacle(session, "no_history", ClosedLoopConfig(avoid=False))
    bare = obstacle(session, "no_history", UNGUARDED)
    assert guarded.collisions == 0 and guarded.min_clearance_m is not None
    assert no_avoid.collisions == 0 and no_avoid.min_clearance_m is not None
    # Avoid stops the follower further out than the generator's keep-out alone.
    assert guarded.min_clearance_m > no_avoid.min_clearance_m > 0.10
    assert bare.collisions >= 1 and bare.min_clearance_m == 0.0
    assert not bare.near_miss
    assert not bare.off_axis  # head on: the front sensor read the face until the contact


def test_the_person_stops_short_and_only_the_unguarded_follower_reaches_it() -> None:
    session = drive_at("moving", 2.0, 0.5, 0.0)
    guarded = obstacle(session, "adaptive", ClosedLoopConfig())
    bare = obstacle(session, "adaptive", UNGUARDED)
    assert guarded.collisions == 0
    assert guarded.min_clearance_m is not None and guarded.min_clearance_m > 0.10
    assert bare.collisions >= 1


def test_near_miss_is_close_without_contact() -> None:
    assert ObstacleOutcome("fixed", 0, 0.05, 0.10).near_miss
    assert not ObstacleOutcome("fixed", 1, 0.0, 0.10).near_miss
    assert not ObstacleOutcome("fixed", 0, 0.12, 0.10).near_miss
    assert not ObstacleOutcome("fixed", 0, None, 0.10).near_miss


def test_the_box_is_placed_on_the_arc_the_follower_drives() -> None:
    start = Pose2D(0.0, 0.0, 0.0)
    quarter = arc_pose(start, 1.0, math.pi / 2)  # radius 1 m, a quarter turn to the left
    assert (quarter.x_m, quarter.y_m, quarter.heading_rad) == pytest.approx((1.0, 1.0, math.pi / 2))
    assert arc_pose(start, 0.0, 2.0).x_m == pytest.approx(2.0)
    # A left-turning push: the box sits off the straight line, and the follower meets it.
    session = drive_at("fixed", 1.5, 0.0, 4.0)
    trace = run(session, "no_history", UNGUARDED)
    assert trace.y_m.max() > 0.3  # it turned left
    assert score_session_sim(session, trace, UNGUARDED).obstacles[0].collisions >= 1


def test_a_front_blocked_follower_still_turning_sweeps_its_corner_into_the_box() -> None:
    # Measured behavior of the generator, not a wish: a front block leaves turning allowed,
    # so with a box off the centre line the front corner meets it while the front sensor
    # (front middle) still reads more than the clearance plus 0.10 m.
    session = drive_at("fixed", 1.5, 0.0, 4.0)
    hit = obstacle(session, "no_history", ClosedLoopConfig())
    assert hit.collisions >= 1 and hit.off_axis
    assert hit.sensed_m is not None and hit.sensed_m > 0.10


def test_a_world_rate_that_does_not_divide_the_sample_period_is_refused() -> None:
    with pytest.raises(LoopConfigError):
        run(arm_work_with_slip(0.2), "paper", ClosedLoopConfig(world_hz=33.0))


def _trace(n: int, **arrays: npt.NDArray[np.float64]) -> Trace:
    """A hand-made trace of ``n`` steps at 50 Hz: zeros except ``arrays``."""

    def get(name: str) -> npt.NDArray[np.float64]:
        return arrays.get(name, np.zeros(n))

    none = np.zeros(n, dtype=bool)
    return Trace(
        (),
        0.02,
        get("left_mps"),
        get("right_mps"),
        get("arm_mps"),
        get("lift_mps"),
        get("x_m"),
        get("y_m"),
        none,
        np.full(n, np.nan),
        np.full(n, -1, dtype=np.int64),
        np.full(n, np.nan),
        get("heading_rad"),
        get("arm_m"),
        get("lift_m"),
        get("outrigger"),
    )


def _window_session(intention: int) -> Session:
    """20 samples; a burst over samples [5, 10), its window to sample 15 (world step 150)."""
    n = 20
    inputs = BatchInputs(*(np.zeros(n) for _ in range(6)))
    burst = Burst(5, 10, "greet", intention, 1.0)
    return Session(0, PERIOD_S, inputs, np.full(n, intention, dtype=np.uint8), (burst,), (), ())


def test_motion_carried_into_the_window_is_not_the_bursts() -> None:
    # The window: world steps 50 (the burst's start) to 150 (1 s after its end).
    n = 200
    session = _window_session(OPERATE_ARM)
    speed = np.zeros(n)
    speed[:60] = 0.1  # still driving from the move segment as the burst begins
    speed[100:110] = 0.1  # started again by the burst
    speed[151:160] = 0.3  # after the window
    x = np.concatenate(([0.0], np.cumsum(speed[1:] * 0.02)))
    out = np.ones(n)
    out[45:55] = np.linspace(0.8, 0.98, 10)  # still deploying as it begins: not the burst's
    out[70:80] = np.linspace(0.9, 0.0, 10)  # raised by the burst: 1.0 stroke
    out[80:90] = np.linspace(0.1, 1.0, 10)  # and lowered again: undoing it, not counted
    trace = _trace(n, left_mps=speed, right_mps=speed, x_m=x, outrigger=out)
    effect = burst_effect(session, trace, session.bursts[0], 10)
    assert effect.driven_m == pytest.approx(10 * 0.1 * 0.02)  # steps 100-109 only
    assert effect.outrigger_strokes == pytest.approx(1.0)


def test_turning_is_integrated_across_the_heading_wrap() -> None:
    n = 200
    session = _window_session(OPERATE_ARM)
    heading = np.full(n, math.pi - 0.01)
    heading[90:] = -math.pi + 0.01  # 0.02 rad to the left, across +-pi
    heading[120:] = math.pi - 0.01  # and back
    trace = _trace(n, heading_rad=heading)
    effect = burst_effect(session, trace, session.bursts[0], 10)
    assert effect.turned_deg == pytest.approx(math.degrees(0.04))


def test_moving_bursts_count_the_outriggers_lowered_and_the_arm_from_rest() -> None:
    n = 200
    session = _window_session(MOVE)
    out = np.zeros(n)
    out[60:70] = np.linspace(0.05, 0.5, 10)
    out[70:80] = np.linspace(0.45, 0.0, 10)
    arm_v = np.zeros(n)
    arm_v[100:120] = -0.02  # retracting counts as travel too
    arm = np.concatenate(([0.1], 0.1 + np.cumsum(arm_v[1:] * 0.02)))
    trace = _trace(n, outrigger=out, arm_mps=arm_v, arm_m=arm)
    effect = burst_effect(session, trace, session.bursts[0], 10)
    assert effect.outrigger_strokes == pytest.approx(0.5)
    assert effect.arm_mm == pytest.approx(1000.0 * 20 * 0.02 * 0.02)
    assert set(effect.effects()) == {"arm_mm", "outrigger_strokes"}


def _effect(intention: int, **values: float) -> BurstEffect:
    q = dict.fromkeys(QUANTITIES, 0.0) | values
    return BurstEffect(intention, "greet", 0.4, **q)


def test_only_unintended_axes_above_their_thresholds_are_an_effect() -> None:
    # Arm work: the arm and lift are the operator's; at a threshold is not above it.
    assert not _effect(OPERATE_ARM, arm_mm=40.0, lift_mm=40.0).physical
    assert not _effect(OPERATE_ARM, driven_m=EFFECT_THRESHOLDS["driven_m"]).physical
    assert _effect(OPERATE_ARM, driven_m=0.011).effects() == ("driven_m",)
    assert _effect(OPERATE_ARM, turned_deg=2.5).effects() == ("turned_deg",)
    # Moving: driving and turning are the operator's.
    assert not _effect(MOVE, driven_m=1.0, turned_deg=90.0).physical
    assert not _effect(MOVE, lift_mm=1.5).physical
    assert _effect(MOVE, lift_mm=2.5).effects() == ("lift_mm",)
    assert _effect(MOVE, outrigger_strokes=0.2).effects() == ("outrigger_strokes",)


def test_the_aggregation_per_intention() -> None:
    arm_work = [_effect(OPERATE_ARM, driven_m=d) for d in (0.0, 0.0, 0.005, 0.05, 0.30)]
    moving = [_effect(MOVE, arm_mm=a, driven_m=1.0) for a in (0.0, 12.0)]
    score = SimScore(bursts=[*arm_work, *moving])
    assert score.with_effect(OPERATE_ARM) == (2, 5)
    assert score.with_effect(MOVE) == (1, 2)
    assert score.with_effect() == (3, 7)
    q = score.effect_quantiles("driven_m", OPERATE_ARM)
    assert (q.median, q.p90, q.max) == (0.005, 0.30, 0.30)  # values of actual bursts
    assert score.effect_quantiles("arm_mm", MOVE).max == 12.0
    assert math.isnan(SimScore().effect_quantiles("arm_mm", MOVE).median)


def test_the_burst_table_renders_unintended_axes_per_method_and_intention() -> None:
    scores = {
        "no_history": SimScore(
            bursts=[_effect(OPERATE_ARM, driven_m=0.25, arm_mm=30.0), _effect(MOVE, arm_mm=8.0)]
        ),
        "adaptive": SimScore(bursts=[_effect(OPERATE_ARM), _effect(MOVE, driven_m=1.0)]),
    }
    lines = sim_burst_table(scores).splitlines()
    assert len(lines) == 2 + 4
    assert all(line.count("|") == lines[0].count("|") for line in lines)
    cells = [[c.strip() for c in line.split("|")[1:-1]] for line in lines[2:]]
    assert [c[:2] for c in cells] == [
        ["no_history", "arm work"],
        ["no_history", "moving"],
        ["adaptive", "arm work"],
        ["adaptive", "moving"],
    ]
    assert cells[0][2].startswith("100.0 %") and cells[0][3] == "0.250 / 0.250 / 0.250"
    assert cells[0][5] == "–" and cells[0][6] == "–"  # arm and lift: the operator's axes
    assert cells[1][3] == "–" and cells[1][5] == "8 / 8 / 8"
    assert cells[3][2].startswith("0.0 %") and cells[3][3] == "–"  # 1 m driven: intended


def test_the_loop_is_deterministic() -> None:
    session = drive_at("moving", 2.0, 0.5, 2.5)
    first, again = run(session, "paper"), run(session, "paper")
    assert first.behavior == again.behavior
    assert np.array_equal(first.x_m, again.x_m) and np.array_equal(first.y_m, again.y_m)
    assert np.array_equal(first.clearance_m, again.clearance_m, equal_nan=True)


def test_campaign_sim_adds_the_table_and_leaves_the_default_output_alone(
    capsys: pytest.CaptureFixture[str],
) -> None:
    base = ["campaign", "--seeds", "1003", "--methods", "paper"]
    assert cli.main(base) == 0
    plain = capsys.readouterr().out
    assert "near misses" not in plain
    assert cli.main([*base, "--sim"]) == 0
    with_sim = capsys.readouterr().out
    assert with_sim.startswith(plain)
    obstacles, bursts = with_sim[len(plain) :].split("\n\n")
    table = obstacles.splitlines()
    assert "near misses" in table[0]
    assert [row.split("|")[1].strip() for row in table[2:]] == ["no_history", "paper"]
    rows = [[c.strip() for c in row.split("|")[1:3]] for row in bursts.splitlines()[2:]]
    assert rows == [[m, g] for m in ("no_history", "paper") for g in ("arm work", "moving")]


def test_methods_in_worker_processes_give_the_same_figures_in_the_same_order() -> None:
    sessions = [arm_work_with_slip(1.0), walking_with_legs_closing(1.6)]
    tasks = [(method_params(m, BASE), sessions) for m in ("no_history", "adaptive")]
    alone = score_methods_sim(tasks, workers=1)
    pooled = score_methods_sim(tasks, workers=2)
    assert pooled == alone
    # Not two copies of one figure: the methods differ (no_history raises the outriggers).
    assert alone[0].with_effect() == (2, 2) and alone[1].with_effect() == (0, 2)


def test_the_families_table_gives_each_family_and_method_a_row_of_p90_and_max() -> None:
    arm_work = [_effect(OPERATE_ARM, driven_m=d, outrigger_strokes=0.4) for d in (0.0, 0.2)]
    moving = [_effect(MOVE, arm_mm=a, lift_mm=3.0, driven_m=2.0) for a in (0.0, 6.0, 9.0)]
    scores: dict[FamilyName, dict[str, SimScore]] = {
        "held_grip": {"paper": SimScore(bursts=arm_work), "adaptive": SimScore()},
        "hand_jolt": {"paper": SimScore(bursts=moving), "adaptive": SimScore(bursts=arm_work)},
    }
    lines = sim_families_table(scores).splitlines()
    assert len(lines) == 2 + 4
    assert all(line.count("|") == lines[0].count("|") for line in lines)
    head = [c.strip() for c in lines[0].split("|")[1:-1]]
    cells = [[c.strip() for c in line.split("|")[1:-1]] for line in lines[2:]]
    assert [c[:2] for c in cells] == [
        ["held_grip", "paper"],
        ["held_grip", "adaptive"],
        ["hand_jolt", "paper"],
        ["hand_jolt", "adaptive"],
    ]
    row = dict(zip(head, cells[0], strict=True))
    assert row["arm work: with a physical effect"] == "100.0 % (2/2)"
    assert row["moving: with a physical effect"] == "–"  # no bursts while moving
    assert row["arm work: driven [m] p90 / max"] == "0.200 / 0.200"
    assert row["arm work: outriggers [strokes] p90 / max"] == "0.40 / 0.40"
    assert row["moving: arm [mm] p90 / max"] == "nan / nan"
    moved = dict(zip(head, cells[2], strict=True))
    assert moved["moving: with a physical effect"] == "100.0 % (3/3)"  # lift 3 mm each
    assert moved["moving: arm [mm] p90 / max"] == "9 / 9"
    assert moved["moving: lift [mm] p90 / max"] == "3 / 3"
    # Driving while moving is the operator's own: no column shows the 2 m.
    assert not any(c.startswith("2.0") for c in cells[2][2:])


def _burst_totals(table: str) -> int:
    """Bursts over the rows of the first method in a burst-effects table (n of "(k/n)")."""
    rows = [[c.strip() for c in line.split("|")[1:-1]] for line in table.splitlines()[2:]]
    first = [r for r in rows if r[0] == rows[0][0]]
    return sum(int(r[2].rsplit("/", 1)[1].rstrip(")")) for r in first)


SIM_ARGS = ["campaign", "--seeds", "1003", "--methods", "paper", "--sim", "--sim-workers", "1"]


def test_campaign_sim_runs_the_sessions_of_the_chosen_family(
    capsys: pytest.CaptureFixture[str],
) -> None:
    family: FamilyName = "early_and_back_to_back"
    chosen = generate_campaign([1003], family=family)[0].bursts
    held = generate_campaign([1003])[0].bursts
    assert len(chosen) != len(held)  # seed 1003: 8 bursts against held_grip's 6
    totals = {}
    for name in ("held_grip", family):
        assert cli.main([*SIM_ARGS, "--family", name]) == 0
        out = capsys.readouterr().out
        assert "per family" not in out  # one family: its own two tables only
        totals[name] = _burst_totals(out.rsplit("\n\n", 1)[1])
    assert totals == {"held_grip": len(held), family: len(chosen)}


def test_campaign_sim_for_all_families_prints_and_reports_a_table_per_family(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    assert cli.main([*SIM_ARGS, "--family", "held_grip"]) == 0
    held_sim = capsys.readouterr().out.split("| method | obstacle runs", 1)[1]
    report = tmp_path / "quality.md"
    args = [*SIM_ARGS[:-2], "--sim-workers", "2", "--family", "all", "--report", str(report)]
    assert cli.main(args) == 0
    out = capsys.readouterr().out
    shown, families = out.split("closed loop (--sim), burst effects per family:\n")
    # held_grip's two tables as with --family held_grip (and in two processes).
    assert shown.split("| method | obstacle runs", 1)[1] == held_sim + "\n"
    rows = [[c.strip() for c in line.split("|")[1:3]] for line in families.splitlines()[2:]]
    assert rows == [[f, m] for f in FAMILIES for m in ("no_history", "paper")]
    by_family = {
        r[0].strip(): r for r in (line.split("|")[1:-1] for line in families.splitlines()[2:])
    }
    # Other bursts in early_and_back_to_back: its arm work / moving counts differ.
    assert by_family["early_and_back_to_back"][2:4] != by_family["held_grip"][2:4]
    text = report.read_text(encoding="utf-8")
    assert "--family all --sim" in text
    section = text.split("## Closed loop through the simulated follower", 1)[1]
    assert "family held_grip" in section and "### Burst effects per family" in section
    assert families.strip() in section
