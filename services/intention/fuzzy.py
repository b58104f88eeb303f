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
rule base's result. The scalar and the vectorised functions perform the same floating-point
operations in the same order, so their results are bit-for-bit identical.
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Sequence
from itertools import pairwise

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]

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


class Partition:
    """A shouldered triangular partition over strictly increasing peaks, precomputed."""

    __slots__ = ("last", "peaks", "peaks_array", "widths", "widths_array")

    def __init__(self, peaks: Sequence[float]) -> None:
        self.peaks = tuple(float(p) for p in peaks)
        self.widths = tuple(b - a for a, b in pairwise(self.peaks))
        self.last = len(self.peaks) - 2
        self.peaks_array = np.asarray(self.peaks, dtype=np.float64)
        self.widths_array = np.asarray(self.widths, dtype=np.float64)

    def locate(self, x: float) -> tuple[int, float]:
        """Lower label index ``i`` and the fraction ``t`` in [0, 1] towards label ``i + 1``."""
        i = bisect_right(self.peaks, x) - 1
        if i < 0:
            return 0, 0.0
        if i > self.last:
            return self.last, 1.0
        return i, (x - self.peaks[i]) / self.widths[i]

    def locate_array(self, x: FloatArray) -> tuple[IntArray, FloatArray]:
        """Vectorised :meth:`locate` (same arithmetic, element by element).

        The lower index counts the inner peaks at or below ``x`` (cheaper than a search for a
        handful of peaks); outside the outer peaks the clipped fraction is exactly the 0.0 or
        1.0 that :meth:`locate` returns, and inside them the clip changes nothing.
        """
        index = np.zeros(x.shape, dtype=np.intp)
        for peak in self.peaks[1:-1]:
            index += x >= peak
        if self.last == 0:
            t = (x - self.peaks[0]) / self.widths[0]
        else:
            t = (x - self.peaks_array[index]) / self.widths_array[index]
        np.clip(t, 0.0, 1.0, out=t)
        return index, t

    def memberships(self, x: float) -> list[float]:
        """All label memberships at ``x`` (for tests and plots)."""
        i, t = self.locate(x)
        values = [0.0] * len(self.peaks)
        values[i] = 1.0 - t
        values[i + 1] += t
        return values


def infer2(
    table: tuple[tuple[float, ...], ...], pa: Partition, a: float, pb: Partition, b: float
) -> float:
    """Equation (1) over a two-input rule table, evaluating only the rules that can fire."""
    i, t = pa.locate(a)
    j, u = pb.locate(b)
    a0 = 1.0 - t
    b0 = 1.0 - u
    f00 = a0 * b0
    f01 = a0 * u
    f10 = t * b0
    f11 = t * u
    lo = table[i]
    hi = table[i + 1]
    num = f00 * lo[j] + f01 * lo[j + 1] + f10 * hi[j] + f11 * hi[j + 1]
    return num / (f00 + f01 + f10 + f11)


def infer2_array(
    table: FloatArray, pa: Partition, a: FloatArray, pb: Partition, b: FloatArray
) -> FloatArray:
    """Vectorised :func:`infer2`; ``table`` is the rule table as a 2-D array."""
    i, t = pa.locate_array(a)
    j, u = pb.locate_array(b)
    a0 = 1.0 - t
    b0 = 1.0 - u
    f00 = a0 * b0
    f01 = a0 * u
    f10 = t * b0
    f11 = t * u
    flat = table.ravel()
    stride = table.shape[1]
    base = i * stride + j
    num = (
        f00 * flat[base]
        + f01 * flat[base + 1]
        + f10 * flat[base + stride]
        + f11 * flat[base + (stride + 1)]
    )
    result: FloatArray = num / (f00 + f01 + f10 + f11)
    return result


def infer3(
    table: tuple[tuple[tuple[float, float], ...], ...],
    force: Partition,
    fa: float,
    fb: float,
    step: Partition,
    step_mm: float,
) -> float:
    """Equation (1) over a force x force x step table (Tables 4 and 5), firing rules only."""
    i, t = force.locate(fa)
    j, u = force.locate(fb)
    k, v = step.locate(step_mm)
    a0 = 1.0 - t
    b0 = 1.0 - u
    c0 = 1.0 - v
    g00 = a0 * b0
    g01 = a0 * u
    g10 = t * b0
    g11 = t * u
    w00 = table[i][j]
    w01 = table[i][j + 1]
    w10 = table[i + 1][j]
    w11 = table[i + 1][j + 1]
    f000 = g00 * c0
    f001 = g00 * v
    f010 = g01 * c0
    f011 = g01 * v
    f100 = g10 * c0
    f101 = g10 * v
    f110 = g11 * c0
    f111 = g11 * v
    num = (
        f000 * w00[k]
        + f001 * w00[k + 1]
        + f010 * w01[k]
        + f011 * w01[k + 1]
        + f100 * w10[k]
        + f101 * w10[k + 1]
        + f110 * w11[k]
        + f111 * w11[k + 1]
    )
    den = f000 + f001 + f010 + f011 + f100 + f101 + f110 + f111
    return num / den


def infer3_array(
    table: FloatArray,
    force: Partition,
    fa: FloatArray,
    fb: FloatArray,
    step: Partition,
    step_mm: FloatArray,
) -> FloatArray:
    """Vectorised :func:`infer3`; ``table`` has shape (3, 3, 2)."""
    i, t = force.locate_array(fa)
    j, u = force.locate_array(fb)
    k, v = step.locate_array(step_mm)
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
    flat = table.ravel()
    sj = table.shape[2]
    si = table.shape[1] * sj
    base = i * si + j * sj + k
    num = (
        f000 * flat[base]
        + f001 * flat[base + 1]
        + f010 * flat[base + sj]
        + f011 * flat[base + (sj + 1)]
        + f100 * flat[base + si]
        + f101 * flat[base + (si + 1)]
        + f110 * flat[base + (si + sj)]
        + f111 * flat[base + (si + sj + 1)]
    )
    den = f000 + f001 + f010 + f011 + f100 + f101 + f110 + f111
    result: FloatArray = num / den
    return result
