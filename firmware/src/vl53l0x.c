/* vl53l0x.c - see vl53l0x.h. Written from ST's datasheet (DocID029104) and API user manual
 * (UM2039) facts; a reduced bring-up: no reference SPAD / VHV / phase calibration and no
 * tuning table (docs/firmware.md says what that costs). */
#include "vl53l0x.h"

#include <avr/io.h>

#include "control.h"
#include "twi.h"

#define REG_SYSRANGE_START 0x00
#define REG_INTERRUPT_CONFIG 0x0A
#define REG_INTERRUPT_CLEAR 0x0B
#define REG_RESULT_INTERRUPT 0x13
#define REG_RESULT_RANGE_STATUS 0x14
#define REG_RESULT_RANGE_MM 0x1E
#define REG_I2C_MODE 0x88
#define REG_PAD_EXTSUP_HV 0x89
#define REG_SLAVE_ADDRESS 0x8A
#define REG_MODEL_ID 0xC0
#define MODEL_ID 0xEE

static tof_readings_t rd;
static uint32_t last_poll[BOARD_TOF_COUNT], last_sample[BOARD_TOF_COUNT];
static uint8_t pending_status[BOARD_TOF_COUNT];

/* poller */
#define STEP_IDLE 0
#define STEP_INT 1
#define STEP_STATUS 2
#define STEP_RANGE 3
#define STEP_CLEAR 4
static uint8_t step, cur;
static uint32_t t_start;
static uint8_t wbuf[2], rbuf[2];

static void count_error(void)
{
    if (rd.errors != 0xFFFF)
        rd.errors++;
}

/* One transaction, waiting with a timeout (boot only). */
static uint8_t xfer_wait(uint8_t addr, uint8_t wn, uint8_t rn, uint32_t (*now_ms)(void),
                         void (*tick)(void))
{
    uint32_t t0 = now_ms();
    uint8_t st;
    if (!twi_start(addr, wbuf, wn, rbuf, rn))
        twi_abort();
    else
        while ((st = twi_status()) == TWI_BUSY) {
            tick();
            if (now_ms() - t0 > TOF_TRANSACTION_TIMEOUT_MS)
                break;
        }
    st = twi_status();
    twi_abort(); /* back to idle whatever happened */
    if (st != TWI_DONE)
        count_error();
    return st == TWI_DONE;
}

static uint8_t write_reg(uint8_t addr, uint8_t reg, uint8_t v, uint32_t (*now_ms)(void),
                         void (*tick)(void))
{
    wbuf[0] = reg;
    wbuf[1] = v;
    return xfer_wait(addr, 2, 0, now_ms, tick);
}

static uint8_t read_reg(uint8_t addr, uint8_t reg, uint8_t *v, uint32_t (*now_ms)(void),
                        void (*tick)(void))
{
    wbuf[0] = reg;
    if (!xfer_wait(addr, 1, 1, now_ms, tick))
        return 0;
    *v = rbuf[0];
    return 1;
}

static void wait_ms(uint8_t ms, uint32_t (*now_ms)(void), void (*tick)(void))
{
    uint32_t t0 = now_ms();
    while (now_ms() - t0 < ms)
        tick();
}

static uint8_t bring_up(uint8_t i, uint32_t (*now_ms)(void), void (*tick)(void))
{
    uint8_t v, a = (uint8_t)BOARD_TOF_ADDR(i);
    if (!read_reg(BOARD_TOF_DEFAULT_ADDR, REG_MODEL_ID, &v, now_ms, tick) || v != MODEL_ID)
        return 0;
    if (!write_reg(BOARD_TOF_DEFAULT_ADDR, REG_SLAVE_ADDRESS, a & 0x7F, now_ms, tick))
        return 0;
    /* from here on the sensor answers at its own address */
    if (!read_reg(a, REG_MODEL_ID, &v, now_ms, tick) || v != MODEL_ID)
        return 0;
    if (!write_reg(a, REG_I2C_MODE, 0x00, now_ms, tick))
        return 0;
    if (!read_reg(a, REG_PAD_EXTSUP_HV, &v, now_ms, tick) ||
        !write_reg(a, REG_PAD_EXTSUP_HV, (uint8_t)(v | 0x01), now_ms, tick))
        return 0;
    return write_reg(a, REG_INTERRUPT_CONFIG, 0x04, now_ms, tick) &&
           write_reg(a, REG_INTERRUPT_CLEAR, 0x01, now_ms, tick) &&
           write_reg(a, REG_SYSRANGE_START, 0x02, now_ms, tick);
}

uint8_t tof_boot(uint32_t (*now_ms)(void), void (*tick)(void))
{
    uint8_t i;
    uint32_t now;
    /* every sensor into reset (XSHUT driven low), then release them one at a time: each
     * boots at 0x29 alone on the bus and gets its own address */
    BOARD_XSHUT_PORT &= (uint8_t)~BOARD_XSHUT_MASK;
    BOARD_XSHUT_DDR |= BOARD_XSHUT_MASK;
    wait_ms(10, now_ms, tick);
    rd.initialised = 0;
    for (i = 0; i < BOARD_TOF_COUNT; i++) {
        rd.range_mm[i] = TOF_RANGE_TIMEOUT;
        rd.status[i] = TOF_STATUS_HW_FAIL;
        /* release: an input, so the breakout's pull-up raises XSHUT to its own VDD */
        BOARD_XSHUT_DDR &= (uint8_t)~_BV(BOARD_XSHUT_PIN(i));
        wait_ms(3, now_ms, tick); /* boot time: datasheet tBOOT 1.2 ms max */
        if (bring_up(i, now_ms, tick))
            rd.initialised |= (uint8_t)_BV(i);
        else /* back into reset: a sensor left at 0x29 would answer for the next one */
            BOARD_XSHUT_DDR |= _BV(BOARD_XSHUT_PIN(i));
    }
    now = now_ms();
    for (i = 0; i < BOARD_TOF_COUNT; i++)
        last_poll[i] = last_sample[i] = now;
    rd.stale = 0;
    step = STEP_IDLE;
    cur = 0;
    return rd.initialised;
}

static void begin(uint8_t reg, uint8_t wn, uint8_t rn, uint8_t next, uint32_t now)
{
    wbuf[0] = reg;
    wbuf[1] = 0x01;
    if (twi_start((uint8_t)BOARD_TOF_ADDR(cur), wbuf, wn, rbuf, rn)) {
        step = next;
        t_start = now;
    } else {
        twi_abort();
        step = STEP_IDLE;
    }
}

static void check_stale(uint32_t now)
{
    uint8_t i;
    for (i = 0; i < BOARD_TOF_COUNT; i++)
        if ((rd.initialised & _BV(i)) && now - last_sample[i] > TOF_SAMPLE_TIMEOUT_MS) {
            rd.stale |= (uint8_t)_BV(i);
            rd.range_mm[i] = TOF_RANGE_TIMEOUT;
            rd.status[i] = TOF_STATUS_HW_FAIL;
        }
}

static void start_next(uint32_t now)
{
    uint8_t k, i;
    for (k = 1; k <= BOARD_TOF_COUNT; k++) { /* round robin, starting after the last one */
        i = (uint8_t)((cur + k) % BOARD_TOF_COUNT);
        if ((rd.initialised & _BV(i)) && now - last_poll[i] >= TOF_POLL_PERIOD_MS) {
            cur = i;
            last_poll[i] = now;
            begin(REG_RESULT_INTERRUPT, 1, 1, STEP_INT, now);
            return;
        }
    }
}

void tof_poll(uint32_t now)
{
    uint8_t st;
    check_stale(now);
    if (step == STEP_IDLE) {
        start_next(now);
        return;
    }
    st = twi_status();
    if (st == TWI_BUSY) {
        if (now - t_start > TOF_TRANSACTION_TIMEOUT_MS) {
            twi_abort();
            count_error();
            step = STEP_IDLE;
        }
        return;
    }
    twi_abort(); /* DONE or ERROR: back to idle */
    if (st != TWI_DONE) {
        count_error();
        step = STEP_IDLE;
        return;
    }
    switch (step) {
    case STEP_INT:
        if (rbuf[0] & 0x07)
            begin(REG_RESULT_RANGE_STATUS, 1, 1, STEP_STATUS, now);
        else
            step = STEP_IDLE;
        break;
    case STEP_STATUS:
        pending_status[cur] = rbuf[0];
        begin(REG_RESULT_RANGE_MM, 1, 2, STEP_RANGE, now);
        break;
    case STEP_RANGE:
        rd.range_mm[cur] = (uint16_t)((uint16_t)rbuf[0] << 8 | rbuf[1]); /* big-endian */
        rd.status[cur] = ctl_tof_status(pending_status[cur]);
        last_sample[cur] = now;
        rd.stale &= (uint8_t)~_BV(cur);
        rd.samples++;
        begin(REG_INTERRUPT_CLEAR, 2, 0, STEP_CLEAR, now);
        break;
    default: /* STEP_CLEAR done */
        step = STEP_IDLE;
        break;
    }
}

const tof_readings_t *tof_readings(void)
{
    return &rd;
}
