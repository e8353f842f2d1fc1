"""The extension models' linear path inside the graph (:mod:`replication.extension`; not the paper's).

    raw window (batch, T, F) --Standardise--> network --Unstandardise--> residual (m)  }
    raw window (batch, T, F) --KinematicPath--> v t (m)                                 } summed per task

:class:`~replication.models.scaling.ScaledPredictor` adds the path when it is
given ``kinematic_paths``, so a saved extension model needs nothing beside its
``.keras`` file.
"""

from __future__ import annotations

import keras
import numpy as np
from keras import ops

from replication import config


@keras.saving.register_keras_serializable(package="replication")
class KinematicPath(keras.layers.Layer):
    """``v t`` from one feature of the window's last step: the constant-velocity displacement.

    Computes what :func:`replication.extension.extrapolate` computes, in the same float32 products.

    Args:
        feature_index: the velocity feature's index in the window's last axis.
        horizon_steps: number of horizon times (30: 0.1 ... 3.0 s).
        step_hz: their rate (10 Hz).
        **kwargs: ``name``, ``dtype`` and the other base layer arguments.

    Input shape: ``(batch, T, F)`` raw window; output shape: ``(batch, horizon_steps)`` metres.

    Example:
    >>> layer = KinematicPath(feature_index=1, horizon_steps=3)
    >>> keras.ops.convert_to_numpy(layer(np.array([[[0.0, 5.0], [0.0, 10.0]]], "float32"))).round(3).tolist()
    [[1.0, 2.0, 3.0]]
    """

    def __init__(self, feature_index, horizon_steps=config.HORIZON_STEPS, step_hz=config.STEP_HZ, **kwargs):
        super().__init__(**kwargs)
        self.feature_index = int(feature_index)
        self.horizon_steps = int(horizon_steps)
        self.step_hz = int(step_hz)
        self._times = (np.arange(1, self.horizon_steps + 1) / self.step_hz).astype(np.float32)

    def build(self, input_shape):
        features = input_shape[-1]
        if features is not None and not 0 <= self.feature_index < features:
            raise ValueError(f"{self.name}: feature {self.feature_index} of a window with {features} features")
        self.built = True

    def call(self, inputs):
        v = ops.cast(inputs[:, -1, self.feature_index], "float32")         # Shape: (batch,)
        return v[:, None] * ops.convert_to_tensor(self._times)[None, :]    # Shape: (batch, horizon_steps)

    def compute_output_shape(self, input_shape):
        return (input_shape[0], self.horizon_steps)

    def get_config(self):
        out = super().get_config()
        out.update({"feature_index": self.feature_index, "horizon_steps": self.horizon_steps,
                    "step_hz": self.step_hz})
        return out
