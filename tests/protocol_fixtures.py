"""Small synthetic samples files in the exact ``samples_{D}s.npz`` format.

The data have learnable structure, not noise: each vehicle drives at its own
speed and acceleration, a lane changer has a lateral velocity towards its
target lane, and the future positions follow from those kinematics
(``lon = v t + a t^2 / 2``, ``lat = v_y t``). The coupling degree and a
conflict flag carry part of the intention, so removing them can matter.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from replication import config, io

FEATURES = [
    ("lon", "target"), ("lat", "target"),
    ("v_lon", "target"), ("v_lat", "target"),
    ("a_lon", "target"), ("a_lat", "target"),
    ("own_front_present", "neighbour"), ("own_front_dlon", "neighbour"), ("own_front_dv_lon", "neighbour"),
    ("coupling_ct", "coupling"),
    ("conflict_front", "conflict"), ("conflict_left_front", "conflict"),
]


def make_samples(path: Path, duration: int, n_vehicles: int = 60, windows: int = 6,
                 seed_label: object = "fixture") -> Path:
    """Write a samples file with ``n_vehicles`` x ``windows`` windows of ``duration`` s."""
    gen = config.rng("test-fixture", seed_label, duration)
    T = duration * config.STEP_HZ
    h = np.arange(1, config.HORIZON_STEPS + 1) / config.STEP_HZ
    past = (np.arange(T) - (T - 1)) / config.STEP_HZ  # -..., -0.1, 0
    X, y_int, y_lon, y_lat, rec, car, t_end = [], [], [], [], [], [], []
    for vid in range(n_vehicles):
        v, a = gen.uniform(20, 34), gen.normal(0, 0.4)
        intent = vid % 3
        gap = gen.uniform(15, 80)
        for w in range(windows):
            vy = {0: gen.normal(0, 0.03), 1: gen.uniform(0.4, 0.9), 2: -gen.uniform(0.4, 0.9)}[intent]
            ay = gen.normal(0, 0.02)
            x = v * past + 0.5 * a * past ** 2
            y = vy * past
            coupling = (0.97 if intent == 0 else 0.85) + gen.normal(0, 0.02, T)
            conflict = np.full(T, float(intent != 0 and gen.random() < 0.7))
            feats = np.stack([x, y, np.full(T, v) + a * past, np.full(T, vy), np.full(T, a), np.full(T, ay),
                              np.ones(T), np.full(T, gap), np.zeros(T), coupling, conflict, np.zeros(T)], axis=1)
            X.append(feats + gen.normal(0, 0.01, feats.shape))
            y_int.append(intent)
            y_lon.append(v * h + 0.5 * a * h ** 2 + gen.normal(0, 0.05, h.shape))
            y_lat.append(vy * h + 0.5 * ay * h ** 2 + gen.normal(0, 0.02, h.shape))
            rec.append(f"rec{vid % 2}")
            car.append(vid)
            t_end.append(10.0 + 0.5 * w)
    names, groups = zip(*FEATURES)
    return io.write_npz(
        path, X=np.asarray(X, np.float32), y_intent=np.asarray(y_int, np.int64),
        y_lon=np.asarray(y_lon, np.float32), y_lat=np.asarray(y_lat, np.float32),
        recording=np.asarray(rec, dtype=str), car_id=np.asarray(car, np.int64),
        t_end=np.asarray(t_end, np.float64), feature_names=np.asarray(names, dtype=str),
        feature_groups=np.asarray(groups, dtype=str))


def make_events(path: Path, n_vehicles: int = 60, windows: int = 6) -> Path:
    """``events.csv`` for the vehicles of :func:`make_samples`: vehicle ``v`` has intention ``v % 3``,
    its LCE starts 0.1 s after its last window end and its LCD 1.6 s before that."""
    import pandas as pd

    rows = []
    for vid in range(n_vehicles):
        intent = config.INTENT_CLASSES[vid % 3]
        lce = 10.0 + 0.5 * (windows - 1) + 0.1 if intent != "LK" else None
        rows.append({"recording": f"rec{vid % 2}", "carId": vid, "direction": "eb", "intention": intent,
                     "from_lane": 2, "to_lane": {"LK": 2, "LCL": 3, "LCR": 1}[intent],
                     "lcd_start_s": None if lce is None else round(lce - 1.6, 4), "lce_start_s": lce,
                     "lce_end_s": None if lce is None else lce + 2.7})
    return io.write_csv(path, pd.DataFrame(rows))


def make_data_dir(data_dir: Path, durations=(3, 6, 9), **kwargs) -> Path:
    """``samples_{D}s.npz`` for every D in ``durations``, ``events.csv`` and ``road.json`` in ``data_dir``."""
    for d in durations:
        make_samples(Path(data_dir) / f"samples_{d}s.npz", d, **kwargs)
    make_events(Path(data_dir) / "events.csv", kwargs.get("n_vehicles", 60), kwargs.get("windows", 6))
    write_fake_roads(data_dir)
    return Path(data_dir)


FAKE_VEHICLES, FAKE_WINDOWS = 40, 5   # the test set of every fake run


def train_smoke_run(base: Path, profile, model: str) -> dict:
    """One run of ``model`` at 3 s (random split, fold 0) on a toy data directory under ``base``: its
    result path, model path, samples path and saved predictions (it trains: its tests are slow)."""
    from replication.experiments import run
    from replication.scheduling.plan import RunFiles

    data = make_data_dir(base / "data", durations=(3,), n_vehicles=30, windows=4)
    out = base / "runs" / f"{model}_3s_random_f0.json"
    assert run.run_model(profile, model, 3, "random", 0, out=out, data_dir=data) == 0
    with np.load(RunFiles.of(out).predictions) as z:
        saved = {k: z[k] for k in z.files}
    return {"result": out, "model": RunFiles.of(out).model, "samples": data / "samples_3s.npz",
            "saved": saved, "dir": base}


def _fake_test_set():
    """Truths of the fake runs' test set: 40 vehicles x 5 windows, a third of them lane changers."""
    gen = config.rng("test-fixture", "fake-test-set")
    n = FAKE_VEHICLES * FAKE_WINDOWS
    car = np.repeat(np.arange(FAKE_VEHICLES), FAKE_WINDOWS)
    lc_class = np.where(car % 3 == 0, 1 + (car // 3) % 2, 0)
    time_to_lce = np.where(lc_class > 0, np.tile(np.array([2.5, 1.8, 1.2, 0.7, 0.1]), FAKE_VEHICLES), np.nan)
    intent = np.where((lc_class > 0) & (time_to_lce < 1.5), lc_class, 0)
    h = np.arange(1, config.HORIZON_STEPS + 1) / config.STEP_HZ
    return {"recording": np.full(n, "rec0"), "car_id": car.astype(np.int64), "t_end": np.tile(np.arange(5.0), FAKE_VEHICLES),
            "intent_true": intent.astype(np.int64), "lc_class": lc_class.astype(np.int64), "time_to_lce": time_to_lce,
            "lon_true": np.outer(gen.uniform(20, 30, n), h).astype(np.float32),
            "lat_true": np.outer(gen.normal(0, 0.3, n), h).astype(np.float32)}


def _fake_prob(truth: np.ndarray, acc: float) -> np.ndarray:
    """One-hot probabilities right on a share ``acc`` of the windows, spread over the vehicles."""
    wrong = (np.arange(len(truth)) * 0.6180339887) % 1.0 >= acc
    pred = np.where(wrong, (truth + 1) % 3, truth)
    return np.eye(3, dtype=np.float32)[pred]


FAKE_TRAJECTORY_BASELINES = ("constant_velocity", "constant_acceleration", "ridge", "kalman_cv", "kalman_ca", "idm")


def _fake_validation(truth: dict) -> dict:
    """The validation part of a fake run: the fake test set again (its lane keepers set the threshold)."""
    return {f"val_{k}": truth[k] for k in ("recording", "car_id", "t_end", "lc_class")}


def write_fake_roads(data_dir: Path) -> Path:
    """``road.json`` for the carriageway of :func:`make_events` (3 lanes of 3.5 m)."""
    return io.write_json(Path(data_dir) / "road.json",
                         {"carriageways": {"eb": {"lane_width": 3.5, "n_lanes": 3}}, "markings": []})


def write_fake_runs(results_dir: Path, profile, model_value, baseline_value) -> None:
    """Result and prediction files for every run of ``profile`` with chosen numbers.

    Every run predicts the same fake test set (:func:`_fake_test_set`); a
    trajectory prediction is the truth plus a constant, so its RMSE and MAE
    are both that constant, and intention is right on a chosen share. The
    result files are computed from the predictions, as the real runs do.

    Args:
        model_value: ``f(spec) -> (acc, lon_rmse, lat_rmse)`` for model runs.
        baseline_value: ``f(name, spec) -> number`` for each baseline (lat: a tenth of it).
    """
    from replication import datafiles
    from replication.experiments import metrics
    from replication.scheduling import plan, verify

    truth = _fake_test_set()
    for spec in plan.table1_runs(profile) + plan.table2_runs(profile):
        acc, lon, lat = model_value(spec)
        pred = {"intent_prob": _fake_prob(truth["intent_true"], acc), "lon_pred": truth["lon_true"] + lon,
                "lat_pred": truth["lat_true"] + lat}
        test = metrics.evaluate(y_intent=truth["intent_true"], prob=pred["intent_prob"], y_lon=truth["lon_true"],
                                lon=pred["lon_pred"], y_lat=truth["lat_true"], lat=pred["lat_pred"])
        io.write_npz(spec.files(results_dir).predictions, **truth, **pred, **_fake_validation(truth),
                     val_intent_prob=pred["intent_prob"])
        samples = datafiles.samples_path(".", spec.duration, profile.inputs).name
        io.write_json(spec.path(results_dir), {"run": {"kind": "model", "profile": profile.name},
                                               "data": {"file": samples},
                                               "training": {"stopped": "plateau", "epochs_run": 5, "updates": 50},
                                               "test": test, "files": verify.digests(spec.path(results_dir))})
    trajectory = FAKE_TRAJECTORY_BASELINES + (("constant_velocity_fit", "constant_acceleration_fit")
                                              if profile.trailing_fits else ())
    for spec in plan.baseline_runs(profile):
        pred = {}
        for name in trajectory:
            pred[f"{name}_lon"] = truth["lon_true"] + baseline_value(name, spec)
            if name != "idm":
                pred[f"{name}_lat"] = truth["lat_true"] + baseline_value(name, spec) / 10
        for name in ("majority", "logistic_regression"):
            pred[f"{name}_prob"] = _fake_prob(truth["intent_true"], baseline_value(name, spec))
        pred["val_logistic_regression_prob"] = pred["logistic_regression_prob"]
        b = {}
        for name in trajectory:
            b[name] = metrics.evaluate(y_lon=truth["lon_true"], lon=pred[f"{name}_lon"],
                                       y_lat=truth["lat_true"], lat=pred.get(f"{name}_lat"))
        for name in ("majority", "logistic_regression"):
            b[name] = metrics.evaluate(y_intent=truth["intent_true"], prob=pred[f"{name}_prob"])
        io.write_npz(spec.files(results_dir).predictions, **truth, **pred, **_fake_validation(truth))
        io.write_json(spec.path(results_dir), {"run": {"kind": "baselines", "profile": profile.name}, "baselines": b,
                                               "files": verify.digests(spec.path(results_dir))})


def write_fake_data(data_dir: Path, durations=(3, 6, 9)) -> Path:
    """The data behind the fake runs' test set (:func:`_fake_test_set`): ``events.csv``, ``road.json`` and
    ``samples_{D}s.npz`` with each vehicle's 5 windows (only ``lon`` and ``lat`` as features).

    A lane changer's LCE starts 0.1 s after its last window (t_end 4 s) and its centre, at ``lat`` 0 in the
    middle lane at the window end, reaches the line 1.75 m away 2.0 s later (t_cross 6.0 s)."""
    import pandas as pd

    truth = _fake_test_set()
    data_dir = Path(data_dir)
    cars = np.unique(truth["car_id"])
    lc = {int(c): int(truth["lc_class"][truth["car_id"] == c][0]) for c in cars}
    rows = [{"recording": "rec0", "carId": int(c), "direction": "eb", "intention": config.INTENT_CLASSES[lc[c]],
             "from_lane": 2, "to_lane": {0: 2, 1: 3, 2: 1}[lc[c]],
             "lcd_start_s": 2.5 if lc[c] else None, "lce_start_s": 4.1 if lc[c] else None,
             "lce_end_s": 6.8 if lc[c] else None} for c in cars]
    io.write_csv(data_dir / "events.csv", pd.DataFrame(rows))
    write_fake_roads(data_dir)
    h = np.arange(1, config.HORIZON_STEPS + 1) / config.STEP_HZ
    side = np.select([truth["lc_class"] == 1, truth["lc_class"] == 2], [1.0, -1.0], 0.0)
    y_lat = (np.outer(side, h) * 1.75 / 2.0).astype(np.float32)
    n = len(truth["car_id"])
    for d in durations:
        T = d * config.STEP_HZ
        X = np.zeros((n, T, 2), np.float32)
        X[:, :, 0] = np.arange(T)[None, :]
        io.write_npz(data_dir / f"samples_{d}s.npz", X=X, y_intent=truth["intent_true"], y_lon=truth["lon_true"],
                     y_lat=y_lat, recording=truth["recording"].astype(str), car_id=truth["car_id"],
                     t_end=truth["t_end"], feature_names=np.array(["lon", "lat"]),
                     feature_groups=np.array(["target", "target"]))
    return data_dir
