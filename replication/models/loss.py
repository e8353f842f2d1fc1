"""The multi-task loss based on homoscedastic uncertainty (eq. 16).

    L = Lc / sigma_c^2 + Lr1 / (2 sigma_r1^2) + Lr2 / (2 sigma_r2^2)
        + log sigma_c + log sigma_r1 + log sigma_r2                     (16)

``Lc`` is the cross-entropy of the intention probabilities (eq. 10), ``Lr1``
and ``Lr2`` the mean squared errors of the longitudinal and lateral positions
(eq. 11). The sigmas are trainable and updated by Adam with the weights
(Algorithm 1, step 5). They are parametrised by ``s = log sigma`` so they stay
positive: ``1 / sigma^2 = exp(-2 s)`` and ``log sigma = s``.

Stationary point. For a regression task ``d/ds [L exp(-2 s) / 2 + s] = 0`` at
``sigma^2 = L``; for the intention ``d/ds [L exp(-2 s) + s] = 0`` at
``sigma^2 = 2 L`` (:func:`stationary_sigma2`). Adam moves a variable by about
its learning rate per update whatever the gradient's scale, so with ``s``
itself as the variable the sigmas move by about 1e-3 per update and a run of
a thousand updates never reaches that point (the task losses fall tenfold).
The paper states neither the parameterisation nor the initialisation. The
layer therefore trains ``theta = s / log_sigma_scale`` (``log_sigma_scale``
1: ``s`` itself, the literal reading): ``s`` then moves about
``log_sigma_scale`` times the learning rate per update, while eq. 16, its
gradient direction and its stationary point are unchanged (docs/deviations.md).

Diagnosis variants (docs/diagnosis.md; never the paper's TMMOE, each selected by name in a diagnosis
profile): ``trainable_sigmas=False`` keeps every sigma at its start (sigma = 1: eq. 16 reduces to
``Lc + (Lr1 + Lr2) / 2``); ``min_sigma2`` bounds a task's ``sigma^2`` below (``log sigma`` is
``max(s, log(min) / 2)``), so that eq. 16 weights it by at most ``1 / min``; ``tasks`` leaves the other
tasks out of eq. 16 (their terms and their ``log sigma``), e.g. the two regression tasks only.
"""

from __future__ import annotations

import math

import keras
from keras import ops

from replication.models.heads import TASKS


def stationary_sigma2(task: str, loss):
    """Eq. 16's stationary ``sigma^2`` for a task whose loss is ``loss``: ``2 L`` (intention), ``L`` (lon, lat)."""
    return 2.0 * loss if task == "intent" else loss


def cross_entropy(y_true, p_pred):
    """Eq. 10: ``-1/N sum_i log p_{i, y_i}`` for integer labels ``(N,)`` and probabilities ``(N, M)``.

    Probabilities are clipped to ``[1e-7, 1 - 1e-7]`` (Keras' epsilon) before the log.
    """
    return ops.mean(keras.losses.sparse_categorical_crossentropy(y_true, p_pred))


def mean_squared_error(y_true, y_pred):
    """Eq. 11: mean of ``(y - y_hat)^2`` over the N samples and the 30 future steps."""
    y_true = ops.cast(y_true, y_pred.dtype)
    return ops.mean(ops.square(y_true - y_pred))


@keras.saving.register_keras_serializable(package="replication")
class UncertaintyLoss(keras.layers.Layer):
    """Eq. 16 with trainable ``log sigma`` for the intention, lon and lat tasks.

    Call: ``layer(y_true, y_pred)`` with two dicts keyed ``"intent"`` (labels
    ``(batch,)`` int / probabilities ``(batch, 3)``), ``"lon"`` and ``"lat"``
    (``(batch, 30)`` each). Returns a dict of scalars: ``"loss"`` (eq. 16),
    ``"intent_loss"`` (Lc, eq. 10), ``"lon_loss"`` (Lr1) and ``"lat_loss"``
    (Lr2, eq. 11). :meth:`sigmas` gives the current sigmas.

    Args:
        initial_log_sigma: starting value of every ``log sigma``; 0 starts with
            sigma = 1, i.e. the plain sum Lc + (Lr1 + Lr2) / 2.
        log_sigma_scale: the trained variable of each task is
            ``log sigma / log_sigma_scale`` (module docstring); 1 trains
            ``log sigma`` itself. Must be positive.
        trainable_sigmas: ``False`` keeps every sigma at its start (a diagnosis variant).
        min_sigma2: task -> the smallest ``sigma^2`` (a diagnosis variant); ``None``: unbounded.
        tasks: the tasks of eq. 16 (a diagnosis variant: ``("lon", "lat")``); default all three.
        **kwargs: standard layer arguments.

    Example:
    >>> loss = UncertaintyLoss()
    >>> y_true = {"intent": keras.ops.array([0, 2]), "lon": keras.ops.zeros((2, 30)), "lat": keras.ops.zeros((2, 30))}
    >>> y_pred = {"intent": keras.ops.full((2, 3), 1 / 3), "lon": keras.ops.ones((2, 30)), "lat": keras.ops.zeros((2, 30))}
    >>> round(float(loss(y_true, y_pred)["loss"]), 4)  # log 3 + 1 / 2
    1.5986
    """

    def __init__(self, initial_log_sigma: float = 0.0, log_sigma_scale: float = 1.0, trainable_sigmas: bool = True,
                 min_sigma2: dict | None = None, tasks=TASKS, **kwargs):
        super().__init__(**kwargs)
        if not log_sigma_scale > 0:
            raise ValueError(f"log_sigma_scale must be positive, got {log_sigma_scale}")
        unknown = sorted(set(min_sigma2 or {}) - set(TASKS)) + sorted(set(tasks) - set(TASKS))
        if unknown or not tasks or any(not float(v) > 0 for v in (min_sigma2 or {}).values()):
            raise ValueError(f"tasks and min_sigma2 name tasks of {TASKS} (min_sigma2 positive), got "
                             f"tasks={list(tasks)}, min_sigma2={min_sigma2}")
        self.initial_log_sigma = float(initial_log_sigma)
        self.log_sigma_scale = float(log_sigma_scale)
        self.trainable_sigmas = bool(trainable_sigmas)
        self.min_sigma2 = {t: float(v) for t, v in (min_sigma2 or {}).items()}
        self.tasks = tuple(t for t in TASKS if t in tasks)
        # the trained variables are theta = log sigma / log_sigma_scale
        self.theta = {
            task: self.add_weight(
                name=f"log_sigma_{task}", shape=(),
                initializer=keras.initializers.Constant(self.initial_log_sigma / self.log_sigma_scale),
                trainable=self.trainable_sigmas and task in self.tasks,
            )
            for task in TASKS
        }
        self.built = True

    @property
    def log_sigma(self) -> dict:
        """dict task -> ``log sigma`` (scalar tensor), ``log_sigma_scale * theta`` (at least ``log(min) / 2``
        for a task of ``min_sigma2``)."""
        out = {task: self.log_sigma_scale * theta for task, theta in self.theta.items()}
        for task, low in self.min_sigma2.items():
            out[task] = ops.maximum(out[task], 0.5 * math.log(low))
        return out

    def call(self, y_true, y_pred):
        losses = {"intent": cross_entropy(y_true["intent"], y_pred["intent"]),   # eq. 10: Lc
                  "lon": mean_squared_error(y_true["lon"], y_pred["lon"]),        # eq. 11: Lr1
                  "lat": mean_squared_error(y_true["lat"], y_pred["lat"])}        # eq. 11: Lr2
        log_sigma = self.log_sigma
        # Lc / sigma_c^2, Lr1 / (2 sigma_r1^2), Lr2 / (2 sigma_r2^2), then log sigma_c + log sigma_r1 + log sigma_r2,
        # summed in this order (eq. 16)
        terms = [ops.exp(-2.0 * log_sigma[t]) * losses[t] if t == "intent" else
                 0.5 * ops.exp(-2.0 * log_sigma[t]) * losses[t] for t in self.tasks]
        terms += [log_sigma[t] for t in self.tasks]
        total = terms[0]
        for term in terms[1:]:
            total = total + term
        return {"loss": total, "intent_loss": losses["intent"], "lon_loss": losses["lon"], "lat_loss": losses["lat"]}

    def sigmas(self) -> dict:
        """dict task -> current sigma (scalar tensor), ``exp(log sigma)``."""
        return {task: ops.exp(s) for task, s in self.log_sigma.items()}

    def get_config(self):
        config = super().get_config()
        config["initial_log_sigma"] = self.initial_log_sigma
        config["log_sigma_scale"] = self.log_sigma_scale
        config["trainable_sigmas"] = self.trainable_sigmas
        config["min_sigma2"] = dict(self.min_sigma2)
        config["tasks"] = list(self.tasks)
        return config
