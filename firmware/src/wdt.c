/* wdt.c - hardware watchdog and reset cause.
 *
 * The Mega's stk500v2 bootloader reads MCUSR, clears it and jumps straight to the
 * application after a watchdog reset, so behind the bootloader the application reads
 * MCUSR = 0. Two words in .noinit RAM (not cleared by the C start-up code) keep the cause:
 *   wdt_marker  written by the watchdog interrupt, one period before the watchdog resets;
 *   warm_marker written at every boot: it survives any reset but a power loss.
 * cmd_reset_cause() (command.c) combines them with MCUSR (intact without a bootloader).
 */
#include "wdt.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/wdt.h>

#include "command.h"

#define WDT_MAGIC 0xD06Fu
#define WARM_MAGIC 0x5A17u

static uint16_t wdt_marker __attribute__((section(".noinit")));
static uint16_t warm_marker __attribute__((section(".noinit")));
static uint8_t mcusr_at_boot;

ISR(WDT_vect)
{
    /* The loop missed its kick for 120 ms. Note it and wait here for the reset (the next
     * timeout, 120 ms later): a loop that came back late must not carry on as if healthy. */
    wdt_marker = WDT_MAGIC;
    for (;;)
        ;
}

uint16_t wdt_boot(void)
{
    uint16_t cause;
    mcusr_at_boot = MCUSR;
    MCUSR = 0;
    wdt_disable();
    cause = cmd_reset_cause(mcusr_at_boot, wdt_marker == WDT_MAGIC, warm_marker == WARM_MAGIC);
    wdt_marker = 0;
    warm_marker = WARM_MAGIC;
    return cause;
}

void wdt_start(void)
{
    wdt_reset();
    wdt_enable(WDTO_120MS);
    WDTCSR |= _BV(WDIE); /* interrupt first, then reset (WDE + WDIE) */
}

void wdt_kick(void)
{
    wdt_reset();
}

uint8_t wdt_mcusr(void)
{
    return mcusr_at_boot;
}
