/* clock.c - Timer0 in CTC mode: 16 MHz / 64 / 250 = 1 kHz tick. */
#include "clock.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

static volatile uint32_t ticks;

ISR(TIMER0_COMPA_vect)
{
    ticks++;
}

void clock_init(void)
{
    TCCR0A = _BV(WGM01); /* CTC, TOP = OCR0A */
    OCR0A = 249;
    TCCR0B = _BV(CS01) | _BV(CS00); /* clk / 64 */
    TIMSK0 = _BV(OCIE0A);
}

uint32_t clock_ms(void)
{
    uint32_t v;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        v = ticks;
    }
    return v;
}
