"""Families of misoperation physics: each has the property that defines it, seeded per family."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest

from services.intention.behavior_map import MOVE, OPERATE_ARM
from tools.quality.campaign import CampaignConfig, Session, generate_session
from tools.quality.cli import main
from tools.quality.families import FAMILIES, FamilyName, UnknownFamilyError, parse_families

SEEDS = range(20)
CLEAN = CampaignConfig(force_noise_n=0.0, step_noise_mm=0.0)
# sha256 of sessions 1000-1002 as generated before families existed (see _digest).
HELD_GRIP_DIGESTS = {
    1000: "01a8a1a55ebaa686220fdb11f6eb4bf5841f67d7d82ed0142545239c0c0d14be",
    1001: "cd7d819afba60fa46bc01360b674ef33ded416d4cb26ebdc954286fb09d501fe",
    1002: "5408db71e0ab1c6104f2e2726e29d1d2166b27c5149c6ca1095cdb384da44e59",
}


def _digest(s: Session) -> str:
    h = hashlib.sha256()
    inputs = s.inputs
    for a in (
        inputs.fx_n,
        inputs.fy_n,
        inputs.fz_n,
        inputs.step_length_mm,
        inputs.distance_m,
        inputs.velocity_mps,
    ):
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(s.intention, dtype=np.uint8).tobytes())
    events: list[tuple[object, ...]] = [
        (b.start, b.end, b.kind, b.intention, round(b.since_change_s, 9)) for b in s.bursts
    ]
    events += [(c.index, c.end, c.intention, c.previous) for c in s.changes]
    events += [(o.start, o.end, o.kind) for o in s.obstacles]
    h.update(repr(events).encode())
    return h.hexdigest()


def _force(s: Session) -> npt.NDArray[np.float64]:
    """(n, 3) force samples [N]."""
    return np.stack([s.inputs.fx_n, s.inputs.fy_n, s.inputs.fz_n], axis=1)


def _pair(seed: int, family: FamilyName, config: CampaignConfig = CLEAN) -> tuple[Session, Session]:
    return generate_session(seed, config), generate_session(seed, config, family)


def test_held_grip_is_the_generator_as_it_was_bit_for_bit() -> None:
    for seed, digest in HELD_GRIP_DIGESTS.items():
        assert _digest(generate_session(seed)) == digest
        assert _digest(generate_session(seed, family="held_grip")) == digest


@pytest.mark.parametrize("family", FAMILIES)
def test_a_session_is_pure_and_seeded_per_family_and_seed(family: FamilyName) -> None:
    a, b = generate_session(7, family=family), generate_session(7, family=family)
    assert a.family == family and _digest(a) == _digest(b)
    assert _digest(a) != _digest(generate_session(8, family=family))
    if family != "held_grip":
        held = [_digest(generate_session(seed)) for seed in range(4)]
        mine = [_digest(generate_session(seed, family=family)) for seed in range(4)]
        assert held != mine


def test_an_unknown_family_is_refused() -> None:
    with pytest.raises(UnknownFamilyError, match="held_grip"):
        generate_session(1, family="nope")  # type: ignore[arg-type]
    assert parse_families("all") == list(FAMILIES)


def test_grip_relaxes_unloads_the_hand_during_bursts_and_recovers() -> None:
    held_sum = relaxed_sum = 0.0
    for seed in SEEDS:
        held, relaxed = _pair(seed, "grip_relaxes")
        assert held.bursts == relaxed.bursts
        h, r = np.linalg.norm(_force(held), axis=1), np.linalg.norm(_force(relaxed), axis=1)
        for burst in relaxed.bursts:
            span = slice(burst.start, burst.end)
            assert np.all(r[span] < h[span] + 1e-9)
            held_sum, relaxed_sum = held_sum + h[span].sum(), relaxed_sum + r[span].sum()
            later = burst.end + 15  # 3 s: the recovery is within 1 % by then
            if later < len(held) and held.intention[later] == burst.intention:
                assert r[later] >= 0.99 * h[later] - 1e-9
    assert relaxed_sum < 0.85 * held_sum


def test_hand_jolt_is_a_4_to_12_n_transient_on_a_bursts_first_samples() -> None:
    firsts = []
    for seed in SEEDS:
        held, jolted = _pair(seed, "hand_jolt")
        diff = np.linalg.norm(_force(jolted) - _force(held), axis=1)
        for burst in jolted.bursts:
            firsts.append(diff[burst.start])
            assert diff[burst.start + 1] < 1e-9 or abs(diff[burst.start + 1] - firsts[-1]) < 1e-9
            assert np.all(diff[burst.start + 2 : burst.end] < 1e-9)
        outside = np.ones(len(held), dtype=bool)
        for burst in jolted.bursts:
            outside[burst.start : burst.start + 2] = False
        assert np.all(diff[outside] < 1e-9)
    assert firsts and min(firsts) >= 4.0 - 1e-9 and max(firsts) <= 12.0 + 1e-9


def test_greeting_swing_swings_the_lateral_force_during_every_burst() -> None:
    long_bursts = 0
    for seed in SEEDS:
        swung = generate_session(seed, CLEAN, "greeting_swing")
        g = _force(swung)
        for burst in swung.bursts:
            assert burst.kind == "greet"
            span, held = slice(burst.start, burst.end), g[burst.start - 1]  # the held pattern
            scale = np.linalg.norm(g[span][:, [0, 2]], axis=1) / np.linalg.norm(held[[0, 2]])
            assert np.all((scale > 0.6 - 1e-9) & (scale < 1.0 + 1e-9))
            lateral = g[span, 1] - scale * held[1]
            assert np.abs(lateral).max() <= 10.0 + 1e-9
            if burst.end - burst.start == 8:  # 1.6 s: more than half a period at >= 0.4 Hz
                long_bursts += 1
                assert lateral.max() > 0.0 > lateral.min()
    assert long_bursts >= 3


def _driving_changes(s: Session) -> list[tuple[int, int]]:
    return [(c.index, c.end) for c in s.changes if {c.intention, c.previous} == {MOVE, OPERATE_ARM}]


def test_change_keeps_force_changes_the_feet_first_and_the_hand_a_second_later() -> None:
    seen = 0
    for seed in SEEDS:
        kept = generate_session(seed, CLEAN, "change_keeps_force")
        f, step = _force(kept), kept.inputs.step_length_mm
        for index, _ in _driving_changes(kept):
            seen += 1
            old = f[index - 1]
            assert np.all(np.linalg.norm(f[index : index + 5] - old, axis=1) <= 2.0 + 1e-9)
            assert step[index] != step[index - 1]  # the feet changed at the change
            assert step[index] == step[index + 5]  # and stay changed
    assert seen >= 20


def test_slow_hand_ramps_every_change_over_at_least_a_second() -> None:
    config = CampaignConfig(force_noise_n=0.0, step_noise_mm=0.0, burst_probability=0.0)
    fast = 0
    for seed in SEEDS:
        for family, sessions_ramps in (("held_grip", False), ("slow_hand", True)):
            s = generate_session(seed, config, family)  # type: ignore[arg-type]
            f = _force(s)
            for change in s.changes:
                final = f[change.end - 1]
                if np.array_equal(f[change.index - 1], final):
                    continue
                settled = np.all(f[change.index : change.end] == final, axis=1)
                ramp_samples = int(np.argmax(settled))
                if sessions_ramps:
                    assert ramp_samples >= 5, (seed, change)
                    assert (
                        s.inputs.step_length_mm[change.index]
                        == s.inputs.step_length_mm[change.end - 1]
                    )
                else:
                    fast += ramp_samples < 5
    assert fast > 0  # held_grip ramps within 0.6 s: the assertion above can fail


def test_noisy_force_has_2_to_3_n_of_noise_per_session() -> None:
    for family, lo, hi in (("noisy_force", 2.0, 3.0), ("held_grip", 0.0, 0.6)):
        rms = []
        for seed in SEEDS:
            s = generate_session(seed, family=family)  # type: ignore[arg-type]
            first = _force(s)[:10]  # 2 s of stop: no force but the noise
            rms.append(float(np.sqrt(np.mean(first**2))))
        pooled = float(np.sqrt(np.mean(np.square(rms))))
        assert lo <= pooled <= hi, (family, pooled)


def test_early_and_back_to_back_bursts_follow_changes_and_each_other() -> None:
    early = pairs = 0
    for seed in SEEDS:
        s = generate_session(seed, family="early_and_back_to_back")
        for burst in s.bursts:
            assert burst.since_change_s >= 0.2 - 1e-9
            early += burst.since_change_s < 1.0 - 1e-9
            assert set(s.intention[burst.start : burst.end + 5].tolist()) == {burst.intention}
        for a, b in zip(s.bursts, s.bursts[1:], strict=False):
            gap_s = (b.start - a.end) * s.period_s
            if 0 < gap_s <= 1.0 + 1e-9 and s.intention[a.end : b.start].tolist() == [
                a.intention
            ] * (b.start - a.end):
                pairs += 1
                assert gap_s >= 0.2 - 1e-9
    assert early > 0 and pairs > 0


def test_campaign_family_nope_is_a_one_line_usage_error(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["campaign", "--seeds", "0", "--family", "nope"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and "--family" in lines[0] and "'nope'" in lines[0]
    assert all(name in lines[0] for name in FAMILIES)


def test_campaign_family_all_prints_and_reports_a_table_per_family(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    report = tmp_path / "quality.md"
    argv = ["campaign", "--seeds", "0-1", "--methods", "paper,adaptive", "--family", "all"]
    assert main([*argv, "--report", str(report)]) == 0
    out = capsys.readouterr().out
    headers = [line.split(":")[0] for line in out.splitlines() if line.startswith("family ")]
    assert headers == [f"family {name}" for name in FAMILIES]
    assert out.count("| paper |") == out.count("| adaptive |") == len(FAMILIES)
    text = report.read_text(encoding="utf-8")
    assert "--family all" in text and "## Families of misoperation physics" in text
    assert "## Headline" in text and "## Suppression by burst length" in text
    families = text.split("## Families of misoperation physics")[1]
    for name in FAMILIES:
        assert f"\n### {name}\n" in families
    assert families.count("| paper |") == len(FAMILIES)


def test_campaign_with_one_family_prints_one_table(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["campaign", "--seeds", "0-1", "--methods", "paper", "--family", "slow_hand"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert out.startswith("| method |") and out.count("| paper |") == 1
