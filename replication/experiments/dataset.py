"""One run's samples: the Table 2 feature removal and the partition.

Loads ``DATA_DIR/samples_{D}s.npz`` (:mod:`replication.datafiles`), removes a
feature group if asked, and partitions the samples into the fold's fitting
part, its validation fold and the held-out test set (:func:`partition`); the
profile's window selection thins the training part only.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from replication import config
from replication.errors import InputError
from replication.datafiles import Samples, load_samples, samples_path
from replication.experiments import splits

DROP_GROUPS = {"coupling": "coupling", "conflict": "conflict"}


def thin_windows(samples: Samples, positions: np.ndarray, stride: int = 1,
                 max_samples: int | None = None, seed_label: object = "") -> np.ndarray:
    """Every ``stride``-th of the windows at ``positions``, per vehicle, then at most ``max_samples``.

    Windows of a vehicle are ordered by ``t_end`` and counted back from its
    last one at ``positions``, which is always kept (for a lane changer the
    window just before the LCE, as in :mod:`replication.processing.samples`).
    The subset (if ``max_samples`` is smaller than what is left) is seeded.

    Returns:
        The kept positions, sorted ascending.
    """
    keep = np.sort(np.asarray(positions, dtype=np.int64))
    if stride > 1 and len(keep):
        keys, t_end = samples.keys()[keep], samples.t_end[keep]
        order = np.lexsort((-t_end, keys))  # by vehicle, latest window first
        keys_sorted = keys[order]
        first = np.r_[True, keys_sorted[1:] != keys_sorted[:-1]]
        group_start = np.maximum.accumulate(np.where(first, np.arange(len(order)), 0))
        rank_from_last = np.arange(len(order)) - group_start
        keep = np.sort(keep[order[rank_from_last % stride == 0]])
    if max_samples is not None and len(keep) > max_samples:
        keep = np.sort(config.rng("select", seed_label).choice(keep, size=max_samples, replace=False))
    return keep


def drop_features(samples: Samples, drop: str | None) -> Samples:
    """Remove one feature group (Table 2): ``"coupling"`` or ``"conflict"``."""
    if drop is None:
        return samples
    if drop not in DROP_GROUPS:
        raise InputError(f"unknown feature group '{drop}'", column="--drop", hint="use coupling or conflict")
    keep = samples.feature_groups != DROP_GROUPS[drop]
    if keep.all():
        raise InputError(f"no feature of group '{DROP_GROUPS[drop]}' in feature_groups "
                         f"(groups present: {sorted(set(samples.feature_groups))})",
                         path=samples.path, column="feature_groups",
                         hint="regenerate the samples with `tmmoe data`")
    return dataclasses.replace(samples, X=samples.X[:, :, keep], feature_names=samples.feature_names[keep],
                               feature_groups=samples.feature_groups[keep])


@dataclasses.dataclass(frozen=True)
class Partition:
    """Positions (into a :class:`Samples`) of one run's three parts."""

    fit: np.ndarray
    val: np.ndarray
    test: np.ndarray


def partition(samples: Samples, split: str, fold: int, folds: int, test_fraction: float = 0.2,
              stride: int = 1, max_samples: int | None = None, seed_label: object = "") -> Partition:
    """8:2 split of ``samples``, the training windows thinned, then fold ``fold`` of ``folds``.

    The test part keeps every window. The fold's model fits on ``fit`` (the
    other folds), stops early / is monitored on ``val`` (its own fold) and is
    reported on ``test``.
    """
    if not 0 <= fold < folds:
        raise InputError(f"fold {fold} is not in 0..{folds - 1}", column="--fold",
                         hint=f"the profile has {folds} folds")
    keys = samples.keys()
    train, test = splits.train_test_split(len(samples), split, keys, test_fraction, seed_label)
    train = thin_windows(samples, train, stride, max_samples, seed_label)
    fit, val = splits.kfold(train, folds, split, keys, seed_label)[fold]
    return Partition(fit=fit, val=val, test=test)


def prepare(data_dir: str | Path, duration: int, profile, split: str, fold: int,
            drop: str | None = None) -> tuple[Samples, Partition]:
    """Load ``samples_{duration}s.npz`` (``_causal`` for a profile with causal inputs) and partition it.

    The split, the thinning of the training windows and the folds are seeded
    by the duration only, so TMMOE, LSTM, the baselines and the Table 2
    variants of one (D, split, fold) see exactly the same samples.
    """
    samples = drop_features(load_samples(samples_path(data_dir, duration, profile.inputs)), drop)
    part = partition(samples, split, fold, profile.folds, profile.test_fraction,
                     profile.window_stride, profile.max_samples, seed_label=duration)
    return samples, part
