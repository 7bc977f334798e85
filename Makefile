# One entry point per job; every target installs what it needs first.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install test test-slow test-all bench lint clean

install: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip
	$(BIN)/pip install -e '.[test]'
	touch $(STAMP)

lint: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# two pytest-xdist workers (the 2 cores); --durations keeps the slowest tests in sight (the
# goal for the default suite is 3 minutes on 2 cores)
test: install lint
	$(BIN)/pytest -n 2 --durations=15

test-slow: install
	$(BIN)/pytest -m slow --durations=10

test-all: install lint
	$(BIN)/pytest -m '' --durations=15

bench: install
	$(BIN)/chatemg-bench

clean:
	rm -rf $(VENV) build src/*.egg-info .pytest_cache .ruff_cache
