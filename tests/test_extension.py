"""The extension models (not the paper's): ``tmmoe-cv`` and ``lstm-cv``, their trailing-fit baselines
and their goal (docs/extension.md).

The known answer: with the network's residual forced to zero, an extension model predicts exactly the
constant-velocity extrapolation from the raw window, in metres. A smoke ``tmmoe-cv`` run's saved model
and ``tmmoe predict`` give the run's own test predictions.
"""

from __future__ import annotations

import json

import keras
import numpy as np
import pandas as pd
import pytest

import replication
from layer_testing import assert_round_trip, run_layer_test
from protocol_fixtures import make_data_dir, train_smoke_run, write_fake_runs
from replication import cli, extension, profiles
from replication.errors import InputError
from replication.experiments import baselines, dataset, goal, run
from replication.experiments.normalise import Standardiser
from replication.models import KinematicPath, ScaledPredictor, build_lstm, build_tmmoe, scaled_predictor

TOL = 1e-4  # m and probability: float32 noise of the same graph on the same machine
NAMES = ["lon", "lat", "v_lon", "v_lat"]


def _windows(n=16, T=30, seed=0):
    gen = np.random.default_rng(seed)
    X = gen.normal(0.0, 1.0, (n, T, len(NAMES))).astype(np.float32)
    X[:, :, 2] += gen.uniform(18, 34, (n, 1)).astype(np.float32)     # v_lon, m/s
    X[:, :, 3] *= 0.5                                                  # v_lat, m/s
    return X


def test_kinematic_path_follows_the_layer_contract_and_is_the_numpy_extrapolation(tmp_path):
    X = _windows()
    layer = run_layer_test(KinematicPath, {"feature_index": 2}, X, expected_output_shape=(16, 30),
                           tmp_path=tmp_path, expect_trainable_weights=False)
    out = keras.ops.convert_to_numpy(layer(X))
    np.testing.assert_array_equal(out, extension.extrapolate(X, 2))              # bit for bit
    cv = baselines.constant_velocity(X[:, -1, 2].astype(np.float64))            # Table 1's baseline
    np.testing.assert_allclose(out, cv, rtol=1e-6, atol=1e-6)
    assert out[0, -1] == pytest.approx(3.0 * X[0, -1, 2], rel=1e-6)             # 3 s at the last velocity
    with pytest.raises(ValueError, match="feature 7"):
        KinematicPath(feature_index=7)(X)


def test_an_extension_names_the_feature_it_lacks():
    with pytest.raises(InputError, match="v_lat"):
        extension.EXTENSIONS["tmmoe-cv"].feature_indices(["lon", "lat", "v_lon"])
    assert extension.EXTENSIONS["lstm-cv"].feature_indices(NAMES) == {"lon": 2, "lat": 3}
    assert not set(profiles.MODELS) & set(extension.EXTENSIONS)


def test_the_paper_profiles_are_as_before_the_extension():
    """No paper profile names the extension's field or models, nor gets its baselines."""
    from replication.experiments import collect

    for name, p in profiles.PROFILES.items():
        if name.removesuffix(profiles.CAUSAL_SUFFIX) in profiles.PAPER_RUNS_OF:
            assert p.trailing_fits and set(p.models) <= set(profiles.EXTENSION_MODELS)
            continue
        assert "trailing_fits" not in p.as_dict() and not set(p.models) & set(profiles.EXTENSION_MODELS)
        assert collect.baseline_tasks(p) is collect.BASELINE_TASKS


def _zero_residual(net):
    """The network's lon and lat heads set to output exactly 0 (standard units)."""
    for task in ("lon", "lat"):
        head = net.get_layer(f"head_{task}")
        head.set_weights([np.zeros_like(w) for w in head.get_weights()])


@pytest.mark.parametrize("build", [build_tmmoe, build_lstm], ids=["tmmoe-cv", "lstm-cv"])
def test_with_the_residual_forced_to_zero_it_predicts_exactly_the_extrapolation_in_metres(build, tmp_path):
    """The known answer: a raw window in, ``v t`` out, in metres, inside the saved graph."""
    X = _windows()
    kwargs = {"num_experts": 2, "expert_units": 4, "tcn_filters": 4} if build is build_tmmoe else {}
    net = build((30, len(NAMES)), tower_units=4, **kwargs)
    _zero_residual(net)
    y = np.zeros((len(X), 30), np.float32)
    stats = Standardiser.fit(X, y, y)       # residual mean 0: a zero residual is 0 m
    paths = extension.EXTENSIONS["tmmoe-cv"].feature_indices(NAMES)
    model = scaled_predictor(net, stats, NAMES, kinematic_paths=paths)
    for m in (model, assert_round_trip(model, X, tmp_path)):     # and the same after a save and load
        out = m.predict(X, verbose=0)
        np.testing.assert_array_equal(out["lon"], extension.extrapolate(X, 2))
        np.testing.assert_array_equal(out["lat"], extension.extrapolate(X, 3))
        np.testing.assert_allclose(out["lon"], baselines.constant_velocity(X[:, -1, 2].astype(np.float64)),
                                   rtol=1e-6)
    assert model.get_config()["kinematic_paths"] == {"lon": 2, "lat": 3}
    # the paper's models keep the config they had
    assert "kinematic_paths" not in scaled_predictor(net, stats, NAMES).get_config()


def test_the_variant_without_the_lateral_path_leaves_the_lateral_output_to_the_network(tmp_path):
    X = _windows()
    net = build_lstm((30, len(NAMES)), tower_units=4)
    _zero_residual(net)
    y = np.zeros((len(X), 30), np.float32)
    paths = extension.EXTENSIONS["lstm-cv-lon"].feature_indices(NAMES)
    assert paths == {"lon": 2}
    out = scaled_predictor(net, Standardiser.fit(X, y, y), NAMES, kinematic_paths=paths).predict(X, verbose=0)
    np.testing.assert_array_equal(out["lon"], extension.extrapolate(X, 2))
    np.testing.assert_array_equal(out["lat"], np.zeros_like(out["lat"]))      # the zeroed network's own output


def test_the_extension_trains_on_the_residual_over_its_path(tmp_path):
    data = make_data_dir(tmp_path / "data", durations=(3,), n_vehicles=24, windows=3)
    paper = run.prepare(profiles.SMOKE, "tmmoe", 3, "random", 0, data)
    ext = run.prepare(profiles.EXTENSION_SMOKE, "tmmoe-cv", 3, "random", 0, data)
    np.testing.assert_array_equal(paper.fit.index, ext.fit.index)           # the same partition
    np.testing.assert_array_equal(paper.xy_fit[0], ext.xy_fit[0])           # the same inputs
    v = ext.fit.X[:, -1, list(ext.samples.feature_names).index("v_lon")]
    residual = ext.fit.y_lon - extension.extrapolate(ext.fit.X, list(ext.samples.feature_names).index("v_lon"))
    np.testing.assert_allclose(ext.norm.inverse_target("lon", ext.xy_fit[1]["lon"]), residual, atol=1e-4)
    assert np.abs(residual).mean() < np.abs(ext.fit.y_lon).mean() / 10 and v.mean() > 15
    variant = run.prepare(profiles.EXTENSION_SMOKE, "tmmoe-cv-lon", 3, "random", 0, data)
    np.testing.assert_array_equal(variant.xy_fit[1]["lat"], paper.xy_fit[1]["lat"])   # lat: the paper's targets
    np.testing.assert_array_equal(variant.xy_fit[1]["lon"], ext.xy_fit[1]["lon"])
    assert extension.network_of("tmmoe-cv") == "tmmoe" and extension.network_of("lstm") == "lstm"


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """One smoke tmmoe-cv run (3 s) with its files (it trains: the tests that use it are slow)."""
    return train_smoke_run(tmp_path_factory.mktemp("extension"), profiles.EXTENSION_SMOKE, "tmmoe-cv")


@pytest.mark.slow
def test_a_saved_extension_run_predicts_its_own_test_predictions(trained, tmp_path, capsys):
    model = replication.load_run(trained["result"]).model
    assert isinstance(model, ScaledPredictor) and model.kinematic_paths == {"lon": 2, "lat": 3}
    saved = trained["saved"]
    X = dataset.load_samples(trained["samples"]).X[saved["sample_index"]]
    out = model.predict(X, verbose=0)
    for task in ("lon", "lat"):
        np.testing.assert_allclose(out[task], saved[f"{task}_pred"], atol=TOL)
    # two epochs of a toy network: the path carries the prediction, so the error is about the path's
    lon_rmse = json.loads(trained["result"].read_text())["test"]["lon"]["rmse"]
    cv = extension.extrapolate(X, 2)
    assert lon_rmse < 1.1 * float(np.sqrt(np.mean((cv - saved["lon_true"]) ** 2)))
    # the path is added back on the validation part too (its metrics, in metres, are the path's as well)
    result = json.loads(trained["result"].read_text())
    assert result["validation"]["lon"]["rmse"] < 2 * lon_rmse and result["run"]["model"] == "tmmoe-cv"
    csv = tmp_path / "p.csv"
    assert cli.main(["predict", "--run", str(trained["result"]), "--samples", str(trained["samples"]),
                     "--out", str(csv)]) == 0
    capsys.readouterr()
    rows = pd.read_csv(csv).iloc[saved["sample_index"]]
    np.testing.assert_allclose(rows[[f"lon_{k / 10:.1f}" for k in range(1, 31)]], saved["lon_pred"], atol=TOL)
    np.testing.assert_allclose(rows[[f"lat_{k / 10:.1f}" for k in range(1, 31)]], saved["lat_pred"], atol=TOL)


# --------------------------------------------------------------- the trailing-fit baselines

@pytest.mark.parametrize("degree", [1, 2])
def test_a_trailing_fit_recovers_the_kinematics_of_a_polynomial_path(degree):
    tau = (np.arange(30) - 29) / 10.0
    v, a = np.array([25.0, -3.0]), np.array([1.5, 0.4]) if degree == 2 else np.zeros(2)
    positions = 100.0 + v[:, None] * tau + 0.5 * a[:, None] * tau ** 2
    for n in (3, 10, 30):
        np.testing.assert_allclose(baselines.trailing_fit(positions, n, degree),
                                   baselines.constant_acceleration(v, a), atol=1e-4)


def test_the_trailing_fit_lengths_are_chosen_on_the_fitting_part_and_noise_picks_a_longer_one():
    """On noisy positions a parabola through 3 points extrapolates the noise; the fitting part picks a
    longer window, and the fit beats the second difference of the same positions."""
    gen = np.random.default_rng(3)
    n, T = 400, 60
    tau = (np.arange(T) - (T - 1)) / 10.0
    v, a = gen.uniform(20, 30, n), gen.normal(0, 0.3, n)
    h = np.arange(1, 31) / 10.0

    def part(noise):
        x = v[:, None] * tau + 0.5 * a[:, None] * tau ** 2 + gen.normal(0, noise, (n, T))
        X = np.stack([x, np.zeros_like(x)], axis=-1).astype(np.float32)
        y = (v[:, None] * h + 0.5 * a[:, None] * h ** 2).astype(np.float32)
        return dataset.Samples(X=X, y_intent=np.zeros(n, np.int64), y_lon=y, y_lat=np.zeros_like(y),
                               recording=np.full(n, "r"), car_id=np.arange(n), t_end=np.zeros(n),
                               feature_names=np.array(["lon", "lat"]), feature_groups=np.array(["target"] * 2),
                               index=np.arange(n), path=None)

    fit, test = part(0.05), part(0.0)       # on noiseless test windows the shortest fit would be best
    pred, chosen = baselines.fit_baselines(fit, test)
    assert chosen["constant_acceleration_fit"]["lon"] >= 10
    test = part(0.05)
    pred, _ = baselines.fit_baselines(fit, test)
    rmse = lambda p: float(np.sqrt(np.mean((p - test.y_lon) ** 2)))  # noqa: E731
    second_difference = (test.X[:, -1, 0] - 2 * test.X[:, -2, 0] + test.X[:, -3, 0]) * 100.0
    first_difference = (test.X[:, -1, 0] - test.X[:, -2, 0]) * 10.0
    assert rmse(pred["constant_acceleration_fit_lon"]) < rmse(baselines.constant_acceleration(first_difference,
                                                                                             second_difference)) / 5


# --------------------------------------------------------------- the goal

def _goal(tmp_path, ext_lon):
    ext, paper = profiles.EXTENSION_SMOKE, profiles.SMOKE
    write_fake_runs(tmp_path / "ext", ext, lambda spec: (0.9, ext_lon, 0.2), lambda name, spec: 0.8)
    write_fake_runs(tmp_path / "paper", paper, lambda spec: (0.9, 1.0, 0.2), lambda name, spec: 0.8)
    frame, runs = goal.goal_frame(ext, tmp_path / "ext", paper, tmp_path / "paper")
    return frame, goal.goal_markdown(frame, ext, paper, [])


def test_the_goal_holds_where_lon_beats_ridge_and_lat_and_acc_are_no_worse(tmp_path):
    frame, md = _goal(tmp_path, ext_lon=0.5)
    cells = len(profiles.EXTENSION_SMOKE.cell_ids) * len(profiles.EXTENSION_SMOKE.models)
    assert len(frame) == cells * len(goal.CHECKS)
    lon = frame[(frame.task == "lon") & (frame.rival == "ridge")]
    assert (lon.verdict == "better").all() and lon["diff"].iloc[0] == pytest.approx(-0.3, abs=1e-4)
    assert set(frame[frame.task == "lon"].rival) == {"ridge", "tmmoe", "lstm"}
    assert f"The goal holds in {cells} of {cells}" in md


def test_the_goal_is_not_met_where_lon_is_behind_ridge(tmp_path):
    frame, md = _goal(tmp_path, ext_lon=0.9)
    assert (frame[(frame.task == "lon") & (frame.rival == "ridge")].verdict == "worse").all()
    assert "The goal holds in 0 of" in md and "not met" in md


def test_the_goal_names_the_paper_runs_it_lacks(tmp_path):
    write_fake_runs(tmp_path / "ext", profiles.EXTENSION_SMOKE, lambda spec: (0.9, 0.5, 0.2), lambda n, s: 0.8)
    with pytest.raises(InputError, match="missing") as err:
        goal.goal_frame(profiles.EXTENSION_SMOKE, tmp_path / "ext", profiles.SMOKE, tmp_path / "paper")
    assert "make table1 PROFILE=smoke" in err.value.format()


def test_a_partial_goal_decides_the_cells_that_are_done_and_names_the_runs_the_others_lack(tmp_path):
    ext, paper = profiles.EXTENSION_SMOKE, profiles.SMOKE
    write_fake_runs(tmp_path / "ext", ext, lambda spec: (0.9, 0.5, 0.2), lambda name, spec: 0.8)
    write_fake_runs(tmp_path / "paper", paper, lambda spec: (0.9, 1.0, 0.2), lambda name, spec: 0.8)
    (tmp_path / "paper" / "runs" / "tmmoe_6s_vehicle_f1.json").unlink()
    with pytest.raises(InputError, match="missing"):
        goal.goal_frame(ext, tmp_path / "ext", paper, tmp_path / "paper")
    out = goal.write_goal(ext, results_dir=tmp_path / "ext", paper_dir=tmp_path / "paper", allow_missing=True)
    frame, md = pd.read_csv(tmp_path / "ext" / "goal.csv"), out.read_text()
    waiting = frame[frame.verdict == goal.NOT_YET]
    assert set(zip(waiting.split, waiting.model)) == {("vehicle", "tmmoe-cv")} and waiting.a.isna().all()
    assert (waiting.missing == "tmmoe_6s_vehicle_f1").all()
    assert "| 6 s | vehicle | TMMOE-CV (extension) | - | - | - | - | not yet computed |" in md
    cells = len(ext.cell_ids) * len(ext.models)
    assert (f"The goal holds in {cells - 1} of {cells - 1} (D, split, model) cells computed. 1 cell is not yet "
            "computed; the runs they lack: tmmoe_6s_vehicle_f1 (`make extension`).") in md


def test_the_summary_shows_each_cell_holding_or_the_checks_it_misses_and_marks_the_cells_not_computed(tmp_path):
    ext, paper = profiles.EXTENSION_SMOKE, profiles.SMOKE
    write_fake_runs(tmp_path / "ext", ext, lambda spec: (0.9, 0.5 if spec.split == "random" else 0.9, 0.2),
                    lambda name, spec: 0.8)
    write_fake_runs(tmp_path / "paper", paper, lambda spec: (0.9, 1.0, 0.2), lambda name, spec: 0.8)
    (tmp_path / "paper" / "runs" / "lstm_6s_random_f1.json").unlink()
    out = goal.write_summary([(ext.name, tmp_path / "ext", tmp_path / "paper")], tmp_path / "summary.md")
    md = out.read_text()
    assert "| Inputs | D | Split | `tmmoe-cv` | `lstm-cv` |" in md
    assert "| paper's | 6 s | random | holds (lon vs ridge -0.3000) | - |" in md
    assert "| paper's | 6 s | vehicle | not met: lon vs ridge +0.1000 worse | not met: lon vs ridge +0.1000 worse |" in md
    assert "The goal holds in 1 of 3 cells computed (`tmmoe-cv` 1 of 2; `lstm-cv` 0 of 1); 1 not yet computed." in md
    assert md.splitlines()[2].startswith("Made from model runs of commit")
    with pytest.raises(InputError, match="has no paper runs") as err:
        goal.write_summary([("smoke", tmp_path / "ext", tmp_path / "paper")], tmp_path / "other.md")
    assert err.value.column == "--goal" and not (tmp_path / "other.md").exists()


def test_the_notebooks_read_an_extension_profiles_runs():
    from replication.tools import notebook

    nb = notebook.paths({"TMMOE_PROFILE": "extension-smoke", "RESULTS_DIR": "/abs/r"})
    assert nb.models == ("tmmoe-cv", "lstm-cv") and nb.run(nb.models[0]).name == "tmmoe-cv_6s_random_f0.json"
    assert notebook.paths({}).models == ("tmmoe", "lstm")


def test_the_extension_table1_labels_the_extension_and_shows_the_trailing_fits_beside_the_baselines(tmp_path):
    from replication.experiments import collect, tables

    ext = profiles.EXTENSION_SMOKE
    write_fake_runs(tmp_path, ext, lambda spec: (0.9, 0.5, 0.2), lambda name, spec: 0.8)
    frame = collect.table1_frame(ext, tmp_path)
    md = tables.table1_markdown(frame, ext)
    assert "with the extension models (not the paper's" in md.splitlines()[0]
    rows = [line.split("|")[1].strip() for line in md.splitlines() if line.startswith("| ") and "|" in line[2:]]
    named = [r for r in rows if r]
    assert named.index("TMMOE-CV (extension)") < named.index("Constant velocity") \
        < named.index("Constant velocity, trailing fit") < named.index("Constant acceleration") \
        < named.index("Constant acceleration, trailing fit")
    lon = frame[(frame.model == "tmmoe-cv") & (frame.task == "lon") & (frame.metric == "rmse")]
    assert (lon.vs_best_baseline == "better").all()
    claims = collect.claims_frame(ext, tmp_path)
    assert set(claims.claim) == {"TMMOE-CV vs LSTM-CV at 6 s"}


@pytest.mark.e2e
def test_make_extension_stores_the_model_runs_it_pairs_with_and_a_plain_table1_stores_none(tmp_path):
    import subprocess

    def dry(*goal):
        r = subprocess.run(["make", "-n", "--no-print-directory", *goal, f"DATA_DIR={tmp_path}",
                            f"STORE_ROOT={tmp_path / 'store'}"], cwd=replication.config.ROOT, capture_output=True,
                           text=True)
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
        return r.stdout

    (tmp_path / ".done").touch()
    plan = dry("extension-table", "PROFILE=extension-smoke")
    assert f"store restore --profile smoke --data-dir {tmp_path} --results-dir results/smoke " \
        f"--store-dir {tmp_path}/store/smoke" in plan
    assert "table1-stored PROFILE=smoke STORE_RUNS=1" in plan       # stored TMMOE runs carry no model
    assert "table1-stored PROFILE=extension-smoke" in plan

    def puts(run, *extra):
        out = dry(f"{tmp_path}/r/runs/{run}", f"RESULTS_DIR={tmp_path}/r", *extra)
        return [line.split("store put ")[1] for line in out.splitlines() if "store put " in line]

    assert puts("tmmoe_6s_random_f0.json", "PROFILE=smoke", "STORE_RUNS=1") \
        == [f"{tmp_path}/r/runs/tmmoe_6s_random_f0.json --profile smoke --store-dir {tmp_path}/store/smoke "
            f"--data-dir {tmp_path}"]
    assert puts("tmmoe_6s_random_f0.json", "PROFILE=smoke") == []                   # a plain make table1
    assert puts("baselines_6s_random_f0.json", "PROFILE=smoke", "STORE_RUNS=1") == []  # seconds to remake
    assert len(puts("tmmoe-cv_6s_random_f0.json", "PROFILE=extension-smoke")) == 1
