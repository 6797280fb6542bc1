# famnn: two commands do all the set-up. `make demo` runs the main job,
# `make test` the test suite; both create .venv and install the project.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
DEMO   ?= build/demo
JOBS   ?= 2

.PHONY: demo test test-slow lint clean venv

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/famnn train --out $(DEMO)/model
	for s in static vehicles oscillating complex; do \
	  $(BIN)/famnn run $$s --model $(DEMO)/model --out $(DEMO)/$$s || exit 1; \
	done
	$(BIN)/famnn bench-worlds --model $(DEMO)/model --out $(DEMO)/bench --n 100
	@echo "demo outputs: $(abspath $(DEMO))"

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -n $(JOBS) -m "not slow"

test-slow: $(STAMP)
	$(BIN)/python -m pytest -n $(JOBS) -m slow

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

clean:
	rm -rf build/demo .pytest_cache
