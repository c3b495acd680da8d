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

# Model mismatch sweep (README "Model mismatch sweep"): 3 circuits x 2 starts x
# the plants below (the ideal and lagged references, then the mismatch plants of
# planner/plants); over an hour on 2 cores. Writes out/sweep_mismatch; the same
# command resumes.
MISMATCH_PLANTS ?= ideal,lagged,mismatch_D_m15,mismatch_D_m10,mismatch_D_p10,mismatch_D_p15,mismatch_mass_p10,mismatch_inertia_m15,mismatch_inertia_p15,mismatch_lags_x2,mismatch_dead_time_100ms
.PHONY: mismatch-sweep
mismatch-sweep: setup
	$(BIN)/python -m ocp.sweep --tracks mixed_circuit,../shared/data/tracks/sbmp_circuit.csv,../shared/data/tracks/Oschersleben.csv \
		--starts 2 --straight-starts --plants $(MISMATCH_PLANTS) --out out/sweep_mismatch

# The documentation site (docs/, mkdocs.yml): the docs extra, then a strict
# build (any warning, e.g. a broken link or a missing API object, fails) into site/.
.PHONY: docs
docs: setup
	$(BIN)/python -m pip install --quiet -e '.[docs]'
	NO_MKDOCS_2_WARNING=1 $(BIN)/python -m mkdocs build --strict --site-dir site

bench: setup
	for b in bench/bench_*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf out .pytest_cache .hypothesis
