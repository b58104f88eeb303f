/* clock.h - the firmware's 1 ms clock (Timer0 compare match, 1 kHz). */
#ifndef LFR_CLOCK_H
#define LFR_CLOCK_H

#include <stdint.h>

void clock_init(void);
uint32_t clock_ms(void); /* ms since clock_init, wraps after 49.7 days */

#endif
