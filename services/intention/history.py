"""Correction by historical values, equation (2) of the paper (section 4):

    d'_i(t) = d_i(t) + G_i / n * sum_{k=1..n} d_i(t - k)

over the raw (uncorrected) index values of the previous n samples. The history counts
samples, not seconds, as the paper does (n = 30 at 0.2 s is 6 s). Before n samples exist the
missing values count as 0: the window starts as zeros, and a reset clears it to zeros.

The window sum is taken oldest to newest, one addition at a time starting from 0.0, in both
the scalar and the vectorised path, so the two give bit-identical results. (A running sum
would be cheaper but drifts: after a window of exact zeros it would no longer be exactly 0,
and an exact zero on M or A is meaningful on the behavior map.)
"""

from __future__ import annotations

import sys
from collections import deque
from collections.abc import Callable, Iterable
from functools import reduce
from operator import add

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def _sequential_sum_reduce(values: Iterable[float]) -> float:
    return reduce(add, values, 0.0)


# CPython up to 3.11 adds floats in ``sum`` one at a time from the start value, exactly like
# the reduce above but 4x faster; 3.12 switched ``sum`` to compensated summation, which would
# no longer match the vectorised path, so there the explicit reduce is used.
_sequential_sum: Callable[[Iterable[float]], float] = (
    (lambda values: sum(values, 0.0)) if sys.version_info < (3, 12) else _sequential_sum_reduce
)


class HistoryError(ValueError):
    """Base of the errors of this module."""


class HistoryLengthError(HistoryError):
    """A history length below 1."""


def _check_length(length: int) -> None:
    if length < 1:
        raise HistoryLengthError(f"history length must be at least 1, got {length}")


class History:
    """The last n raw values of one index, for the scalar path."""

    __slots__ = ("_length", "_values", "gain_per_sample")

    def __init__(self, length: int, gain: float) -> None:
        _check_length(length)
        self._length = length
        self.gain_per_sample = gain / length
        self._values: deque[float] = deque([0.0] * length, maxlen=length)

    def correct(self, raw: float) -> float:
        """Equation (2) for the current raw value, then remember it."""
        corrected = raw + self.gain_per_sample * _sequential_sum(self._values)
        self._values.append(raw)
        return corrected

    def reset(self) -> None:
        """Forget everything: the window is zeros again."""
        self._values.extend([0.0] * self._length)

    def window(self) -> FloatArray:
        """The stored raw values, oldest first."""
        return np.fromiter(self._values, dtype=np.float64, count=self._length)


class HistoryArray:
    """The same window for the batch path; carries its state between chunks."""

    __slots__ = ("_length", "_window", "gain_per_sample")

    def __init__(self, length: int, gain: float) -> None:
        _check_length(length)
        self._length = length
        self.gain_per_sample = gain / length
        self._window = np.zeros(length, dtype=np.float64)

    def correct(self, raw: FloatArray) -> FloatArray:
        """Equation (2) for a chunk of consecutive raw values, then remember them."""
        count = raw.shape[0]
        extended = np.concatenate((self._window, raw))
        total = np.zeros(count, dtype=np.float64)
        for offset in range(self._length):
            np.add(total, extended[offset : offset + count], out=total)
        self._window = extended[count:].copy() if count else self._window
        corrected: FloatArray = raw + self.gain_per_sample * total
        return corrected

    def reset(self) -> None:
        """Forget everything: the window is zeros again."""
        self._window = np.zeros(self._length, dtype=np.float64)

    def window(self) -> FloatArray:
        """The stored raw values, oldest first."""
        return self._window.copy()
