"""The cluster bootstrap over test vehicles: point values, intervals, paired verdicts."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.metrics import f1_score

from replication import config
from replication.experiments import bootstrap, metrics
from replication.experiments.bootstrap import Predictions


def _trajectory(n_vehicles=50, windows=4, error=1.0, seed="t"):
    gen = config.rng("test-bootstrap", seed)
    keys = np.repeat(np.array([f"r/{i}" for i in range(n_vehicles)]), windows)
    truth = gen.normal(0, 5, (len(keys), 30))
    return Predictions(keys, truth, truth + gen.normal(0, error, truth.shape))


def _intent(n_vehicles=60, windows=5, acc=0.8, seed="i"):
    gen = config.rng("test-bootstrap", seed)
    keys = np.repeat(np.array([f"r/{i}" for i in range(n_vehicles)]), windows)
    truth = gen.integers(0, 3, len(keys))
    pred = np.where(gen.random(len(keys)) < acc, truth, (truth + 1) % 3)
    return Predictions(keys, truth, np.eye(3)[pred] * 0.8 + 0.1)


def test_point_values_equal_the_metrics_of_the_runs():
    t = _trajectory()
    ref = metrics.trajectory_metrics(t.truth, t.pred)
    assert bootstrap.interval([t], "rmse", 50)["value"] == pytest.approx(ref["rmse"], abs=1e-6)
    assert bootstrap.interval([t], "mae", 50)["value"] == pytest.approx(ref["mae"], abs=1e-6)
    i = _intent()
    ref = metrics.intention_metrics(i.truth, i.pred)
    assert bootstrap.interval([i], "acc", 50)["value"] == pytest.approx(ref["acc"], abs=1e-6)
    f1 = bootstrap.interval([i], "macro_f1", 50)["value"]
    assert f1 == pytest.approx(f1_score(i.truth, i.pred.argmax(1), average="macro")) == pytest.approx(ref["macro_f1"])
    # two runs on one test set: the cell's value is their mean
    t2 = Predictions(t.keys, t.truth, t.truth + 3.0)
    assert bootstrap.interval([t, t2], "mae", 50)["value"] == pytest.approx((ref_mae(t) + 3.0) / 2)


def ref_mae(p):
    return float(np.mean(np.abs(p.pred - p.truth)))


def test_intervals_cover_the_value_shrink_with_vehicles_and_see_clusters():
    small, large = _trajectory(20), _trajectory(400)
    a, b = bootstrap.interval([small], "rmse", 400), bootstrap.interval([large], "rmse", 400)
    assert a["lo"] < a["value"] < a["hi"] and b["lo"] < b["value"] < b["hi"]
    assert (b["hi"] - b["lo"]) < (a["hi"] - a["lo"])
    assert a["vehicles"] == 20
    # the same errors, once spread over vehicles and once concentrated in few vehicles:
    # resampling whole vehicles makes the concentrated case far less certain
    keys = np.repeat(np.array([f"r/{i}" for i in range(100)]), 10)
    right = np.zeros(len(keys), int)
    spread = np.where(np.arange(len(keys)) % 10 == 0, 1, 0)      # one wrong window in every vehicle
    lumped = np.where(np.arange(len(keys)) < 100, 1, 0)           # all windows of 10 vehicles wrong
    ci = {name: bootstrap.interval([Predictions(keys, right, np.eye(3)[p])], "acc", 400)
          for name, p in (("spread", spread), ("lumped", lumped))}
    assert ci["spread"]["value"] == ci["lumped"]["value"] == pytest.approx(0.9)
    assert ci["spread"]["hi"] - ci["spread"]["lo"] < 1e-9 < ci["lumped"]["hi"] - ci["lumped"]["lo"]


def test_paired_comparison_verdicts():
    t = _trajectory(error=1.0)
    worse = Predictions(t.keys, t.truth, t.truth + 1.5 * (t.pred - t.truth))
    c = bootstrap.compare([t], [worse], "rmse", 300)
    assert c["verdict"] == "better" and c["hi"] < 0 and c["diff"] == pytest.approx(c["a"] - c["b"])
    assert bootstrap.compare([worse], [t], "rmse", 300)["verdict"] == "worse"
    same = bootstrap.compare([t], [t], "rmse", 300)
    assert same["diff"] == 0 and same["verdict"] == "not resolved"
    noisy = _trajectory(error=1.0, seed="other")
    assert bootstrap.compare([t], [Predictions(t.keys, t.truth, t.truth + (noisy.pred - noisy.truth))],
                             "rmse", 300)["verdict"] == "not resolved"
    hi, lo = _intent(acc=0.95, seed="a"), _intent(acc=0.6, seed="a")
    assert bootstrap.compare([hi], [lo], "acc", 300)["verdict"] == "better"
    # only the vehicles both cells hold are compared
    part = Predictions(t.keys[:40], t.truth[:40], t.pred[:40])
    assert bootstrap.compare([part], [t], "rmse", 50)["vehicles"] == 10


def test_resamples_are_seeded():
    t = _trajectory()
    assert bootstrap.interval([t], "rmse", 100, label="x") == bootstrap.interval([t], "rmse", 100, label="x")
    assert bootstrap.interval([t], "rmse", 100, label="x") != bootstrap.interval([t], "rmse", 100, label="y")


def test_intention_metrics_recall_and_macro_f1_skip_an_absent_class():
    y = np.array([0, 0, 1, 1, 0])
    prob = np.eye(3)[[0, 1, 1, 1, 1]]
    m = metrics.intention_metrics(y, prob)
    assert m["recall"] == {"LK": pytest.approx(1 / 3, abs=1e-6), "LCL": 1.0, "LCR": None}
    assert m["macro_f1"] == pytest.approx(f1_score(y, prob.argmax(1), average="macro", labels=[0, 1]))
