"""Non-deep baselines a reader expects beside Table 1 (``tmmoe baselines``).

Trajectory (longitudinal and lateral position over the 3 s horizon):

* ``constant_velocity``: ``s(t) = v t`` from the target's velocity at the
  window end;
* ``constant_acceleration``: ``s(t) = v t + a t^2 / 2``;
* ``ridge``: ridge regression of the 30 future positions on the window's
  last-step features (standardised on the fitting part);
* ``kalman_cv``, ``kalman_ca``: a Kalman filter run forward over the
  window's positions, per axis (constant velocity / constant acceleration,
  :mod:`.kalman`), its process and measurement noise fitted on the fitting
  part by maximum likelihood, the filtered state extrapolated;
* ``idm`` (longitudinal only): the Intelligent Driver Model (:mod:`.idm`)
  behind the window's leader in the own lane (its gap and speed at the window
  end, extrapolated at constant speed; free road without one), its
  parameters fitted on the fitting part.

Every trajectory baseline sees only the window; the window's features are
those the deep models see (the paper's offline smoothing, so their last
steps carry its look-ahead; docs/deviations.md).

Profiles with ``trailing_fits`` (the extension's, docs/extension.md) add two
trajectory baselines whose kinematics come from a trailing least-squares fit
of the window's own positions instead of the velocity and acceleration
features (on causal inputs those are one- and two-step backward differences,
and the second difference of 10 Hz positions is noise-dominated):

* ``constant_velocity_fit``: a line through the last ``n`` positions, its
  slope extrapolated from the last observed position;
* ``constant_acceleration_fit``: a parabola through the last ``n``
  positions, its velocity and acceleration at the last step extrapolated.

``n`` is chosen per task on the fitting part (:data:`FIT_LENGTHS`), never on
the test windows.

Intention:

* ``majority``: the most frequent class of the fitting part, always;
* ``logistic_regression``: multinomial logistic regression on the window's
  last-step features.

Beside the result file ``X.json``, ``X.predictions.npz`` holds every
baseline's test-set predictions (for the bootstrap intervals of the tables)
and the logistic regression's probabilities on the validation part
(``val_*``, for the threshold of the anticipation table,
:mod:`.anticipation`) and ``X.timing.json`` its wall time (for the ETA of
``tmmoe status``). The run's lock (:mod:`.lock`) is held meanwhile.

The learned baselines fit on the same fitting part as the deep models' fold
and are evaluated on the same test set (same :func:`dataset.prepare`), so the
rows are comparable fold by fold.

Every fit runs on :data:`BLAS_THREADS` BLAS/OpenMP threads, whatever the
machine, its load or the engine that runs it (``make``, ``tmmoe runs --engine
ray``): a matrix product summed by another number of threads is summed in
another order, and the ridge fit's last bits move with it. So a baselines run
gives the same bytes everywhere (tests/test_baselines.py).

    tmmoe baselines --profile fast --duration 6 --split vehicle --fold 0 \
        --data-dir data --out results/runs/baselines_6s_vehicle_f0.json
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from replication import config, datafiles, io, profiles, versions
from replication.errors import InputError
from replication.profiles import Profile
from replication.experiments import dataset, metrics
from replication.scheduling import lock, status, verify
from replication.experiments.normalise import Standardiser
from replication.scheduling.plan import RunFiles

TRAJECTORY_BASELINES = ("constant_velocity", "constant_acceleration", "ridge", "kalman_cv", "kalman_ca")
FIT_BASELINES = {"constant_velocity_fit": 1, "constant_acceleration_fit": 2}
"""The trailing-fit baselines (profiles with ``trailing_fits``) and their polynomial degree."""
FIT_LENGTHS = (3, 5, 10, 15, 20, 30)
"""Trailing window lengths (10 Hz steps, 0.3 ... 3 s) a fit may use; the fitting part picks one per task."""
LONGITUDINAL_BASELINES = ("idm",)
INTENT_BASELINES = ("majority", "logistic_regression")
BLAS_THREADS = 1
"""BLAS and OpenMP threads of every baseline fit (threadpoolctl, scikit-learn's own dependency)."""

# The target vehicle's kinematics at the window end, in the frame of y_lon and
# y_lat (road frame: longitudinal along the carriageway, lateral across it).
# Names of replication.processing.features (group "target").
KINEMATIC_FEATURES = {"vx": "v_lon", "vy": "v_lat", "ax": "a_lon", "ay": "a_lat"}
POSITION_FEATURES = {"lon": "lon", "lat": "lat"}
LEADER_FEATURES = {"present": "own_front_present", "dlon": "own_front_dlon", "dv": "own_front_dv_lon"}
KALMAN_ORDERS = {"kalman_cv": 1, "kalman_ca": 2}


def horizon_times() -> np.ndarray:
    """(30,) prediction times 0.1 ... 3.0 s after the window end."""
    return np.arange(1, config.HORIZON_STEPS + 1) / config.STEP_HZ


def target_kinematics(samples: dataset.Samples) -> dict[str, np.ndarray]:
    """Velocity and acceleration of the target at the window end, (N,) each."""
    names = list(samples.feature_names)
    missing = [f for f in KINEMATIC_FEATURES.values() if f not in names]
    if missing:
        raise InputError(f"the kinematic baselines need the features {missing}",
                         path=samples.path, column="feature_names",
                         hint="regenerate the samples with `tmmoe data`")
    return {k: samples.X[:, -1, names.index(f)].astype(np.float64) for k, f in KINEMATIC_FEATURES.items()}


def _columns(samples: dataset.Samples, wanted: dict[str, str], why: str) -> dict[str, int]:
    names = list(samples.feature_names)
    missing = [f for f in wanted.values() if f not in names]
    if missing:
        raise InputError(f"the {why} needs the features {missing}", path=samples.path, column="feature_names",
                         hint="regenerate the samples with `tmmoe data`")
    return {k: names.index(f) for k, f in wanted.items()}


def kalman_predictions(fit: dataset.Samples, test: dataset.Samples) -> dict[str, np.ndarray]:
    """``kalman_cv_{lon,lat}``, ``kalman_ca_{lon,lat}`` (N, 30) m: per axis and order, the noise fitted
    on the fitting windows' positions, then every test window filtered and extrapolated."""
    from replication.experiments import kalman

    cols = _columns(fit, POSITION_FEATURES, "Kalman filter")
    out = {}
    for name, order in KALMAN_ORDERS.items():
        for task, c in cols.items():
            # Shape: (N, T) -- one axis of the window's positions
            q, r = kalman.fit_noise(fit.X[:, :, c].astype(np.float64), order)
            out[f"{name}_{task}"] = kalman.predict(test.X[:, :, c].astype(np.float64), q, r, order)
    return out


def idm_predictions(fit: dataset.Samples, test: dataset.Samples) -> dict[str, np.ndarray]:
    """``idm_lon`` (N, 30) m: IDM parameters fitted on the fitting windows, simulated on the test windows."""
    from replication.experiments import idm

    def inputs(s):
        kin, lead = target_kinematics(s), _columns(s, LEADER_FEATURES, "IDM")
        last = s.X[:, -1, :].astype(np.float64)
        present = last[:, lead["present"]] > 0.5
        return kin["vx"], last[:, lead["dlon"]], kin["vx"] + last[:, lead["dv"]], present

    params = idm.fit(*inputs(fit), fit.y_lon.astype(np.float64))
    return {"idm_lon": idm.simulate(*inputs(test), params)}


def constant_velocity(v: np.ndarray) -> np.ndarray:
    """(N,) velocity -> (N, 30) displacement ``v t``."""
    return np.outer(v, horizon_times()).astype(np.float32)


def constant_acceleration(v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """(N,) velocity and acceleration -> (N, 30) displacement ``v t + a t^2 / 2``."""
    t = horizon_times()
    return (np.outer(v, t) + 0.5 * np.outer(a, t ** 2)).astype(np.float32)


def trailing_fit_weights(n: int, degree: int) -> np.ndarray:
    """(degree, n): the least-squares velocity (row 0) and acceleration (row 1, degree 2) at the last of
    ``n`` positions 0.1 s apart, as weights of those positions (oldest first)."""
    tau = (np.arange(n) - (n - 1)) / config.STEP_HZ          # the last position at tau = 0
    vander = np.vander(tau, degree + 1, increasing=True)    # columns 1, tau, tau^2
    coef = np.linalg.pinv(vander)                           # Shape: (degree + 1, n)
    return coef[1:] * np.array([1.0, 2.0])[:degree, None]   # d/dtau and d^2/dtau^2 at tau = 0


def trailing_fit(positions: np.ndarray, n: int, degree: int) -> np.ndarray:
    """(N, T) positions -> (N, 30) displacement from the last one, from the fit of its last ``n``."""
    w = trailing_fit_weights(n, degree)
    kin = positions[:, -n:].astype(np.float64) @ w.T        # Shape: (N, degree): v (and a) at the last step
    v, a = kin[:, 0], (kin[:, 1] if degree > 1 else np.zeros(len(kin)))
    return constant_acceleration(v, a)


def fit_baselines(fit: dataset.Samples, test: dataset.Samples) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
    """The trailing-fit baselines: ``{<name>_lon, <name>_lat}`` (N, 30) m on ``test``, and per baseline
    the trailing length each task uses (``{"lon": n, "lat": n}``), chosen by RMSE on ``fit``."""
    cols = _columns(fit, POSITION_FEATURES, "trailing-fit baselines")
    lengths = [n for n in FIT_LENGTHS if n <= fit.X.shape[1]]
    out, chosen = {}, {}
    for name, degree in FIT_BASELINES.items():
        chosen[name] = {}
        for task, c in cols.items():
            truth = fit.y_lon if task == "lon" else fit.y_lat
            ok = [n for n in lengths if n > degree]
            rmse = [float(np.sqrt(np.mean((trailing_fit(fit.X[:, :, c], n, degree) - truth) ** 2))) for n in ok]
            n = ok[int(np.argmin(rmse))]
            chosen[name][task] = n
            out[f"{name}_{task}"] = trailing_fit(test.X[:, :, c], n, degree)
    return out, chosen


def last_step(samples: dataset.Samples, norm: Standardiser) -> np.ndarray:
    """(N, F) standardised features at the window's last step."""
    return norm.transform_x(samples.X[:, -1:, :])[:, 0, :]


def predict_baselines(samples: dataset.Samples, part: dataset.Partition,
                      trailing_fits: bool = False) -> dict[str, np.ndarray]:
    """Fit the learned baselines on ``part.fit``; predictions of all on ``part.test``
    (with ``trailing_fits``, the :data:`FIT_BASELINES` too, and ``fit_lengths``: their chosen lengths).

    Returns:
        ``{"<baseline>_lon", "<baseline>_lat"}`` (N, 30) metres for the
        trajectory baselines (``idm_lon`` only for the IDM),
        ``{"<baseline>_prob"}`` (N, 3) for the intention baselines,
        N = ``len(part.test)``, and ``val_logistic_regression_prob`` (M, 3)
        on the M windows of ``part.val``.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=BLAS_THREADS):
        return _predict_baselines(samples, part, trailing_fits)


def _predict_baselines(samples: dataset.Samples, part: dataset.Partition, trailing_fits: bool) -> dict:
    from sklearn.linear_model import LogisticRegression, Ridge

    fit, test, val = samples.take(part.fit), samples.take(part.test), samples.take(part.val)
    norm = Standardiser.fit(fit.X, fit.y_lon, fit.y_lat)
    kin = target_kinematics(test)
    out = {"constant_velocity_lon": constant_velocity(kin["vx"]), "constant_velocity_lat": constant_velocity(kin["vy"]),
           "constant_acceleration_lon": constant_acceleration(kin["vx"], kin["ax"]),
           "constant_acceleration_lat": constant_acceleration(kin["vy"], kin["ay"])}
    x_fit, x_test = last_step(fit, norm), last_step(test, norm)
    targets = np.concatenate([fit.y_lon, fit.y_lat], axis=1)
    pred = Ridge(alpha=1.0).fit(x_fit, targets).predict(x_test).astype(np.float32)
    h = config.HORIZON_STEPS
    out["ridge_lon"], out["ridge_lat"] = pred[:, :h], pred[:, h:]
    out.update(kalman_predictions(fit, test))
    out.update(idm_predictions(fit, test))
    if trailing_fits:
        fitted, lengths = fit_baselines(fit, test)
        out.update(fitted)
        # Shape: (len(FIT_BASELINES), 2): the trailing length of each baseline's lon and lat
        out["fit_lengths"] = np.array([[lengths[n]["lon"], lengths[n]["lat"]] for n in FIT_BASELINES], np.int64)

    n_classes = len(config.INTENT_CLASSES)
    majority = int(np.bincount(fit.y_intent, minlength=n_classes).argmax())
    prob = np.zeros((len(test), n_classes), np.float32)
    prob[:, majority] = 1.0
    out["majority_prob"] = prob

    present = np.unique(fit.y_intent)
    clf = LogisticRegression(max_iter=2000).fit(x_fit, fit.y_intent) if len(present) > 1 else None
    for key, part_samples in (("logistic_regression_prob", test), ("val_logistic_regression_prob", val)):
        prob = np.zeros((len(part_samples), n_classes), np.float32)
        if clf is None:
            prob[:, present[0]] = 1.0
        elif len(part_samples):
            prob[:, clf.classes_] = clf.predict_proba(last_step(part_samples, norm))
        out[key] = prob
    return out


def evaluate_baselines(samples: dataset.Samples, part: dataset.Partition,
                       predictions: dict[str, np.ndarray] | None = None) -> dict:
    """Metrics of every baseline on ``part.test``.

    Args:
        predictions: the output of :func:`predict_baselines` (computed if ``None``).
    """
    test = samples.take(part.test)
    pred = predict_baselines(samples, part) if predictions is None else predictions
    trajectory = TRAJECTORY_BASELINES + (tuple(FIT_BASELINES) if "fit_lengths" in pred else ())
    out = {name: metrics.evaluate(y_lon=test.y_lon, lon=pred[f"{name}_lon"], y_lat=test.y_lat,
                                  lat=pred[f"{name}_lat"]) for name in trajectory}
    for i, name in enumerate(FIT_BASELINES if "fit_lengths" in pred else ()):
        out[name]["trailing_steps"] = {"lon": int(pred["fit_lengths"][i, 0]), "lat": int(pred["fit_lengths"][i, 1])}
    out.update({name: metrics.evaluate(y_lon=test.y_lon, lon=pred[f"{name}_lon"]) for name in LONGITUDINAL_BASELINES})
    for name in INTENT_BASELINES:
        out[name] = metrics.evaluate(y_intent=test.y_intent, prob=pred[f"{name}_prob"])
    out["majority"]["class"] = config.INTENT_CLASSES[int(pred["majority_prob"][0].argmax())]
    return out


def configure_parser(parser: argparse.ArgumentParser) -> None:
    profiles.add_argument(parser)
    parser.add_argument("--duration", type=int, required=True, help="input length D in s (3, 6 or 9)")
    parser.add_argument("--split", required=True, choices=profiles.SPLITS)
    parser.add_argument("--fold", type=int, required=True)
    parser.add_argument("--data-dir", default=None, help="default: the profile's (DATA_DIR if set)")
    parser.add_argument("--out", required=True, help="result JSON to write")
    lock.add_argument(parser)


def run_baselines(profile: Profile, duration: int, split: str, fold: int, *, out: str | Path,
                  data_dir: str | Path, if_locked: str = "wait") -> int:
    """``tmmoe baselines`` as a call: evaluate and write every baseline of one (D, split, fold) unless it is
    done, under the run's lock; returns the command's exit code.

    Args:
        profile: the protocol. duration: D in s. split: ``random`` or ``vehicle``. fold: the fold.
        out: the result file ``baselines_{D}s_{split}_f{K}.json``. data_dir: the samples' folder (the callers
        resolve its default). if_locked: ``wait`` for another holder of the run, or ``skip`` it.
    """
    outcome = lock.run_unless_done(out, "baselines", lambda: evaluate_and_write(profile, duration, split, fold, out=out,
                                                                                data_dir=data_dir),
                                   wait=if_locked == "wait")
    return lock.exit_code(outcome, if_locked)


def command(args: argparse.Namespace) -> int:
    """``tmmoe baselines``: the parsed arguments handed to :func:`run_baselines`."""
    profile = profiles.get_profile(args.profile)
    data_dir = args.data_dir or profiles.default_dir("data", profile)
    code = run_baselines(profile, args.duration, args.split, args.fold, out=args.out, data_dir=data_dir,
                         if_locked=args.if_locked)
    status.report(profile, args.out)
    return code


def evaluate_and_write(profile: Profile, duration: int, split: str, fold: int, *, out: str | Path,
                       data_dir: str | Path) -> dict:
    """Every baseline's predictions and metrics on the run's test part, written as the run's files; returns
    the result."""
    start = time.perf_counter()
    out = Path(out)
    samples, part = dataset.prepare(data_dir, duration, profile, split, fold)
    test, val = samples.take(part.test), samples.take(part.val)
    events = datafiles.load_events(data_dir)
    timing = datafiles.lane_change_timing(test, events)
    pred = predict_baselines(samples, part, trailing_fits=profile.trailing_fits)
    io.write_npz(RunFiles.of(out).predictions, sample_index=test.index,
                 recording=test.recording, car_id=test.car_id, t_end=test.t_end,
                 intent_true=test.y_intent, lon_true=test.y_lon, lat_true=test.y_lat,
                 lc_class=timing[0], time_to_lce=timing[1],
                 val_sample_index=val.index, val_recording=val.recording, val_car_id=val.car_id,
                 val_t_end=val.t_end, val_intent_true=val.y_intent,
                 val_lc_class=datafiles.lane_change_timing(val, events)[0], **pred)
    result = {
        "run": {"kind": "baselines", "profile": profile.name, "duration": duration,
                "split": split, "fold": fold},
        "data": {"file": Path(samples.path).name, "n_fit": len(part.fit), "n_val": len(part.val),
                 "n_test": len(part.test)},
        "baselines": evaluate_baselines(samples, part, pred),
        "environment": versions.environment(),
    }
    io.write_json(RunFiles.of(out).timing, {"wall_s": round(time.perf_counter() - start, 2)})
    result["files"] = verify.digests(out)       # checked by every reader (scheduling/verify.py)
    io.write_json(out, result)
    b = result["baselines"]
    print(f"baselines {out.stem}: test acc majority {b['majority']['intent']['acc']:.4f} "
          f"logreg {b['logistic_regression']['intent']['acc']:.4f}, lon RMSE CV "
          f"{b['constant_velocity']['lon']['rmse']:.3f} m, lat RMSE CV {b['constant_velocity']['lat']['rmse']:.3f} m "
          f"[{time.perf_counter() - start:.1f} s]", flush=True)
    return result
