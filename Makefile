# tmmoe-replication: every table and figure from one DAG of file targets.
#
#   make table1            Table 1 on the embedded SUMO surrogate (PROFILE=fast)
#   make test              the test suite
#   make help              all targets
#
# Variables: PROFILE=smoke|fast|paper (default fast), DATA_DIR, CITYSIM_DIR,
# RESULTS_DIR, JOBS for parallel runs (`make -j 2 table1` works too).

SHELL := /bin/bash
.DEFAULT_GOAL := help
.DELETE_ON_ERROR:

PYTHON_BOOT ?= python3
VENV        := .venv
PY          := $(VENV)/bin/python
TMMOE       := $(VENV)/bin/tmmoe
STAMP       := $(VENV)/.installed

PROFILE     ?= fast
ifeq ($(PROFILE),smoke)
DATA_DIR    ?= data/smoke
SIM_MINUTES ?= 6
else
DATA_DIR    ?= data
SIM_MINUTES ?= 60
endif
ifeq ($(PROFILE),fast)
RESULTS_DIR ?= results
else
RESULTS_DIR ?= results/$(PROFILE)
endif
CITYSIM_DIR ?=
SURROGATE   := $(DATA_DIR)/surrogate

export TF_CPP_MIN_LOG_LEVEL := 2
export PYTHONHASHSEED := 0

# ---------------------------------------------------------------- install
.PHONY: install
install: $(STAMP) ## create .venv and install the package with its test tools

$(STAMP): setup.cfg pyproject.toml requirements-nodeps.txt
	@$(PYTHON_BOOT) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "Python >= 3.11 is required (found %s); set PYTHON_BOOT=python3.11" % sys.version.split()[0])'
	test -x $(PY) || $(PYTHON_BOOT) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	$(PY) -m pip install --quiet --no-deps -r requirements-nodeps.txt
	$(PY) -m replication.check_install
	touch $@

# ---------------------------------------------------------------- data
ifeq ($(strip $(CITYSIM_DIR)),)
SOURCE_DIR  := $(SURROGATE)
SOURCE_DEP  := $(SURROGATE)/.done
else
SOURCE_DIR  := $(CITYSIM_DIR)
SOURCE_DEP  := $(wildcard $(CITYSIM_DIR)/*.csv)
endif
SAMPLES     := $(foreach d,3 6 9,$(DATA_DIR)/samples_$(d)s.npz)

.PHONY: surrogate data
surrogate: $(SURROGATE)/.done ## simulate the SUMO FreewayB surrogate (SIM_MINUTES, default 60)

$(SURROGATE)/.done: $(STAMP) replication/data/surrogate.py
	$(TMMOE) simulate --out $(SURROGATE) --minutes $(SIM_MINUTES)
	touch $@

data: $(DATA_DIR)/.done ## events.csv, samples_{3,6,9}s.npz and the data report (CITYSIM_DIR=dir for real data)

$(DATA_DIR)/.done: $(SOURCE_DEP) $(STAMP) $(wildcard replication/processing/*.py)
	$(TMMOE) data --source $(SOURCE_DIR) --data-dir $(DATA_DIR)
	touch $@

$(SAMPLES) $(DATA_DIR)/events.csv: $(DATA_DIR)/.done

# ---------------------------------------------------------------- tests
.PHONY: test test-all
test: $(STAMP) ## run the test suite (a few minutes on 2 cores; excludes -m slow)
	$(PY) -m pytest -q -m "not slow"

test-all: $(STAMP) ## run every test, including the slow ones
	$(PY) -m pytest -q

# ---------------------------------------------------------------- housekeeping
.PHONY: help clean distclean
help: ## list the targets
	@echo "usage: make TARGET [PROFILE=smoke|fast|paper] [CITYSIM_DIR=dir] [DATA_DIR=dir]"
	@grep -hE '^[a-zA-Z0-9_-]+:.*## ' $(MAKEFILE_LIST) | sed -E 's/^([^:]+):.*## (.*)/  \1\t\2/' | expand -t 18

clean: ## remove results and figures (keeps data and .venv)
	rm -rf results figures/*.png figures/*.pdf

distclean: clean ## remove data and .venv too
	rm -rf data $(VENV)
