"""Lane-change anticipation in time before the crossing (``tmmoe table1`` writes ``anticipation.{csv,md}``).

    tmmoe table1 --profile fast --results-dir results   # results/anticipation{.csv,.md,_curve.csv}

The question a reader of the lane-change literature asks of an intention
model: how long before the vehicle's centre crosses the lane line does the
model recognise the change, and at what false-alarm rate on lane keepers?
Per run (a deep model's run, or the logistic regression of a baselines run):

1. **Score and alarm.** A window raises an alarm when the larger of its two
   lane-change probabilities, ``max(P(LCL), P(LCR))``, exceeds a threshold;
   the alarm names the direction of the larger one.
2. **Threshold, on the validation part.** The threshold is chosen on the
   run's validation windows (the fold the run was early-stopped on, never the
   test set): the smallest value at which at most :data:`FALSE_ALARM_RATE`
   of the lane keepers' validation windows raise an alarm.
3. **Crossing time.** For each lane changer, the step at which its centre
   crosses the line between its two lanes, from the samples file: the
   lateral position at the end of its last window plus the true lateral
   displacement over the following 3 s (the same smoothed road-frame
   position the LCE detection uses, :mod:`replication.processing.events`),
   against the boundary from ``road.json`` and the lanes in ``events.csv``
   (:func:`crossing_times`).
4. **Anticipation time** of a test lane change: ``t_cross`` minus the end of
   the earliest of its test windows from which on every later test window of
   the vehicle raises the alarm in the right direction (detection that
   persists up to the LCE start, where the windows end); a change whose last
   window does not raise it is missed. **Recall at tau s**: the share of the
   test lane changes anticipated at least tau s before the crossing
   (:data:`RECALL_AT_S`, and the curve of Fig. 17).
5. **False alarms on lane keepers**: the share of the lane keepers' test
   windows that raise an alarm (the rate the threshold aimed at), and alarm
   onsets per hour of lane keeping (an alarm window whose predecessor one
   window spacing earlier did not raise one; each window stands for one
   spacing of driving). On the vehicle split a vehicle's windows are all in
   the test part; on the random split they are a sample of them, so
   isolated alarm windows count as onsets and the per-hour rate is an upper
   bound.

Intervals: 95 % bootstrap over the test vehicles (lane changers for the
recall, lane keepers for the false alarms), all windows of a vehicle drawn
together, as in :mod:`.bootstrap`; with several folds, the mean over them.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pandas as pd

from replication import config, datafiles
from replication.errors import InputError
from replication.experiments import bootstrap, splits
from replication.experiments.metrics import rounded

FALSE_ALARM_RATE = 0.05
"""Share of the lane keepers' validation windows allowed to raise an alarm (the threshold's target)."""
RECALL_AT_S: tuple[float, ...] = (1.0, 2.0, 3.0)
CURVE_S = np.round(np.arange(0.0, 5.01, 0.1), 1)
"""Times before the crossing (s) of the recall curve (Fig. 17)."""
LATERAL_FEATURE = "lat"


@dataclasses.dataclass(frozen=True)
class Windows:
    """Intention probabilities of one run on one part (validation or test)."""

    keys: np.ndarray     # (N,) vehicle keys
    t_end: np.ndarray    # (N,) s
    prob: np.ndarray     # (N, 3)
    lc_class: np.ndarray  # (N,) the vehicle's coming lane change: 0 LK, 1 LCL, 2 LCR

    def __post_init__(self):
        n = len(self.keys)
        if not (len(self.t_end) == len(self.prob) == len(self.lc_class) == n):
            raise ValueError("keys, t_end, prob and lc_class must have one row per window")


def alarm_score(prob: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N,) ``max(P(LCL), P(LCR))`` and (N,) the direction it names (1 LCL, 2 LCR)."""
    prob = np.asarray(prob, np.float64)
    direction = np.where(prob[:, 2] > prob[:, 1], 2, 1)
    return np.maximum(prob[:, 1], prob[:, 2]), direction


def choose_threshold(validation: Windows, rate: float = FALSE_ALARM_RATE) -> float:
    """The smallest threshold at which at most ``rate`` of the validation lane keepers' windows
    raise an alarm (an alarm is a score strictly above it)."""
    score, _ = alarm_score(validation.prob[validation.lc_class == 0])
    if len(score) == 0:
        raise InputError("the validation part holds no lane keeper's window", column="lc_class",
                         hint="the threshold is chosen on lane keepers: check the data report")
    ranked = np.sort(score)[::-1]
    k = int(np.floor(rate * len(ranked)))
    return float(ranked[min(k, len(ranked) - 1)])


def anticipation_times(test: Windows, crossing: dict[str, float], threshold: float) -> pd.DataFrame:
    """One row per test lane changer with a known crossing: ``key``, ``lc_class``, ``t_cross``,
    ``last_t_end`` and ``anticipation_s`` (NaN when missed)."""
    score, direction = alarm_score(test.prob)
    hit = (score > threshold) & (direction == test.lc_class)
    rows = []
    for key in np.unique(test.keys[test.lc_class > 0]):
        if key not in crossing or not np.isfinite(crossing[key]):
            continue
        sel = np.flatnonzero(test.keys == key)
        sel = sel[np.argsort(test.t_end[sel])]
        flags = hit[sel]
        if flags[-1]:
            misses = np.flatnonzero(~flags)
            first = sel[misses[-1] + 1] if len(misses) else sel[0]
            lead = crossing[key] - float(test.t_end[first])
        else:
            lead = float("nan")
        rows.append({"key": key, "lc_class": int(test.lc_class[sel[0]]), "t_cross": crossing[key],
                     "last_t_end": float(test.t_end[sel[-1]]), "anticipation_s": lead})
    return pd.DataFrame(rows, columns=["key", "lc_class", "t_cross", "last_t_end", "anticipation_s"])


def false_alarms(test: Windows, threshold: float, spacing_s: float) -> pd.DataFrame:
    """Per lane keeper of the test part: ``windows``, ``alarms`` (windows raising one), ``onsets``."""
    score, _ = alarm_score(test.prob)
    alarm = score > threshold
    rows = []
    for key in np.unique(test.keys[test.lc_class == 0]):
        sel = np.flatnonzero((test.keys == key) & (test.lc_class == 0))
        sel = sel[np.argsort(test.t_end[sel])]
        a, t = alarm[sel], test.t_end[sel]
        follows = np.r_[False, (np.diff(t) <= 1.5 * spacing_s) & a[:-1]]
        rows.append({"key": key, "windows": len(sel), "alarms": int(a.sum()), "onsets": int(np.sum(a & ~follows))})
    return pd.DataFrame(rows, columns=["key", "windows", "alarms", "onsets"])


def window_spacing(samples: datafiles.Samples) -> float:
    """The data's spacing (s) of consecutive windows of a lane keeper: the median step of their ends."""
    order = np.lexsort((samples.t_end, samples.keys()))
    keys, t = samples.keys()[order], samples.t_end[order]
    step = np.diff(t)[keys[1:] == keys[:-1]]
    return float(np.median(step)) if len(step) else 1.0 / config.STEP_HZ


def crossing_times(samples: datafiles.Samples, events: pd.DataFrame, road: dict) -> dict[str, float]:
    """Time (s) at which each lane changer's centre crosses the line between its lanes.

    From the vehicle's last window in ``samples`` (the windows end before the
    LCE start): its lateral position ``lat`` at the window end plus the true
    lateral displacement ``y_lat`` over the next 3 s, against the boundary
    between ``from_lane`` and ``to_lane`` (``events.csv``: 1 = the outermost,
    rightmost lane) of its carriageway in ``road.json`` (``lat = d - n w / 2``,
    :mod:`replication.processing.roadframe`). NaN when the crossing lies
    beyond that horizon.
    """
    names = list(samples.feature_names)
    if LATERAL_FEATURE not in names:
        raise InputError(f"no feature '{LATERAL_FEATURE}' to place the crossing", path=samples.path,
                         column="feature_names", hint="regenerate the samples with `tmmoe data`")
    lat_col = names.index(LATERAL_FEATURE)
    lanes = road.get("carriageways", {})
    ev = events.assign(key=splits.vehicle_keys(events["recording"], events["carId"]))
    ev = ev[ev["intention"] != "LK"].set_index("key")
    keys = samples.keys()
    order = np.lexsort((samples.t_end, keys))
    last = {k: i for k, i in zip(keys[order], order)}          # the latest window of every vehicle
    out: dict[str, float] = {}
    for key, row in ev.iterrows():
        if key not in last:
            continue
        cw = lanes.get(str(row["direction"]))
        if cw is None:
            raise InputError(f"carriageway '{row['direction']}' of vehicle {key} is not in road.json",
                             column="direction", hint="the data files come from different runs of `tmmoe data`")
        w, n = float(cw["lane_width"]), int(cw["n_lanes"])
        lo, hi = sorted((int(row["from_lane"]), int(row["to_lane"])))
        boundary = (hi - 1) * w - n * w / 2
        side = 1.0 if int(row["to_lane"]) > int(row["from_lane"]) else -1.0
        i = last[key]
        path = samples.X[i, -1, lat_col] + samples.y_lat[i]
        beyond = np.flatnonzero(side * (path - boundary) >= 0)
        out[key] = round(float(samples.t_end[i]) + (beyond[0] + 1) / config.STEP_HZ, 4) if len(beyond) \
            else float("nan")
    return out


def read_road(data_dir: str | Path) -> dict:
    path = Path(data_dir) / "road.json"
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError("road.json not found", path=path, hint="run `make data` (or `tmmoe data`) first") from None
    except (OSError, ValueError) as exc:
        raise InputError(f"not a readable road file ({exc})", path=path,
                         hint="regenerate it with `tmmoe data`") from None


# --- per-run summaries and their bootstrap -------------------------------------------------
def _ratio_draws(per_vehicle: np.ndarray, vehicles: np.ndarray, keys: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(B,) sum(numerator) / sum(denominator) under each resample; ``per_vehicle`` (V_run, 2) at ``keys``."""
    idx = np.searchsorted(vehicles, keys)
    full = np.zeros((len(vehicles), 2))
    full[idx] = per_vehicle
    s = w @ full
    with np.errstate(invalid="ignore", divide="ignore"):
        return s[:, 0] / s[:, 1]


def summarise_cell(times: list[pd.DataFrame], alarms: list[pd.DataFrame], spacing_s: float,
                   resamples: int, label: object) -> dict:
    """Recall at :data:`RECALL_AT_S` and along :data:`CURVE_S`, the median anticipation of the detected
    changes, the false-alarm share and onsets per hour, each the mean over the cell's runs (folds on
    one test set) with its 95 % bootstrap interval."""
    lc = np.unique(np.concatenate([t["key"].to_numpy(str) for t in times]))
    lk = np.unique(np.concatenate([a["key"].to_numpy(str) for a in alarms]))
    w_lc = bootstrap.weights(len(lc), resamples, "anticipation-lc", label)
    w_lk = bootstrap.weights(len(lk), resamples, "anticipation-lk", label)

    def recall_draws(tau: float) -> np.ndarray:
        per_run = [_ratio_draws(np.stack([(t["anticipation_s"].to_numpy() >= tau - 1e-9).astype(float),
                                          np.ones(len(t))], axis=1), lc, t["key"].to_numpy(str), w_lc)
                   for t in times]
        return np.mean(per_run, axis=0)

    def lk_draws(column: str, per_hour: bool) -> np.ndarray:
        per_run = []
        for a in alarms:
            hours = a["windows"].to_numpy(float) * (spacing_s / 3600.0 if per_hour else 1.0)
            per_run.append(_ratio_draws(np.stack([a[column].to_numpy(float), hours], axis=1), lk,
                                        a["key"].to_numpy(str), w_lk))
        return np.mean(per_run, axis=0)

    def stat(draws: np.ndarray) -> dict:
        finite = draws[1:][np.isfinite(draws[1:])]
        lo, hi = (np.percentile(finite, [2.5, 97.5]) if len(finite) else (np.nan, np.nan))
        return {"value": rounded(float(draws[0])), "lo": rounded(float(lo)), "hi": rounded(float(hi))}

    detected = np.concatenate([t["anticipation_s"].dropna().to_numpy() for t in times])
    out = {"n_lane_changes": int(len(lc)), "n_lane_keepers": int(len(lk)),
           "detected": stat(recall_draws(0.0)),
           "median_anticipation_s": rounded(float(np.median(detected))) if len(detected) else None,
           "false_alarm_share": stat(lk_draws("alarms", False)),
           "false_alarms_per_hour": stat(lk_draws("onsets", True))}
    for tau in RECALL_AT_S:
        out[f"recall_{tau:g}s"] = stat(recall_draws(tau))
    out["curve"] = [{"t_before_s": float(tau), **stat(recall_draws(float(tau)))} for tau in CURVE_S]
    return out


# --- the table --------------------------------------------------------------------------
VALIDATION_PROB = "val_intent_prob"
"""Validation-part probabilities a run may keep in its predictions file (``val_{baseline}_prob`` for a
baseline, with ``val_recording``, ``val_car_id``, ``val_t_end``, ``val_lc_class``); a model run without
them is evaluated on its validation part with its saved model."""


def _test_windows(a: dict, prob_key: str) -> Windows:
    return Windows(splits.vehicle_keys(a["recording"], a["car_id"]), np.asarray(a["t_end"], np.float64),
                   np.asarray(a[prob_key], np.float64), np.asarray(a["lc_class"], np.int64))


def _saved_validation(a: dict, prob_key: str) -> Windows | None:
    if prob_key not in a:
        return None
    return Windows(splits.vehicle_keys(a["val_recording"], a["val_car_id"]), np.asarray(a["val_t_end"], np.float64),
                   np.asarray(a[prob_key], np.float64), np.asarray(a["val_lc_class"], np.int64))


def _model_validation(spec, results_dir: Path, samples: datafiles.Samples, events: pd.DataFrame,
                      profile) -> Windows:
    """The model run's probabilities on its validation part, from its saved model (raw windows in)."""
    from replication import serving
    from replication.experiments import dataset
    from replication.scheduling import verify
    from replication.serving import predict

    verify.verify_run(spec.path(results_dir), model=True)
    part = dataset.partition(samples, spec.split, spec.fold, profile.folds, profile.test_fraction,
                             profile.window_stride, profile.max_samples, seed_label=spec.duration)
    val = samples.take(part.val)
    run = predict.load_run(spec.path(results_dir))
    if val.X.shape[1:] != (run.timesteps, len(run.feature_names)):
        raise InputError(f"the model takes windows of {run.timesteps} steps x {len(run.feature_names)} features, "
                         f"the samples hold {val.X.shape[1]} x {val.X.shape[2]}", path=samples.path, column="X",
                         hint="the runs and the data come from different runs of `tmmoe data`: rerun `make table1`")
    forward = serving.compiled_call(run.model)   # one graph for every batch (Keras' predict retraces per model)
    prob = np.concatenate([forward(np.asarray(val.X[i:i + 512], np.float32))["intent"].numpy()
                           for i in range(0, len(val), 512)]) if len(val) else np.zeros((0, 3))
    lc_class, _ = datafiles.lane_change_timing(val, events)
    return Windows(val.keys(), val.t_end, np.asarray(prob, np.float64), lc_class)


def anticipation_frames(profile, results_dir: str | Path, data_dir: str | Path,
                        intent_models: dict[str, str], preds=None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The anticipation table and its recall curves, for every intention model of Table 1.

    Args:
        intent_models: model -> ``"model"`` (a deep model's runs) or ``"baselines"`` (a baseline of
            the baselines runs); the majority class never raises an alarm and is left out by the caller.
        preds: the :class:`~replication.experiments.collect.RunPredictions` of the other tables
            (a new one if ``None``).

    Returns:
        ``(table, curve)``: one row per (split, D, model) with the threshold (mean over the folds),
        counts, detected share, median anticipation, recall at :data:`RECALL_AT_S` and the false
        alarms (each value with ``_lo``/``_hi``); and one row per (split, D, model, time before the
        crossing) of the recall curve.
    """
    from replication.experiments.collect import RunPredictions, baseline_specs, model_specs

    results_dir, data_dir = Path(results_dir), Path(data_dir)
    preds = RunPredictions(results_dir) if preds is None else preds
    events = datafiles.load_events(data_dir)
    road = read_road(data_dir)
    lk_keys = set(splits.vehicle_keys(events["recording"], events["carId"])[events["intention"].eq("LK").to_numpy()])
    rows, curve = [], []
    for d in profile.durations:
        samples = datafiles.load_samples(datafiles.samples_path(data_dir, d, profile.inputs))
        crossing = crossing_times(samples, events, road)
        n_cross = int(sum(np.isfinite(v) for v in crossing.values()))
        keep = np.isin(samples.keys(), list(lk_keys))
        spacing = window_spacing(samples.take(np.flatnonzero(keep))) if keep.any() else 1.0 / config.STEP_HZ
        for split in profile.splits:
            for model, kind in intent_models.items():
                specs = model_specs(profile, model, d, split) if kind == "model" else baseline_specs(profile, d, split)
                prob_key = "intent_prob" if kind == "model" else f"{model}_prob"
                val_key = VALIDATION_PROB if kind == "model" else f"val_{model}_prob"
                times, alarms, thresholds = [], [], []
                for s in specs:
                    a = preds.arrays(s)
                    val = _saved_validation(a, val_key)
                    if val is None:
                        if kind != "model":
                            raise InputError(f"no validation probabilities '{val_key}'",
                                             path=s.files(results_dir).predictions, column=val_key,
                                             hint=f"delete {s.path(results_dir).name} and rerun `make table1` "
                                                  "(the baselines runs keep them since the anticipation table)")
                        val = _model_validation(s, results_dir, samples, events, profile)
                    threshold = choose_threshold(val)
                    test = _test_windows(a, prob_key)
                    thresholds.append(threshold)
                    times.append(anticipation_times(test, crossing, threshold))
                    alarms.append(false_alarms(test, threshold, spacing))
                cell = summarise_cell(times, alarms, spacing, profile.bootstrap, ("anticipation", split, d))
                row = {"split": split, "duration_s": d, "model": model,
                       "threshold": rounded(float(np.mean(thresholds))), "window_spacing_s": rounded(spacing),
                       "n_lane_changes": cell["n_lane_changes"], "n_lane_keepers": cell["n_lane_keepers"],
                       "n_crossings_known": n_cross, "n_crossings": len(crossing),
                       "median_anticipation_s": cell["median_anticipation_s"]}
                for name in ["detected"] + [f"recall_{t:g}s" for t in RECALL_AT_S] + \
                        ["false_alarm_share", "false_alarms_per_hour"]:
                    row.update({name: cell[name]["value"], f"{name}_lo": cell[name]["lo"],
                                f"{name}_hi": cell[name]["hi"]})
                rows.append(row)
                curve += [{"split": split, "duration_s": d, "model": model, "t_before_s": c["t_before_s"],
                           "recall": c["value"], "lo": c["lo"], "hi": c["hi"]} for c in cell["curve"]]
    return pd.DataFrame(rows), pd.DataFrame(curve, columns=["split", "duration_s", "model", "t_before_s",
                                                            "recall", "lo", "hi"])


def _ci(r, name: str, digits: int = 2) -> str:
    v = r[name]
    if pd.isna(v):
        return "n/a"
    return f"{v:.{digits}f} [{r[name + '_lo']:.{digits}f}, {r[name + '_hi']:.{digits}f}]"


def anticipation_markdown(frame: pd.DataFrame, profile, labels: dict[str, str], split_labels: dict[str, str],
                          notes: list[str] = ()) -> str:
    """``anticipation.md``: per split, recall at 1, 2 and 3 s before the crossing and the false alarms."""
    n = len(profile.fold_ids)
    lines = [f"# Lane-change anticipation: how long before the crossing (profile `{profile.name}`)", "",
             *([*notes, ""] if notes else []),
             "For each test lane change, the time before the vehicle's centre crosses the lane line from which "
             "the model keeps raising an alarm in the right direction up to the LCE start (where the windows "
             "end); an alarm is max(P(LCL), P(LCR)) above a threshold chosen on the run's validation part so "
             f"that at most {FALSE_ALARM_RATE:.0%} of the lane keepers' validation windows raise one. Recall at "
             "t s: the share of the test lane changes recognised at least t s before the crossing. False alarms "
             "on the lane keepers' test windows: the share of windows with an alarm, and alarm onsets per hour "
             "of lane keeping (on the random split a vehicle's test windows are a sample of its windows, so "
             "every isolated alarm counts as an onset: an upper bound). "
             + (f"Mean over {n} folds; " if n > 1 else "One fold; ")
             + f"in brackets the 95 % bootstrap interval over the test vehicles ({profile.bootstrap} resamples). "
             "Figure: `fig17_lead_time` (recall against time before the crossing). Definitions: "
             "replication/experiments/anticipation.py.", ""]
    for split in profile.splits:
        f = frame[frame.split == split]
        if f.empty:
            continue
        first = f.iloc[0]
        lines += [f"{split_labels[split].capitalize()} ({int(first.n_lane_changes)} test lane changes, "
                  f"{int(first.n_lane_keepers)} test lane keepers at D = {int(first.duration_s)} s):", "",
                  "| Model | D | Threshold | Recognised | Median lead (s) | " +
                  " | ".join(f"Recall {t:g} s" for t in RECALL_AT_S) + " | LK windows alarmed | False alarms / h |",
                  "|" + "---|" * (7 + len(RECALL_AT_S))]
        for r in f.itertuples():
            r = r._asdict()
            med = "n/a" if pd.isna(r["median_anticipation_s"]) else f"{r['median_anticipation_s']:.2f}"
            lines.append(f"| {labels[r['model']]} | {r['duration_s']} s | {r['threshold']:.2g} | {_ci(r, 'detected')} | "
                         f"{med} | " + " | ".join(_ci(r, f"recall_{t:g}s") for t in RECALL_AT_S) +
                         f" | {_ci(r, 'false_alarm_share', 3)} | {_ci(r, 'false_alarms_per_hour', 0)} |")
        lines.append("")
    known = frame.iloc[0] if len(frame) else None
    if known is not None:
        lines += [f"Crossing times: known for {int(known.n_crossings_known)} of {int(known.n_crossings)} lane "
                  "changers at the first D (the rest cross more than 3 s after their last window and are left "
                  "out).", ""]
    return "\n".join(lines)
