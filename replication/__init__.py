"""tmmoe-replication: Keras 3 replication of TMMOE (Yuan, Abdel-Aty, Xiang, Wang, Zheng).

Subpackages, in the order of the pipeline (docs/design.md, "Layout"):
    replication.data         CitySim, highD and NGSIM readers, lane markings, the SUMO FreewayB surrogate.
    replication.processing   The paper's processing chain (lanes, smoothing, events, features, samples).
    replication.models       TMMOE, the LSTM baseline and the uncertainty-weighted loss (eq. 16).
    replication.experiments  How a run is scored: the protocol, the baselines, Table 1 / Table 2.
    replication.scheduling   How runs are made: run lists, locks, checkpoints, the engine.
    replication.plots        Figure scripts (read saved results, never retrain).
    replication.serving      Prediction and export of trained runs.
    replication.tools        Repository tooling (bench, README, provenance, fresh clones).
Beside them: replication.paper (what the paper reports), replication.profiles (the
protocols), replication.config (constants, paths, the seeds).

``import replication`` costs no TensorFlow. ``import replication.models`` registers the
custom Keras layers (each by its decorator, where it is defined), after which
``keras.saving.load_model`` reads the package's saved models; ``replication.load_run(path)``
loads a run for prediction in physical units (:mod:`replication.serving.predict`).
"""

__version__ = "0.1.0"


def __getattr__(name):
    if name == "load_run":
        from replication.serving.predict import load_run

        return load_run
    raise AttributeError(f"module 'replication' has no attribute {name!r}")
