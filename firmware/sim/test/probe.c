/* probe.c - a test firmware for the simavr harness, NOT the follower firmware.
 *
 * It runs raw bus operations on command from USART0 (115200 bd, U2X, UBRR 16), so the tests
 * check the harness's board models (L6470 on SPI, VL53L0X on TWI, the port pins) byte by byte.
 * Request and reply: op u8, len u8, len payload bytes. Ops:
 *   'S' cs, bytes...   SPI transfer to driver cs (bit 7: hold CS low across the bytes, a bug
 *                      the model must expose); reply: the bytes read back
 *   'W' addr, bytes... I2C write; reply: 0 ok, 1 no ACK
 *   'R' addr, reg, n   I2C write reg, repeated start, read n; reply: status, n bytes
 *   'A' ddr, port      set DDRA/PORTA (XSHUT); reply: the same
 *   'K'                reply: PINK & 3 (end switches, pulled up)
 * It sends "P" 0 once at boot, so a reset is visible.
 */
#include <avr/io.h>
#include <stdint.h>

static void tx(uint8_t b)
{
    while (!(UCSR0A & (1 << UDRE0)))
        ;
    UDR0 = b;
}

static uint8_t rx(void)
{
    while (!(UCSR0A & (1 << RXC0)))
        ;
    return UDR0;
}

static uint8_t spi(uint8_t b)
{
    SPDR = b;
    while (!(SPSR & (1 << SPIF)))
        ;
    return SPDR;
}

static uint8_t twi_wait(void)
{
    while (!(TWCR & (1 << TWINT)))
        ;
    return TWSR & 0xF8;
}

static uint8_t twi_start(uint8_t sla)
{
    TWCR = (1 << TWINT) | (1 << TWSTA) | (1 << TWEN);
    twi_wait();
    TWDR = sla;
    TWCR = (1 << TWINT) | (1 << TWEN);
    uint8_t s = twi_wait();
    return s == 0x18 || s == 0x40;
}

static void twi_stop(void) { TWCR = (1 << TWINT) | (1 << TWSTO) | (1 << TWEN); }

static uint8_t twi_write(uint8_t b)
{
    TWDR = b;
    TWCR = (1 << TWINT) | (1 << TWEN);
    return twi_wait() == 0x28;
}

static uint8_t twi_read(uint8_t ack)
{
    TWCR = (1 << TWINT) | (1 << TWEN) | (ack ? (1 << TWEA) : 0);
    twi_wait();
    return TWDR;
}

int main(void)
{
    uint8_t buf[64], out[64];
    UCSR0A = 1 << U2X0;
    UBRR0 = 16;
    UCSR0B = (1 << RXEN0) | (1 << TXEN0);
    UCSR0C = (1 << UCSZ01) | (1 << UCSZ00);
    DDRB = 0x07; /* SS, SCK, MOSI out */
    PORTB = 0x01;
    SPCR = (1 << SPE) | (1 << MSTR) | (1 << CPOL) | (1 << CPHA) | (1 << SPR0);
    DDRL = 0x1F;
    PORTL = 0x1F;
    PORTK = 0x03;
    TWBR = 12;
    TWSR = 0;
    tx('P');
    tx(0);
    for (;;) {
        uint8_t op = rx(), len = rx(), n = 0;
        for (uint8_t i = 0; i < len && i < sizeof buf; i++)
            buf[i] = rx();
        if (op == 'S' && len >= 1) {
            uint8_t cs = buf[0] & 0x07, hold = buf[0] & 0x80;
            if (hold)
                PORTL &= ~(1 << cs);
            for (uint8_t i = 1; i < len; i++) {
                if (!hold)
                    PORTL &= ~(1 << cs);
                out[n++] = spi(buf[i]);
                if (!hold)
                    PORTL |= 1 << cs;
            }
            PORTL |= 1 << cs;
        } else if (op == 'W' && len >= 1) {
            uint8_t ok = twi_start((uint8_t)(buf[0] << 1));
            for (uint8_t i = 1; ok && i < len; i++)
                ok = twi_write(buf[i]);
            twi_stop();
            out[n++] = ok ? 0 : 1;
        } else if (op == 'R' && len >= 3) {
            uint8_t ok = twi_start((uint8_t)(buf[0] << 1)) && twi_write(buf[1]);
            ok = ok && twi_start((uint8_t)((buf[0] << 1) | 1));
            out[n++] = ok ? 0 : 1;
            for (uint8_t i = 0; ok && i < buf[2] && n < sizeof out; i++)
                out[n++] = twi_read(i + 1 < buf[2]);
            twi_stop();
        } else if (op == 'A' && len >= 2) {
            DDRA = buf[0];
            PORTA = buf[1];
            out[n++] = buf[0];
            out[n++] = buf[1];
        } else if (op == 'K') {
            out[n++] = PINK & 3;
        }
        tx(op);
        tx(n);
        for (uint8_t i = 0; i < n; i++)
            tx(out[i]);
    }
}
