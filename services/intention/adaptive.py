"""The adaptive method: following the operator's intention by change detection.

Equation (2) averages the last n raw indices, so after a genuine change of intention the
window still holds the previous one for n samples and a misoperation in that time is
amplified instead of suppressed; and a misoperation longer than about G/(1+G) of the window
passes. This method instead holds one *intended class* H (move, operate arm or stop, from
the raw indices on the paper's behavior map, Table 2) and switches H only on evidence.

The model. Each driving intention has its own grip-force *direction* in the (fx, fz) plane:
a forward push for moving (fz about 0), an extending or lifting pull for the arm, tilted out
of the forward direction towards lift or lower (Tables 4 and 5 read fx, fy for movement and
fx, fz for the arm). The sign of fz (lift or lower) does not matter, so directions are taken
in (fx, |fz|). A misoperation changes the step length (a foot slip, legs closing, a push, a
turn to greet someone) while the hand keeps, or merely scales, the held pattern: a startled
hand that unloads moves the force towards zero *along* the held direction, which is not a
move towards the other class. A genuine change turns the force towards the new class's
direction. So, for a sample whose raw class c differs from H:

- its *turn* is the component of (fx, |fz|), perpendicular to ``ref``'s direction, towards
  c's side (away from forward for the arm, towards forward for moving) [N]; ``ref`` is the
  exponential average (weight ``reference_rate``) of (fx, |fz|) over the samples whose raw
  class was H. Below ``depart_floor_n`` no direction is held and the held class's own is
  used (forward for moving, 45 degrees for the arm). fy, the steering channel that pushes
  and twists disturb, is left out;
- the sample has *turned* when its turn exceeds max(depart_ratio * |ref|, depart_floor_n,
  noise_k * s), s the force noise per axis estimated online (an exponential average, weight
  ``noise_rate``, of |successive differences| * sqrt(pi) / 2, each clipped at 3 s, starting
  from ``noise_init_n``, never below ``noise_min_n``), so thresholds scale with a trembling
  hand or a noisy sensor;
- a hand that turns slowly (the feet first, the hand following over seconds) is caught by
  the run's summed turn: each sample adds its turn clipped to +-``drift_clip`` * s, so one
  transient (a jolt of the arm, 1-2 samples) adds little, and H switches once the sum
  exceeds ``drift_z`` * s * sqrt(samples) (after at least ``confirm_samples`` samples);
- otherwise H switches to c after ``confirm_samples`` *consecutive* turned samples (a jolt
  is transient: a turned sample followed by the held pattern again is no evidence of a
  turn) or after ``burst_samples`` samples of c whatever the force does (integer evidence:
  each sample adds confirm_samples, the switch at confirm * burst). A different c restarts
  the count; a sample back in H clears it. Leaving stop (no held pattern) counts every
  sample as turned; a raw stop needs ``stop_samples``;
- a sample whose raw class is H but whose force has turned towards the other driving class
  (the hand leading the feet into a change) does not move ``ref``: the held pattern stays
  the reference against which the change is seen once the feet follow.

Where nothing in the force separates a burst from a genuine change (an operator who
re-steps first and re-grips seconds later), the method falls back to the paper: equation (2)
with the configured gains and n is computed alongside on the raw indices. When a switch came
after at least ``lead_samples`` samples of the new raw class with the held pattern and, within
``burst_samples`` samples after it, the hand turned to the new class's direction (against the
reference before the switch), the operator is marked as re-stepping first; from then on (until
a reset) a held-pattern sample of class c also switches H when equation (2)'s class is c, so
for such an operator the held-pattern decision is the paper's.

Risk is never filtered: the corrected risk is the raw one, so avoidance engages on the same
sample as without history. The corrected (M', A') are the raw ones when the raw class is H,
else the last raw pair that had class H, so ``classify(M', A', R')`` on the outputs gives H
(or its avoid variant when R >= 0). When H is stop and the raw class is a driving one with
R >= 0, the raw pair is passed through: avoidance then also engages no later than without
history. Before any sample H is stop with (M', A') = (0, 0) and the equation-(2) windows are
zeros.

The state is a handful of floats and ints plus the two n-sample windows of equation (2);
:meth:`AdaptiveFilter.step` is the one definition, for one sample; :meth:`AdaptiveFilter.run`
loops that step over arrays (the recursion has no closed form), so the two are identical by
construction. The raw class is the behavior map's raw behavior without its avoidance
(``behavior_map.INTENTION``). Pure: no clock, no I/O.
"""

from __future__ import annotations

import math

import numpy as np

from services.intention.behavior_map import INTENTION, MOVE, OPERATE_ARM, STOP, classify
from services.intention.history import History
from services.intention.kind import ONE, FloatArray, X
from services.intention.params import AdaptiveParams

_HALF_ROOT_PI = math.sqrt(math.pi) / 2
_DIAGONAL = math.sqrt(0.5)  # arm work without a held pattern: halfway between forward and up


class AdaptiveError(ValueError):
    """Base of the errors of this module."""


class AdaptiveShapeError(AdaptiveError):
    """Arrays given to :meth:`AdaptiveFilter.run` whose shapes differ."""


class AdaptiveFilter:
    """The intended class with its evidence counter, force reference and noise estimate."""

    __slots__ = (
        "_burst",
        "_candidate",
        "_clip",
        "_confirm",
        "_count",
        "_drift",
        "_drift_z_sq",
        "_evidence",
        "_feet_first",
        "_floor",
        "_held",
        "_kept_arm",
        "_kept_movement",
        "_last_fx",
        "_last_fz",
        "_lead",
        "_lead_needed",
        "_noise_k",
        "_noise_min",
        "_noise_rate",
        "_paper_arm",
        "_paper_movement",
        "_rate",
        "_ratio",
        "_ref_az",
        "_ref_fx",
        "_sd",
        "_stop",
        "_streak",
        "_threshold",
        "_watch",
        "_watch_az",
        "_watch_fx",
        "params",
    )

    def __init__(
        self,
        params: AdaptiveParams,
        gain_movement: float = 1.2,
        gain_arm: float = 1.5,
        history_length: int = 30,
    ) -> None:
        self.params = params
        self._paper_movement = History(history_length, gain_movement, ONE)
        self._paper_arm = History(history_length, gain_arm, ONE)
        self._lead_needed = params.lead_samples
        self._confirm = params.confirm_samples
        self._burst = params.burst_samples
        self._stop = params.stop_samples
        self._threshold = params.confirm_samples * params.burst_samples
        self._ratio = params.depart_ratio
        self._floor = params.depart_floor_n
        self._rate = params.reference_rate
        self._noise_k = params.noise_k
        self._noise_rate = params.noise_rate
        self._noise_min = params.noise_min_n
        self._drift_z_sq = params.drift_z * params.drift_z
        self._clip = params.drift_clip
        self.reset()

    def reset(self) -> None:
        """Back to the initial state: holding stop, no evidence, no reference."""
        self._held = STOP
        self._candidate = STOP
        self._clear_run()
        self._kept_movement = 0.0
        self._kept_arm = 0.0
        self._ref_fx = 0.0
        self._ref_az = 0.0
        self._sd = self.params.noise_init_n
        self._last_fx = math.nan
        self._last_fz = math.nan
        self._lead = 0
        self._feet_first = False
        self._watch = 0
        self._watch_fx = 0.0
        self._watch_az = 0.0
        self._paper_movement.reset()
        self._paper_arm.reset()

    def _clear_run(self) -> None:
        """Forget the evidence gathered for a candidate class."""
        self._evidence = 0
        self._count = 0
        self._streak = 0
        self._drift = 0.0

    @property
    def held(self) -> int:
        """The intended class now held (MOVE, OPERATE_ARM or STOP)."""
        return self._held

    @property
    def noise_n(self) -> float:
        """The estimated force noise per axis [N]."""
        return self._sd

    def _track_noise(self, fx_n: float, fz_n: float) -> None:
        """Noise per axis from successive differences, robustly (clipped at 3 deviations).

        For Gaussian noise of deviation s per axis, |difference| has mean s * 2 / sqrt(pi); a
        change of pattern or a transient is one clipped sample, not a new noise level.
        """
        if self._last_fx == self._last_fx:  # not NaN: a previous sample exists
            spread = (abs(fx_n - self._last_fx) + abs(fz_n - self._last_fz)) * _HALF_ROOT_PI / 2
            cap = 3.0 * self._sd
            sd = self._sd + self._noise_rate * ((spread if spread < cap else cap) - self._sd)
            self._sd = sd if sd > self._noise_min else self._noise_min
        self._last_fx = fx_n
        self._last_fz = fz_n

    def _paper(self, movement: float, arm: float) -> int:
        """The class equation (2) gives this sample (then the sample joins its windows)."""
        corrected_movement = self._paper_movement.correct(movement)
        return classify(corrected_movement, self._paper_arm.correct(arm), -1.0)

    def _toward(self, cls: int, fx_n: float, fz_n: float) -> tuple[float, float]:
        """(turn of the force towards ``cls``'s direction [N], the instantaneous threshold)."""
        return self._turn(self._ref_fx, self._ref_az, self._held, cls, fx_n, fz_n)

    def _turn(
        self, rx: float, rz: float, of: int, cls: int, fx_n: float, fz_n: float
    ) -> tuple[float, float]:
        """:meth:`_toward` from the reference (rx, |fz|) [N] of class ``of``."""
        norm = math.hypot(rx, rz)
        if norm < self._floor:  # no direction held: the class's own
            rx, rz, norm = (1.0, 0.0, 1.0) if of == MOVE else (_DIAGONAL, _DIAGONAL, 1.0)
            limit = self._floor
        else:
            limit = self._ratio * norm
            if limit < self._floor:
                limit = self._floor
        turn = (rx * abs(fz_n) - rz * fx_n) / norm  # > 0: rotated away from forward
        noise = self._noise_k * self._sd
        return (turn if cls == OPERATE_ARM else -turn), (noise if noise > limit else limit)

    def _weigh(self, cls: int, fx_n: float, fz_n: float, paper: int) -> int:
        """Evidence one sample of a different raw class adds (out of ``_threshold``)."""
        if cls == STOP:
            return -(-self._threshold // self._stop)  # ceil: stop_samples samples suffice
        if self._held == STOP:
            return self._burst
        turn, limit = self._toward(cls, fx_n, fz_n)
        self._count += 1
        clip = self._clip * self._sd  # one transient (a jolt) adds at most this
        self._drift += clip if turn > clip else (-clip if turn < -clip else turn)
        if turn > limit:
            self._streak += 1  # a turn counts only while it persists: a jolt is transient
            return self._threshold if self._streak >= self._confirm else self._confirm
        self._streak = 0
        self._lead += 1
        if self._feet_first and paper == cls:
            return self._threshold  # this operator re-steps first: equation (2) decides
        # A slow turn: the run's summed turn beyond drift_z noise deviations of its sum.
        drift = self._drift
        if (
            self._count >= self._confirm
            and drift > 0.0
            and drift * drift > self._drift_z_sq * self._sd * self._sd * self._count
        ):
            return self._threshold
        return self._confirm

    def _hold(self, movement: float, arm: float, fx_n: float, fz_n: float) -> None:
        """The raw class is the held one: clear evidence, remember the pair, track the force."""
        self._clear_run()
        self._lead = 0
        self._kept_movement = movement
        self._kept_arm = arm
        held = self._held
        if held != STOP:
            turn, limit = self._toward(OPERATE_ARM if held == MOVE else MOVE, fx_n, fz_n)
            if turn > limit:
                return  # the hand leads the feet into the other class: keep the held pattern
        rate = self._rate
        self._ref_fx += rate * (fx_n - self._ref_fx)
        self._ref_az += rate * (abs(fz_n) - self._ref_az)

    def _confirm_feet_first(self, cls: int, fx_n: float, fz_n: float) -> None:
        """After a switch the feet led: did the hand then turn to the new class's pattern?"""
        self._watch -= 1
        if cls == self._held:
            before = OPERATE_ARM if cls == MOVE else MOVE
            turn, limit = self._turn(self._watch_fx, self._watch_az, before, cls, fx_n, fz_n)
            if turn > limit:
                self._feet_first = True
                self._watch = 0

    def _switch(self, cls: int, movement: float, arm: float, fx_n: float, fz_n: float) -> None:
        if self._held != STOP and cls != STOP and self._lead >= self._lead_needed:
            self._watch = self._burst
            self._watch_fx = self._ref_fx
            self._watch_az = self._ref_az
        self._lead = 0
        self._held = cls
        self._clear_run()
        self._kept_movement = movement
        self._kept_arm = arm
        self._ref_fx = fx_n
        self._ref_az = abs(fz_n)

    def step(
        self, movement: float, arm: float, risk: float, fx_n: float, fz_n: float
    ) -> tuple[float, float, float]:
        """Corrected (M', A', R') for one sample of raw indices and grip force [N]."""
        return self._advance(classify(movement, arm, risk), movement, arm, risk, fx_n, fz_n)

    def _advance(
        self, raw: int, movement: float, arm: float, risk: float, fx_n: float, fz_n: float
    ) -> tuple[float, float, float]:
        """:meth:`step` given the raw behavior code ``raw`` of (movement, arm, risk)."""
        cls = INTENTION[raw]
        self._track_noise(fx_n, fz_n)
        paper = self._paper(movement, arm)
        if self._watch:
            self._confirm_feet_first(cls, fx_n, fz_n)
        if cls == self._held:
            self._hold(movement, arm, fx_n, fz_n)
            return movement, arm, risk
        if cls != self._candidate:
            self._candidate = cls
            self._clear_run()
            self._lead = 0
        self._evidence += self._weigh(cls, fx_n, fz_n, paper)
        if self._evidence >= self._threshold:
            self._switch(cls, movement, arm, fx_n, fz_n)
            return movement, arm, risk
        if self._held == STOP and raw != cls:
            return movement, arm, risk  # an avoid behavior: risk is never delayed by history
        return self._kept_movement, self._kept_arm, risk

    def correct(self, movement: X, arm: X, risk: X, fx_n: X, fz_n: X) -> tuple[X, X, X]:
        """:meth:`step` on one sample (floats), :meth:`run` on arrays of consecutive ones."""
        if isinstance(movement, np.ndarray):
            return self.run(movement, arm, risk, fx_n, fz_n)
        return self.step(movement, arm, risk, fx_n, fz_n)

    def run(
        self,
        movement: FloatArray,
        arm: FloatArray,
        risk: FloatArray,
        fx_n: FloatArray,
        fz_n: FloatArray,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """:meth:`step` over consecutive samples, continuing the state of earlier calls.

        The raw behavior codes come from the map on the whole arrays at once.
        """
        n = movement.shape[0]
        for name, values in (("arm", arm), ("risk", risk), ("fx_n", fx_n), ("fz_n", fz_n)):
            if values.shape != (n,):
                raise AdaptiveShapeError(f"{name} has shape {values.shape}, not ({n},)")
        out_m = np.empty(n, dtype=np.float64)
        out_a = np.empty(n, dtype=np.float64)
        advance = self._advance
        columns = (classify(movement, arm, risk), movement, arm, risk, fx_n, fz_n)
        rows = zip(*(c.tolist() for c in columns), strict=True)
        for k, (raw, m, a, r, fx, fz) in enumerate(rows):
            out_m[k], out_a[k], _ = advance(raw, m, a, r, fx, fz)
        return out_m, out_a, risk.copy()
