# The simavr harness (lfr-simavr) and its probe ELF, built with the host gcc and avr-gcc.
# From the top level: `make firmware-sim`. Needs scripts/install-simavr-deps.sh's packages.
CC ?= gcc
AVR_CC ?= avr-gcc
BUILD ?= build
CFLAGS ?= -O2 -g -Wall -Wextra -std=gnu11
SIMAVR_CFLAGS := $(shell pkg-config --cflags simavr 2>/dev/null || echo -I/usr/include/simavr)
SIMAVR_LIBS := $(shell pkg-config --libs simavr 2>/dev/null || echo -lsimavr) -lelf -lm

.PHONY: all clean
all: $(BUILD)/lfr-simavr $(BUILD)/probe.elf

$(BUILD)/lfr-simavr: lfr_simavr.c | $(BUILD)
	$(CC) $(CFLAGS) $(SIMAVR_CFLAGS) -o $@ $< $(SIMAVR_LIBS)

# The probe: a tiny firmware that does raw SPI / I2C / port operations on command from the
# UART, so the tests check the board models byte by byte (test/probe.c).
$(BUILD)/probe.elf: test/probe.c | $(BUILD)
	$(AVR_CC) -mmcu=atmega2560 -DF_CPU=16000000UL -Os -Wall -o $@ $<

$(BUILD):
	mkdir -p $@

clean:
	rm -rf $(BUILD)
