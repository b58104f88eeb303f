/* l6470.h - L6470 dSPIN commands over SPI, one chip select per driver (board.h, port L).
 * Command bytes and register addresses: ST datasheet DocID16737 (command and register maps). */
#ifndef LFR_L6470_H
#define LFR_L6470_H

#include <stdint.h>

#define L6470_REG_ABS_POS 0x01   /* 22 bit, 3 bytes */
#define L6470_REG_SPEED 0x04     /* 20 bit, 3 bytes, read only */
#define L6470_REG_ACC 0x05       /* 12 bit, 2 bytes */
#define L6470_REG_DEC 0x06       /* 12 bit, 2 bytes */
#define L6470_REG_MAX_SPEED 0x07 /* 10 bit, 2 bytes */
#define L6470_REG_STATUS 0x19

#define L6470_CMD_SET_PARAM 0x00
#define L6470_CMD_GET_PARAM 0x20
#define L6470_CMD_RUN 0x50 /* | DIR */
#define L6470_CMD_SOFT_STOP 0xB0
#define L6470_CMD_HARD_STOP 0xB8
#define L6470_CMD_HARD_HIZ 0xA8
#define L6470_CMD_RESET_DEVICE 0xC0
#define L6470_CMD_GET_STATUS 0xD0

void l6470_init_pins(void); /* every CS an output, high */
void l6470_cmd(uint8_t motor, uint8_t cmd);
void l6470_set_param(uint8_t motor, uint8_t reg, uint32_t value, uint8_t nbytes);
uint32_t l6470_get_param(uint8_t motor, uint8_t reg, uint8_t nbytes);
uint16_t l6470_get_status(uint8_t motor); /* GetStatus: also clears the latched flags */
void l6470_run(uint8_t motor, uint8_t dir, uint32_t spd);

#endif
