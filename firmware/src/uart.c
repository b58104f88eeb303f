/* uart.c - USART0 at 115200 bd (U2X0 = 1, UBRR0 = 16: 117647 bd, +2.1 %), 8N1. */
#include "uart.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

#include "board.h"

static volatile uint8_t rx_buf[UART_RX_SIZE];
static volatile uint8_t rx_head, rx_tail; /* head: ISR writes; tail: main reads */
static volatile uint8_t tx_buf[UART_TX_SIZE];
static volatile uint8_t tx_head, tx_tail; /* head: main writes; tail: ISR reads (wraps at 256) */
static volatile uart_stats_t stats;

ISR(USART0_RX_vect)
{
    uint8_t status = UCSR0A;
    uint8_t b = UDR0;
    uint8_t next = (uint8_t)((rx_head + 1) & (UART_RX_SIZE - 1));
    if (status & (_BV(FE0) | _BV(DOR0)))
        stats.rx_errors++;
    if (next == rx_tail) {
        stats.rx_dropped++;
        return;
    }
    rx_buf[rx_head] = b;
    rx_head = next;
}

ISR(USART0_UDRE_vect)
{
    if (tx_tail == tx_head) {
        UCSR0B &= (uint8_t)~_BV(UDRIE0);
        return;
    }
    UDR0 = tx_buf[tx_tail];
    tx_tail = (uint8_t)(tx_tail + 1);
}

void uart_init(void)
{
    UBRR0H = (uint8_t)(BOARD_UART_UBRR >> 8);
    UBRR0L = (uint8_t)BOARD_UART_UBRR;
    UCSR0A = _BV(U2X0);
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00); /* 8N1 */
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

uint8_t uart_read(uint8_t *b)
{
    uint8_t tail = rx_tail;
    if (tail == rx_head)
        return 0;
    *b = rx_buf[tail];
    rx_tail = (uint8_t)((tail + 1) & (UART_RX_SIZE - 1));
    return 1;
}

uint8_t uart_write(const uint8_t *data, uint8_t n)
{
    uint8_t head = tx_head, i;
    uint8_t used = (uint8_t)(head - tx_tail); /* tx_tail may advance meanwhile: only frees room */
    if ((uint16_t)used + n > UART_TX_SIZE - 1) {
        stats.tx_dropped++;
        return 0;
    }
    for (i = 0; i < n; i++)
        tx_buf[(uint8_t)(head + i)] = data[i];
    tx_head = (uint8_t)(head + n);
    UCSR0B |= _BV(UDRIE0);
    return 1;
}

uint8_t uart_tx_empty(void)
{
    return tx_tail == tx_head;
}

void uart_stats(uart_stats_t *out)
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        out->rx_dropped = stats.rx_dropped;
        out->rx_errors = stats.rx_errors;
        out->tx_dropped = stats.tx_dropped;
    }
}
