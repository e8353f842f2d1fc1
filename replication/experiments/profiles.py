"""Experiment profiles: the paper's protocol and two honest reductions of it.

A profile is a small frozen config. Every hyper-parameter cites where it comes
from; the ``fast`` and ``smoke`` docstrings say exactly what they change versus
the paper. Select one with ``PROFILE=...`` (make) or ``--profile`` (CLI).

    make table1 PROFILE=paper     # days on two CPU cores
    make table1                   # PROFILE=fast, <= 30 min including the data
    make table1 PROFILE=smoke     # <= 2 min, used by the tests
"""

from __future__ import annotations

import dataclasses

from replication.errors import InputError

MODELS: tuple[str, ...] = ("tmmoe", "lstm")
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
        learning_rate: Adam's step size (the paper names Adam, not its rate;
            Keras' default 1e-3 is used).
        patience: early stopping on the validation fold's loss after this many
            epochs without improvement (best weights restored); ``None`` trains
            all ``epochs`` as the paper does.
        test_fraction: held-out test share. Paper: "a ratio of 8:2".
        window_stride: keep every k-th window of each vehicle (ordered by
            window end) before splitting; 1 keeps all samples as the paper.
        max_samples: after the stride, a seeded random subset of this many
            windows; ``None`` keeps all.
        splits: which train/test splits to run (``random`` is the paper's).
        durations: input lengths D in s. Paper, Performance Evaluation:
            "D = 3s, 6s, 9s".
        table2_splits: splits for the Table 2 feature-removal runs (D = 6 s).
        tmmoe_kwargs: extra keyword arguments for ``build_tmmoe``.
        threads: TensorFlow intra-/inter-op threads per run (fixed, so that a
            run's numbers do not depend on ``make -j``).
    """

    name: str
    folds: int
    epochs: int
    batch_size: int = 256
    learning_rate: float = 1e-3
    patience: int | None = None
    test_fraction: float = 0.2
    window_stride: int = 1
    max_samples: int | None = None
    splits: tuple[str, ...] = SPLITS
    durations: tuple[int, ...] = (3, 6, 9)
    table2_splits: tuple[str, ...] = SPLITS
    tmmoe_kwargs: tuple[tuple[str, object], ...] = ()
    threads: int = 1

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["tmmoe_kwargs"] = dict(self.tmmoe_kwargs)
        return d


PAPER = Profile(
    name="paper",
    folds=10,
    epochs=200,
    batch_size=256,
    patience=None,
)
"""The paper's protocol: 8:2 random split, 10 folds, 200 epochs, batch 256, Adam,
all samples; the vehicle-level split is run beside it.

    make table1 PROFILE=paper      # results/paper/table1.{csv,md}
"""

FAST = Profile(
    name="fast",
    folds=3,
    epochs=40,
    batch_size=64,
    patience=6,
    window_stride=3,
)
"""The default of ``make table1``: <= 30 min on two CPU cores including the data.

Changes versus the paper (everything else is the paper's protocol):

* 3 folds instead of 10 (mean and sd over 3 fold models);
* early stopping on the validation fold (patience 6, best weights restored)
  with at most 40 epochs instead of a fixed 200;
* batch 64 instead of 256 (more updates per epoch on the smaller data);
* every 3rd window of each vehicle (0.3 s between window ends at 10 Hz
  sampling of the processed windows) instead of all windows;
* TMMOE with the fused expert recurrence (same model, faster kernel).

    make table1                    # results/table1.{csv,md}
"""

SMOKE = Profile(
    name="smoke",
    folds=2,
    epochs=2,
    batch_size=64,
    patience=None,
    window_stride=2,
    max_samples=480,
    durations=(3, 6, 9),
)
"""A plumbing check (<= 2 min): 2 folds, 2 epochs, 480 windows per D.
Its numbers mean nothing; it exercises every path of ``make table1``.

    make table1 PROFILE=smoke      # results/smoke/table1.{csv,md}
"""

PROFILES: dict[str, Profile] = {p.name: p for p in (SMOKE, FAST, PAPER)}


def get_profile(name: str) -> Profile:
    """The profile called ``name``; :class:`InputError` if there is none."""
    try:
        return PROFILES[name]
    except KeyError:
        raise InputError(f"unknown profile '{name}'", column="--profile",
                         hint=f"use one of: {', '.join(PROFILES)}") from None
