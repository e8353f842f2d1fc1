"""Protocol: splits, folds, window selection, normalisation, metrics, runs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from protocol_fixtures import make_data_dir, make_samples
from replication import config, profiles
from replication.errors import InputError
from replication.experiments import dataset, metrics, splits, stopping
from replication.scheduling import plan
from replication.scheduling.plan import RunFiles
from replication.experiments.normalise import Standardiser

ROOT = Path(__file__).resolve().parent.parent


# --- splits and folds ----------------------------------------------------------
def _keys(n_vehicles=50, per=7):
    rec = np.repeat([f"r{i % 3}" for i in range(n_vehicles)], per)
    car = np.repeat(np.arange(n_vehicles), per)
    return splits.vehicle_keys(rec, car)


def test_random_split_is_8_to_2_seeded_and_a_partition():
    train, test = splits.train_test_split(1000, "random", seed_label=6)
    assert len(test) == 200 and len(train) == 800
    assert np.array_equal(np.sort(np.r_[train, test]), np.arange(1000))
    again = splits.train_test_split(1000, "random", seed_label=6)
    assert np.array_equal(test, again[1])
    other = splits.train_test_split(1000, "random", seed_label=3)
    assert not np.array_equal(test, other[1])


def test_vehicle_split_keeps_each_vehicle_on_one_side_and_is_stable_across_files():
    keys = _keys()
    train, test = splits.train_test_split(len(keys), "vehicle", keys)
    assert not set(keys[train]) & set(keys[test])
    assert 0.05 < len(test) / len(keys) < 0.4
    # a different sample set (other D) with a subset of the vehicles: same sides
    sub = keys[::2]
    _, test2 = splits.train_test_split(len(sub), "vehicle", sub)
    assert set(sub[test2]) == set(keys[test]) & set(sub)


@pytest.mark.parametrize("kind", ["random", "vehicle"])
def test_kfold_partitions_the_training_part(kind):
    keys = _keys()
    train, test = splits.train_test_split(len(keys), kind, keys, seed_label=6)
    folds = splits.kfold(train, 5, kind, keys, seed_label=6)
    assert len(folds) == 5
    vals = np.concatenate([v for _, v in folds])
    assert np.array_equal(np.sort(vals), train)
    for fit, val in folds:
        assert not set(fit) & set(val) and not set(val) & set(test)
        assert np.array_equal(np.sort(np.r_[fit, val]), train)
        if kind == "vehicle":
            assert not set(keys[fit]) & set(keys[val])
    assert [v.tolist() for _, v in splits.kfold(train, 5, kind, keys, seed_label=6)] == [v.tolist() for _, v in folds]


def test_split_errors_are_input_errors():
    with pytest.raises(InputError, match="unknown split"):
        splits.train_test_split(10, "sideways")
    with pytest.raises(InputError, match="cannot fill"):
        splits.kfold(np.arange(3), 5, "random")
    keys = _keys(n_vehicles=3)
    with pytest.raises(InputError):
        splits.kfold(np.arange(len(keys)), 5, "vehicle", keys)


# --- samples files ---------------------------------------------------------------
def test_load_select_drop_and_partition(tmp_path):
    path = make_samples(tmp_path / "samples_3s.npz", 3, n_vehicles=30, windows=6)
    s = dataset.load_samples(path)
    assert s.X.shape == (180, 30, 12) and len(s) == 180
    sel = dataset.thin_windows(s, np.arange(len(s)), stride=3)
    assert len(sel) == 60  # 2 of 6 windows per vehicle
    assert set(s.t_end[sel]) == {11.0, 12.5}  # counted back from the last window (12.5 s)
    assert len(dataset.thin_windows(s, np.arange(len(s)), stride=1, max_samples=50, seed_label=3)) == 50
    odd = np.arange(1, len(s), 2)  # a subset: counted back from the last window *in it*
    assert set(s.t_end[dataset.thin_windows(s, odd, stride=3)]) <= set(s.t_end[odd])
    no_c = dataset.drop_features(s, "coupling")
    assert "coupling_ct" not in no_c.feature_names and no_c.X.shape[-1] == 11
    no_k = dataset.drop_features(s, "conflict")
    assert not any(n.startswith("conflict_") for n in no_k.feature_names)
    part = dataset.partition(s, "vehicle", 1, 3, seed_label=3)
    assert len(part.fit) + len(part.val) + len(part.test) == len(s)
    keys = s.keys()
    assert not set(keys[part.fit]) & set(keys[part.test])
    # the stride thins the training windows only: the test part keeps every window
    thinned = dataset.partition(s, "vehicle", 1, 3, stride=3, seed_label=3)
    np.testing.assert_array_equal(thinned.test, part.test)
    assert len(thinned.fit) + len(thinned.val) == (len(part.fit) + len(part.val)) // 3
    test_keys = set(keys[part.test])
    assert all((keys == k).sum() == 6 for k in test_keys)  # every window of a test vehicle


def test_bad_samples_files_raise_input_errors(tmp_path):
    with pytest.raises(InputError, match="not found"):
        dataset.load_samples(tmp_path / "samples_6s.npz")
    path = make_samples(tmp_path / "samples_3s.npz", 3, n_vehicles=6, windows=2)
    with np.load(path) as z:
        arrays = dict(z)
    bad = dict(arrays, y_lon=arrays["y_lon"].copy())
    bad["y_lon"][4, 3] = np.nan
    np.savez(tmp_path / "nan.npz", **bad)
    with pytest.raises(InputError, match=r"column 'y_lon'.*first at sample 4"):
        dataset.load_samples(tmp_path / "nan.npz")
    bad = dict(arrays, y_intent=arrays["y_intent"].copy())
    bad["y_intent"][2] = 7
    np.savez(tmp_path / "label.npz", **bad)
    with pytest.raises(InputError, match="intention label 7 at sample 2"):
        dataset.load_samples(tmp_path / "label.npz")
    np.savez(tmp_path / "short.npz", **{k: v for k, v in arrays.items() if k != "t_end"})
    with pytest.raises(InputError, match="missing arrays"):
        dataset.load_samples(tmp_path / "short.npz")
    s = dataset.load_samples(path)
    s = dataset.drop_features(s, "coupling")
    with pytest.raises(InputError, match="no feature of group 'coupling'"):
        dataset.drop_features(s, "coupling")


# --- normalisation ---------------------------------------------------------------
def test_standardiser_uses_the_fitting_part_only_and_inverts():
    gen = config.rng("test-norm")
    X = gen.normal(5.0, 3.0, (40, 8, 4)).astype(np.float32)
    X[:, :, 3] = 1.0  # constant feature: std 1, no division by zero
    y = gen.normal(20.0, 4.0, (40, 30)).astype(np.float32)
    norm = Standardiser.fit(X[:30], y[:30], y[:30] / 10)
    z = norm.transform_x(X[:30])
    assert np.allclose(z[:, :, :3].reshape(-1, 3).mean(0), 0, atol=1e-5)
    assert np.allclose(z[:, :, :3].reshape(-1, 3).std(0), 1, atol=1e-4)
    assert np.all(z[:, :, 3] == 0)
    held_out = norm.transform_x(X[30:])
    assert not np.allclose(held_out.reshape(-1, 4)[:, :3].mean(0), 0, atol=1e-3)
    assert np.allclose(norm.inverse_target("lon", norm.transform_target("lon", y)), y, atol=1e-4)
    assert set(norm.as_arrays()) >= {"norm_x_mean", "norm_lat_std"}


# --- metrics ----------------------------------------------------------------------
def test_metrics_match_hand_computation():
    y = np.array([0, 1, 2, 0])
    prob = np.array([[0.8, 0.1, 0.1], [0.2, 0.7, 0.1], [0.5, 0.2, 0.3], [0.4, 0.3, 0.3]])
    m = metrics.intention_metrics(y, prob)
    assert m["acc"] == 0.75
    assert m["auc"]["LCL"] == 1.0 and m["auc"]["LK"] == 0.75
    assert metrics.intention_metrics(np.array([0, 0]), prob[:2])["auc"]["LCL"] is None
    true = np.zeros((2, 30))
    pred = np.zeros((2, 30))
    pred[0, :] = 3.0
    pred[1, -1] = 4.0
    t = metrics.trajectory_metrics(true, pred)
    assert t["mae"] == pytest.approx((90 + 4) / 60, abs=1e-6)
    assert t["rmse"] == pytest.approx(np.sqrt((9 * 30 + 16) / 60), abs=1e-6)
    assert t["rmse_per_step"][0] == pytest.approx(np.sqrt(4.5))
    assert t["rmse_per_step"][-1] == pytest.approx(np.sqrt((9 + 16) / 2))
    assert len(t["rmse_per_step"]) == config.HORIZON_STEPS


# --- profiles and the make plan ------------------------------------------------------
@pytest.mark.e2e
def test_profiles_and_plan():
    assert profiles.get_profile("paper").folds == 10 and profiles.PAPER.epochs == 200
    assert profiles.PAPER.batch_size == 256 and profiles.PAPER.patience is None
    with pytest.raises(InputError, match="unknown profile"):
        profiles.get_profile("huge")
    p = profiles.SMOKE
    t1 = plan.table1_runs(p)
    assert len(t1) == len(p.durations) * 2 * len(p.splits) * p.folds
    assert len({r.name for r in t1}) == len(t1)
    frag = plan.make_fragment(p)
    assert "RUNS_TABLE1 :=" in frag and "RUNS_TABLE2 :=" in frag and "RUNS_BASELINES :=" in frag
    assert "$(RESULTS_DIR)/runs/tmmoe_6s_random_f0.json: $(DATA_DIR)/samples_6s.npz $(RUN_DEPS)" in frag
    assert "--drop coupling" in frag
    out = subprocess.run([sys.executable, "-m", "replication.scheduling.plan", "--profile", "smoke"],
                         capture_output=True, text=True, cwd=ROOT, check=True).stdout
    assert out == frag


def test_make_starts_the_longest_runs_first_an_extension_model_by_its_base_network():
    order = [line.split("runs/")[1].split(".json")[0] for line in plan.make_fragment(profiles.EXTENSION_SMOKE).splitlines()
             if line.startswith("$(RESULTS_DIR)/runs/")]
    assert order.index("tmmoe-cv_6s_vehicle_f1") < order.index("lstm-cv_6s_random_f0") < order.index("baselines_6s_random_f0")


@pytest.mark.e2e
def test_command_modules_do_not_import_tensorflow():
    code = ("import sys, replication.experiments.run, replication.experiments.tables, "
            "replication.experiments.baselines; sys.exit('tensorflow' in sys.modules or 'keras' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], cwd=ROOT).returncode == 0


# --- one real run (TMMOE or LSTM trained by Keras) --------------------------------------
def _run(data_dir, out, model="lstm", split="vehicle", fold=0, drop=None) -> int:
    """``tmmoe run`` of a smoke run at D = 3 s, as its library call."""
    from replication.experiments import run

    return run.run_model(profiles.SMOKE, model, 3, split, fold, out=out, data_dir=data_dir, drop=drop)


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    return make_data_dir(tmp_path_factory.mktemp("data"), durations=(3,), n_vehicles=40, windows=6)


@pytest.mark.e2e
@pytest.mark.slow
def test_run_writes_all_outputs_and_is_reproducible(data_dir, tmp_path, capsys):
    out1, out2 = tmp_path / "a" / "lstm_3s_vehicle_f0.json", tmp_path / "b" / "lstm_3s_vehicle_f0.json"
    assert _run(data_dir, out1) == 0
    assert _run(data_dir, out2) == 0
    assert out1.read_bytes() == out2.read_bytes()
    assert RunFiles.of(out1).history.read_bytes() == RunFiles.of(out2).history.read_bytes()
    result = json.loads(out1.read_text())
    assert result["run"]["model"] == "lstm" and result["data"]["n_test"] > 0
    assert set(result["test"]) == {"intent", "lon", "lat"}
    assert len(result["test"]["lon"]["rmse_per_step"]) == 30
    history = json.loads(RunFiles.of(out1).history.read_text())
    for key in ("loss", "intent_loss", "lon_loss", "lat_loss", "sigma_lon", "intent_accuracy",
                "val_loss", "test_loss", "test_intent_accuracy", "test_lat_loss"):
        assert len(history[key]) == profiles.SMOKE.epochs, key
    with np.load(RunFiles.of(out1).predictions) as z:
        assert z["intent_prob"].shape == (result["data"]["n_test"], 3)
        assert z["lon_pred"].shape == z["lon_true"].shape == (result["data"]["n_test"], 30)
        assert len(z["sample_index"]) == result["data"]["n_test"]
    assert RunFiles.of(out1).model.exists()
    assert not RunFiles.of(out1).partial.exists()
    assert "wall_s" in json.loads(RunFiles.of(out1).timing.read_text())
    assert "wall" not in out1.read_text()
    # rerun: the finished run is skipped
    capsys.readouterr()
    assert _run(data_dir, out1) == 0
    assert "done already" in capsys.readouterr().out


@pytest.mark.e2e
@pytest.mark.slow
def test_run_resumes_after_an_interruption(data_dir, tmp_path):
    """A run killed after its first epoch resumes at the second from the backup."""
    out = tmp_path / "lstm_3s_vehicle_f1.json"
    code = f"""
import sys, keras
sys.path.insert(0, {str(ROOT / 'tests')!r})
from replication.experiments import protocol_log, run
class Interrupting(protocol_log.ProtocolLog):
    def on_epoch_begin(self, epoch, logs=None):
        if epoch == 1:  # epoch 0 is logged and backed up
            raise KeyboardInterrupt
        super().on_epoch_begin(epoch, logs)
protocol_log.ProtocolLog = Interrupting
try:
    from replication import profiles
    run.run_model(profiles.SMOKE, "lstm", 3, "vehicle", 1, out={str(out)!r}, data_dir={str(data_dir)!r})
except KeyboardInterrupt:
    sys.exit(3)
"""
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 3, r.stderr[-2000:]

    state = RunFiles.of(out).partial
    assert not out.exists() and (state / "log.json").exists() and (state / "backup").exists()
    assert _run(data_dir, out, fold=1) == 0
    history = json.loads(RunFiles.of(out).history.read_text())
    assert history["epoch"] == [0, 1]
    # only epoch 1 ran in the resumed process: it restarted from the backup, not from scratch
    assert len(json.loads(RunFiles.of(out).timing.read_text())["epoch_s"]) == 1
    assert not state.exists()


# --- the make DAG (smoke profile on synthetic samples) -----------------------------------
def _make(goal, data_dir, results_dir, *extra):
    """``make GOAL PROFILE=smoke`` on ``data_dir``, insulated from source edits (RUN_DEPS empty)."""
    empty = data_dir / "no-csv"
    empty.mkdir(exist_ok=True)
    (data_dir / ".done").touch()
    cmd = ["make", "--no-print-directory", goal, "PROFILE=smoke", f"DATA_DIR={data_dir}",
           f"RESULTS_DIR={results_dir}", f"CITYSIM_DIR={empty}", "RUN_DEPS=", "TABLE_DEPS=", "BASELINE_CODE=", *extra]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return r.stdout


@pytest.mark.e2e
def test_make_reruns_only_missing_runs(tmp_path):
    """`make -n table1`: nothing but the table when every run file exists; one run when one is missing."""
    from protocol_fixtures import write_fake_roads, write_fake_runs

    data = make_data_dir(tmp_path / "data", durations=(3, 6, 9), n_vehicles=8, windows=2)
    write_fake_roads(data)
    results = tmp_path / "results"
    write_fake_runs(results, profiles.SMOKE, lambda s: (0.9, 2.0, 0.3), lambda n, s: 0.5)
    out = _make("table1", data, results, "-n")
    assert "tmmoe run " not in out and "tmmoe baselines " not in out and "tmmoe table1 " in out
    for name in ("table1.csv", "table1.md", "table1_claims.csv", "horizons.csv", "horizons.md", "anticipation.csv",
                 "anticipation.md", "anticipation_curve.csv"):
        (results / name).touch()
    assert "tmmoe table1 " not in _make("table1", data, results, "-n")
    (results / "runs" / "lstm_6s_vehicle_f1.json").unlink()
    (results / "runs" / "baselines_6s_random_f0.json").unlink()
    out = _make("table1", data, results, "-n")
    assert out.count("tmmoe run ") == 1 and "--out " + str(results / "runs" / "lstm_6s_vehicle_f1.json") in out
    assert out.count("tmmoe baselines ") == 1 and "tmmoe table1 " in out
    out = _make("table2", data, results, "-n")
    assert "tmmoe run " not in out and "tmmoe table2 " in out


def test_early_stopping_watches_the_task_losses_not_eq16():

    assert stopping.stopping_score({"val_intent_loss": 0.5, "val_lon_loss": 0.25, "val_lat_loss": 0.25, "val_loss": -3}) == 0.5
    assert stopping.stopping_score({"val_loss": 1.0}) is None


class _StandInModel:
    """What ProtocolLog touches of a Keras model: the rate, the weights file, the stop flag."""

    def __init__(self):
        self.optimizer = type("Optimizer", (), {"learning_rate": 1e-3})()
        self.stop_training = False

    def save_weights(self, path):
        Path(path).write_bytes(b"weights")


@pytest.mark.parametrize("patience, scores, stopped, epochs_run", [
    (None, [1.0, 1.0, 1.0, 1.0], "fixed", 4),     # the paper's schedule: every epoch
    (2, [1.0, 0.9, 0.8, 0.7], "cap", 4),          # still improving when the epochs run out
    (2, [1.0, 0.9, 0.95, 0.97], "plateau", 4),    # two epochs without a gain after epoch 2
    (1, [1.0, 1.2, 0.5, 0.4], "plateau", 2),
])
def test_the_log_says_why_training_ended(tmp_path, patience, scores, stopped, epochs_run):
    from replication.experiments.protocol_log import ProtocolLog

    log = ProtocolLog(tmp_path, None, None, batch_size=4, patience=patience)
    log.set_model(_StandInModel())
    log.on_train_begin()
    for epoch, score in enumerate(scores):
        if log.model.stop_training:
            break
        log.on_epoch_begin(epoch)
        log.on_epoch_end(epoch, {"val_lon_loss": score / 2, "val_lat_loss": score / 2})
    assert (log.stopped, len(log.entries)) == (stopped, epochs_run)
    assert log.best_path.exists() == (patience is not None)


def test_profiles_own_their_directories_and_the_make_fragment_is_current():
    from replication import profiles

    committed = (config.ROOT / "replication" / "profiles.mk").read_text()
    assert committed == profiles.make_fragment(), \
        "run: python -m replication.profiles > replication/profiles.mk"
    assert profiles.default_dirs(profiles.FAST) == {"data": Path("data"), "results": Path("results"),
                                                    "figures": Path("figures")}
    assert profiles.default_dirs(profiles.SMOKE)["data"] == Path("data/smoke")
    assert profiles.default_dirs(profiles.causal(profiles.SMOKE))["data"] == Path("data/smoke")
    assert profiles.default_dirs(profiles.PAPER, source="citysim")["results"] == Path("results/citysim/paper")
    assert profiles.default_dirs(profiles.PAPER, source="highd")["data"] == Path("data/highd")
    assert profiles.default_dir("results", profiles.CONTROL) in (config.ROOT / "results" / "control",
                                                                 Path(os.environ.get("RESULTS_DIR", "-")))


@pytest.mark.e2e
def test_make_takes_each_profiles_directories_from_the_profile():
    for profile, citysim, want in (("smoke", "", ("data/smoke", "results/smoke", "figures/smoke")),
                                   ("fast", "", ("data", "results", "figures")),
                                   ("control", "x", ("data/citysim", "results/citysim/control",
                                                     "figures/citysim/control"))):
        out = subprocess.run(["make", "-s", "-f", "-", f"PROFILE={profile}", f"CITYSIM_DIR={citysim}"],
                             input="include replication/profiles.mk\nall:\n\t@echo "
                                   "$(DATA_DIR) $(RESULTS_DIR) $(FIGURES_DIR)\n",
                             cwd=config.ROOT, capture_output=True, text=True, check=True,
                             env={"PATH": os.environ["PATH"]})
        assert tuple(out.stdout.split()) == want
    bad = subprocess.run(["make", "-s", "-n", "help", "PROFILE=nope"], cwd=config.ROOT, capture_output=True,
                         text=True, env={"PATH": os.environ["PATH"]})
    assert bad.returncode != 0 and "unknown PROFILE 'nope'" in bad.stderr
