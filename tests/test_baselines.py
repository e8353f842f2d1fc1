"""Non-deep baselines: exact on kinematic toys, learned ones beat the majority class."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from protocol_fixtures import make_events, make_samples
from replication import experiments, profiles
from replication.errors import InputError
from replication.experiments import baselines, dataset
from replication.scheduling import plan
from replication.scheduling.plan import RunFiles


def test_constant_velocity_and_acceleration_formulas():
    t = baselines.horizon_times()
    assert t[0] == pytest.approx(0.1) and t[-1] == pytest.approx(3.0) and len(t) == 30
    cv = baselines.constant_velocity(np.array([10.0, -1.0]))
    assert cv[0, -1] == pytest.approx(30.0) and cv[1, 9] == pytest.approx(-1.0)
    ca = baselines.constant_acceleration(np.array([10.0]), np.array([2.0]))
    assert ca[0, -1] == pytest.approx(30.0 + 9.0)


@pytest.fixture(scope="module")
def samples(tmp_path_factory):
    path = make_samples(tmp_path_factory.mktemp("bl") / "samples_3s.npz", 3, n_vehicles=60, windows=5)
    return dataset.load_samples(path)


def test_baselines_on_learnable_toy(samples):
    part = dataset.partition(samples, "vehicle", 0, 3, seed_label=3)
    b = baselines.evaluate_baselines(samples, part)
    assert set(b) == set(baselines.TRAJECTORY_BASELINES + baselines.LONGITUDINAL_BASELINES + baselines.INTENT_BASELINES)
    # the Kalman filters see the window's positions: constant acceleration beats constant velocity
    assert b["kalman_ca"]["lon"]["rmse"] < b["kalman_cv"]["lon"]["rmse"] and b["kalman_cv"]["lat"]["rmse"] < 0.2
    assert set(b["idm"]) == {"lon"} and b["idm"]["lon"]["rmse"] < b["constant_velocity"]["lon"]["rmse"] * 5
    # the toy's future is v t + a t^2 / 2: constant acceleration is near exact, better than constant velocity
    assert b["constant_acceleration"]["lon"]["rmse"] < 0.2 < b["constant_velocity"]["lon"]["rmse"]
    assert b["constant_velocity"]["lat"]["rmse"] < 0.1
    # intention is learnable from the last step: logistic regression beats the majority class
    assert b["logistic_regression"]["intent"]["acc"] > 0.9 > b["majority"]["intent"]["acc"]
    assert b["majority"]["class"] in ("LK", "LCL", "LCR")
    assert b["ridge"]["lon"]["rmse"] < b["constant_velocity"]["lon"]["rmse"] * 5


def test_baselines_give_the_same_bytes_under_one_and_two_blas_threads(samples, monkeypatch):
    """The fits run on BLAS_THREADS threads whatever the caller's pool: the same bytes under 1 and 2 (a ridge
    fit on the 2 threads of an unpinned pool differs in its last bits: up to 8.8e-5 m on the claims data)."""
    from sklearn.linear_model import Ridge
    from threadpoolctl import threadpool_info, threadpool_limits

    seen = []
    fit = Ridge.fit

    def recording_fit(self, *args, **kwargs):       # the BLAS threads the ridge fit runs on
        seen.append({p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"})
        return fit(self, *args, **kwargs)

    monkeypatch.setattr(Ridge, "fit", recording_fit)
    part = dataset.partition(samples, "random", 0, 3, seed_label=3)
    out = {}
    for n in (1, 2):
        with threadpool_limits(limits=n):
            out[n] = baselines.predict_baselines(samples, part)
    assert seen and all(threads == {baselines.BLAS_THREADS} for threads in seen), seen
    assert out[1].keys() == out[2].keys()
    for key in out[1]:
        assert out[1][key].dtype == out[2][key].dtype and out[1][key].tobytes() == out[2][key].tobytes(), key


def test_missing_kinematic_features_is_an_input_error(samples):
    part = dataset.partition(samples, "random", 0, 3, seed_label=3)
    renamed = dataset.Samples(**{**samples.__dict__, "feature_names": np.char.add(samples.feature_names, "_x")})
    with pytest.raises(InputError, match="kinematic baselines need the features"):
        baselines.evaluate_baselines(renamed, part)


@pytest.mark.e2e
def test_baselines_command_writes_json_and_skips_when_done(tmp_path, capsys):
    make_samples(tmp_path / "samples_6s.npz", 6, n_vehicles=40, windows=4)
    make_events(tmp_path / "events.csv", n_vehicles=40, windows=4)
    out = tmp_path / "runs" / "baselines_6s_random_f1.json"
    args = argparse.Namespace(profile="smoke", duration=6, split="random", fold=1, data_dir=str(tmp_path), out=str(out),
                              if_locked="wait")
    assert baselines.command(args) == 0
    r = json.loads(out.read_text())
    assert r["run"] == {"kind": "baselines", "profile": "smoke", "duration": 6, "split": "random", "fold": 1}
    assert r["data"]["n_test"] > 0
    assert r["baselines"]["logistic_regression"]["intent"]["acc"] is not None
    with np.load(RunFiles.of(out).predictions) as z:
        assert z["ridge_lon"].shape == (r["data"]["n_test"], 30) and z["majority_prob"].shape[1] == 3
        assert z["idm_lon"].shape == z["kalman_ca_lat"].shape == (r["data"]["n_test"], 30)
        # the validation part's probabilities, for the anticipation threshold
        assert z["val_logistic_regression_prob"].shape == (r["data"]["n_val"], 3) == (len(z["val_lc_class"]), 3)
        assert np.isnan(z["time_to_lce"][z["lc_class"] == 0]).all()
    first = out.read_bytes()
    assert baselines.command(args) == 0 and "done already" in capsys.readouterr().out
    out.unlink()
    # the library calls under the command: the same run, the same bytes
    assert baselines.run_baselines(profiles.SMOKE, 6, "random", 1, out=out, data_dir=tmp_path) == 0
    assert out.read_bytes() == first
    out.unlink()
    spec = plan.RunSpec("baselines", 6, "random", 1)
    assert experiments.run_experiment(spec, profiles.SMOKE, results_dir=tmp_path, data_dir=tmp_path) == 0
    assert out.read_bytes() == first
    with pytest.raises(InputError, match="fold 5 is not in 0..1"):
        baselines.run_baselines(profiles.SMOKE, 6, "random", 5, out=tmp_path / "x.json", data_dir=tmp_path)
    assert profiles.SMOKE.folds == 2
