"""The shipped recordings (recordings/*.mcap, made by scripts/make_recordings.py from ``lfr sim
--scenario``): complete files under the size budget, every pipeline key present, offline
re-estimation with ``lfr estimate`` reproducing the recorded estimates, and the behaviours the
paper's scenarios are about actually in them."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from tools.cli import main as lfr
from tools.recordings import recording_info

RECORDINGS = Path(__file__).resolve().parents[2] / "recordings"
NAMES = ("scenario1_foot_slip", "scenario2_legs_closed", "scenario3_obstacle")
MAX_BYTES = 2 * 1024 * 1024
PIPELINE_KEYS = (
    "leader/force",
    "leader/force_status",
    "leader/step_length",
    "leader/camera_status",
    "follower/ranges",
    "follower/obstacle",
    "follower/state",
    "follower/link",
    "intention/estimate",
    "motion/command",
    "sim/truth",
)
PREFIX = "lfr/r1/"


def path_of(name: str) -> Path:
    return RECORDINGS / f"{name}.mcap"


def messages(name: str, suffix: str) -> list[dict[str, Any]]:
    with path_of(name).open("rb") as stream:
        return [
            json.loads(message.data)
            for _, _, message in make_reader(stream).iter_messages(topics=[PREFIX + suffix])
        ]


@pytest.mark.parametrize("name", NAMES)
def test_shipped_file_is_complete_and_under_budget(
    name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = path_of(name)
    assert path.stat().st_size < MAX_BYTES
    assert lfr(["recordings", "check", str(path)]) == 0
    assert f"{path}: complete" in capsys.readouterr().out


@pytest.mark.parametrize("name", NAMES)
def test_shipped_file_holds_every_pipeline_key_at_the_recorded_rates(name: str) -> None:
    info = recording_info(path_of(name))
    counts = {c.topic.removeprefix(PREFIX): c.message_count for c in info.channels}
    assert set(PIPELINE_KEYS) <= set(counts)
    assert all(counts[key] > 0 for key in PIPELINE_KEYS)
    # The force sensor decimated 12:1 (100 Hz), the rest at the sim rates (README).
    assert 90.0 < counts["leader/force"] / info.duration_s < 105.0
    assert 4.0 < counts["intention/estimate"] / info.duration_s < 5.5
    assert "config/leader_sensor" in info.metadata_names


@pytest.mark.parametrize("name", NAMES)
def test_offline_re_estimate_reproduces_the_recorded_estimates(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "estimate.csv"
    assert lfr(["estimate", str(path_of(name)), "--output", str(out)]) == 0
    with out.open(newline="") as stream:
        offline = list(csv.DictReader(stream))
    recorded = messages(name, "intention/estimate")
    assert len(offline) == len(recorded)
    assert [r["behavior"] for r in offline] == [r["behavior"] for r in recorded]
    assert [r["raw_behavior"] for r in offline] == [r["raw_behavior"] for r in recorded]
    capsys.readouterr()


def test_scenario1_arm_work_is_held_through_the_foot_slip() -> None:
    estimates = [e for e in messages("scenario1_foot_slip", "intention/estimate") if not e["stale"]]
    slip = [e for e in estimates if e["raw_behavior"] == "move"]
    # The 1 s slip at the 0.2 s period, held as arm operation by the history (Fig. 15).
    assert 4 <= len(slip) <= 6
    assert all(e["behavior"] == "operate_arm" for e in slip)
    assert "move" not in {e["behavior"] for e in estimates}
    episodes = messages("scenario1_foot_slip", "intention/misoperation")
    assert [(e["raw_behavior"], e["kept_behavior"]) for e in episodes] == [("move", "operate_arm")]
    assert episodes[0]["duration_s"] == pytest.approx(1.0, abs=0.25)
    # The follower did not drive off during the slip, and the arm was worked.
    truth = messages("scenario1_foot_slip", "sim/truth")
    assert max(abs(t["x_m"]) for t in truth) < 0.01
    assert truth[-1]["arm_position_m"] > 0.05 and truth[-1]["outriggers_deployed"]


def test_scenario2_closed_legs_never_turn_into_arm_operation() -> None:
    estimates = [
        e for e in messages("scenario2_legs_closed", "intention/estimate") if not e["stale"]
    ]
    closed = [e for e in estimates if e["raw_behavior"] == "operate_arm"]
    assert 4 <= len(closed) <= 6
    assert "operate_arm" not in {e["behavior"] for e in estimates}
    truth = messages("scenario2_legs_closed", "sim/truth")
    assert truth[-1]["x_m"] > 2.0 and truth[-1]["collisions"] == 0


def test_scenario3_avoid_engages_as_the_follower_nears_the_box() -> None:
    estimates = messages("scenario3_obstacle", "intention/estimate")
    kept = [e["behavior"] for e in estimates]
    first_avoid = kept.index("avoid_during_movement")
    assert "move" in kept[:first_avoid]
    assert kept[-1] == "avoid_during_movement"
    truth = messages("scenario3_obstacle", "sim/truth")
    # Avoid engaged near the box (face at x = 3.2 m), and the follower stopped short of it.
    stamp = estimates[first_avoid]["header"]["stamp_ns"]
    at_avoid = min(truth, key=lambda t: abs(t["header"]["stamp_ns"] - stamp))
    assert at_avoid["nearest_obstacle_m"] < 1.0
    assert truth[-1]["collisions"] == 0
    assert 0.05 < truth[-1]["nearest_obstacle_m"] < 0.3
