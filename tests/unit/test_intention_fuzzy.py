"""Membership functions and rule bases against the project's defaults and the paper's tables."""

from __future__ import annotations

import importlib.util
import itertools
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pytest

from services.intention.fuzzy import (
    ARM_TABLE,
    MOVEMENT_TABLE,
    RISK_TABLE,
    Partition,
    Rules2,
    Rules3,
    Table3,
    memberships,
)
from services.intention.kind import MANY, ONE
from services.intention.params import EstimatorParams

BENCH = Path(__file__).resolve().parents[2] / "bench" / "bench_estimator.py"
P = EstimatorParams()
DIST = Partition(P.distance_peaks_m, ONE)
VEL = Partition(P.velocity_peaks_mps, ONE)
FORCE = Partition(P.force_peaks_n, ONE)
STEP = Partition(P.step_peaks_mm, ONE)
RISK_RULES = Rules2(RISK_TABLE, ONE)
MOVEMENT_RULES = Rules3(MOVEMENT_TABLE, ONE)
ARM_RULES = Rules3(ARM_TABLE, ONE)


def risk(d: float, v: float) -> float:
    return RISK_RULES.infer(DIST.locate(d), VEL.locate(v))


def force_step(rules: Rules3[float], fa: float, fb: float, s: float) -> float:
    return rules.infer(FORCE.locate(fa), FORCE.locate(fb), STEP.locate(s))


def shoulder_partition(x: float, peaks: tuple[float, ...]) -> list[float]:
    """Independent reference: each label's membership from its own piecewise formula."""
    out = []
    for k, p in enumerate(peaks):
        left = peaks[k - 1] if k > 0 else -math.inf
        right = peaks[k + 1] if k + 1 < len(peaks) else math.inf
        if x <= p:
            value = 1.0 if left == -math.inf else max(0.0, (x - left) / (p - left))
        else:
            value = 1.0 if right == math.inf else max(0.0, (right - x) / (right - p))
        out.append(value)
    return out


@pytest.mark.parametrize(
    ("x", "expected"),
    [
        (-12.0, [1.0, 0.0, 0.0]),  # NB = 1 at or below -10
        (-10.0, [1.0, 0.0, 0.0]),
        (-5.0, [0.5, 0.5, 0.0]),
        (0.0, [0.0, 1.0, 0.0]),  # ZO peak
        (2.5, [0.0, 0.75, 0.25]),
        (10.0, [0.0, 0.0, 1.0]),  # PB = 1 at or above 10
        (40.0, [0.0, 0.0, 1.0]),
    ],
)
def test_force_memberships_match_issue(x: float, expected: list[float]) -> None:
    assert memberships(FORCE, x) == pytest.approx(expected, abs=1e-15)


@pytest.mark.parametrize(
    ("x", "small"),
    [(0.0, 1.0), (150.0, 1.0), (250.0, 0.5), (300.0, 0.25), (350.0, 0.0), (900.0, 0.0)],
)
def test_step_memberships_small_and_big_complement(x: float, small: float) -> None:
    s, b = memberships(STEP, x)
    assert s == pytest.approx(small, abs=1e-15)
    assert b == pytest.approx(1.0 - small, abs=1e-15)


def test_distance_and_velocity_shoulders() -> None:
    assert memberships(DIST, 0.0) == [1.0, 0.0, 0.0, 0.0, 0.0]
    assert memberships(DIST, 0.4) == pytest.approx([0.0, 0.5, 0.5, 0.0, 0.0])
    assert memberships(DIST, math.inf) == [0.0, 0.0, 0.0, 0.0, 1.0]
    assert memberships(VEL, -0.3) == [1.0, 0.0, 0.0, 0.0, 0.0]  # receding = very slow
    assert memberships(VEL, 0.35) == pytest.approx([0.0, 0.0, 0.0, 0.5, 0.5])


@pytest.mark.parametrize("seed", range(3))
def test_partitions_match_reference_formula(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for part, lo, hi in ((DIST, -0.2, 1.6), (VEL, -0.2, 0.6), (FORCE, -15, 15), (STEP, 0, 500)):
        for x in rng.uniform(lo, hi, 200):
            assert memberships(part, float(x)) == pytest.approx(
                shoulder_partition(float(x), part.peaks), abs=1e-12
            )


def full_rule_base(
    weights: Mapping[tuple[int, ...], float], memberships: list[list[float]]
) -> float:
    """Equation (1) over every rule, the way the paper writes it."""
    num = den = 0.0
    for labels, w in weights.items():
        mu = math.prod(memberships[axis][lab] for axis, lab in enumerate(labels))
        num += mu * w
        den += mu
    return num / den


# The paper's tables as printed (Table 3 rows VF..VN; Tables 4/5 by x, then y or z).
PAPER_TABLE3 = {
    "VF": (-1.0, -1.0, -0.5, -0.5, 0.5),
    "F": (-1.0, -0.5, -0.5, 0.0, 0.5),
    "M": (-0.5, -0.5, 0.0, 0.5, 0.5),
    "N": (-0.5, 0.0, 0.5, 0.5, 1.0),
    "VN": (0.5, 0.5, 1.0, 1.0, 1.0),
}
PAPER_TABLE4_B = (1.0, 1.0, 1.0, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0)
PAPER_TABLE5_S = (1.0, 1.0, 1.0, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0)


def test_tables_transcribe_the_paper() -> None:
    for row, name in enumerate(("VN", "N", "M", "F", "VF")):
        assert RISK_TABLE[row] == PAPER_TABLE3[name]
    for a, b in itertools.product(range(3), repeat=2):
        assert MOVEMENT_TABLE[a][b] == (-1.0, PAPER_TABLE4_B[3 * a + b])
        assert ARM_TABLE[a][b] == (PAPER_TABLE5_S[3 * a + b], -1.0)


@pytest.mark.parametrize("seed", range(3))
def test_firing_only_rules_equal_full_rule_base(seed: int) -> None:
    rng = np.random.default_rng(seed)
    risk_w: dict[tuple[int, ...], float] = {
        (i, j): RISK_TABLE[i][j] for i in range(5) for j in range(5)
    }
    move_w: dict[tuple[int, ...], float] = {
        (a, b, c): MOVEMENT_TABLE[a][b][c] for a in range(3) for b in range(3) for c in range(2)
    }
    for _ in range(300):
        d, v = float(rng.uniform(-0.1, 1.6)), float(rng.uniform(-0.1, 0.6))
        fx, fy = (float(f) for f in rng.uniform(-15, 15, 2))
        s = float(rng.uniform(0, 500))
        ref_r = full_rule_base(
            risk_w, [shoulder_partition(d, DIST.peaks), shoulder_partition(v, VEL.peaks)]
        )
        assert risk(d, v) == pytest.approx(ref_r, abs=1e-12)
        ref_m = full_rule_base(
            move_w,
            [
                shoulder_partition(fx, FORCE.peaks),
                shoulder_partition(fy, FORCE.peaks),
                shoulder_partition(s, STEP.peaks),
            ],
        )
        assert force_step(MOVEMENT_RULES, fx, fy, s) == pytest.approx(ref_m, abs=1e-12)


def test_paper_corner_cases() -> None:
    # Very near is risky whatever the velocity; very far and slow is safe.
    assert risk(0.05, 0.0) == 0.5
    assert risk(3.0, 0.0) == -1.0
    # No force and a big step: movement 0 (Table 4's ZO/ZO/B); small step: -1.
    assert force_step(MOVEMENT_RULES, 0.0, 0.0, 500.0) == 0.0
    assert force_step(MOVEMENT_RULES, 0.0, 0.0, 50.0) == -1.0
    # Force with a small step is arm work; with a big step it is not.
    assert force_step(ARM_RULES, 0.0, 12.0, 50.0) == 1.0
    assert force_step(ARM_RULES, 0.0, 12.0, 500.0) == -1.0


def test_vectorised_inference_is_bit_identical() -> None:
    rng = np.random.default_rng(7)
    d = rng.uniform(-0.1, 1.6, 2000)
    d[::17] = np.inf
    v = rng.uniform(-0.2, 0.6, 2000)
    fa, fb = rng.uniform(-15, 15, (2, 2000))
    fa[::5] = 0.0  # exact peaks and shoulders too
    s = rng.choice([0.0, 150.0, 250.0, 350.0, 600.0], 2000)
    force = Partition(P.force_peaks_n, MANY).locate
    r_vec = Rules2(RISK_TABLE, MANY).infer(
        Partition(P.distance_peaks_m, MANY).locate(d),
        Partition(P.velocity_peaks_mps, MANY).locate(v),
    )
    a_vec = Rules3(ARM_TABLE, MANY).infer(
        force(fa), force(fb), Partition(P.step_peaks_mm, MANY).locate(s)
    )
    for k in range(2000):
        assert r_vec[k] == risk(float(d[k]), float(v[k]))
        assert a_vec[k] == force_step(ARM_RULES, float(fa[k]), float(fb[k]), float(s[k]))


@pytest.mark.parametrize("table", [MOVEMENT_TABLE, ARM_TABLE])
def test_a_compiled_table_reads_each_rule_at_its_labels(table: Table3) -> None:
    # At label peaks exactly one rule fires with strength 1, so equation (1) is its weight.
    for a, b, c in itertools.product(range(3), range(3), range(2)):
        fa, fb, s = P.force_peaks_n[a], P.force_peaks_n[b], P.step_peaks_mm[c]
        assert force_step(Rules3(table, ONE), fa, fb, s) == table[a][b][c]
    for i, j in itertools.product(range(5), range(5)):
        assert risk(P.distance_peaks_m[i], P.velocity_peaks_mps[j]) == RISK_TABLE[i][j]


def test_simpful_agrees_on_all_three_rule_bases() -> None:
    pytest.importorskip("simpful")
    spec = importlib.util.spec_from_file_location("bench_estimator", BENCH)
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    system = bench.build_simpful(P)
    rng = np.random.default_rng(3)
    for _ in range(12):
        d, v = float(rng.uniform(0.0, 1.5)), float(rng.uniform(0.0, 0.5))
        fx, fy, fz = (float(f) for f in rng.uniform(-14, 14, 3))
        s = float(rng.uniform(50, 450))
        for name, value in (
            ("distance", d),
            ("velocity", v),
            ("fx", fx),
            ("fy", fy),
            ("fz", fz),
            ("step", s),
        ):
            system.set_variable(name, value)
        out = system.Sugeno_inference(["risk", "movement", "arm"])
        assert out["risk"] == pytest.approx(risk(d, v), abs=1e-12)
        assert out["movement"] == pytest.approx(force_step(MOVEMENT_RULES, fx, fy, s), abs=1e-12)
        assert out["arm"] == pytest.approx(force_step(ARM_RULES, fx, fz, s), abs=1e-12)
