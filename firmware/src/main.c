/* main.c - the lfr follower: boot, then one non-blocking loop.
 *
 * Boot: reset cause, watchdog off; clock, UART, SPI, TWI; every L6470 reset and configured;
 * the VL53L0X addressed and ranging; READY (seq 0). Loop, every pass: kick the hardware
 * watchdog, drain the UART into the receiver, poll the ToF bus one step, every 20 ms poll the
 * drivers and send TELEMETRY, plan every axis (watchdog included) and send what changed.
 * Behaviour: docs/protocol.md (section 5) and docs/firmware.md.
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/delay.h>

#include "board.h"
#include "clock.h"
#include "command.h"
#include "control.h"
#include "l6470.h"
#include "mechanics.h"
#include "protocol.h"
#include "spi.h"
#include "twi.h"
#include "uart.h"
#include "vl53l0x.h"
#include "wdt.h"

static cmd_state_t cmd;
static ctl_state_t ctl;
static proto_rx_t rx;
static uint16_t tx_seq;
static uint16_t driver_status[BOARD_MOTOR_COUNT];
static uint32_t wheel_speed[2];
static uint32_t lift_pos, arm_pos;
static uint16_t tx_encode_errors;

typedef struct {
    float steps_per_mm, max_mm_s, acc_mm_s2, dec_mm_s2;
} axis_t;

static const axis_t axes[BOARD_MOTOR_COUNT] = {
    {MECH_WHEEL_STEPS_PER_MM, MECH_WHEEL_MAX_MM_S, MECH_WHEEL_ACC_MM_S2, MECH_WHEEL_DEC_MM_S2},
    {MECH_WHEEL_STEPS_PER_MM, MECH_WHEEL_MAX_MM_S, MECH_WHEEL_ACC_MM_S2, MECH_WHEEL_DEC_MM_S2},
    {MECH_LIFT_STEPS_PER_MM, MECH_LIFT_MAX_MM_S, MECH_LIFT_ACC_MM_S2, MECH_LIFT_DEC_MM_S2},
    {MECH_ARM_STEPS_PER_MM, MECH_ARM_MAX_MM_S, MECH_ARM_ACC_MM_S2, MECH_ARM_DEC_MM_S2},
    {MECH_OUTRIGGER_STEPS_PER_MM, MECH_OUTRIGGER_MM_S, MECH_OUTRIGGER_ACC_MM_S2,
     MECH_OUTRIGGER_DEC_MM_S2},
};

/* ACC, DEC and MAX_SPEED (writable only while the motor is stopped). */
static void configure_driver(uint8_t m)
{
    const axis_t *a = &axes[m];
    l6470_set_param(m, L6470_REG_ACC, mech_acc_reg(a->acc_mm_s2, a->steps_per_mm), 2);
    l6470_set_param(m, L6470_REG_DEC, mech_acc_reg(a->dec_mm_s2, a->steps_per_mm), 2);
    l6470_set_param(m, L6470_REG_MAX_SPEED,
                    mech_max_speed_reg(a->max_mm_s * MECH_MAX_SPEED_MARGIN, a->steps_per_mm), 2);
}

static void drivers_boot(void)
{
    uint8_t m;
    for (m = 0; m < BOARD_MOTOR_COUNT; m++)
        l6470_cmd(m, L6470_CMD_RESET_DEVICE); /* bridges in HiZ, registers at their defaults */
    _delay_ms(1);
    for (m = 0; m < BOARD_MOTOR_COUNT; m++) {
        (void)l6470_get_status(m); /* clears the UVLO flag every driver latches at power-up */
        configure_driver(m);
        driver_status[m] = l6470_get_status(m);
    }
}

/* GetStatus on every driver (clears its latched flags), SPEED of the wheels, ABS_POS of the
 * lift and arm; a fault flag latches the axis's fault bit (the plan then puts it in HiZ). */
static void drivers_poll(void)
{
    uint8_t m;
    for (m = 0; m < BOARD_MOTOR_COUNT; m++) {
        driver_status[m] = l6470_get_status(m);
        cmd_latch(&cmd, ctl_driver_fault(m, driver_status[m]));
    }
    wheel_speed[0] = l6470_get_param(BOARD_MOTOR_LEFT_WHEEL, L6470_REG_SPEED, 3);
    wheel_speed[1] = l6470_get_param(BOARD_MOTOR_RIGHT_WHEEL, L6470_REG_SPEED, 3);
    lift_pos = l6470_get_param(BOARD_MOTOR_LIFT, L6470_REG_ABS_POS, 3);
    arm_pos = l6470_get_param(BOARD_MOTOR_ARM, L6470_REG_ABS_POS, 3);
}

static void send_action(uint8_t m)
{
    const ctl_action_t *a = &ctl.want[m];
    switch (a->kind) {
    case CTL_RUN:
        l6470_run(m, a->dir, a->spd);
        break;
    case CTL_SOFT_STOP:
        l6470_cmd(m, L6470_CMD_SOFT_STOP);
        break;
    case CTL_HARD_STOP:
        l6470_cmd(m, L6470_CMD_HARD_STOP);
        break;
    default:
        l6470_cmd(m, L6470_CMD_HARD_HIZ);
        break;
    }
    ctl_mark_sent(&ctl, m);
}

static void read_inputs(ctl_inputs_t *in)
{
    uint8_t pins = BOARD_SW_PIN;
    in->sw_retracted = !(pins & _BV(BOARD_SW_RETRACTED_PIN)); /* active low */
    in->sw_deployed = !(pins & _BV(BOARD_SW_DEPLOYED_PIN));
    in->lift_mm = mech_mm_from_abs_pos(lift_pos, MECH_LIFT_STEPS_PER_MM);
    in->arm_mm = mech_mm_from_abs_pos(arm_pos, MECH_ARM_STEPS_PER_MM);
}

static void send_frame(proto_frame_t *f)
{
    uint8_t wire[PROTO_MAX_WIRE];
    uint8_t n;
    f->seq = tx_seq;
    n = proto_encode(f, wire);
    if (n == 0) {
        tx_encode_errors++; /* a field out of range: never sent half-valid */
        return;
    }
    tx_seq++;
    uart_write(wire, n); /* drops and counts when the ring is full, never waits */
}

static void send_telemetry(uint32_t now, const ctl_inputs_t *in)
{
    proto_frame_t f;
    proto_telemetry_t *t = &f.u.telemetry;
    const tof_readings_t *r = tof_readings();
    uint16_t hw = ctl.limit_bits;
    uint8_t i;
    f.type = PROTO_TYPE_TELEMETRY;
    for (i = 0; i < BOARD_TOF_COUNT; i++) {
        t->ranges_mm[i] = r->range_mm[i];
        t->range_status[i] = r->status[i];
    }
    if (r->initialised != (1u << BOARD_TOF_COUNT) - 1 || r->stale)
        hw |= PROTO_FAULT_TOF_FAILED;
    t->left_wheel_mm_s = ctl_measured_mm_s(wheel_speed[0], driver_status[BOARD_MOTOR_LEFT_WHEEL],
                                           MECH_WHEEL_STEPS_PER_MM);
    t->right_wheel_mm_s = ctl_measured_mm_s(
        wheel_speed[1], driver_status[BOARD_MOTOR_RIGHT_WHEEL], MECH_WHEEL_STEPS_PER_MM);
    t->lift_position_mm = in->lift_mm;
    t->arm_position_mm = in->arm_mm;
    t->outrigger = ctl_outrigger_state(&ctl, in);
    cmd_fill_telemetry(&cmd, now, hw, t);
    send_frame(&f);
}

static void drain_uart(uint32_t now)
{
    uint8_t b, n = UART_RX_SIZE, res;
    proto_frame_t f;
    while (n-- && uart_read(&b)) { /* bounded: at most one ring's worth per pass */
        res = proto_rx_byte(&rx, b, PROTO_DIR_TO_FOLLOWER, &f);
        if (res != PROTO_RX_NONE)
            cmd_on_rx(&cmd, res, &f, now);
    }
}

static void on_clear_faults(void)
{
    uint8_t m;
    cmd.clear_faults = 0;
    for (m = 0; m < BOARD_MOTOR_COUNT; m++)
        if ((ctl.sent_valid & (1u << m)) && ctl.sent[m].kind == CTL_HIZ) {
            (void)l6470_get_status(m); /* clear its flags; a driver that browned out lost */
            configure_driver(m);       /* its registers: write them again while stopped */
        }
}

int main(void)
{
    uint16_t reset_cause = wdt_boot(); /* first: MCUSR read and cleared, watchdog off */
    static const uint8_t flush = 0x00;
    proto_frame_t ready;
    ctl_inputs_t in;
    uint8_t m, due;
    uint32_t now;

    BOARD_SW_DDR &= (uint8_t) ~(_BV(BOARD_SW_RETRACTED_PIN) | _BV(BOARD_SW_DEPLOYED_PIN));
    BOARD_SW_PORT |= _BV(BOARD_SW_RETRACTED_PIN) | _BV(BOARD_SW_DEPLOYED_PIN); /* pull-ups */
    clock_init();
    uart_init();
    spi_init();
    l6470_init_pins();
    twi_init();
    proto_rx_init(&rx);
    ctl_init(&ctl);
    sei();
    cmd_init(&cmd, reset_cause, clock_ms());
    wdt_start();
    drivers_boot();
    wdt_kick();
    tof_boot(clock_ms, wdt_kick); /* bounded; TOF_FAILED reports a sensor that did not come up */

    ready.type = PROTO_TYPE_READY;
    ready.u.ready_version = PROTO_VERSION;
    uart_write(&flush, 1); /* a lone delimiter ends whatever a reset cut off mid-frame */
    send_frame(&ready);    /* seq 0, every boot, before the first TELEMETRY */

    for (;;) {
        wdt_kick();
        now = clock_ms();
        drain_uart(now);
        if (cmd.clear_faults)
            on_clear_faults();
        tof_poll(now);
        due = cmd_telemetry_due(&cmd, now);
        if (due)
            drivers_poll(); /* each driver every 20 ms */
        read_inputs(&in);
        cmd_latch(&cmd, ctl_plan(&ctl, &cmd, &in, now));
        for (m = 0; m < BOARD_MOTOR_COUNT; m++)
            if (ctl_needs_send(&ctl, m))
                send_action(m);
        if (due)
            send_telemetry(now, &in);
    }
}
