#!/bin/sh
# Install what the test suite needs beyond the Python venv, only when missing:
# stress-ng, the CPU hog of tests/integration/test_recorder_starved.py (Debian package name;
# without it that test falls back to busy Python processes). Safe to run by hand; needs root
# (or sudo) to install.
set -eu
missing=""
command -v stress-ng >/dev/null 2>&1 || missing="$missing stress-ng"
if [ -z "$missing" ]; then
    echo "install-test-deps: stress-ng $(stress-ng --version 2>/dev/null | head -n 1) found, nothing to do"
    exit 0
fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
echo "install-test-deps: installing$missing"
# Another installer may hold the dpkg lock: wait for it rather than fail.
$SUDO apt-get -o DPkg::Lock::Timeout=300 update -q
# shellcheck disable=SC2086
$SUDO env DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=300 install -y -q \
    --no-install-recommends $missing
