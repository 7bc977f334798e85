# One entry point per job; every target installs what it needs first.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# the lock: every package of the tested environment at its version (pip-tools' pip-compile
# from pyproject.toml, `make lock`); installs go through it, so two clones run the same code
LOCK := constraints.txt
FLOORS := .floors-venv

.PHONY: install lock test test-slow test-all test-floors bench confirm headroom lint clean

install: $(STAMP)

$(STAMP): pyproject.toml $(LOCK)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip
	$(BIN)/pip install -c $(LOCK) -e '.[test]'
	touch $(STAMP)

# regenerate the lock after a change of pyproject.toml's dependencies (newest releases that
# satisfy it; torch stays the 2.13.0 CPU build that pyproject pins)
lock:
	$(PYTHON) -m venv .lock-venv
	.lock-venv/bin/pip install --quiet pip-tools
	.lock-venv/bin/pip-compile --quiet --upgrade --extra test --strip-extras \
		--no-emit-index-url --no-emit-find-links --output-file $(LOCK) pyproject.toml

lint: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# two pytest-xdist workers (the 2 cores), each test sent to the worker that is free (the smoke
# sweep's tests, which would share one worker, are slow-marked: tests/conftest.py);
# --durations keeps the slowest tests in sight (the goal for the default suite is 150 s on 2
# cores)
test: install lint
	$(BIN)/pytest -n 2 --dist loadgroup --durations=15

# the end-to-end tests: the smoke sweep and what reads it, a resume after a kill, joblib, a real
# mlflow server, DDP, a fresh venv serving a registered model; and the public recordings' tests
test-slow: install
	$(BIN)/pytest -m slow --durations=10

test-all: install lint
	$(BIN)/pytest -m '' --durations=15

# the floors pyproject.toml states, installed and tested: every direct dependency at its lowest
# allowed release (the ">=" of each; torch stays 2.13.0), the default suite run on them
test-floors:
	rm -rf $(FLOORS)
	$(PYTHON) -m venv $(FLOORS)
	sed -n 's/^ *"\([A-Za-z0-9_.-]*\)>=\([0-9.]*\)[,"].*/\1==\2/p' pyproject.toml > $(FLOORS)/floors.txt
	$(FLOORS)/bin/pip install -c $(FLOORS)/floors.txt -e '.[test]'
	$(FLOORS)/bin/pytest -n 2 --dist loadgroup -q

bench: install
	$(BIN)/chatemg-bench

# the confirmatory study (docs/method.md section 11): four multiruns from one commit joined into
# one sweep (src/chatemg/conf/experiment/confirm.yaml), its report in reports/confirm
DRAWN := synthetic_chatemg,synthetic_jitter,synthetic_persistence,synthetic_repeat,self_balanced
confirm: install
	$(BIN)/chatemg-bench experiment=confirm
	sweep=$$(ls -t multirun | head -1) && \
	CHATEMG_JOIN_SWEEP=$$sweep $(BIN)/chatemg-bench experiment=confirm_session && \
	CHATEMG_JOIN_SWEEP=$$sweep $(BIN)/chatemg-bench experiment=confirm seed=1,2 +cell=$(DRAWN),oracle && \
	CHATEMG_JOIN_SWEEP=$$sweep $(BIN)/chatemg-bench experiment=confirm_session seed=1,2 +cell=$(DRAWN)

# where there is room (src/chatemg/conf/experiment/headroom.yaml): two support budgets, seeds
HEADROOM_SHORT := experiment=headroom_short scenario.support_seconds=1.3
headroom: install
	$(BIN)/chatemg-bench experiment=headroom
	sweep=$$(ls -t multirun | head -1) && \
	CHATEMG_JOIN_SWEEP=$$sweep $(BIN)/chatemg-bench $(HEADROOM_SHORT) && \
	CHATEMG_JOIN_SWEEP=$$sweep $(BIN)/chatemg-bench experiment=headroom seed=1,2 +cell=$(DRAWN),oracle && \
	CHATEMG_JOIN_SWEEP=$$sweep $(BIN)/chatemg-bench $(HEADROOM_SHORT) seed=1,2 +cell=$(DRAWN),oracle

clean:
	rm -rf $(VENV) .lock-venv $(FLOORS) build src/*.egg-info .pytest_cache .ruff_cache
