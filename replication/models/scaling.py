"""A trained model that takes raw windows and returns metres.

Training works in standardised units (inputs per feature, targets per horizon
step; :mod:`replication.experiments.normalise`), so eq. 16 sees tasks of
comparable scale. The model a run saves wraps the trained network between
the two transforms, so that it needs nothing beside the ``.keras`` file:

    raw window (batch, T, F)  --Standardise-->  network  --Unstandardise (lon, lat)-->  metres

    model = keras.saving.load_model("tmmoe_6s_random_f0.keras")   # after `import replication.models`
    out = model.predict(X_raw)       # {"intent": (N, 3), "lon": (N, 30) m, "lat": (N, 30) m}
    model.feature_names              # the F input features, in order

The statistics are constructor arguments (so they are in the config, as for
``keras.layers.Normalization`` with a given mean and variance) and the layers
compute exactly what the NumPy transforms of the protocol compute.
"""

from __future__ import annotations

import keras
import numpy as np
from keras import ops

from replication.models.heads import TASKS
from replication.models.kinematic import KinematicPath

REGRESSION_TASKS: tuple[str, ...] = ("lon", "lat")


def _vector(values, name: str) -> list[float]:
    array = np.asarray(values, dtype=np.float32)
    if array.ndim != 1 or array.size == 0 or not np.isfinite(array).all():
        raise ValueError(f"{name} must be a non-empty 1-D array of finite numbers, got shape {array.shape}")
    return [float(v) for v in array]


class _Affine(keras.layers.Layer):
    """Shared part of the two scaling layers: a fixed per-channel mean and std."""

    def __init__(self, mean, std, **kwargs):
        super().__init__(**kwargs)
        self.mean = _vector(mean, "mean")
        self.std = _vector(std, "std")
        if len(self.mean) != len(self.std):
            raise ValueError(f"mean ({len(self.mean)}) and std ({len(self.std)}) differ in length")
        if min(self.std) <= 0:
            raise ValueError("std must be positive")
        self._mean = np.asarray(self.mean, np.float32)
        self._std = np.asarray(self.std, np.float32)

    def build(self, input_shape):
        channels = input_shape[-1]
        if channels is not None and channels != len(self.mean):
            raise ValueError(f"{self.name}: input has {channels} channels, the statistics {len(self.mean)}")
        self.built = True

    def compute_output_shape(self, input_shape):
        return input_shape

    def get_config(self):
        config = super().get_config()
        config.update({"mean": list(self.mean), "std": list(self.std)})
        return config


@keras.saving.register_keras_serializable(package="replication")
class Standardise(_Affine):
    """``(x - mean) / std`` over the last axis, with fixed statistics.

    Args:
        mean: (C,) per-channel mean (a run's ``norm_x_mean``).
        std: (C,) per-channel standard deviation, positive (``norm_x_std``).
        **kwargs: ``name``, ``dtype`` and the other base layer arguments.

    Input shape: ``(..., C)``; output shape: the same.

    Example:
    >>> layer = Standardise(mean=[10.0, 0.0], std=[2.0, 0.5])
    >>> keras.ops.convert_to_numpy(layer(np.array([[12.0, 1.0]], "float32"))).tolist()
    [[1.0, 2.0]]
    """

    def call(self, inputs):
        inputs = ops.cast(inputs, self.compute_dtype)
        return (inputs - ops.cast(self._mean, self.compute_dtype)) / ops.cast(self._std, self.compute_dtype)


@keras.saving.register_keras_serializable(package="replication")
class Unstandardise(_Affine):
    """``x * std + mean`` over the last axis: standard units back to metres.

    Args:
        mean: (C,) per-channel mean of the target (a run's ``norm_lon_mean``).
        std: (C,) per-channel standard deviation of the target, positive.
        **kwargs: ``name``, ``dtype`` and the other base layer arguments.

    Input shape: ``(..., C)``; output shape: the same.

    Example:
    >>> layer = Unstandardise(mean=[10.0, 0.0], std=[2.0, 0.5])
    >>> keras.ops.convert_to_numpy(layer(np.array([[1.0, 2.0]], "float32"))).tolist()
    [[12.0, 1.0]]
    """

    def call(self, inputs):
        inputs = ops.cast(inputs, self.compute_dtype)
        return inputs * ops.cast(self._std, self.compute_dtype) + ops.cast(self._mean, self.compute_dtype)


@keras.saving.register_keras_serializable(package="replication")
class ScaledPredictor(keras.Model):
    """A trained network between the input standardisation and the inverse on its lon/lat heads.

    A functional model: input ``(batch, T, F)`` in the units of the samples
    file (metres, m/s, ...; features in the order of ``feature_names``),
    outputs ``{"intent": (batch, 3) probabilities, "lon": (batch, 30) m,
    "lat": (batch, 30) m}`` (displacements from the window's last position at
    0.1 ... 3.0 s). The network itself (``predictor``) keeps working in
    standard units; its weights are shared, not copied.

    Args:
        predictor: the network trained on standardised data (``TMMOE``,
            ``LSTMBaseline``), input ``(batch, T, F)``, outputs ``intent``,
            ``lon``, ``lat``.
        x_mean, x_std: (F,) input statistics of the fitting part.
        lon_mean, lon_std, lat_mean, lat_std: (30,) target statistics per
            horizon step.
        feature_names: the F input feature names, in order (``None``: unnamed).
        kinematic_paths: ``{task: feature index}``: add that feature's constant-velocity
            displacement (:class:`~replication.models.kinematic.KinematicPath`) to the task's
            metres, the network then predicting the residual (the extension models,
            docs/extension.md); ``None``: the paper's models.
        **kwargs: ``name``, ``trainable``.

    Example:
    >>> from replication.models import build_lstm
    >>> net = build_lstm((30, 2))
    >>> model = ScaledPredictor(net, [0.0, 1.0], [1.0, 2.0], [0.0] * 30, [1.0] * 30, [0.0] * 30, [1.0] * 30)
    >>> tuple(model(np.zeros((4, 30, 2), "float32"))["lon"].shape)
    (4, 30)
    """

    def __init__(self, predictor, x_mean, x_std, lon_mean, lon_std, lat_mean, lat_std,
                 feature_names=None, kinematic_paths=None, **kwargs):

        shape = tuple(predictor.inputs[0].shape)[1:]
        window = keras.Input(shape=shape, name="raw_window")
        standard = Standardise(x_mean, x_std, name="standardise")(window)  # Shape: (batch, T, F)
        out = predictor(standard)
        stats = {"lon": (lon_mean, lon_std), "lat": (lat_mean, lat_std)}
        outputs = {}
        for task in TASKS:
            if task in REGRESSION_TASKS:
                mean, std = stats[task]
                outputs[task] = Unstandardise(mean, std, name=f"metres_{task}")(out[task])  # (batch, 30) m
                if kinematic_paths and task in kinematic_paths:
                    path = KinematicPath(kinematic_paths[task], name=f"path_{task}")(window)  # (batch, 30) m
                    outputs[task] = keras.layers.Add(name=f"residual_plus_path_{task}")([outputs[task], path])
            else:
                outputs[task] = out[task]
        kwargs.setdefault("name", f"{predictor.name}_scaled")
        super().__init__(inputs=window, outputs=outputs, **kwargs)
        self.predictor = predictor
        self.x_mean = _vector(x_mean, "x_mean")
        self.x_std = _vector(x_std, "x_std")
        self.lon_mean = _vector(lon_mean, "lon_mean")
        self.lon_std = _vector(lon_std, "lon_std")
        self.lat_mean = _vector(lat_mean, "lat_mean")
        self.lat_std = _vector(lat_std, "lat_std")
        self.feature_names = None if feature_names is None else [str(n) for n in feature_names]
        self.kinematic_paths = None if not kinematic_paths else {str(t): int(i) for t, i in kinematic_paths.items()}
        if self.feature_names is not None and len(self.feature_names) != shape[-1]:
            raise ValueError(f"{len(self.feature_names)} feature names for {shape[-1]} input features")

    @property
    def timesteps(self) -> int:
        return int(self.inputs[0].shape[1])

    def gate_weights(self, x, batch_size: int = 256) -> dict:
        """The network's gate weights for raw windows ``x`` (TMMOE only); see ``TMMOE.gate_weights``."""
        if not hasattr(self.predictor, "gate_weights"):
            raise AttributeError(f"{self.predictor.name} has no gates")
        x = (np.asarray(x, np.float32) - np.float32(self.x_mean)) / np.float32(self.x_std)
        return self.predictor.gate_weights(x.astype(np.float32), batch_size=batch_size)

    def get_config(self):
        return {
            "name": self.name,
            "trainable": self.trainable,
            "predictor": keras.saving.serialize_keras_object(self.predictor),
            "x_mean": list(self.x_mean),
            "x_std": list(self.x_std),
            "lon_mean": list(self.lon_mean),
            "lon_std": list(self.lon_std),
            "lat_mean": list(self.lat_mean),
            "lat_std": list(self.lat_std),
            "feature_names": None if self.feature_names is None else list(self.feature_names),
            # only the extension models have the key, so that the paper's models' configs are as before
            **({"kinematic_paths": dict(self.kinematic_paths)} if self.kinematic_paths else {}),
        }

    @classmethod
    def from_config(cls, config):
        config = dict(config)
        config["predictor"] = keras.saving.deserialize_keras_object(config["predictor"])
        return cls(**config)


def scaled_predictor(predictor, standardiser, feature_names=None, kinematic_paths=None) -> ScaledPredictor:
    """Wrap a network trained in standard units with a run's :class:`Standardiser`.

    Args:
        predictor: the trained network.
        standardiser: ``replication.experiments.normalise.Standardiser`` of the run.
        feature_names: the input feature names, in order.
        kinematic_paths: ``{task: feature index}`` of an extension model (see :class:`ScaledPredictor`).

    Returns:
        :class:`ScaledPredictor` sharing ``predictor``'s weights.
    """
    s = standardiser
    return ScaledPredictor(predictor, s.x_mean, s.x_std, s.lon_mean, s.lon_std, s.lat_mean, s.lat_std,
                           feature_names=feature_names, kinematic_paths=kinematic_paths)
