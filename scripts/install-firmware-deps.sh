#!/bin/sh
# Install the AVR toolchain the follower firmware needs (Debian/Ubuntu), only when it is missing.
# Called by `make firmware`; safe to run by hand. Needs root (or sudo) to install.
set -eu
. "$(dirname "$0")/lib/apt.sh"
if command -v avr-gcc >/dev/null 2>&1 && command -v avr-size >/dev/null 2>&1 \
    && [ -f /usr/lib/avr/include/avr/io.h ]; then
    echo "install-firmware-deps: avr-gcc found ($(avr-gcc -dumpversion)), nothing to do"
    exit 0
fi
apt_install install-firmware-deps gcc-avr avr-libc binutils-avr avrdude
