# Two entry points (see README): `make demo` and `make test`.
# Both create .venv in the checkout with Python 3.11 and install the project.
PY ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: setup demo test bench fuzz clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

demo: setup
	$(BIN)/python -m esm.build
	$(BIN)/python -m planner track --track mixed_circuit
	$(BIN)/python -m planner drive --track uturn
	$(BIN)/python -m ocp.report --track uturn

test: setup
	$(BIN)/python -m pytest -q

# Random tracks (issue 22): FUZZ_EXAMPLES closed tracks (and a quarter as many
# open roads and CSV laps), driven and judged; writes out/fuzz/record.json.
FUZZ_EXAMPLES ?= 100
FUZZ_WORKERS ?= $(shell nproc 2>/dev/null || echo 1)
fuzz: setup
	$(BIN)/python -m planner.fuzz --closed $(FUZZ_EXAMPLES) --workers $(FUZZ_WORKERS) --out out/fuzz

bench: setup
	for b in bench/bench_*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf out .pytest_cache .hypothesis
