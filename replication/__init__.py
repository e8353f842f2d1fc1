"""tmmoe-replication: Keras 3 replication of TMMOE (Yuan, Abdel-Aty, Xiang, Wang, Zheng).

Subpackages:
    replication.data         CitySim reader, lane-marking input, SUMO FreewayB surrogate.
    replication.processing   The paper's processing chain (lanes, smoothing, events, features, samples).
    replication.models       TMMOE, the LSTM baseline and the uncertainty-weighted loss (eq. 16).
    replication.experiments  Table 1 / Table 2 protocol, profiles, baselines.
    replication.plots        Figure scripts (read saved results, never retrain).
"""

__version__ = "0.1.0"
