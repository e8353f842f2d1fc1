"""Standardisation fitted on a training fold only.

The samples are stored in physical units (metres, m/s, ...). Each run fits a
:class:`Standardiser` on its fitting part (the 9/10 of the training part that
the fold trains on) and applies it unchanged to the validation fold and the
test set, so no statistic of held-out data leaks into training.

Inputs are standardised per feature over samples and time steps; the two
trajectory targets per horizon step (so the 30 outputs of a task have unit
scale). Predictions are mapped back to metres with :meth:`inverse_target`
before any metric is computed.
"""

from __future__ import annotations

import dataclasses

import numpy as np

_MIN_STD = 1e-6


@dataclasses.dataclass(frozen=True)
class Standardiser:
    """Per-feature and per-step mean and standard deviation.

    Attributes:
        x_mean, x_std: (F,) over samples and time steps of ``X``.
        lon_mean, lon_std, lat_mean, lat_std: (30,) per horizon step.
    """

    x_mean: np.ndarray
    x_std: np.ndarray
    lon_mean: np.ndarray
    lon_std: np.ndarray
    lat_mean: np.ndarray
    lat_std: np.ndarray

    @classmethod
    def fit(cls, X: np.ndarray, y_lon: np.ndarray, y_lat: np.ndarray) -> "Standardiser":
        """Fit on the fitting part only.

        Args:
            X: (N, T, F) inputs.
            y_lon, y_lat: (N, 30) targets in metres.
        """
        flat = X.reshape(-1, X.shape[-1]).astype(np.float64)

        def stats(a, axis):
            mean = a.mean(axis=axis)
            std = a.std(axis=axis)
            return mean.astype(np.float32), np.where(std < _MIN_STD, 1.0, std).astype(np.float32)

        x_mean, x_std = stats(flat, 0)
        lon_mean, lon_std = stats(np.asarray(y_lon, np.float64), 0)
        lat_mean, lat_std = stats(np.asarray(y_lat, np.float64), 0)
        return cls(x_mean, x_std, lon_mean, lon_std, lat_mean, lat_std)

    def transform_x(self, X: np.ndarray) -> np.ndarray:
        """(N, T, F) -> (N, T, F) float32, standardised."""
        return ((X - self.x_mean) / self.x_std).astype(np.float32)

    def transform_target(self, task: str, y: np.ndarray) -> np.ndarray:
        """Metres -> standard units for ``task`` in ``{"lon", "lat"}``; (N, 30)."""
        mean, std = self._target(task)
        return ((y - mean) / std).astype(np.float32)

    def inverse_target(self, task: str, y: np.ndarray) -> np.ndarray:
        """Standard units -> metres for ``task``; (N, 30)."""
        mean, std = self._target(task)
        return (np.asarray(y, np.float32) * std + mean).astype(np.float32)

    def _target(self, task: str):
        if task == "lon":
            return self.lon_mean, self.lon_std
        if task == "lat":
            return self.lat_mean, self.lat_std
        raise ValueError(f"unknown regression task {task!r}")

    def as_arrays(self, prefix: str = "norm_") -> dict[str, np.ndarray]:
        """The statistics as named arrays (saved beside the predictions)."""
        return {prefix + f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
