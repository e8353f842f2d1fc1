"""`FusedLSTM`: many independent LSTMs over the same input, run as one recurrence.

TMMOE's expert layer is 12 independent LSTM(64) experts that all read the TCN
output, and its gates are LSTMs over the same sequence (paper, "The Expert
Layer": "each expert network is built as an independent LSTM model"; the gates
follow eqs. 5-9). Written as separate ``keras.layers.LSTM`` layers, every time
step costs 12 small matrix products and 12 sets of element-wise gate updates,
each a separate op. `FusedLSTM` stacks the weights of the ``groups`` LSTMs and
runs one batched step per time step: the same mathematics, not an
approximation (see ``tests/test_fused.py``, which loads 12 Keras LSTMs into one
fused layer and compares outputs and gradients).

Per group ``g`` and time step ``t`` (gate order i, f, c, o as in
``keras.layers.LSTM``)::

    z_t = x_t W_g + h_{t-1} U_g + b_g                  # (batch, 4 * units)
    i_t = sigmoid(z_t[i])                              # eq. 7
    f_t = sigmoid(z_t[f])                              # eq. 8
    o_t = sigmoid(z_t[o])                              # eq. 9
    c_t = f_t * c_{t-1} + i_t * tanh(z_t[c])           # eq. 6
    h_t = o_t * tanh(c_t)                              # eq. 5

All groups share ``x_t``; the input product ``x_t W`` is one batched matmul
``(G, B, F) x (G, F, 4u)`` (``x_t`` broadcast to every group) and the
recurrent product one batched matmul ``(G, B, u) x (G, u, 4u)`` per step. (Projecting the whole sequence at once,
``(B, T, F) x (F, G * 4u)``, was measured slower on CPU: its ``(T, G, B, 4u)``
intermediate does not fit in cache; see ``docs/performance.md``.)
"""

from __future__ import annotations

import keras
from keras import ops

from replication.errors import InputError


def _per_group(initializer_name: str, groups: int):
    """An initializer for a ``(groups, *shape)`` weight that draws each group
    like a separate Keras LSTM would (fresh initializer instance per group)."""

    def init(shape, dtype=None):
        return ops.stack([keras.initializers.get(initializer_name)(tuple(shape[1:]), dtype=dtype)
                          for _ in range(groups)])

    return init


def _lstm_bias(groups: int):
    """Keras ``unit_forget_bias=True``: zeros, except ones for the forget gate."""

    def init(shape, dtype=None):
        units = shape[-1] // 4
        one = ops.concatenate([ops.zeros((units,), dtype=dtype), ops.ones((units,), dtype=dtype),
                               ops.zeros((2 * units,), dtype=dtype)])
        return ops.stack([one] * groups)

    return init


@keras.saving.register_keras_serializable(package="replication")
class FusedLSTM(keras.layers.Layer):
    """``groups`` independent LSTMs over one input sequence, as one layer.

    Each group is exactly a ``keras.layers.LSTM(units)`` with the Keras
    defaults (``activation="tanh"``, ``recurrent_activation="sigmoid"``,
    ``use_bias=True``, ``unit_forget_bias=True``, kernel ``glorot_uniform``,
    recurrent kernel ``orthogonal``, bias ``zeros``), returning its last hidden
    state (eqs. 5-9 of the paper). Initializers are applied per group, so a
    freshly built layer is distributed like ``groups`` separate LSTMs.

    Args:
        units: hidden size of every LSTM (64 for the TMMOE experts).
        groups: number of independent LSTMs (12 experts, or 3 gates).
        **kwargs: standard ``keras.layers.Layer`` arguments (``name``,
            ``dtype``, ...).

    Weights (group ``g`` of each equals the Keras LSTM's weight of the same
    name):
        kernel: ``(groups, features, 4 * units)``
        recurrent_kernel: ``(groups, units, 4 * units)``
        bias: ``(groups, 4 * units)``

    Shapes:
        input: ``(batch, T, features)``; ``T`` may be ``None`` (a
            ``keras.ops.scan`` loop is used then; with a static ``T`` the loop
            is unrolled, which is faster on CPU).
        output: ``(batch, groups, units)``: the last hidden state of each LSTM.

    Example:

    >>> x = keras.random.normal((8, 60, 64))
    >>> experts = FusedLSTM(64, groups=12)
    >>> experts(x).shape
    (8, 12, 64)
    >>> lstms = [keras.layers.LSTM(64) for _ in range(12)]
    >>> _ = [lstm(x) for lstm in lstms]
    >>> same = FusedLSTM.from_lstms(lstms)   # same outputs as the 12 LSTMs
    """

    def __init__(self, units: int, groups: int, **kwargs):
        super().__init__(**kwargs)
        if int(units) < 1 or int(groups) < 1:
            raise InputError(f"units={units} and groups={groups} must both be positive integers",
                             column="units" if int(units) < 1 else "groups",
                             hint="pass e.g. FusedLSTM(64, groups=12)")
        self.units = int(units)
        self.groups = int(groups)

    def build(self, input_shape):
        features = input_shape[-1]
        if features is None:
            raise InputError("the last input axis (features) must be known to build FusedLSTM",
                             column="input_shape", hint="give the Input a static feature size")
        g, u = self.groups, self.units
        self.kernel = self.add_weight(shape=(g, features, 4 * u), name="kernel",
                                      initializer=_per_group("glorot_uniform", g))
        self.recurrent_kernel = self.add_weight(shape=(g, u, 4 * u), name="recurrent_kernel",
                                                initializer=_per_group("orthogonal", g))
        self.bias = self.add_weight(shape=(g, 4 * u), name="bias", initializer=_lstm_bias(g))

    def _step(self, x_t, h, c):
        """One time step for all groups: ``x_t`` (B, F), ``h``/``c`` (G, B, u)."""
        # x_t is shared by the groups; an explicit broadcast to (G, B, F) gives a
        # plain batched matmul, which XLA compiles well (a broadcasting one it does not).
        x_g = ops.broadcast_to(x_t[None], (self.groups, ops.shape(x_t)[0], x_t.shape[-1]))
        z = (ops.matmul(x_g, self.kernel) + ops.matmul(h, self.recurrent_kernel)
             + self.bias[:, None, :])                                  # (G, B, 4u)
        # split, not four slices: a slice's gradient pads to the full (G, B, 4u)
        # tensor, four times per step; split's gradient is one concatenation.
        z_i, z_f, z_c, z_o = ops.split(z, 4, axis=-1)
        i = ops.sigmoid(z_i)                                            # eq. 7
        f = ops.sigmoid(z_f)                                            # eq. 8
        c = f * c + i * ops.tanh(z_c)                                   # eq. 6
        o = ops.sigmoid(z_o)                                            # eq. 9
        h = o * ops.tanh(c)                                             # eq. 5
        return h, c

    def call(self, inputs):
        x = ops.convert_to_tensor(inputs, dtype=self.compute_dtype)
        batch = ops.shape(x)[0]
        h = ops.zeros((self.groups, batch, self.units), dtype=x.dtype)
        c = h
        steps = x.shape[1]
        if steps is not None:          # static length: unrolled loop
            for x_t in ops.unstack(x, num=steps, axis=1):
                h, c = self._step(x_t, h, c)
        else:                          # dynamic length: scan over time
            def step(carry, x_t):
                return self._step(x_t, *carry), None

            (h, c), _ = ops.scan(step, (h, c), ops.transpose(x, (1, 0, 2)))
        return ops.transpose(h, (1, 0, 2))                              # (B, G, u)

    def compute_output_shape(self, input_shape):
        return (input_shape[0], self.groups, self.units)

    def get_config(self):
        config = super().get_config()
        config.update({"units": self.units, "groups": self.groups})
        return config

    # --- conversion from / to separate keras.layers.LSTM --------------------
    @staticmethod
    def _check_lstms(lstms) -> tuple[int, int]:
        lstms = list(lstms)
        if not lstms:
            raise InputError("no LSTM layers given", column="lstms",
                             hint="pass a non-empty list of built keras.layers.LSTM")
        units = features = None
        for k, lstm in enumerate(lstms):
            where = f"lstms[{k}]"
            if not isinstance(lstm, keras.layers.LSTM):
                raise InputError(f"{where} is a {type(lstm).__name__}, not keras.layers.LSTM", column=where)
            if not lstm.built:
                raise InputError(f"{where} ('{lstm.name}') is not built", column=where,
                                 hint="call it on an input (or build it) before converting")
            cfg = lstm.get_config()
            wrong = {key: cfg[key] for key, want in (
                ("activation", "tanh"), ("recurrent_activation", "sigmoid"), ("use_bias", True),
                ("go_backwards", False), ("dropout", 0.0), ("recurrent_dropout", 0.0))
                if cfg.get(key) != want}
            if wrong:
                raise InputError(f"{where} ('{lstm.name}') has non-default settings {wrong}", column=where,
                                 hint="FusedLSTM implements keras.layers.LSTM with default activations, "
                                      "bias, forward direction and no dropout")
            f_k = lstm.cell.kernel.shape[0]
            if units is None:
                units, features = lstm.units, f_k
            elif (lstm.units, f_k) != (units, features):
                raise InputError(f"{where} ('{lstm.name}') has units={lstm.units}, features={f_k}; "
                                 f"lstms[0] has units={units}, features={features}", column=where,
                                 hint="all fused LSTMs must have the same size and read the same input")
        return units, features

    def set_weights_from_lstms(self, lstms) -> None:
        """Load the weights of ``groups`` built ``keras.layers.LSTM`` layers.

        Args:
            lstms: list of ``groups`` built LSTMs with this layer's ``units``;
                group ``g`` takes ``lstms[g]``'s ``kernel``,
                ``recurrent_kernel`` and ``bias``.
        """
        lstms = list(lstms)
        units, features = self._check_lstms(lstms)
        if len(lstms) != self.groups or units != self.units:
            raise InputError(f"got {len(lstms)} LSTMs of {units} units for a FusedLSTM of "
                             f"{self.groups} groups of {self.units} units", column="lstms")
        if not self.built:
            self.build((None, None, features))
        elif self.kernel.shape[1] != features:
            raise InputError(f"the LSTMs read {features} features, this layer {self.kernel.shape[1]}",
                             column="lstms")
        weights = [lstm.get_weights() for lstm in lstms]
        self.kernel.assign(ops.stack([w[0] for w in weights]))
        self.recurrent_kernel.assign(ops.stack([w[1] for w in weights]))
        self.bias.assign(ops.stack([w[2] for w in weights]))

    @classmethod
    def from_lstms(cls, lstms, **kwargs) -> "FusedLSTM":
        """A built `FusedLSTM` holding the weights of separate built LSTMs."""
        lstms = list(lstms)
        units, features = cls._check_lstms(lstms)
        layer = cls(units, groups=len(lstms), **kwargs)
        layer.build((None, None, features))
        layer.set_weights_from_lstms(lstms)
        return layer

    def to_lstms(self) -> list:
        """The inverse: ``groups`` built ``keras.layers.LSTM(units)`` with this
        layer's weights (for comparison or export to plain Keras)."""
        kernel, recurrent, bias = (ops.convert_to_numpy(w) for w in
                                   (self.kernel, self.recurrent_kernel, self.bias))
        lstms = []
        for g in range(self.groups):
            lstm = keras.layers.LSTM(self.units, name=f"{self.name}_lstm_{g}")
            lstm.build((None, None, kernel.shape[1]))
            lstm.set_weights([kernel[g], recurrent[g], bias[g]])
            lstms.append(lstm)
        return lstms
