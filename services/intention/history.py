"""Correction by historical values, equation (2) of the paper (section 4):

    d'_i(t) = d_i(t) + G_i / n * sum_{k=1..n} d_i(t - k)

over the raw (uncorrected) index values of the previous n samples. The history counts
samples, not seconds, as the paper does (n = 30 at 0.2 s is 6 s). Before n samples exist the
missing values count as 0: the window starts as zeros, and a reset clears it to zeros.

:func:`equation2` and :func:`window_sum` are written once, for one sample or many (see
``kind``), and so is :meth:`History.correct`: for one sample it sums the stored floats; for
a chunk of consecutive samples (arrays) it sums, for sample ``k`` of the chunk, the view
``k : k + n`` of the stored values followed by the chunk, so the n views shifted by one are
added element by element. Either way the sum runs oldest to newest, one addition at a time
from 0.0, so the two kinds give bit-identical results. (A running sum would be cheaper but
drifts: after a window of exact zeros it would no longer be exactly 0, and an exact zero on M
or A is meaningful on the behavior map.)
"""

from __future__ import annotations

import sys
from collections import deque
from collections.abc import Iterable
from functools import reduce
from operator import add
from typing import Generic

import numpy as np

from services.intention.kind import FloatArray, Kind, X

# CPython up to 3.11 adds in ``sum`` one at a time from the start value, exactly like
# ``reduce(add, ...)`` but 4x faster on floats; 3.12 switched ``sum`` over floats to compensated
# summation, which would no longer match the sum over arrays, so there the reduce is used.
if sys.version_info < (3, 12):

    def window_sum(values: Iterable[X]) -> X:
        """The values added one at a time, oldest first, from 0.0."""
        total: X = sum(values, 0.0)  # type: ignore[arg-type]  # the stubs want start: X
        return total

else:

    def window_sum(values: Iterable[X]) -> X:
        """The values added one at a time, oldest first, from 0.0."""
        total: X = reduce(add, values, 0.0)
        return total


def equation2(raw: X, gain_per_sample: float, past_sum: X) -> X:
    """d' = d + G/n * (the sum of the previous n raw values)."""
    return raw + gain_per_sample * past_sum


class HistoryError(ValueError):
    """Base of the errors of this module."""


class HistoryLengthError(HistoryError):
    """A history length below 1."""


class History(Generic[X]):
    """The last n raw values of one index, carried across samples (or chunks) of ``kind``."""

    __slots__ = ("_kind", "_values", "gain_per_sample")

    def __init__(self, length: int, gain: float, kind: Kind[X]) -> None:
        if length < 1:
            raise HistoryLengthError(f"history length must be at least 1, got {length}")
        self.gain_per_sample = gain / length
        self._values: deque[float] = deque([0.0] * length, maxlen=length)
        self._kind: Kind[X] = kind

    def correct(self, raw: X) -> X:
        """Equation (2) for the current raw value (or chunk of them), then remember it."""
        past, stored = self._kind.windows(self._values, raw)
        corrected = equation2(raw, self.gain_per_sample, window_sum(past))
        self._values.extend(stored)
        return corrected

    def reset(self) -> None:
        """Forget everything: the window is zeros again."""
        self._values.extend([0.0] * len(self._values))

    def window(self) -> FloatArray:
        """The stored raw values, oldest first."""
        return np.fromiter(self._values, dtype=np.float64, count=len(self._values))
