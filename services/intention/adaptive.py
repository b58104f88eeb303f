"""The adaptive method: following the operator's intention by change detection (issue 8).

Equation (2) averages the last n raw indices, so after a genuine change of intention the
window still holds the previous one for n samples and a misoperation in that time is
amplified instead of suppressed; and a misoperation longer than about G/(1+G) of the window
passes. This method instead holds one *intended class* H (move, operate arm or stop, from
the raw indices on the paper's behavior map, Table 2) and switches H only on evidence:

- each sample whose raw class c differs from H adds evidence for c (a different c restarts
  the count; a sample back in H clears it);
- the evidence a sample adds depends on what the grip force does. Every driving intention
  has its own force pattern in the (fx, fz) plane: a forward push for moving, an extending
  or lifting pull for the arm (Tables 4 and 5 read fx, fy for movement and fx, fz for the
  arm). A misoperation changes the step length (a foot slip, legs closing, a push, a turn to
  greet someone) while the hand still applies the held pattern; a genuine change of
  intention changes the pattern. So a sample counts as *departed* when its (fx, fz) is
  farther than max(depart_ratio * |ref|, depart_floor_n) [N] from ``ref``, the exponential
  average (weight ``reference_rate`` per sample) of (fx, fz) over the samples whose raw class
  was H. fy, the steering channel that pushes and twists disturb, is left out;
- H switches to c after ``confirm_samples`` departed samples, ``burst_samples`` samples with
  the pattern held, or any mix in proportion (integer evidence: a departed sample adds
  burst_samples, a held one confirm_samples, the switch at confirm * burst). Leaving stop
  (no held pattern) counts every sample as departed; a raw stop needs ``stop_samples``.

Risk is never filtered: the corrected risk is the raw one, so avoidance engages on the same
sample as without history. The corrected (M', A') are the raw ones when the raw class is H,
else the last raw pair that had class H, so ``classify(M', A', R')`` on the outputs gives H
(or its avoid variant when R >= 0). When H is stop and the raw class is a driving one with
R >= 0, the raw pair is passed through: avoidance then also engages no later than without
history. Before any sample H is stop with (M', A') = (0, 0).

The state is a handful of floats and ints; :meth:`AdaptiveFilter.step` is the scalar live
path, :meth:`AdaptiveFilter.run` loops the same step over arrays (the recursion has no closed
form), so the two are identical by construction. Pure: no clock, no I/O.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from services.intention.behavior_map import MOVE, OPERATE_ARM, STOP
from services.intention.params import AdaptiveParams

FloatArray = npt.NDArray[np.float64]


class AdaptiveError(ValueError):
    """Base of the errors of this module."""


class AdaptiveShapeError(AdaptiveError):
    """Arrays given to :meth:`AdaptiveFilter.run` whose shapes differ."""


def raw_class(movement: float, arm: float) -> int:
    """MOVE, OPERATE_ARM or STOP: the behavior map without risk."""
    if movement > 0.0 and arm < 0.0:
        return MOVE
    if movement < 0.0 and arm > 0.0:
        return OPERATE_ARM
    return STOP


class AdaptiveFilter:
    """The intended class with its evidence counter and force reference."""

    __slots__ = (
        "_burst",
        "_candidate",
        "_confirm",
        "_evidence",
        "_floor_sq",
        "_held",
        "_kept_arm",
        "_kept_movement",
        "_rate",
        "_ratio_sq",
        "_ref_fx",
        "_ref_fz",
        "_stop",
        "_threshold",
        "params",
    )

    def __init__(self, params: AdaptiveParams) -> None:
        self.params = params
        self._confirm = params.confirm_samples
        self._burst = params.burst_samples
        self._stop = params.stop_samples
        self._threshold = params.confirm_samples * params.burst_samples
        self._ratio_sq = params.depart_ratio * params.depart_ratio
        self._floor_sq = params.depart_floor_n * params.depart_floor_n
        self._rate = params.reference_rate
        self.reset()

    def reset(self) -> None:
        """Back to the initial state: holding stop, no evidence, no reference."""
        self._held = STOP
        self._candidate = STOP
        self._evidence = 0
        self._kept_movement = 0.0
        self._kept_arm = 0.0
        self._ref_fx = 0.0
        self._ref_fz = 0.0

    @property
    def held(self) -> int:
        """The intended class now held (MOVE, OPERATE_ARM or STOP)."""
        return self._held

    def _departed(self, fx_n: float, fz_n: float) -> bool:
        dx = fx_n - self._ref_fx
        dz = fz_n - self._ref_fz
        limit_sq = self._ratio_sq * (self._ref_fx * self._ref_fx + self._ref_fz * self._ref_fz)
        if limit_sq < self._floor_sq:
            limit_sq = self._floor_sq
        return dx * dx + dz * dz > limit_sq

    def _weigh(self, cls: int, fx_n: float, fz_n: float) -> int:
        """Evidence one sample of a different raw class adds (out of ``_threshold``)."""
        if cls == STOP:
            return -(-self._threshold // self._stop)  # ceil: stop_samples samples suffice
        if self._held == STOP or self._departed(fx_n, fz_n):
            return self._burst
        return self._confirm

    def _hold(self, movement: float, arm: float, fx_n: float, fz_n: float) -> None:
        """The raw class is the held one: clear evidence, remember the pair, track the force."""
        self._evidence = 0
        self._kept_movement = movement
        self._kept_arm = arm
        rate = self._rate
        self._ref_fx += rate * (fx_n - self._ref_fx)
        self._ref_fz += rate * (fz_n - self._ref_fz)

    def _switch(self, cls: int, movement: float, arm: float, fx_n: float, fz_n: float) -> None:
        self._held = cls
        self._evidence = 0
        self._kept_movement = movement
        self._kept_arm = arm
        self._ref_fx = fx_n
        self._ref_fz = fz_n

    def step(
        self, movement: float, arm: float, risk: float, fx_n: float, fz_n: float
    ) -> tuple[float, float, float]:
        """Corrected (M', A', R') for one sample of raw indices and grip force [N]."""
        cls = raw_class(movement, arm)
        if cls == self._held:
            self._hold(movement, arm, fx_n, fz_n)
            return movement, arm, risk
        if cls != self._candidate:
            self._candidate = cls
            self._evidence = 0
        self._evidence += self._weigh(cls, fx_n, fz_n)
        if self._evidence >= self._threshold:
            self._switch(cls, movement, arm, fx_n, fz_n)
            return movement, arm, risk
        if self._held == STOP and cls != STOP and risk >= 0.0:
            return movement, arm, risk  # risk is never delayed: avoid as without history
        return self._kept_movement, self._kept_arm, risk

    def run(
        self,
        movement: FloatArray,
        arm: FloatArray,
        risk: FloatArray,
        fx_n: FloatArray,
        fz_n: FloatArray,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """:meth:`step` over consecutive samples, continuing the state of earlier calls."""
        n = movement.shape[0]
        for name, values in (("arm", arm), ("risk", risk), ("fx_n", fx_n), ("fz_n", fz_n)):
            if values.shape != (n,):
                raise AdaptiveShapeError(f"{name} has shape {values.shape}, not ({n},)")
        out_m = np.empty(n, dtype=np.float64)
        out_a = np.empty(n, dtype=np.float64)
        step = self.step
        columns = (movement, arm, risk, fx_n, fz_n)
        rows = zip(*(c.tolist() for c in columns), strict=True)
        for k, (m, a, r, fx, fz) in enumerate(rows):
            out_m[k], out_a[k], _ = step(m, a, r, fx, fz)
        return out_m, out_a, risk.copy()

