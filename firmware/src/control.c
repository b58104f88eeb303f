/* control.c - axis planning and status mappings; plain C99. See control.h. */
#include "control.h"

#include <string.h>

#include "mechanics.h"

void ctl_init(ctl_state_t *c)
{
    memset(c, 0, sizeof *c); /* want = CTL_HIZ everywhere, nothing sent yet */
}

uint16_t ctl_driver_fault(uint8_t motor, uint16_t status)
{
    /* UVLO, TH_SD, OCD, STEP_LOSS_A/B read 0 when the condition is (or was) present. */
    if ((status & L6470_STATUS_FAULTS_N) == L6470_STATUS_FAULTS_N)
        return 0;
    switch (motor) {
    case BOARD_MOTOR_LEFT_WHEEL:
    case BOARD_MOTOR_RIGHT_WHEEL:
        return PROTO_FAULT_WHEEL_DRIVER;
    case BOARD_MOTOR_LIFT:
        return PROTO_FAULT_LIFT_DRIVER;
    case BOARD_MOTOR_ARM:
        return PROTO_FAULT_ARM_DRIVER;
    default:
        return PROTO_FAULT_OUTRIGGER_DRIVER;
    }
}

static ctl_action_t run(float mm_s, float steps_per_mm)
{
    ctl_action_t a;
    a.spd = mech_spd_from_mm_s(mm_s, steps_per_mm);
    a.dir = mm_s >= 0.0f;
    a.kind = a.spd == 0 ? CTL_SOFT_STOP : CTL_RUN;
    if (a.kind != CTL_RUN)
        a.dir = a.spd = 0;
    return a;
}

static ctl_action_t stop(uint8_t kind)
{
    ctl_action_t a;
    a.kind = kind;
    a.dir = 0;
    a.spd = 0;
    return a;
}

/* Run within soft limits: a set-point pushing past a limit stops the axis there. */
static ctl_action_t run_limited(ctl_state_t *c, float mm_s, float limit_mm_s, float pos_mm,
                                float travel_mm, float steps_per_mm)
{
    float v = mech_clamp(mm_s, limit_mm_s);
    if ((v < 0.0f && pos_mm <= 0.0f) || (v > 0.0f && pos_mm >= travel_mm)) {
        c->limit_bits = PROTO_FAULT_LIMIT_REACHED;
        return stop(CTL_SOFT_STOP);
    }
    return run(v, steps_per_mm);
}

static ctl_action_t plan_outrigger(ctl_state_t *c, const ctl_inputs_t *in, uint32_t now_ms,
                                   uint16_t *latch)
{
    uint8_t dir;
    if (c->outrigger_cmd == PROTO_OUTRIGGER_HOLD) {
        c->outrigger_running = 0;
        return stop(CTL_SOFT_STOP);
    }
    dir = c->outrigger_cmd == PROTO_OUTRIGGER_DEPLOY;
    if (dir ? in->sw_deployed : in->sw_retracted) {
        c->outrigger_running = 0;
        return stop(CTL_HARD_STOP); /* on the end switch: stop there, bridges hold */
    }
    if (c->outrigger_running != 1 + dir) {
        c->outrigger_running = (uint8_t)(1 + dir);
        c->outrigger_since_ms = now_ms;
    } else if ((uint32_t)(now_ms - c->outrigger_since_ms) >= CTL_OUTRIGGER_TIMEOUT_MS) {
        *latch |= PROTO_FAULT_OUTRIGGER_DRIVER; /* switch never reached: jammed or broken */
        c->outrigger_running = 0;
        return stop(CTL_HIZ);
    }
    return run(dir ? MECH_OUTRIGGER_MM_S : -MECH_OUTRIGGER_MM_S, MECH_OUTRIGGER_STEPS_PER_MM);
}

uint16_t ctl_plan(ctl_state_t *c, const cmd_state_t *s, const ctl_inputs_t *in, uint32_t now_ms)
{
    uint16_t latch = 0;
    uint8_t kind = cmd_stop_kind(s, now_ms);
    const proto_motion_t *m = &s->setpoint;
    uint8_t i;

    c->limit_bits = 0;
    if (kind != CMD_STOP_NONE) {
        for (i = 0; i < BOARD_MOTOR_COUNT; i++)
            c->want[i] = stop(CTL_HARD_STOP); /* watchdog, STOP, e-stop: at rest at once */
        c->outrigger_running = 0;
        c->outrigger_cmd = PROTO_OUTRIGGER_HOLD; /* a stop also ends an outrigger run */
    } else {
        c->outrigger_cmd = m->outrigger;
        c->want[BOARD_MOTOR_LEFT_WHEEL] =
            run(mech_clamp(m->left_wheel_mm_s, MECH_WHEEL_MAX_MM_S), MECH_WHEEL_STEPS_PER_MM);
        c->want[BOARD_MOTOR_RIGHT_WHEEL] =
            run(mech_clamp(m->right_wheel_mm_s, MECH_WHEEL_MAX_MM_S), MECH_WHEEL_STEPS_PER_MM);
        c->want[BOARD_MOTOR_LIFT] = run_limited(c, m->lift_mm_s, MECH_LIFT_MAX_MM_S, in->lift_mm,
                                                CTL_LIFT_TRAVEL_MM, MECH_LIFT_STEPS_PER_MM);
        c->want[BOARD_MOTOR_ARM] = run_limited(c, m->arm_mm_s, MECH_ARM_MAX_MM_S, in->arm_mm,
                                               CTL_ARM_TRAVEL_MM, MECH_ARM_STEPS_PER_MM);
        c->want[BOARD_MOTOR_OUTRIGGER] = plan_outrigger(c, in, now_ms, &latch);
    }
    /* latched driver faults override everything: that axis (both wheels) stays in HiZ */
    if ((s->latched | latch) & PROTO_FAULT_WHEEL_DRIVER)
        c->want[BOARD_MOTOR_LEFT_WHEEL] = c->want[BOARD_MOTOR_RIGHT_WHEEL] = stop(CTL_HIZ);
    if (s->latched & PROTO_FAULT_LIFT_DRIVER)
        c->want[BOARD_MOTOR_LIFT] = stop(CTL_HIZ);
    if (s->latched & PROTO_FAULT_ARM_DRIVER)
        c->want[BOARD_MOTOR_ARM] = stop(CTL_HIZ);
    if ((s->latched | latch) & PROTO_FAULT_OUTRIGGER_DRIVER) {
        c->want[BOARD_MOTOR_OUTRIGGER] = stop(CTL_HIZ);
        c->outrigger_running = 0;
    }
    return latch;
}

uint8_t ctl_needs_send(const ctl_state_t *c, uint8_t motor)
{
    const ctl_action_t *w = &c->want[motor], *s = &c->sent[motor];
    if (!(c->sent_valid & (1u << motor)))
        return 1;
    return w->kind != s->kind || w->dir != s->dir || w->spd != s->spd;
}

void ctl_mark_sent(ctl_state_t *c, uint8_t motor)
{
    c->sent[motor] = c->want[motor];
    c->sent_valid = (uint8_t)(c->sent_valid | (1u << motor));
}

void ctl_forget(ctl_state_t *c, uint8_t motor)
{
    c->sent_valid = (uint8_t)(c->sent_valid & ~(1u << motor));
}

uint8_t ctl_outrigger_state(const ctl_state_t *c, const ctl_inputs_t *in)
{
    if (in->sw_deployed && in->sw_retracted)
        return PROTO_OUTRIGGER_STATE_UNKNOWN; /* both closed: a wiring fault */
    if (in->sw_deployed)
        return PROTO_OUTRIGGER_STATE_DEPLOYED;
    if (in->sw_retracted)
        return PROTO_OUTRIGGER_STATE_RETRACTED;
    return c->outrigger_running ? PROTO_OUTRIGGER_STATE_MOVING : PROTO_OUTRIGGER_STATE_UNKNOWN;
}

float ctl_measured_mm_s(uint32_t speed_reg, uint16_t status, float steps_per_mm)
{
    float v = mech_mm_s_from_spd(speed_reg, steps_per_mm);
    return (status & L6470_STATUS_DIR) ? v : -v;
}

uint8_t ctl_tof_status(uint8_t result_range_status)
{
    /* device range status (bits 6:3) -> UM2039 range status: 11 complete (valid); 1-3
     * hardware (VCSEL/VHV/watchdog) fail; 4 signal fail (no target); 6, 9 phase fail;
     * 8, 10 min range fail; anything else: no update. */
    static const uint8_t map[16] = {255, 5, 5, 5, 2, 255, 4, 255,
                                    3,   4, 3, 0, 255, 255, 255, 255};
    return map[(result_range_status >> 3) & 0x0F];
}
