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
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from replication import config, datafiles, io, profiles, serving, versions
from replication.errors import InputError
from replication.experiments import dataset, metrics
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


def _rounded_logs(logs: dict) -> dict:
    return {k: metrics.rounded(v) for k, v in sorted(logs.items())}


VALIDATION_KEYS = ("val_intent_loss", "val_lon_loss", "val_lat_loss")
STOPPING_KEYS = ("val_lon_loss", "val_lat_loss")


def stopping_score(entry: dict) -> float | None:
    """Early-stopping criterion of an epoch: the two trajectory tasks' validation
    losses (MSE of the standardised lon and lat displacements), summed.

    Not eq. 16 itself: its ``log sigma`` terms keep falling while the sigmas
    adapt, long after the task losses have converged. Not the intention
    cross-entropy either: on this data it reaches its minimum after 3 or 4
    epochs and then rises while the validation accuracy stays where it is
    (the predicted probabilities grow more confident), long before the
    trajectory losses stop falling; a criterion that includes it stops
    training there (docs/deviations.md, docs/convergence.md). The intention
    metrics are reported for the weights this criterion keeps.
    """
    values = [entry.get(k) for k in STOPPING_KEYS]
    return None if any(v is None for v in values) else sum(values)


def best_entry(entries: list[dict], min_delta: float = 0.0) -> dict | None:
    """The epoch whose weights are kept: the last that improved the stopping score by more than ``min_delta``."""
    best = None
    for e in entries:
        score = stopping_score(e)
        if score is not None and (best is None or score < stopping_score(best) - min_delta):
            best = e
    return best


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


def make_protocol_log(state_dir: Path, x_test, y_test, batch_size: int, patience: int | None,
                      min_delta: float = 0.0, name: str | None = None, epochs: int | None = None):
    """A Keras callback: per-epoch test evaluation, epoch log, early stopping.

    Everything it needs to resume lives in ``state_dir`` (``log.json``,
    ``best.weights.h5``), so early stopping continues correctly after an
    interruption. Paper, Fig. 10: "In each epoch, the loss function is
    computed independently for the test set" (``x_test`` ``None``: not
    per epoch, for profiles that evaluate the test set once at the end).
    Training stops after
    ``patience`` epochs without a decrease of :func:`stopping_score` by more
    than ``min_delta`` (``stopped_on_plateau`` is then set). With ``name``,
    every epoch prints one line that names the run (epoch k of ``epochs``,
    the validation task losses, the best epoch so far, the rate, the epoch's
    wall time), so that the interleaved output of parallel runs stays readable.
    """
    import keras

    class ProtocolLog(keras.callbacks.Callback):
        def __init__(self):
            super().__init__()
            self.log_path = state_dir / "log.json"
            self.best_path = state_dir / "best.weights.h5"
            self.entries: list[dict] = []
            self.epoch_seconds: list[float] = []
            self.stopped_on_plateau = False
            self._started = None

        def on_train_begin(self, logs=None):
            if self.log_path.exists():
                log = io.read_json(self.log_path, rebuild="the same `tmmoe run` after deleting "
                                   f"{state_dir} (the run then starts over)")
                if not isinstance(log, dict) or not isinstance(log.get("entries"), list):
                    raise InputError("is not a training log (no list of entries)", path=self.log_path,
                                     hint=f"delete {state_dir} and rerun; the run then starts over")
                self.entries = log["entries"]

        def on_epoch_begin(self, epoch, logs=None):
            # BackupAndRestore resumes at ``epoch``; forget anything logged after it.
            self.entries = [e for e in self.entries if e["epoch"] < epoch]
            self._started = time.perf_counter()

        @property
        def best(self) -> dict | None:
            return best_entry(self.entries, min_delta)

        def on_epoch_end(self, epoch, logs=None):
            logs = logs if logs is not None else {}
            test = ({} if x_test is None else
                    self.model.evaluate(x_test, y_test, batch_size=batch_size, verbose=0, return_dict=True))
            entry = {"epoch": epoch, "learning_rate": metrics.rounded(float(self.model.optimizer.learning_rate)),
                     **_rounded_logs(logs), **_rounded_logs({f"test_{k}": v for k, v in test.items()})}
            self.entries.append(entry)
            best = self.best
            if best is not None and best["epoch"] == epoch and patience is not None:
                with io.atomic_path(self.best_path, suffix=".weights.h5") as tmp:
                    self.model.save_weights(tmp)
            io.write_json(self.log_path, {"entries": self.entries})
            self.epoch_seconds.append(time.perf_counter() - self._started)
            if name is not None:
                print(epoch_line(name, entry, best, epochs, self.epoch_seconds[-1]), flush=True)
            if patience is not None and best is not None and epoch - best["epoch"] >= patience:
                self.model.stop_training = True
                self.stopped_on_plateau = True
            logs.update({f"test_{k}": v for k, v in test.items()})

    return ProtocolLog()


def epoch_line(name: str, entry: dict, best: dict | None, epochs: int | None, seconds: float) -> str:
    """One progress line of an epoch, naming its run."""
    score = stopping_score(entry)
    losses = " ".join(f"{k[4:-5]} {entry[k]:.4f}" for k in VALIDATION_KEYS if entry.get(k) is not None)
    total = f"/{epochs}" if epochs else ""
    best_text = "" if best is None else f", best epoch {best['epoch'] + 1}"
    score_text = "" if score is None else f" (score {score:.4f}{best_text})"
    return (f"run {name}: epoch {entry['epoch'] + 1}{total}, validation {losses}{score_text}, "
            f"lr {entry['learning_rate']:.3g}, {seconds:.1f} s")


def stop_reason(on_plateau: bool, epochs_run: int, profile) -> str:
    """Why training ended: ``plateau`` (early stopping), ``cap`` (the epoch limit
    with early stopping on) or ``fixed`` (all epochs, as the paper trains)."""
    if on_plateau:
        return "plateau"
    return "fixed" if profile.patience is None else "cap"


def history_from_entries(entries: list[dict]) -> dict:
    """Epoch log -> ``{"epoch": [...], key: [...]}`` (one list per metric)."""
    keys = sorted({k for e in entries for k in e})
    return {k: [e.get(k) for e in entries] for k in keys}


def train_and_evaluate(profile: str, model: str, duration: int, split: str, fold: int, *, out: str | Path,
                       data_dir: str | Path, drop: str | None = None, verbose: int = 0) -> tuple[dict, list[float]]:
    """Train one run and write its model, predictions and history.

    Args:
        profile: the profile's name (:mod:`.profiles`).
        model: ``tmmoe`` or ``lstm``. duration: D in s (3, 6 or 9). split: ``random`` or ``vehicle``.
        fold: the fold of the training part. drop: a feature group removed (Table 2), or ``None``.
        out: the result file ``X.json`` (not written here; its siblings are).
        data_dir: the folder of ``samples_{D}s.npz``. verbose: Keras' own progress output (0, 1, 2).

    Returns:
        ``(result, epoch_seconds)``: the result dict (not yet written) and the
        wall time of each epoch.
    """
    profile = profiles.get_profile(profile)
    if model not in profiles.MODELS:
        raise InputError(f"unknown model '{model}'", column="--model", hint="use tmmoe or lstm")
    if duration not in config.INPUT_LENGTHS_S:
        raise InputError(f"duration {duration} s is not one of {config.INPUT_LENGTHS_S}", column="--duration")
    files = RunFiles.of(out)
    name = files.result.stem
    samples, part = dataset.prepare(data_dir, duration, profile, split, fold, drop)

    import tensorflow as tf

    set_threads(tf, profile.threads)
    seed = config.set_global_seed(run_seed(model, duration, split, fold, drop))

    import keras

    from replication import models
    from replication.experiments.normalise import Standardiser

    fit, val, test = (samples.take(p) for p in (part.fit, part.val, part.test))
    norm = Standardiser.fit(fit.X, fit.y_lon, fit.y_lat)

    def xy(s):
        return norm.transform_x(s.X), {"intent": s.y_intent, "lon": norm.transform_target("lon", s.y_lon),
                                       "lat": norm.transform_target("lat", s.y_lat)}

    x_fit, y_fit = xy(fit)
    x_val, y_val = xy(val)
    x_test, y_test = xy(test)

    input_shape = x_fit.shape[1:]
    updates_per_epoch = -(-len(fit) // profile.batch_size)
    if model == "tmmoe":
        net = models.build_tmmoe(input_shape, **dict(profile.tmmoe_kwargs))
    else:
        net = models.build_lstm(input_shape, **dict(profile.lstm_kwargs))
    trainer = models.make_trainer(net, learning_rate=profile.learning_rate,
                                  log_sigma_scale=profile.log_sigma_scale)
    trainer(x_fit[:1])  # build it: BackupAndRestore restores into built models only
    # Adam's slots created here, eagerly, not while the first train step is traced
    # (same zeros, same values; saves seconds of tracing per run)
    trainer.optimizer.build(trainer.trainable_variables)

    state_dir = files.partial
    state_dir.mkdir(parents=True, exist_ok=True)
    log = make_protocol_log(state_dir, x_test if profile.test_each_epoch else None, y_test,
                            profile.batch_size, profile.patience, profile.min_delta, name=name,
                            epochs=profile.epochs)
    schedule = keras.callbacks.LearningRateScheduler(lambda epoch, lr: profile.learning_rate_at(epoch))
    backup = checkpoint.backup_and_restore(state_dir / "backup")
    print(f"run {name}: {len(fit)} fit, {len(val)} validation, {len(test)} test windows, "
          f"input {tuple(input_shape)}, up to {profile.epochs} epochs", flush=True)
    trainer.fit(x_fit, y_fit, validation_data=(x_val, y_val), epochs=profile.epochs,
                batch_size=profile.batch_size, shuffle=True, callbacks=[schedule, log, backup],
                verbose=verbose)

    best = log.best
    weights = "last"
    if profile.patience is not None and best is not None and log.best_path.exists():
        trainer.load_weights(log.best_path)
        weights = f"best validation task losses (epoch {best['epoch'] + 1})"

    # The saved model: raw windows in, metres out (the statistics are part of it).
    # The reported predictions come from the trained network on the standardised
    # windows it was evaluated on during training; the saved model gives the same
    # within float tolerance (tests/test_predict.py).
    scaled = models.scaled_predictor(net, norm, samples.feature_names)

    # One graph for every batch size: the test and the validation set each end in a partial
    # batch of its own size, for which Keras' predict would trace the network again (seconds per
    # run). The same batches through the same network: the same values, bit for bit.
    forward = serving.compiled_call(net)

    def predict(x, s):
        batches = [forward(np.asarray(x[i:i + profile.batch_size], np.float32))
                   for i in range(0, len(x), profile.batch_size)]
        p = {task: np.concatenate([b[task].numpy() for b in batches]) for task in batches[0]}
        lon, lat = norm.inverse_target("lon", p["lon"]), norm.inverse_target("lat", p["lat"])
        return np.asarray(p["intent"], np.float32), lon, lat, metrics.evaluate(
            y_intent=s.y_intent, prob=p["intent"], y_lon=s.y_lon, lon=lon, y_lat=s.y_lat, lat=lat)

    prob, lon, lat, test_metrics = predict(x_test, test)
    val_prob, *_, val_metrics = predict(x_val, val)
    events = datafiles.load_events(data_dir)
    lc_class, time_to_lce = datafiles.lane_change_timing(test, events)

    with io.atomic_path(files.model) as tmp:
        scaled.save(tmp)
    io.write_npz(files.predictions, sample_index=test.index, recording=test.recording,
                 car_id=test.car_id, t_end=test.t_end, intent_true=test.y_intent, intent_prob=prob,
                 lon_true=test.y_lon, lon_pred=lon, lat_true=test.y_lat, lat_pred=lat,
                 lc_class=lc_class, time_to_lce=time_to_lce,
                 # the validation part's probabilities: the anticipation table's threshold (anticipation.py)
                 val_sample_index=val.index, val_recording=val.recording, val_car_id=val.car_id,
                 val_t_end=val.t_end, val_intent_true=val.y_intent, val_intent_prob=val_prob,
                 val_lc_class=datafiles.lane_change_timing(val, events)[0],
                 feature_names=samples.feature_names, **norm.as_arrays())
    io.write_json(files.history, history_from_entries(log.entries))
    result = {
        "run": {"kind": "model", "name": name, "model": model, "duration": duration,
                "split": split, "fold": fold, "drop": drop, "profile": profile.name,
                "seed": seed},
        "profile": profile.as_dict(),
        "data": {"file": Path(samples.path).name, "n_fit": len(fit), "n_val": len(val), "n_test": len(test),
                 "timesteps": int(input_shape[0]), "features": list(samples.feature_names)},
        "training": {"epochs_run": len(log.entries), "weights": weights,
                     "best_epoch": None if best is None else best["epoch"] + 1,
                     "stopped": stop_reason(log.stopped_on_plateau, len(log.entries), profile),
                     "updates": len(log.entries) * updates_per_epoch,
                     "updates_to_best": None if best is None else (best["epoch"] + 1) * updates_per_epoch,
                     # eq. 16's sigmas at the reported epoch (the restored one, else the last)
                     "sigmas": sigma_check(best if weights != "last" else log.entries[-1])},
        "test": test_metrics,
        "validation": val_metrics,
        "environment": versions.environment(),
    }
    return result, log.epoch_seconds


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--profile", default="fast", help="smoke, fast or paper (default fast)")
    parser.add_argument("--model", required=True, choices=profiles.MODELS)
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


def run_model(profile: str, model: str, duration: int, split: str, fold: int, *, out: str | Path,
              data_dir: str | Path | None = None, drop: str | None = None, verbose: int = 0,
              if_locked: str = "wait") -> int:
    """``tmmoe run`` as a call: train and write one run unless it is done, under the run's lock (no other
    process trains it meanwhile), then one progress line. Returns the command's exit code
    (:func:`replication.scheduling.lock.exit_code`).

    Args: those of :func:`train_and_evaluate`; ``data_dir`` ``None`` is the profile's data folder;
    ``if_locked``: ``wait`` for another holder of the run, or ``skip`` it.
    """
    profiles.get_profile(profile)
    data_dir = profiles.default_dir("data", profile) if data_dir is None else data_dir
    return status.run_unless_done_and_report(
        profile, out, "run", lambda: train_and_write(profile, model, duration, split, fold, out=out, data_dir=data_dir,
                                                     drop=drop, verbose=verbose), if_locked=if_locked)


def command(args: argparse.Namespace) -> int:
    """``tmmoe run``: the parsed arguments handed to :func:`run_model`."""
    return run_model(args.profile, args.model, args.duration, args.split, args.fold, out=args.out,
                     data_dir=args.data_dir, drop=args.drop, verbose=args.verbose, if_locked=args.if_locked)


def train_and_write(profile: str, model: str, duration: int, split: str, fold: int, *, out: str | Path,
                    data_dir: str | Path, drop: str | None = None, verbose: int = 0) -> dict:
    """:func:`train_and_evaluate`, then the timing and the result file (written last); returns the result."""
    files = RunFiles.of(out)
    out = files.result
    start = time.perf_counter()
    result, epoch_seconds = train_and_evaluate(profile, model, duration, split, fold, out=out, data_dir=data_dir,
                                               drop=drop, verbose=verbose)
    wall = time.perf_counter() - start
    io.write_json(files.timing, {"wall_s": round(wall, 2),
                                                   "epoch_s": [round(s, 2) for s in epoch_seconds]})
    result["files"] = verify.digests(out)       # checked by every reader (scheduling/verify.py)
    io.write_json(out, result)
    shutil.rmtree(files.partial, ignore_errors=True)
    t = result["test"]
    print(f"run {out.stem}: {result['training']['epochs_run']} epochs ({result['training']['stopped']}), "
          f"test acc {t['intent']['acc']:.4f}, "
          f"lon RMSE {t['lon']['rmse']:.3f} m, lat RMSE {t['lat']['rmse']:.3f} m [{wall:.1f} s]", flush=True)
    return result
