"""Named families of misoperation physics: the vocabulary and each family's variation.

``campaign`` generates operator sessions; a *family* names one variation of the physics it
draws from, modelled on what the operator's body does in the cockpit (a 6-axis force sensor
under a hand grip, a camera measuring the step length between the toes), not on what an
estimator can detect. Each family changes one thing against ``held_grip``; everything else
(segments, nominal patterns, burst lengths and kinds, obstacles, noise on the step length
and the distance) is drawn as in ``held_grip``. Ranges are uniform; the family's own draws
come from a second generator seeded with (seed, family index), so a session is pure and
seeded per (family, seed), and the shared draws keep the segments of one seed alike across
families (they diverge where a family changes how many samples a draw has to fit).

- ``held_grip``: the campaign as it always was. During a burst the hand keeps the held
  (fx, fz) pattern (a sideways push adds a lateral fy, a greeting scales the force by
  U(0.7, 1.0) and twists it by a lateral U(2, 5) N); a genuine change ramps the force over
  U(0, 0.6) s with the step length switching within the ramp; force noise 0.4 N. For the
  same seed, the same session bit for bit as before families existed.
- ``grip_relaxes``: when the feet slip the hand unloads: a startled operator stops pressing
  on the grip. In every burst the force (all three axes, after the burst's own push or
  twist) decays towards U(0.2, 0.7) of the held value with a time constant U(0.2, 0.6) s,
  counted from the slip's onset one period before the burst's first sample, and after the
  burst recovers towards the held value with the same time constant (until within 1 % or
  the segment's end).
- ``hand_jolt``: the slip jerks the arm: on the first 1 or 2 samples of a burst (equally
  likely, at most the burst) a transient of U(4, 12) N in a direction uniform on the sphere
  adds to the force; after it the hand is back on the held pattern.
- ``greeting_swing``: every burst is a greeting (the kind is ``greet``) and the turning torso
  swings the lateral force: fy = fy_held * s + A sin(2 pi f t) with A U(4, 10) N either way,
  f U(0.4, 1.2) Hz, t from one period before the burst's first sample, and fx, fz scaled by
  s U(0.6, 1.0), in place of held_grip's greeting (the step length crosses as before).
- ``change_keeps_force``: at a genuine change between move and operate arm the feet change
  first and the hand keeps its previous pattern: the operator re-steps before re-gripping.
  The step length switches at the change; for U(1, 3) s the force drifts from the old
  pattern by at most 2 N towards the new one, then ramps to the new pattern as in held_grip
  (over U(0, 0.6) s). Changes into or out of stop are as in held_grip. A burst starts no
  earlier than 1 s after the hand has reached the new pattern, so no burst falls while the
  hand is still between two patterns.
- ``slow_hand``: after every genuine change the hand follows the feet slowly: the step
  length switches at the change and the force ramps over U(1.0, 2.5) s. A burst starts no
  earlier than 1 s after the ramp's end.
- ``noisy_force``: a trembling hand or a noisier sensor: Gaussian force noise of σ
  U(2, 3) N per session (the same σ on every axis and sample) instead of 0.4 N.
- ``early_and_back_to_back``: a burst may start from 0.2 s after a change (not 1 s), and
  with probability 0.5 a second burst (its own length, kind and inputs as for the first)
  follows the first after a gap of 0.2–1.0 s if it still ends 1 s before the segment end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
FamilyName = Literal[
    "held_grip",
    "grip_relaxes",
    "hand_jolt",
    "greeting_swing",
    "change_keeps_force",
    "slow_hand",
    "noisy_force",
    "early_and_back_to_back",
]
FAMILIES: tuple[FamilyName, ...] = get_args(FamilyName)
DEFAULT_FAMILY: FamilyName = "held_grip"
ALL = "all"  # the command-line word for every family
SUMMARY: dict[FamilyName, str] = {
    "held_grip": "bursts keep the held (fx, fz) pattern; changes move the force (as always)",
    "grip_relaxes": "during a burst the hand unloads to 0.2-0.7 of the held force (τ 0.2-0.6 s)",
    "hand_jolt": "a 4-12 N jolt in a random direction on a burst's first 1-2 samples",
    "greeting_swing": "every burst a greeting: fy swings 4-10 N at 0.4-1.2 Hz, fx/fz × 0.6-1.0",
    "change_keeps_force": "move↔arm: the feet change first, the hand keeps its pattern 1-3 s",
    "slow_hand": "after a change the force ramps over 1.0-2.5 s, the feet switch at once",
    "noisy_force": "force noise σ 2-3 N per session instead of 0.4 N",
    "early_and_back_to_back": "bursts from 0.2 s after a change; half get a second 0.2-1.0 s later",
}
HOLD_DRIFT_N = 2.0  # change_keeps_force: how far the kept pattern may drift
RECOVERED = 0.01  # grip_relaxes: the recovery ends within 1 % of the held force


class FamilyError(ValueError):
    """Base of the errors of this module."""


class UnknownFamilyError(FamilyError):
    """A family name not in ``FAMILIES``."""


@dataclass(frozen=True, slots=True)
class Physics:
    """What a family changes against held_grip (the defaults are held_grip)."""

    unload: bool = False
    jolt: bool = False
    swing: bool = False
    keep_force: bool = False
    slow_ramp: bool = False
    noise_n: tuple[float, float] | None = None
    start_margin_s: float | None = None
    second_burst_probability: float = 0.0


PHYSICS: dict[FamilyName, Physics] = {
    "held_grip": Physics(),
    "grip_relaxes": Physics(unload=True),
    "hand_jolt": Physics(jolt=True),
    "greeting_swing": Physics(swing=True),
    "change_keeps_force": Physics(keep_force=True),
    "slow_hand": Physics(slow_ramp=True),
    "noisy_force": Physics(noise_n=(2.0, 3.0)),
    "early_and_back_to_back": Physics(start_margin_s=0.2, second_burst_probability=0.5),
}


def parse_families(text: str) -> list[FamilyName]:
    """``"all"`` -> every family, a family name -> [it]; anything else raises."""
    if text == ALL:
        return list(FAMILIES)
    for name in FAMILIES:
        if text == name:
            return [name]
    raise UnknownFamilyError(f"unknown family {text!r}; choose from {', '.join(FAMILIES)}, {ALL}")


def describe(family: FamilyName) -> str:
    """The family's paragraph of this module's docstring, on one line (else its summary)."""
    marker = f"- ``{family}``: "
    lines = (__doc__ or "").splitlines()
    for index, line in enumerate(lines):
        if line.startswith(marker):
            body = [line.removeprefix(marker)]
            for more in lines[index + 1 :]:
                if not more.startswith("  "):
                    break
                body.append(more.strip())
            return " ".join(body).replace("``", "`")
    return SUMMARY[family]


def family_rng(family: FamilyName, seed: int) -> np.random.Generator:
    """The family's own draws for ``seed`` (held_grip never uses them)."""
    return np.random.default_rng((seed, FAMILIES.index(family)))


def hold_samples(rng: np.random.Generator, period_s: float) -> int:
    """change_keeps_force: samples the hand keeps its previous pattern, U(1, 3) s."""
    return max(1, round(rng.uniform(1.0, 3.0) / period_s))


def slow_ramp_samples(rng: np.random.Generator, period_s: float) -> int:
    """slow_hand: samples of the force ramp, U(1.0, 2.5) s."""
    return round(rng.uniform(1.0, 2.5) / period_s)


def drift(old: tuple[float, float, float], new: tuple[float, float, float]) -> FloatArray:
    """The kept pattern's whole drift: at most ``HOLD_DRIFT_N`` from old towards new."""
    delta = np.subtract(new, old, dtype=np.float64)
    norm = float(np.linalg.norm(delta))
    result: FloatArray = delta * (min(norm, HOLD_DRIFT_N) / norm) if norm > 0 else delta
    return result


def unload_factors(rng: np.random.Generator, length: int, room: int, period_s: float) -> FloatArray:
    """grip_relaxes: force factors over a burst of ``length`` and its recovery (<= room)."""
    floor, tau = rng.uniform(0.2, 0.7), rng.uniform(0.2, 0.6)
    t_s = (np.arange(length, dtype=np.float64) + 1.0) * period_s
    during = floor + (1.0 - floor) * np.exp(-t_s / tau)
    gap = 1.0 - float(during[-1])
    recovery_s = tau * math.log(max(gap, RECOVERED) / RECOVERED)
    tail = min(room, math.ceil(recovery_s / period_s))
    after = 1.0 - gap * np.exp(-(np.arange(tail, dtype=np.float64) + 1.0) * period_s / tau)
    factors: FloatArray = np.concatenate([during, after])
    return factors


def jolt_offsets(rng: np.random.Generator, length: int) -> FloatArray:
    """hand_jolt: (3, 1 or 2) force offsets [N] for a burst's first samples."""
    samples = min(length, int(rng.integers(1, 3)))
    direction = rng.normal(0.0, 1.0, size=3)
    direction /= np.linalg.norm(direction)
    offsets: FloatArray = np.repeat((rng.uniform(4.0, 12.0) * direction)[:, None], samples, 1)
    return offsets


def swing(rng: np.random.Generator, length: int, period_s: float) -> tuple[float, FloatArray]:
    """greeting_swing: the fx/fz scale and the lateral swing [N] over a burst, sign random."""
    scale, amplitude = rng.uniform(0.6, 1.0), rng.uniform(4.0, 10.0)
    hertz = rng.uniform(0.4, 1.2)
    side = 1.0 if rng.random() < 0.5 else -1.0
    t_s = (np.arange(length, dtype=np.float64) + 1.0) * period_s
    lateral: FloatArray = side * amplitude * np.sin(2.0 * math.pi * hertz * t_s)
    return scale, lateral


def noise_sigma_n(rng: np.random.Generator, physics: Physics, default_n: float) -> float:
    """The session's force noise σ [N]: the family's draw, else ``default_n``."""
    return default_n if physics.noise_n is None else float(rng.uniform(*physics.noise_n))


def gap_samples(rng: np.random.Generator, period_s: float) -> int:
    """early_and_back_to_back: samples between two bursts, 0.2–1.0 s."""
    return int(rng.integers(round(0.2 / period_s), round(1.0 / period_s) + 1))
