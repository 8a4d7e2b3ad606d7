# Thin layer over the CLI (python -m benchmark). Creates .venv when missing.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
OUT    ?= results
RUN_ARGS ?=

HDD_CASES := hdd-vcm hdd-vcm-lt hdd-vcm-ht

.PHONY: install run-level1 run-level2 run-level3 run-all run-wafer run-hdd run-hdd-quick run-hdd-check run-limits run-own-model run-robustness check check-algorithm test unit bench list clean report compare readme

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

WAFER_TABLE_I  := --test env-18 --test tone-40 --test tone-53 --test tone-80 --test tone-90
WAFER_TABLE_II := --test pair-18-40 --test pair-40-53 --test pair-53-80 --test pair-80-90

# Chen & Tomizuka (2015) section 4 on the wafer stage (scenarios/wafer.toml): Table I and the 18 Hz
# case with the suite's defaults (n = 1), Table II with n = 2, Fig. 11 with the default and an
# aggressive gain, and the peers afc and yk-fir on the single-tone tests; the runs merge into
# $(OUT)/wafer (summary.csv, summary.md, published.md).
run-wafer: $(STAMP)
	$(PY) -m benchmark run wafer --algorithm baseline --algorithm anbdo-directq $(WAFER_TABLE_I) --out $(OUT) --fresh $(RUN_ARGS)
	$(PY) -m benchmark run wafer --algorithm anbdo-directq --param n=2 --param alpha=0.98 --param prefilter_order=4 $(WAFER_TABLE_II) --out $(OUT) $(RUN_ARGS)
	$(PY) -m benchmark run wafer --algorithm anbdo-directq --param paa=oe --param init_hz=150.0 --test init-53 --out $(OUT) $(RUN_ARGS)
	$(PY) -m benchmark run wafer --algorithm anbdo-directq --param paa=oe --param init_hz=150.0 --param f0_oe=10.0 --test init-53 --out $(OUT) $(RUN_ARGS)
	$(PY) -m benchmark run wafer --algorithm afc --algorithm yk-fir $(WAFER_TABLE_I) --test init-53 --out $(OUT) $(RUN_ARGS)

# Issue 14's reach of the observer's Q designs (benchmark.limits): per simple step of levels 1, 2 and 3,
# the per-tone dampings of a Q frozen at the true tones that meet the published DA and MA, the lowest
# T ratio among them (a Q active from t = 0: no adaptation transient left), the suite's own setting, and
# that setting scored on NOISE_SPREAD phase-randomised surrogates of each test's noise record (how much
# of each number is the record); scored on the tests' own open-loop records without a simulation
# (about 5 min); $(OUT)/limits/<level>-<algorithm>.md. The multi-Q grids are of the Q1 notches, behind
# the suites' Q0 block.
NOISE_SPREAD ?= 40
LIMIT_RUNS := level1:anbdo-multiq:0.85:0.99:0.005 level1:anbdo-directq:0.94:0.99:0.0025 \
              level2:anbdo-multiq:0.56:0.92:0.02 level2:anbdo-directq:0.9:0.99:0.005 \
              level3:anbdo-multiq:0.6:0.92:0.04 level3:anbdo-directq:0.9:0.99:0.01
run-limits: $(STAMP)
	@set -e; for run in $(LIMIT_RUNS); do \
	  set -- $$(echo $$run | tr ':' ' '); \
	  $(PY) -m benchmark limits $$1 --algorithm $$2 --grid $$3:$$4:$$5 --noise-spread $(NOISE_SPREAD) --out $(OUT)/limits/$$1-$$2.md $(LIMIT_ARGS); \
	done

# Issue 14's "own model within 1 dB of the official figures": levels 1-3 of the observers on the
# project's own model and noise ($(OUT)/own-model) and on the own model driven by the official noise
# record ($(OUT)/own-paths), each compared cell by cell with the official-model rows of $(OUT) (run
# run-all first) at 1 dB and 5 %. Needs the official files (--plant-data DIR in RUN_ARGS, or ARB_GIPSA_DIR).
OWN_ALGORITHMS ?= anbdo-multiq anbdo-directq
OWN_METRICS := ga_db da_1_exact_db da_2_exact_db da_3_exact_db ma_exact_db t_ratio_exact max_abs_e ms_up ms_down \
               e2_step1 e2_step2 e2_step3 e2_step4
run-own-model: $(STAMP)
	@set -e; for level in level1 level2 level3; do \
	  for model in own-model own-paths; do \
	    $(PY) -m benchmark run $$level $(OWN_ALGORITHMS:%=--algorithm %) --$$model --out $(OUT)/$$model $(RUN_ARGS); \
	  done; \
	done; \
	for model in own-model own-paths; do \
	  for algorithm in $(OWN_ALGORITHMS); do \
	    echo "== $$algorithm, $$model against the official model"; \
	    for level in level1 level2 level3; do \
	      $(PY) -m benchmark compare $(OUT)/$$level $(OUT)/$$model/$$level --algorithm-a $$algorithm \
	        --algorithm-b $$algorithm --tolerance-db 1 $(OWN_METRICS:%=--metric %); \
	    done; \
	  done; \
	done

# Robustness studies (scenarios/robustness/): levels 1, 2 and 3 on the perturbed active suspension
# (1000, 600 and 400 runs per algorithm) and the HDD loop at room, low and high temperature with random mode shifts; the tables go to
# $(OUT)/<study>/robustness.md (median, 5th / 95th percentiles, fraction meeting the specification).
# The runs use every core (--workers N, or --scheduler tcp://HOST:PORT in RUN_ARGS for a Dask cluster).
run-robustness: $(STAMP)
	$(PY) -m benchmark robustness robustness_level1 --out $(OUT) $(RUN_ARGS)
	$(PY) -m benchmark robustness robustness_level2 --out $(OUT) $(RUN_ARGS)
	$(PY) -m benchmark robustness robustness_level3 --out $(OUT) $(RUN_ARGS)
	$(PY) -m benchmark robustness robustness_hdd --out $(OUT) $(RUN_ARGS)

# Shahsavari, Pan & Horowitz section V.A on the HDD VCM (scenarios/hdd.toml): afc-unknown-plant with
# Table I's parameters on the room-temperature plant and both temperature cases (variants of hdd-vcm),
# RRO alone and with the broadband disturbances, then the same with an 8th-order identified model
# (n_a = 8: the 6.1/6.5 kHz modes that n_A = 5 cannot fit), and that model fitted in relative error
# (identification = comb-relative: the comb fit weighted by 1/|B_hat|); the rows merge into $(OUT)/hdd
# (summary.csv, summary.md, published.md with the seed's numbers beside the measured ones).
# Setting S of the README's HDD section is afc-unknown-plant-v2: the identification that stays within
# 3 dB / 20 deg with the broadband disturbances on (n_a = 8, relative weighting on synchronous averages,
# 3 s of strong high-emphasised excitation, then identification frozen); Table I's alpha and beta.
run-hdd: $(STAMP)
	@set -e; for plant in $(HDD_CASES); do \
	  $(PY) -m benchmark run hdd --algorithm afc-unknown-plant --plant $$plant --out $(OUT) $(RUN_ARGS); \
	  $(PY) -m benchmark run hdd --algorithm afc-unknown-plant --param n_a=8 --plant $$plant --out $(OUT) $(RUN_ARGS); \
	  $(PY) -m benchmark run hdd --algorithm afc-unknown-plant --param n_a=8 --param identification=comb-relative \
	    --plant $$plant --out $(OUT) $(RUN_ARGS); \
	  $(PY) -m benchmark run hdd --algorithm afc-unknown-plant-v2 --plant $$plant --out $(OUT) $(RUN_ARGS); \
	done

# The hdd rows the thresholds check (about 30 s): afc-unknown-plant-v2 on the full 14-s tests, RRO alone
# and with the broadband disturbances, room temperature (make run-hdd runs them on the three cases).
run-hdd-check: $(STAMP)
	$(PY) -m benchmark run hdd --algorithm afc-unknown-plant-v2 --plant hdd-vcm --out $(OUT) $(RUN_ARGS)

# The quick HDD suite (3 s, fast gains) on the three plant cases, for the thresholds (about 30 s).
run-hdd-quick: $(STAMP)
	@set -e; for plant in $(HDD_CASES); do \
	  $(PY) -m benchmark run hdd_quick --algorithm baseline --algorithm afc-unknown-plant --plant $$plant --out $(OUT) $(RUN_ARGS); \
	done

# Regression thresholds (scenarios/thresholds.toml) on the three levels, the wafer suite, hdd_quick and
# the hdd rows of afc-unknown-plant-v2.
check: run-all run-wafer run-hdd-quick run-hdd-check
	$(PY) -m benchmark check level1 level2 level3 wafer hdd_quick hdd --results $(OUT)

# The public conformance checker on one algorithm (make check-algorithm NAME=my-anf-v1), on every
# plant it supports; exit status 1 when a check fails.
NAME ?= baseline
check-algorithm: $(STAMP)
	$(PY) -m benchmark check-algorithm $(NAME)

# The test suite on every core (pytest-xdist; PYTEST_ARGS= runs it in one process).
PYTEST_ARGS ?= -n auto
unit: $(STAMP)
	$(PY) -m pytest -q $(PYTEST_ARGS)

# The README's test command: the test suite, then the regression thresholds (make check).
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

# The README's results block, rewritten from $(OUT)/<suite>/published.md (run the levels first).
readme: $(STAMP)
	$(PY) -m benchmark readme-results --results $(OUT)

clean:
	rm -rf $(OUT)/level1 $(OUT)/level2 $(OUT)/level3 $(OUT)/bench .pytest_cache
