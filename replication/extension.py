"""The extension models: the paper's networks with a linear path from the last observed step.

Not the paper's. ``tmmoe-cv`` and ``lstm-cv`` are the paper's TMMOE and its
LSTM baseline trained on the residual over a fixed constant-velocity
extrapolation from the window's last step, which their saved model adds back
inside its graph (:class:`replication.models.kinematic.KinematicPath`)::

    lon(t) = v_lon t + residual_lon(t),   lat(t) = v_lat t + residual_lat(t),   t = 0.1 ... 3.0 s

(``tmmoe-cv-lon`` and ``lstm-cv-lon``: the longitudinal path only, the lateral position as the paper's)

with ``v_lon``, ``v_lat`` the target's velocity features at the window's last
step: the ``constant_velocity`` baseline of Table 1. Why: docs/diagnosis.md
(the networks do not learn the near-identity map from the last velocity to the
first metres; a residual LSTM beats ridge). What it changes: docs/extension.md.
This module holds no Keras, so profiles and the command line import it freely.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from replication import config
from replication.errors import InputError


@dataclasses.dataclass(frozen=True)
class Extension:
    """One extension model: the paper's network ``base`` plus a kinematic path per task.

    Attributes:
        name: the model's name in profiles and run files (``tmmoe-cv``).
        base: the paper's network it trains (``tmmoe`` or ``lstm``), with that model's seed, so that
            the two start from the same weights and see the same batches.
        paths: ``(task, velocity feature)`` for each task that gets a path.
        label: the name tables print.
    """

    name: str
    base: str
    paths: tuple[tuple[str, str], ...]
    label: str

    def feature_indices(self, feature_names, path=None) -> dict[str, int]:
        """task -> index of its velocity feature in ``feature_names``; InputError naming a missing one."""
        names = [str(n) for n in feature_names]
        missing = [f for _, f in self.paths if f not in names]
        if missing:
            raise InputError(f"the {self.name} model needs the features {missing}", path=path,
                             column="feature_names", hint="regenerate the samples with `tmmoe data`")
        return {task: names.index(feature) for task, feature in self.paths}

    def extrapolations(self, X: np.ndarray, feature_names, path=None) -> dict[str, np.ndarray]:
        """task -> (N, 30) float32 metres of its path, from raw windows ``X`` (N, T, F)."""
        return {task: extrapolate(X, i) for task, i in self.feature_indices(feature_names, path).items()}


CV_PATHS = (("lon", "v_lon"), ("lat", "v_lat"))
LON_PATH = (("lon", "v_lon"),)
EXTENSIONS: dict[str, Extension] = {
    "tmmoe-cv": Extension("tmmoe-cv", "tmmoe", CV_PATHS, "TMMOE-CV (extension)"),
    "lstm-cv": Extension("lstm-cv", "lstm", CV_PATHS, "LSTM-CV (extension)"),
    # the variant without the lateral path: the network predicts the lateral position itself, as the paper's
    "tmmoe-cv-lon": Extension("tmmoe-cv-lon", "tmmoe", LON_PATH, "TMMOE-CV, longitudinal path only (extension)"),
    "lstm-cv-lon": Extension("lstm-cv-lon", "lstm", LON_PATH, "LSTM-CV, longitudinal path only (extension)"),
}
"""The extension models by name, beside the paper's ``tmmoe`` and ``lstm``: constant velocity on both tasks
(``-cv``), or on the longitudinal position only (``-cv-lon``)."""


def network_of(model: str) -> str:
    """The paper's network a model trains: itself, or an extension model's base (``tmmoe-cv`` -> ``tmmoe``)."""
    ext = EXTENSIONS.get(model)
    return model if ext is None else ext.base


def horizon_times() -> np.ndarray:
    """(30,) float32 prediction times 0.1 ... 3.0 s after the window end."""
    return (np.arange(1, config.HORIZON_STEPS + 1) / config.STEP_HZ).astype(np.float32)


def extrapolate(X: np.ndarray, feature_index: int) -> np.ndarray:
    """(N, T, F) raw windows -> (N, 30) float32 ``v t``, ``v`` the feature at the last step.

    The float32 products :class:`~replication.models.kinematic.KinematicPath` computes, bit for bit.
    """
    v = np.asarray(np.asarray(X)[:, -1, feature_index], np.float32)
    return (v[:, None] * horizon_times()[None, :]).astype(np.float32)
