#!/bin/sh
# Install what the test suite needs beyond the Python venv, only when missing:
# stress-ng, the CPU hog of tests/integration/test_recorder_starved.py (Debian package name;
# without it that test falls back to busy Python processes). Safe to run by hand; needs root
# (or sudo) to install.
set -eu
. "$(dirname "$0")/lib/apt.sh"
if command -v stress-ng >/dev/null 2>&1; then
    echo "install-test-deps: stress-ng $(stress-ng --version 2>/dev/null | head -n 1) found, nothing to do"
    exit 0
fi
apt_install install-test-deps stress-ng
