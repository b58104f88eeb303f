/* test_control.c - unit conversions, axis plans and status mappings. */
#include <math.h>
#include <string.h>

#include "control.h"
#include "mechanics.h"
#include "test.h"

static int near(float a, float b, float tol)
{
    return fabsf(a - b) <= tol;
}

static void test_conversions(void)
{
    /* datasheet factors: SPD 2^28 * 250 ns, ACC 2^40 * (250 ns)^2, MAX_SPEED 2^18 * 250 ns */
    CHECK(near(L6470_SPD_PER_STEP_S, 268435456.0f * 250e-9f, 1e-4f));
    CHECK(near(L6470_ACC_PER_STEP_S2, 1099511627776.0f * 62.5e-15f, 1e-6f));
    CHECK(near(L6470_MAX_SPEED_PER_STEP_S, 262144.0f * 250e-9f, 1e-6f));
    CHECK(near(MECH_WHEEL_STEPS_PER_MM, 1000.0f / (3.14159265f * 150.0f), 1e-4f));
    CHECK(near(MECH_LIFT_STEPS_PER_MM, 25.0f, 0.0f));
    CHECK(near(MECH_ARM_STEPS_PER_MM, 50.0f, 0.0f));
    CHECK(near(MECH_OUTRIGGER_STEPS_PER_MM, 100.0f, 0.0f));
    /* 1000 step/s = SPD 67109 */
    CHECK_EQ(mech_spd_from_mm_s(1000.0f / MECH_LIFT_STEPS_PER_MM, MECH_LIFT_STEPS_PER_MM), 67109);
    CHECK_EQ(mech_spd_from_mm_s(-40.0f, MECH_LIFT_STEPS_PER_MM), 67109); /* magnitude only */
    CHECK_EQ(mech_spd_from_mm_s(1e9f, 1.0f), 0xFFFFF);                  /* 20-bit clamp */
    CHECK_EQ(mech_spd_from_mm_s(0.0f, 1.0f), 0);
    CHECK(near(mech_mm_s_from_spd(67109, MECH_LIFT_STEPS_PER_MM), 40.0f, 0.001f));
    CHECK(near(mech_mm_s_from_spd(mech_spd_from_mm_s(250.0f, MECH_WHEEL_STEPS_PER_MM),
                                  MECH_WHEEL_STEPS_PER_MM),
               250.0f, 0.01f));
    CHECK_EQ(mech_acc_reg(1000.0f / MECH_LIFT_STEPS_PER_MM, MECH_LIFT_STEPS_PER_MM), 69);
    CHECK_EQ(mech_acc_reg(0.0f, 1.0f), 1);
    CHECK_EQ(mech_acc_reg(1e9f, 1.0f), 0xFFE);
    CHECK_EQ(mech_max_speed_reg(1000.0f, 1.0f), 66); /* 65.536 rounded up */
    CHECK_EQ(mech_max_speed_reg(1e9f, 1.0f), 0x3FF);
    CHECK_EQ(mech_abs_pos_sign_extend(0x3FFFFF), -1);
    CHECK_EQ(mech_abs_pos_sign_extend(0x200000), -2097152);
    CHECK_EQ(mech_abs_pos_sign_extend(0x1FFFFF), 2097151);
    CHECK(near(mech_mm_from_abs_pos(128u * 25u * 10u, MECH_LIFT_STEPS_PER_MM), 10.0f, 1e-5f));
    CHECK(near(mech_clamp(5000.0f, 1000.0f), 1000.0f, 0.0f));
    CHECK(near(mech_clamp(-5000.0f, 1000.0f), -1000.0f, 0.0f));
    CHECK(near(mech_clamp(NAN, 1000.0f), 0.0f, 0.0f));
    /* every limit fits the L6470: under the 15610 step/s MAX_SPEED ceiling */
    CHECK(MECH_WHEEL_MAX_MM_S * MECH_WHEEL_STEPS_PER_MM * MECH_MAX_SPEED_MARGIN < 15610.0f);
    CHECK(mech_max_speed_reg(MECH_WHEEL_MAX_MM_S * MECH_MAX_SPEED_MARGIN, MECH_WHEEL_STEPS_PER_MM) <
          0x3FF);
}

static cmd_state_t commanded(float left, float right, float lift, float arm, uint8_t outrigger)
{
    cmd_state_t s;
    proto_frame_t f;
    memset(&f, 0, sizeof f);
    f.type = PROTO_TYPE_MOTION;
    f.seq = 1;
    f.u.motion.left_wheel_mm_s = left;
    f.u.motion.right_wheel_mm_s = right;
    f.u.motion.lift_mm_s = lift;
    f.u.motion.arm_mm_s = arm;
    f.u.motion.outrigger = outrigger;
    cmd_init(&s, 0, 0);
    cmd_on_rx(&s, PROTO_OK, &f, 0);
    return s;
}

static void test_plans(void)
{
    ctl_state_t c;
    ctl_inputs_t in = {100.0f, 50.0f, 0, 0};
    cmd_state_t s = commanded(250.0f, -5000.0f, 10.0f, 0.0f, PROTO_OUTRIGGER_HOLD);
    uint8_t i;
    ctl_init(&c);
    CHECK_EQ(ctl_plan(&c, &s, &in, 10), 0);
    CHECK_EQ(c.want[BOARD_MOTOR_LEFT_WHEEL].kind, CTL_RUN);
    CHECK_EQ(c.want[BOARD_MOTOR_LEFT_WHEEL].dir, 1);
    CHECK_EQ(c.want[BOARD_MOTOR_LEFT_WHEEL].spd,
             mech_spd_from_mm_s(250.0f, MECH_WHEEL_STEPS_PER_MM));
    CHECK_EQ(c.want[BOARD_MOTOR_RIGHT_WHEEL].dir, 0); /* clamped to the mechanical limit */
    CHECK_EQ(c.want[BOARD_MOTOR_RIGHT_WHEEL].spd,
             mech_spd_from_mm_s(MECH_WHEEL_MAX_MM_S, MECH_WHEEL_STEPS_PER_MM));
    CHECK_EQ(c.want[BOARD_MOTOR_ARM].kind, CTL_SOFT_STOP); /* set-point 0 */
    CHECK_EQ(c.want[BOARD_MOTOR_OUTRIGGER].kind, CTL_SOFT_STOP);
    for (i = 0; i < BOARD_MOTOR_COUNT; i++)
        CHECK(ctl_needs_send(&c, i)); /* nothing sent yet */
    for (i = 0; i < BOARD_MOTOR_COUNT; i++)
        ctl_mark_sent(&c, i);
    ctl_plan(&c, &s, &in, 20);
    for (i = 0; i < BOARD_MOTOR_COUNT; i++)
        CHECK(!ctl_needs_send(&c, i)); /* same plan: no SPI traffic */
    /* watchdog at 246 ms (the 250 ms mark less the loop budget): HardStop everywhere */
    ctl_plan(&c, &s, &in, 246);
    for (i = 0; i < BOARD_MOTOR_COUNT; i++)
        CHECK_EQ(c.want[i].kind, CTL_HARD_STOP);
    CHECK(ctl_needs_send(&c, BOARD_MOTOR_LEFT_WHEEL));
    /* a latched wheel fault puts both wheels in HiZ even while commanded */
    s = commanded(250.0f, 250.0f, 0.0f, 0.0f, 0);
    cmd_latch(&s, ctl_driver_fault(BOARD_MOTOR_RIGHT_WHEEL,
                                   L6470_STATUS_FAULTS_N & ~L6470_STATUS_OCD));
    ctl_plan(&c, &s, &in, 10);
    CHECK_EQ(c.want[BOARD_MOTOR_LEFT_WHEEL].kind, CTL_HIZ);
    CHECK_EQ(c.want[BOARD_MOTOR_RIGHT_WHEEL].kind, CTL_HIZ);
    CHECK_EQ(c.want[BOARD_MOTOR_LIFT].kind, CTL_SOFT_STOP);
}

static void test_limits_and_outriggers(void)
{
    ctl_state_t c;
    ctl_inputs_t in = {0.0f, CTL_ARM_TRAVEL_MM, 1, 0};
    cmd_state_t s = commanded(0.0f, 0.0f, -10.0f, 10.0f, PROTO_OUTRIGGER_DEPLOY);
    uint32_t t;
    ctl_init(&c);
    ctl_plan(&c, &s, &in, 10);
    CHECK_EQ(c.want[BOARD_MOTOR_LIFT].kind, CTL_SOFT_STOP); /* at the bottom, going down */
    CHECK_EQ(c.want[BOARD_MOTOR_ARM].kind, CTL_SOFT_STOP);  /* at full extension */
    CHECK_EQ(c.limit_bits, PROTO_FAULT_LIMIT_REACHED);
    CHECK_EQ(c.want[BOARD_MOTOR_OUTRIGGER].kind, CTL_RUN);
    CHECK_EQ(c.want[BOARD_MOTOR_OUTRIGGER].dir, 1);
    CHECK_EQ(ctl_outrigger_state(&c, &in), PROTO_OUTRIGGER_STATE_RETRACTED);
    in.sw_retracted = 0;
    CHECK_EQ(ctl_outrigger_state(&c, &in), PROTO_OUTRIGGER_STATE_MOVING);
    in.sw_deployed = 1; /* reaches the end switch: HardStop there */
    s.last_command_ms = 3000;
    ctl_plan(&c, &s, &in, 3000);
    CHECK_EQ(c.want[BOARD_MOTOR_OUTRIGGER].kind, CTL_HARD_STOP);
    CHECK_EQ(ctl_outrigger_state(&c, &in), PROTO_OUTRIGGER_STATE_DEPLOYED);
    in.sw_retracted = 1;
    CHECK_EQ(ctl_outrigger_state(&c, &in), PROTO_OUTRIGGER_STATE_UNKNOWN); /* both closed */
    /* a run that never reaches its switch latches OUTRIGGER_DRIVER */
    in.sw_retracted = in.sw_deployed = 0;
    in.lift_mm = 10.0f;
    ctl_init(&c);
    for (t = 0; t < CTL_OUTRIGGER_TIMEOUT_MS; t += 10) {
        s.last_command_ms = t; /* commands keep arriving */
        CHECK_EQ(ctl_plan(&c, &s, &in, t), 0);
    }
    s.last_command_ms = t;
    CHECK_EQ(ctl_plan(&c, &s, &in, t), PROTO_FAULT_OUTRIGGER_DRIVER);
    CHECK_EQ(c.want[BOARD_MOTOR_OUTRIGGER].kind, CTL_HIZ);
    CHECK_EQ(CTL_OUTRIGGER_TIMEOUT_MS, 6000);
}

static void test_status_maps(void)
{
    uint16_t healthy = L6470_STATUS_FAULTS_N | L6470_STATUS_DIR;
    CHECK_EQ(ctl_driver_fault(BOARD_MOTOR_LIFT, healthy), 0);
    CHECK_EQ(ctl_driver_fault(BOARD_MOTOR_LIFT, healthy & ~L6470_STATUS_UVLO),
             PROTO_FAULT_LIFT_DRIVER);
    CHECK_EQ(ctl_driver_fault(BOARD_MOTOR_ARM, healthy & ~L6470_STATUS_TH_SD),
             PROTO_FAULT_ARM_DRIVER);
    CHECK_EQ(ctl_driver_fault(BOARD_MOTOR_OUTRIGGER, healthy & ~L6470_STATUS_STEP_LOSS_B),
             PROTO_FAULT_OUTRIGGER_DRIVER);
    CHECK_EQ(ctl_driver_fault(BOARD_MOTOR_LEFT_WHEEL, 0), PROTO_FAULT_WHEEL_DRIVER);
    CHECK_EQ(ctl_driver_fault(BOARD_MOTOR_LEFT_WHEEL, healthy & ~L6470_STATUS_TH_WRN), 0);
    CHECK(near(ctl_measured_mm_s(67109, L6470_STATUS_DIR, MECH_LIFT_STEPS_PER_MM), 40.0f, 0.01f));
    CHECK(near(ctl_measured_mm_s(67109, 0, MECH_LIFT_STEPS_PER_MM), -40.0f, 0.01f));
    CHECK_EQ(ctl_tof_status(11 << 3), 0);
    CHECK_EQ(ctl_tof_status((11 << 3) | 0x01), 0); /* low bits are not the status */
    CHECK_EQ(ctl_tof_status(4 << 3), 2);
    CHECK_EQ(ctl_tof_status(6 << 3), 4);
    CHECK_EQ(ctl_tof_status(8 << 3), 3);
    CHECK_EQ(ctl_tof_status(1 << 3), 5);
    CHECK_EQ(ctl_tof_status(0), 255);
}

void test_control(void)
{
    test_conversions();
    test_plans();
    test_limits_and_outriggers();
    test_status_maps();
}
