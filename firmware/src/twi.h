/* twi.h - interrupt-driven I2C master, one transaction at a time, never blocking.
 *
 * A transaction writes wn bytes and then (repeated start) reads rn bytes. The caller starts it,
 * polls twi_status() from its loop, and aborts it after its own timeout (twi_abort), which
 * releases the bus (clocking SCL by hand if a slave holds SDA low). 400 kHz (board.h).
 */
#ifndef LFR_TWI_H
#define LFR_TWI_H

#include <stdint.h>

#define TWI_IDLE 0
#define TWI_BUSY 1
#define TWI_DONE 2
#define TWI_ERROR 3 /* NACK, arbitration lost, bus error or abort */

void twi_init(void);
/* Start a transaction (buffers must stay valid until it ends). 0 if one is in progress. */
uint8_t twi_start(uint8_t addr7, const uint8_t *w, uint8_t wn, uint8_t *r, uint8_t rn);
uint8_t twi_status(void);
/* End the transaction: DONE/ERROR -> IDLE; BUSY -> reset the TWI unit (timeout). */
void twi_abort(void);

#endif
