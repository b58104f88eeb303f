/* mechanics.h - per-axis conversion constants and L6470 register conversions.
 *
 * Pure C99 (only <stdint.h>): used by the firmware, its host-native tests and the simavr
 * harness. Every "step" here is a FULL step (L6470 speed registers count full steps); the
 * position register ABS_POS counts microsteps (MECH_MICROSTEPS per full step, the L6470's
 * power-on STEP_MODE of 1/128, which the firmware keeps).
 *
 * Direction: L6470 Run DIR = 1 ("forward") is the protocol's positive direction on every axis
 * (wheel forward, lift up, arm extension, outrigger deploy). The right wheel motor is mirrored
 * on the chassis, so its coil A leads are swapped in the wiring, not in software.
 *
 * Axes (index = board.h BOARD_MOTOR_*):
 *   wheels     150 mm diameter wheel, 200 step/rev motor, 5:1 gearbox
 *              -> 1000 full steps per 471.24 mm = 2.1221 step/mm; limit 1000 mm/s = 2122 step/s
 *   lift       Tr8x8 leadscrew (8 mm lead), direct -> 25 step/mm; limit 40 mm/s = 1000 step/s
 *   arm        Tr8x4 leadscrew (4 mm lead), direct -> 50 step/mm; limit 30 mm/s = 1500 step/s
 *   outrigger  Tr8x2 leadscrew (2 mm lead), direct -> 100 step/mm; 10 mm/s = 1000 step/s,
 *              driven at that one speed to its end switches (no set-point from the host)
 *
 * L6470 register units (ST datasheet DocID16737, tick = 250 ns):
 *   SPEED / Run SPD  20 bit, 0.28 step/tick:   reg = step/s   * 2^28 * 250e-9  = * 67.108864
 *   ACC / DEC        12 bit, 0.40 step/tick^2: reg = step/s^2 * 2^40 * 250e-9^2 = * 0.068719476736
 *   MAX_SPEED        10 bit, 0.18 step/tick:   reg = step/s   * 2^18 * 250e-9  = * 0.065536
 */
#ifndef LFR_MECHANICS_H
#define LFR_MECHANICS_H

#include <stdint.h>

#define MECH_PI_F 3.14159265f

/* --- geometry ------------------------------------------------------------------------------ */
#define MECH_MOTOR_STEPS_PER_REV 200.0f
#define MECH_MICROSTEPS 128 /* L6470 STEP_MODE default 1/128: ABS_POS LSB = 1/128 full step */

#define MECH_WHEEL_DIAMETER_MM 150.0f
#define MECH_WHEEL_GEAR_RATIO 5.0f
#define MECH_WHEEL_STEPS_PER_MM \
    (MECH_MOTOR_STEPS_PER_REV * MECH_WHEEL_GEAR_RATIO / (MECH_PI_F * MECH_WHEEL_DIAMETER_MM))
#define MECH_LIFT_LEAD_MM 8.0f
#define MECH_LIFT_STEPS_PER_MM (MECH_MOTOR_STEPS_PER_REV / MECH_LIFT_LEAD_MM)
#define MECH_ARM_LEAD_MM 4.0f
#define MECH_ARM_STEPS_PER_MM (MECH_MOTOR_STEPS_PER_REV / MECH_ARM_LEAD_MM)
#define MECH_OUTRIGGER_LEAD_MM 2.0f
#define MECH_OUTRIGGER_STEPS_PER_MM (MECH_MOTOR_STEPS_PER_REV / MECH_OUTRIGGER_LEAD_MM)
#define MECH_OUTRIGGER_STROKE_MM 40.0f /* between the two end switches */

/* --- speed limits (mm/s; the firmware clamps set-points to these) -------------------------- */
#define MECH_WHEEL_MAX_MM_S 1000.0f
#define MECH_LIFT_MAX_MM_S 40.0f
#define MECH_ARM_MAX_MM_S 30.0f
#define MECH_OUTRIGGER_MM_S 10.0f /* the one outrigger speed */

/* --- acceleration / deceleration (mm/s^2), written to ACC/DEC at boot ---------------------- */
#define MECH_WHEEL_ACC_MM_S2 1000.0f
#define MECH_WHEEL_DEC_MM_S2 2000.0f
#define MECH_LIFT_ACC_MM_S2 100.0f
#define MECH_LIFT_DEC_MM_S2 200.0f
#define MECH_ARM_ACC_MM_S2 100.0f
#define MECH_ARM_DEC_MM_S2 200.0f
#define MECH_OUTRIGGER_ACC_MM_S2 40.0f
#define MECH_OUTRIGGER_DEC_MM_S2 80.0f
/* MAX_SPEED register = limit * this margin, so the driver itself refuses anything far beyond */
#define MECH_MAX_SPEED_MARGIN 1.10f

/* --- L6470 register conversions ------------------------------------------------------------- */
#define L6470_SPD_PER_STEP_S 67.108864f      /* Run SPD / SPEED LSB per full step/s */
#define L6470_ACC_PER_STEP_S2 0.068719476736f /* ACC / DEC LSB per full step/s^2 */
#define L6470_MAX_SPEED_PER_STEP_S 0.065536f /* MAX_SPEED LSB per full step/s */
#define L6470_SPD_MAX 0xFFFFFUL              /* 20 bit */
#define L6470_ACC_MAX 0xFFEU                 /* 12 bit; 0xFFF is reserved (L6472 manual) */
#define L6470_MAX_SPEED_MAX 0x3FFU           /* 10 bit */
#define L6470_ABS_POS_BITS 22

/* Run SPD for |mm_s| on an axis with steps_per_mm (direction travels separately). */
static inline uint32_t mech_spd_from_mm_s(float mm_s, float steps_per_mm)
{
    float v = (mm_s < 0.0f ? -mm_s : mm_s) * steps_per_mm * L6470_SPD_PER_STEP_S + 0.5f;
    if (!(v >= 0.0f)) /* NaN */
        return 0;
    if (v >= (float)L6470_SPD_MAX)
        return L6470_SPD_MAX;
    return (uint32_t)v;
}

/* mm/s for a SPEED register value (unsigned magnitude). */
static inline float mech_mm_s_from_spd(uint32_t spd, float steps_per_mm)
{
    return (float)(spd & L6470_SPD_MAX) / (L6470_SPD_PER_STEP_S * steps_per_mm);
}

/* ACC / DEC register for mm/s^2, clamped to 1..0xFFE. */
static inline uint16_t mech_acc_reg(float mm_s2, float steps_per_mm)
{
    float v = mm_s2 * steps_per_mm * L6470_ACC_PER_STEP_S2 + 0.5f;
    if (!(v >= 1.0f))
        return 1;
    if (v >= (float)L6470_ACC_MAX)
        return (uint16_t)L6470_ACC_MAX;
    return (uint16_t)v;
}

/* MAX_SPEED register for mm/s, rounded up so the limit itself is always reachable. */
static inline uint16_t mech_max_speed_reg(float mm_s, float steps_per_mm)
{
    float v = mm_s * steps_per_mm * L6470_MAX_SPEED_PER_STEP_S;
    uint32_t r;
    if (!(v >= 0.0f))
        return 0;
    if (v >= (float)L6470_MAX_SPEED_MAX)
        return (uint16_t)L6470_MAX_SPEED_MAX;
    r = (uint32_t)v;
    if ((float)r < v)
        r++;
    return (uint16_t)r;
}

/* Sign-extend a 22-bit ABS_POS register value. */
static inline int32_t mech_abs_pos_sign_extend(uint32_t raw)
{
    raw &= 0x3FFFFFUL;
    return (raw & 0x200000UL) ? (int32_t)(raw | 0xFFC00000UL) : (int32_t)raw;
}

/* mm for a 22-bit ABS_POS register value (microsteps). */
static inline float mech_mm_from_abs_pos(uint32_t raw, float steps_per_mm)
{
    return (float)mech_abs_pos_sign_extend(raw) / ((float)MECH_MICROSTEPS * steps_per_mm);
}

/* Clamp a set-point to +-limit (NaN -> 0). */
static inline float mech_clamp(float v, float limit)
{
    if (!(v == v))
        return 0.0f;
    if (v > limit)
        return limit;
    if (v < -limit)
        return -limit;
    return v;
}

#endif /* LFR_MECHANICS_H */
