# The two commands a newcomer types: `make sim` and `make test`.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
LFR := $(VENV)/bin/lfr
STAMP := $(VENV)/.installed-$(shell cat requirements/runtime.lock requirements/dev.lock pyproject.toml | cksum | cut -d' ' -f1)

.PHONY: venv sim test test-stress test-fast lint schemas bench soak fuzz image clean

$(STAMP): requirements/runtime.lock requirements/dev.lock pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements/dev.lock
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps -e .
	rm -f $(VENV)/.installed-*
	touch $@

venv: $(STAMP)

## The simulated pipeline as native processes on loopback (Ctrl-C stops; DURATION=s to bound it).
sim: venv
	$(LFR) sim $(if $(DURATION),--duration $(DURATION))

lint: venv
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy schemas services mcapkit tools tests bench
	$(VENV)/bin/lint-imports --no-cache

## Lint, unit, contract and loopback integration tests, then the compose tests (build the image).
test: lint
	$(PY) -m pytest tests -q -p no:cacheprovider

## The compose fault suite with the host oversubscribed (stress-ng, 2 workers per core), then
## the recorder at full sim rates beside its own hog for 60 s. CI runs it after `make test`.
test-stress: venv
	LFR_FAULT_RESUME_S=20 scripts/with-cpu-hog.sh $(PY) -m pytest tests/compose/test_faults.py -q \
		-p no:cacheprovider
	LFR_STARVED_S=60 $(PY) -m pytest tests/integration/test_recorder_starved.py -q -p no:cacheprovider

test-fast: venv
	$(PY) -m pytest tests -q -m "not compose" -p no:cacheprovider

schemas: venv
	$(PY) -m schemas.export

image:
	scripts/build-image.sh

bench: venv
	for b in bench/bench_*.py; do echo "== $$b"; $(PY) -m bench.$$(basename $$b .py) || exit 1; done

## Coverage-guided fuzzing of both serial codecs (atheris), FUZZ_S seconds each.
fuzz: venv
	$(PY) -m tests.fuzz.fuzz_codecs leptrino -max_total_time=$(or $(FUZZ_S),60)
	$(PY) -m tests.fuzz.fuzz_codecs protocol -max_total_time=$(or $(FUZZ_S),60)

## The sim pipeline at full rates for SOAK_S seconds: RSS growth, drops per key.
soak: venv
	$(PY) -m bench.soak --duration $(or $(SOAK_S),60)

## The follower firmware for the Arduino Mega 2560 (installs avr-gcc if missing; docs/firmware.md).
.PHONY: firmware firmware-test
firmware:
	scripts/install-firmware-deps.sh
	$(MAKE) -C firmware

## The firmware's portable core built with the host gcc and run against firmware/vectors.json.
firmware-test:
	$(MAKE) -C firmware host-test

## The simavr harness that runs the firmware's ELF unmodified (firmware/sim/, docs/firmware.md).
.PHONY: firmware-sim
firmware-sim:
	scripts/install-simavr-deps.sh
	scripts/install-firmware-deps.sh
	$(MAKE) -C firmware/sim

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
