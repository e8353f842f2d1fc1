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
    ("front_dlon", "neighbour"),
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
                              np.full(T, gap), coupling, conflict, np.zeros(T)], axis=1)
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


def make_data_dir(data_dir: Path, durations=(3, 6, 9), **kwargs) -> Path:
    """``samples_{D}s.npz`` for every D in ``durations`` in ``data_dir``."""
    for d in durations:
        make_samples(Path(data_dir) / f"samples_{d}s.npz", d, **kwargs)
    return Path(data_dir)


def _metrics(acc=None, lon=None, lat=None) -> dict:
    out = {}
    if acc is not None:
        out["intent"] = {"acc": acc, "auc": {"LK": 0.9, "LCL": 0.95, "LCR": None}}
    for task, v in (("lon", lon), ("lat", lat)):
        if v is not None:
            out[task] = {"rmse": v, "mae": round(0.8 * v, 6), "rmse_per_step": [v] * config.HORIZON_STEPS}
    return out


def write_fake_runs(results_dir: Path, profile, model_value, baseline_value) -> None:
    """Result files for every run of ``profile`` with chosen numbers.

    Args:
        model_value: ``f(spec) -> (acc, lon_rmse, lat_rmse)`` for model runs.
        baseline_value: ``f(name, spec) -> number`` for each baseline.
    """
    from replication.experiments import plan

    for spec in plan.table1_runs(profile) + plan.table2_runs(profile):
        acc, lon, lat = model_value(spec)
        io.write_json(spec.path(results_dir), {"run": {"kind": "model", "profile": profile.name},
                                               "test": _metrics(acc, lon, lat)})
    for spec in plan.baseline_runs(profile):
        b = {name: _metrics(lon=baseline_value(name, spec), lat=baseline_value(name, spec) / 10)
             for name in ("constant_velocity", "constant_acceleration", "ridge")}
        b.update({name: _metrics(acc=baseline_value(name, spec)) for name in ("majority", "logistic_regression")})
        io.write_json(spec.path(results_dir), {"run": {"kind": "baselines", "profile": profile.name}, "baselines": b})
