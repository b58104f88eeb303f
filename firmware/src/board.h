/* board.h - pin map and bus addresses of the lfr follower (Arduino Mega 2560, ATmega2560 @ 16 MHz).
 *
 * Shared by the firmware and by the simavr harness (firmware/sim/), so the names below are stable.
 * Pure macros: no avr include here, so host code may include it too. Port letters are given as
 * plain tokens (BOARD_*_PORT_LETTER) and as avr-libc register names in the BOARD_*_PORT/DDR/PIN
 * macros, which only expand to registers where <avr/io.h> is included.
 *
 * Macro index
 *   Clock / host link   BOARD_F_CPU, BOARD_UART_BAUD, BOARD_UART_U2X, BOARD_UART_UBRR,
 *                       BOARD_UART_BAUD_ERROR_PPM
 *   SPI                 BOARD_SPI_SS_PIN, BOARD_SPI_SCK_PIN, BOARD_SPI_MOSI_PIN, BOARD_SPI_MISO_PIN
 *                       (bits of port B), BOARD_SPI_MODE, BOARD_SPI_HZ
 *   L6470 chip selects  BOARD_CS_PORT/DDR (port L), BOARD_CS_LEFT_WHEEL_PIN, BOARD_CS_RIGHT_WHEEL_PIN,
 *                       BOARD_CS_LIFT_PIN, BOARD_CS_ARM_PIN, BOARD_CS_OUTRIGGER_PIN,
 *                       BOARD_CS_MASK, BOARD_MOTOR_COUNT, BOARD_MOTOR_* (index = axis)
 *   Outrigger switches  BOARD_SW_PORT/DDR/PIN (port K), BOARD_SW_RETRACTED_PIN, BOARD_SW_DEPLOYED_PIN
 *   I2C                 BOARD_TWI_SCL_PIN, BOARD_TWI_SDA_PIN (port D), BOARD_TWI_HZ, BOARD_TWI_TWBR
 *   VL53L0X             BOARD_XSHUT_PORT/DDR (port A), BOARD_XSHUT_FRONT_PIN .. _RIGHT_PIN,
 *                       BOARD_TOF_COUNT, BOARD_TOF_* (index = protocol order front, back, left,
 *                       right), BOARD_TOF_DEFAULT_ADDR, BOARD_TOF_ADDR_FRONT .. _RIGHT,
 *                       BOARD_TOF_ADDR(i)
 */
#ifndef LFR_BOARD_H
#define LFR_BOARD_H

#define BOARD_F_CPU 16000000UL

/* --- USART0: host link over the Mega's USB bridge (/dev/ttyACM*), 8N1 ----------------------
 * Double speed (U2X0 = 1): UBRR = F_CPU / (8 * baud) - 1 = 16e6 / 921600 - 1 = 16.36 -> 16.
 * Actual baud 16e6 / (8 * 17) = 117647 bd, +2.12 % from 115200 (within the +-2.5 % the AVR
 * receiver tolerates for 8N1 per the ATmega2560 datasheet's error table; the 16U2 USB bridge
 * uses the same divisor, so both ends run at 117647 bd and the error cancels on the Mega). */
#define BOARD_UART_BAUD 115200UL
#define BOARD_UART_U2X 1
#define BOARD_UART_UBRR 16
#define BOARD_UART_BAUD_ERROR_PPM 21267 /* (117647.06 / 115200 - 1) * 1e6 */

/* --- SPI master (port B): L6470 bus ---------------------------------------------------------
 * PB0 is the hardware SS (D53): an output held high so the SPI stays master; it is not a CS. */
#define BOARD_SPI_PORT_LETTER B
#define BOARD_SPI_PORT PORTB
#define BOARD_SPI_DDR DDRB
#define BOARD_SPI_SS_PIN 0   /* PB0 / D53 */
#define BOARD_SPI_SCK_PIN 1  /* PB1 / D52 */
#define BOARD_SPI_MOSI_PIN 2 /* PB2 / D51 */
#define BOARD_SPI_MISO_PIN 3 /* PB3 / D50 */
#define BOARD_SPI_MODE 3     /* CPOL = 1, CPHA = 1 (L6470), MSB first */
#define BOARD_SPI_HZ 1000000UL /* fosc / 16: SPR0 = 1, SPI2X = 0 */

/* --- L6470 chip selects (port L, active low, raised after EVERY byte) ---------------------- */
#define BOARD_CS_PORT_LETTER L
#define BOARD_CS_PORT PORTL
#define BOARD_CS_DDR DDRL
#define BOARD_CS_LEFT_WHEEL_PIN 0  /* PL0 / D49 */
#define BOARD_CS_RIGHT_WHEEL_PIN 1 /* PL1 / D48 */
#define BOARD_CS_LIFT_PIN 2        /* PL2 / D47 */
#define BOARD_CS_ARM_PIN 3         /* PL3 / D46 */
#define BOARD_CS_OUTRIGGER_PIN 4   /* PL4 / D45 */
#define BOARD_CS_MASK 0x1F

/* Motor index used throughout the firmware: index i has its CS on PL<i>. */
#define BOARD_MOTOR_LEFT_WHEEL 0
#define BOARD_MOTOR_RIGHT_WHEEL 1
#define BOARD_MOTOR_LIFT 2
#define BOARD_MOTOR_ARM 3
#define BOARD_MOTOR_OUTRIGGER 4
#define BOARD_MOTOR_COUNT 5
#define BOARD_CS_PIN(motor) (motor)

/* --- Outrigger end switches (port K, active low, internal pull-ups) ------------------------ */
#define BOARD_SW_PORT_LETTER K
#define BOARD_SW_PORT PORTK
#define BOARD_SW_DDR DDRK
#define BOARD_SW_PIN PINK
#define BOARD_SW_RETRACTED_PIN 0 /* PK0 / A8: low = outriggers fully retracted */
#define BOARD_SW_DEPLOYED_PIN 1  /* PK1 / A9: low = outriggers fully deployed */

/* --- I2C / TWI (port D), 400 kHz ------------------------------------------------------------
 * SCL = F_CPU / (16 + 2 * TWBR * prescaler) = 16e6 / (16 + 2 * 12) = 400 kHz (prescaler 1). */
#define BOARD_TWI_SCL_PIN 0 /* PD0 / D21 */
#define BOARD_TWI_SDA_PIN 1 /* PD1 / D20 */
#define BOARD_TWI_HZ 400000UL
#define BOARD_TWI_TWBR 12

/* --- VL53L0X ToF sensors: XSHUT on port A (active low: low holds the sensor in reset) ------- */
#define BOARD_XSHUT_PORT_LETTER A
#define BOARD_XSHUT_PORT PORTA
#define BOARD_XSHUT_DDR DDRA
#define BOARD_XSHUT_FRONT_PIN 0 /* PA0 / D22 */
#define BOARD_XSHUT_BACK_PIN 1  /* PA1 / D23 */
#define BOARD_XSHUT_LEFT_PIN 2  /* PA2 / D24 */
#define BOARD_XSHUT_RIGHT_PIN 3 /* PA3 / D25 */
#define BOARD_XSHUT_MASK 0x0F

/* Sensor index = protocol order (TELEMETRY ranges: front, back, left, right); XSHUT on PA<i>. */
#define BOARD_TOF_FRONT 0
#define BOARD_TOF_BACK 1
#define BOARD_TOF_LEFT 2
#define BOARD_TOF_RIGHT 3
#define BOARD_TOF_COUNT 4
#define BOARD_XSHUT_PIN(tof) (tof)

/* 7-bit addresses. Every VL53L0X boots at 0x29; the firmware assigns these at every boot
 * (register I2C_SLAVE_DEVICE_ADDRESS 0x8A) while the other sensors are held in XSHUT reset. */
#define BOARD_TOF_DEFAULT_ADDR 0x29
#define BOARD_TOF_ADDR_FRONT 0x30
#define BOARD_TOF_ADDR_BACK 0x31
#define BOARD_TOF_ADDR_LEFT 0x32
#define BOARD_TOF_ADDR_RIGHT 0x33
#define BOARD_TOF_ADDR(tof) (0x30 + (tof))

#endif /* LFR_BOARD_H */
