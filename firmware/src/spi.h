/* spi.h - SPI master, mode 3, MSB first, 1 MHz (the L6470 bus). */
#ifndef LFR_SPI_H
#define LFR_SPI_H

#include <stdint.h>

void spi_init(void);
/* One byte out, one in: ~8 us at 1 MHz, so polling SPIF is cheaper than an interrupt. */
uint8_t spi_xfer(uint8_t out);

#endif
