#!/bin/sh
# Install the AVR toolchain the follower firmware needs (Debian/Ubuntu), only when it is missing.
# Called by `make firmware`; safe to run by hand. Needs root (or sudo) to install.
set -eu
if command -v avr-gcc >/dev/null 2>&1 && command -v avr-size >/dev/null 2>&1 \
    && [ -f /usr/lib/avr/include/avr/io.h ]; then
    echo "install-firmware-deps: avr-gcc found ($(avr-gcc -dumpversion)), nothing to do"
    exit 0
fi
SUDO=""
if [ "$(id -u)" != 0 ]; then
    if command -v sudo >/dev/null 2>&1; then SUDO=sudo; else
        echo "install-firmware-deps: avr-gcc missing and not root (no sudo): install" \
             "gcc-avr avr-libc binutils-avr avrdude yourself" >&2
        exit 1
    fi
fi
if ! command -v apt-get >/dev/null 2>&1; then
    echo "install-firmware-deps: no apt-get; install gcc-avr, avr-libc, binutils-avr, avrdude" >&2
    exit 1
fi
set -x
$SUDO apt-get update
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y --no-install-recommends \
    gcc-avr avr-libc binutils-avr avrdude
