# tmmoe-replication: every table and figure from one DAG of file targets.
#
#   make table1            the record's Table 1 on the embedded SUMO surrogate, from store/ (docs/record.md);
#                          make table1 PROFILE=fast: the one-model Table 1 of the fast profile, trained here
#   make test              the test suite (make test-unit: the in-process unit tests only)
#   make help              all targets
#
# Variables: PROFILE (default fast; `make help` lists every profile), DATA_DIR, CITYSIM_DIR
# (real data; outputs then default to data/citysim and results/citysim),
# DATA_ARGS (extra `tmmoe data` options), RESULTS_DIR, JOBS for parallel runs
# (`make -j 2 table1` works too).
# ENGINE=local|ray and RAY_ADDRESS run the runs with `tmmoe runs` (docs/cluster.md).
#
# The DAG, step by step (each step's command, what it reads -> what it writes):
#
#   surrogate  tmmoe simulate       replication/data/surrogate/, freeway_b.py -> data/surrogate/*.csv,
#                                   lane_markings.csv (or CITYSIM_DIR: real CitySim files, read unchanged)
#   data       tmmoe data           the source CSVs -> DATA_DIR/samples_{3,6,9}s{,_causal}.npz, events.csv,
#                                   road.json, figure_vehicles.npz, data_report.{md,json}; remade when
#                                   DATA_DIR/.source changes (replication/processing/signature.py)
#   runs       tmmoe run            samples_{D}s.npz -> RESULTS_DIR/runs/{model}_{D}s_{split}_f{K}.json
#                                   (+ .keras, .predictions.npz, .history.json, .timing.json); the run
#                                   list comes from `make plan` (replication/scheduling/plan.py)
#   baselines  tmmoe baselines      samples_{D}s.npz -> RESULTS_DIR/runs/baselines_{D}s_{split}_f{K}.json
#   table1     tmmoe table1         the runs (+ the data, for the anticipation) -> RESULTS_DIR/table1.*,
#                                   horizons.*, anticipation.*
#   table2     tmmoe table2         the Table 2 runs -> RESULTS_DIR/table2.{csv,md}
#   figures    tmmoe figures        the data and the runs -> FIGURES_DIR/fig*.{png,pdf} (never trains)
#   lookahead  tmmoe lookahead      a profile's Table 1 and its causal twin's -> RESULTS_DIR/lookahead.*
#   diagnosis  tmmoe diagnose       samples_6s.npz (+ the Table 1 runs) -> RESULTS_DIR/diagnosis.*
#   readme     tmmoe readme         results/*.md, data/data_report.md -> README.md, docs/results/
#   equivalence tmmoe equivalence   commit OLD and HEAD, each cloned and its smoke pipeline run ->
#                                   docs/equivalence/OLD-HEAD.md when no output differs
#
# A run depends on its samples file and on the code it executes (RUN_DEPS); the tables and the
# figures on the run files and their own code, so editing a table or a figure redraws it without
# retraining.

SHELL := /bin/bash
.DEFAULT_GOAL := help
.DELETE_ON_ERROR:

PYTHON_BOOT ?= python3
VENV        := .venv
PY          := $(VENV)/bin/python
TMMOE       := $(VENV)/bin/tmmoe
STAMP       := $(VENV)/.installed

# `make table1` and `make table2` with no PROFILE (and no real data) print the record (docs/record.md);
# every other target, and those two with PROFILE= given, use PROFILE (default fast)
PROFILE_GIVEN := $(filter-out undefined,$(origin PROFILE))
PROFILE     ?= fast
CITYSIM_DIR ?=
# another dataset through the same chain: make data SOURCE_FORMAT=highd|ngsim SOURCE_DIR=dir
# (replication/data/sources.py; its own data/, results/ and figures/ directories)
SOURCE_FORMAT ?= auto
ifeq ($(origin SOURCE_DIR),command line)
CITYSIM_DIR := $(SOURCE_DIR)
endif
# 1 where `make table1` / `make table2` print the record: no PROFILE given, the surrogate's data
RECORD_DEFAULT := $(if $(PROFILE_GIVEN),,$(if $(strip $(CITYSIM_DIR)),,1))
# DATA_DIR, RESULTS_DIR, FIGURES_DIR and SIM_MINUTES of PROFILE (real data get
# their own outputs, never mixed with the surrogate's): decided by the profile,
# in replication/profiles.py, which generates this fragment
include replication/profiles.mk
# every profile name, from the generated rows above
PROFILE_NAMES := $(patsubst SURROGATE_DIRS_%,%,$(filter SURROGATE_DIRS_%,$(.VARIABLES)))
# make cannot name a file with a space (or tab) in its path as a target: a directory
# variable holding one is refused before anything runs. CITYSIM_DIR may hold spaces
# (it is only ever quoted, never a target).
NO_SPACE     = $(if $(filter-out 1,$(words x$($(1))x)),$(error $(1)='$($(1))' contains a space, \
               and make cannot name files under it as targets. give a path without spaces (a symlink \
               to that directory will do), or call the tmmoe commands directly: their $(2) takes any path))
$(call NO_SPACE,DATA_DIR,--data-dir)
$(call NO_SPACE,RESULTS_DIR,--results-dir)
$(call NO_SPACE,FIGURES_DIR,--figures-dir)
SURROGATE   := $(DATA_DIR)/surrogate

export TF_CPP_MIN_LOG_LEVEL := 2
export PYTHONHASHSEED := 0

# ---------------------------------------------------------------- install
.PHONY: install
install: $(STAMP) ## create .venv and install the package with SUMO and its test tools

# A venv made before the package depended on `tensorflow` holds tensorflow-cpu:
# it goes first, so that exactly one TensorFlow is installed.
$(STAMP): setup.cfg pyproject.toml
	@$(PYTHON_BOOT) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "Python >= 3.11 is required (found %s); set PYTHON_BOOT=python3.11" % sys.version.split()[0])'
	test -x $(PY) || $(PYTHON_BOOT) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	! $(PY) -m pip show --quiet tensorflow-cpu 2>/dev/null || $(PY) -m pip uninstall --quiet --yes tensorflow-cpu
	$(PY) -m pip install --quiet -e '.[dev,sumo]'
	$(PY) -m replication.tools.check_install
	touch $@

# ---------------------------------------------------------------- data
# $(DATA_DIR)/.source records what the data were made from: the source
# directory, each of its CSVs (name, size, modification time), the processing
# settings (DATA_ARGS, e.g. DATA_ARGS="--implausible drop") and any output that
# is missing. It is rewritten only when that record changes, so `make data`
# re-processes after a change of source, files or settings, or a deleted
# samples file, and does nothing otherwise. Quoted, so CITYSIM_DIR may hold spaces.
DATA_ARGS   ?=
ifeq ($(strip $(CITYSIM_DIR)),)
SOURCE_DIR  := $(SURROGATE)
SOURCE_DEP  := $(SURROGATE)/.done
else
SOURCE_DIR  := $(CITYSIM_DIR)
SOURCE_DEP  :=
endif
# the paper's inputs, and the same windows with causal inputs (the *-causal profiles), from one `tmmoe data`
SAMPLES     := $(foreach d,$(INPUT_LENGTHS),$(DATA_DIR)/samples_$(d)s.npz)
SAMPLES_CAUSAL := $(foreach d,$(INPUT_LENGTHS),$(DATA_DIR)/samples_$(d)s_causal.npz)
PROFILE_SAMPLES := $(if $(filter %-causal,$(PROFILE)),$(SAMPLES_CAUSAL),$(SAMPLES))
DATA_SIG    := $(DATA_DIR)/.source
# every reader (replication/data/formats.py) and the processing chain
DATA_CODE   := $(wildcard replication/processing/*.py replication/data/*.py)
# what DATA_DIR was made from (replication/processing/signature.py): the source folder, the settings,
# each source CSV's size and time, the outputs missing; the data are remade when it changes
SIGNATURE    = $(PY) -m replication.processing.signature --source '$(SOURCE_DIR)' --data-dir '$(DATA_DIR)' \
               --settings='--format $(SOURCE_FORMAT) $(DATA_ARGS)'

.PHONY: surrogate data FORCE
surrogate: $(SURROGATE)/.done ## simulate the SUMO FreewayB surrogate (SIM_MINUTES, default 60)

$(SURROGATE)/.done: $(STAMP) $(wildcard replication/data/surrogate/*.py) replication/data/freeway_b.py \
                   replication/data/citysim_lanes/FreewayBLanes.npy replication/data/lane_markings.py \
                   replication/data/lane_outlines.py \
                   replication/data/line_fit.py
	$(TMMOE) simulate --out $(SURROGATE) --minutes $(SIM_MINUTES)
	touch $@

data: $(DATA_DIR)/.done ## events.csv, samples_{3,6,9}s.npz and the data report (CITYSIM_DIR=dir for real data -> data/citysim)

# Nothing is created for a data directory that does not exist yet (a rejected
# input leaves nothing). A .done made before this record existed (or given by
# hand with ready-made samples) is trusted once: the record is started with
# its time, and from then on every change counts.
$(DATA_SIG): FORCE | $(STAMP)
	@if [ -d '$(DATA_DIR)' ]; then sig="$$($(SIGNATURE))"; \
	  if [ ! -f '$@' ] && [ -f '$(DATA_DIR)/.done' ]; then \
	    printf '%s\n' "$$sig" > '$@' && touch -r '$(DATA_DIR)/.done' '$@'; \
	  elif [ "$$sig" != "$$(cat '$@' 2>/dev/null)" ]; then printf '%s\n' "$$sig" > '$@'; fi; fi

$(DATA_DIR)/.done: $(SOURCE_DEP) $(DATA_SIG) $(STAMP) $(DATA_CODE)
	$(TMMOE) data --source '$(SOURCE_DIR)' --data-dir '$(DATA_DIR)' --format $(SOURCE_FORMAT) $(DATA_ARGS)
	@sig="$$($(SIGNATURE))"; printf '%s\n' "$$sig" > '$(DATA_SIG)'
	touch $@

$(SAMPLES) $(SAMPLES_CAUSAL) $(DATA_DIR)/events.csv $(DATA_DIR)/road.json $(DATA_DIR)/figure_vehicles.npz: $(DATA_DIR)/.done

# ---------------------------------------------------------------- runs and tables
# One result file per (model, D, split, fold) run and per (D, split, fold) of
# the baselines, in $(RESULTS_DIR)/runs/. The run list depends on the profile
# (replication/profiles.py), so it is generated as a make fragment.
# A finished run's file is never redone; an interrupted run resumes from its
# checkpoint; `make -j N table1` runs N at a time (default JOBS, one core each).
JOBS         ?= $(shell nproc 2>/dev/null || echo 2)
RUNS_MK      := $(RESULTS_DIR)/.runs-$(PROFILE).mk
# What a run executes (readme.RUN_KIND_EXCLUDES says the same for the README's provenance check):
# the table code (tables, horizons, anticipation, bootstrap) runs in no run, and the baselines'
# own code (baselines, kalman, idm) in no model run.
TABLE_CODE   := $(addprefix replication/experiments/,tables.py collect.py provenance.py horizons.py anticipation.py \
                bootstrap.py) \
                replication/scheduling/plan.py
LOOKAHEAD_CODE := replication/experiments/lookahead.py# reads two finished Table 1s, runs no step of a run
SCHEDULING_CODE := replication/scheduling/engine.py replication/scheduling/store.py replication/scheduling/identity.py \
                replication/scheduling/record.py# schedules, lists, stores or checks runs, runs no step of one
ANALYSIS_CODE := replication/experiments/diagnosis.py replication/experiments/screen.py# experiments beside the
# protocol and the screen's page (docs/diagnosis.md)
CLAIMS_CODE  := replication/experiments/claims.py replication/experiments/record.py# the claims table and the record's
# pages (docs/claims.md, docs/record.md): read finished runs
GOAL_CODE    := replication/experiments/goal.py# the extension's goal (docs/extension.md): reads finished runs
BASELINE_CODE := $(addprefix replication/experiments/,baselines.py kalman.py idm.py)
RUN_DEPS     := $(STAMP) $(wildcard replication/models/*.py) replication/extension.py \
                $(filter-out $(TABLE_CODE) $(LOOKAHEAD_CODE) $(BASELINE_CODE) $(SCHEDULING_CODE) $(ANALYSIS_CODE) \
                  $(CLAIMS_CODE) $(GOAL_CODE),\
                  $(wildcard replication/experiments/*.py replication/scheduling/*.py))
TABLE_DEPS   := $(STAMP) $(TABLE_CODE)
NO_RUN_GOALS := help install clean distclean test test-unit surrogate data bench readme notebooks status fresh-clone \
                equivalence claims claims-6s claims-length claims-causal claims-table extension extension-table \
                diagnosis lookahead record-table record-runs record-group diagnosis-screen \
                diagnosis-confirm diagnosis-page
# ENGINE=local|ray: the tables' runs are made by `tmmoe runs` first (one Ray task per run with
# ENGINE=ray, on the cluster at RAY_ADDRESS); make then only collects them. Default: make's own -j.
ENGINE       ?=
RAY_ADDRESS  ?=
ENGINE_RUNS   = $(if $(strip $(ENGINE)),$(MAKE) --no-print-directory $(DATA_DIR)/.done && \
                $(TMMOE) runs --profile $(PROFILE) --engine $(ENGINE) $(if $(strip $(RAY_ADDRESS)),--address $(RAY_ADDRESS)) \
                --results-dir $(RESULTS_DIR) --data-dir $(DATA_DIR) $(1),:)
# the jobs of `make table1`: the user's -j if given, else -j $(JOBS)
PARALLEL     = case " $$MAKEFLAGS " in *" -j"*|*jobserver*) ;; *) par="-j $(JOBS)" ;; esac

ifneq ($(filter-out $(NO_RUN_GOALS),$(or $(MAKECMDGOALS),$(.DEFAULT_GOAL))),)
include $(RUNS_MK)
endif

$(RUNS_MK): replication/profiles.py replication/scheduling/plan.py $(STAMP)
	@mkdir -p $(@D)
	$(PY) -m replication.scheduling.plan --profile $(PROFILE) > $@.tmp && mv $@.tmp $@

# the baselines runs also depend on their own code
$(RUNS_BASELINES): $(BASELINE_CODE)

# Table 1 and the field's evaluation beside it (errors at fixed horizons, anticipation before the
# crossing); the anticipation reads the data's events, road and samples (crossing times, validation)
TABLE1_FILES := $(addprefix $(RESULTS_DIR)/,table1.csv table1.md table1_claims.csv horizons.csv horizons.md \
                anticipation.csv anticipation.md anticipation_curve.csv)
$(TABLE1_FILES) &: $(RUNS_TABLE1) $(RUNS_BASELINES) $(TABLE_DEPS) $(PROFILE_SAMPLES) $(DATA_DIR)/events.csv $(DATA_DIR)/road.json
	$(TMMOE) table1 --profile $(PROFILE) --results-dir $(RESULTS_DIR) --data-dir $(DATA_DIR) --quiet

$(RESULTS_DIR)/table2.csv $(RESULTS_DIR)/table2.md &: $(RUNS_TABLE2) $(TABLE_DEPS)
	$(TMMOE) table2 --profile $(PROFILE) --results-dir $(RESULTS_DIR) --quiet

.PHONY: runs baselines table1 table1-stored table2 tables control
runs: $(RUNS_TABLE1) $(RUNS_TABLE2) ## train and evaluate every model run of the profile (RESULTS_DIR/runs/)
baselines: $(RUNS_BASELINES) ## constant velocity/acceleration, ridge, majority class, logistic regression

# Before a table is collected, every finished run's files are checked against the digests its
# result file records (make tracks only the result files): a damaged file stops the target with
# its name and the command that rebuilds the run (replication/scheduling/verify.py).
VERIFY_RUNS   = $(MAKE) --no-print-directory $(STAMP) && \
                $(TMMOE) verify-runs --profile $(PROFILE) --results-dir $(RESULTS_DIR) $(1)

table1: ## no PROFILE: the record's Table 1 from store/, trains nothing -> results/record/; PROFILE=fast: its one-model Table 1
ifeq ($(RECORD_DEFAULT),1)
	@$(MAKE) --no-print-directory record-table TABLE=1
else
	@$(call ENGINE_RUNS,--table table1)
	@$(call VERIFY_RUNS,--table table1)
	@$(MAKE) --no-print-directory table1-stored
endif

# Table 1 without make table1's run checks, for runs that may have come from store/ (make extension): a stored
# TMMOE run has no .keras (the store keeps a model under 1 MB only, replication/scheduling/store.py) and no table
# reads one, so VERIFY_RUNS' model check is left out; `tmmoe table1` checks every file it reads against its run's
# digests
table1-stored: $(STAMP)
	@$(PARALLEL); $(MAKE) --no-print-directory $$par $(RESULTS_DIR)/table1.md
	@cat $(RESULTS_DIR)/table1.md $(RESULTS_DIR)/horizons.md $(RESULTS_DIR)/anticipation.md

table2: ## no PROFILE: the record's Table 2 from store/ -> results/record/; PROFILE=fast: its Table 2 (trained here)
ifeq ($(RECORD_DEFAULT),1)
	@$(MAKE) --no-print-directory record-table TABLE=2
else
	@$(call ENGINE_RUNS,--table table2)
	@$(call VERIFY_RUNS,--table table2)
	@$(PARALLEL); $(MAKE) --no-print-directory $$par $(RESULTS_DIR)/table2.md
	@cat $(RESULTS_DIR)/table2.md
endif

tables: ## Table 1 and Table 2 (one parallel make)
	@$(call ENGINE_RUNS,)
	@$(call VERIFY_RUNS,)
	@$(PARALLEL); $(MAKE) --no-print-directory $$par $(RESULTS_DIR)/table1.md $(RESULTS_DIR)/table2.md
	@cat $(RESULTS_DIR)/table1.md $(RESULTS_DIR)/table2.md

# ---------------------------------------------------------------- claims
# The paper's claims on three models per cell (docs/claims.md): the claims profile's runs, each
# stored in the repository (store/PROFILE/, replication/scheduling/store.py) as soon as it finishes,
# so that a finished run outlives the machine. Before anything trains, every stored run the results
# lack is restored (checked against its digests: a damaged or edited one stops with its name), so a
# clone holding the store trains only what is not stored. Cell groups in order of priority:
#   claims-6s      D = 6 s, random and vehicle split      (PROFILE=claims)
#   claims-length  D = 3 s and 9 s, random split          (PROFILE=claims)
#   claims-causal  D = 6 s, vehicle split, causal inputs  (PROFILE=claims-causal)
CLAIMS      ?= claims
STORE_ROOT  ?= store
CLAIMS_RESULTS_DIR        ?= $(word 2,$(SURROGATE_DIRS_$(CLAIMS)))
CLAIMS_CAUSAL_RESULTS_DIR ?= $(word 2,$(SURROGATE_DIRS_$(CLAIMS)-causal))
EXTENSION   ?= extension
EXTENSION_VARIANTS ?= $(EXTENSION)-lon# the variant without the lateral path (docs/extension.md)
# a run of the claims profiles, and a model run of an extension profile (one with PAPER_RUNS_; their baselines
# runs take seconds) or of the fast Table 1 the extension pairs with (made with STORE_RUNS=1 by
# extension-table), is stored as soon as it finishes
STORE_PUT    = && $(TMMOE) store put $@ --profile $(PROFILE) --store-dir $(STORE_ROOT)/$(PROFILE) --data-dir $(DATA_DIR)
AFTER_RUN    = $(if $(filter $(CLAIMS) $(CLAIMS)-causal,$(PROFILE)), $(STORE_PUT), \
               $(if $(and $(or $(PAPER_RUNS_$(PROFILE)),$(STORE_RUNS)),$(filter-out baselines_%,$(notdir $@))), \
               $(STORE_PUT)))
# the model runs of the cells named in CELLS (e.g. "6s_random 6s_vehicle"); the claims compare models with
# models, so no baselines run is made
CELL_RUNS    = $(foreach c,$(CELLS),$(filter %_$(c)_f0.json %_$(c)_f1.json %_$(c)_f2.json,$(RUNS_TABLE1)))
CLAIMS_RUN   = $(MAKE) --no-print-directory claims-cells PROFILE=$(1) CELLS="$(2)" RESULTS_DIR=$(3)
CLAIMS_BASE  = $(call CLAIMS_RUN,$(CLAIMS),$(1),$(CLAIMS_RESULTS_DIR))
CLAIMS_TWIN  = $(call CLAIMS_RUN,$(CLAIMS)-causal,$(1),$(CLAIMS_CAUSAL_RESULTS_DIR))

.PHONY: claims claims-6s claims-length claims-causal claims-cells claims-table
claims: ## every claims cell group, then the verdicts -> results/claims/claims.{csv,md} (runs kept in store/)
	@$(call CLAIMS_BASE,6s_random 6s_vehicle)
	@$(call CLAIMS_BASE,3s_random 9s_random)
	@$(call CLAIMS_TWIN,6s_vehicle)
	@$(MAKE) --no-print-directory claims-table
claims-6s: ## the claims runs at D = 6 s on both splits (3 models a cell; stored in store/claims/)
	@$(call CLAIMS_BASE,6s_random 6s_vehicle)
claims-length: ## the claims runs at D = 3 s and 9 s on the random split
	@$(call CLAIMS_BASE,3s_random 9s_random)
claims-causal: ## the claims runs at D = 6 s on the vehicle split with causal inputs
	@$(call CLAIMS_TWIN,6s_vehicle)

# one cell group of PROFILE: the data, the stored runs restored, the rest trained (each stored when it finishes)
claims-cells: $(STAMP)
	@$(MAKE) --no-print-directory $(DATA_DIR)/.done
	$(TMMOE) store restore --profile $(PROFILE) --results-dir $(RESULTS_DIR) --store-dir $(STORE_ROOT)/$(PROFILE) \
	  --data-dir $(DATA_DIR)
	@$(PARALLEL); $(MAKE) --no-print-directory $$par $(CELL_RUNS)

# the verdicts from every run there is (the stored ones restored first); trains nothing
claims-table: $(STAMP) ## the claims table from the runs done and stored -> results/claims/claims.{csv,md}
	@$(MAKE) --no-print-directory $(DATA_DIR)/.done
	$(TMMOE) store restore --profile $(CLAIMS) --results-dir $(CLAIMS_RESULTS_DIR) --store-dir $(STORE_ROOT)/$(CLAIMS) \
	  --data-dir $(DATA_DIR)
	$(TMMOE) store restore --profile $(CLAIMS)-causal --results-dir $(CLAIMS_CAUSAL_RESULTS_DIR) \
	  --store-dir $(STORE_ROOT)/$(CLAIMS)-causal --data-dir $(DATA_DIR)
	$(TMMOE) claims --profile $(CLAIMS) --results-dir $(CLAIMS_RESULTS_DIR) \
	  --causal-results-dir $(CLAIMS_CAUSAL_RESULTS_DIR) --quiet
	@cat $(CLAIMS_RESULTS_DIR)/claims.md

# ---------------------------------------------------------------- the record
# The record (docs/record.md): the claims runs and the cells they grow by (replication/scheduling/record.py),
# three models a cell, the baselines beside them, every model run kept in store/. `make table1` and
# `make table2` with no PROFILE restore the stored runs, make the baselines (seconds each) and print the
# record's tables; a missing cell shows as not yet computed, with the target that trains it. RETRAIN=1
# retrains every record run from scratch in results/retrain/ instead (nothing restored, nothing stored).
RETRAIN      ?=
RECORD_MK    := results/.runs-record.mk
RECORD_ROOT  := $(if $(strip $(RETRAIN)),results/retrain,results)
RECORD_RESULTS_claims        ?= $(RECORD_ROOT)/claims
RECORD_RESULTS_claims-causal ?= $(RECORD_ROOT)/claims-causal
RECORD_OUT   ?= $(RECORD_ROOT)/record
RECORD_PROFILES := claims claims-causal
RECORD_PUT    = $(if $(strip $(RETRAIN)),,&& $(TMMOE) store put $@ --profile $(1) --store-dir $(STORE_ROOT)/$(1) \
                --data-dir $(DATA_DIR))
BASELINE_DEPS := $(RUN_DEPS) $(BASELINE_CODE)
GROUP        ?= b c d e f
TABLE        ?= 1
RECORD_RESTORE = for p in $(RECORD_PROFILES); do $(TMMOE) store restore --profile $$p \
                 --results-dir $(RECORD_ROOT)/$$p --store-dir $(STORE_ROOT)/$$p --data-dir $(DATA_DIR) || exit $$?; done

RECORD       ?=
ifneq ($(filter record-table record-group,$(MAKECMDGOALS))$(RECORD),)
include $(RECORD_MK)
endif

$(RECORD_MK): replication/scheduling/record.py replication/scheduling/plan.py replication/profiles.py $(STAMP)
	@mkdir -p $(@D)
	$(PY) -m replication.scheduling.record > $@.tmp && mv $@.tmp $@

.PHONY: record-table record-runs record-group
# TABLE=1|2: the data, the stored runs restored (RETRAIN=1: every record run trained instead), the baselines
record-table: $(STAMP)
	@$(MAKE) --no-print-directory $(DATA_DIR)/.done
	@$(if $(strip $(RETRAIN)),:,$(RECORD_RESTORE))
	@$(PARALLEL); $(MAKE) --no-print-directory $$par RECORD=1 $(RECORD_OUT)/overlap.csv $(RECORD_RUNS_a) \
	  $(if $(strip $(RETRAIN)),$(foreach g,claims $(GROUP),$(RECORD_RUNS_$(g))))
	@$(TMMOE) record --table $(TABLE) --claims-results-dir $(RECORD_RESULTS_claims) \
	  --claims-causal-results-dir $(RECORD_RESULTS_claims-causal) --out-dir $(RECORD_OUT) --store-root $(STORE_ROOT) --quiet
	@cat $(RECORD_OUT)/table$(TABLE).md

# how near the random split's test windows are to training windows (the record's Table 1 shows it)
$(RECORD_OUT)/overlap.csv: $(SAMPLES) replication/experiments/record.py replication/experiments/dataset.py \
                           replication/experiments/splits.py | $(STAMP)
	$(TMMOE) record --overlap --data-dir $(DATA_DIR) --out-dir $(RECORD_OUT)

record-runs: $(STAMP) ## train the record's missing runs group by group (GROUP=b: one group; docs/record.md), each stored in store/ as it finishes
	@$(MAKE) --no-print-directory $(DATA_DIR)/.done
	@$(RECORD_RESTORE)
	@$(PARALLEL); for g in $(GROUP); do $(MAKE) --no-print-directory $$par record-group G=$$g || exit $$?; done

record-group: $(RECORD_RUNS_$(G))

# ---------------------------------------------------------------- the extension (not the paper's)
# tmmoe-cv and lstm-cv (docs/extension.md): the paper's networks with a linear path from the last observed
# step, under the fast protocol on both processings, each model run stored in store/PROFILE/ as it
# finishes (restored before anything trains); their goal is decided against ridge and the paper's models
# of the fast Table 1s (made first if missing), window by window.
EXTENSION_PAPER = $(PAPER_RUNS_$(PROFILE))
# the results directory of profile $(1) (the real dataset's with CITYSIM_DIR= or SOURCE_DIR=)
RESULTS_OF = $(word 2,$(if $(strip $(CITYSIM_DIR)),$($(REAL_SOURCE)_DIRS_$(1)),$(SURROGATE_DIRS_$(1))))
EXTENSION_PAPER_DIR = $(call RESULTS_OF,$(EXTENSION_PAPER))
EXTENSION_PROFILES = $(foreach p,$(EXTENSION) $(EXTENSION_VARIANTS),$(p) $(p)-causal)
EXTENSION_SUMMARY = $(call RESULTS_OF,$(EXTENSION))/goal-summary.md
# the stored runs of the extension PROFILE and of the fast profile it pairs with, restored before anything trains
EXTENSION_RESTORE = $(TMMOE) store restore --profile $(PROFILE) --results-dir $(RESULTS_DIR) --data-dir $(DATA_DIR) \
  --store-dir $(STORE_ROOT)/$(PROFILE) && $(TMMOE) store restore --profile $(EXTENSION_PAPER) --data-dir $(DATA_DIR) \
  --results-dir $(EXTENSION_PAPER_DIR) --store-dir $(STORE_ROOT)/$(EXTENSION_PAPER)
.PHONY: extension extension-table extension-goal extension-goal-one extension-summary
extension: ## the extension models (not the paper's) and the variant, both processings -> results/extension*/table1.md, goal.md
	@for p in $(EXTENSION_PROFILES); do $(MAKE) --no-print-directory extension-table PROFILE=$$p || exit $$?; done
	@$(MAKE) --no-print-directory extension-summary

extension-goal: ## the goal from the stored runs, the cells not yet computed named; trains no network -> results/extension*/goal.md
	@for p in $(EXTENSION_PROFILES); do $(MAKE) --no-print-directory extension-goal-one PROFILE=$$p || exit $$?; done
	@$(MAKE) --no-print-directory extension-summary

extension-summary: $(STAMP) ## every extension profile's goal on one page, from the runs there are -> results/extension/goal-summary.md
	$(TMMOE) extension-summary $(foreach p,$(EXTENSION_PROFILES),--goal $(p) $(call RESULTS_OF,$(p)) \
	  $(call RESULTS_OF,$(PAPER_RUNS_$(p)))) --out $(EXTENSION_SUMMARY) > /dev/null
	@cat $(EXTENSION_SUMMARY)

# one processing: the stored runs restored, the baselines runs made (ridge; no network, about 1.5 min each), the goal
extension-goal-one: $(STAMP)
	@test -n "$(EXTENSION_PAPER)" || { echo "error: extension-goal-one needs an extension PROFILE (e.g. PROFILE=extension)"; exit 2; }
	@$(MAKE) --no-print-directory $(DATA_DIR)/.done
	@$(PARALLEL); $(MAKE) --no-print-directory $$par $(RUNS_BASELINES)
	$(EXTENSION_RESTORE)
	$(TMMOE) extension --profile $(PROFILE) --results-dir $(RESULTS_DIR) --paper-results-dir $(EXTENSION_PAPER_DIR) \
	  --allow-missing > /dev/null

# one processing: the stored runs restored (the extension's and the fast Table 1's it pairs with), Table 1 of
# the extension profile, the fast Table 1 (its model runs stored as each finishes), the goal
extension-table: $(STAMP)
	@test -n "$(EXTENSION_PAPER)" || { echo "error: extension-table needs an extension PROFILE (e.g. PROFILE=extension)"; exit 2; }
	@$(MAKE) --no-print-directory $(DATA_DIR)/.done
	$(EXTENSION_RESTORE)
	@$(MAKE) --no-print-directory table1-stored PROFILE=$(PROFILE)
	@$(MAKE) --no-print-directory table1-stored PROFILE=$(EXTENSION_PAPER) STORE_RUNS=1
	$(TMMOE) extension --profile $(PROFILE) --results-dir $(RESULTS_DIR) --paper-results-dir $(EXTENSION_PAPER_DIR)
	@cat $(RESULTS_DIR)/goal.md

# What the inputs' look-ahead is worth, per model: PROFILE's Table 1 against its causal twin's
# (replication/experiments/lookahead.py), from both tables' saved predictions; never trains.
CAUSAL_RESULTS_DIR ?= $(word 2,$(if $(strip $(CITYSIM_DIR)),$($(REAL_SOURCE)_DIRS_$(PROFILE)-causal),$(SURROGATE_DIRS_$(PROFILE)-causal)))
# (a missing table or run stops the command with the make command that makes it)
$(RESULTS_DIR)/lookahead.csv $(RESULTS_DIR)/lookahead.md &: $(TABLE_DEPS) $(LOOKAHEAD_CODE) \
                    $(wildcard $(RESULTS_DIR)/table1.md $(CAUSAL_RESULTS_DIR)/table1.md)
	$(TMMOE) lookahead --profile $(PROFILE) --results-dir $(RESULTS_DIR) --causal-results-dir $(CAUSAL_RESULTS_DIR)

.PHONY: lookahead
lookahead: $(RESULTS_DIR)/lookahead.md ## PROFILE's Table 1 against PROFILE-causal's (after both make table1) -> RESULTS_DIR/lookahead.{csv,md}

.PHONY: status
# Why ridge wins longitudinally (docs/diagnosis.md): its own small trainings on the Table 1 partition
# (D = 6 s, vehicle split, fold 0), beside the Table 1 runs if they are there; minutes on two cores.
DIAG_ARGS ?= --duration 6 --split vehicle --fold 0
$(RESULTS_DIR)/diagnosis.md: $(STAMP) $(PROFILE_SAMPLES) replication/experiments/diagnosis.py
	$(TMMOE) diagnose --profile $(PROFILE) --data-dir $(DATA_DIR) --results-dir $(RESULTS_DIR) $(DIAG_ARGS)

.PHONY: diagnosis
diagnosis: $(RESULTS_DIR)/diagnosis.md ## the experiments behind docs/diagnosis.md -> RESULTS_DIR/diagnosis.{csv,md}
	@cat $<

# Why TMMOE loses to the LSTM longitudinally (docs/diagnosis.md): each diagnosis profile's TMMOE at 6 s on the
# random split, folds SCREEN_FOLDS (default 0; the references of folds 1 and 2 come from diag-reference), each
# stored as it finishes; then the page, against the fast LSTM of the same fold. DIAG: the variants to train.
# SCREEN_INPUTS=causal: their causal twins at 6 s on the vehicle split, against the fast-causal LSTM.
DIAG          ?= $(filter-out %-reference %$(CONFIRM_SUFFIX),$(filter diag-%,$(filter-out %-causal,$(PROFILE_NAMES))))
SCREEN_FOLDS  ?= 0
SCREEN_INPUTS ?= paper
CONFIRM_SUFFIX = -claims
SCREEN_TWIN    = $(if $(filter causal,$(SCREEN_INPUTS)),-causal)
SCREEN_CELL    = $(if $(filter causal,$(SCREEN_INPUTS)),6s_vehicle,6s_random)
SCREEN_RUN     = $(MAKE) --no-print-directory PROFILE=$(1) STORE_RUNS=1 \
                 $(foreach k,$(2),$(foreach m,$(3),$(call RESULTS_OF,$(1))/runs/$(m)_$(4)_f$(k).json))
# a variant trained under another schedule than fast's has its own LSTM trained the same way, VARIANT-reference
# (REFERENCES_OF in replication/profiles.py): the screen and the confirmation train it beside the variant
OWN_LSTM       = $(filter $(addsuffix -reference,$(1)),$(PROFILE_NAMES))
# every profile the page reads: fast and its causal twin, the claims LSTM, each diagnosis, its twin and its
# confirmation on the claims protocol
DIAG_ALL       = $(filter diag-%,$(PROFILE_NAMES))
SCREEN_STORED  = fast fast-causal $(CLAIMS) $(DIAG_ALL)
STORE_RESTORE  = $(TMMOE) store restore --profile $(1) --results-dir $(call RESULTS_OF,$(1)) --data-dir $(DATA_DIR) \
                 --store-dir $(STORE_ROOT)/$(1)
.PHONY: diagnosis-screen diagnosis-confirm diagnosis-page
diagnosis-screen: $(STAMP) ## train the diagnosis variants (DIAG=, SCREEN_FOLDS=, SCREEN_INPUTS=paper|causal), then the page
	@$(MAKE) --no-print-directory $(DATA_DIR)/.done
	$(call STORE_RESTORE,fast$(SCREEN_TWIN))
	@$(foreach p,$(addsuffix $(SCREEN_TWIN),$(DIAG) $(if $(filter-out 0,$(SCREEN_FOLDS)),diag-reference)),\
	  $(call STORE_RESTORE,$(p)) &&) true
	@$(foreach p,$(DIAG),$(call SCREEN_RUN,$(p)$(SCREEN_TWIN),$(SCREEN_FOLDS),tmmoe,$(SCREEN_CELL)) &&) true
	@$(foreach p,$(call OWN_LSTM,$(DIAG)),$(call STORE_RESTORE,$(p)$(SCREEN_TWIN)) && \
	  $(call SCREEN_RUN,$(p)$(SCREEN_TWIN),$(SCREEN_FOLDS),lstm,$(SCREEN_CELL)) &&) true
	@$(if $(filter-out 0,$(SCREEN_FOLDS)),$(call SCREEN_RUN,diag-reference$(SCREEN_TWIN),$(filter-out 0,\
	  $(SCREEN_FOLDS)),tmmoe lstm,$(SCREEN_CELL)),true)
	@$(MAKE) --no-print-directory diagnosis-page

# CONFIRM: the variant that explains the gap, confirmed on the claims protocol (every window) at 6 s on the
# random split, folds 0-2, each run stored as it finishes and paired with the stored claims LSTM
CONFIRM       ?=
diagnosis-confirm: $(STAMP) ## a variant on the claims protocol, 3 folds, stored (CONFIRM=diag-...), then the page
	@test -n "$(CONFIRM)" || { echo "make diagnosis-confirm: name the variant, e.g. CONFIRM=diag-fixed-sigma" \
	  "(make help; docs/diagnosis.md)" >&2; exit 2; }
	@$(MAKE) --no-print-directory $(DATA_DIR)/.done
	$(call STORE_RESTORE,$(CLAIMS))
	$(call STORE_RESTORE,$(CONFIRM)$(CONFIRM_SUFFIX))
	@$(call SCREEN_RUN,$(CONFIRM)$(CONFIRM_SUFFIX),0 1 2,tmmoe,6s_random)
	@$(foreach p,$(call OWN_LSTM,$(CONFIRM)),$(call STORE_RESTORE,$(p)$(CONFIRM_SUFFIX)) && \
	  $(call SCREEN_RUN,$(p)$(CONFIRM_SUFFIX),0 1 2,lstm,6s_random) &&) true
	@$(MAKE) --no-print-directory diagnosis-page

diagnosis-page: $(STAMP) ## the diagnosis page from the stored and finished runs, trains nothing -> results/diagnosis-screen/, its curves -> docs/gallery/
	@$(MAKE) --no-print-directory $(DATA_DIR)/.done
	@$(foreach p,$(SCREEN_STORED),$(call STORE_RESTORE,$(p)) >/dev/null &&) true
	$(TMMOE) screen --quiet
	@if [ -f figures/diagnosis-screen/loss_curves.png ]; then \
	  cp figures/diagnosis-screen/loss_curves.png docs/gallery/diagnosis_loss_curves.png; fi
	@cat results/diagnosis-screen/screen.md

.PHONY: plan
plan: $(RUNS_MK) ## print the run rules of PROFILE (the generated make fragment: every run file and its command)
	@cat $(RUNS_MK)

status: $(STAMP) ## runs done / running / missing of PROFILE in RESULTS_DIR, with an ETA (while make table1 runs)
	@$(TMMOE) status --profile $(PROFILE) --results-dir $(RESULTS_DIR)

control: ## under-training control: one fast run trained 3x longer (after make table1) -> results/control/convergence.md
	@$(MAKE) --no-print-directory table1 PROFILE=control
	$(TMMOE) control --fast-results $(RESULTS_DIR) $(if $(strip $(CITYSIM_DIR)),--citysim)

# ---------------------------------------------------------------- figures
# One PNG and one PDF per figure in $(FIGURES_DIR), each redrawn only when a
# file it reads changes (data -> runs -> figures). Figs. 10 to 16 read the runs
# of FIG_SPLIT / FIG_FOLD at D = 6 s, which `make table1` writes, so
# `make figures` after `make table1` redraws without training. Figs. 6 to 9
# read what `make data` saved for them, never the trajectory files.
# FIGURES_DIR is build output (untracked); the README's gallery is docs/gallery/.
FIG_SPLIT    ?= random
FIG_FOLD     ?= 0
# the figure rules: what each figure reads is declared once, in
# replication/plots/make_figures.py (FIGURES), and generated as a make fragment
FIGURES_MK   := $(RESULTS_DIR)/.figures-$(FIG_SPLIT)-f$(FIG_FOLD).mk
FIG_CODE     := $(STAMP) replication/plots/style.py replication/plots/inputs.py replication/plots/make_figures.py
FIGURE        = $(TMMOE) figures --profile $(PROFILE) --data-dir $(DATA_DIR) \
                --results-dir $(RESULTS_DIR) --figures-dir $(FIGURES_DIR) \
                --split $(FIG_SPLIT) --fold $(FIG_FOLD) --only

ifneq ($(filter-out $(NO_RUN_GOALS),$(or $(MAKECMDGOALS),$(.DEFAULT_GOAL))),)
include $(FIGURES_MK)
endif

$(FIGURES_MK): replication/plots/make_figures.py replication/plots/inputs.py replication/scheduling/plan.py $(STAMP)
	@mkdir -p $(@D)
	$(PY) -m replication.plots.make_figures --split $(FIG_SPLIT) --fold $(FIG_FOLD) > $@.tmp && mv $@.tmp $@

.PHONY: figures gallery
figures: ## Figs. 6-13 of the paper and four extras (PNG + PDF) -> FIGURES_DIR (figures/, figures/PROFILE)
	@$(PARALLEL); $(MAKE) --no-print-directory $$par $(FIGURE_FILES)
	@ls -1 $(FIGURES_DIR)/*.png

gallery: ## copy the PNGs of `make figures` (fast profile) into docs/gallery/, the README's figures
	@test "$(PROFILE)" = fast || { echo "the gallery shows the fast profile: make gallery PROFILE=fast" >&2; exit 2; }
	@$(PARALLEL); $(MAKE) --no-print-directory $$par $(FIGURE_FILES)
	cp $(filter %.png,$(FIGURE_FILES)) docs/gallery/

# ---------------------------------------------------------------- README
.PHONY: fresh-clone lint
FRESH_DIR    ?= /tmp/tmmoe-fresh
FRESH_TARGET ?= table1
fresh-clone: $(STAMP) ## time `make FRESH_TARGET` (table1) in a fresh clone of HEAD at FRESH_DIR -> results/fresh_clone_FRESH_TARGET.md
	$(TMMOE) fresh-clone --dir $(FRESH_DIR) --target $(FRESH_TARGET)

.PHONY: equivalence
EQUIV_DIR    ?= /tmp/tmmoe-equivalence
equivalence: $(STAMP) ## whether commit OLD and HEAD make the same results (smoke pipeline in a clone of each) -> docs/equivalence/
	@test -n "$(OLD)" || { echo "error: name the commit to compare with HEAD: make equivalence OLD=<commit>"; exit 2; }
	$(TMMOE) equivalence --old $(OLD) --dir $(EQUIV_DIR)

.PHONY: readme
README_ONLY ?=
readme: $(STAMP) ## copy the results/*.md named in README.md and docs/ to docs/results/ and refresh those sections (README_ONLY=results/claims/claims.md: that one only)
	$(TMMOE) readme $(foreach s,$(README_ONLY),--only $(s))

# ---------------------------------------------------------------- benchmark
.PHONY: bench
bench: $(STAMP) ## training throughput of TMMOE and LSTM, inference latency, processing wall time, paper-profile estimate
	$(TMMOE) bench --data-dir $(DATA_DIR)

# ---------------------------------------------------------------- notebooks
# JupyterLab from the venv (the `notebooks` extra, installed on first use) on
# notebooks/, with the paths of this PROFILE as absolute paths: the kernels
# run in notebooks/, and the notebooks resolve what they are given against the
# repository root anyway (replication.tools.notebook).
NB_STAMP     := $(VENV)/.notebooks
NB_PORT      ?= 8888
NB_ROOT       = $(if $(filter 0,$(shell id -u)),--allow-root)# JupyterLab refuses root without it

$(NB_STAMP): $(STAMP)
	$(PY) -m pip install --quiet -e '.[notebooks]'
	touch $@

.PHONY: notebooks
notebooks: $(NB_STAMP) ## JupyterLab on notebooks/ for PROFILE's data and results (NB_PORT, default 8888)
	TMMOE_PROFILE=$(PROFILE) DATA_DIR=$(abspath $(DATA_DIR)) RESULTS_DIR=$(abspath $(RESULTS_DIR)) \
	SOURCE_DIR="$$(realpath -ms -- '$(SOURCE_DIR)')" FIG_SPLIT=$(FIG_SPLIT) FIG_FOLD=$(FIG_FOLD) \
	$(VENV)/bin/jupyter lab --ServerApp.root_dir=notebooks --port=$(NB_PORT) $(NB_ROOT) $(NB_ARGS)

# ---------------------------------------------------------------- tests
# make test spreads the tests over TEST_JOBS pytest-xdist workers, one test module
# (or the modules sharing a fixture) per unit of work (tests/conftest.py);
# TEST_JOBS=0 runs them all in one process
TEST_JOBS    ?= $(JOBS)
.PHONY: test test-unit
test: lint ## the lint, then the whole test suite: unit, e2e and slow tests, TEST_JOBS at a time (markers: pyproject.toml)
	$(PY) -m pytest -q -n $(TEST_JOBS) --dist loadgroup --no-loadscope-reorder --durations=15

lint: $(STAMP) ## ruff on the package and the tests (pycodestyle, pyflakes; configuration in pyproject.toml)
	$(VENV)/bin/ruff check replication tests

test-unit: $(STAMP) ## the in-process unit tests only (pytest -m unit)
	$(PY) -m pytest -q -m unit

# ---------------------------------------------------------------- housekeeping
.PHONY: help clean distclean
help: ## list the targets
	@echo "usage: make TARGET [PROFILE=name] [CITYSIM_DIR=dir] [DATA_DIR=dir]"
	@echo "which profile: table1 and table2 with no PROFILE print the record (claims and claims-causal, from store/;"
	@echo "  docs/record.md); claims*, record-runs, extension* and gallery name their own; every other target uses"
	@echo "  PROFILE (default fast: figures, notebooks, control, diagnosis, lookahead, status, plan, runs, baselines)"
	@echo "profiles (replication/profiles.py; default fast): $(sort $(PROFILE_NAMES))" | fold -s -w 118 | sed -e 's/ *$$//' -e '2,$$s/^/  /'
	@grep -hE '^[a-zA-Z0-9_-]+:.*## ' $(MAKEFILE_LIST) | sed -E 's/^([^:]+):.*## (.*)/  \1\t\2/' | expand -t 18

clean: ## remove results and figures/ (build output; keeps data, .venv and the tracked docs/gallery/)
	rm -rf results figures

distclean: clean ## remove data and .venv too
	rm -rf data $(VENV)
