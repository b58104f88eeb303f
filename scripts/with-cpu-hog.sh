#!/usr/bin/env bash
# Run a command on an oversubscribed host: stress-ng keeps HOG_FACTOR x nproc CPU workers
# busy beside it (default 2x: on 2 cores, 4 workers), and stops when the command ends.
# The hog runs at the default priority, as other work on a robot's computer would.
#
# Usage: scripts/with-cpu-hog.sh COMMAND [ARGS...]
# Env: HOG_FACTOR (workers per core, default 2). Installs stress-ng when missing
# (scripts/install-test-deps.sh).
set -euo pipefail
REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$REPO_ROOT/scripts/install-test-deps.sh" >&2
workers=$(( $(nproc) * ${HOG_FACTOR:-2} ))
stress-ng --cpu "$workers" --cpu-method matrixprod --timeout 4h --quiet &
hog=$!
trap 'kill "$hog" 2>/dev/null || true; wait "$hog" 2>/dev/null || true' EXIT
echo "with-cpu-hog: stress-ng --cpu $workers (pid $hog) beside: $*" >&2
"$@"
