# apm: rebuild the aero-propulsive model of a case, stage by stage.
# Targets are the artefact files; each rule lists its inputs, the case YAML and
# the package sources, so make reruns exactly what changed.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
APM    := $(BIN)/apm
CASE   ?= b737-400
CONFIG ?= configs/$(CASE).yaml
# CONFIG given (make all CONFIG=path/to/case.yaml): data anywhere, built by `apm run`
# into build/<file name>/, which skips the stages whose recorded input hashes are unchanged.
ifeq ($(origin CONFIG),file)
OUT    := build/$(CASE)
else
OUT    := build/$(basename $(notdir $(CONFIG)))
endif
PAPER  := $(OUT)/paper
SRC    := pyproject.toml $(shell find apm_cli -name '*.py') $(wildcard configs/ga/*.yaml)
STAMP  := $(VENV)/.installed-stamp
DATA   := datasets/jt9d-7a/thrust.parquet datasets/$(CASE)/climb.parquet \
          datasets/$(CASE)/descent.parquet
DEPS   := $(CONFIG) $(SRC) $(STAMP)
# Held-out scenarios of the case (datasets/<case>/offtable/), predicted by both methods
# into <out>/scenarios/ and shown in the report's Off-table section.
SCENARIO_FILE := $(wildcard datasets/$(CASE)/offtable/scenarios.yaml)
SCENARIO_DATA := $(wildcard datasets/$(CASE)/offtable/*.parquet)
STAGE_FLAGS := --config $(CONFIG) --quiet

.PHONY: all test test-slow datasets bench fleet clean help paper-ga

## all: set up .venv and run every stage for the default case into build/<case>/
ifeq ($(origin CONFIG),file)
all: $(OUT)/report/report.html
else
all: $(STAMP)
	$(APM) run --config $(CONFIG) --out $(OUT) --quiet
endif

## test: set up .venv and run the fast test suite: every stage of both methods on the
##       default case (in a temp folder) and the Table 2 check on it, without the slow tests;
##       two pytest-xdist workers (one per core), each test file on one worker
test: $(STAMP)
	$(BIN)/pytest -q -m "not slow" -n 2 --dist loadfile

## test-slow: the slow tests: dataset regeneration (openap), Dask, the A320 pipeline, a
##            non-editable install running `apm run`, numba == numpy GA kernels (installs
##            the datasets, dask and fast extras)
test-slow: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[datasets,dask,fast,export]'
	$(BIN)/pytest -q -m slow

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $@

# One pipeline per method: improved into $(OUT), paper (the published method,
# the baseline) into $(OUT)/paper.
define pipeline
$(1)/thrust.json: $(DEPS) datasets/jt9d-7a/thrust.parquet
	$(APM) fit-thrust $(STAGE_FLAGS) --method $(2) --out $(1)

$(1)/altitude_climb.json $(1)/altitude_descent.json &: $(DEPS) $(DATA)
	$(APM) fit-altitude $(STAGE_FLAGS) --method $(2) --out $(1)

$(1)/velocity_climb.json $(1)/velocity_descent.json &: $(DEPS) $(DATA)
	$(APM) fit-velocity $(STAGE_FLAGS) --method $(2) --out $(1)

$(1)/drag_points.parquet: $(1)/thrust.json $(1)/altitude_climb.json $(1)/velocity_climb.json
	$(APM) derive-drag --config $(CONFIG) --method $(2) --out $(1)

$(1)/drag.json: $(1)/drag_points.parquet
	$(APM) fit-drag $(STAGE_FLAGS) --method $(2) --out $(1)

$(1)/fuel.json: $(1)/drag.json
	$(APM) fit-fuel $(STAGE_FLAGS) --method $(2) --out $(1)

$(1)/climb_prediction.parquet: $(1)/drag.json $(1)/fuel.json
	$(APM) predict-climb --config $(CONFIG) --method $(2) --out $(1)

$(1)/descent_prediction.parquet: $(1)/drag.json $(1)/altitude_descent.json \
                                 $(1)/velocity_descent.json $(1)/fuel.json
	$(APM) predict-descent $(STAGE_FLAGS) --method $(2) --out $(1)

$(1)/scenarios/summary.json: $(1)/climb_prediction.parquet $(1)/descent_prediction.parquet \
                             $(SCENARIO_FILE) $(SCENARIO_DATA)
	$(APM) predict-climb --config $(CONFIG) --method $(2) --out $(1) --scenario $(SCENARIO_FILE)
	$(APM) predict-descent --config $(CONFIG) --method $(2) --out $(1) --scenario $(SCENARIO_FILE)
endef
$(eval $(call pipeline,$(OUT),improved))
$(eval $(call pipeline,$(PAPER),paper))

# The paper method fitted by the paper's own GA (section 4.1: 20,000 x 20,000 x 50),
# into its own folder; the report shows it as a third column. Hours of CPU: run
# the GA runs on a Dask cluster with EXECUTOR=dask [SCHEDULER=tcp://host:8786].
PAPER_GA         := $(OUT)/paper-ga
PAPER_GA_PROFILE ?= configs/ga/paper.yaml
# `call` expands STAGE_FLAGS into the rules when they are defined, so the GA stages
# of this pipeline alone get the profile and executor flags.
CASE_STAGE_FLAGS := $(STAGE_FLAGS)
STAGE_FLAGS += --profile $(PAPER_GA_PROFILE) \
    $(if $(filter dask,$(EXECUTOR)),--executor dask) $(if $(SCHEDULER),--scheduler $(SCHEDULER))
$(eval $(call pipeline,$(PAPER_GA),paper))
STAGE_FLAGS := $(CASE_STAGE_FLAGS)
$(PAPER_GA)/thrust.json $(PAPER_GA)/altitude_climb.json $(PAPER_GA)/velocity_climb.json: \
    $(PAPER_GA_PROFILE) | $(if $(filter dask,$(EXECUTOR)),$(VENV)/.dask-stamp)

$(VENV)/.dask-stamp: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[dask]'
	touch $@

## paper-ga: the paper method with the paper's GA (PAPER_GA_PROFILE=configs/ga/paper.yaml)
##           into build/<case>/paper-ga/, then the report with it as a third column;
##           EXECUTOR=dask [SCHEDULER=tcp://host:8786] runs the GA runs on Dask
paper-ga: $(OUT)/report/report.html $(PAPER_GA)/climb_prediction.parquet \
          $(PAPER_GA)/descent_prediction.parquet
	$(APM) report --config $(CONFIG) --out $(OUT)

PREDICTIONS := $(OUT)/climb_prediction.parquet $(OUT)/descent_prediction.parquet \
               $(PAPER)/climb_prediction.parquet $(PAPER)/descent_prediction.parquet \
               $(if $(SCENARIO_FILE),$(OUT)/scenarios/summary.json $(PAPER)/scenarios/summary.json)

$(OUT)/report/report.html $(OUT)/report/table2.json &: $(PREDICTIONS) datasets/paper/table2.yaml
	$(APM) report --config $(CONFIG) --out $(OUT)

# Recorded flights of the case (datasets/<case>/flights/*.parquet): apm validate, then the
# report's Recorded flights section (docs/validate.md).
FLIGHTS := $(wildcard datasets/$(CASE)/flights/*.parquet)
VALIDATIONS := $(patsubst datasets/$(CASE)/flights/%.parquet,$(OUT)/validate/%/validate.json,$(FLIGHTS))
$(OUT)/validate/%/validate.json: datasets/$(CASE)/flights/%.parquet $(OUT)/climb_prediction.parquet $(OUT)/descent_prediction.parquet
	$(APM) validate --config $(CONFIG) --out $(OUT) --flight $<
$(OUT)/report/report.html: $(VALIDATIONS)

## datasets: regenerate the bundled tables from openap (installs the [datasets] extra)
datasets: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[datasets]'
	$(BIN)/python datasets/generate.py

## bench: GA benchmark against pymoo, DEAP, PyGAD and scipy, and the paper profile
##        (installs the [bench], [fast] and [dask] extras; ~25 min on 2 cores)
bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[bench,fast,dask]'
	$(BIN)/python bench/ga_bench.py
	$(BIN)/python bench/paper_profile.py
	$(BIN)/python bench/dask_bench.py
	$(BIN)/python bench/predict_bench.py
	$(BIN)/python bench/scenario_bench.py --config $(CONFIG)
	$(BIN)/python bench/ablation.py --config $(CONFIG)
	$(BIN)/python bench/identification.py --pipeline

EXECUTOR  ?=
SCHEDULER ?=
FLEET     ?= $(wildcard configs/*.yaml)

## fleet: rebuild every case in FLEET (both methods) on one executor: EXECUTOR=dask, or SCHEDULER=tcp://host:8786 (implies dask)
fleet: $(STAMP)
	$(if $(filter dask,$(EXECUTOR))$(SCHEDULER),$(BIN)/python -m pip install --quiet -e '.[dask]')
	$(BIN)/python -m apm_cli.fleet $(FLEET) $(if $(EXECUTOR),--executor $(EXECUTOR)) $(if $(SCHEDULER),--scheduler $(SCHEDULER)) --out build

## clean: remove build/ (keeps .venv)
clean:
	rm -rf build

## help: list the targets and the variables
help:
	@grep -E '^## ' $(MAKEFILE_LIST) | sed 's/^## /  /'
	@echo 'variables:'
	@echo '  CASE=name              a bundled case, configs/<name>.yaml (default b737-400)'
	@echo '  CONFIG=path/case.yaml  any case file, data anywhere (all: via apm run, into build/<file name>/)'
	@echo '  FLEET="a.yaml b.yaml"  the cases of make fleet (default configs/*.yaml)'
	@echo '  EXECUTOR=local|dask    where fleet runs the GA (default local)'
	@echo '  SCHEDULER=tcp://host:8786  a Dask scheduler for fleet; implies EXECUTOR=dask'
