"""Simplified fuzzy inference of the three evaluation indices (paper section 3.2).

Each index d_i (i = M movement, A arm operation, R risk) is a zero-order Sugeno inference with
singleton consequents w_j from Tables 3–5, firing strength mu_j = product of the antecedent
memberships, and output by equation (1):

    d_i(t) = sum_j mu_j * w_j / sum_j mu_j

- risk (Table 3): relative distance [m] x approach velocity [m/s, positive closing]
- movement (Table 4): x-force [N] x y-force [N] x step length [mm]
- arm operation (Table 5): x-force [N] x z-force [N] x step length [mm]

Every input uses a shouldered triangular partition over its peaks (see ``params``), so a value
falls between two neighbouring peaks ``i`` and ``i + 1`` and only those two labels can be
non-zero: membership ``1 - t`` for label ``i`` and ``t`` for label ``i + 1``, with ``t`` the
clipped fraction of the way between the peaks. Rules with a zero membership add exactly zero
to both sums, so evaluating only the <= 2x2 (or 2x2x2) rules that can fire gives the full
rule base's result.

The partition (:meth:`Partition.locate`) and equation (1) (:meth:`Rules2.infer`,
:meth:`Rules3.infer`) are each written once, for one sample or many (see ``kind``); an
instance holds its tables in the containers of the kind it is built for.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import pairwise
from typing import Generic

from services.intention.kind import Index, Kind, X

# An input located on its partition: (lower label index i, fraction t towards label i + 1).
Located = tuple[Index, X]
Table2 = Sequence[Sequence[float]]
Table3 = Sequence[Sequence[Sequence[float]]]

DISTANCE_LABELS = ("VN", "N", "M", "F", "VF")
VELOCITY_LABELS = ("VSl", "Sl", "M", "F", "VF")
FORCE_LABELS = ("NB", "ZO", "PB")
STEP_LABELS = ("S", "B")

# Table 3, indexed [distance label][velocity label] in the label orders above.
RISK_TABLE: tuple[tuple[float, ...], ...] = (
    (0.5, 0.5, 1.0, 1.0, 1.0),  # VN
    (-0.5, 0.0, 0.5, 0.5, 1.0),  # N
    (-0.5, -0.5, 0.0, 0.5, 0.5),  # M
    (-1.0, -0.5, -0.5, 0.0, 0.5),  # F
    (-1.0, -1.0, -0.5, -0.5, 0.5),  # VF
)


def _force_step_table(
    big: float, small: float, zero_zero_active: str
) -> tuple[tuple[tuple[float, float], ...], ...]:
    """Tables 4 and 5: [force label a][force label b][step S, B]; ZO/ZO gives 0 when active."""
    rows = []
    for a in range(3):
        row = []
        for b in range(3):
            at_rest = a == 1 and b == 1
            s_value = 0.0 if at_rest and zero_zero_active == "S" else small
            b_value = 0.0 if at_rest and zero_zero_active == "B" else big
            row.append((s_value, b_value))
        rows.append(tuple(row))
    return tuple(rows)


# Table 4: a big step means move (1), except with no force at all (0); a small step, -1.
MOVEMENT_TABLE = _force_step_table(big=1.0, small=-1.0, zero_zero_active="B")
# Table 5: a big step means no arm work (-1); a small step with any force, 1 (ZO/ZO: 0).
ARM_TABLE = _force_step_table(big=-1.0, small=1.0, zero_zero_active="S")


class Partition(Generic[X]):
    """A shouldered triangular partition over strictly increasing peaks, for one kind."""

    __slots__ = ("_inner", "_kind", "_peaks", "_widths", "peaks")

    def __init__(self, peaks: Sequence[float], kind: Kind[X]) -> None:
        self.peaks = tuple(float(p) for p in peaks)
        self._inner = self.peaks[1:-1]
        self._peaks = kind.hold(self.peaks)
        self._widths = kind.hold([b - a for a, b in pairwise(self.peaks)])
        self._kind: Kind[X] = kind

    def locate(self, x: X) -> Located[X]:
        """Lower label index ``i`` and the fraction ``t`` in [0, 1] towards label ``i + 1``.

        ``i`` is the number of inner peaks at or below ``x``; outside the outer peaks the
        clipped fraction is exactly 0.0 or 1.0 (the shoulders), and inside them the clip
        changes nothing.
        """
        kind = self._kind
        index = kind.count_at_or_below(self._inner, x)
        return index, kind.clip01((x - self._peaks[index]) / self._widths[index])


def memberships(partition: Partition[float], x: float) -> list[float]:
    """All label memberships at ``x`` (for tests and plots)."""
    i, t = partition.locate(x)
    values = [0.0] * len(partition.peaks)
    values[i] = 1.0 - t
    values[i + 1] += t
    return values


class Rules2(Generic[X]):
    """Equation (1) of a two-input table (Table 3), for one kind."""

    __slots__ = ("_stride", "_weights")

    def __init__(self, table: Table2, kind: Kind[X]) -> None:
        self._weights = kind.hold([w for row in table for w in row])  # flattened row by row
        self._stride = len(table[0])

    def infer(self, a: Located[X], b: Located[X]) -> X:
        """Equation (1) at the located inputs, evaluating only the rules that can fire."""
        i, t = a
        j, u = b
        a0 = 1.0 - t
        b0 = 1.0 - u
        f00 = a0 * b0
        f01 = a0 * u
        f10 = t * b0
        f11 = t * u
        w = self._weights
        stride = self._stride
        base = i * stride + j
        num = (
            f00 * w[base]
            + f01 * w[base + 1]
            + f10 * w[base + stride]
            + f11 * w[base + (stride + 1)]
        )
        result: X = num / (f00 + f01 + f10 + f11)
        return result


class Rules3(Generic[X]):
    """Equation (1) of a three-input table (Tables 4 and 5), for one kind."""

    __slots__ = ("_si", "_sj", "_weights")

    def __init__(self, table: Table3, kind: Kind[X]) -> None:
        self._weights = kind.hold([w for plane in table for row in plane for w in row])
        self._sj = len(table[0][0])  # the flat step of the second input's labels (third: 1)
        self._si = len(table[0]) * self._sj

    def infer(self, a: Located[X], b: Located[X], c: Located[X]) -> X:
        """Equation (1) at the located inputs, evaluating only the rules that can fire."""
        i, t = a
        j, u = b
        k, v = c
        a0 = 1.0 - t
        b0 = 1.0 - u
        c0 = 1.0 - v
        g00 = a0 * b0
        g01 = a0 * u
        g10 = t * b0
        g11 = t * u
        f000 = g00 * c0
        f001 = g00 * v
        f010 = g01 * c0
        f011 = g01 * v
        f100 = g10 * c0
        f101 = g10 * v
        f110 = g11 * c0
        f111 = g11 * v
        w = self._weights
        si = self._si
        sj = self._sj
        base = i * si + j * sj + k
        num = (
            f000 * w[base]
            + f001 * w[base + 1]
            + f010 * w[base + sj]
            + f011 * w[base + (sj + 1)]
            + f100 * w[base + si]
            + f101 * w[base + (si + 1)]
            + f110 * w[base + (si + sj)]
            + f111 * w[base + (si + sj + 1)]
        )
        den = f000 + f001 + f010 + f011 + f100 + f101 + f110 + f111
        result: X = num / den
        return result
