# One image for every lfr service: `python -m services.<name>` (see docs/containers.md).
#
# BASE_IMAGE defaults to the public Python image. Machines without a registry build an
# equivalent local base first (scripts/build-base-image.sh -> lfr-base:bookworm) and pass
# --build-arg BASE_IMAGE=lfr-base:bookworm; scripts/build-image.sh does both.
# The base only has to provide python3 (3.11, with venv/ensurepip) and a shell, and apt
# reaching Debian's archive (the firmware stage installs its toolchain with it).
ARG BASE_IMAGE=python:3.11-slim-bookworm

# --- firmware: everything that needs a compiler. The follower's ELF and the simavr harness
# that runs it (sim_follower with SIM_FOLLOWER_FIRMWARE=simavr), and wheels for the locked
# packages PyPI serves only as source (cobs: without a compiler pip would install its slower
# pure-Python fallback). The runtime stage takes the results and needs no toolchain.
FROM ${BASE_IMAGE} AS firmware
RUN apt-get update -q \
    && DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
       gcc-avr avr-libc binutils-avr simavr libsimavr-dev libelf-dev pkg-config gcc libc6-dev make \
       python3-dev \
    && rm -rf /var/lib/apt/lists/*
COPY requirements/runtime.lock build/ca-bundle.cr[t] /tmp/lfr-build/
RUN set -eu; \
    if [ -f /tmp/lfr-build/ca-bundle.crt ]; then export PIP_CERT=/tmp/lfr-build/ca-bundle.crt; fi; \
    python3 -m venv /tmp/wheel-venv; \
    /tmp/wheel-venv/bin/pip wheel --no-deps --no-binary cobs -w /out/wheels \
      "$(grep -E '^cobs==' /tmp/lfr-build/runtime.lock)"; \
    ls /out/wheels/cobs-*-cp3*.whl
COPY firmware /src/firmware
# The harness must build. The firmware is another team's work in progress: without its
# Makefile (or if it does not compile) the image still builds, and sim_follower with
# firmware: simavr then refuses to start with a clear message (no ELF).
RUN set -eu; mkdir -p /out/bin /out/share/lfr; \
    make -C /src/firmware/sim BUILD=/tmp/sim /tmp/sim/lfr-simavr; \
    cp /tmp/sim/lfr-simavr /out/bin/; \
    if [ -f /src/firmware/Makefile ] && make -C /src/firmware; then \
      cp /src/firmware/build/lfr-follower.elf /out/share/lfr/; \
    else echo "firmware stage: NO FIRMWARE ELF in this image" >&2; fi

FROM ${BASE_IMAGE}

# Build-time only: setuptools to build our own package (pyproject requires >=68; the
# ensurepip of Python 3.11 ships 65/66). Pinned so image builds are reproducible.
ARG SETUPTOOLS_VERSION=84.2.1

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_NO_CACHE_DIR=1 \
    VIRTUAL_ENV=/opt/venv \
    PATH=/opt/venv/bin:$PATH \
    LFR_CONFIG_DIR=/app/config

RUN python3 -m venv /opt/venv

# Dependencies before sources so a code change reuses this (large) layer. The lock is
# complete, so --no-deps plus `pip check` fails the build if it ever is not.
# build/ca-bundle.crt is optional (the glob lets it be absent): scripts/build-image.sh puts the
# host's CA bundle there for networks where TLS verifies only against it.
COPY requirements/runtime.lock build/ca-bundle.cr[t] /tmp/lfr-build/
COPY --from=firmware /out/wheels /tmp/lfr-build/wheels
RUN set -eu; \
    if [ -f /tmp/lfr-build/ca-bundle.crt ]; then export PIP_CERT=/tmp/lfr-build/ca-bundle.crt; fi; \
    pip install --no-deps --find-links /tmp/lfr-build/wheels -r /tmp/lfr-build/runtime.lock \
      "setuptools==${SETUPTOOLS_VERSION}"; \
    pip check; \
    python -c "import cobs.cobs._cobs_ext" ; \
    rm -rf /tmp/lfr-build

# The simavr runtime library for the harness (and libelf, its dependency); nothing else of
# the toolchain. Its own layer before the sources, so code changes reuse it.
RUN apt-get update -q \
    && DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends libsimavr2 \
    && rm -rf /var/lib/apt/lists/*
COPY --from=firmware /out/bin /usr/local/bin
COPY --from=firmware /out/share /usr/local/share

RUN groupadd --system --gid 10001 lfr \
    && useradd --system --uid 10001 --gid lfr --home-dir /app --shell /usr/sbin/nologin lfr \
    && install -d -o lfr -g lfr /app /app/recordings
WORKDIR /app
# No ENTRYPOINT: compose gives each service `command: ["python", "-m", "services.<name>"]`.
# The default runs the router, which needs no other service.
CMD ["python", "-m", "services.router"]

# The project: one COPY of the allow-listed context (.dockerignore), a regular (non-editable)
# install of schemas/ and services/, config/ to /app/config, and no sources left behind.
# Few steps on purpose: each legacy-builder step costs ~2 s on this engine's fuse-overlayfs.
COPY . /opt/lfr/src
RUN pip install --no-deps --no-build-isolation /opt/lfr/src \
    && cp -r /opt/lfr/src/config /app/config \
    && rm -rf /opt/lfr

USER lfr
