"""The behavior map (paper section 3.1, Table 2) on the (M, A, R) indices.

- M > 0 and A < 0: ``move``, or ``avoid_during_movement`` when R >= 0
- M < 0 and A > 0: ``operate_arm``, or ``avoid_during_arm_operation`` when R >= 0
- anything else, an exact zero on M or A included: ``stop``

Behaviors are also carried as small integer codes (their index in ``BEHAVIORS``) so that the
batch path can classify whole arrays.
"""

from __future__ import annotations

from typing import Final, Literal

import numpy as np
import numpy.typing as npt

Behavior = Literal[
    "move", "avoid_during_movement", "operate_arm", "avoid_during_arm_operation", "stop"
]
BEHAVIORS: Final[tuple[Behavior, ...]] = (
    "move",
    "avoid_during_movement",
    "operate_arm",
    "avoid_during_arm_operation",
    "stop",
)
MOVE: Final = 0
AVOID_DURING_MOVEMENT: Final = 1
OPERATE_ARM: Final = 2
AVOID_DURING_ARM_OPERATION: Final = 3
STOP: Final = 4

CodeArray = npt.NDArray[np.uint8]


def classify(movement: float, arm: float, risk: float) -> int:
    """Behavior code of one point on the map."""
    if movement > 0.0 and arm < 0.0:
        return AVOID_DURING_MOVEMENT if risk >= 0.0 else MOVE
    if movement < 0.0 and arm > 0.0:
        return AVOID_DURING_ARM_OPERATION if risk >= 0.0 else OPERATE_ARM
    return STOP


def classify_array(
    movement: npt.NDArray[np.float64], arm: npt.NDArray[np.float64], risk: npt.NDArray[np.float64]
) -> CodeArray:
    """Vectorised :func:`classify`."""
    risky = (risk >= 0.0).view(np.uint8)
    moving = (movement > 0.0) & (arm < 0.0)
    arm_work = (movement < 0.0) & (arm > 0.0)
    # MOVE + 1 is AVOID_DURING_MOVEMENT and OPERATE_ARM + 1 AVOID_DURING_ARM_OPERATION.
    codes: CodeArray = np.where(
        moving, MOVE + risky, np.where(arm_work, OPERATE_ARM + risky, np.uint8(STOP))
    ).astype(np.uint8, copy=False)
    return codes
