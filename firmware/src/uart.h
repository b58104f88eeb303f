/* uart.h - USART0 host link: interrupt-driven RX and TX ring buffers, never blocking. */
#ifndef LFR_UART_H
#define LFR_UART_H

#include <stdint.h>

#define UART_RX_SIZE 128 /* power of two; > 2 frames of 44 bytes */
#define UART_TX_SIZE 256 /* power of two; 5 TELEMETRY frames */

typedef struct {
    uint16_t rx_dropped;   /* bytes lost because the RX ring was full */
    uint16_t rx_errors;    /* bytes with a framing error or a hardware overrun before them */
    uint16_t tx_dropped;   /* frames dropped because the TX ring had no room */
} uart_stats_t;

void uart_init(void);
/* Next received byte into *b; 0 when the ring is empty. */
uint8_t uart_read(uint8_t *b);
/* Queue a whole frame, or drop it (counted) when it does not fit: never waits. */
uint8_t uart_write(const uint8_t *data, uint8_t n);
/* 1 once every queued byte has left the ring (used before a deliberate reset only). */
uint8_t uart_tx_empty(void);
void uart_stats(uart_stats_t *out);

#endif
