/* twi.c - TWI master state machine in the TWI interrupt. Status codes: ATmega2560 datasheet,
 * "Status codes for Master Transmitter / Receiver Mode" (avr-libc <util/twi.h>). */
#include "twi.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/delay.h>
#include <util/twi.h>

#include "board.h"

static volatile uint8_t state = TWI_IDLE;
static uint8_t sla;
static const uint8_t *wbuf;
static uint8_t *rbuf;
static volatile uint8_t wn, wi, rn, ri, reading;

#define CR_GO (_BV(TWEN) | _BV(TWIE) | _BV(TWINT))

static void finish(uint8_t result)
{
    TWCR = _BV(TWEN) | _BV(TWINT) | _BV(TWSTO); /* STOP; no further interrupt */
    state = result;
}

ISR(TWI_vect)
{
    switch (TW_STATUS) {
    case TW_START:
    case TW_REP_START:
        TWDR = (uint8_t)(sla << 1 | (reading ? TW_READ : TW_WRITE));
        TWCR = CR_GO;
        break;
    case TW_MT_SLA_ACK:
    case TW_MT_DATA_ACK:
        if (wi < wn) {
            TWDR = wbuf[wi++];
            TWCR = CR_GO;
        } else if (rn) {
            reading = 1;
            TWCR = CR_GO | _BV(TWSTA); /* repeated start, then SLA+R */
        } else {
            finish(TWI_DONE);
        }
        break;
    case TW_MR_SLA_ACK:
        TWCR = rn > 1 ? CR_GO | _BV(TWEA) : CR_GO; /* NACK the last byte */
        break;
    case TW_MR_DATA_ACK:
        rbuf[ri++] = TWDR;
        TWCR = ri + 1 < rn ? CR_GO | _BV(TWEA) : CR_GO;
        break;
    case TW_MR_DATA_NACK:
        rbuf[ri++] = TWDR;
        finish(TWI_DONE);
        break;
    case TW_MT_ARB_LOST: /* == TW_MR_ARB_LOST: release the bus */
        TWCR = _BV(TWEN) | _BV(TWINT);
        state = TWI_ERROR;
        break;
    default: /* SLA or data NACKed, bus error */
        finish(TWI_ERROR);
        break;
    }
}

void twi_init(void)
{
    PORTD |= _BV(BOARD_TWI_SCL_PIN) | _BV(BOARD_TWI_SDA_PIN); /* weak pull-ups; boards have their own */
    TWSR = 0;                                                 /* prescaler 1 */
    TWBR = BOARD_TWI_TWBR;
    TWCR = _BV(TWEN);
    state = TWI_IDLE;
}

uint8_t twi_start(uint8_t addr7, const uint8_t *w, uint8_t wcount, uint8_t *r, uint8_t rcount)
{
    uint8_t guard = 255;
    if (state == TWI_BUSY)
        return 0;
    while ((TWCR & _BV(TWSTO)) && --guard) /* the previous STOP: ~2.5 us at 400 kHz */
        ;
    sla = addr7;
    wbuf = w;
    wn = wcount;
    wi = 0;
    rbuf = r;
    rn = rcount;
    ri = 0;
    reading = wcount == 0;
    state = TWI_BUSY;
    TWCR = CR_GO | _BV(TWSTA);
    return 1;
}

uint8_t twi_status(void)
{
    return state;
}

/* A slave stopped mid-byte can hold SDA low for ever: with the TWI unit off, clock SCL by
 * hand (at most 9 pulses, ~100 us) until it lets go. Runs only after a timeout. */
static void bus_recover(void)
{
    uint8_t i;
    const uint8_t scl = _BV(BOARD_TWI_SCL_PIN), sda = _BV(BOARD_TWI_SDA_PIN);
    TWCR = 0; /* the pins become plain GPIO: inputs with the pull-ups from twi_init */
    for (i = 0; i < 9 && !(PIND & sda); i++) {
        PORTD &= (uint8_t)~scl;
        DDRD |= scl; /* SCL low */
        _delay_us(5);
        DDRD &= (uint8_t)~scl;
        PORTD |= scl; /* SCL released */
        _delay_us(5);
    }
    TWCR = _BV(TWEN);
}

void twi_abort(void)
{
    if (state == TWI_BUSY)
        bus_recover();
    state = TWI_IDLE;
}
