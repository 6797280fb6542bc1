# famnn: two commands do all the set-up. `make demo` runs the main job,
# `make test` the test suite; both create .venv and install the project.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
DEMO   ?= build/demo
JOBS   ?= 2

.PHONY: demo test test-slow lint clean venv sweep bench formal

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,bench]'
	$(BIN)/python -c 'from famnn.model import kernels; kernels.warm_up()'  # numba's cache (docs/speed.md)
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/famnn train --out $(DEMO)/model
	for s in static vehicles oscillating complex; do \
	  $(BIN)/famnn run $$s --model $(DEMO)/model --out $(DEMO)/$$s || exit 1; \
	done
	$(BIN)/famnn bench-worlds --model $(DEMO)/model --out $(DEMO)/bench --n 100
	$(BIN)/famnn run complex --model $(DEMO)/model --out $(DEMO)/complex-fixed --backend fixed
	$(BIN)/famnn compare complex --model $(DEMO)/model --out $(DEMO)/compare-complex
	$(BIN)/famnn verilog --model $(DEMO)/model --out $(DEMO)/verilog --parallel all
	$(BIN)/famnn synth $(DEMO)/verilog
	$(BIN)/famnn run complex --model $(DEMO)/model --out $(DEMO)/complex-hdl --backend hdl \
	  --hdl-sim verilator --hdl-build $(DEMO)/hil --vcd $(DEMO)/complex-hdl/famnn_hil.vcd
	$(BIN)/famnn compare complex --model $(DEMO)/model --out $(DEMO)/compare-complex-hdl --backend hdl \
	  --hdl-sim verilator --hdl-build $(DEMO)/hil
	cmp $(DEMO)/complex-hdl/trace.csv $(DEMO)/complex-fixed/trace.csv && echo "hdl trace == fixed trace"
	@echo "demo outputs: $(abspath $(DEMO))"

# The full bit-width sweep of docs/fixed-point.md (about 10 minutes on 2 cores).
sweep: $(STAMP)
	test -f $(DEMO)/model/model.json || $(BIN)/famnn train --out $(DEMO)/model
	$(BIN)/famnn sweep-bits --model $(DEMO)/model --out $(DEMO)/sweep --train-seeds 6

# Benchmarks (docs/benchmarks.md), about 13 minutes on 2 cores: speed (medians of 3 runs),
# the area/latency sweep over P x n with its Pareto figure, and the paper's FPGA claim.
bench: $(STAMP)
	test -f $(DEMO)/model/model.json || $(BIN)/famnn train --out $(DEMO)/model
	$(BIN)/famnn bench --model $(DEMO)/model --out $(DEMO)/bench-speed --repeats 3
	$(BIN)/famnn sweep-hw --model $(DEMO)/model --out $(DEMO)/sweep-hw
	$(BIN)/famnn fpga-claim --model $(DEMO)/model --out $(DEMO)/fpga-claim

# Formal proofs (docs/formal.md): the quick set of make test plus the shipped widths, classifiers,
# famnn_nav at P=1 and P=all and the learner at the shipped widths; each with its mutations.
# Writes formal_report.json and .md.
formal: $(STAMP)
	test -f $(DEMO)/model/model.json || $(BIN)/famnn train --out $(DEMO)/model
	$(BIN)/famnn formal --model $(DEMO)/model --out $(DEMO)/formal --full --jobs 2

# The layers of docs/architecture.md: lint-imports checks the contract in pyproject.toml.
test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/lint-imports
	$(BIN)/python -m pytest -n $(JOBS) --dist worksteal -m "not slow" --durations=30

test-slow: $(STAMP)
	$(BIN)/python -m pytest -n $(JOBS) --dist worksteal -m slow

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports
	# pyslang, a strict SystemVerilog front end, on the generated famnn_nav.v and famnn_axi.v
	$(BIN)/python -m pytest -q tests/hw/test_slang.py

clean:
	rm -rf build/demo .pytest_cache
