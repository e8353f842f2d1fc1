"""The saved model carries its scaling; ``tmmoe predict`` and ``replication.load_run``.

A run of the smoke profile on a small synthetic samples file gives a model
and its own test predictions; everything here predicts again from the saved
files and must agree with them.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import keras
import numpy as np
import pandas as pd
import pytest

import replication
from layer_testing import assert_round_trip, run_layer_test
from protocol_fixtures import make_data_dir, train_smoke_run
from replication import cli, config, profiles
from replication.serving import predict
from replication.errors import InputError
from replication.experiments.normalise import Standardiser
from replication.models import ScaledPredictor, Standardise, Unstandardise, build_lstm, build_tmmoe, scaled_predictor

ROOT = Path(__file__).resolve().parent.parent
TOL = 1e-4  # m and probability: float32 noise of the same graph on the same machine


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """One smoke TMMOE run (3 s) with its result, model and predictions files (it trains:
    the tests that use it are marked slow)."""
    return train_smoke_run(tmp_path_factory.mktemp("predict"), profiles.SMOKE, "tmmoe")


def _toy_statistics(features=3):
    gen = np.random.default_rng(0)
    X = gen.normal(5.0, 3.0, (12, 30, features)).astype(np.float32)
    y_lon = gen.normal(50.0, 10.0, (12, 30)).astype(np.float32)
    y_lat = gen.normal(0.0, 2.0, (12, 30)).astype(np.float32)
    return X, Standardiser.fit(X, y_lon, y_lat)


# --------------------------------------------------------------- layers

def test_standardise_layer_follows_the_layer_contract(tmp_path):
    x = np.random.default_rng(1).normal(3.0, 2.0, (4, 30, 3)).astype(np.float32)
    layer = run_layer_test(Standardise, {"mean": [1.0, 2.0, 3.0], "std": [0.5, 2.0, 4.0]}, x,
                           expected_output_shape=(4, 30, 3), tmp_path=tmp_path, expect_trainable_weights=False)
    expected = (x - np.float32([1.0, 2.0, 3.0])) / np.float32([0.5, 2.0, 4.0])
    np.testing.assert_array_equal(keras.ops.convert_to_numpy(layer(x)), expected)


def test_unstandardise_layer_follows_the_layer_contract(tmp_path):
    x = np.random.default_rng(2).normal(size=(4, 30)).astype(np.float32)
    mean, std = list(np.linspace(1.0, 60.0, 30)), list(np.linspace(0.5, 9.0, 30))
    layer = run_layer_test(Unstandardise, {"mean": mean, "std": std}, x, expected_output_shape=(4, 30),
                           tmp_path=tmp_path, expect_trainable_weights=False)
    np.testing.assert_allclose(keras.ops.convert_to_numpy(layer(x)), x * np.float32(std) + np.float32(mean),
                               rtol=1e-6)


def test_scaling_layers_reject_bad_statistics():
    with pytest.raises(ValueError, match="positive"):
        Standardise(mean=[0.0], std=[0.0])
    with pytest.raises(ValueError, match="differ in length"):
        Unstandardise(mean=[0.0, 1.0], std=[1.0])
    with pytest.raises(ValueError, match="channels"):
        Standardise(mean=[0.0, 1.0], std=[1.0, 1.0])(np.zeros((1, 3), np.float32))


@pytest.mark.parametrize("build", [build_lstm, build_tmmoe], ids=["lstm", "tmmoe"])
def test_scaled_predictor_is_the_network_between_the_numpy_transforms(build, tmp_path):
    X, norm = _toy_statistics()
    kwargs = {} if build is build_lstm else {"num_experts": 2, "expert_units": 4, "tcn_filters": 4}
    net = build((30, 3), tower_units=4, **kwargs)
    model = scaled_predictor(net, norm, ["a", "b", "c"])
    assert model.predictor is net and model.feature_names == ["a", "b", "c"]
    raw = model.predict(X, verbose=0)
    std = net.predict(norm.transform_x(X), verbose=0)
    np.testing.assert_allclose(raw["intent"], std["intent"], atol=1e-6)
    for task in ("lon", "lat"):
        np.testing.assert_allclose(raw[task], norm.inverse_target(task, std[task]), atol=TOL)
    loaded = assert_round_trip(model, X, tmp_path)
    assert loaded.feature_names == ["a", "b", "c"] and type(loaded.predictor) is type(net)
    assert {id(w) for w in model.trainable_weights} == {id(w) for w in net.trainable_weights}


def test_scaled_tmmoe_gives_gate_weights_of_raw_windows():
    X, norm = _toy_statistics()
    net = build_tmmoe((30, 3), num_experts=2, expert_units=4, tcn_filters=4, tower_units=4)
    model = scaled_predictor(net, norm)
    gates = model.gate_weights(X)
    direct = net.gate_weights(norm.transform_x(X))
    for task in ("intent", "lon", "lat"):
        np.testing.assert_allclose(gates[task], direct[task], atol=1e-6)
    with pytest.raises(AttributeError, match="no gates"):
        scaled_predictor(build_lstm((30, 3), tower_units=4), norm).gate_weights(X)


# --------------------------------------------------------------- a run's saved model

@pytest.mark.slow
def test_run_saves_the_scaled_model_and_it_predicts_the_saved_predictions(trained):
    model = replication.load_run(trained["result"]).model
    assert isinstance(model, ScaledPredictor)
    result = json.loads(trained["result"].read_text())
    assert model.feature_names == result["data"]["features"]
    from replication.experiments import dataset

    samples = dataset.load_samples(trained["samples"])
    saved = trained["saved"]
    out = model.predict(samples.X[saved["sample_index"]], verbose=0)
    np.testing.assert_allclose(out["intent"], saved["intent_prob"], atol=TOL)
    np.testing.assert_allclose(out["lon"], saved["lon_pred"], atol=TOL)
    np.testing.assert_allclose(out["lat"], saved["lat_pred"], atol=TOL)
    # metres, not standard units: the fixture's vehicles drive 20 to 34 m/s, so 60 to 100 m in 3 s
    assert np.mean(saved["lon_pred"][:, -1]) > 20.0


@pytest.mark.slow
@pytest.mark.e2e
@pytest.mark.parametrize("keras_first", [False, True], ids=["replication-first", "keras-first"])
def test_a_fresh_process_loads_the_model_after_import_replication_models(trained, keras_first):
    """``import replication`` costs no TensorFlow; ``import replication.models`` registers the layers
    (in either order with Keras), and the loaded model predicts what the run saved."""
    code = f"""
import sys
import numpy as np
{"import keras" if keras_first else ""}
import replication
assert {keras_first} or ("replication.models" not in sys.modules and "tensorflow" not in sys.modules)
import replication.models
import keras
model = keras.saving.load_model({str(trained['model'])!r})
with np.load({str(trained['samples'])!r}) as z:
    X = z["X"]
with np.load({str(trained['model']).replace('.keras', '.predictions.npz')!r}) as z:
    idx, lon, prob = z["sample_index"], z["lon_pred"], z["intent_prob"]
out = model.predict(X[idx], verbose=0)
print(type(model).__name__, float(np.abs(out["lon"] - lon).max()), float(np.abs(out["intent"] - prob).max()))
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                          env={"TF_CPP_MIN_LOG_LEVEL": "3", "PATH": "/usr/bin:/bin"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    name, lon_diff, prob_diff = proc.stdout.split()[-3:]
    assert name == "ScaledPredictor"
    assert float(lon_diff) < TOL and float(prob_diff) < TOL


# --------------------------------------------------------------- tmmoe predict

@pytest.mark.slow
def test_tmmoe_predict_writes_the_runs_own_predictions(trained, tmp_path, capsys):
    out = tmp_path / "p.csv"
    assert cli.main(["predict", "--run", str(trained["result"]), "--samples", str(trained["samples"]),
                     "--out", str(out)]) == 0
    assert "windows" in capsys.readouterr().out
    frame = pd.read_csv(out)
    assert list(frame.columns) == list(predict.COLUMNS)
    assert predict.LON_COLUMNS[0] == "lon_0.1" and predict.LAT_COLUMNS[-1] == "lat_3.0"
    with np.load(trained["samples"]) as z:
        assert len(frame) == len(z["X"])
        np.testing.assert_array_equal(frame["carId"], z["car_id"])
        np.testing.assert_array_equal(frame["t_end"], z["t_end"])
    saved = trained["saved"]
    rows = frame.iloc[saved["sample_index"]]
    np.testing.assert_array_equal(rows["recording"].astype(str), saved["recording"])
    np.testing.assert_allclose(rows[list(predict.PROBABILITY_COLUMNS)], saved["intent_prob"], atol=TOL)
    np.testing.assert_allclose(rows[list(predict.LON_COLUMNS)], saved["lon_pred"], atol=TOL)
    np.testing.assert_allclose(rows[list(predict.LAT_COLUMNS)], saved["lat_pred"], atol=TOL)
    classes = np.asarray(config.INTENT_CLASSES)[saved["intent_prob"].argmax(axis=1)]
    np.testing.assert_array_equal(rows["intention"], classes)
    assert not list(tmp_path.glob(".p.*"))  # no temporary file left


@pytest.mark.slow
def test_predict_from_the_keras_file_equals_predict_from_the_result(trained, tmp_path):
    a = replication.load_run(trained["result"]).predict_samples(trained["samples"])
    b = replication.load_run(trained["model"]).predict_samples(trained["samples"])
    pd.testing.assert_frame_equal(a, b)
    assert replication.load_run(trained["model"]).duration == 3


def _error(capsys, argv) -> str:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), err
    return err[0]


@pytest.mark.slow
def test_predict_errors_name_the_file_and_field(trained, tmp_path, capsys):
    samples, result = str(trained["samples"]), str(trained["result"])
    out = str(tmp_path / "p.csv")
    msg = _error(capsys, ["predict", "--run", str(tmp_path / "none.json"), "--samples", samples, "--out", out])
    assert "none.json" in msg and "--run" in msg
    msg = _error(capsys, ["predict", "--run", result, "--samples", samples, "--out", str(tmp_path / "p.xlsx")])
    assert "p.xlsx" in msg and "--out" in msg and ".csv or .parquet" in msg
    baseline = tmp_path / "baselines_3s_random_f0.json"
    baseline.write_text(json.dumps({"run": {"kind": "baselines"}}))
    msg = _error(capsys, ["predict", "--run", str(baseline), "--samples", samples, "--out", out])
    assert "baselines_3s_random_f0.json" in msg and "run.kind" in msg
    other = make_data_dir(tmp_path / "d6", durations=(6,), n_vehicles=3, windows=2) / "samples_6s.npz"
    msg = _error(capsys, ["predict", "--run", result, "--samples", str(other), "--out", out])
    assert "samples_6s.npz" in msg and "'X'" in msg and "samples_3s.npz" in msg
    broken = tmp_path / "broken.keras"
    broken.write_bytes(b"not a zip")
    msg = _error(capsys, ["predict", "--run", str(broken), "--samples", samples, "--out", out])
    assert "broken.keras" in msg and "not a readable Keras model archive" in msg
    assert not (tmp_path / "p.csv").exists()


@pytest.mark.slow
@pytest.mark.e2e
def test_a_truncated_model_is_named_damaged_in_one_line_without_tensorflow_chatter(trained, tmp_path):
    import os

    data = Path(trained["model"]).read_bytes()
    cut = tmp_path / "cut.keras"
    cut.write_bytes(data[: len(data) // 2])
    env = {k: v for k, v in os.environ.items() if k != "TF_CPP_MIN_LOG_LEVEL"}
    r = subprocess.run([str(ROOT / ".venv" / "bin" / "tmmoe"), "predict", "--run", str(cut), "--samples",
                        str(trained["samples"]), "--out", str(tmp_path / "p.csv")],
                       capture_output=True, text=True, env=env, timeout=300)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert "cut.keras" in lines[0] and "Keras model archive" in lines[0] and "File not found" not in lines[0]
    assert "rebuild" in lines[0] and not (tmp_path / "p.csv").exists()
    # a good model loads (TensorFlow probes its devices), then the samples are missing: still one line
    r = subprocess.run([str(ROOT / ".venv" / "bin" / "tmmoe"), "predict", "--run", str(trained["result"]),
                        "--samples", str(tmp_path / "none.npz"), "--out", str(tmp_path / "p.csv")],
                       capture_output=True, text=True, env=env, timeout=300)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1 and "none.npz" in lines[0], r.stderr


@pytest.mark.slow
def test_a_model_saved_without_its_scaling_is_refused(trained, tmp_path, capsys):
    bare = tmp_path / "bare.keras"
    build_lstm((30, 10)).save(bare)
    msg = _error(capsys, ["predict", "--run", str(bare), "--samples", str(trained["samples"]),
                          "--out", str(tmp_path / "p.csv")])
    assert "bare.keras" in msg and "standardised windows" in msg and "rerun" in msg


@pytest.mark.slow
def test_parquet_needs_an_engine(trained, tmp_path, capsys, monkeypatch):
    out = tmp_path / "p.parquet"
    if any(predict.importlib.util.find_spec(m) for m in predict.PARQUET_ENGINES):
        assert cli.main(["predict", "--run", str(trained["result"]), "--samples", str(trained["samples"]),
                         "--out", str(out)]) == 0
        frame = pd.read_parquet(out)
        assert list(frame.columns) == list(predict.COLUMNS)
    monkeypatch.setattr(predict, "PARQUET_ENGINES", ("no_such_engine_module",))
    msg = _error(capsys, ["predict", "--run", str(trained["result"]), "--samples", str(trained["samples"]),
                          "--out", str(tmp_path / "q.parquet")])
    assert "q.parquet" in msg and "pyarrow or fastparquet" in msg
    assert not (tmp_path / "q.parquet").exists()


@pytest.mark.slow
def test_run_predict_checks_the_window_shape(trained):
    run = replication.load_run(trained["result"])
    with pytest.raises(InputError, match="the model takes"):
        run.predict(np.zeros((2, 20, len(run.feature_names)), np.float32))
    bad = np.zeros((2, run.timesteps, len(run.feature_names)), np.float32)
    bad[1, 0, 0] = np.nan
    with pytest.raises(InputError, match="window 1"):
        run.predict(bad)
    assert run.predict(bad[:0])["lon"].shape == (0, 30)


def test_predict_from_a_citysim_directory_runs_the_processing_chain(tmp_path, capsys):
    """``--source`` gives the windows ``tmmoe data`` gives, and the same predictions."""
    pytest.importorskip("replication.data.citysim")
    from toys import citysim_csv, make_markings, markings_csv, toy_traffic

    from replication.experiments import dataset

    source = tmp_path / "citysim"
    source.mkdir()
    citysim_csv(toy_traffic()).to_csv(source / "rec1.csv", index=False)
    markings_csv(make_markings(noise=0.1)).to_csv(source / "lane_markings.csv", index=False)
    data = tmp_path / "data"
    assert cli.main(["data", "--source", str(source), "--data-dir", str(data), "--durations", "3"]) == 0
    samples = dataset.load_samples(data / "samples_3s.npz")
    # an untrained model with the chain's features: the point is the plumbing, not the accuracy
    norm = Standardiser.fit(samples.X, samples.y_lon, samples.y_lat)
    model = scaled_predictor(build_lstm(samples.X.shape[1:], encoder_units=4, tower_units=4), norm,
                             samples.feature_names)
    model.save(tmp_path / "m.keras")
    capsys.readouterr()
    out = tmp_path / "from_source.csv"
    assert cli.main(["predict", "--run", str(tmp_path / "m.keras"), "--source", str(source), "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith("predict: ") and "LCD duration" in captured.err  # the report went to stderr
    expected = replication.load_run(tmp_path / "m.keras").predict_samples(data / "samples_3s.npz")
    got = pd.read_csv(out)
    assert len(got) == len(samples) > 0
    np.testing.assert_array_equal(got["carId"], expected["carId"])
    np.testing.assert_allclose(got[list(predict.LON_COLUMNS)], expected[list(predict.LON_COLUMNS)], atol=TOL)
    # a bad source is reported as `tmmoe data` reports it
    msg = _error(capsys, ["predict", "--run", str(tmp_path / "m.keras"), "--source", str(tmp_path / "nope"),
                          "--out", str(tmp_path / "x.csv")])
    assert "nope" in msg and "source directory does not exist" in msg


# --------------------------------------------------------------- versions in the result

@pytest.mark.slow
def test_result_files_record_versions_and_commit(trained):
    env = json.loads(trained["result"].read_text())["environment"]
    assert env["package"] == replication.__version__
    assert env["libraries"]["keras"] == keras.__version__ and "keras-tcn" in env["libraries"]
    assert env["python"] == ".".join(map(str, sys.version_info[:3]))
    if (ROOT / ".git").exists():
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True)
        assert env["git"]["commit"] == head.stdout.strip()
        assert isinstance(env["git"]["code_modified"], bool)


def test_tmmoe_version(capsys):
    assert cli.main(["--version"]) == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith(f"tmmoe-replication {replication.__version__}") and "keras " in line


# --------------------------------------------------------------- the shipped TMMOE
SHIPPED = ("claims-causal", "tmmoe_6s_vehicle_f0")
"""The record's TMMOE that the repository ships with its model (causal inputs, vehicle split, D = 6 s, fold 0)."""


def _data_of(record: dict, tmp_path: Path) -> Path:
    """A data folder whose samples are the ones the stored run names: this checkout's ``data/`` when its samples
    are those, else the surrogate simulated and processed afresh in ``tmp_path`` (as a fresh clone does)."""
    from replication.scheduling import identity

    name, digest = record["samples"]["file"], record["samples"]["sha256"]
    here = ROOT / "data"
    if (here / name).is_file() and identity.samples_sha256(here / name) == digest:
        return here
    data = tmp_path / "data"
    r = subprocess.run(["make", "--no-print-directory", "data", f"DATA_DIR={data}"], cwd=ROOT,
                       capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert identity.samples_sha256(data / name) == digest, "this platform's surrogate differs from the stored run's"
    return data


@pytest.mark.slow
def test_the_shipped_tmmoe_predicts_its_stored_predictions_without_training(tmp_path, capsys):
    from replication.scheduling import store

    profile, name = SHIPPED
    directory = ROOT / "store" / profile
    record = store.read_record(directory, name)
    assert f"{name}.keras" in record["members"], "the shipped TMMOE's model is not in the store"
    runs = tmp_path / "runs"
    result = store.restore_run(directory, name, runs)
    data = _data_of(record, tmp_path)
    out = tmp_path / "p.csv"
    assert cli.main(["predict", "--run", str(result), "--samples", str(data / record["samples"]["file"]),
                     "--out", str(out)]) == 0
    assert "windows" in capsys.readouterr().out
    frame = pd.read_csv(out)
    with np.load(runs / f"{name}.predictions.npz") as z:
        saved = {k: z[k] for k in z.files}
    rows = frame.iloc[saved["sample_index"]]
    np.testing.assert_array_equal(rows["carId"], saved["car_id"])
    np.testing.assert_allclose(rows[list(predict.PROBABILITY_COLUMNS)], saved["intent_prob"], atol=TOL)
    np.testing.assert_allclose(rows[list(predict.LON_COLUMNS)], saved["lon_pred"], atol=TOL)
    np.testing.assert_allclose(rows[list(predict.LAT_COLUMNS)], saved["lat_pred"], atol=TOL)
