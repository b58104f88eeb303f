# lfr follower firmware: Arduino Mega 2560 (ATmega2560 @ 16 MHz), C on avr-libc (no Arduino core).
#
#   make              build/lfr-follower.elf + .hex and the avr-size report (installs the
#                     toolchain first if avr-gcc is missing: ../scripts/install-firmware-deps.sh)
#   make host-test    the portable core (codec, command state machine, conversions) built with
#                     the host gcc and run against vectors.json
#   make flash        avrdude to $(PORT) through the Mega's stk500v2 bootloader
#   make clean
#
# The portable core (PORTABLE) has no AVR include and goes into both builds; the hardware
# shell (HW) only into the ELF.

MCU      := atmega2560
F_CPU    := 16000000UL
BUILD    := build
HOSTDIR  := $(BUILD)/host
PORT     ?= /dev/ttyACM1
PYTHON   ?= python3

PORTABLE := src/protocol.c src/command.c src/control.c
HW       := src/main.c src/uart.c src/spi.c src/twi.c src/l6470.c src/vl53l0x.c src/wdt.c src/clock.c
HEADERS  := $(wildcard src/*.h)

AVR_CC      := avr-gcc
AVR_OBJCOPY := avr-objcopy
AVR_SIZE    := avr-size
AVR_CFLAGS  := -mmcu=$(MCU) -DF_CPU=$(F_CPU) -Os -std=gnu99 -Wall -Wextra -Werror \
               -Wstrict-prototypes -Wshadow -ffunction-sections -fdata-sections \
               -fshort-enums -Isrc
AVR_LDFLAGS := -mmcu=$(MCU) -Wl,--gc-sections

HOST_CC      ?= gcc
SANITIZE     ?= $(shell echo 'int main(void){return 0;}' | \
                  $(HOST_CC) -x c - -fsanitize=address,undefined -o /dev/null 2>/dev/null && \
                  echo -fsanitize=address,undefined -fno-omit-frame-pointer)
HOST_CFLAGS  := -std=c99 -O1 -g -Wall -Wextra -Werror -Wshadow -Wstrict-prototypes \
                -Isrc -I$(HOSTDIR) $(SANITIZE)
TESTS        := test/test_main.c test/test_protocol.c test/test_command.c test/test_control.c

ELF := $(BUILD)/lfr-follower.elf
HEX := $(BUILD)/lfr-follower.hex

.PHONY: all firmware host-test toolchain size flash clean

all firmware: $(HEX) size

toolchain:
	@command -v $(AVR_CC) >/dev/null 2>&1 || ../scripts/install-firmware-deps.sh

$(ELF): $(PORTABLE) $(HW) $(HEADERS) Makefile | toolchain
	@mkdir -p $(BUILD)
	$(AVR_CC) $(AVR_CFLAGS) $(AVR_LDFLAGS) $(PORTABLE) $(HW) -o $@

$(HEX): $(ELF)
	$(AVR_OBJCOPY) -O ihex -R .eeprom $< $@

size: $(ELF)
	$(AVR_SIZE) -A $(ELF) | grep -E '^\.(text|data|bss|noinit) '
	$(AVR_SIZE) --format=berkeley $(ELF)

$(HOSTDIR)/vectors.h: vectors.json tools/vectors_to_c.py
	@mkdir -p $(HOSTDIR)
	$(PYTHON) tools/vectors_to_c.py vectors.json $@

$(HOSTDIR)/test_runner: $(PORTABLE) $(TESTS) $(HEADERS) test/test.h $(HOSTDIR)/vectors.h Makefile
	$(HOST_CC) $(HOST_CFLAGS) $(PORTABLE) $(TESTS) -lm -o $@

host-test: $(HOSTDIR)/test_runner
	$(HOSTDIR)/test_runner

flash: $(HEX)
	avrdude -p $(MCU) -c wiring -P $(PORT) -b 115200 -D -U flash:w:$(HEX):i

clean:
	rm -rf $(BUILD)
