#!/usr/bin/env bash
# Build the local base image `lfr-base:bookworm` without a container registry.
#
# Why: the build and CI machines reach Debian's archive and PyPI but no registry, and their
# Docker engine starts empty, so `FROM python:3.11-slim-bookworm` cannot be pulled. This script
# makes an image that serves our Dockerfile the same way (see docs/containers.md):
#   debootstrap --variant=minbase bookworm  + python3 (3.11), python3-venv, ca-certificates
#   -> trim docs/man/apt lists -> copy the host CA bundle -> docker import.
# Python wheels (numpy, opencv-python-headless, eclipse-zenoh) bundle their own native libraries;
# what they take from the system (glibc, libgcc_s, libstdc++, zlib) is already in minbase, which
# the verify step proves by pip-installing requirements/runtime.lock in the image and importing.
#
# Usage: scripts/build-base-image.sh [--force] [--no-verify]
#   --force      rebuild even if the image exists (default: exit at once when it exists)
#   --no-verify  skip the import check (it pip-installs the runtime lock from PyPI, ~100 MB)
# Env: LFR_BASE_IMAGE (tag, default lfr-base:bookworm), LFR_DEBIAN_MIRROR
#      (default http://deb.debian.org/debian), LFR_CA_BUNDLE (default the host's Debian bundle).
# Needs root (debootstrap, chroot); uses sudo when not root. Installs debootstrap if missing.
set -euo pipefail

IMAGE="${LFR_BASE_IMAGE:-lfr-base:bookworm}"
SUITE="bookworm"
MIRROR="${LFR_DEBIAN_MIRROR:-http://deb.debian.org/debian}"
CA_BUNDLE="${LFR_CA_BUNDLE:-/etc/ssl/certs/ca-certificates.crt}"
PACKAGES="python3,python3-venv,ca-certificates"
REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

force=0
verify=1
for arg in "$@"; do
  case "$arg" in
    --force) force=1 ;;
    --no-verify) verify=0 ;;
    -h | --help) sed -n '2,19p' "$0"; exit 0 ;;
    *) echo "build-base-image: unknown argument: $arg" >&2; exit 2 ;;
  esac
done

log() { echo "build-base-image: $*" >&2; }

if [[ $force -eq 0 ]] && docker image inspect "$IMAGE" >/dev/null 2>&1; then
  log "$IMAGE already exists (use --force to rebuild)"
  exit 0
fi

SUDO=""
if [[ $EUID -ne 0 ]]; then SUDO="sudo"; fi

if ! command -v debootstrap >/dev/null 2>&1 && [[ ! -x /usr/sbin/debootstrap ]]; then
  log "installing debootstrap on the host"
  $SUDO apt-get update -q
  $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -q debootstrap
fi
DEBOOTSTRAP="$(command -v debootstrap || echo /usr/sbin/debootstrap)"

if [[ ! -r "$CA_BUNDLE" ]]; then
  log "CA bundle $CA_BUNDLE not readable; set LFR_CA_BUNDLE"
  exit 1
fi

work="$(mktemp -d "${TMPDIR:-/tmp}/lfr-base.XXXXXX")"
cleanup() { $SUDO rm -rf --one-file-system "$work"; }
trap cleanup EXIT
rootfs="$work/rootfs"

start_s=$SECONDS
log "debootstrap $SUITE ($PACKAGES) from $MIRROR"
$SUDO "$DEBOOTSTRAP" --variant=minbase --include="$PACKAGES" "$SUITE" "$rootfs" "$MIRROR" \
  >"$work/debootstrap.log" 2>&1 || { tail -n 30 "$work/debootstrap.log" >&2; exit 1; }
log "debootstrap done in $((SECONDS - start_s)) s"

# Trim what an image never uses; python:3.11-slim drops the same kinds of files.
$SUDO chroot "$rootfs" apt-get clean
$SUDO rm -rf "$rootfs"/var/lib/apt/lists/* "$rootfs"/var/cache/apt/*.bin \
  "$rootfs"/usr/share/doc/* "$rootfs"/usr/share/man/* "$rootfs"/usr/share/info/* \
  "$rootfs"/var/log/*.log "$rootfs"/var/log/apt/* "$rootfs"/tmp/*
# Keep apt usable for images built FROM this one: give it the same sources as debootstrap used.
echo "deb $MIRROR $SUITE main" | $SUDO tee "$rootfs/etc/apt/sources.list" >/dev/null
# TLS to PyPI/Debian from here verifies only against the host's bundle: ship it in the image.
$SUDO install -m 0644 "$CA_BUNDLE" "$rootfs/etc/ssl/certs/ca-certificates.crt"
# The image gets its own resolv.conf/hosts from Docker at run time.
$SUDO rm -f "$rootfs/etc/resolv.conf" "$rootfs/etc/hostname"

# Import under a candidate tag; only a verified image gets the real tag, so a failed check
# never leaves an image that the idempotency test above would accept next time.
candidate="${IMAGE}-candidate"
log "docker import -> $candidate"
$SUDO tar -C "$rootfs" --numeric-owner -c . | docker import \
  --change 'ENV LANG=C.UTF-8' \
  --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
  --change 'CMD ["python3"]' \
  --message "lfr base: debootstrap --variant=minbase $SUITE + $PACKAGES" \
  - "$candidate" >/dev/null
log "imported in $((SECONDS - start_s)) s total"

if [[ $verify -eq 1 ]]; then
  # Prove the image serves our runtime: a venv from its python3, the pinned lock from PyPI (over
  # the default bridge, verified against the CA bundle shipped above), then import what we use.
  log "verifying: pip install requirements/runtime.lock in a throw-away container"
  docker run --rm -i -v "$REPO_ROOT/requirements/runtime.lock:/runtime.lock:ro" "$candidate" \
    sh -ec 'python3 -m venv /tmp/venv
      /tmp/venv/bin/pip install -q --disable-pip-version-check --no-cache-dir -r /runtime.lock
      /tmp/venv/bin/python -' <<'PY'
import cv2, matplotlib, mcap, numpy, pydantic, pydantic_settings, serial, yaml, zenoh

print("imports ok: cv2", cv2.__version__, "numpy", numpy.__version__, "pydantic", pydantic.VERSION)
config = zenoh.Config.from_json5('{mode: "peer", scouting: {multicast: {enabled: false}}}')
zenoh.open(config).close()
print("zenoh session opened and closed")
PY
  log "verified in $((SECONDS - start_s)) s total"
fi
previous_id="$(docker image inspect -f '{{.Id}}' "$IMAGE" 2>/dev/null || true)"
docker tag "$candidate" "$IMAGE"
docker rmi "$candidate" >/dev/null
if [[ -n "$previous_id" ]]; then
  # A --force rebuild leaves the old image dangling; drop it unless something still uses it.
  docker rmi "$previous_id" >/dev/null 2>&1 || log "kept previous image $previous_id (in use)"
fi
log "done in $((SECONDS - start_s)) s: $IMAGE, $(docker image inspect -f '{{.Size}}' "$IMAGE") bytes"
