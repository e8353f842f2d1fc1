"""Experiment profiles: the paper's protocol and honest reductions of it.

A profile is a small frozen config. Every hyper-parameter cites where it comes
from; the ``fast``, ``control`` and ``smoke`` docstrings say exactly what they
change versus the paper. Select one with ``PROFILE=...`` (make) or
``--profile`` (CLI).

    make table1 PROFILE=paper     # days on two CPU cores
    make table1                   # PROFILE=fast (its wall time: docs/reproducibility.md)
    make table1 PROFILE=control   # one fast configuration trained 3x longer
    make table1 PROFILE=smoke     # used by the tests

Window selection (``window_stride``, ``max_samples``) applies to the training
part only: the test set is every window of the test part (all windows of the
test vehicles for the vehicle split), so that metrics and the lead-time
evaluation are not shaped by the training stride.
"""

from __future__ import annotations

import dataclasses
import os
import sys
from pathlib import Path

from replication import config, extension, paper
from replication.data import formats
from replication.errors import InputError

MODELS: tuple[str, ...] = ("tmmoe", "lstm")
EXTENSION_MODELS: tuple[str, ...] = tuple(extension.EXTENSIONS)  # not the paper's (replication/extension.py)
ALL_MODELS: tuple[str, ...] = MODELS + EXTENSION_MODELS
SPLITS: tuple[str, ...] = ("random", "vehicle")
DROPS: tuple[str, ...] = ("coupling", "conflict")  # Table 2 feature groups


@dataclasses.dataclass(frozen=True)
class Profile:
    """One experiment protocol.

    Args:
        name: profile name (``smoke``, ``fast``, ``paper``).
        folds: k of the k-fold cross-validation on the training part.
            Paper, EXPERIMENT AND RESULTS: "A ten-fold cross-validation method".
        epochs: maximum epochs. Paper, Experimental Details: "training epochs
            are set to 200".
        batch_size: paper, Experimental Details: "The batch size is set to 256".
        folds_run: how many of the ``folds`` are trained (folds ``0 ..
            folds_run - 1``); ``None`` runs all, as the paper does. With
            ``folds=5, folds_run=1`` a run fits on 4/5 of the training part and
            is validated on the other 1/5.
        learning_rate: Adam's initial step size (the paper names Adam, not its
            rate; Keras' default 1e-3 is used).
        lr_decay, lr_decay_after: the rate is multiplied by ``lr_decay`` at
            every epoch after the first ``lr_decay_after`` (1.0: constant).
            The paper gives no schedule (docs/deviations.md).
        patience: early stopping on the validation fold's summed task losses
            after this many epochs without an improvement of more than
            ``min_delta`` (best weights restored); ``None`` trains all
            ``epochs`` as the paper does.
        min_delta: the smallest decrease of the stopping score that counts as
            an improvement.
        test_fraction: held-out test share. Paper: "a ratio of 8:2".
        window_stride: keep every k-th training window of each vehicle
            (ordered by window end, counted back from its last); 1 keeps all
            as the paper does. The test part is never thinned.
        max_samples: after the stride, a seeded random subset of this many
            training windows; ``None`` keeps all.
        test_each_epoch: evaluate the test set after every epoch (paper,
            Fig. 10: "In each epoch, the loss function is computed
            independently for the test set"); it never selects weights.
        models: the deep models of Table 1.
        bootstrap: resamples of the test vehicles for the confidence
            intervals and paired comparisons of the tables.
        splits: which train/test splits to run (``random`` is the paper's).
        durations: input lengths D in s. Paper, Performance Evaluation:
            "D = 3s, 6s, 9s".
        table2_splits: splits for the Table 2 feature-removal runs (D = 6 s).
        tmmoe_kwargs: extra keyword arguments for ``build_tmmoe`` (empty: the
            paper's sizes, Experimental Details).
        lstm_kwargs: extra keyword arguments for ``build_lstm``.
        threads: TensorFlow intra-/inter-op threads per run (fixed, so that a
            run's numbers do not depend on ``make -j``).
        inputs: ``"paper"`` (the paper's centred smoothing, ``samples_{D}s.npz``) or ``"causal"``
            (inputs from the past only, ``samples_{D}s_causal.npz``); every profile has a
            ``<name>-causal`` twin (docs/deviations.md).
        log_sigma_scale: eq. 16's ``log sigma`` is trained as ``log_sigma_scale * theta``, so that
            the sigmas reach eq. 16's stationary point within a run (:mod:`replication.models.loss`;
            1 is the literal reading; docs/deviations.md).
        sim_minutes: minutes of the SUMO surrogate that ``make data`` simulates for this profile.
        cells: the ``(D, split)`` pairs that are run; ``None``: every D of ``durations`` on every
            split of ``splits`` (then left out of :meth:`as_dict`, as before the field existed).
        trailing_fits: the baselines runs add the trailing-fit kinematic baselines
            (``constant_velocity_fit``, ``constant_acceleration_fit``; docs/extension.md); left out
            of :meth:`as_dict` when off, as before the field existed.
        loss_kwargs: a diagnosis variant of eq. 16 (``trainable_sigmas``, ``min_sigma2`` as
            ``((task, value), ...)``, ``tasks``; :class:`replication.models.loss.UncertaintyLoss`); empty:
            the paper's, and left out of :meth:`as_dict`, as before the field existed.
        diagnosis: what a diagnosis profile tests (docs/diagnosis.md): its runs are never the paper's
            TMMOE; empty for every other profile, and then left out of :meth:`as_dict`.
    """

    name: str
    folds: int
    epochs: int
    batch_size: int = 256
    folds_run: int | None = None
    learning_rate: float = 1e-3
    lr_decay: float = 1.0
    lr_decay_after: int = 0
    patience: int | None = None
    min_delta: float = 0.0
    test_fraction: float = 0.2
    window_stride: int = 1
    max_samples: int | None = None
    splits: tuple[str, ...] = SPLITS
    durations: tuple[int, ...] = config.INPUT_LENGTHS_S
    table2_splits: tuple[str, ...] = SPLITS
    tmmoe_kwargs: tuple[tuple[str, object], ...] = ()
    lstm_kwargs: tuple[tuple[str, object], ...] = ()
    test_each_epoch: bool = True
    models: tuple[str, ...] = MODELS
    bootstrap: int = 1000
    threads: int = 1
    sim_minutes: int = 60
    log_sigma_scale: float = 100.0
    inputs: str = "paper"
    cells: tuple[tuple[int, str], ...] | None = None
    trailing_fits: bool = False
    loss_kwargs: tuple[tuple[str, object], ...] = ()
    diagnosis: str = ""

    @property
    def cell_ids(self) -> tuple[tuple[int, str], ...]:
        """The ``(D, split)`` pairs that are run, D outermost."""
        if self.cells is not None:
            return tuple((int(d), s) for d, s in self.cells)
        return tuple((d, s) for d in self.durations for s in self.splits)

    @property
    def fold_ids(self) -> tuple[int, ...]:
        """The folds that are trained and reported."""
        return tuple(range(self.folds if self.folds_run is None else min(self.folds_run, self.folds)))

    def learning_rate_at(self, epoch: int) -> float:
        """Adam's rate in (0-based) ``epoch``."""
        return float(self.learning_rate * self.lr_decay ** max(0, epoch - self.lr_decay_after))

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["tmmoe_kwargs"] = dict(self.tmmoe_kwargs)
        d["lstm_kwargs"] = dict(self.lstm_kwargs)
        if self.cells is None:
            del d["cells"]
        else:
            d["cells"] = [list(c) for c in self.cells]
        if not self.trailing_fits:
            del d["trailing_fits"]
        for field in ("loss_kwargs", "diagnosis"):    # left out at their default, as before they existed
            if not d[field]:
                del d[field]
        if "loss_kwargs" in d:
            d["loss_kwargs"] = self.loss_options()
        return d

    def loss_options(self) -> dict:
        """:attr:`loss_kwargs` as keyword arguments of the trainer (``min_sigma2`` a dict, ``tasks`` a list)."""
        out = dict(self.loss_kwargs)
        if "min_sigma2" in out:
            out["min_sigma2"] = dict(out["min_sigma2"])
        if "tasks" in out:
            out["tasks"] = list(out["tasks"])
        return out


PAPER = Profile(
    name="paper",
    folds=paper.FOLDS,
    epochs=paper.EPOCHS,
    batch_size=paper.BATCH_SIZE,
    patience=None,
)
"""The paper's protocol: 8:2 random split, 10 folds, 200 epochs, batch 256, Adam,
all samples; the vehicle-level split is run beside it.

    make table1 PROFILE=paper      # results/paper/table1.{csv,md}
"""

FAST = Profile(
    name="fast",
    folds=5,
    folds_run=1,
    epochs=40,
    batch_size=128,
    lr_decay=0.8,
    lr_decay_after=5,
    patience=4,
    min_delta=1e-3,
    window_stride=2,
    max_samples=10_000,
    test_each_epoch=False,
    table2_splits=("vehicle",),
)
"""The default of ``make table1``: the paper's models trained to convergence
on two CPU cores (its wall time from a fresh clone, data included: docs/reproducibility.md).

Changes versus the paper (everything else is the paper's protocol, including
the models' sizes and all three input lengths):

* one fold of a 5-fold split of the training part instead of all 10 folds:
  each run fits on 4/5 of its training windows and is early-stopped on the
  other 1/5; the uncertainty of a cell is a 95 % bootstrap interval over
  the test vehicles instead of the spread over folds;
* every 2nd training window of each vehicle (the samples are already 0.5 s
  apart, 0.1 s inside the LCD stage), then a seeded 10,000 of them per D
  (8,000 fit, 2,000 validation); all test windows;
* Adam 1e-3, constant for 5 epochs, then multiplied by 0.8 every epoch;
  early stopping after 4 epochs without a 1e-3 decrease of the summed lon
  and lat validation losses (best weights restored), at most 40 epochs,
  instead of a fixed 200 (docs/deviations.md, docs/convergence.md);
* the test set evaluated once, after training, not after every epoch (the
  per-epoch test losses of Fig. 10 cost a fifth of the training time; the
  ``paper`` profile keeps them);
* batch 128 instead of 256 (twice the updates per epoch on the smaller data);
* Table 2 on the vehicle-level split only (Table 1 has both splits).

Cost: 6 TMMOE + 6 LSTM runs for Table 1, 2 more TMMOE runs for Table 2.

    make table1                    # results/table1.{csv,md}
"""

CONTROL_EPOCHS_OF_FAST = 18
"""Epochs the ``fast`` run that :data:`CONTROL` controls trained (TMMOE, D = 3 s,
vehicle split, fold 0; measured, and checked by ``tmmoe control``)."""

CONTROL = dataclasses.replace(
    FAST, name="control", epochs=3 * CONTROL_EPOCHS_OF_FAST, lr_decay=round(FAST.lr_decay ** (1 / 3), 6),
    lr_decay_after=3 * FAST.lr_decay_after, patience=None, test_each_epoch=True, durations=(3,),
    splits=("vehicle",), models=("tmmoe",), table2_splits=())
"""The under-training control of the ``fast`` profile: TMMOE at D = 3 s on the
vehicle split, the same data, seed and batch, and ``fast``'s rate schedule
stretched three times in time (constant for 15 epochs, then x 0.8^(1/3) per
epoch), trained for 54 epochs without early stopping: three times the 18
epochs of the ``fast`` run it controls, with the rate at its end equal to the
``fast`` run's rate at its end. The test set is evaluated after every epoch
(it never selects weights). If its validation and test losses reach the same
plateau as the ``fast`` run, a deep model that loses to a simple baseline in
``fast`` does so on this data, not from too little training
(docs/convergence.md).

    make table1 PROFILE=control    # results/control/table1.{csv,md}
"""

SMOKE = dataclasses.replace(
    PAPER, name="smoke", folds=2, epochs=2, batch_size=64, window_stride=2, max_samples=360, bootstrap=200,
    sim_minutes=6, durations=(6,), table2_splits=("vehicle",),
    tmmoe_kwargs=(("num_experts", 2), ("expert_units", 8), ("tcn_filters", 8), ("tower_units", 8)),
    lstm_kwargs=(("encoder_units", 8), ("tower_units", 8)))
"""A plumbing check, used by the tests: D = 6 s only, 2 folds, 2 epochs, at
most 360 training windows (all test windows), 200 bootstrap resamples, toy widths
(2 experts of 8 units, 8 TCN filters), Table 2 on
the vehicle split only: 12 model runs. Its numbers mean nothing; it exercises
every path of ``make table1`` and ``make table2``.

    make table1 PROFILE=smoke      # results/smoke/table1.{csv,md}
"""

CLAIMS = dataclasses.replace(
    FAST, name="claims", folds_run=3, batch_size=paper.BATCH_SIZE, window_stride=1, max_samples=None,
    table2_splits=(), cells=((6, "random"), (6, "vehicle"), (3, "random"), (9, "random")))
"""The paper's claims on three models per cell (docs/claims.md): ``fast``'s stopping rule
and rate schedule on every training window, the paper's batch of 256, and folds 0, 1
and 2 of a 5-fold partition (``fast``'s scheme) as the three models of a cell, each
with its own fitting and validation part and its own seed. Cells, in order of priority: D = 6 s on both splits, then 3 s
and 9 s on the random split (the paper's "6 s is best"); its causal twin
``claims-causal`` runs D = 6 s on the vehicle split only.

    make claims                    # results/claims/, stored in store/claims/
"""

CLAIMS_SMOKE = dataclasses.replace(
    SMOKE, name="claims-smoke", cells=((6, "random"), (6, "vehicle")), table2_splits=())
"""The claims machinery at toy size, used by the tests: ``smoke``'s data and models, both
folds of its 2-fold partition at D = 6 s on both splits, stored in ``STORE_DIR``."""

EXTENSION = dataclasses.replace(
    FAST, name="extension", models=("tmmoe-cv", "lstm-cv"), table2_splits=(), trailing_fits=True)
"""The extension models (not the paper's; docs/extension.md) under ``fast``'s protocol: the same
partitions, window selection, training and test windows as the ``fast`` Table 1, so that their rows
pair with its runs window by window (:data:`PAPER_RUNS_OF`). Its baselines add the trailing-fit
kinematic baselines.

    make extension                 # results/extension/ and results/extension-causal/, stored in store/
"""

EXTENSION_LON = dataclasses.replace(EXTENSION, name="extension-lon", models=("tmmoe-cv-lon", "lstm-cv-lon"))
"""The extension's variant without the lateral path (docs/extension.md), under the same protocol.

    make extension                 # also results/extension-lon/ and results/extension-lon-causal/
"""

EXTENSION_SMOKE = dataclasses.replace(
    SMOKE, name="extension-smoke", models=("tmmoe-cv", "lstm-cv"), table2_splits=(), trailing_fits=True)
"""The extension's machinery at toy size, used by the tests (``smoke``'s data, models and partitions)."""

DIAGNOSIS_BASE = dataclasses.replace(FAST, name="diagnosis", models=("tmmoe",), table2_splits=(),
                                     cells=((6, "random"),), folds_run=3)
"""``fast``'s windows, batch, schedule and partition, TMMOE only, at 6 s on the random split (the paper's cell;
each causal twin: 6 s on the vehicle split), folds 0-2 of which the screen trains fold 0 first: the diagnosis
variants below pair, window by window and with the same initial seed, with the ``fast`` runs of the same fold
(fold 0: ``fast``'s own; folds 1 and 2: ``diag-reference``'s)."""

LSTM_SMALLEST_INTENT_SIGMA2 = 5e-3
"""The LSTM's smallest intention ``sigma^2`` at its reported epoch over the claims runs (issue 47: 5e-3 to
1.4e-2 on the random split, 1e-2 to 2.2e-2 on the vehicle split); the bound of ``diag-bounded-sigma``."""

def stretched(profile: Profile, factor: int) -> Profile:
    """``profile``'s schedule stretched ``factor`` times in time: ``factor`` times the epochs, the patience and
    the epochs before the rate decays, and the per-epoch decay its ``factor``-th root (the same rate at the
    same share of the run)."""
    return dataclasses.replace(profile, epochs=factor * profile.epochs,
                               lr_decay=round(profile.lr_decay ** (1 / factor), 6),
                               lr_decay_after=factor * profile.lr_decay_after, patience=factor * profile.patience)


DIAGNOSES: dict[str, Profile] = {p.name: p for p in (
    dataclasses.replace(DIAGNOSIS_BASE, name="diag-fixed-sigma", loss_kwargs=(("trainable_sigmas", False),),
                        diagnosis="(a) eq. 16's sigmas fixed at 1: Lc + (Lr1 + Lr2) / 2, not trained"),
    dataclasses.replace(DIAGNOSIS_BASE, name="diag-bounded-sigma",
                        loss_kwargs=(("min_sigma2", (("intent", LSTM_SMALLEST_INTENT_SIGMA2),)),),
                        diagnosis="(b) eq. 16 with the intention sigma^2 bounded below at 5e-3 (the LSTM's "
                                  "smallest at its reported epoch)"),
    dataclasses.replace(DIAGNOSIS_BASE, name="diag-literal-eq16", log_sigma_scale=1.0,
                        diagnosis="(c) the literal eq. 16: log sigma trained itself, at Adam's rate "
                                  "(log_sigma_scale 1; docs/deviations.md)"),
    dataclasses.replace(DIAGNOSIS_BASE, name="diag-regression-only", loss_kwargs=(("tasks", ("lon", "lat")),),
                        diagnosis="(d) TMMOE on the two regression tasks only (eq. 16 without the intention)"),
    dataclasses.replace(DIAGNOSIS_BASE, name="diag-one-expert", tmmoe_kwargs=(("num_experts", 1),),
                        diagnosis="(e) TMMOE with one expert"),
    dataclasses.replace(DIAGNOSIS_BASE, name="diag-no-tcn", tmmoe_kwargs=(("shared_layer", "none"),),
                        diagnosis="(f) TMMOE without the TCN: the experts and gates on the raw window"),
    dataclasses.replace(DIAGNOSIS_BASE, name="diag-reference", models=MODELS,
                        diagnosis="the references: the paper's TMMOE and the LSTM under fast's protocol on folds "
                                  "1 and 2 (fold 0 is fast's own run)"),
    dataclasses.replace(stretched(DIAGNOSIS_BASE, 3), name="diag-longer",
                        diagnosis="(g) TMMOE trained longer: fast's schedule stretched three times in time "
                                  "(at most 120 epochs, patience 12)"),
    dataclasses.replace(stretched(DIAGNOSIS_BASE, 3), name="diag-longer-reference", models=("lstm",),
                        diagnosis="the reference of (g): the LSTM trained as long, fast's schedule stretched three "
                                  "times in time (at most 120 epochs, patience 12)"),
)}
"""The diagnosis of TMMOE's longitudinal error (issue 47, docs/diagnosis.md): each a variant selected by name,
labelled as a diagnosis and never as the paper's TMMOE, paired with the ``fast`` LSTM of the same fold."""

REFERENCES_OF = {"diag-longer": "diag-longer-reference"}
"""A diagnosis trained under another schedule than ``fast``'s -> the profile of the LSTM trained under the same
schedule: beside the ``fast`` LSTM, the variant is paired with it too, so that what the variant gains is told
apart from what the schedule gives either model (docs/diagnosis.md)."""

CONFIRM_SUFFIX = "-claims"
STRETCH_OF = {"diag-longer": 3, "diag-longer-reference": 3}
"""A diagnosis whose schedule is :func:`stretched`: the factor, applied to the claims schedule in its confirmation."""


def confirmation(diag: Profile) -> Profile:
    """The confirmation of diagnosis ``diag`` on the claims protocol (issue 47): :data:`CLAIMS`'s every window,
    batch, schedule and folds 0-2 at 6 s on the random split, ``diag``'s model (TMMOE; the LSTM, for a reference
    of :data:`REFERENCES_OF`), with ``diag``'s variant of the model, the loss or the schedule; its runs pair,
    window by window, with the stored claims LSTM of the same fold.

        make diagnosis-confirm CONFIRM=diag-fixed-sigma   # results/diag-fixed-sigma-claims/, stored
    """
    base = stretched(CLAIMS, STRETCH_OF[diag.name]) if diag.name in STRETCH_OF else CLAIMS
    return dataclasses.replace(base, name=diag.name + CONFIRM_SUFFIX, models=diag.models, cells=((6, "random"),),
                               tmmoe_kwargs=diag.tmmoe_kwargs, loss_kwargs=diag.loss_kwargs,
                               log_sigma_scale=diag.log_sigma_scale,
                               diagnosis=diag.diagnosis + "; on the claims protocol (every window)")


CONFIRMATIONS: dict[str, Profile] = {
    name + CONFIRM_SUFFIX: confirmation(diag) for name, diag in DIAGNOSES.items() if name != "diag-reference"}
"""Each diagnosis (but the references) on the claims protocol, for the one that explains the gap."""

PAPER_RUNS_OF = {EXTENSION.name: FAST.name, EXTENSION_LON.name: FAST.name, EXTENSION_SMOKE.name: SMOKE.name}
"""An extension profile -> the profile whose runs of the paper's models its comparisons pair with
(same protocol, same test windows); the causal twins pair with the causal twins."""

CAUSAL_SUFFIX = "-causal"


def causal(profile: Profile) -> Profile:
    """``profile`` with causal inputs, named ``<name>-causal``: the deployable variant of its Table 1.

    ``make table1 PROFILE=fast-causal``  # results/fast-causal/table1.{csv,md}
    """
    return dataclasses.replace(profile, name=profile.name + CAUSAL_SUFFIX, inputs="causal")


PROFILES: dict[str, Profile] = {p.name: p for base in (SMOKE, FAST, CONTROL, PAPER, CLAIMS, CLAIMS_SMOKE,
                                                        EXTENSION, EXTENSION_LON, EXTENSION_SMOKE,
                                                        *DIAGNOSES.values())
                                 for p in (base, causal(base))}
PROFILES[CLAIMS.name + CAUSAL_SUFFIX] = dataclasses.replace(
    causal(CLAIMS), cells=((6, "vehicle"),))  # the causal claims cell: D = 6 s, vehicle split
PROFILES[CLAIMS_SMOKE.name + CAUSAL_SUFFIX] = dataclasses.replace(causal(CLAIMS_SMOKE), cells=((6, "vehicle"),))
for _name, _diag in DIAGNOSES.items():      # a diagnosis's causal twin: the causal vehicle-split cell at 6 s
    PROFILES[_name + CAUSAL_SUFFIX] = dataclasses.replace(causal(_diag), cells=((6, "vehicle"),))
PROFILES.update(CONFIRMATIONS)              # the paper's processing only, as the claims table's 6 s random cell


REAL_SOURCES: tuple[str, ...] = formats.FORMATS
"""Real datasets (``make ... CITYSIM_DIR=`` or ``SOURCE_DIR= SOURCE_FORMAT=``), each with directories of its own."""


def default_dirs(profile: Profile, source: str | None = None) -> dict[str, Path]:
    """The default ``data``, ``results`` and ``figures`` directories of a profile,
    relative to the repository; the one place they are decided.

    The ``fast`` profile (the default of ``make table1``) writes to ``results/``
    and ``figures/``, every other profile to ``results/<name>/`` and
    ``figures/<name>/``; ``smoke`` simulates and processes its own short
    surrogate in ``data/smoke/``. A real dataset (``source``: ``citysim``,
    ``highd`` or ``ngsim``; ``make ... CITYSIM_DIR=`` or ``SOURCE_DIR=
    SOURCE_FORMAT=``) gets ``data/<source>/``, ``results/<source>[/<name>]/``
    and ``figures/<source>[/<name>]/``, never mixed with the surrogate's. The
    Makefile reads these from ``profiles.mk``, generated from this function
    (``python -m replication.profiles > replication/profiles.mk``,
    checked by the tests); the commands use them when no directory is given.
    """
    sub = Path() if profile.name == FAST.name else Path(profile.name)
    base = profile.name.removesuffix(CAUSAL_SUFFIX)       # a causal twin reads its base profile's data
    if source is not None:
        if source not in REAL_SOURCES:
            raise InputError(f"unknown data source '{source}'", column="SOURCE_FORMAT",
                             hint=f"use one of {', '.join(REAL_SOURCES)}")
        return {"data": Path("data") / source, "results": Path("results") / source / sub,
                "figures": Path("figures") / source / sub}
    return {"data": Path("data/smoke") if base in (SMOKE.name, CLAIMS_SMOKE.name, EXTENSION_SMOKE.name)
            else Path("data"),
            "results": Path("results") / sub, "figures": Path("figures") / sub}


def default_dir(kind: str, profile: Profile) -> Path:
    """Directory ``kind`` (``data``, ``results``, ``figures``) of ``profile``
    for a command run without that flag: the environment variable
    ``DATA_DIR``/``RESULTS_DIR``/``FIGURES_DIR`` if set, else
    :func:`default_dirs` under the repository (:data:`replication.config.ROOT`).
    """
    env = os.environ.get(f"{kind.upper()}_DIR")
    return Path(env) if env else config.ROOT / default_dirs(profile)[kind]


def _real_source_choice() -> str:
    """make's choice of the real dataset's row by ``SOURCE_FORMAT`` (CitySim for ``auto``)."""
    choice = formats.DEFAULT.upper()
    for fmt in reversed([f for f in REAL_SOURCES if f != formats.DEFAULT]):
        choice = f"$(if $(filter {fmt},$(SOURCE_FORMAT)),{fmt.upper()},{choice})"
    return choice


def make_fragment() -> str:
    """``profiles.mk``: the Makefile's per-profile defaults, from :func:`default_dirs`."""
    def row(prefix: str, name: str, source: str | None) -> str:
        d = default_dirs(PROFILES[name], source)
        return f"{prefix}_{name} := {d['data'].as_posix()} {d['results'].as_posix()} " \
               f"{d['figures'].as_posix()} {PROFILES[name].sim_minutes}"

    return "\n".join([
        "# Generated from replication/profiles.py by",
        "#   python -m replication.profiles > replication/profiles.mk",
        "# (tests/test_protocol.py checks that it is current). Per profile: data, results and",
        "# figures directory, surrogate minutes; for real data (CITYSIM_DIR set) the CITYSIM_ row, or",
        f"# the {'/'.join(f.upper() + '_' for f in REAL_SOURCES if f != formats.DEFAULT)} row with "
        f"SOURCE_FORMAT={'|'.join(f for f in REAL_SOURCES if f != formats.DEFAULT)}.",
        "# Every default is ?=, so DATA_DIR=..., RESULTS_DIR=... and FIGURES_DIR=... win.",
        f"INPUT_LENGTHS := {' '.join(map(str, config.INPUT_LENGTHS_S))}",
        *(row("SURROGATE_DIRS", name, None) for name in PROFILES),
        *(row(f"{source.upper()}_DIRS", name, source) for source in REAL_SOURCES for name in PROFILES),
        f"ifeq ($(filter $(PROFILE),{' '.join(PROFILES)}),)",
        f"$(error unknown PROFILE '$(PROFILE)': use one of {', '.join(PROFILES)})",
        "endif",
        f"REAL_SOURCE := {_real_source_choice()}",
        "PROFILE_DIRS := $(if $(strip $(CITYSIM_DIR)),$($(REAL_SOURCE)_DIRS_$(PROFILE)),$(SURROGATE_DIRS_$(PROFILE)))",
        "DATA_DIR    ?= $(word 1,$(PROFILE_DIRS))",
        "RESULTS_DIR ?= $(word 2,$(PROFILE_DIRS))",
        "FIGURES_DIR ?= $(word 3,$(PROFILE_DIRS))",
        "SIM_MINUTES ?= $(word 4,$(PROFILE_DIRS))",
        "# the profile whose runs of the paper's models an extension profile pairs with",
        *(f"PAPER_RUNS_{name} := {paper_runs_profile(PROFILES[name]).name}" for name in PROFILES
          if name.removesuffix(CAUSAL_SUFFIX) in PAPER_RUNS_OF),
    ]) + "\n"


def get_profile(name: str) -> Profile:
    """The profile called ``name``; :class:`InputError` if there is none."""
    try:
        return PROFILES[name]
    except KeyError:
        raise InputError(f"unknown profile '{name}'", column="--profile",
                         hint=f"use one of: {', '.join(PROFILES)}") from None


def add_argument(parser, default: str = "fast", what: str = "the protocol") -> None:
    """``--profile NAME`` for a command, its help listing every profile (resolved by :func:`get_profile`)."""
    parser.add_argument("--profile", default=default, metavar="NAME",
                        help=f"{what}: one of {', '.join(PROFILES)} (default {default})")


def paper_runs_profile(profile: Profile) -> Profile:
    """The profile whose runs of the paper's models an extension profile pairs with (:data:`PAPER_RUNS_OF`)."""
    base = profile.name.removesuffix(CAUSAL_SUFFIX)
    if base not in PAPER_RUNS_OF:
        raise InputError(f"profile '{profile.name}' has no paper runs to pair with", column="--profile",
                         hint=f"use one of: {', '.join(n for n in PROFILES if n.removesuffix(CAUSAL_SUFFIX) in PAPER_RUNS_OF)}")
    return PROFILES[PAPER_RUNS_OF[base] + profile.name[len(base):]]


if __name__ == "__main__":
    sys.stdout.write(make_fragment())
