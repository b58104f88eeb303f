#!/bin/sh
# Install what the simavr harness (firmware/sim/) needs to build and run, only when missing:
# simavr (libsimavr), its headers, libelf and pkg-config (Debian bookworm package names).
# Called by `make firmware-sim`; safe to run by hand. Needs root (or sudo) to install.
# The AVR toolchain itself comes from scripts/install-firmware-deps.sh (`make firmware`).
set -eu
. "$(dirname "$0")/lib/apt.sh"
missing=""
[ -f /usr/include/simavr/sim_avr.h ] || missing="$missing libsimavr-dev"
command -v simavr >/dev/null 2>&1 || missing="$missing simavr"
[ -f /usr/include/libelf.h ] || [ -f /usr/include/libelf/libelf.h ] || missing="$missing libelf-dev"
command -v pkg-config >/dev/null 2>&1 || missing="$missing pkg-config"
if [ -z "$missing" ]; then
    echo "install-simavr-deps: simavr $(dpkg-query -W -f='${Version}' libsimavr-dev 2>/dev/null \
        || echo '?') found, nothing to do"
    exit 0
fi
# shellcheck disable=SC2086 # one word per package
apt_install install-simavr-deps $missing
