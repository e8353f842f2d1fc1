"""Project-wide constants, paths and the one place where seeds are set.

Every random number in the package derives from ``SEED`` (override with the
``TMMOE_SEED`` environment variable) through :func:`set_global_seed` or
:func:`rng`. Unit conversions and the numbers the paper reports live here too,
so that code and reports quote the same values.
"""

from __future__ import annotations

import hashlib
import os
import random
from pathlib import Path

import numpy as np

# --- seeds -----------------------------------------------------------------
SEED: int = int(os.environ.get("TMMOE_SEED", "2023"))


def derive_seed(*parts: object, base: int | None = None) -> int:
    """A stable 31-bit seed derived from ``base`` (default ``SEED``) and labels.

    ``derive_seed("split", "vehicle")`` gives the same integer on every machine
    and Python version (it hashes the text with SHA-256, not Python's ``hash``).
    """
    base = SEED if base is None else base
    text = "/".join([str(base), *map(str, parts)])
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:4], "little") & 0x7FFFFFFF


def rng(*parts: object, base: int | None = None) -> np.random.Generator:
    """A NumPy generator seeded by :func:`derive_seed` with the same labels."""
    return np.random.default_rng(derive_seed(*parts, base=base))


def set_global_seed(seed: int | None = None, deterministic_ops: bool = True) -> int:
    """Seed Python, NumPy and (if imported or importable) TensorFlow/Keras.

    With ``deterministic_ops`` TensorFlow's op determinism is enabled, so the
    same seed gives the same trained weights on the same machine.
    Returns the seed used.
    """
    seed = SEED if seed is None else int(seed)
    random.seed(seed)
    np.random.seed(seed)
    try:
        import keras
        import tensorflow as tf
    except ImportError:  # pragma: no cover - TF is a hard dependency
        return seed
    keras.utils.set_random_seed(seed)
    if deterministic_ops:
        tf.config.experimental.enable_op_determinism()
    return seed


# --- units -----------------------------------------------------------------
FPS: int = 30                 # CitySim frame rate (paper, DATASET)
FT_TO_M: float = 0.3048
MPH_TO_MS: float = 0.44704
SMOOTH_WINDOW_FRAMES: int = 15   # moving average of 0.5 s (paper, Data Processing)
DOWNSAMPLE: int = 3              # "sampling rate is configured at 3": 30 Hz -> 10 Hz
STEP_HZ: int = FPS // DOWNSAMPLE  # 10 Hz
LANE_WIDTH_M: float = 3.75       # paper, DATASET
HORIZON_S: int = 3               # prediction window (paper, Driving Intention Labeling)
HORIZON_STEPS: int = HORIZON_S * STEP_HZ  # 30
INPUT_LENGTHS_S: tuple[int, ...] = (3, 6, 9)  # D (paper, Performance Evaluation)

# Intention classes. Paper one-hot: LK (1,0,0), LLC/LCL (0,1,0), RLC/LCR (0,0,1).
INTENT_CLASSES: tuple[str, ...] = ("LK", "LCL", "LCR")
INTENT_INDEX: dict[str, int] = {name: i for i, name in enumerate(INTENT_CLASSES)}

# --- paths -----------------------------------------------------------------
PACKAGE_DIR: Path = Path(__file__).resolve().parent


def _root() -> Path:
    """The repository root when running from a checkout, else the current directory.

    An editable install (``make install``) or ``PYTHONPATH`` runs the package
    from its checkout, whose ``data/``, ``results/`` and ``figures/`` the
    Makefile uses. An installed wheel lives in ``site-packages``: its data and
    results go under the directory it is run from (override with the
    ``DATA_DIR``, ``RESULTS_DIR`` and ``FIGURES_DIR`` environment variables or
    the commands' flags).
    """
    checkout = PACKAGE_DIR.parent
    if (checkout / "setup.cfg").is_file() and (checkout / "Makefile").is_file():
        return checkout
    return Path.cwd()


ROOT: Path = _root()
"""The repository (or, installed, the current directory): the base of every profile's default directories
(:func:`replication.profiles.default_dirs`)."""

