#!/usr/bin/env bash
# Run compose with whichever front end this machine has: the `docker compose` plugin (v2)
# if it works, else the standalone `docker-compose` (v1, e.g. 1.29.2). All arguments pass
# through unchanged: scripts/compose.sh up -d, scripts/compose.sh --profile sim logs, ...
#
# Env: LFR_COMPOSE forces a front end ("docker compose" or "docker-compose").
#      COMPOSE_FILE defaults to this repository's compose.yaml, so the script works from any
#      directory (both front ends read COMPOSE_FILE; relative paths in it resolve from the repo).
set -euo pipefail

REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export COMPOSE_FILE="${COMPOSE_FILE:-$REPO_ROOT/compose.yaml}"

if [[ -n "${LFR_COMPOSE:-}" ]]; then
  read -r -a front <<<"$LFR_COMPOSE"
  exec "${front[@]}" "$@"
fi
# `docker compose version` fails (unknown command) when the plugin is absent.
if docker compose version >/dev/null 2>&1; then
  exec docker compose "$@"
fi
if command -v docker-compose >/dev/null 2>&1; then
  exec docker-compose "$@"
fi
echo "compose.sh: neither 'docker compose' (plugin) nor 'docker-compose' is available" >&2
exit 127
