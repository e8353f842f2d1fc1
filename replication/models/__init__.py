"""TMMOE, the LSTM baseline and the uncertainty-weighted loss (paper, METHOD).

    model = build_tmmoe((60, F))            # or build_lstm((60, F))
    trainer = make_trainer(model)           # eq. 16, Adam (Algorithm 1)
    trainer.fit(X, {"intent": y_intent, "lon": y_lon, "lat": y_lat}, batch_size=256)
    model.predict(X)                        # {"intent", "lon", "lat"}
    model.save("tmmoe.keras"); keras.saving.load_model("tmmoe.keras")

Beside them, not the paper's: the extension models ``tmmoe-cv`` and ``lstm-cv``
(:mod:`replication.extension`, :mod:`.kinematic`), the same networks trained on the
residual over a constant-velocity path that the saved model adds back.

Importing this package registers every custom layer (and keras-tcn's ``TCN``)
for ``keras.saving.load_model``.
"""

from __future__ import annotations

import tcn  # noqa: F401  (registers keras-tcn's TCN for deserialization)

from replication.models.experts import StackExperts, expert_block
from replication.models.gates import gate_block
from replication.models.heads import TASKS, task_heads
from replication.models.kinematic import KinematicPath
from replication.models.loss import UncertaintyLoss
from replication.models.lstm import LSTMBaseline, build_lstm
from replication.models.mixing import ExpertMixture
from replication.models.scaling import ScaledPredictor, Standardise, Unstandardise, scaled_predictor
from replication.models.tmmoe import TMMOE, build_tmmoe, tcn_dilations, tcn_receptive_field
from replication.models.trainer import HISTORY_KEYS, UncertaintyTrainer, make_trainer

__all__ = [
    "build_tmmoe", "build_lstm", "make_trainer",
    "TMMOE", "LSTMBaseline", "KinematicPath", "UncertaintyTrainer", "UncertaintyLoss",
    "ExpertMixture", "StackExperts", "ScaledPredictor", "Standardise", "Unstandardise", "scaled_predictor",
    "expert_block", "gate_block", "task_heads",
    "tcn_dilations", "tcn_receptive_field",
    "TASKS", "HISTORY_KEYS",
]
