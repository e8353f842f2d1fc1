"""One (model, D, split, fold) run of the protocol (``tmmoe run``).

    tmmoe run --profile fast --model tmmoe --duration 6 --split random --fold 0 \
        --data-dir data --out results/runs/tmmoe_6s_random_f0.json

Steps (paper, EXPERIMENT AND RESULTS): load ``samples_{D}s.npz``; 8:2 split;
fold ``K`` of the k-fold cross-validation on the 80 % (fit on the other folds,
validate on fold ``K``); standardise with statistics of the fitting part only;
train with Adam and the uncertainty-weighted loss (eq. 16); "In each epoch,
the loss function is computed independently for the test set" (Fig. 10), so
the held-out test set is evaluated after every epoch as well; report metrics
on the test set.

Outputs, beside ``--out`` (``X.json``), each written atomically:

* ``X.json``: the result (test and validation metrics). Written last: a run
  whose result file exists is done and is skipped when rerun;
* ``X.history.json``: per-epoch training, validation (``val_``) and test
  (``test_``) losses per task, sigmas and accuracy;
* ``X.keras``: the trained prediction model with its scaling
  (:class:`replication.models.scaling.ScaledPredictor`: raw windows in,
  intention probabilities and metres out);
* ``X.predictions.npz``: test-set intention probabilities, lon/lat predictions
  and truths in metres, sample ids (Figs. 11 to 13), and the standardisation;
* ``X.timing.json``: wall times (kept out of the result file, so that result
  files of identical runs are byte-identical).

An interrupted run resumes from the Keras ``BackupAndRestore`` checkpoint
(written atomically, :mod:`.checkpoint`) and the epoch log in ``X.partial/``
(removed when the run finishes).
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from replication import config, datafiles, extension, io, profiles, serving, versions
from replication.datafiles import Samples
from replication.errors import InputError
from replication.experiments import dataset, metrics
from replication.experiments.normalise import Standardiser
from replication.experiments.stopping import history_from_entries
from replication.profiles import Profile
from replication.scheduling import checkpoint, lock, status, verify
from replication.scheduling.plan import RunFiles


def set_threads(tf, threads: int) -> None:
    """Fix TensorFlow's intra- and inter-op thread counts for this process.

    TensorFlow accepts this only before its runtime starts. A run started
    inside a process that already used TensorFlow (a notebook, the test suite)
    keeps the process's thread counts, which are then reported on stderr.
    """
    try:
        tf.config.threading.set_intra_op_parallelism_threads(threads)
        tf.config.threading.set_inter_op_parallelism_threads(threads)
    except RuntimeError:
        current = tf.config.threading.get_intra_op_parallelism_threads()
        if current != threads:
            print(f"note: TensorFlow already initialised with {current or 'default'} threads; "
                  f"the profile asks for {threads}", file=sys.stderr)


def run_seed(model: str, duration: int, split: str, fold: int, drop: str | None = None) -> int:
    """The run's global seed (weights initialisation, batch order)."""
    return config.derive_seed("run", model, int(duration), split, int(fold), drop or "all")


SIGMA_TOLERANCE = 0.25
"""How far from eq. 16's stationary point a task's sigma^2 may be at the reported epoch (share of it)."""


def sigma_check(entry: dict) -> dict:
    """Eq. 16's sigmas at one epoch against their stationary point (:func:`~replication.models.loss.stationary_sigma2`).

    Both from the epoch's training means: ``sigma_{task}`` (mean sigma over the epoch's updates) squared,
    against the stationary ``sigma^2`` of the epoch's mean task loss. Returns, per task, ``sigma2``,
    ``stationary`` and ``ratio``, and ``within_tolerance``: every ratio within
    :data:`SIGMA_TOLERANCE` of 1.
    """
    from replication.models.heads import TASKS
    from replication.models.loss import stationary_sigma2

    out: dict = {}
    for task in TASKS:
        sigma2 = float(entry[f"sigma_{task}"]) ** 2
        target = float(stationary_sigma2(task, float(entry[f"{task}_loss"])))
        out[task] = {"sigma2": metrics.rounded(sigma2), "stationary": metrics.rounded(target),
                     "ratio": metrics.rounded(sigma2 / target) if target > 0 else None}
    out["within_tolerance"] = all(out[t]["ratio"] is not None and abs(out[t]["ratio"] - 1) <= SIGMA_TOLERANCE
                                  for t in TASKS)
    return out


# --------------------------------------------------------------- the steps of one run


@dataclasses.dataclass(frozen=True)
class Prepared:
    """Step 1: the run's samples, its three parts and their standardised arrays.

    ``paths``: an extension model's kinematic path per part (``fit``, ``val``, ``test``) and task, in
    metres (its targets are the residuals over them); empty for the paper's models.
    """

    samples: Samples
    fit: Samples
    val: Samples
    test: Samples
    norm: Standardiser
    xy_fit: tuple
    xy_val: tuple
    xy_test: tuple
    paths: dict = dataclasses.field(default_factory=dict)


def prepare(profile: Profile, model: str, duration: int, split: str, fold: int, data_dir: str | Path,
            drop: str | None = None) -> Prepared:
    """Load and partition the samples (:func:`replication.experiments.dataset.prepare`), then standardise
    them with statistics of the fitting part only (an extension model's targets: the residuals over its path)."""
    if model not in profiles.ALL_MODELS:
        raise InputError(f"unknown model '{model}'", column="--model",
                         hint=f"use one of {', '.join(profiles.ALL_MODELS)}")
    if duration not in config.INPUT_LENGTHS_S:
        raise InputError(f"duration {duration} s is not one of {config.INPUT_LENGTHS_S}", column="--duration")
    samples, part = dataset.prepare(data_dir, duration, profile, split, fold, drop)
    fit, val, test = (samples.take(p) for p in (part.fit, part.val, part.test))
    ext = extension.EXTENSIONS.get(model)
    paths = {} if ext is None else {name: ext.extrapolations(s.X, samples.feature_names, samples.path)
                                    for name, s in (("fit", fit), ("val", val), ("test", test))}

    def target(name, s, task):
        y = s.y_lon if task == "lon" else s.y_lat
        return y - paths[name][task] if paths and task in paths[name] else y

    norm = Standardiser.fit(fit.X, target("fit", fit, "lon"), target("fit", fit, "lat"))

    def xy(name, s):
        return norm.transform_x(s.X), {"intent": s.y_intent,
                                       "lon": norm.transform_target("lon", target(name, s, "lon")),
                                       "lat": norm.transform_target("lat", target(name, s, "lat"))}

    return Prepared(samples, fit, val, test, norm, xy("fit", fit), xy("val", val), xy("test", test), paths)


def build(profile: Profile, model: str, example: np.ndarray):
    """Step 2: the network and its trainer (eq. 16's loss), built on ``example`` (one standardised
    window), with Adam's slots created. An extension model trains its base network (its residual)."""
    from replication import models

    input_shape = example.shape[1:]
    model = extension.network_of(model)
    if model == "tmmoe":
        net = models.build_tmmoe(input_shape, **dict(profile.tmmoe_kwargs))
    else:
        net = models.build_lstm(input_shape, **dict(profile.lstm_kwargs))
    trainer = models.make_trainer(net, learning_rate=profile.learning_rate,
                                  log_sigma_scale=profile.log_sigma_scale, **profile.loss_options())
    trainer(example)  # build it: BackupAndRestore restores into built models only
    # Adam's slots created here, eagerly, not while the first train step is traced
    # (same zeros, same values; saves seconds of tracing per run)
    trainer.optimizer.build(trainer.trainable_variables)
    return net, trainer


def fit(trainer, data: Prepared, profile: Profile, files: RunFiles, verbose: int = 0):
    """Step 3: train with the rate schedule, the epoch log and the checkpoint (resumed where one is),
    then restore the best epoch's weights. Returns ``(log, weights)``: the
    :class:`~replication.experiments.protocol_log.ProtocolLog` and which weights were kept."""
    import keras

    from replication.experiments.protocol_log import ProtocolLog

    name = files.result.stem
    files.partial.mkdir(parents=True, exist_ok=True)
    x_test, y_test = data.xy_test
    log = ProtocolLog(files.partial, x_test if profile.test_each_epoch else None, y_test,
                      profile.batch_size, profile.patience, profile.min_delta, name=name, epochs=profile.epochs)
    schedule = keras.callbacks.LearningRateScheduler(lambda epoch, lr: profile.learning_rate_at(epoch))
    backup = checkpoint.backup_and_restore(files.partial / "backup")
    (x_fit, y_fit), xy_val = data.xy_fit, data.xy_val
    print(f"run {name}: {len(data.fit)} fit, {len(data.val)} validation, {len(data.test)} test windows, "
          f"input {tuple(x_fit.shape[1:])}, up to {profile.epochs} epochs", flush=True)
    trainer.fit(x_fit, y_fit, validation_data=xy_val, epochs=profile.epochs, batch_size=profile.batch_size,
                shuffle=True, callbacks=[schedule, log, backup], verbose=verbose)
    best = log.best
    if profile.patience is not None and best is not None and log.best_path.exists():
        trainer.load_weights(log.best_path)
        return log, f"best validation task losses (epoch {best['epoch'] + 1})"
    return log, "last"


def evaluate(net, data: Prepared, batch_size: int) -> dict:
    """Step 4: the trained network's predictions and metrics on the test and the validation part.

    One graph for every batch size: each part ends in a partial batch of its own size, for which
    Keras' predict would trace the network again (seconds per run). The same batches through the
    same network: the same values, bit for bit. Returns ``{"test": (prob, lon, lat, metrics),
    "validation": (...)}``, lon and lat in metres.
    """
    forward = serving.compiled_call(net)
    norm = data.norm

    def predict(x, s, name):
        batches = [forward(np.asarray(x[i:i + batch_size], np.float32)) for i in range(0, len(x), batch_size)]
        p = {task: np.concatenate([b[task].numpy() for b in batches]) for task in batches[0]}
        lon, lat = norm.inverse_target("lon", p["lon"]), norm.inverse_target("lat", p["lat"])
        path = data.paths[name] if data.paths else {}
        if path:    # an extension model: its residual plus its kinematic path, as its saved model adds them
            lon, lat = (m + path[task] if task in path else m for task, m in (("lon", lon), ("lat", lat)))
        return np.asarray(p["intent"], np.float32), lon, lat, metrics.evaluate(
            y_intent=s.y_intent, prob=p["intent"], y_lon=s.y_lon, lon=lon, y_lat=s.y_lat, lat=lat)

    return {"test": predict(data.xy_test[0], data.test, "test"),
            "validation": predict(data.xy_val[0], data.val, "val")}


def write(files: RunFiles, net, data: Prepared, predicted: dict, log, data_dir: str | Path,
          model: str | None = None) -> None:
    """Step 5: the run's model (raw windows in, metres out), test predictions and history.

    The reported predictions come from the trained network on the standardised windows; the saved
    model gives the same within float tolerance (tests/test_predict.py).
    """
    from replication import models

    prob, lon, lat, _ = predicted["test"]
    val_prob = predicted["validation"][0]
    test, val = data.test, data.val
    events = datafiles.load_events(data_dir)
    lc_class, time_to_lce = datafiles.lane_change_timing(test, events)
    ext = extension.EXTENSIONS.get(model)
    paths = None if ext is None else ext.feature_indices(data.samples.feature_names, data.samples.path)
    with io.atomic_path(files.model) as tmp:
        models.scaled_predictor(net, data.norm, data.samples.feature_names, kinematic_paths=paths).save(tmp)
    io.write_npz(files.predictions, sample_index=test.index, recording=test.recording,
                 car_id=test.car_id, t_end=test.t_end, intent_true=test.y_intent, intent_prob=prob,
                 lon_true=test.y_lon, lon_pred=lon, lat_true=test.y_lat, lat_pred=lat,
                 lc_class=lc_class, time_to_lce=time_to_lce,
                 # the validation part's probabilities: the anticipation table's threshold (anticipation.py)
                 val_sample_index=val.index, val_recording=val.recording, val_car_id=val.car_id,
                 val_t_end=val.t_end, val_intent_true=val.y_intent, val_intent_prob=val_prob,
                 val_lc_class=datafiles.lane_change_timing(val, events)[0],
                 feature_names=data.samples.feature_names, **data.norm.as_arrays())
    io.write_json(files.history, history_from_entries(log.entries))


def result_of(profile: Profile, spec: dict, seed: int, data: Prepared, log, weights: str,
              predicted: dict) -> dict:
    """The result file's content (its ``files`` digests are added when it is written)."""
    best = log.best
    updates_per_epoch = -(-len(data.fit) // profile.batch_size)
    return {
        "run": {"kind": "model", **spec, "profile": profile.name, "seed": seed},
        "profile": profile.as_dict(),
        "data": {"file": Path(data.samples.path).name, "n_fit": len(data.fit), "n_val": len(data.val),
                 "n_test": len(data.test), "timesteps": int(data.xy_fit[0].shape[1]),
                 "features": list(data.samples.feature_names)},
        "training": {"epochs_run": len(log.entries), "weights": weights,
                     "best_epoch": None if best is None else best["epoch"] + 1,
                     "stopped": log.stopped,
                     "updates": len(log.entries) * updates_per_epoch,
                     "updates_to_best": None if best is None else (best["epoch"] + 1) * updates_per_epoch,
                     # eq. 16's sigmas at the reported epoch (the restored one, else the last)
                     "sigmas": sigma_check(best if weights != "last" else log.entries[-1])},
        "test": predicted["test"][3],
        "validation": predicted["validation"][3],
        "environment": versions.environment(),
    }


def train_and_evaluate(profile: Profile, model: str, duration: int, split: str, fold: int, *, out: str | Path,
                       data_dir: str | Path, drop: str | None = None, verbose: int = 0) -> tuple[dict, list[float]]:
    """Train one run and write its model, predictions and history: prepare, build, fit, evaluate, write.

    Args:
        profile: the protocol (:mod:`replication.profiles`).
        model: ``tmmoe`` or ``lstm``, or an extension model (``tmmoe-cv``, ``lstm-cv``).
        duration: D in s (3, 6 or 9). split: ``random`` or ``vehicle``.
        fold: the fold of the training part. drop: a feature group removed (Table 2), or ``None``.
        out: the result file ``X.json`` (not written here; its siblings are).
        data_dir: the folder of ``samples_{D}s.npz``. verbose: Keras' own progress output (0, 1, 2).

    Returns:
        ``(result, epoch_seconds)``: the result dict (not yet written) and the
        wall time of each epoch.
    """
    files = RunFiles.of(out)
    data = prepare(profile, model, duration, split, fold, data_dir, drop)

    import tensorflow as tf

    set_threads(tf, profile.threads)
    # an extension model starts from its base network's seed: the same initial weights and batches
    seed = config.set_global_seed(run_seed(extension.network_of(model), duration, split, fold, drop))
    net, trainer = build(profile, model, data.xy_fit[0][:1])
    log, weights = fit(trainer, data, profile, files, verbose)
    predicted = evaluate(net, data, profile.batch_size)
    write(files, net, data, predicted, log, data_dir, model)
    spec = {"name": files.result.stem, "model": model, "duration": duration, "split": split, "fold": fold,
            "drop": drop}
    return result_of(profile, spec, seed, data, log, weights, predicted), log.epoch_seconds


def configure_parser(parser: argparse.ArgumentParser) -> None:
    profiles.add_argument(parser)
    parser.add_argument("--model", required=True, choices=profiles.ALL_MODELS,
                        help="tmmoe or lstm (the paper's), tmmoe-cv or lstm-cv (the extension, docs/extension.md)")
    parser.add_argument("--duration", type=int, required=True, help="input length D in s (3, 6 or 9)")
    parser.add_argument("--split", required=True, choices=profiles.SPLITS)
    parser.add_argument("--fold", type=int, required=True)
    parser.add_argument("--drop", choices=profiles.DROPS, default=None,
                        help="remove one feature group (Table 2)")
    parser.add_argument("--data-dir", default=None, help="default: the profile's (DATA_DIR if set)")
    parser.add_argument("--out", required=True, help="result JSON to write (siblings get the other outputs)")
    parser.add_argument("--verbose", type=int, default=0, choices=(0, 1, 2),
                        help="Keras' own progress output besides the run's one line per epoch "
                             "(0: none, the default; 1: progress bar; 2: Keras' line per epoch)")
    lock.add_argument(parser)


def run_model(profile: Profile, model: str, duration: int, split: str, fold: int, *, out: str | Path,
              data_dir: str | Path, drop: str | None = None, verbose: int = 0, if_locked: str = "wait") -> int:
    """``tmmoe run`` as a call: train and write one run unless it is done, under the run's lock (no other
    process trains it meanwhile). Returns the command's exit code (:func:`replication.scheduling.lock.exit_code`).

    Args: those of :func:`train_and_evaluate`; ``if_locked``: ``wait`` for another holder of the run, or
    ``skip`` it. The callers resolve the default data folder (:func:`command`,
    :func:`replication.experiments.run_experiment`).
    """
    outcome = lock.run_unless_done(out, "run", lambda: train_and_write(profile, model, duration, split, fold, out=out,
                                                                       data_dir=data_dir, drop=drop, verbose=verbose),
                                   wait=if_locked == "wait")
    return lock.exit_code(outcome, if_locked)


def command(args: argparse.Namespace) -> int:
    """``tmmoe run``: the parsed arguments handed to :func:`run_model`, then one progress line of the profile."""
    profile = profiles.get_profile(args.profile)
    data_dir = args.data_dir or profiles.default_dir("data", profile)
    code = run_model(profile, args.model, args.duration, args.split, args.fold, out=args.out, data_dir=data_dir,
                     drop=args.drop, verbose=args.verbose, if_locked=args.if_locked)
    status.report(profile, args.out)
    return code


def train_and_write(profile: Profile, model: str, duration: int, split: str, fold: int, *, out: str | Path,
                    data_dir: str | Path, drop: str | None = None, verbose: int = 0) -> dict:
    """:func:`train_and_evaluate`, then the timing and the result file (written last); returns the result."""
    files = RunFiles.of(out)
    out = files.result
    start = time.perf_counter()
    result, epoch_seconds = train_and_evaluate(profile, model, duration, split, fold, out=out, data_dir=data_dir,
                                               drop=drop, verbose=verbose)
    wall = time.perf_counter() - start
    io.write_json(files.timing, {"wall_s": round(wall, 2), "epoch_s": [round(s, 2) for s in epoch_seconds]})
    result["files"] = verify.digests(out)       # checked by every reader (scheduling/verify.py)
    io.write_json(out, result)
    shutil.rmtree(files.partial, ignore_errors=True)
    t = result["test"]
    print(f"run {out.stem}: {result['training']['epochs_run']} epochs ({result['training']['stopped']}), "
          f"test acc {t['intent']['acc']:.4f}, "
          f"lon RMSE {t['lon']['rmse']:.3f} m, lat RMSE {t['lat']['rmse']:.3f} m [{wall:.1f} s]", flush=True)
    return result
