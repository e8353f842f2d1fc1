# Generated from replication/profiles.py by
#   python -m replication.profiles > replication/profiles.mk
# (tests/test_protocol.py checks that it is current). Per profile: data, results and
# figures directory, surrogate minutes; for real data (CITYSIM_DIR set) the CITYSIM_ row, or
# the HIGHD_/NGSIM_ row with SOURCE_FORMAT=highd|ngsim.
# Every default is ?=, so DATA_DIR=..., RESULTS_DIR=... and FIGURES_DIR=... win.
INPUT_LENGTHS := 3 6 9
SURROGATE_DIRS_smoke := data/smoke results/smoke figures/smoke 6
SURROGATE_DIRS_smoke-causal := data/smoke results/smoke-causal figures/smoke-causal 6
SURROGATE_DIRS_fast := data results figures 60
SURROGATE_DIRS_fast-causal := data results/fast-causal figures/fast-causal 60
SURROGATE_DIRS_control := data results/control figures/control 60
SURROGATE_DIRS_control-causal := data results/control-causal figures/control-causal 60
SURROGATE_DIRS_paper := data results/paper figures/paper 60
SURROGATE_DIRS_paper-causal := data results/paper-causal figures/paper-causal 60
SURROGATE_DIRS_claims := data results/claims figures/claims 60
SURROGATE_DIRS_claims-causal := data results/claims-causal figures/claims-causal 60
SURROGATE_DIRS_claims-smoke := data/smoke results/claims-smoke figures/claims-smoke 6
SURROGATE_DIRS_claims-smoke-causal := data/smoke results/claims-smoke-causal figures/claims-smoke-causal 6
SURROGATE_DIRS_extension := data results/extension figures/extension 60
SURROGATE_DIRS_extension-causal := data results/extension-causal figures/extension-causal 60
SURROGATE_DIRS_extension-lon := data results/extension-lon figures/extension-lon 60
SURROGATE_DIRS_extension-lon-causal := data results/extension-lon-causal figures/extension-lon-causal 60
SURROGATE_DIRS_extension-smoke := data/smoke results/extension-smoke figures/extension-smoke 6
SURROGATE_DIRS_extension-smoke-causal := data/smoke results/extension-smoke-causal figures/extension-smoke-causal 6
CITYSIM_DIRS_smoke := data/citysim results/citysim/smoke figures/citysim/smoke 6
CITYSIM_DIRS_smoke-causal := data/citysim results/citysim/smoke-causal figures/citysim/smoke-causal 6
CITYSIM_DIRS_fast := data/citysim results/citysim figures/citysim 60
CITYSIM_DIRS_fast-causal := data/citysim results/citysim/fast-causal figures/citysim/fast-causal 60
CITYSIM_DIRS_control := data/citysim results/citysim/control figures/citysim/control 60
CITYSIM_DIRS_control-causal := data/citysim results/citysim/control-causal figures/citysim/control-causal 60
CITYSIM_DIRS_paper := data/citysim results/citysim/paper figures/citysim/paper 60
CITYSIM_DIRS_paper-causal := data/citysim results/citysim/paper-causal figures/citysim/paper-causal 60
CITYSIM_DIRS_claims := data/citysim results/citysim/claims figures/citysim/claims 60
CITYSIM_DIRS_claims-causal := data/citysim results/citysim/claims-causal figures/citysim/claims-causal 60
CITYSIM_DIRS_claims-smoke := data/citysim results/citysim/claims-smoke figures/citysim/claims-smoke 6
CITYSIM_DIRS_claims-smoke-causal := data/citysim results/citysim/claims-smoke-causal figures/citysim/claims-smoke-causal 6
CITYSIM_DIRS_extension := data/citysim results/citysim/extension figures/citysim/extension 60
CITYSIM_DIRS_extension-causal := data/citysim results/citysim/extension-causal figures/citysim/extension-causal 60
CITYSIM_DIRS_extension-lon := data/citysim results/citysim/extension-lon figures/citysim/extension-lon 60
CITYSIM_DIRS_extension-lon-causal := data/citysim results/citysim/extension-lon-causal figures/citysim/extension-lon-causal 60
CITYSIM_DIRS_extension-smoke := data/citysim results/citysim/extension-smoke figures/citysim/extension-smoke 6
CITYSIM_DIRS_extension-smoke-causal := data/citysim results/citysim/extension-smoke-causal figures/citysim/extension-smoke-causal 6
HIGHD_DIRS_smoke := data/highd results/highd/smoke figures/highd/smoke 6
HIGHD_DIRS_smoke-causal := data/highd results/highd/smoke-causal figures/highd/smoke-causal 6
HIGHD_DIRS_fast := data/highd results/highd figures/highd 60
HIGHD_DIRS_fast-causal := data/highd results/highd/fast-causal figures/highd/fast-causal 60
HIGHD_DIRS_control := data/highd results/highd/control figures/highd/control 60
HIGHD_DIRS_control-causal := data/highd results/highd/control-causal figures/highd/control-causal 60
HIGHD_DIRS_paper := data/highd results/highd/paper figures/highd/paper 60
HIGHD_DIRS_paper-causal := data/highd results/highd/paper-causal figures/highd/paper-causal 60
HIGHD_DIRS_claims := data/highd results/highd/claims figures/highd/claims 60
HIGHD_DIRS_claims-causal := data/highd results/highd/claims-causal figures/highd/claims-causal 60
HIGHD_DIRS_claims-smoke := data/highd results/highd/claims-smoke figures/highd/claims-smoke 6
HIGHD_DIRS_claims-smoke-causal := data/highd results/highd/claims-smoke-causal figures/highd/claims-smoke-causal 6
HIGHD_DIRS_extension := data/highd results/highd/extension figures/highd/extension 60
HIGHD_DIRS_extension-causal := data/highd results/highd/extension-causal figures/highd/extension-causal 60
HIGHD_DIRS_extension-lon := data/highd results/highd/extension-lon figures/highd/extension-lon 60
HIGHD_DIRS_extension-lon-causal := data/highd results/highd/extension-lon-causal figures/highd/extension-lon-causal 60
HIGHD_DIRS_extension-smoke := data/highd results/highd/extension-smoke figures/highd/extension-smoke 6
HIGHD_DIRS_extension-smoke-causal := data/highd results/highd/extension-smoke-causal figures/highd/extension-smoke-causal 6
NGSIM_DIRS_smoke := data/ngsim results/ngsim/smoke figures/ngsim/smoke 6
NGSIM_DIRS_smoke-causal := data/ngsim results/ngsim/smoke-causal figures/ngsim/smoke-causal 6
NGSIM_DIRS_fast := data/ngsim results/ngsim figures/ngsim 60
NGSIM_DIRS_fast-causal := data/ngsim results/ngsim/fast-causal figures/ngsim/fast-causal 60
NGSIM_DIRS_control := data/ngsim results/ngsim/control figures/ngsim/control 60
NGSIM_DIRS_control-causal := data/ngsim results/ngsim/control-causal figures/ngsim/control-causal 60
NGSIM_DIRS_paper := data/ngsim results/ngsim/paper figures/ngsim/paper 60
NGSIM_DIRS_paper-causal := data/ngsim results/ngsim/paper-causal figures/ngsim/paper-causal 60
NGSIM_DIRS_claims := data/ngsim results/ngsim/claims figures/ngsim/claims 60
NGSIM_DIRS_claims-causal := data/ngsim results/ngsim/claims-causal figures/ngsim/claims-causal 60
NGSIM_DIRS_claims-smoke := data/ngsim results/ngsim/claims-smoke figures/ngsim/claims-smoke 6
NGSIM_DIRS_claims-smoke-causal := data/ngsim results/ngsim/claims-smoke-causal figures/ngsim/claims-smoke-causal 6
NGSIM_DIRS_extension := data/ngsim results/ngsim/extension figures/ngsim/extension 60
NGSIM_DIRS_extension-causal := data/ngsim results/ngsim/extension-causal figures/ngsim/extension-causal 60
NGSIM_DIRS_extension-lon := data/ngsim results/ngsim/extension-lon figures/ngsim/extension-lon 60
NGSIM_DIRS_extension-lon-causal := data/ngsim results/ngsim/extension-lon-causal figures/ngsim/extension-lon-causal 60
NGSIM_DIRS_extension-smoke := data/ngsim results/ngsim/extension-smoke figures/ngsim/extension-smoke 6
NGSIM_DIRS_extension-smoke-causal := data/ngsim results/ngsim/extension-smoke-causal figures/ngsim/extension-smoke-causal 6
ifeq ($(filter $(PROFILE),smoke smoke-causal fast fast-causal control control-causal paper paper-causal claims claims-causal claims-smoke claims-smoke-causal extension extension-causal extension-lon extension-lon-causal extension-smoke extension-smoke-causal),)
$(error unknown PROFILE '$(PROFILE)': use one of smoke, smoke-causal, fast, fast-causal, control, control-causal, paper, paper-causal, claims, claims-causal, claims-smoke, claims-smoke-causal, extension, extension-causal, extension-lon, extension-lon-causal, extension-smoke, extension-smoke-causal)
endif
REAL_SOURCE := $(if $(filter highd,$(SOURCE_FORMAT)),HIGHD,$(if $(filter ngsim,$(SOURCE_FORMAT)),NGSIM,CITYSIM))
PROFILE_DIRS := $(if $(strip $(CITYSIM_DIR)),$($(REAL_SOURCE)_DIRS_$(PROFILE)),$(SURROGATE_DIRS_$(PROFILE)))
DATA_DIR    ?= $(word 1,$(PROFILE_DIRS))
RESULTS_DIR ?= $(word 2,$(PROFILE_DIRS))
FIGURES_DIR ?= $(word 3,$(PROFILE_DIRS))
SIM_MINUTES ?= $(word 4,$(PROFILE_DIRS))
# the profile whose runs of the paper's models an extension profile pairs with
PAPER_RUNS_extension := fast
PAPER_RUNS_extension-causal := fast-causal
PAPER_RUNS_extension-lon := fast
PAPER_RUNS_extension-lon-causal := fast-causal
PAPER_RUNS_extension-smoke := smoke
PAPER_RUNS_extension-smoke-causal := smoke-causal
