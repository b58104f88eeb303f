/* spi.c - SPI master on PB0..PB3 (board.h). */
#include "spi.h"

#include <avr/io.h>

#include "board.h"

void spi_init(void)
{
    /* SS (PB0) must be an output held high, or a low level on it would drop us to slave */
    BOARD_SPI_PORT |= _BV(BOARD_SPI_SS_PIN);
    BOARD_SPI_DDR |= _BV(BOARD_SPI_SS_PIN) | _BV(BOARD_SPI_SCK_PIN) | _BV(BOARD_SPI_MOSI_PIN);
    BOARD_SPI_DDR &= (uint8_t)~_BV(BOARD_SPI_MISO_PIN);
    SPCR = _BV(SPE) | _BV(MSTR) | _BV(CPOL) | _BV(CPHA) | _BV(SPR0); /* mode 3, fosc/16 */
    SPSR = 0;                                                        /* SPI2X = 0 */
}

uint8_t spi_xfer(uint8_t out)
{
    /* 8 us per byte at 1 MHz (simavr's SPIF timing differs); bounded at ~1.5 ms anyway so
     * a fault cannot hang the loop (the hardware watchdog would then reset the MCU) */
    uint16_t guard = 4000;
    SPDR = out;
    while (!(SPSR & _BV(SPIF)) && --guard)
        ;
    return SPDR;
}
