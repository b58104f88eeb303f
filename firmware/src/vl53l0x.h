/* vl53l0x.h - four VL53L0X ToF sensors on one I2C bus: XSHUT address assignment at boot,
 * continuous back-to-back ranging, and a non-blocking poller for the main loop.
 *
 * Registers touched (and nothing else; the simavr model answers exactly these):
 *   0xC0 IDENTIFICATION_MODEL_ID (read, 0xEE)     0x8A I2C_SLAVE_DEVICE_ADDRESS (write)
 *   0x88 I2C mode (write 0x00: standard)           0x89 VHV_CONFIG_PAD_SCL_SDA__EXTSUP_HV
 *                                                       (read, write |= 0x01: 2.8 V I/O)
 *   0x0A SYSTEM_INTERRUPT_CONFIG_GPIO (write 0x04: new sample ready)
 *   0x0B SYSTEM_INTERRUPT_CLEAR (write 0x01)       0x00 SYSRANGE_START (write 0x02: back-to-back)
 *   0x13 RESULT_INTERRUPT_STATUS (read, bits 2:0 != 0: sample ready)
 *   0x14 RESULT_RANGE_STATUS (read, device status in bits 6:3)
 *   0x1E..0x1F final range, mm, big-endian (read 2 bytes)
 */
#ifndef LFR_VL53L0X_H
#define LFR_VL53L0X_H

#include <stdint.h>

#include "board.h"

#define TOF_RANGE_TIMEOUT 65535u
#define TOF_STATUS_HW_FAIL 5
#define TOF_TRANSACTION_TIMEOUT_MS 5u /* longest transaction here is ~0.2 ms at 400 kHz */
#define TOF_POLL_PERIOD_MS 5u         /* per sensor; a sample takes ~33 ms */
#define TOF_SAMPLE_TIMEOUT_MS 100u    /* no sample for this long: 65535 / status 5 */

typedef struct {
    uint16_t range_mm[BOARD_TOF_COUNT];
    uint8_t status[BOARD_TOF_COUNT]; /* protocol range status */
    uint8_t initialised;             /* bit i: sensor i came up at its address */
    uint8_t stale;                   /* bit i: no sample for TOF_SAMPLE_TIMEOUT_MS */
    uint16_t errors;                 /* failed transactions (NACK, timeout), saturating */
    uint16_t samples;                /* samples read, wrapping */
} tof_readings_t;

/* Boot: assign the addresses and start ranging. Blocking but bounded (< 240 ms worst case:
 * 4 x (3 ms + 9 transactions x 6 ms) with every transaction timing out);
 * calls tick() while waiting (the firmware kicks its watchdog there). Returns the bit mask
 * of sensors that came up. */
uint8_t tof_boot(uint32_t (*now_ms)(void), void (*tick)(void));

/* Advance the poller by at most one transaction step; never waits. */
void tof_poll(uint32_t now_ms);

const tof_readings_t *tof_readings(void);

#endif
