/* lfr_simavr.c - run the follower's ELF, unmodified, on simavr with its board around it.
 *
 * The ATmega2560 core, USART0, SPI, TWI and watchdog come from libsimavr; this program adds
 * what sits on the board (pin map: firmware/src/board.h):
 *   - the host link: USART0 bytes to and from a control channel, with XON/XOFF flow control;
 *   - five L6470 stepper drivers on SPI, one active-low CS each on port L (PL0..PL4);
 *   - four VL53L0X ToF sensors on TWI, XSHUT on port A (PA0..PA3), booting at 0x29;
 *   - the outrigger end switches on PK0 (retracted) and PK1 (deployed), active low.
 * Simulated time runs in 100 us chunks, paced to the wall clock times a speed factor (0: as
 * fast as possible). The control protocol (stdin/stdout, documented in docs/firmware.md
 * "Running under simavr") is binary records: type u8, length u16 LE, payload.
 *
 * Usage: lfr-simavr [--speed F] [--report-us N] [--mcu NAME] [--freq HZ] FIRMWARE.elf
 * stdout carries only the protocol: simavr's own logging goes to stderr.
 */
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <poll.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include <avr_ioport.h>
#include <avr_spi.h>
#include <avr_twi.h>
#include <avr_uart.h>
#include <sim_avr.h>
#include <sim_elf.h>
#include <sim_irq.h>
#include <sim_time.h>

#define PROTOCOL_VERSION 1
#define N_DRIVERS 5
#define N_TOF 4
#define CHUNK_US 100
#define HOST_QUEUE_CAP 65536  /* bytes waiting for the UART: like the USB bridge's buffers */
#define HOST_QUEUE_READ 8192  /* read more from the control channel only below this */
#define TX_CAP 65536

/* ATmega2560 data-space addresses (datasheet register summary). */
#define REG_DDRA 0x21
#define REG_PORTA 0x22
#define REG_PINK 0x106
#define REG_DDRL 0x10A
#define REG_PORTL 0x10B
#define REG_UCSR0B 0xC1
#define RXEN0_BIT 4

/* ---- control protocol ------------------------------------------------------------------- */
enum {
    /* Python -> harness */
    IN_UART = 'U',    /* bytes for the MCU's RX */
    IN_RANGES = 'R',  /* 4 x (u16 range mm, u8 device range status) */
    IN_SWITCH = 'K',  /* u8: bit0 retracted switch closed, bit1 deployed switch closed */
    IN_RESET = 'X',   /* reset the MCU (a port open pulses DTR); optional u32: held for us */
    IN_PACE = 'P',    /* f32 speed factor (0: unpaced) */
    IN_FAULT = 'F',   /* u8 driver, u16 STATUS fault bits held active (0: none) */
    IN_QUIT = 'Q',
    /* harness -> Python */
    OUT_HELLO = 'H',  /* u8 version, u32 frequency, u32 report period us */
    OUT_UART = 'U',   /* u64 cycle, bytes the MCU sent */
    OUT_STATUS = 'S', /* see write_status() */
    OUT_EVENT = 'E',  /* u64 cycle, text */
};

static int out_fd = 1;
static avr_t *avr;
static int quitting;

static void out_record(uint8_t type, const void *payload, size_t len)
{
    uint8_t head[3] = {type, (uint8_t)(len & 0xFF), (uint8_t)(len >> 8)};
    const uint8_t *parts[2] = {head, payload};
    size_t lens[2] = {3, len};
    for (int i = 0; i < 2; i++) {
        size_t done = 0;
        while (done < lens[i]) {
            ssize_t n = write(out_fd, parts[i] + done, lens[i] - done);
            if (n < 0 && errno == EINTR)
                continue;
            if (n <= 0) { /* the reader is gone: nothing left to simulate for */
                quitting = 1;
                return;
            }
            done += (size_t)n;
        }
    }
}

static void put_u16(uint8_t *p, uint16_t v) { p[0] = v & 0xFF; p[1] = v >> 8; }
static void put_u32(uint8_t *p, uint32_t v) { for (int i = 0; i < 4; i++) p[i] = (v >> (8 * i)) & 0xFF; }
static void put_u64(uint8_t *p, uint64_t v) { for (int i = 0; i < 8; i++) p[i] = (v >> (8 * i)) & 0xFF; }
static void put_f32(uint8_t *p, float f) { uint32_t v; memcpy(&v, &f, 4); put_u32(p, v); }

static void event(const char *fmt, ...)
{
    uint8_t buf[264];
    put_u64(buf, avr ? avr->cycle : 0);
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf((char *)buf + 8, sizeof buf - 8, fmt, ap);
    va_end(ap);
    if (n < 0)
        n = 0;
    if (n > (int)sizeof buf - 9)
        n = sizeof buf - 9;
    out_record(OUT_EVENT, buf, 8 + (size_t)n);
}

static void stderr_logger(avr_t *a, const int level, const char *fmt, va_list ap)
{
    if (!a || level <= a->log)
        vfprintf(stderr, fmt, ap);
}

/* ---- host link (USART0) ----------------------------------------------------------------- */
static uint8_t host_q[HOST_QUEUE_CAP];
static size_t host_head, host_len;
static int uart_xon = 1;
static uint32_t rx_fed, rx_dropped, tx_total;
static uint8_t tx_buf[TX_CAP];
static size_t tx_len;
static avr_irq_t *uart_in;

static avr_cycle_count_t last_feed_cycle; /* when the last host byte entered the UART */

/* One byte per XON: simavr raises XON when its RX FIFO runs empty, so each byte enters the
 * UART one byte time before the firmware can read it, as off a wire (a 64-byte burst would
 * be delivered at the same pace, but "entered" would then say little about "arrived"). */
static void feed_uart(void)
{
    if (!(avr->data[REG_UCSR0B] & (1 << RXEN0_BIT))) {
        /* Receiver off (booting): bytes on the wire are lost, as on the board. */
        rx_dropped += (uint32_t)host_len;
        host_len = 0;
        return;
    }
    if (uart_xon && host_len) {
        uint8_t b = host_q[host_head];
        host_head = (host_head + 1) % HOST_QUEUE_CAP;
        host_len--;
        rx_fed++;
        last_feed_cycle = avr->cycle;
        uart_xon = 0;
        avr_raise_irq(uart_in, b);
    }
}

static void uart_out_hook(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)param;
    tx_total++;
    if (tx_len < TX_CAP)
        tx_buf[tx_len++] = (uint8_t)value;
}

static void uart_xon_hook(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)value; (void)param;
    uart_xon = 1;
    feed_uart();
}

static void uart_xoff_hook(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)value; (void)param;
    uart_xon = 0;
}

/* simavr 1.6 computes the UART's byte time only when UBRR is written, with U2X as it is at
 * that moment, and always counts a parity bit. A firmware that writes UBRR before setting
 * U2X (ours does, as the datasheet's example order allows) then runs its link at half speed
 * with 11-bit bytes. This hook, chained after the UART's own on UBRR0L/H, UCSR0A and
 * UCSR0C, recomputes it the datasheet's way: (UBRR + 1) * 16 / (U2X ? 2 : 1) cycles per bit,
 * start + data + parity-if-enabled + stop bits per byte. */
#define REG_UCSR0A 0xC0
#define REG_UCSR0C 0xC2
#define REG_UBRR0L 0xC4
#define REG_UBRR0H 0xC5
static avr_uart_t *uart0;

static void uart_timing_hook(avr_t *a, avr_io_addr_t addr, uint8_t v, void *param)
{
    if (param) /* nobody else handles this register: store it as the core would have */
        a->data[addr] = v;
    if (!uart0)
        return;
    uint32_t ubrr = a->data[REG_UBRR0L] | ((a->data[REG_UBRR0H] & 0x0F) << 8);
    uint32_t per_bit = (ubrr + 1) * ((a->data[REG_UCSR0A] & 0x02) ? 8 : 16); /* U2X0 */
    uint8_t c = a->data[REG_UCSR0C];
    static const int data_bits[4] = {5, 6, 7, 8};
    int bits = 1 + data_bits[(c >> 1) & 3] + (((c >> 4) & 3) ? 1 : 0) + ((c & 0x08) ? 2 : 1);
    uart0->cycles_per_byte = per_bit * (uint32_t)bits;
}

/* ---- L6470 ------------------------------------------------------------------------------ */
#define ST_HIZ 0x0001
#define ST_BUSY 0x0002
#define ST_DIR 0x0010
#define ST_NOTPERF 0x0080
#define ST_WRONG 0x0100
#define ST_UVLO 0x0200
#define ST_TH_WRN 0x0400
#define ST_TH_SD 0x0800
#define ST_OCD 0x1000
#define ST_STEP_LOSS_A 0x2000
#define ST_STEP_LOSS_B 0x4000
#define ST_ACTIVE_LOW (ST_UVLO | ST_TH_WRN | ST_TH_SD | ST_OCD | ST_STEP_LOSS_A | ST_STEP_LOSS_B)

#define R_ABS_POS 0x01
#define R_SPEED 0x04
#define R_ACC 0x05
#define R_DEC 0x06
#define R_MAX_SPEED 0x07
#define R_MIN_SPEED 0x08
#define R_STEP_MODE 0x16
#define R_STATUS 0x19

/* Register widths in bits (ST DocID16737 Table 9); 0: no register. */
static const uint8_t reg_bits[32] = {
    [0x01] = 22, [0x02] = 9, [0x03] = 22, [0x04] = 20, [0x05] = 12, [0x06] = 12, [0x07] = 10,
    [0x08] = 13, [0x09] = 8, [0x0A] = 8, [0x0B] = 8, [0x0C] = 8, [0x0D] = 14, [0x0E] = 8,
    [0x0F] = 8, [0x10] = 8, [0x11] = 4, [0x12] = 5, [0x13] = 4, [0x14] = 7, [0x15] = 10,
    [0x16] = 8, [0x17] = 8, [0x18] = 16, [0x19] = 16,
};
static const uint32_t reg_default[32] = {
    [0x05] = 0x08A, [0x06] = 0x08A, [0x07] = 0x041, [0x09] = 0x29, [0x0A] = 0x29,
    [0x0B] = 0x29, [0x0C] = 0x29, [0x0D] = 0x0408, [0x0E] = 0x19, [0x0F] = 0x29, [0x10] = 0x29,
    [0x13] = 0x8, [0x14] = 0x40, [0x15] = 0x027, [0x16] = 0x7, [0x17] = 0xFF, [0x18] = 0x2E88,
};

typedef struct {
    uint32_t reg[32];
    double v;          /* signed speed, full step/s */
    double target;     /* signed target speed */
    double pos;        /* microsteps, unwrapped */
    int hiz, hiz_when_stopped;
    uint16_t latched;  /* active-low fault bits latched active (1 = event) and NOTPERF/WRONG */
    uint16_t forced;   /* fault bits held active from outside */
    uint8_t cmd, need, nargs, args[3];
    uint8_t resp[3], resp_n, resp_i;
    uint8_t last_in;   /* the byte in the shift register: echoed when CS is held low */
    uint8_t shift_out; /* the byte loaded at the last latch, shifted out by the next byte */
    uint8_t nbytes;    /* bytes clocked in since CS fell */
    uint16_t echoed;
} l6470_t;

static l6470_t drv[N_DRIVERS];
static uint8_t cs_prev = 0xFF;
static avr_irq_t *spi_in;
static int trace_spi; /* LFR_SIMAVR_TRACE_SPI=1: every SPI byte on stderr */

static void l6470_power_on(l6470_t *d)
{
    memset(d, 0, sizeof *d);
    memcpy(d->reg, reg_default, sizeof d->reg);
    d->hiz = 1;
    d->latched = ST_UVLO; /* an undervoltage event is flagged at power-up until GetStatus */
}

static double acc_step_s2(uint32_t reg) { return (double)reg / 0.068719476736; }

static int l6470_moving(const l6470_t *d) { return d->v != 0.0 || d->target != 0.0; }

static uint16_t l6470_status(const l6470_t *d)
{
    uint16_t s = 0;
    if (d->hiz)
        s |= ST_HIZ;
    if (fabs(d->v - d->target) < 1e-9)
        s |= ST_BUSY; /* BUSY is active low: high once the target speed is reached */
    if (d->v > 0.0 || (d->v == 0.0 && d->target >= 0.0 && (d->reg[R_SPEED] & 0x100000) == 0))
        s |= ST_DIR;
    int mot;
    if (d->v == 0.0 && d->target == 0.0)
        mot = 0;
    else if (fabs(d->v - d->target) < 1e-9)
        mot = 3;
    else
        mot = fabs(d->target) > fabs(d->v) && d->target * d->v >= 0.0 ? 1 : 2;
    s |= (uint16_t)(mot << 5);
    uint16_t faults = d->latched | d->forced;
    s |= (uint16_t)(ST_ACTIVE_LOW & ~faults);
    s |= faults & (ST_NOTPERF | ST_WRONG);
    return s;
}

static uint32_t l6470_get(const l6470_t *d, uint8_t reg)
{
    if (reg == R_ABS_POS)
        return (uint32_t)(int64_t)llround(d->pos) & 0x3FFFFF;
    if (reg == R_SPEED) {
        double spd = fabs(d->v) * 67.108864;
        return spd > 0xFFFFF ? 0xFFFFF : (uint32_t)llround(spd);
    }
    if (reg == R_STATUS)
        return l6470_status(d);
    return d->reg[reg];
}

static int reg_bytes(uint8_t reg) { return reg_bits[reg] ? (reg_bits[reg] + 7) / 8 : 0; }

static void l6470_set(l6470_t *d, uint8_t reg, uint32_t value)
{
    value &= (1UL << reg_bits[reg]) - 1;
    int stopped = !l6470_moving(d);
    /* Writable only in some states (DocID16737 Table 9): otherwise NOTPERF_CMD. */
    if (reg == R_SPEED || reg == R_STATUS || reg == 0x12 ||
        ((reg == R_ACC || reg == R_DEC || reg == R_ABS_POS || reg == 0x02 || reg == 0x0D ||
          reg == 0x0E || reg == 0x0F || reg == 0x10 || reg == 0x15) && !stopped) ||
        ((reg == R_STEP_MODE || reg == 0x18 || reg == 0x13) && !d->hiz)) {
        d->latched |= ST_NOTPERF;
        return;
    }
    if (reg == R_ABS_POS) {
        int32_t sx = (value & 0x200000) ? (int32_t)(value | 0xFFC00000UL) : (int32_t)value;
        d->pos = sx;
    }
    d->reg[reg] = value;
}

/* Decode one command byte (not an argument). */
static void l6470_command(l6470_t *d, uint8_t b)
{
    d->cmd = b;
    d->nargs = 0;
    d->need = 0;
    if (b == 0x00)
        return; /* NOP */
    if ((b & 0xE0) == 0x00) { /* SetParam */
        d->need = (uint8_t)reg_bytes(b & 0x1F);
        if (!d->need)
            d->latched |= ST_WRONG;
        return;
    }
    if ((b & 0xE0) == 0x20) { /* GetParam */
        uint8_t reg = b & 0x1F;
        int n = reg_bytes(reg);
        if (!n) {
            d->latched |= ST_WRONG;
            return;
        }
        uint32_t v = l6470_get(d, reg);
        d->resp_n = (uint8_t)n;
        d->resp_i = 0;
        for (int i = 0; i < n; i++)
            d->resp[i] = (uint8_t)(v >> (8 * (n - 1 - i)));
        return;
    }
    if ((b & 0xFE) == 0x50) { /* Run: 3-byte SPD follows */
        d->need = 3;
        return;
    }
    switch (b) {
    case 0xB0: d->target = 0.0; d->hiz_when_stopped = 0; return;                /* SoftStop */
    case 0xB8: d->v = d->target = 0.0; d->hiz_when_stopped = 0; return;         /* HardStop */
    case 0xA0: d->target = 0.0; d->hiz_when_stopped = 1; return;                /* SoftHiZ */
    case 0xA8: d->v = d->target = 0.0; d->hiz = 1; return;                      /* HardHiZ */
    case 0xD8: d->pos = 0.0; return;                                            /* ResetPos */
    case 0xC0: {                                                                /* ResetDevice */
        uint16_t forced = d->forced;
        l6470_power_on(d);
        d->forced = forced;
        return;
    }
    case 0xD0: {                                                                /* GetStatus */
        uint16_t s = l6470_status(d);
        d->latched = 0; /* clears the latched flags; a condition still present stays */
        d->resp[0] = s >> 8;
        d->resp[1] = s & 0xFF;
        d->resp_n = 2;
        d->resp_i = 0;
        return;
    }
    default:
        /* Move, GoTo, GoUntil, ...: valid on the chip but unused by our firmware. */
        d->latched |= ST_WRONG;
    }
}

static void l6470_args_done(l6470_t *d)
{
    uint32_t v = 0;
    for (int i = 0; i < d->nargs; i++)
        v = (v << 8) | d->args[i];
    if ((d->cmd & 0xFE) == 0x50) {
        uint32_t spd = v & 0xFFFFF;
        uint32_t max_spd = d->reg[R_MAX_SPEED] << 10; /* 0.18 -> 0.28 format */
        if (spd > max_spd)
            spd = max_spd;
        if (d->forced & (ST_TH_SD | ST_OCD)) {
            d->latched |= ST_NOTPERF; /* bridges disabled */
            return;
        }
        double s = spd / 67.108864;
        d->target = (d->cmd & 1) ? s : -s;
        d->hiz = 0;
        d->hiz_when_stopped = 0;
    } else {
        l6470_set(d, d->cmd & 0x1F, v);
    }
}

/* The chip latches the byte in its shift register when CS rises (DocID16737 §6.7): each
 * CS-low period is one byte slot. A byte clocked in shifts out the byte prepared at the last
 * latch; with CS held low across several bytes only the last is latched and the others come
 * straight back out (the echo ST describes), so a firmware that forgets to raise CS fails. */
static uint8_t l6470_byte(l6470_t *d, uint8_t in)
{
    uint8_t out = d->nbytes ? d->last_in : d->shift_out;
    if (d->nbytes)
        d->echoed++;
    d->nbytes++;
    d->last_in = in;
    return out;
}

static void l6470_latch(l6470_t *d)
{
    if (!d->nbytes)
        return;
    d->nbytes = 0;
    uint8_t in = d->last_in;
    if (d->resp_i < d->resp_n) {
        /* Bytes clocked in while a response shifts out are ignored (the host sends NOP). */
        d->shift_out = d->resp_i + 1 < d->resp_n ? d->resp[d->resp_i + 1] : 0x00;
        d->resp_i++;
        return;
    }
    d->resp_n = d->resp_i = 0;
    if (d->need) {
        d->args[d->nargs++] = in;
        if (--d->need == 0)
            l6470_args_done(d);
    } else {
        l6470_command(d, in);
    }
    d->shift_out = d->resp_n ? d->resp[0] : 0x00;
}

static void spi_out_hook(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)param;
    uint8_t ddr = avr->data[REG_DDRL], port = avr->data[REG_PORTL];
    uint8_t out = 0xFF; /* MISO pulled up when nobody drives it */
    int first = 1;
    for (int i = 0; i < N_DRIVERS; i++) {
        int low = (ddr & (1 << i)) && !(port & (1 << i)); /* an input pin floats high */
        if (!low)
            continue;
        uint8_t o = l6470_byte(&drv[i], (uint8_t)value);
        out = first ? o : (out & o); /* two chips selected at once: wired-AND garbage */
        first = 0;
    }
    if (trace_spi)
        fprintf(stderr, "spi %10llu cs=%02x in=%02x out=%02x\n", (unsigned long long)avr->cycle,
                (unsigned)((port | ~ddr) & 0x1F), (unsigned)value, out);
    avr_raise_irq(spi_in, out);
}

/* simavr 1.6 completes every SPI byte 100 us after the SPDR write, whatever the clock; the
 * ATmega2560 takes 8 SCK periods (fosc/16 here: 8 us). A firmware with a bounded wait for
 * SPIF (as ours has) would time out on every byte, so this hook, chained after the SPI
 * module's own, moves the module's completion timer to the datasheet's byte time. */
#define REG_SPCR 0x4C
#define REG_SPSR 0x4D
#define REG_SPDR 0x4E
static avr_io_t *spi_io;
static avr_cycle_timer_t spi_done_fn;

static void spdr_write_hook(avr_t *a, avr_io_addr_t addr, uint8_t v, void *param)
{
    (void)addr; (void)v; (void)param;
    if (!spi_done_fn) {
        for (avr_cycle_timer_slot_p t = a->cycle_timers.timer; t; t = t->next)
            if (t->param == spi_io)
                spi_done_fn = t->timer;
        if (!spi_done_fn)
            return;
    }
    static const uint8_t div[4] = {4, 16, 64, 128};
    uint32_t cycles = 8u * div[a->data[REG_SPCR] & 3];
    if (a->data[REG_SPSR] & 1) /* SPI2X */
        cycles /= 2;
    avr_cycle_timer_cancel(a, spi_done_fn, spi_io);
    avr_cycle_timer_register(a, cycles, spi_done_fn, spi_io);
}

static void portl_hook(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)param;
    uint8_t ddr = avr->data[REG_DDRL];
    uint8_t level = (uint8_t)(value | ~ddr); /* inputs float high */
    uint8_t rose = level & ~cs_prev;
    for (int i = 0; i < N_DRIVERS; i++)
        if (rose & (1 << i))
            l6470_latch(&drv[i]);
    cs_prev = level;
}

static void l6470_step(l6470_t *d, double dt)
{
    double acc = acc_step_s2(d->reg[R_ACC]), dec = acc_step_s2(d->reg[R_DEC]);
    double v = d->v, t = d->target;
    double rate = (t * v >= 0.0 && fabs(t) > fabs(v)) ? acc : dec;
    double dv = rate * dt;
    double nv;
    if (t > v)
        nv = v + dv > t ? t : v + dv;
    else
        nv = v - dv < t ? t : v - dv;
    double step_sel = (double)(1 << (d->reg[R_STEP_MODE] & 7));
    d->pos += 0.5 * (v + nv) * dt * step_sel;
    d->v = nv;
    if (d->v == 0.0 && d->target == 0.0 && d->hiz_when_stopped) {
        d->hiz = 1;
        d->hiz_when_stopped = 0;
    }
}

/* ---- VL53L0X ---------------------------------------------------------------------------- */
#define TOF_BOOT_US 1200 /* tBOOT, ST DS11555 */
typedef struct {
    uint8_t reg[256];
    uint8_t addr, pending_addr;
    int powered, booted;
    uint64_t boot_at;
    uint8_t index;
    int index_set;     /* the first data byte of a write transaction is the register index */
    int continuous, single;
    uint64_t next_sample;
    int ready;
    uint16_t range_in, range_out;
    uint8_t status_in, status_out;
    uint16_t samples;
} tof_t;

static tof_t tof[N_TOF];
static tof_t *tof_sel;
static avr_irq_t *twi_in;
static uint32_t tof_period_cycles;

static void tof_off(tof_t *s)
{
    uint16_t r = s->range_in;
    uint8_t st = s->status_in;
    memset(s, 0, sizeof *s);
    s->addr = s->pending_addr = 0x29;
    s->range_in = r;
    s->status_in = st;
}

static uint8_t tof_read(tof_t *s, uint8_t i)
{
    switch (i) {
    case 0xC0: return 0xEE; /* IDENTIFICATION_MODEL_ID */
    case 0xC1: return 0xAA;
    case 0xC2: return 0x10;
    case 0x8A: return s->addr;
    case 0x00: return s->reg[0] & ~0x01; /* the start bit clears once ranging has begun */
    case 0x13: return s->ready ? 0x04 : 0x00; /* new sample ready */
    case 0x14: return (uint8_t)(((s->status_out & 0x0F) << 3) | (s->samples ? 1 : 0));
    case 0x1E: return s->range_out >> 8;
    case 0x1F: return s->range_out & 0xFF;
    case 0x83: return s->reg[0x83] | 0x10; /* the NVM-read handshake the ST init polls */
    default: return s->reg[i];
    }
}

static void tof_write(tof_t *s, uint8_t i, uint8_t v)
{
    s->reg[i] = v;
    if (i == 0x8A) {
        s->pending_addr = v & 0x7F;
    } else if (i == 0x00) {
        if (v & 0x06) { /* back-to-back or timed: continuous */
            if (!s->continuous)
                s->next_sample = avr->cycle + tof_period_cycles;
            s->continuous = 1;
        } else {
            s->continuous = 0;
            s->single = v & 0x01;
            if (s->single)
                s->next_sample = avr->cycle + tof_period_cycles;
        }
    } else if (i == 0x0B && (v & 0x07)) {
        s->ready = 0;
    }
}

static void tof_step(tof_t *s)
{
    if (!s->powered || !s->booted || !(s->continuous || s->single))
        return;
    if (avr->cycle < s->next_sample)
        return;
    s->range_out = s->range_in;
    s->status_out = s->status_in;
    s->ready = 1;
    s->samples++;
    if (s->continuous)
        s->next_sample += tof_period_cycles;
    else
        s->single = 0;
}

/* simavr 1.6 (Debian bookworm) reports SLA+W as "data byte sent" (TWSR 0x28/0x30: its
 * master code tests the TWDR write latch, always set when the address was just written)
 * where the ATmega answers 0x18/0x20. Firmware written to the datasheet would see every write
 * fail, so the harness puts the datasheet's code back (fixed upstream after 1.6). */
#define REG_TWSR 0xB9
static int twi_sla_w_pending;

static void twi_status_hook(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)param;
    if (twi_sla_w_pending && (value == 0x28 || value == 0x30))
        avr->data[REG_TWSR] = (uint8_t)((avr->data[REG_TWSR] & 0x07) | (value == 0x28 ? 0x18 : 0x20));
    twi_sla_w_pending = 0;
}

/* simavr 1.6 also declares TWINT "sticky" on the ATmega2560 and never clears it when the
 * firmware writes a one to it, so a polling master sees every operation complete at once.
 * This hook runs after the TWI module's own (simavr chains writers on one register) and
 * clears the flag, as the datasheet says a written one does. */
#define REG_TWCR 0xBC
#define TWINT_BIT 7
static void twcr_write_hook(avr_t *a, avr_io_addr_t addr, uint8_t v, void *param)
{
    (void)param;
    if (v & (1 << TWINT_BIT))
        a->data[addr] &= (uint8_t)~(1 << TWINT_BIT);
}

static void twi_ack(uint8_t addr) { avr_raise_irq(twi_in, avr_twi_irq_msg(TWI_COND_ACK, addr, 1)); }

static void twi_out_hook(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)param;
    avr_twi_msg_irq_t m;
    m.u.v = value;
    uint8_t msg = m.u.twi.msg, addr = m.u.twi.addr, data = m.u.twi.data;
    if (msg & TWI_COND_STOP) {
        for (int i = 0; i < N_TOF; i++)
            tof[i].addr = tof[i].pending_addr;
        tof_sel = NULL;
    }
    if (msg & TWI_COND_START) {
        twi_sla_w_pending = !(addr & 1);
        for (int i = 0; i < N_TOF; i++)
            tof[i].addr = tof[i].pending_addr; /* a repeated start also ends the write */
        tof_sel = NULL;
        for (int i = 0; i < N_TOF; i++) {
            tof_t *s = &tof[i];
            if (s->powered && s->booted && s->addr == (addr >> 1)) {
                tof_sel = s; /* two sensors on one address: the first answers */
                s->index_set = !(addr & 1) ? 0 : 1;
                twi_ack(addr);
                break;
            }
        }
        return;
    }
    if (!tof_sel)
        return;
    if (msg & TWI_COND_WRITE) {
        twi_ack(addr);
        if (!tof_sel->index_set) {
            tof_sel->index = data;
            tof_sel->index_set = 1;
        } else {
            tof_write(tof_sel, tof_sel->index++, data);
        }
    }
    if (msg & TWI_COND_READ) {
        uint8_t v = tof_read(tof_sel, tof_sel->index++);
        avr_raise_irq(twi_in, avr_twi_irq_msg(TWI_COND_READ, addr, v));
    }
}

static void xshut_poll(void)
{
    uint8_t ddr = avr->data[REG_DDRA], port = avr->data[REG_PORTA];
    for (int i = 0; i < N_TOF; i++) {
        /* Driven low holds the sensor in reset; an input floats high (breakout pull-up). */
        int high = !(ddr & (1 << i)) || (port & (1 << i));
        tof_t *s = &tof[i];
        if (!high && s->powered) {
            if (tof_sel == s)
                tof_sel = NULL;
            tof_off(s);
        } else if (high && !s->powered) {
            tof_off(s);
            s->powered = 1;
            s->boot_at = avr->cycle + avr_usec_to_cycles(avr, TOF_BOOT_US);
        }
        if (s->powered && !s->booted && avr->cycle >= s->boot_at)
            s->booted = 1;
        tof_step(s);
    }
}

/* ---- end switches ----------------------------------------------------------------------- */
static uint8_t switches_closed; /* bit0 retracted, bit1 deployed */
static avr_irq_t *pink[2];

static void switches_apply(void)
{
    for (int i = 0; i < 2; i++) {
        int level = !(switches_closed & (1 << i)); /* closed pulls the pin low */
        if (((avr->data[REG_PINK] >> i) & 1) != level) {
            /* simavr filters an IRQ raised with its previous value, and a reset clears PINK
             * under it: set the bit, then raise the pin for a pin-change interrupt. */
            avr->data[REG_PINK] = (uint8_t)((avr->data[REG_PINK] & ~(1 << i)) | (level << i));
            avr_raise_irq(pink[i], (uint32_t)level);
        }
    }
}

/* ---- control input ---------------------------------------------------------------------- */
static uint8_t in_buf[HOST_QUEUE_READ * 2];
static size_t in_len;
static double speed_factor = 1.0;
static uint16_t boots;
static int in_eof;
static avr_cycle_count_t hold_until; /* MCU held in reset (the bootloader's time) until then */

static uint16_t get_u16(const uint8_t *p) { return (uint16_t)(p[0] | (p[1] << 8)); }

static void do_reset(void)
{
    avr_reset(avr);
    host_len = 0; /* the bridge's buffer belongs to the old session */
    uart_xon = 1;
    cs_prev = 0xFF;
    tof_sel = NULL;
    switches_apply();
}

static void handle_record(uint8_t type, const uint8_t *p, size_t n)
{
    switch (type) {
    case IN_UART:
        for (size_t i = 0; i < n; i++) {
            if (host_len >= HOST_QUEUE_CAP) {
                rx_dropped++;
                continue;
            }
            host_q[(host_head + host_len) % HOST_QUEUE_CAP] = p[i];
            host_len++;
        }
        break;
    case IN_RANGES:
        for (int i = 0; i < N_TOF && (size_t)(i * 3 + 3) <= n; i++) {
            tof[i].range_in = get_u16(p + 3 * i);
            tof[i].status_in = p[3 * i + 2];
        }
        break;
    case IN_SWITCH:
        if (n >= 1)
            switches_closed = p[0] & 3;
        switches_apply();
        break;
    case IN_RESET:
        do_reset();
        if (n >= 4)
            hold_until = avr->cycle + avr_usec_to_cycles(avr, (uint32_t)p[0] | (uint32_t)p[1] << 8 |
                                                                  (uint32_t)p[2] << 16 |
                                                                  (uint32_t)p[3] << 24);
        event("reset");
        break;
    case IN_PACE:
        if (n >= 4) {
            float f;
            uint32_t v = (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 |
                         (uint32_t)p[3] << 24;
            memcpy(&f, &v, 4);
            speed_factor = (f > 0.0f && isfinite(f)) ? f : 0.0;
        }
        break;
    case IN_FAULT:
        if (n >= 3 && p[0] < N_DRIVERS) {
            l6470_t *d = &drv[p[0]];
            d->forced = get_u16(p + 1) & ST_ACTIVE_LOW;
            d->latched |= d->forced;
            if (d->forced & (ST_TH_SD | ST_OCD)) { /* the bridges shut down */
                d->v = d->target = 0.0;
                d->hiz = 1;
            }
        }
        break;
    case IN_QUIT:
        quitting = 1;
        break;
    default:
        event("unknown record type 0x%02x dropped", type);
    }
}

static void poll_input(int timeout_ms)
{
    if (in_eof || host_len >= HOST_QUEUE_READ)
        return;
    struct pollfd pfd = {.fd = 0, .events = POLLIN};
    if (poll(&pfd, 1, timeout_ms) <= 0)
        return;
    ssize_t n = read(0, in_buf + in_len, sizeof in_buf - in_len);
    if (n == 0 || (n < 0 && errno != EINTR && errno != EAGAIN)) {
        in_eof = 1; /* the controller is gone */
        quitting = 1;
        return;
    }
    if (n < 0)
        return;
    in_len += (size_t)n;
    size_t off = 0;
    while (in_len - off >= 3) {
        size_t len = get_u16(in_buf + off + 1);
        if (in_len - off < 3 + len)
            break;
        handle_record(in_buf[off], in_buf + off + 3, len);
        off += 3 + len;
    }
    memmove(in_buf, in_buf + off, in_len - off);
    in_len -= off;
    if (in_len == sizeof in_buf) { /* a record longer than the buffer: not ours */
        event("oversized record dropped");
        in_len = 0;
    }
}

/* ---- status ----------------------------------------------------------------------------- */
static uint32_t wdr_count, wdr_max_gap;
static uint64_t wdr_last;

static void write_status(void)
{
    uint8_t b[120];
    memset(b, 0, sizeof b);
    put_u64(b, avr->cycle);
    put_u32(b + 8, rx_fed);
    put_u32(b + 12, rx_dropped);
    put_u32(b + 16, tx_total);
    put_u16(b + 20, boots);
    put_u16(b + 22, (uint16_t)(uart_xon | (host_len ? 2 : 0)));
    put_u32(b + 24, wdr_count);
    put_u32(b + 28, wdr_max_gap);
    wdr_max_gap = 0;
    uint8_t *p = b + 32;
    for (int i = 0; i < N_DRIVERS; i++, p += 12) {
        l6470_t *d = &drv[i];
        put_f32(p, (float)d->v);
        int32_t pos = (int32_t)(l6470_get(d, R_ABS_POS) << 10) >> 10; /* sign-extend 22 bit */
        put_u32(p + 4, (uint32_t)pos);
        put_u16(p + 8, l6470_status(d));
        put_u16(p + 10, d->echoed);
    }
    for (int i = 0; i < N_TOF; i++, p += 4) {
        tof_t *s = &tof[i];
        p[0] = s->addr;
        p[1] = (uint8_t)(s->powered | s->booted << 1 | s->continuous << 2 | s->ready << 3);
        put_u16(p + 2, s->samples);
    }
    p[0] = avr->data[REG_PINK] & 3;
    uint8_t ddra = avr->data[REG_DDRA];
    p[1] = (uint8_t)((avr->data[REG_PORTA] | ~ddra) & 0x0F);
    p[2] = cs_prev & 0x1F;
    put_u64(p + 4, last_feed_cycle);
    out_record(OUT_STATUS, b, sizeof b);
}

static void flush_tx(void)
{
    if (!tx_len)
        return;
    static uint8_t b[8 + TX_CAP];
    put_u64(b, avr->cycle);
    size_t n = tx_len > 4000 ? 4000 : tx_len;
    memcpy(b + 8, tx_buf, n);
    out_record(OUT_UART, b, 8 + n);
    memmove(tx_buf, tx_buf + n, tx_len - n);
    tx_len -= n;
}

static double wall_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static int usage(void)
{
    fprintf(stderr, "usage: lfr-simavr [--speed F] [--report-us N] [--tof-period-us N] "
                    "[--mcu NAME] [--freq HZ] FIRMWARE.elf\n");
    return 2;
}

int main(int argc, char **argv)
{
    const char *mcu = "atmega2560", *elf = NULL;
    uint32_t freq = 16000000, report_us = 2000, tof_us = 33000;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--speed") && i + 1 < argc)
            speed_factor = atof(argv[++i]);
        else if (!strcmp(argv[i], "--report-us") && i + 1 < argc)
            report_us = (uint32_t)strtoul(argv[++i], NULL, 0);
        else if (!strcmp(argv[i], "--tof-period-us") && i + 1 < argc)
            tof_us = (uint32_t)strtoul(argv[++i], NULL, 0);
        else if (!strcmp(argv[i], "--mcu") && i + 1 < argc)
            mcu = argv[++i];
        else if (!strcmp(argv[i], "--freq") && i + 1 < argc)
            freq = (uint32_t)strtoul(argv[++i], NULL, 0);
        else if (argv[i][0] == '-')
            return usage();
        else
            elf = argv[i];
    }
    if (!elf || report_us < CHUNK_US)
        return usage();
    trace_spi = getenv("LFR_SIMAVR_TRACE_SPI") != NULL;
    /* The protocol owns stdout; anything else that prints (simavr, libc) goes to stderr. */
    out_fd = dup(1);
    dup2(2, 1);
    signal(SIGPIPE, SIG_IGN);
    avr_global_logger_set(stderr_logger);

    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(elf, &fw) != 0) {
        fprintf(stderr, "lfr-simavr: cannot read %s\n", elf);
        return 1;
    }
    avr = avr_make_mcu_by_name(mcu);
    if (!avr) {
        fprintf(stderr, "lfr-simavr: unknown mcu %s\n", mcu);
        return 1;
    }
    avr_init(avr);
    avr->frequency = freq;
    avr->log = LOG_ERROR;
    avr_load_firmware(avr, &fw);
    avr->frequency = freq; /* the ELF's .mmcu section, if any, must not change the board */

    uint32_t flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP); /* no console, no usleep */
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    for (avr_io_t *io = avr->io_port; io; io = io->next)
        if (io->kind && !strcmp(io->kind, "uart") && ((avr_uart_t *)io)->name == '0')
            uart0 = (avr_uart_t *)io;
    if (uart0) {
        static const avr_io_addr_t regs[4] = {REG_UBRR0L, REG_UBRR0H, REG_UCSR0A, REG_UCSR0C};
        for (int i = 0; i < 4; i++) {
            int alone = avr->io[AVR_DATA_TO_IO(regs[i])].w.c == NULL;
            avr_register_io_write(avr, regs[i], uart_timing_hook, alone ? (void *)1 : NULL);
        }
    }
    uart_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                            uart_out_hook, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON),
                            uart_xon_hook, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF),
                            uart_xoff_hook, NULL);
    spi_in = avr_io_getirq(avr, AVR_IOCTL_SPI_GETIRQ(0), SPI_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_SPI_GETIRQ(0), SPI_IRQ_OUTPUT),
                            spi_out_hook, NULL);
    twi_in = avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT),
                            twi_out_hook, NULL);
    avr_register_io_write(avr, REG_TWCR, twcr_write_hook, NULL);
    for (avr_io_t *io = avr->io_port; io; io = io->next)
        if (io->kind && !strcmp(io->kind, "spi"))
            spi_io = io;
    if (spi_io)
        avr_register_io_write(avr, REG_SPDR, spdr_write_hook, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_STATUS),
                            twi_status_hook, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('L'), IOPORT_IRQ_REG_PORT),
                            portl_hook, NULL);
    for (int i = 0; i < 2; i++)
        pink[i] = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('K'), IOPORT_IRQ_PIN0 + i);
    for (int i = 0; i < N_DRIVERS; i++)
        l6470_power_on(&drv[i]);
    for (int i = 0; i < N_TOF; i++) {
        tof_off(&tof[i]);
        tof[i].range_in = 8190;
        tof[i].status_in = 4; /* device status "signal fail": nothing in range */
    }
    tof_period_cycles = avr_usec_to_cycles(avr, tof_us);
    fcntl(0, F_SETFL, fcntl(0, F_GETFL) | O_NONBLOCK);

    uint8_t hello[9];
    hello[0] = PROTOCOL_VERSION;
    put_u32(hello + 1, freq);
    put_u32(hello + 5, report_us);
    out_record(OUT_HELLO, hello, sizeof hello);

    const avr_cycle_count_t chunk = avr_usec_to_cycles(avr, CHUNK_US);
    const avr_cycle_count_t report = avr_usec_to_cycles(avr, report_us);
    avr_cycle_count_t next_report = avr->cycle + report;
    double wall0 = wall_s();
    avr_cycle_count_t cyc0 = avr->cycle;
    double paced_factor = speed_factor;
    uint32_t last_pc = 1;
    switches_apply();
    while (!quitting) {
        avr_cycle_count_t end = avr->cycle + chunk;
        if (hold_until > avr->cycle) {
            /* In reset: the core does not run, the board around it does. */
            avr->cycle = end;
            last_pc = 1; /* the first instruction after the hold counts as a boot */
            host_len = 0;
        }
        while (avr->cycle < end) {
            uint32_t pc = avr->pc;
            if (pc == 0 && last_pc != 0)
                boots++; /* a reset: ours, the watchdog's, or a jump to 0 */
            last_pc = pc;
            if (avr->flash[pc] == 0xA8 && avr->flash[pc + 1] == 0x95) { /* wdr */
                if (wdr_count) {
                    uint64_t gap = avr->cycle - wdr_last;
                    if (gap > wdr_max_gap)
                        wdr_max_gap = gap > 0xFFFFFFFFu ? 0xFFFFFFFFu : (uint32_t)gap;
                }
                wdr_last = avr->cycle;
                wdr_count++;
            }
            int state = avr_run(avr);
            if (state == cpu_Done || state == cpu_Crashed) {
                event("mcu %s at pc 0x%05x", state == cpu_Done ? "stopped" : "crashed",
                      avr->pc);
                flush_tx();
                write_status();
                return 3;
            }
        }
        double dt = (double)chunk / freq;
        for (int i = 0; i < N_DRIVERS; i++)
            l6470_step(&drv[i], dt);
        xshut_poll();
        switches_apply();
        feed_uart();
        flush_tx();
        if (avr->cycle >= next_report) {
            write_status();
            next_report += report;
        }
        /* Pace: simulated time ahead of the wall clock (times the factor) sleeps. */
        if (speed_factor != paced_factor) {
            paced_factor = speed_factor;
            wall0 = wall_s();
            cyc0 = avr->cycle;
        }
        int wait_ms = 0;
        if (speed_factor > 0.0) {
            double sim_s = (double)(avr->cycle - cyc0) / freq / speed_factor;
            double ahead = sim_s - (wall_s() - wall0);
            if (ahead > 0.001)
                wait_ms = (int)(ahead * 1000.0);
            else if (ahead < -0.2) { /* too slow to keep up: do not race to catch up later */
                wall0 = wall_s();
                cyc0 = avr->cycle;
            }
        }
        poll_input(wait_ms);
        if (wait_ms && !quitting) { /* poll may return early on input: sleep the rest */
            double sim_s = (double)(avr->cycle - cyc0) / freq / speed_factor;
            double ahead = sim_s - (wall_s() - wall0);
            if (ahead > 0.0005) {
                struct timespec ts = {0, (long)(ahead * 1e9)};
                nanosleep(&ts, NULL);
            }
        }
    }
    flush_tx();
    avr_terminate(avr);
    return 0;
}
