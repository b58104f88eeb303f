#!/usr/bin/env bash
# Build the lfr service image (default tag lfr:dev) from the Dockerfile.
#
# Base image choice, first that applies:
#   1. $LFR_BASE_IMAGE if set (e.g. python:3.11-slim-bookworm where a registry is reachable);
#   2. python:3.11-slim-bookworm if that image is already present locally;
#   3. lfr-base:bookworm, built first with scripts/build-base-image.sh when missing.
# The host's CA bundle goes to build/ca-bundle.crt (gitignored, allow-listed in .dockerignore)
# so pip inside the build verifies TLS the way the host does (DESIGN.md §5).
# Docker's layer cache makes a rebuild with unchanged sources take seconds.
#
# Usage: scripts/build-image.sh [--tag TAG] [-- EXTRA DOCKER BUILD ARGS...]
# Env: LFR_IMAGE (tag, default lfr:dev), LFR_BASE_IMAGE, LFR_CA_BUNDLE.
set -euo pipefail

REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PUBLIC_BASE="python:3.11-slim-bookworm"
LOCAL_BASE="lfr-base:bookworm"
CA_BUNDLE="${LFR_CA_BUNDLE:-/etc/ssl/certs/ca-certificates.crt}"
tag="${LFR_IMAGE:-lfr:dev}"

extra=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --tag) tag="$2"; shift 2 ;;
    --) shift; extra=("$@"); break ;;
    -h | --help) sed -n '2,14p' "$0"; exit 0 ;;
    *) echo "build-image: unknown argument: $1" >&2; exit 2 ;;
  esac
done

log() { echo "build-image: $*" >&2; }

if [[ -n "${LFR_BASE_IMAGE:-}" ]]; then
  base="$LFR_BASE_IMAGE"
elif docker image inspect "$PUBLIC_BASE" >/dev/null 2>&1; then
  base="$PUBLIC_BASE"
else
  base="$LOCAL_BASE"
  LFR_BASE_IMAGE="$LOCAL_BASE" "$REPO_ROOT/scripts/build-base-image.sh"
fi

mkdir -p "$REPO_ROOT/build"
if [[ -r "$CA_BUNDLE" ]]; then
  # cmp first: rewriting an identical file would still be harmless, but skip the work.
  cmp -s "$CA_BUNDLE" "$REPO_ROOT/build/ca-bundle.crt" 2>/dev/null \
    || install -m 0644 "$CA_BUNDLE" "$REPO_ROOT/build/ca-bundle.crt"
else
  rm -f "$REPO_ROOT/build/ca-bundle.crt"
fi

start_s=$SECONDS
previous_id="$(docker image inspect -f '{{.Id}}' "$tag" 2>/dev/null || true)"
log "docker build $tag from $base"
docker build --build-arg "BASE_IMAGE=$base" -t "$tag" "${extra[@]}" "$REPO_ROOT"
current_id="$(docker image inspect -f '{{.Id}}' "$tag")"
if [[ -n "$previous_id" && "$previous_id" != "$current_id" ]]; then
  # Each source change leaves the replaced image dangling (~620 MB apparent, mostly shared
  # layers). Remove just that one; it stays if a container still uses it.
  docker rmi "$previous_id" >/dev/null 2>&1 || log "kept replaced image $previous_id (in use)"
fi
log "built $tag in $((SECONDS - start_s)) s ($(docker image inspect -f '{{.Size}}' "$tag") bytes)"
