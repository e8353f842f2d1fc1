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
"""

from __future__ import annotations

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
        **kwargs: standard layer arguments.

    Example:
    >>> loss = UncertaintyLoss()
    >>> y_true = {"intent": keras.ops.array([0, 2]), "lon": keras.ops.zeros((2, 30)), "lat": keras.ops.zeros((2, 30))}
    >>> y_pred = {"intent": keras.ops.full((2, 3), 1 / 3), "lon": keras.ops.ones((2, 30)), "lat": keras.ops.zeros((2, 30))}
    >>> round(float(loss(y_true, y_pred)["loss"]), 4)  # log 3 + 1 / 2
    1.5986
    """

    def __init__(self, initial_log_sigma: float = 0.0, log_sigma_scale: float = 1.0, **kwargs):
        super().__init__(**kwargs)
        if not log_sigma_scale > 0:
            raise ValueError(f"log_sigma_scale must be positive, got {log_sigma_scale}")
        self.initial_log_sigma = float(initial_log_sigma)
        self.log_sigma_scale = float(log_sigma_scale)
        # the trained variables are theta = log sigma / log_sigma_scale
        self.theta = {
            task: self.add_weight(
                name=f"log_sigma_{task}", shape=(),
                initializer=keras.initializers.Constant(self.initial_log_sigma / self.log_sigma_scale),
                trainable=True,
            )
            for task in TASKS
        }
        self.built = True

    @property
    def log_sigma(self) -> dict:
        """dict task -> ``log sigma`` (scalar tensor), ``log_sigma_scale * theta``."""
        return {task: self.log_sigma_scale * theta for task, theta in self.theta.items()}

    def call(self, y_true, y_pred):
        l_c = cross_entropy(y_true["intent"], y_pred["intent"])   # eq. 10
        l_r1 = mean_squared_error(y_true["lon"], y_pred["lon"])   # eq. 11
        l_r2 = mean_squared_error(y_true["lat"], y_pred["lat"])   # eq. 11
        log_sigma = self.log_sigma
        s_c, s_r1, s_r2 = (log_sigma[t] for t in TASKS)
        total = (
            ops.exp(-2.0 * s_c) * l_c             # Lc / sigma_c^2
            + 0.5 * ops.exp(-2.0 * s_r1) * l_r1   # Lr1 / (2 sigma_r1^2)
            + 0.5 * ops.exp(-2.0 * s_r2) * l_r2   # Lr2 / (2 sigma_r2^2)
            + s_c + s_r1 + s_r2                   # log sigma_c + log sigma_r1 + log sigma_r2
        )
        return {"loss": total, "intent_loss": l_c, "lon_loss": l_r1, "lat_loss": l_r2}

    def sigmas(self) -> dict:
        """dict task -> current sigma (scalar tensor), ``exp(log sigma)``."""
        return {task: ops.exp(s) for task, s in self.log_sigma.items()}

    def get_config(self):
        config = super().get_config()
        config["initial_log_sigma"] = self.initial_log_sigma
        config["log_sigma_scale"] = self.log_sigma_scale
        return config
