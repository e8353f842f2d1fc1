"""tmmoe-replication: Keras 3 replication of TMMOE (Yuan, Abdel-Aty, Xiang, Wang, Zheng).

Subpackages:
    replication.data         CitySim reader, lane-marking input, SUMO FreewayB surrogate.
    replication.processing   The paper's processing chain (lanes, smoothing, events, features, samples).
    replication.models       TMMOE, the LSTM baseline and the uncertainty-weighted loss (eq. 16).
    replication.experiments  Table 1 / Table 2 protocol, profiles, baselines.
    replication.plots        Figure scripts (read saved results, never retrain).

After ``import replication``, ``keras.saving.load_model`` reads the package's
saved models (the custom layers are registered when Keras is first imported,
see :mod:`replication.serving.registration`); ``replication.load_run(path)`` loads a
run for prediction in physical units (:mod:`replication.serving.predict`).
"""

from replication.serving import registration as _registration

__version__ = "0.1.0"

_registration.install()


def __getattr__(name):
    if name == "load_run":
        from replication.serving.predict import load_run

        return load_run
    raise AttributeError(f"module 'replication' has no attribute {name!r}")
