"""What the paper reports: the numbers the package sets its own beside (never used as results).

Every number the package quotes from the paper lives here, each with the
paper's section: the data (DATASET), the training protocol (Experimental
Details) and Tables 1 and 2. The data report, the tables, the profiles and the
bench read them from this module.
"""

from __future__ import annotations

# --- DATASET: the CitySim FreewayB data as the paper describes it ------------
DATASET = {
    "vehicles_60min": 5623,
    "segment_length_m": 680.0,
    "lanes_per_direction": 3,
    "selected_vehicles": 1047,
    "lane_changers": 647,
    "lcl": 272,
    "lcr": 375,
    "lane_keepers_sampled": 400,
    "mean_travel_time_s": 26.0,
    "mean_lcd_s": 1.70,
    "mean_lce_s": 2.71,
    "lane_line_drift_m": 8.0,
}
"""DATASET and Table 3 of the paper: "a 680 meters basic freeway segment", "six lanes in two directions",
5623 vehicles in 60 minutes, 1047 selected (647 lane changers, 272 left, 375 right, 400 lane keepers
sampled), mean travel time 26 s, mean LCD 1.70 s and LCE 2.71 s, "approximate lateral deviation of 8m"."""

# --- the training protocol (EXPERIMENTS; Experimental Details) -----------------
TRAIN_TEST_RATIO = (8, 2)   # "randomly split into a training dataset and test dataset with a ratio of 8:2"
FOLDS = 10                  # "A ten-fold cross-validation method was used for model training"
EPOCHS = 200                # "training epochs are set to 200"
BATCH_SIZE = 256            # "The batch size is set to 256"
MODELS = ("tmmoe", "lstm")  # Table 1's deep models: TMMOE and the LSTM it is compared with

# --- what the paper reports (quoted from its Table 1 and Table 2) -----------
# Table 1 "Model performance comparison": (model, D) -> task -> metric -> value.
TABLE1: dict[tuple[str, int], dict[str, dict[str, float]]] = {
    ("tmmoe", 3): {"intent": {"acc": 0.9222}, "lon": {"rmse": 2.5756, "mae": 1.878}, "lat": {"rmse": 0.3067, "mae": 0.2039}},
    ("tmmoe", 6): {"intent": {"acc": 0.9544}, "lon": {"rmse": 2.323, "mae": 1.785}, "lat": {"rmse": 0.2963, "mae": 0.199}},
    ("tmmoe", 9): {"intent": {"acc": 0.9123}, "lon": {"rmse": 3.081, "mae": 2.197}, "lat": {"rmse": 0.415, "mae": 0.362}},
    ("lstm", 3): {"intent": {"acc": 0.8471}, "lon": {"rmse": 7.831, "mae": 5.8726}, "lat": {"rmse": 0.646, "mae": 0.4768}},
    ("lstm", 6): {"intent": {"acc": 0.8796}, "lon": {"rmse": 8.280, "mae": 6.1573}, "lat": {"rmse": 0.6274, "mae": 0.4839}},
    ("lstm", 9): {"intent": {"acc": 0.8931}, "lon": {"rmse": 9.723, "mae": 7.3337}, "lat": {"rmse": 0.645, "mae": 0.4785}},
}


# Table 2 "Evaluation metrics of the TMMOE model when one of the decision
# variables is removed" (D = 6 s); "none" is TMMOE at 6 s from Table 1.
TABLE2: dict[str, dict[str, dict[str, float]]] = {
    "none": TABLE1[("tmmoe", 6)],
    "coupling": {"intent": {"acc": 0.9157}, "lon": {"rmse": 2.4021, "mae": 2.848}, "lat": {"rmse": 0.2888, "mae": 0.201}},
    "conflict": {"intent": {"acc": 0.8907}, "lon": {"rmse": 3.1512, "mae": 2.592}, "lat": {"rmse": 0.3013, "mae": 0.2041}},
}
