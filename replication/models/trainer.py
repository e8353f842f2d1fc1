"""Training wrapper: the predictive model plus the uncertainty loss (Algorithm 1).

``make_trainer(model)`` returns a compiled :class:`UncertaintyTrainer` that
calls ``model`` (same weight objects, so training the trainer trains the model)
and owns the :class:`~replication.models.loss.UncertaintyLoss` layer with the
three sigmas. Adam updates the weights and the sigmas together (Algorithm 1,
step 5). ``model.predict`` keeps taking a window and returning the three
outputs; the loss never enters the predictive graph.

    trainer = make_trainer(model)
    history = trainer.fit(X, {"intent": y_intent, "lon": y_lon, "lat": y_lat},
                          batch_size=256, epochs=200, validation_data=(Xv, yv))

``history.history`` keys: ``loss`` (eq. 16), ``intent_loss`` (eq. 10),
``lon_loss``, ``lat_loss`` (eq. 11), ``sigma_intent``, ``sigma_lon``,
``sigma_lat``, ``intent_accuracy`` and their ``val_`` versions. Losses are
sample-weighted means over the epoch's batches (as Keras' own ``loss``); the
training ``sigma_*`` are means over the epoch's steps and the ``val_sigma_*``
are the values at the end of the epoch (evaluation does not move them).
"""

from __future__ import annotations

import keras
from keras import ops

from replication.errors import InputError
from replication.models.heads import TASKS
from replication.models.loss import UncertaintyLoss

LOSS_KEYS: tuple[str, ...] = ("loss", "intent_loss", "lon_loss", "lat_loss")
SIGMA_KEYS: tuple[str, ...] = tuple(f"sigma_{task}" for task in TASKS)
HISTORY_KEYS: tuple[str, ...] = LOSS_KEYS + SIGMA_KEYS + ("intent_accuracy",)


@keras.saving.register_keras_serializable(package="replication")
class UncertaintyTrainer(keras.Model):
    """Trains ``predictor`` with eq. 16; logs the task losses, sigmas and accuracy.

    Args:
        predictor: a model mapping ``(batch, T, F)`` to the dict
            ``{"intent", "lon", "lat"}`` (:func:`build_tmmoe`, :func:`build_lstm`).
        initial_log_sigma: initial ``log sigma`` of the three tasks.
        log_sigma_scale: see :class:`~replication.models.loss.UncertaintyLoss`
            (1: Adam trains ``log sigma`` itself).
        trainable_sigmas, min_sigma2, tasks: the diagnosis variants of eq. 16
            (:class:`~replication.models.loss.UncertaintyLoss`; defaults: the paper's).
        **kwargs: ``name``, ``trainable``.

    Targets for ``fit``/``evaluate`` are a dict ``{"intent": (N,) int labels,
    "lon": (N, 30), "lat": (N, 30)}``. Sample weights are refused: eq. 16 has none.

    Example:
    >>> trainer = make_trainer(build_lstm((30, 4)))
    >>> history = trainer.fit(X, {"intent": yi, "lon": ylon, "lat": ylat}, epochs=1)  # doctest: +SKIP
    """

    def __init__(self, predictor, initial_log_sigma: float = 0.0, log_sigma_scale: float = 1.0,
                 trainable_sigmas: bool = True, min_sigma2: dict | None = None, tasks=TASKS, **kwargs):
        kwargs.setdefault("name", f"{predictor.name}_trainer")
        super().__init__(**kwargs)
        self.predictor = predictor
        self.initial_log_sigma = float(initial_log_sigma)
        self.log_sigma_scale = float(log_sigma_scale)
        self.trainable_sigmas = bool(trainable_sigmas)
        self.min_sigma2 = dict(min_sigma2 or {})
        self.tasks = tuple(tasks)
        self.uncertainty = UncertaintyLoss(self.initial_log_sigma, self.log_sigma_scale, self.trainable_sigmas,
                                           self.min_sigma2, self.tasks, name="uncertainty_loss")
        self.trackers = {key: keras.metrics.Mean(name=key) for key in LOSS_KEYS + SIGMA_KEYS}
        self.accuracy_tracker = keras.metrics.SparseCategoricalAccuracy(name="intent_accuracy")

    def call(self, inputs, training=None):
        return self.predictor(inputs, training=training)

    def compute_loss(self, x=None, y=None, y_pred=None, sample_weight=None, training=True):
        if sample_weight is not None:
            raise InputError(
                "sample weights (or class_weight) are not part of the uncertainty loss (eq. 16)",
                column="sample_weight", hint="call fit without sample_weight/class_weight",
            )
        if not isinstance(y, dict) or set(y) != set(TASKS):
            got = sorted(y) if isinstance(y, dict) else type(y).__name__
            raise InputError(
                f"training targets must be a dict with keys {list(TASKS)}, got {got}",
                column="y", hint='pass {"intent": y_intent, "lon": y_lon, "lat": y_lat}',
            )
        terms = self.uncertainty(y, y_pred)
        batch = ops.cast(ops.shape(y_pred["lon"])[0], "float32")
        for key in LOSS_KEYS:
            self.trackers[key].update_state(terms[key], sample_weight=batch)
        for task, sigma in self.uncertainty.sigmas().items():
            self.trackers[f"sigma_{task}"].update_state(sigma)
        self.accuracy_tracker.update_state(y["intent"], y_pred["intent"])
        return terms["loss"]

    def compute_metrics(self, x, y, y_pred, sample_weight=None):
        return self.get_metrics_result()

    @property
    def metrics(self):
        return [self.trackers[key] for key in LOSS_KEYS + SIGMA_KEYS] + [self.accuracy_tracker]

    def sigmas(self) -> dict:
        """dict task -> current sigma as a Python float."""
        return {task: float(s) for task, s in self.uncertainty.sigmas().items()}

    def get_config(self):
        return {
            "name": self.name,
            "trainable": self.trainable,
            "predictor": keras.saving.serialize_keras_object(self.predictor),
            "initial_log_sigma": self.initial_log_sigma,
            "log_sigma_scale": self.log_sigma_scale,
            "trainable_sigmas": self.trainable_sigmas,
            "min_sigma2": dict(self.min_sigma2),
            "tasks": list(self.tasks),
        }

    @classmethod
    def from_config(cls, config):
        config = dict(config)
        config["predictor"] = keras.saving.deserialize_keras_object(config["predictor"])
        return cls(**config)


def make_trainer(model, learning_rate: float = 1e-3, initial_log_sigma: float = 0.0,
                 log_sigma_scale: float = 1.0, **loss_kwargs) -> UncertaintyTrainer:
    """Wrap ``model`` in a compiled :class:`UncertaintyTrainer` (Adam, eq. 16).

    Args:
        model: the predictive model (shares its weights with the trainer).
        learning_rate: Adam learning rate. The paper names Adam ("The optimizer
            is Adam") but no rate; 1e-3 is the Keras default (Keras 2.11 too).
        initial_log_sigma: initial ``log sigma`` of the three tasks (0: sigma = 1).
        log_sigma_scale: ``log sigma`` is trained as ``log_sigma_scale * theta``
            (:class:`~replication.models.loss.UncertaintyLoss`; 1: the literal reading).
        **loss_kwargs: ``trainable_sigmas``, ``min_sigma2``, ``tasks``: a diagnosis variant of eq. 16
            (:class:`UncertaintyTrainer`).

    Returns:
        The compiled trainer; ``trainer.fit(X, {"intent", "lon", "lat"})``.
    """
    trainer = UncertaintyTrainer(model, initial_log_sigma=initial_log_sigma, log_sigma_scale=log_sigma_scale,
                                 **loss_kwargs)
    trainer.compile(optimizer=keras.optimizers.Adam(learning_rate=learning_rate))
    return trainer
