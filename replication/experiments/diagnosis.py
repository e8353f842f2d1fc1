"""Why ridge on the last step beats the deep models longitudinally (``make diagnosis``).

    tmmoe diagnose --profile fast --duration 6 --split vehicle   # results/diagnosis.{csv,md}

On the ``fast`` Table 1 ridge regression on the window's last step predicts
the longitudinal position better than TMMOE and the LSTM at every D, and at
0.5 s ahead its error is a fraction of theirs. A network that sees the last
step can represent ridge's linear map, so the gap is one of fitting, not of
information. The cheapest experiments that separate the explanations, each on
the same (D, split, fold) partition and test windows as the Table 1 runs, each
scored by the longitudinal RMSE with its bootstrap interval and the paired
difference to ridge on the last step:

* ``ridge_window``: ridge on the whole standardised window (does the history
  help a linear model?);
* ``mlp_last``: a two-layer MLP on the last step (does a non-linear map of
  the same inputs beat the linear one?);
* ``lstm_lon``: an LSTM trained on the longitudinal task alone with plain MSE
  (does the multi-task loss of eq. 16 cost the deep model its precision?);
* ``lstm_lon_all``: the same on all the training windows the protocol allows,
  not the profile's subset (is it the amount of data?);
* ``lstm_lon_residual``: the same network predicting the residual over
  constant velocity, ``y_lon - v t`` (does a linear path from the last step's
  velocity close the gap?);
* ``lstm_all_windows``: the paper's multi-task LSTM baseline (``tmmoe run``'s
  training, eq. 16 and all) on all the training windows;
* for reference, the Table 1 runs of TMMOE and the LSTM at this (D, split,
  fold) when they are in ``RESULTS_DIR/runs``.

The profile chooses the inputs: ``--profile fast-causal`` runs the same
experiments on causal inputs (``samples_{D}s_causal.npz``) beside that
profile's Table 1 runs, so the two reports give the effect of the look-ahead
on each. Not measured here: TMMOE on all windows (the ``claims`` profile
trains it, docs/claims.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import time
from pathlib import Path

import numpy as np
import pandas as pd

from replication import config, io, profiles, versions
from replication.errors import InputError
from replication.experiments import bootstrap, dataset, splits
from replication.experiments.metrics import rounded
from replication.experiments.normalise import Standardiser

EXPERIMENTS = ("ridge_last", "ridge_window", "mlp_last", "lstm_lon", "lstm_lon_all", "lstm_lon_residual",
               "lstm_all_windows")
LABEL = {"ridge_last": "Ridge, last step (Table 1's baseline)", "ridge_window": "Ridge, whole window",
         "mlp_last": "MLP (2 x 128, ReLU), last step", "lstm_lon": "LSTM, longitudinal task only, MSE",
         "lstm_lon_all": "LSTM, longitudinal only, MSE, all training windows",
         "lstm_lon_residual": "LSTM, longitudinal only, residual over constant velocity",
         "lstm_all_windows": "LSTM baseline (multi-task, eq. 16), all training windows",
         "tmmoe_run": "TMMOE (the Table 1 run)", "lstm_run": "LSTM baseline (the Table 1 run)"}
UNITS = 64          # the LSTM size of the paper's models (Experimental Details: 64 units per expert)
MLP_PATIENCE = 8    # epochs without improvement of the MLP's own 10 % validation split


def _seed(name: str, duration: int, split: str, fold: int) -> int:
    return config.derive_seed("diagnosis", name, int(duration), split, int(fold))


def _lstm_regressor(input_shape: tuple[int, int]):
    import keras

    window = keras.Input(input_shape, name="window")
    h = keras.layers.LSTM(UNITS, name="encoder_lstm")(window)        # Shape: (batch, units)
    h = keras.layers.Dense(UNITS, activation="relu", name="tower")(h)
    return keras.Model(window, keras.layers.Dense(config.HORIZON_STEPS, name="lon")(h))


def _fit_lstm(x_fit, y_fit, x_val, y_val, profile, seed: int):
    """A longitudinal-only LSTM regressor: Adam on plain MSE with the profile's rate schedule and epoch limit,
    early stopping on the validation MSE with the profile's patience (the best epoch's weights kept)."""
    import keras

    config.set_global_seed(seed)
    net = _lstm_regressor(x_fit.shape[1:])
    net.compile(optimizer=keras.optimizers.Adam(profile.learning_rate), loss="mse")
    callbacks = [keras.callbacks.LearningRateScheduler(lambda e, lr: profile.learning_rate_at(e))]
    if profile.patience is not None:
        callbacks.append(keras.callbacks.EarlyStopping(patience=profile.patience, min_delta=profile.min_delta,
                                                       restore_best_weights=True))
    net.fit(x_fit, y_fit, validation_data=(x_val, y_val), epochs=profile.epochs, batch_size=profile.batch_size,
            shuffle=True, verbose=0, callbacks=callbacks)
    return net


def _last_step(s, norm: Standardiser) -> np.ndarray:
    return norm.transform_x(s.X[:, -1:, :])[:, 0, :]


def _velocity(s) -> np.ndarray:
    names = list(s.feature_names)
    if "v_lon" not in names:
        raise InputError("the residual experiment needs the feature 'v_lon'", path=s.path, column="feature_names",
                         hint="regenerate the samples with `tmmoe data`")
    return s.X[:, -1, names.index("v_lon")].astype(np.float64)


def predictions(name: str, samples, part, all_part, profile, duration: int, split: str, fold: int,
                data_dir: Path, work_dir: Path) -> tuple[np.ndarray, int]:
    """(N_test, 30) longitudinal predictions (m) of one experiment and the number of windows it was fitted on."""
    from sklearn.linear_model import Ridge
    from sklearn.neural_network import MLPRegressor

    seed = _seed(name, duration, split, fold)
    use = all_part if name in ("lstm_lon_all", "lstm_all_windows") else part
    fit, val, test = (samples.take(p) for p in (use.fit, use.val, use.test))
    norm = Standardiser.fit(fit.X, fit.y_lon, fit.y_lat)
    h = np.arange(1, config.HORIZON_STEPS + 1) / config.STEP_HZ
    if name == "ridge_last":
        return Ridge(alpha=1.0).fit(_last_step(fit, norm), fit.y_lon).predict(_last_step(test, norm)), len(fit)
    if name == "ridge_window":
        # Shape: (N, T * F) -- the whole standardised window as one vector
        flat = lambda s: norm.transform_x(s.X).reshape(len(s), -1)  # noqa: E731
        return Ridge(alpha=1.0).fit(flat(fit), fit.y_lon).predict(flat(test)), len(fit)
    if name == "mlp_last":
        mlp = MLPRegressor(hidden_layer_sizes=(128, 128), early_stopping=True, random_state=seed % (2 ** 31),
                           max_iter=300, n_iter_no_change=MLP_PATIENCE)
        mlp.fit(_last_step(fit, norm), norm.transform_target("lon", fit.y_lon))
        return norm.inverse_target("lon", mlp.predict(_last_step(test, norm))), len(fit)
    if name in ("lstm_lon", "lstm_lon_all"):
        net = _fit_lstm(norm.transform_x(fit.X), norm.transform_target("lon", fit.y_lon), norm.transform_x(val.X),
                        norm.transform_target("lon", val.y_lon), profile, seed)
        return norm.inverse_target("lon", net.predict(norm.transform_x(test.X), verbose=0, batch_size=512)), len(fit)
    if name == "lstm_lon_residual":
        cv = lambda s: np.outer(_velocity(s), h)  # noqa: E731 -- constant velocity from the last step, (N, 30)
        res = Standardiser.fit(fit.X, fit.y_lon - cv(fit), fit.y_lat)
        net = _fit_lstm(norm.transform_x(fit.X), res.transform_target("lon", fit.y_lon - cv(fit)),
                        norm.transform_x(val.X), res.transform_target("lon", val.y_lon - cv(val)), profile, seed)
        out = res.inverse_target("lon", net.predict(norm.transform_x(test.X), verbose=0, batch_size=512))
        return out + cv(test), len(fit)
    if name == "lstm_all_windows":
        return _multitask_lstm(profile, duration, split, fold, data_dir, work_dir), len(fit)
    raise ValueError(f"unknown experiment {name!r}")


def _multitask_lstm(profile, duration: int, split: str, fold: int, data_dir: Path, work_dir: Path) -> np.ndarray:
    """The paper's LSTM baseline trained as ``tmmoe run`` trains it (eq. 16, the profile's schedule and early
    stopping), on all the training windows: the profile with the window selection off, registered for this
    process only."""
    from replication.experiments import run

    all_windows = dataclasses.replace(profile, name=f"{profile.name}-all-windows", window_stride=1, max_samples=None)
    out = work_dir / f"lstm_{duration}s_{split}_f{fold}.json"
    files = run.RunFiles.of(out)
    shutil.rmtree(files.partial, ignore_errors=True)    # a fresh training: no epoch log of an earlier one resumed
    run.train_and_evaluate(all_windows, "lstm", duration, split, fold, out=str(out), data_dir=str(data_dir))
    shutil.rmtree(files.partial, ignore_errors=True)    # as `tmmoe run` does once its run is written
    return io.load_npz(files.predictions, rebuild="`make diagnosis`")["lon_pred"]


def _row(name: str, test, pred: np.ndarray, reference: bootstrap.Predictions, n_fit: int, wall: float,
         resamples: int, label: tuple) -> dict:
    keys = splits.vehicle_keys(test.recording, test.car_id)
    p = bootstrap.Predictions(keys, test.y_lon, np.asarray(pred, np.float32))
    ci = bootstrap.interval([p], "rmse", resamples, ("diagnosis", *label))
    c = bootstrap.compare([p], [reference], "rmse", resamples, ("diagnosis", *label))
    err = np.asarray(pred, np.float64) - test.y_lon
    return {"experiment": name, "lon_rmse": rounded(ci["value"]), "lo": rounded(ci["lo"]), "hi": rounded(ci["hi"]),
            "rmse_05s": rounded(float(np.sqrt(np.mean(err[:, 4] ** 2)))),
            "rmse_3s": rounded(float(np.sqrt(np.mean(err[:, -1] ** 2)))),
            "vs_ridge_last": c["verdict"], "diff": rounded(c["diff"]), "diff_lo": rounded(c["lo"]),
            "diff_hi": rounded(c["hi"]), "n_fit": int(n_fit), "wall_s": round(wall, 1)}


def diagnose(data_dir: str | Path, results_dir: str | Path, profile: profiles.Profile, duration: int = 6,
             split: str = "vehicle", fold: int = 0, experiments: tuple[str, ...] = EXPERIMENTS) -> pd.DataFrame:
    """Every experiment of :data:`EXPERIMENTS` on one (D, split, fold); one row each (and the Table 1 runs')."""
    from replication.scheduling.plan import RunSpec

    samples, part = dataset.prepare(data_dir, duration, profile, split, fold)
    all_part = dataset.partition(samples, split, fold, profile.folds, profile.test_fraction, 1, None,
                                 seed_label=duration)
    test = samples.take(part.test)
    keys = splits.vehicle_keys(test.recording, test.car_id)
    work_dir = Path(results_dir) / "diagnosis" / "runs"
    work_dir.mkdir(parents=True, exist_ok=True)
    rows, reference = [], None
    for name in experiments:
        start = time.perf_counter()
        pred, n_fit = predictions(name, samples, part, all_part, profile, duration, split, fold, Path(data_dir),
                                  work_dir)
        wall = time.perf_counter() - start
        if reference is None:
            reference = bootstrap.Predictions(keys, test.y_lon, np.asarray(pred, np.float32))
        rows.append(_row(name, test, pred, reference, n_fit, wall, profile.bootstrap, (duration, split, fold)))
        print(f"diagnosis {name}: lon RMSE {rows[-1]['lon_rmse']:.4f} m [{wall:.1f} s]", flush=True)
    for model in ("tmmoe", "lstm"):
        spec = RunSpec("model", duration, split, fold, model=model)
        path = spec.files(results_dir).predictions
        if spec.path(results_dir).exists() and path.exists():
            a = io.load_npz(path, rebuild="`make table1`")
            if not np.array_equal(a["sample_index"], test.index):
                raise InputError("the Table 1 run's test windows are not this partition's", path=path,
                                 column="sample_index", hint="rerun `make table1` on the same data")
            rows.append(_row(f"{model}_run", test, a["lon_pred"], reference, 0, 0.0, profile.bootstrap,
                             (duration, split, fold)))
    return pd.DataFrame(rows)


def markdown(frame: pd.DataFrame, profile, duration: int, split: str, fold: int, notes: list[str]) -> str:
    lines = [f"# Diagnosis: the longitudinal gap to ridge (profile `{profile.name}`, D = {duration} s, "
             f"{split} split, fold {fold})", "", *notes, "",
             "Longitudinal RMSE (m) over the 3 s horizon on the Table 1 test windows, its 95 % bootstrap interval "
             f"over the test vehicles ({profile.bootstrap} resamples), the RMSE at 0.5 s and 3 s, and the paired "
             "difference to ridge on the last step (better / worse: the interval excludes 0). Fitted on: "
             "training windows used (the profile's subset, or all of them); wall time on this machine.", "",
             "| Experiment | Lon RMSE | at 0.5 s | at 3 s | vs ridge, last step | fitted on | wall (s) |",
             "|---|---|---|---|---|---|---|"]
    for r in frame.itertuples():
        vs = "--" if r.experiment == "ridge_last" else \
            f"{r.vs_ridge_last} ({r.diff:+.4f} [{r.diff_lo:+.4f}, {r.diff_hi:+.4f}])"
        fitted = "the run's" if r.experiment.endswith("_run") else f"{r.n_fit:,}"
        wall = "--" if r.experiment.endswith("_run") else f"{r.wall_s:.0f}"
        lines.append(f"| {LABEL[r.experiment]} | {r.lon_rmse:.4f} [{r.lo:.4f}, {r.hi:.4f}] | {r.rmse_05s:.4f} | "
                     f"{r.rmse_3s:.4f} | {vs} | {fitted} | {wall} |")
    inputs = ("Inputs: the paper's processing (centred smoothing, up to 0.43 s past the window end)."
              if profile.inputs == "paper" else
              "Inputs: causal (every input uses only frames up to the window end; the windows, labels and "
              "targets are the paper's): `make diagnosis PROFILE=fast` gives the same experiments on the paper's.")
    lines += ["", inputs, "", "Not measured: TMMOE on all windows.", ""]
    return "\n".join(lines)


def configure_parser(parser: argparse.ArgumentParser) -> None:
    profiles.add_argument(parser, what="the profile whose partition and training to use")
    parser.add_argument("--duration", type=int, default=6, help="input length D in s (default 6)")
    parser.add_argument("--split", default="vehicle", choices=profiles.SPLITS)
    parser.add_argument("--fold", type=int, default=0)
    parser.add_argument("--data-dir", default=None)
    parser.add_argument("--results-dir", default=None)
    parser.add_argument("--only", nargs="+", choices=EXPERIMENTS, default=None, help="run these experiments only")


def command(args: argparse.Namespace) -> int:
    """``tmmoe diagnose``: the parsed arguments handed to :func:`write_diagnosis`."""
    write_diagnosis(profiles.get_profile(args.profile), data_dir=args.data_dir, results_dir=args.results_dir,
                    duration=args.duration,
                    split=args.split, fold=args.fold, only=args.only)
    return 0


def write_diagnosis(profile: profiles.Profile = profiles.FAST, *, data_dir: str | Path | None = None,
                    results_dir: str | Path | None = None, duration: int = 6, split: str = "vehicle", fold: int = 0,
                    only=None) -> Path:
    """``diagnosis.{csv,md}`` in ``results_dir``: the experiments of :data:`EXPERIMENTS` (or ``only`` those; ridge on
    the last step always first, the reference) on one partition of ``profile``; returns the Markdown file.

    Args:
        profile: the profile whose partition and training to use. data_dir, results_dir: ``None``: the profile's.
        duration, split, fold: the partition (D in s; the README's: 6 s, vehicle split, fold 0).
    """
    from replication.experiments.provenance import PROVENANCE, commits_text

    data_dir = profiles.default_dir("data", profile) if data_dir is None else data_dir
    results_dir = profiles.default_dir("results", profile) if results_dir is None else results_dir
    experiments = tuple(only) if only else EXPERIMENTS
    if experiments[0] != "ridge_last":
        experiments = ("ridge_last",) + tuple(e for e in experiments if e != "ridge_last")
    frame = diagnose(data_dir, results_dir, profile, duration, split, fold, experiments)
    env = versions.environment()
    libs = ", ".join(f"{n} {v}" for n, v in (env.get("libraries") or {}).items())
    notes = [f"{PROVENANCE} experiments run at commit {commits_text([env])}; Python {env.get('python')}, {libs}."]
    out = Path(results_dir)
    io.write_csv(out / "diagnosis.csv", frame)
    io.write_text(out / "diagnosis.md", markdown(frame, profile, duration, split, fold, notes))
    print(f"wrote {out / 'diagnosis.csv'} and diagnosis.md")
    return out / "diagnosis.md"
