"""The locus of the estimate: index time series without and with history, for ``plot``.

Kept apart from ``plot`` (which loads matplotlib, ~0.5 s of imports) so that building a locus
and the ``lfr plot`` options need only numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from services.intention.estimator import BatchResult

FloatArray = npt.NDArray[np.float64]
# The planes of the behavior map ``plot`` draws; the first named index is the horizontal axis.
AXES_CHOICES = ("movement,arm", "movement,risk")


@dataclass(frozen=True, slots=True)
class Locus:
    """Index time series without and with history, by index name."""

    t_s: FloatArray
    without_history: dict[str, FloatArray]
    with_history: dict[str, FloatArray]


def locus_from_results(t_s: FloatArray, without: BatchResult, with_: BatchResult) -> Locus:
    """The plotted values: raw indices of one run, and the values the map used in the other."""
    return Locus(
        t_s=t_s,
        without_history={"movement": without.movement, "arm": without.arm, "risk": without.risk},
        with_history={
            "movement": with_.movement_corrected,
            "arm": with_.arm_corrected,
            "risk": with_.risk_corrected,
        },
    )
