"""Seeded 8:2 train/test splits and k-fold cross-validation on the training part.

Paper, EXPERIMENT AND RESULTS: "The dataset is randomly split into a training
dataset and test dataset with a ratio of 8:2. A ten-fold cross-validation
method was used for model training and evaluation on the training dataset."

Two splits:

* ``random``: the paper's split, random over samples (windows). Windows of one
  vehicle overlap heavily, so near-copies of a test window can be in training.
* ``vehicle``: all windows of one vehicle ``(recording, car_id)`` are on one
  side, of the train/test split and of every fold. A vehicle's side is decided
  by a seeded hash of its key, so it is the same for D = 3, 6 and 9 s and for
  the Table 2 variants.

All randomness derives from :func:`replication.config.derive_seed`.
"""

from __future__ import annotations

import numpy as np

from replication import config
from replication.datafiles import vehicle_keys  # noqa: F401  (the key every split groups by)
from replication.errors import InputError


def train_test_split(n: int, kind: str, keys: np.ndarray | None = None,
                     test_fraction: float = 0.2, seed_label: object = "") -> tuple[np.ndarray, np.ndarray]:
    """Indices of the training and the test part, both sorted ascending.

    Args:
        n: number of samples.
        kind: ``"random"`` (over samples) or ``"vehicle"`` (over ``keys``).
        keys: (N,) vehicle key per sample (:func:`vehicle_keys`); required for
            ``"vehicle"``.
        test_fraction: share of the test part (paper: 0.2).
        seed_label: extra label for the random split's seed (e.g. the duration,
            since the sample sets for different D differ).

    Returns:
        ``(train_idx, test_idx)``, int64 arrays that partition ``range(n)``.
    """
    if kind == "random":
        order = config.rng("split", "random", seed_label).permutation(n)
        n_test = int(round(test_fraction * n))
        test = np.sort(order[:n_test])
    elif kind == "vehicle":
        if keys is None:
            raise ValueError("the vehicle split needs the vehicle keys")
        unique, inverse = np.unique(keys, return_inverse=True)
        u = np.array([config.derive_seed("split", "vehicle", k) / 2**31 for k in unique])
        test = np.flatnonzero(u[inverse] < test_fraction)
    else:
        raise InputError(f"unknown split '{kind}'", column="--split", hint="use random or vehicle")
    train = np.setdiff1d(np.arange(n), test)
    if len(train) == 0 or len(test) == 0:
        raise InputError(f"the {kind} split of {n} samples leaves an empty training or test part",
                         hint="use more samples (a longer simulation or a smaller window stride)")
    return train.astype(np.int64), test.astype(np.int64)


def kfold(train_idx: np.ndarray, k: int, kind: str, keys: np.ndarray | None = None,
          seed_label: object = "") -> list[tuple[np.ndarray, np.ndarray]]:
    """k-fold cross-validation on the training part.

    Args:
        train_idx: (M,) sample indices of the training part.
        k: number of folds (paper: 10).
        kind: ``"random"`` (folds over samples) or ``"vehicle"`` (folds over
            vehicles: all windows of a vehicle in one fold).
        keys: (N,) vehicle key of every sample (indexed by ``train_idx``).
        seed_label: extra label for the seed.

    Returns:
        ``k`` pairs ``(fit_idx, val_idx)``: fold ``i`` validates on its own
        1/k and fits on the other (k-1)/k. The ``val_idx`` partition
        ``train_idx``.
    """
    train_idx = np.asarray(train_idx, dtype=np.int64)
    gen = config.rng("folds", kind, k, seed_label)
    if kind == "random":
        chunks = np.array_split(gen.permutation(train_idx), k)
    elif kind == "vehicle":
        if keys is None:
            raise ValueError("vehicle folds need the vehicle keys")
        unique, inverse = np.unique(keys[train_idx], return_inverse=True)
        if len(unique) < k:
            raise InputError(f"{len(unique)} training vehicles cannot fill {k} vehicle-level folds",
                             hint="use fewer folds or more data")
        fold_of_vehicle = np.empty(len(unique), dtype=np.int64)
        fold_of_vehicle[gen.permutation(len(unique))] = np.arange(len(unique)) % k
        chunks = [train_idx[fold_of_vehicle[inverse] == i] for i in range(k)]
    else:
        raise InputError(f"unknown split '{kind}'", column="--split", hint="use random or vehicle")
    if min(len(c) for c in chunks) == 0:
        raise InputError(f"{len(train_idx)} training samples cannot fill {k} folds",
                         hint="use fewer folds or more data")
    folds = []
    for i in range(k):
        val = np.sort(chunks[i])
        fit = np.sort(np.concatenate([chunks[j] for j in range(k) if j != i]))
        folds.append((fit, val))
    return folds
