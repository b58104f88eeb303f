/* control.h - from the command state to one L6470 action per axis, plus the status mappings
 * (L6470 STATUS -> fault bits, VL53L0X range status -> protocol status). Plain C99: the
 * firmware's main loop feeds it measured inputs and sends what it plans; the host-native
 * tests check the plan with explicit inputs and times.
 */
#ifndef LFR_CONTROL_H
#define LFR_CONTROL_H

#include <stdint.h>

#include "board.h"
#include "command.h"

/* Axis actions, each one L6470 command. */
#define CTL_HIZ 0       /* HardHiZ: bridges off (driver fault, and the state after ResetDevice) */
#define CTL_HARD_STOP 1 /* HardStop */
#define CTL_SOFT_STOP 2 /* SoftStop at DEC */
#define CTL_RUN 3       /* Run(dir, spd) */

/* L6470 STATUS bits (ST datasheet DocID16737 STATUS register). The fault flags are ACTIVE LOW. */
#define L6470_STATUS_HIZ 0x0001
#define L6470_STATUS_BUSY 0x0002
#define L6470_STATUS_SW_F 0x0004
#define L6470_STATUS_SW_EVN 0x0008
#define L6470_STATUS_DIR 0x0010
#define L6470_STATUS_MOT 0x0060
#define L6470_STATUS_NOTPERF_CMD 0x0080
#define L6470_STATUS_WRONG_CMD 0x0100
#define L6470_STATUS_UVLO 0x0200
#define L6470_STATUS_TH_WRN 0x0400
#define L6470_STATUS_TH_SD 0x0800
#define L6470_STATUS_OCD 0x1000
#define L6470_STATUS_STEP_LOSS_A 0x2000
#define L6470_STATUS_STEP_LOSS_B 0x4000
#define L6470_STATUS_FAULTS_N \
    (L6470_STATUS_UVLO | L6470_STATUS_TH_SD | L6470_STATUS_OCD | L6470_STATUS_STEP_LOSS_A | \
     L6470_STATUS_STEP_LOSS_B)

/* Soft travel limits (ABS_POS is zeroed at boot: the lift and arm must be parked at their
 * lower / retracted end at power-up; there are no homing switches on these axes). */
#define CTL_LIFT_TRAVEL_MM 300.0f
#define CTL_ARM_TRAVEL_MM 200.0f
/* Outriggers: a run that has not reached its end switch after this long is a fault. */
#define CTL_OUTRIGGER_TIMEOUT_MS \
    ((uint32_t)(1.5f * 1000.0f * MECH_OUTRIGGER_STROKE_MM / MECH_OUTRIGGER_MM_S))

typedef struct {
    uint8_t kind; /* CTL_* */
    uint8_t dir;  /* 1 forward (protocol positive), 0 reverse; CTL_RUN only */
    uint32_t spd; /* 20-bit Run SPD; CTL_RUN only */
} ctl_action_t;

typedef struct {
    float lift_mm, arm_mm;        /* from ABS_POS */
    uint8_t sw_retracted, sw_deployed; /* 1 = switch closed (pin low) */
} ctl_inputs_t;

typedef struct {
    ctl_action_t want[BOARD_MOTOR_COUNT];
    ctl_action_t sent[BOARD_MOTOR_COUNT];
    uint8_t sent_valid; /* bit i: sent[i] is what driver i last got */
    uint8_t outrigger_cmd; /* PROTO_OUTRIGGER_* last requested */
    uint8_t outrigger_running; /* 0, or 1 + direction of the run in progress */
    uint32_t outrigger_since_ms;
    uint16_t limit_bits; /* PROTO_FAULT_LIMIT_REACHED while an axis is held at a limit */
} ctl_state_t;

void ctl_init(ctl_state_t *c);

/* Protocol fault bit of a driver's STATUS (0 when healthy). */
uint16_t ctl_driver_fault(uint8_t motor, uint16_t status);

/* Plan every axis for now. Returns fault bits to latch (an outrigger timeout). */
uint16_t ctl_plan(ctl_state_t *c, const cmd_state_t *s, const ctl_inputs_t *in, uint32_t now_ms);

/* 1 when driver i must be sent want[i] (it differs from what it last got). */
uint8_t ctl_needs_send(const ctl_state_t *c, uint8_t motor);
void ctl_mark_sent(ctl_state_t *c, uint8_t motor);
/* Forget what driver i last got (after a fault or ResetDevice). */
void ctl_forget(ctl_state_t *c, uint8_t motor);

/* TELEMETRY outrigger state from the switches and the run in progress. */
uint8_t ctl_outrigger_state(const ctl_state_t *c, const ctl_inputs_t *in);

/* Signed measured speed in mm/s from SPEED and the STATUS DIR bit. */
float ctl_measured_mm_s(uint32_t speed_reg, uint16_t status, float steps_per_mm);

/* VL53L0X RESULT_RANGE_STATUS (register 0x14) -> protocol range status (0..5, 255): the
 * device status is bits 6:3; mapping per ST's API user manual (UM2039) range statuses. */
uint8_t ctl_tof_status(uint8_t result_range_status);

#endif /* LFR_CONTROL_H */
