/* command.c - follower command state machine; plain C99. See command.h. */
#include "command.h"

#include <string.h>

static void count(cmd_state_t *s, uint8_t slot)
{
    if (s->counts[slot] != 0xFFFF)
        s->counts[slot]++; /* saturate: a counter that wraps would hide a flood */
}

static void reject(cmd_state_t *s, uint8_t slot)
{
    count(s, slot);
    s->rejected++;
}

void cmd_init(cmd_state_t *s, uint16_t reset_cause, uint32_t now_ms)
{
    memset(s, 0, sizeof *s);
    s->boot_ms = now_ms;
    s->next_telemetry_ms = now_ms;
    s->last_command_seq = CMD_NO_COMMAND_SEQ;
    s->latched = reset_cause & PROTO_FAULTS_RESET_CAUSE;
}

static void obey_stop(cmd_state_t *s, uint8_t kind)
{
    if (kind > s->estop)
        s->estop = kind;
    s->stops++;
}

static void on_motion(cmd_state_t *s, const proto_frame_t *f, uint32_t now_ms)
{
    const proto_motion_t *m = &f->u.motion;
    int16_t d = proto_seq_delta(f->seq, s->last_command_seq);
    if (s->have_command && d <= 0 && d >= -CMD_STALE_WINDOW) {
        reject(s, CMD_COUNT_STALE_SEQ); /* duplicate or reordered: no re-arm */
        if (m->flags & PROTO_FLAG_EMERGENCY_STOP)
            obey_stop(s, CMD_STOP_HARD); /* a stop is obeyed even from an old frame */
        return;
    }
    count(s, PROTO_OK);
    s->have_command = 1;
    s->last_command_ms = now_ms;
    s->last_command_seq = f->seq;
    if (m->flags & PROTO_FLAG_CLEAR_FAULTS) {
        s->latched = 0;
        s->clear_faults = 1;
    }
    if (m->flags & PROTO_FLAG_EMERGENCY_STOP) {
        s->estop = CMD_STOP_HARD; /* set-points of this frame ignored */
        s->stops++;
        memset(&s->setpoint, 0, sizeof s->setpoint);
    } else {
        s->estop = CMD_STOP_NONE;
        s->setpoint = *m;
    }
    s->setpoint_changed = 1;
}

void cmd_on_rx(cmd_state_t *s, uint8_t result, const proto_frame_t *f, uint32_t now_ms)
{
    if (result == PROTO_OK) {
        if (f->type == PROTO_TYPE_MOTION)
            on_motion(s, f, now_ms);
        else if (f->type == PROTO_TYPE_STOP) {
            count(s, PROTO_OK);
            obey_stop(s, CMD_STOP_HARD); /* every reason: the wheels at rest at once */
        } else
            reject(s, PROTO_UNKNOWN_TYPE); /* not reachable with PROTO_DIR_TO_FOLLOWER */
        return;
    }
    if (result >= PROTO_RESULT_COUNT)
        return; /* PROTO_RX_NONE */
    reject(s, result);
    if (result == PROTO_BAD_VALUE && f->type == PROTO_TYPE_STOP)
        obey_stop(s, CMD_STOP_HARD); /* STOP with an unknown reason: stop anyway, counted */
}

uint8_t cmd_watchdog_tripped(const cmd_state_t *s, uint32_t now_ms)
{
    return !s->have_command || (uint32_t)(now_ms - s->last_command_ms) >= CMD_WATCHDOG_TRIP_MS;
}

uint8_t cmd_stop_kind(const cmd_state_t *s, uint32_t now_ms)
{
    if (s->estop != CMD_STOP_NONE)
        return s->estop;
    return cmd_watchdog_tripped(s, now_ms) ? CMD_STOP_HARD : CMD_STOP_NONE;
}

uint16_t cmd_faults(const cmd_state_t *s, uint32_t now_ms)
{
    uint16_t bits = s->latched;
    if (cmd_watchdog_tripped(s, now_ms))
        bits |= PROTO_FAULT_WATCHDOG_TRIPPED;
    if (s->estop != CMD_STOP_NONE)
        bits |= PROTO_FAULT_EMERGENCY_STOP;
    if (s->rejected != s->rejected_reported)
        bits |= PROTO_FAULT_RX_REJECTED;
    return bits;
}

void cmd_latch(cmd_state_t *s, uint16_t bits)
{
    s->latched |= bits & (PROTO_FAULTS_DRIVERS | PROTO_FAULTS_RESET_CAUSE);
}

uint8_t cmd_telemetry_due(cmd_state_t *s, uint32_t now_ms)
{
    if ((int32_t)(now_ms - s->next_telemetry_ms) < 0)
        return 0;
    s->next_telemetry_ms += CMD_TELEMETRY_PERIOD_MS;
    if ((int32_t)(now_ms - s->next_telemetry_ms) >= 0) /* late: skip the missed slots */
        s->next_telemetry_ms =
            now_ms + CMD_TELEMETRY_PERIOD_MS -
            (uint32_t)(now_ms - s->boot_ms) % CMD_TELEMETRY_PERIOD_MS;
    return 1;
}

void cmd_fill_telemetry(cmd_state_t *s, uint32_t now_ms, uint16_t hw_bits, proto_telemetry_t *t)
{
    t->faults = (uint16_t)((cmd_faults(s, now_ms) | hw_bits) & PROTO_FAULTS_VALID);
    t->uptime_ms = now_ms - s->boot_ms;
    t->last_command_seq = s->last_command_seq;
    s->rejected_reported = s->rejected;
}

uint16_t cmd_reset_cause(uint8_t mcusr, uint8_t wdt_marker, uint8_t warm_marker)
{
    uint16_t bits = 0;
    if ((mcusr & CMD_MCUSR_WDRF) || wdt_marker)
        bits |= PROTO_FAULT_WATCHDOG_RESET;
    if (mcusr & CMD_MCUSR_PORF)
        bits |= PROTO_FAULT_POWER_ON_RESET; /* BORF may accompany PORF at power-up: not a dip */
    else if (mcusr & CMD_MCUSR_BORF)
        bits |= PROTO_FAULT_BROWN_OUT_RESET;
    else if (mcusr == 0 && !warm_marker && !wdt_marker)
        bits |= PROTO_FAULT_POWER_ON_RESET; /* MCUSR cleared by the bootloader, RAM lost */
    return bits;
}
