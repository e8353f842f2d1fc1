"""The task-specific mixture of experts, eq. 3: f^k = sum_i g^k_i f_i."""

from __future__ import annotations

import keras
from keras import ops


@keras.saving.register_keras_serializable(package="replication")
class ExpertMixture(keras.layers.Layer):
    """Weighted sum of the experts with one task's gate weights (eq. 3).

        f^k(x_t) = sum_{i=1}^{n} g^k(x_t)_i f_i(x_t)

    Inputs: ``[experts, gate]`` with ``experts`` ``(batch, n, units)`` (the
    ``f_i``) and ``gate`` ``(batch, n)`` (the ``g^k_i``, summing to 1).
    Output: ``(batch, units)``, the input of task k's tower ``h^k`` (eq. 2).

    Args:
        **kwargs: standard layer arguments (``name``, ``dtype`` ...).

    Example:
    >>> experts = keras.ops.ones((2, 12, 64))
    >>> gate = keras.ops.full((2, 12), 1 / 12)
    >>> tuple(ExpertMixture()([experts, gate]).shape)
    (2, 64)
    """

    def build(self, input_shape):
        experts_shape, gate_shape = (tuple(s) for s in input_shape)
        if len(experts_shape) != 3 or len(gate_shape) != 2:
            raise ValueError(
                f"ExpertMixture expects [experts (batch, n, units), gate (batch, n)], "
                f"got shapes {experts_shape} and {gate_shape}"
            )
        if experts_shape[1] is not None and gate_shape[1] is not None and experts_shape[1] != gate_shape[1]:
            raise ValueError(
                f"ExpertMixture: {experts_shape[1]} experts but the gate has {gate_shape[1]} weights"
            )

    def call(self, inputs):
        experts, gate = inputs
        # Shape: (batch, n, 1) * (batch, n, units) -> sum over n -> (batch, units)
        return ops.sum(ops.expand_dims(gate, -1) * experts, axis=1)

    def compute_output_shape(self, input_shape):
        experts_shape = tuple(input_shape[0])
        return (experts_shape[0], experts_shape[2])
