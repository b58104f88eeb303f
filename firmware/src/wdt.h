/* wdt.h - the AVR hardware watchdog and the reset cause of this boot. */
#ifndef LFR_WDT_H
#define LFR_WDT_H

#include <stdint.h>

/* First thing in main: read and clear MCUSR, disable the watchdog (a watchdog reset leaves
 * it running at its shortest period), read the RAM markers. Returns the reset-cause fault
 * bits (PROTO_FAULT_*_RESET). */
uint16_t wdt_boot(void);
/* Interrupt-then-reset mode, 120 ms: the interrupt leaves a RAM marker, the next timeout
 * (120 ms later) resets the MCU. */
void wdt_start(void);
void wdt_kick(void);
uint8_t wdt_mcusr(void); /* MCUSR as read at boot */

#endif
