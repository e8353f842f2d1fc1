"""The expert layer: ``n`` independent LSTM experts over the shared sequence.

Paper, The Expert Layer: "each expert network is built as an independent LSTM
model"; Experimental Details: "the number of expert networks is set to 12, and
each expert network is implemented using an independent LSTM model with 64
units". Expert ``i`` is ``f_i`` of eq. 3; its output is the last hidden state.

Two interchangeable recurrences build the same block:

* ``"separate"``: one ``keras.layers.LSTM`` per expert (``expert_00`` ...),
  stacked by :class:`StackExperts` into ``(batch, n, units)``;
* ``"fused"``: one ``replication.models.fused.FusedLSTM(units, groups=n)``,
  numerically equal to ``n`` separate LSTMs; the default, about 1.1x faster
  training on 2 CPU cores (docs/performance.md).
"""

from __future__ import annotations

import keras
from keras import ops

from replication.errors import InputError

RECURRENCES: tuple[str, ...] = ("separate", "fused")


def check_recurrence(recurrence: str) -> str:
    """Return ``recurrence`` if it is one of :data:`RECURRENCES`, else raise InputError."""
    if recurrence not in RECURRENCES:
        raise InputError(
            f"unknown recurrence {recurrence!r}",
            column="recurrence",
            hint=f"use one of {', '.join(RECURRENCES)}",
        )
    return recurrence


def fused_lstm_class():
    """Import ``FusedLSTM`` lazily; raise InputError if the module is absent."""
    try:
        from replication.models.fused import FusedLSTM
    except ModuleNotFoundError as exc:
        if exc.name != "replication.models.fused":
            raise
        raise InputError(
            "recurrence='fused' needs replication/models/fused.py (FusedLSTM), "
            "which is not present in this installation",
            column="recurrence",
            hint="use recurrence='separate' (same numbers, slower)",
        ) from None
    return FusedLSTM


@keras.saving.register_keras_serializable(package="replication")
class StackExperts(keras.layers.Layer):
    """Stack the outputs of ``n`` experts into one tensor.

    Input: a list of ``n`` tensors ``(batch, units)`` (the experts ``f_i(x_t)``
    of eq. 3). Output: ``(batch, n, units)``, expert ``i`` at index ``i``.

    Args:
        **kwargs: standard layer arguments (``name``, ``dtype`` ...).

    Example:
    >>> a, b = keras.ops.ones((2, 4)), keras.ops.zeros((2, 4))
    >>> tuple(StackExperts()([a, b]).shape)
    (2, 2, 4)
    """

    def call(self, inputs):
        # Shape: n x (batch, units) -> (batch, n, units)
        return ops.stack(list(inputs), axis=1)

    def compute_output_shape(self, input_shape):
        first = tuple(input_shape[0])
        return (first[0], len(input_shape), *first[1:])


def expert_block(sequence, num_experts: int, units: int, recurrence: str):
    """The experts ``f_1 ... f_n`` of eq. 3 applied to the shared sequence.

    Args:
        sequence: KerasTensor ``(batch, T, C)``, the shared TCN output.
        num_experts: ``n`` (paper: 12).
        units: LSTM units per expert (paper: 64).
        recurrence: ``"separate"`` or ``"fused"`` (see module docstring).

    Returns:
        KerasTensor ``(batch, n, units)``: last hidden state of each expert.
    """
    if check_recurrence(recurrence) == "fused":
        return fused_lstm_class()(units, groups=num_experts, name="experts")(sequence)
    outputs = [keras.layers.LSTM(units, name=f"expert_{i:02d}")(sequence) for i in range(num_experts)]
    return StackExperts(name="experts")(outputs)
