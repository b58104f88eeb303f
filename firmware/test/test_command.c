/* test_command.c - watchdog, ordering, stops, faults and schedule with explicit times. */
#include <string.h>

#include "command.h"
#include "test.h"

static proto_frame_t motion(uint16_t seq, float left, uint8_t flags)
{
    proto_frame_t f;
    memset(&f, 0, sizeof f);
    f.type = PROTO_TYPE_MOTION;
    f.seq = seq;
    f.u.motion.left_wheel_mm_s = left;
    f.u.motion.right_wheel_mm_s = left;
    f.u.motion.flags = flags;
    return f;
}

static proto_frame_t stop_frame(uint16_t seq, uint8_t reason)
{
    proto_frame_t f;
    memset(&f, 0, sizeof f);
    f.type = PROTO_TYPE_STOP;
    f.seq = seq;
    f.u.stop_reason = reason;
    return f;
}

static void rx(cmd_state_t *s, proto_frame_t f, uint32_t now)
{
    cmd_on_rx(s, PROTO_OK, &f, now);
}

static void test_boot_state(void)
{
    cmd_state_t s;
    proto_telemetry_t t;
    cmd_init(&s, 0, 1000);
    CHECK(cmd_watchdog_tripped(&s, 1000));
    CHECK_EQ(cmd_stop_kind(&s, 1000), CMD_STOP_HARD);
    CHECK_EQ(s.last_command_seq, 0xFFFF);
    cmd_fill_telemetry(&s, 1500, 0, &t);
    CHECK_EQ(t.faults, PROTO_FAULT_WATCHDOG_TRIPPED);
    CHECK_EQ(t.uptime_ms, 500);
    CHECK_EQ(t.last_command_seq, 0xFFFF);
}

static void test_watchdog_times(void)
{
    cmd_state_t s;
    cmd_init(&s, 0, 0);
    rx(&s, motion(7, 100.0f, 0), 1000);
    CHECK(!cmd_watchdog_tripped(&s, 1000));
    CHECK(!cmd_watchdog_tripped(&s, 1245));
    CHECK(cmd_watchdog_tripped(&s, 1246)); /* the loop budget before the 250 ms mark */
    CHECK_EQ(cmd_stop_kind(&s, 1246), CMD_STOP_HARD);
    CHECK(cmd_faults(&s, 1250) & PROTO_FAULT_WATCHDOG_TRIPPED);
    rx(&s, motion(8, 100.0f, 0), 1300); /* the next accepted command clears it */
    CHECK(!cmd_watchdog_tripped(&s, 1300));
    CHECK_EQ(cmd_stop_kind(&s, 1300), CMD_STOP_NONE);
    /* the 1 ms clock wraps after 49.7 days: the watchdog does not care */
    rx(&s, motion(9, 100.0f, 0), 0xFFFFFFF0u);
    CHECK(!cmd_watchdog_tripped(&s, 0x00000010u)); /* 32 ms later, across the wrap */
    CHECK(cmd_watchdog_tripped(&s, 0xFFFFFFF0u + CMD_WATCHDOG_TRIP_MS));
}

static void test_stop_does_not_rearm(void)
{
    cmd_state_t s;
    proto_frame_t f;
    cmd_init(&s, 0, 0);
    rx(&s, motion(1, 100.0f, 0), 0);
    rx(&s, stop_frame(2, PROTO_STOP_STREAM_STALE), 100);
    CHECK_EQ(cmd_stop_kind(&s, 100), CMD_STOP_HARD);
    CHECK(cmd_faults(&s, 100) & PROTO_FAULT_EMERGENCY_STOP);
    CHECK(cmd_watchdog_tripped(&s, 250)); /* STOP at 100 did not re-arm */
    CHECK_EQ(s.last_command_seq, 1);
    rx(&s, stop_frame(3, PROTO_STOP_EMERGENCY), 260);
    CHECK_EQ(cmd_stop_kind(&s, 260), CMD_STOP_HARD);
    rx(&s, motion(4, 100.0f, 0), 300); /* an accepted command ends the stop */
    CHECK_EQ(cmd_stop_kind(&s, 300), CMD_STOP_NONE);
    CHECK(!(cmd_faults(&s, 300) & PROTO_FAULT_EMERGENCY_STOP));
    /* a STOP with an unknown reason: counted as bad_value and obeyed as a hard stop */
    f = stop_frame(5, 9);
    cmd_on_rx(&s, PROTO_BAD_VALUE, &f, 310);
    CHECK_EQ(cmd_stop_kind(&s, 310), CMD_STOP_HARD);
    CHECK_EQ(s.counts[PROTO_BAD_VALUE], 1);
    CHECK_EQ(s.stops, 3);
    CHECK(cmd_faults(&s, 310) & PROTO_FAULT_RX_REJECTED);
}

static void test_emergency_flag(void)
{
    cmd_state_t s;
    cmd_init(&s, 0, 0);
    rx(&s, motion(1, 100.0f, PROTO_FLAG_EMERGENCY_STOP), 10);
    CHECK_EQ(cmd_stop_kind(&s, 10), CMD_STOP_HARD);
    CHECK(!cmd_watchdog_tripped(&s, 200)); /* the flag re-arms: the host is alive */
    CHECK_EQ(s.last_command_seq, 1);
    CHECK(s.setpoint.left_wheel_mm_s == 0.0f); /* set-points of that frame ignored */
    CHECK(cmd_watchdog_tripped(&s, 260));
    CHECK_EQ(cmd_stop_kind(&s, 260), CMD_STOP_HARD);
}

static void test_ordering_window(void)
{
    cmd_state_t s;
    cmd_init(&s, 0, 0);
    rx(&s, motion(40000, 10.0f, 0), 0); /* first after boot: any seq */
    CHECK_EQ(s.last_command_seq, 40000);
    rx(&s, motion(40000, 20.0f, 0), 10); /* duplicate */
    rx(&s, motion(40000 - 32, 20.0f, 0), 20); /* oldest still in the window */
    CHECK_EQ(s.counts[CMD_COUNT_STALE_SEQ], 2);
    CHECK(s.setpoint.left_wheel_mm_s == 10.0f);
    CHECK(cmd_watchdog_tripped(&s, 250)); /* drops did not re-arm */
    CHECK(cmd_faults(&s, 30) & PROTO_FAULT_RX_REJECTED);
    rx(&s, motion(40000 - 33, 30.0f, 0), 300); /* outside the window: accepted */
    CHECK_EQ(s.last_command_seq, 40000 - 33);
    rx(&s, motion(0, 40.0f, 0), 310); /* a restarted host */
    CHECK_EQ(s.last_command_seq, 0);
    rx(&s, motion(65535, 50.0f, 0), 320); /* one behind across the wrap: dropped */
    CHECK_EQ(s.last_command_seq, 0);
    rx(&s, motion(65535, 50.0f, PROTO_FLAG_EMERGENCY_STOP), 330); /* stale, but a stop */
    CHECK_EQ(cmd_stop_kind(&s, 330), CMD_STOP_HARD);
    CHECK_EQ(s.last_command_seq, 0);
    CHECK(!cmd_watchdog_tripped(&s, 310 + CMD_WATCHDOG_TRIP_MS - 1));
    CHECK(cmd_watchdog_tripped(&s, 310 + CMD_WATCHDOG_TRIP_MS));
}

static void test_latches_and_clear_faults(void)
{
    cmd_state_t s;
    proto_telemetry_t t;
    cmd_init(&s, PROTO_FAULT_WATCHDOG_RESET | PROTO_FAULT_WATCHDOG_TRIPPED, 0);
    CHECK_EQ(s.latched, PROTO_FAULT_WATCHDOG_RESET); /* only reset-cause bits at init */
    cmd_latch(&s, PROTO_FAULT_ARM_DRIVER | PROTO_FAULT_TOF_FAILED);
    rx(&s, motion(1, 0.0f, 0), 10);
    cmd_fill_telemetry(&s, 20, PROTO_FAULT_TOF_FAILED, &t);
    CHECK_EQ(t.faults,
             PROTO_FAULT_WATCHDOG_RESET | PROTO_FAULT_ARM_DRIVER | PROTO_FAULT_TOF_FAILED);
    rx(&s, motion(2, 0.0f, PROTO_FLAG_CLEAR_FAULTS), 30);
    CHECK_EQ(s.latched, 0);
    CHECK(s.clear_faults);
}

static void test_rx_rejected_interval(void)
{
    cmd_state_t s;
    proto_telemetry_t t;
    proto_frame_t f;
    memset(&f, 0, sizeof f);
    cmd_init(&s, 0, 0);
    cmd_on_rx(&s, PROTO_BAD_CRC, &f, 5);
    cmd_on_rx(&s, PROTO_RX_NONE, &f, 5); /* not a result: ignored */
    cmd_fill_telemetry(&s, 10, 0, &t);
    CHECK(t.faults & PROTO_FAULT_RX_REJECTED);
    cmd_fill_telemetry(&s, 30, 0, &t);
    CHECK(!(t.faults & PROTO_FAULT_RX_REJECTED));
    CHECK_EQ(s.counts[PROTO_BAD_CRC], 1);
    CHECK_EQ(s.rejected, 1);
}

static void test_telemetry_schedule(void)
{
    cmd_state_t s;
    uint32_t t, sent = 0, last = 0;
    cmd_init(&s, 0, 100);
    for (t = 100; t < 100 + 1000; t++) /* a loop pass every ms: exactly 50 in one second */
        if (cmd_telemetry_due(&s, t)) {
            CHECK((t - 100) % CMD_TELEMETRY_PERIOD_MS == 0);
            sent++;
        }
    CHECK_EQ(sent, 50);
    cmd_init(&s, 0, 0); /* a late caller skips missed slots: never a burst */
    CHECK(cmd_telemetry_due(&s, 0));
    CHECK(cmd_telemetry_due(&s, 75));
    CHECK(!cmd_telemetry_due(&s, 79));
    CHECK(cmd_telemetry_due(&s, 80));
    for (t = 81, sent = 0; t < 2000; t += 7)
        if (cmd_telemetry_due(&s, t)) {
            if (sent)
                CHECK(t - last >= 14 && t - last <= 26);
            last = t;
            sent++;
        }
    CHECK(sent >= 90);
}

static void test_reset_cause(void)
{
    CHECK_EQ(cmd_reset_cause(CMD_MCUSR_WDRF, 0, 1), PROTO_FAULT_WATCHDOG_RESET);
    CHECK_EQ(cmd_reset_cause(0, 1, 1), PROTO_FAULT_WATCHDOG_RESET); /* behind the bootloader */
    CHECK_EQ(cmd_reset_cause(CMD_MCUSR_BORF, 0, 1), PROTO_FAULT_BROWN_OUT_RESET);
    CHECK_EQ(cmd_reset_cause(CMD_MCUSR_PORF | CMD_MCUSR_BORF, 0, 0), PROTO_FAULT_POWER_ON_RESET);
    CHECK_EQ(cmd_reset_cause(CMD_MCUSR_EXTRF, 0, 1), 0);
    CHECK_EQ(cmd_reset_cause(0, 0, 1), 0); /* warm: an external reset behind the bootloader */
    CHECK_EQ(cmd_reset_cause(0, 0, 0), PROTO_FAULT_POWER_ON_RESET); /* RAM lost */
}

void test_command(void)
{
    test_boot_state();
    test_watchdog_times();
    test_stop_does_not_rearm();
    test_emergency_flag();
    test_ordering_window();
    test_latches_and_clear_faults();
    test_rx_rejected_interval();
    test_telemetry_schedule();
    test_reset_cause();
}
