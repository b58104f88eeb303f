"""The behavior map (paper section 3.1, Table 2) on the (M, A, R) indices.

- M > 0 and A < 0: ``move``, or ``avoid_during_movement`` when R >= 0
- M < 0 and A > 0: ``operate_arm``, or ``avoid_during_arm_operation`` when R >= 0
- anything else, an exact zero on M or A included: ``stop``

Behaviors are also carried as small integer codes (their index in ``BEHAVIORS``). The map is
written once: the table ``_MAP`` and the cell a point falls in (:meth:`BehaviorMap.classify`),
computed with comparisons and arithmetic that mean the same on floats (one point) and on
arrays (many, see ``kind``).
"""

from __future__ import annotations

from typing import Any, Final, Generic, overload

import numpy as np

from schemas.messages import Behavior
from services.intention.kind import MANY, ONE, CodeArray, FloatArray, Kind, X

# Code k is the k-th member of the enum (its definition order is the map's order).
BEHAVIORS: Final[tuple[Behavior, ...]] = tuple(Behavior)
MOVE: Final = 0
AVOID_DURING_MOVEMENT: Final = 1
OPERATE_ARM: Final = 2
AVOID_DURING_ARM_OPERATION: Final = 3
STOP: Final = 4

# Table 2 by cell = 2 * intention + (R >= 0), intention 0 neither, 1 moving, 2 arm work.
_MAP: Final[tuple[int, ...]] = (
    STOP,  # neither, R < 0
    STOP,  # neither, R >= 0
    MOVE,  # M > 0 and A < 0, R < 0
    AVOID_DURING_MOVEMENT,  # M > 0 and A < 0, R >= 0
    OPERATE_ARM,  # M < 0 and A > 0, R < 0
    AVOID_DURING_ARM_OPERATION,  # M < 0 and A > 0, R >= 0
)


class BehaviorMap(Generic[X]):
    """Table 2 held for one kind: codes as ints for one point, as a code array for many."""

    __slots__ = ("_codes",)

    def __init__(self, kind: Kind[X]) -> None:
        self._codes = kind.hold_codes(_MAP)

    def classify(self, movement: X, arm: X, risk: X) -> Any:
        """The behavior code of the point(s)."""
        moving = (movement > 0.0) & (arm < 0.0)
        arm_work = (movement < 0.0) & (arm > 0.0)
        # bool * int is an int, and an int array for bool arrays: the cell of the point(s).
        return self._codes[moving * 2 + arm_work * 4 + (risk >= 0.0)]


_ONE_MAP = BehaviorMap(ONE)
_MANY_MAP = BehaviorMap(MANY)


@overload
def classify(movement: float, arm: float, risk: float) -> int: ...
@overload
def classify(movement: FloatArray, arm: FloatArray, risk: FloatArray) -> CodeArray: ...
def classify(movement: X, arm: X, risk: X) -> int | CodeArray:
    """Behavior code of one point on the map, or the codes of arrays of points."""
    if isinstance(movement, np.ndarray):
        codes: CodeArray = _MANY_MAP.classify(movement, arm, risk)
        return codes
    code: int = _ONE_MAP.classify(movement, arm, risk)
    return code


# Each behavior without its avoidance (move for avoid_during_movement, ...): the code in the
# cell of the same intention at R < 0, the even one.
INTENTION: Final[tuple[int, ...]] = tuple(
    _MAP[_MAP.index(code) // 2 * 2] for code in range(len(BEHAVIORS))
)
