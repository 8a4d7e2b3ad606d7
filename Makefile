# Thin layer over the CLI (python -m benchmark). Creates .venv when missing.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
OUT    ?= results
RUN_ARGS ?=

.PHONY: install run-level1 run-level2 run-level3 run-all check test unit bench list clean report compare

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

install: $(STAMP)

list: $(STAMP)
	$(PY) -m benchmark list

run-level1: $(STAMP)
	$(PY) -m benchmark run level1 --out $(OUT) $(RUN_ARGS)

run-level2: $(STAMP)
	$(PY) -m benchmark run level2 --out $(OUT) $(RUN_ARGS)

run-level3: $(STAMP)
	$(PY) -m benchmark run level3 --out $(OUT) $(RUN_ARGS)

run-all: run-level1 run-level2 run-level3

# Regression thresholds (scenarios/thresholds.toml) on the three levels.
check: run-all
	$(PY) -m benchmark check level1 level2 level3 --results $(OUT)

unit: $(STAMP)
	$(PY) -m pytest -q

# The README's test command: the test suite, then the thresholds on the three levels.
test: unit check

bench: $(STAMP)
	$(PY) -m benchmark.perf --out $(OUT)/bench

# HTML reports (results/<suite>/report.html and results/index.html) of every suite with results,
# drawn from the stored traces (runs.h5); nothing is simulated.
report: $(STAMP)
	$(PY) -m benchmark report --results $(OUT)

# Comparison tables (results/compare/<suite>.csv/.md, overview): every default algorithm on
# every suite it applies to, then the tables (published rows beside the measured ones).
compare: $(STAMP)
	$(PY) -m benchmark compare --tables --run --results $(OUT)

clean:
	rm -rf $(OUT)/level1 $(OUT)/level2 $(OUT)/level3 $(OUT)/bench .pytest_cache
