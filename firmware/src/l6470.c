/* l6470.c - every byte is its own CS frame: CS low, 8 clocks, CS high (the L6470 latches a
 * byte on the rising CS edge; with CS kept low it only shifts bytes through). */
#include "l6470.h"

#include <avr/io.h>
#include <util/delay.h>

#include "board.h"
#include "spi.h"

void l6470_init_pins(void)
{
    BOARD_CS_PORT |= BOARD_CS_MASK;
    BOARD_CS_DDR |= BOARD_CS_MASK;
}

static uint8_t byte(uint8_t motor, uint8_t out)
{
    uint8_t in;
    BOARD_CS_PORT &= (uint8_t)~_BV(BOARD_CS_PIN(motor));
    in = spi_xfer(out);
    BOARD_CS_PORT |= _BV(BOARD_CS_PIN(motor));
    _delay_us(1); /* CS high time between bytes: datasheet tdisCS >= 800 ns */
    return in;
}

void l6470_cmd(uint8_t motor, uint8_t cmd)
{
    byte(motor, cmd);
}

void l6470_set_param(uint8_t motor, uint8_t reg, uint32_t value, uint8_t nbytes)
{
    byte(motor, (uint8_t)(L6470_CMD_SET_PARAM | reg));
    while (nbytes--)
        byte(motor, (uint8_t)(value >> (8 * nbytes))); /* MSB first */
}

uint32_t l6470_get_param(uint8_t motor, uint8_t reg, uint8_t nbytes)
{
    uint32_t v = 0;
    byte(motor, (uint8_t)(L6470_CMD_GET_PARAM | reg));
    while (nbytes--)
        v = v << 8 | byte(motor, 0x00); /* NOPs clock the answer out, MSB first */
    return v;
}

uint16_t l6470_get_status(uint8_t motor)
{
    uint16_t v;
    byte(motor, L6470_CMD_GET_STATUS);
    v = (uint16_t)byte(motor, 0x00) << 8;
    return v | byte(motor, 0x00);
}

void l6470_run(uint8_t motor, uint8_t dir, uint32_t spd)
{
    byte(motor, (uint8_t)(L6470_CMD_RUN | (dir ? 1 : 0)));
    byte(motor, (uint8_t)((spd >> 16) & 0x0F));
    byte(motor, (uint8_t)(spd >> 8));
    byte(motor, (uint8_t)spd);
}
