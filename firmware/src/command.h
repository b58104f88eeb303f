/* command.h - the follower's command state machine: watchdog, ordering, stops, fault word,
 * telemetry schedule and reset cause. Plain C99 (no AVR includes): time arrives as now_ms
 * (the firmware's 1 ms clock, wrapping u32), so the host-native tests drive it with explicit
 * times. Behaviour: docs/protocol.md section 5, mirrored by services/sim_follower/firmware.py.
 */
#ifndef LFR_COMMAND_H
#define LFR_COMMAND_H

#include <stdint.h>

#include "protocol.h"

/* The watchdog's promise: every motor at rest within 250 ms of the last accepted command. It
 * trips 4 ms early: the 1 ms clock's granularity, one main-loop pass (at most 2 ms,
 * docs/firmware.md) and the HardStop bytes on SPI, so the stop lands before the mark. */
#define CMD_WATCHDOG_MS 250u
#define CMD_LOOP_BUDGET_MS 4u
#define CMD_WATCHDOG_TRIP_MS (CMD_WATCHDOG_MS - CMD_LOOP_BUDGET_MS)
#define CMD_STALE_WINDOW 32       /* MOTION seq_delta in [-32, 0] from the last accepted: drop */
#define CMD_NO_COMMAND_SEQ 0xFFFFu /* last command seq before the first accepted command */
#define CMD_TELEMETRY_PERIOD_MS 20u /* 50 Hz */

/* How the axes must be stopped right now (ordered: a harder stop wins). */
#define CMD_STOP_NONE 0
#define CMD_STOP_HARD 2 /* L6470 HardStop: immediate, bridges hold */

/* Counters beyond the codec's reasons. */
#define CMD_COUNT_STALE_SEQ PROTO_RESULT_COUNT /* index in rx_counts */
#define CMD_COUNT_SLOTS (PROTO_RESULT_COUNT + 1)

typedef struct {
    proto_motion_t setpoint;  /* of the last accepted MOTION_COMMAND (zeros: none) */
    uint32_t last_command_ms; /* arrival of the last accepted MOTION_COMMAND */
    uint32_t boot_ms;
    uint32_t next_telemetry_ms;
    uint16_t last_command_seq;
    uint16_t latched;            /* latched fault bits: drivers and reset cause */
    uint16_t counts[CMD_COUNT_SLOTS]; /* by proto_result (PROTO_OK = accepted) and stale seq */
    uint16_t stops;              /* STOP frames obeyed (an unknown reason included) */
    uint16_t rejected;           /* every rejected frame (wraps) */
    uint16_t rejected_reported;  /* value of `rejected` at the previous TELEMETRY */
    uint8_t have_command;        /* an accepted MOTION_COMMAND since boot */
    uint8_t estop;               /* CMD_STOP_* of the STOP / EMERGENCY_STOP being obeyed */
    uint8_t clear_faults;        /* CLEAR_FAULTS seen, the drivers' layer re-enables axes */
    uint8_t setpoint_changed;    /* an accepted command arrived since the last cmd_take */
} cmd_state_t;

void cmd_init(cmd_state_t *s, uint16_t reset_cause, uint32_t now_ms);

/* One receiver result (proto_rx_byte's value other than PROTO_RX_NONE) with its frame. */
void cmd_on_rx(cmd_state_t *s, uint8_t result, const proto_frame_t *f, uint32_t now_ms);

/* Watchdog: no accepted MOTION_COMMAND for CMD_WATCHDOG_TRIP_MS, or none since boot. */
uint8_t cmd_watchdog_tripped(const cmd_state_t *s, uint32_t now_ms);

/* The stop in force now (CMD_STOP_*): the obeyed STOP/flag, else the watchdog's HardStop. */
uint8_t cmd_stop_kind(const cmd_state_t *s, uint32_t now_ms);

/* The protocol-level fault bits (watchdog, e-stop, rx rejected, latched); the caller ORs in
 * what the hardware reports (TOF_FAILED, LIMIT_REACHED). */
uint16_t cmd_faults(const cmd_state_t *s, uint32_t now_ms);

/* Latch fault bits (driver faults). */
void cmd_latch(cmd_state_t *s, uint16_t bits);

/* 1 when a TELEMETRY is due at now_ms; advances the schedule (k * period from boot, missed
 * slots skipped, never a burst). */
uint8_t cmd_telemetry_due(cmd_state_t *s, uint32_t now_ms);

/* Fill a TELEMETRY's command fields (faults from cmd_faults | hw_bits, uptime, last seq) and
 * start a new RX_REJECTED interval. */
void cmd_fill_telemetry(cmd_state_t *s, uint32_t now_ms, uint16_t hw_bits,
                        proto_telemetry_t *t);

/* Reset-cause fault bits from MCUSR's flags and the RAM markers (docs/firmware.md):
 * mcusr as read before clearing (PORF 0x01, EXTRF 0x02, BORF 0x04, WDRF 0x08);
 * wdt_marker: the watchdog's pre-reset interrupt left its mark;
 * warm_marker: the RAM marker of a previous run survived (no power loss). */
uint16_t cmd_reset_cause(uint8_t mcusr, uint8_t wdt_marker, uint8_t warm_marker);

#define CMD_MCUSR_PORF 0x01
#define CMD_MCUSR_EXTRF 0x02
#define CMD_MCUSR_BORF 0x04
#define CMD_MCUSR_WDRF 0x08

#endif /* LFR_COMMAND_H */
