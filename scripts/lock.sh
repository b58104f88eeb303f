#!/usr/bin/env bash
# Regenerate requirements/runtime.lock and dev.lock from pyproject.toml in a throw-away venv.
set -euo pipefail
cd "$(dirname "$0")/.."
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
python3 -m venv "$tmp/rt" && "$tmp/rt/bin/pip" install -q . && \
  "$tmp/rt/bin/pip" freeze --exclude-editable | grep -v '^lfr' | LC_ALL=C sort > "$tmp/rt.txt"
python3 -m venv "$tmp/dev" && "$tmp/dev/bin/pip" install -q ".[dev]" && \
  "$tmp/dev/bin/pip" freeze --exclude-editable | grep -v '^lfr' | LC_ALL=C sort > "$tmp/dev.txt"
hdr="# Pinned from a resolved install; regenerate with scripts/lock.sh"
{ echo "$hdr"; cat "$tmp/rt.txt"; } > requirements/runtime.lock
{ echo "$hdr"; echo "-r runtime.lock"; LC_ALL=C comm -13 "$tmp/rt.txt" "$tmp/dev.txt"; } > requirements/dev.lock
echo "locks written"
