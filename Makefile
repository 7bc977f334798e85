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

test: install lint
	$(BIN)/pytest

test-slow: install
	$(BIN)/pytest -m slow

test-all: install lint
	$(BIN)/pytest -m ''

bench: install
	$(BIN)/chatemg-bench

clean:
	rm -rf $(VENV) build src/*.egg-info .pytest_cache .ruff_cache
