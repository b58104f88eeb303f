"""The follower's mechanics as the firmware has them (firmware/src/mechanics.h), in Python.

The one Python copy of the header's constants: the simavr bridge turns L6470 step rates into
wheel, lift, arm and outrigger motion with them. tests/unit/test_sim_follower_simavr_mechanics.py
parses the header and fails when the two disagree.
"""

from __future__ import annotations

import math

MOTOR_STEPS_PER_REV = 200.0
MICROSTEPS = 128  # ABS_POS LSB = 1/128 full step (the L6470's power-on STEP_MODE)
WHEEL_DIAMETER_MM = 150.0
WHEEL_GEAR_RATIO = 5.0
WHEEL_STEPS_PER_MM = MOTOR_STEPS_PER_REV * WHEEL_GEAR_RATIO / (math.pi * WHEEL_DIAMETER_MM)
LIFT_STEPS_PER_MM = MOTOR_STEPS_PER_REV / 8.0  # Tr8x8 leadscrew
ARM_STEPS_PER_MM = MOTOR_STEPS_PER_REV / 4.0  # Tr8x4
OUTRIGGER_STEPS_PER_MM = MOTOR_STEPS_PER_REV / 2.0  # Tr8x2
OUTRIGGER_STROKE_MM = 40.0  # between the two end switches
WHEEL_MAX_MM_S = 1000.0
LIFT_MAX_MM_S = 40.0
ARM_MAX_MM_S = 30.0
OUTRIGGER_MM_S = 10.0
WHEEL_ACC_MM_S2 = 1000.0
WHEEL_DEC_MM_S2 = 2000.0  # the watchdog's SoftStop decelerates at this
SPD_PER_STEP_S = 67.108864  # L6470 Run SPD / SPEED LSB per full step/s

# Steps per mm by motor index (board.h BOARD_MOTOR_*: left, right, lift, arm, outrigger).
STEPS_PER_MM = (
    WHEEL_STEPS_PER_MM,
    WHEEL_STEPS_PER_MM,
    LIFT_STEPS_PER_MM,
    ARM_STEPS_PER_MM,
    OUTRIGGER_STEPS_PER_MM,
)


def mm_s(motor: int, steps_s: float) -> float:
    """Axis speed [mm/s] for a signed full-step rate of motor ``motor``."""
    return steps_s / STEPS_PER_MM[motor]
