"""One sample or many: the two kinds of value the estimator's definitions are evaluated on.

Every algorithm of the estimator (the partitions and rule bases of equation (1), equation
(2), the behavior map) is written once, with Python's arithmetic and comparison operators,
over a value ``X`` that is a float for one sample (the live path) or a float array for many
(the batch path). The operators perform the same IEEE-754 operation on a float as element
by element on an array, and the definitions fix their order, so both kinds give
bit-identical results by construction.

A :class:`Kind` holds the little that cannot be written once: the container a table is held
in (a tuple indexed by an int for one sample, since one NumPy call on one element costs about
1 µs and a tuple index 30 ns; an array indexed by an index array for many), how many sorted
values lie at or below x (a bisection, or a count per value), the clip to [0, 1], the
maximum, and which stored values each sample's history window holds. An estimator is built
for one kind; nothing dispatches on the kind of a value per sample.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from bisect import bisect_right
from collections.abc import Iterable, Sequence
from typing import Any, Generic, TypeVar

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
CodeArray = npt.NDArray[np.uint8]

# A value of one sample (float) or of many (float array); mypy checks each generic
# definition for both.
X = TypeVar("X", float, FloatArray)
# An index into a held table: an int for one sample, an int array for many. It follows X,
# which a TypeVar cannot express, so it is typed loosely; so are the held tables.
Index = Any
Held = Any


class Kind(ABC, Generic[X]):
    """What differs between evaluating on one sample and on arrays of many."""

    __slots__ = ()

    @abstractmethod
    def hold(self, values: Sequence[float]) -> Held:
        """``values`` in the container this kind indexes."""

    @abstractmethod
    def hold_codes(self, codes: Sequence[int]) -> Held:
        """Behavior codes in the container this kind indexes."""

    @abstractmethod
    def count_at_or_below(self, ascending: tuple[float, ...], x: X) -> Index:
        """How many of the ``ascending`` values are <= ``x``."""

    @abstractmethod
    def clip01(self, t: X) -> X:
        """``t`` clipped to [0, 1] (``t`` is a temporary: it may be clipped in place)."""

    @abstractmethod
    def maximum(self, a: X, b: X) -> X:
        """The larger of ``a`` and ``b`` (``a`` on ties)."""

    @abstractmethod
    def windows(self, stored: Sequence[float], raw: X) -> tuple[Iterable[X], Iterable[float]]:
        """The past values to sum for ``raw``, oldest first, and the values to store after it.

        ``stored`` are the previous n values, oldest first.
        """


class _One(Kind[float]):
    __slots__ = ()

    def hold(self, values: Sequence[float]) -> tuple[float, ...]:
        return tuple(values)

    def hold_codes(self, codes: Sequence[int]) -> tuple[int, ...]:
        return tuple(codes)

    def count_at_or_below(self, ascending: tuple[float, ...], x: float) -> int:
        return bisect_right(ascending, x)

    def clip01(self, t: float) -> float:
        return 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)

    def maximum(self, a: float, b: float) -> float:
        return b if b > a else a

    def windows(
        self, stored: Sequence[float], raw: float
    ) -> tuple[Iterable[float], Iterable[float]]:
        return stored, (raw,)


class _Many(Kind[FloatArray]):
    __slots__ = ()

    def hold(self, values: Sequence[float]) -> FloatArray:
        return np.asarray(values, dtype=np.float64)

    def hold_codes(self, codes: Sequence[int]) -> CodeArray:
        return np.asarray(codes, dtype=np.uint8)

    def count_at_or_below(self, ascending: tuple[float, ...], x: FloatArray) -> Index:
        count: Index = 0  # stays the int 0 when there are no values
        for value in ascending:
            count = count + (x >= value)  # int + bool array: an int array
        return count

    def clip01(self, t: FloatArray) -> FloatArray:
        return np.clip(t, 0.0, 1.0, out=t)

    def maximum(self, a: FloatArray, b: FloatArray) -> FloatArray:
        return np.maximum(a, b)

    def windows(
        self, stored: Sequence[float], raw: FloatArray
    ) -> tuple[Iterable[FloatArray], Iterable[float]]:
        # Sample k of the chunk sees extended[k : k + n]: the n views shifted by one.
        n, count = len(stored), raw.shape[0]
        extended = np.concatenate((np.asarray(stored, dtype=np.float64), raw))
        shifted = (extended[offset : offset + count] for offset in range(n))
        return shifted, extended[count:].tolist()


ONE: Kind[float] = _One()
MANY: Kind[FloatArray] = _Many()
