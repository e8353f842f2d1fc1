"""TMMOE: shared TCN -> LSTM experts -> LSTM-softmax gates -> towers (paper, METHOD).

    x  --shared_tcn-->  s  (batch, T, 64)                     The Shared Layer
    s  --expert_i-->    f_i(x_t)  (batch, 64), i = 1..12       The Expert Layer
    s  --gate_k-->      g^k(x_t)  (batch, 12)                  eqs. 4-9
    f^k = sum_i g^k_i f_i                                      eq. 3
    y^k = h^k(f^k): Dense(64, relu) -> head                    eq. 2, The FCN Layer

Hyper-parameters are those of "Experimental Details"; the TCN dilations
``{2^1, ..., 2^n}`` follow from the input length (:func:`tcn_dilations`).
"""

from __future__ import annotations

import keras
from tcn import TCN

from replication.errors import InputError
from replication.models.experts import expert_block
from replication.models.gates import gate_block
from replication.models.heads import TASKS, task_heads
from replication.models.inputs import check_input_shape
from replication.models.mixing import ExpertMixture


SHARED_LAYERS = ("tcn", "none")
"""The shared layer: the paper's TCN, or none (the diagnosis variant that reads the raw window)."""


def tcn_receptive_field(dilations, kernel_size: int = 2, nb_stacks: int = 1) -> int:
    """keras-tcn's receptive field: ``1 + 2 (k - 1) nb_stacks sum(dilations)``.

    Each residual block holds two dilated causal convolutions, hence the 2.
    """
    return 1 + 2 * (kernel_size - 1) * nb_stacks * sum(dilations)


def tcn_dilations(timesteps: int, kernel_size: int = 2, nb_stacks: int = 1) -> list[int]:
    """Dilations ``[2^1, ..., 2^n]`` with the smallest ``n >= 1`` covering ``timesteps``.

    Paper, Experimental Details: "the size of dilated convolution interval is set
    to {2^1, 2^2, 2^3, ..., 2^n}, which depends on the input time series length".
    ``n`` is the smallest integer with ``tcn_receptive_field(dilations) >= T``,
    so the last output sees the whole window. With kernel 2 and one stack the
    receptive field is ``2^(n+2) - 3``: T = 30 and 60 give n = 4 (61 steps),
    T = 90 gives n = 5 (125 steps).

    Args:
        timesteps: input length T (10 Hz steps; 30, 60, 90 for D = 3, 6, 9 s).
        kernel_size: TCN kernel size (paper: 2).
        nb_stacks: stacks of residual blocks (paper: 1).
    """
    if int(timesteps) < 1:
        raise InputError(f"input length must be at least 1 step, got {timesteps}", column="timesteps")
    n = 1
    while tcn_receptive_field([2**i for i in range(1, n + 1)], kernel_size, nb_stacks) < timesteps:
        n += 1
    return [2**i for i in range(1, n + 1)]


@keras.saving.register_keras_serializable(package="replication")
class TMMOE(keras.Model):
    """Temporal Multi-gate Mixture-of-Experts (paper, METHOD, Figure 1).

    A functional model: input ``(batch, T, F)``, outputs
    ``{"intent": (batch, 3) probabilities, "lon": (batch, 30), "lat": (batch, 30)}``.
    Its config holds the constructor arguments, so a saved ``.keras`` file
    rebuilds the same graph and loads the weights.

    Args:
        timesteps: input length T (10 Hz steps).
        features: number of input features F.
        num_experts: experts n (Experimental Details: "set to 12").
        expert_units: LSTM units per expert ("an independent LSTM model with 64 units").
        tcn_filters: TCN filters ("along with 64 filters").
        tcn_kernel_size: TCN kernel size ("a kernel size of 2").
        tcn_stacks: stacks of residual blocks ("one stack of residual blocks").
        dilations: TCN dilations; ``None`` picks ``tcn_dilations(timesteps)``
            ("{2^1, ..., 2^n}, which depends on the input time series length").
        tower_units: units of each task tower ("The FCN layer for each task
            consists of 64 units ... ReLU").
        shared_layer: ``"tcn"`` (the paper's); ``"none"``: the experts and gates read the raw window (a
            diagnosis variant, docs/diagnosis.md; never the paper's TMMOE).
        **kwargs: ``name``, ``trainable``.

    Example:
    >>> model = TMMOE(timesteps=60, features=8)
    >>> {k: tuple(v.shape) for k, v in model(keras.ops.zeros((2, 60, 8))).items()}
    {'intent': (2, 3), 'lon': (2, 30), 'lat': (2, 30)}
    """

    def __init__(self, timesteps, features, num_experts=12, expert_units=64, tcn_filters=64,
                 tcn_kernel_size=2, tcn_stacks=1, dilations=None, tower_units=64, shared_layer="tcn", **kwargs):
        timesteps, features = check_input_shape((timesteps, features))
        if shared_layer not in SHARED_LAYERS:
            raise ValueError(f"shared_layer must be one of {SHARED_LAYERS}, got {shared_layer!r}")
        if dilations is None:
            dilations = tcn_dilations(timesteps, tcn_kernel_size, tcn_stacks)
        dilations = [int(d) for d in dilations]

        # === graph ===
        window = keras.Input(shape=(timesteps, features), name="window")
        # The Shared Layer: causal dilated TCN with batch norm, full sequence out.
        if shared_layer == "tcn":
            shared = TCN(
                nb_filters=tcn_filters, kernel_size=tcn_kernel_size, nb_stacks=tcn_stacks,
                dilations=dilations, use_batch_norm=True, return_sequences=True, name="shared_tcn",
            )(window)  # Shape: (batch, T, tcn_filters)
        else:   # a diagnosis variant: the experts and gates on the raw window
            shared = window  # Shape: (batch, T, features)
        # The Expert Layer: f_i(x_t), i = 1..n, and the gates g^k(x_t), eqs. 4-9.
        experts = expert_block(shared, num_experts, expert_units)  # Shape: (batch, n, units)
        gates = gate_block(shared, TASKS, num_experts)            # task -> (batch, n)
        # eq. 3: f^k = sum_i g^k_i f_i, one mixture per task.
        mixed = {task: ExpertMixture(name=f"mix_{task}")([experts, gates[task]]) for task in TASKS}
        # The FCN Layer: y^k = h^k(f^k), eq. 2.
        outputs = task_heads(mixed, tower_units)
        kwargs.setdefault("name", "tmmoe")
        super().__init__(inputs=window, outputs=outputs, **kwargs)

        # === config ===
        self.timesteps = timesteps
        self.features = features
        self.num_experts = num_experts
        self.expert_units = expert_units
        self.tcn_filters = tcn_filters
        self.tcn_kernel_size = tcn_kernel_size
        self.tcn_stacks = tcn_stacks
        self.dilations = dilations
        self.tower_units = tower_units
        self.shared_layer = shared_layer

    def get_config(self):
        return {
            "name": self.name,
            "trainable": self.trainable,
            "timesteps": self.timesteps,
            "features": self.features,
            "num_experts": self.num_experts,
            "expert_units": self.expert_units,
            "tcn_filters": self.tcn_filters,
            "tcn_kernel_size": self.tcn_kernel_size,
            "tcn_stacks": self.tcn_stacks,
            "dilations": list(self.dilations),
            "tower_units": self.tower_units,
            "shared_layer": self.shared_layer,
        }

    @classmethod
    def from_config(cls, config):
        return cls(**config)

    def gate_weights(self, x, batch_size: int = 256) -> dict:
        """The gate weights ``g^k(x_t)`` of every task for inputs ``x``.

        Args:
            x: array ``(N, T, F)``.

        Returns:
            dict task -> NumPy array ``(N, n)``; each row sums to 1.
        """
        probe = keras.Model(self.inputs, {t: self.get_layer(f"gate_{t}").output for t in TASKS})
        return probe.predict(x, batch_size=batch_size, verbose=0)


def build_tmmoe(input_shape, num_experts: int = 12, expert_units: int = 64, tcn_filters: int = 64,
                tcn_kernel_size: int = 2, tcn_stacks: int = 1, dilations=None, tower_units: int = 64,
                shared_layer: str = "tcn", name: str = "tmmoe") -> TMMOE:
    """Build the TMMOE predictive model with the paper's hyper-parameters.

    Args:
        input_shape: ``(timesteps, features)`` of one sample window.
        num_experts: 12 (Experimental Details, "the number of expert networks is set to 12").
        expert_units: 64 ("an independent LSTM model with 64 units").
        tcn_filters: 64 ("64 filters"). tcn_kernel_size: 2 ("a kernel size of 2").
        tcn_stacks: 1 ("one stack of residual blocks").
        dilations: ``None``: ``tcn_dilations(timesteps)`` ("{2^1, ..., 2^n}").
        tower_units: 64 ("The FCN layer for each task consists of 64 units").
        shared_layer: ``"tcn"`` (the paper's) or ``"none"`` (a diagnosis variant without the TCN).
        name: model name.

    Returns:
        :class:`TMMOE`: input ``(batch, T, F)`` -> dict ``intent`` (batch, 3),
        ``lon`` (batch, 30), ``lat`` (batch, 30).
    """
    timesteps, features = check_input_shape(input_shape)
    return TMMOE(timesteps, features, num_experts=num_experts, expert_units=expert_units,
                 tcn_filters=tcn_filters, tcn_kernel_size=tcn_kernel_size, tcn_stacks=tcn_stacks,
                 dilations=dilations, tower_units=tower_units, shared_layer=shared_layer, name=name)
