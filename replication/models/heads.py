"""The FCN layer: one ReLU tower and one output head per task (eq. 2, ``h^k``).

Paper, The FCN Layer: "Each task is associated with its own dedicated FCN
layer. The Rectified Linear Unit (ReLU) activation function was selected";
Experimental Details: "The FCN layer for each task consists of 64 units".
The heads give the three outputs: intention probabilities over
``config.INTENT_CLASSES`` (softmax, for the cross-entropy of eq. 10) and the
longitudinal and lateral positions at the ``config.HORIZON_STEPS`` future steps
(linear, for the MSE of eq. 11).
"""

from __future__ import annotations

import keras

from replication import config

TASKS: tuple[str, ...] = ("intent", "lon", "lat")
"""Output names, in the order of eq. 16: classification, then the two regressions."""

HEAD_UNITS: dict[str, int] = {
    "intent": len(config.INTENT_CLASSES),  # LK, LCL, LCR
    "lon": config.HORIZON_STEPS,           # 0.1 ... 3.0 s
    "lat": config.HORIZON_STEPS,
}
HEAD_ACTIVATION: dict[str, str] = {"intent": "softmax", "lon": "linear", "lat": "linear"}


def task_heads(features: dict, tower_units: int) -> dict:
    """Tower ``Dense(tower_units, relu)`` and head per task.

    Args:
        features: dict task -> KerasTensor ``(batch, d)``, the task's input
            (``f^k`` of eq. 3 for TMMOE, the shared encoding for the baseline).
        tower_units: units of each tower (paper: 64).

    Returns:
        dict ``{"intent": (batch, 3), "lon": (batch, 30), "lat": (batch, 30)}``.
    """
    outputs = {}
    for task in TASKS:
        tower = keras.layers.Dense(tower_units, activation="relu", name=f"tower_{task}")(features[task])
        outputs[task] = keras.layers.Dense(
            HEAD_UNITS[task], activation=HEAD_ACTIVATION[task], name=f"head_{task}"
        )(tower)
    return outputs
