"""Errors at fixed horizons, ADE and FDE (``tmmoe table1`` writes ``horizons.{csv,md}``).

    tmmoe table1 --profile fast --results-dir results   # results/horizons.{csv,md} beside table1

Table 1 keeps the paper's layout: the RMSE over the 30 steps of the 3 s
horizon, per axis. Trajectory-prediction papers compare at fixed horizons
instead (CS-LSTM's tables on NGSIM and highD give the RMSE at 1 ... 5 s) and
in Euclidean terms. For every trajectory model and baseline of Table 1 this
module gives, from the runs' saved test-set predictions (no retraining):

* the RMSE of the longitudinal, the lateral and the Euclidean error at
  :data:`HORIZONS_S` after the window end (the Euclidean RMSE is
  ``sqrt(mean(dlon^2 + dlat^2))`` at that step);
* ADE (mean Euclidean error over the 30 steps) and FDE (mean Euclidean error
  at 3 s);

each on every test window and on two subsets (:data:`SUBSETS`): the lane
keepers' windows, and the lane changers' windows whose 3 s horizon holds the
LCE start (the manoeuvre happens while it is predicted). The earlier windows
of lane changers are in "all" only. Every value is the mean over the folds of
the profile with the 95 % bootstrap interval over the test vehicles
(:mod:`.bootstrap`); with several folds the sample sd over them too.

Longitudinal-only baselines (the IDM) have no Euclidean values.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from replication import config, profiles
from replication.experiments import bootstrap, splits
from replication.scheduling import plan
from replication.experiments.metrics import rounded

HORIZONS_S: tuple[float, ...] = (0.5, 1.0, 2.0, 3.0)
SUBSETS = {"all": "every test window",
           "lk": "lane keepers' windows",
           "lc": "lane changers' windows whose 3 s horizon holds the LCE start"}
QUANTITIES = tuple(f"{axis}_rmse_{h:g}s" for axis in ("lon", "lat", "euclid") for h in HORIZONS_S) + ("ade", "fde")


def horizon_step(seconds: float) -> int:
    """Column of the (N, 30) horizon arrays at ``seconds`` after the window end (0.1 s -> 0)."""
    step = int(round(seconds * config.STEP_HZ)) - 1
    if not 0 <= step < config.HORIZON_STEPS:
        raise ValueError(f"{seconds} s is outside the {config.HORIZON_STEPS / config.STEP_HZ:g} s horizon")
    return step


def subset_mask(subset: str, lc_class: np.ndarray, time_to_lce: np.ndarray) -> np.ndarray:
    """(N,) windows of ``subset`` (:data:`SUBSETS`) from the run's ``lc_class`` and ``time_to_lce``."""
    lc_class = np.asarray(lc_class)
    tt = np.asarray(time_to_lce, np.float64)
    if subset == "all":
        return np.ones(len(lc_class), bool)
    if subset == "lk":
        return lc_class == 0
    if subset == "lc":
        with np.errstate(invalid="ignore"):
            return (lc_class > 0) & (tt <= config.HORIZON_STEPS / config.STEP_HZ)
    raise ValueError(f"unknown subset {subset!r}")


def quantity_predictions(keys: np.ndarray, lon: tuple[np.ndarray, np.ndarray] | None,
                         lat: tuple[np.ndarray, np.ndarray] | None, quantity: str
                         ) -> tuple[bootstrap.Predictions, str] | None:
    """The :class:`bootstrap.Predictions` and bootstrap metric of one quantity of :data:`QUANTITIES`.

    Args:
        keys: (N,) vehicle keys. lon, lat: ``(truth, pred)`` (N, 30) metres each, or ``None``
            for a model without that axis (then the quantities that need it are ``None``).
    """
    if quantity in ("ade", "fde") or quantity.startswith("euclid"):
        if lon is None or lat is None:
            return None
        # Shape: (N, 30, 2) -- longitudinal and lateral stacked on the last axis
        truth = np.stack([lon[0], lat[0]], axis=-1)
        pred = np.stack([lon[1], lat[1]], axis=-1)
        if quantity == "ade":
            return bootstrap.Predictions(keys, truth, pred), "ade"
        step = config.HORIZON_STEPS - 1 if quantity == "fde" else horizon_step(float(quantity.split("_")[-1][:-1]))
        return bootstrap.Predictions(keys, truth[:, step:step + 1], pred[:, step:step + 1]), \
            "ade" if quantity == "fde" else "rmse"
    axis, _, h = quantity.split("_")
    pair = lon if axis == "lon" else lat
    if pair is None:
        return None
    step = horizon_step(float(h[:-1]))
    return bootstrap.Predictions(keys, pair[0][:, step:step + 1], pair[1][:, step:step + 1]), "rmse"


def _model_axes(preds, spec: plan.RunSpec, model: str) -> tuple[dict, tuple | None, tuple | None]:
    """The run's per-window arrays, its (truth, pred) of each axis it predicts."""
    a = preds.arrays(spec)
    name = None if spec.kind == "model" else model

    def axis(task):
        key = f"{task}_pred" if name is None else f"{name}_{task}"
        return (a[f"{task}_true"], a[key]) if key in a else None

    return a, axis("lon"), axis("lat")


def horizons_frame(profile: profiles.Profile, results_dir, trajectory_models: dict[str, str],
                   preds=None) -> pd.DataFrame:
    """Long-form per-horizon table: one row per (split, D, model, subset, quantity).

    Args:
        trajectory_models: model -> ``"model"`` (a deep model's runs) or ``"baselines"`` (a
            baseline inside the baselines runs), in table order.
        preds: the :class:`~replication.experiments.collect.RunPredictions` of the other tables
            (a new one if ``None``).

    Columns: ``mean`` (over the folds), ``sd`` (over the folds, with more
    than one), ``ci_lo``/``ci_hi`` (95 % bootstrap over the test vehicles of
    the fold mean), ``n_windows`` and ``n_vehicles`` of the subset.
    """
    from replication.experiments.collect import RunPredictions, baseline_specs, model_specs

    preds = RunPredictions(results_dir) if preds is None else preds
    rows = []
    for split in profile.splits:
        for d in profile.durations:
            for model, kind in trajectory_models.items():
                specs = (model_specs(profile, model, d, split) if kind == "model"
                         else baseline_specs(profile, d, split))
                runs = [_model_axes(preds, s, model) for s in specs]
                for subset in SUBSETS:
                    masks = [subset_mask(subset, a["lc_class"], a["time_to_lce"]) for a, _, _ in runs]
                    keys = [splits.vehicle_keys(a["recording"], a["car_id"])[m] for (a, _, _), m in zip(runs, masks)]
                    for q in QUANTITIES:
                        cell = []
                        for (a, lon, lat), m, k in zip(runs, masks, keys):
                            got = quantity_predictions(
                                k, None if lon is None else (lon[0][m], lon[1][m]),
                                None if lat is None else (lat[0][m], lat[1][m]), q)
                            if got is not None:
                                cell.append(got)
                        row = {"split": split, "duration_s": d, "model": model, "subset": subset, "quantity": q,
                               "mean": None, "sd": None, "ci_lo": None, "ci_hi": None,
                               "n_windows": int(masks[0].sum()), "n_vehicles": int(len(np.unique(keys[0])))}
                        if cell and row["n_windows"]:
                            metric = cell[0][1]
                            cells = [p for p, _ in cell]
                            ci = bootstrap.interval(cells, metric, profile.bootstrap, ("horizons", split, d, subset))
                            per_fold = [bootstrap.value(p, metric) for p in cells]
                            row.update(mean=rounded(ci["value"]), ci_lo=rounded(ci["lo"]), ci_hi=rounded(ci["hi"]),
                                       sd=rounded(float(np.std(per_fold, ddof=1))) if len(per_fold) > 1 else None)
                        rows.append(row)
    return pd.DataFrame(rows, columns=["split", "duration_s", "model", "subset", "quantity", "mean", "sd",
                                       "ci_lo", "ci_hi", "n_windows", "n_vehicles"])


def _value(frame: pd.DataFrame, interval: bool, digits: int = 3) -> str:
    if frame.empty or pd.isna(frame.iloc[0]["mean"]):
        return "n/a"
    r = frame.iloc[0]
    text = f"{r['mean']:.{digits}f}" + ("" if pd.isna(r["sd"]) else f" ± {r['sd']:.{digits}f}")
    if interval and not pd.isna(r["ci_lo"]):
        text += f" [{r['ci_lo']:.{digits}f}, {r['ci_hi']:.{digits}f}]"
    return text


def horizons_markdown(frame: pd.DataFrame, profile: profiles.Profile, labels: dict[str, str],
                      split_labels: dict[str, str], notes: list[str] = ()) -> str:
    """``horizons.md``: per split, the Euclidean errors with intervals, the per-axis RMSE at each horizon,
    and lane keeping against lane changing."""
    hs = " / ".join(f"{h:g}" for h in HORIZONS_S)
    n = len(profile.fold_ids)
    lines = [f"# Errors at fixed horizons (profile `{profile.name}`)", "", *([*notes, ""] if notes else []),
             f"Test-set errors in metres at {hs} s after the window end, from the same runs as Table 1: RMSE of "
             "the longitudinal, lateral and Euclidean error at each horizon, ADE (mean Euclidean error over the "
             "3 s) and FDE (at 3 s). " + (f"Mean ± sd over {n} folds; " if n > 1 else "One fold; ")
             + f"in brackets the 95 % bootstrap interval over the test vehicles ({profile.bootstrap} resamples). "
             "Every model and baseline is causal in its own operation; the inputs are those of Table 1 "
             "(the paper's offline smoothing, docs/deviations.md). The IDM predicts the longitudinal position only: "
             "it is in the per-axis table alone.", ""]
    models = list(dict.fromkeys(frame["model"]))
    euclidean = [m for m in models if frame[(frame.model == m) & (frame.quantity == "ade")]["mean"].notna().any()]
    for split in profile.splits:
        f = frame[frame.split == split]
        if f.empty:
            continue
        lines += [f"## {split_labels[split].capitalize()}", "",
                  "Euclidean error, every test window:", "",
                  "| Model | D | " + " | ".join(f"RMSE {h:g} s" for h in HORIZONS_S) + " | ADE | FDE |",
                  "|" + "---|" * (4 + len(HORIZONS_S))]
        for model in euclidean:
            for d in profile.durations:
                g = f[(f.model == model) & (f.duration_s == d) & (f.subset == "all")]
                cells = [_value(g[g.quantity == q], True) for q in
                         [f"euclid_rmse_{h:g}s" for h in HORIZONS_S] + ["ade", "fde"]]
                lines.append(f"| {labels[model]} | {d} s | " + " | ".join(cells) + " |")
        lines += ["", "RMSE per axis at each horizon, every test window (intervals in horizons.csv):", "",
                  "| Model | D | " + " | ".join(f"Lon {h:g} s" for h in HORIZONS_S) + " | "
                  + " | ".join(f"Lat {h:g} s" for h in HORIZONS_S) + " |",
                  "|" + "---|" * (2 + 2 * len(HORIZONS_S))]
        for model in models:
            for d in profile.durations:
                g = f[(f.model == model) & (f.duration_s == d) & (f.subset == "all")]
                cells = [_value(g[g.quantity == f"{axis}_rmse_{h:g}s"], False)
                         for axis in ("lon", "lat") for h in HORIZONS_S]
                lines.append(f"| {labels[model]} | {d} s | " + " | ".join(cells) + " |")
        first = f[(f.model == models[0]) & (f.quantity == "ade")]
        counts = "; ".join(f"{d} s " + ", ".join(f"{r.subset.upper()} {int(r.n_windows)}/{int(r.n_vehicles)}"
                                                for r in first[first.duration_s == d].itertuples() if r.subset != "all")
                           for d in profile.durations)
        lines += ["", "Lane keeping (LK: the lane keepers' windows) against lane changing (LC: the lane changers' "
                  "windows whose 3 s horizon holds the LCE start): Euclidean RMSE at 1, 2 and 3 s and ADE "
                  f"(windows/vehicles: {counts}):", "",
                  "| Model | D | " + " | ".join(f"{s.upper()} {q}" for s in ("lk", "lc")
                                                for q in ("1 s", "2 s", "3 s", "ADE")) + " |",
                  "|" + "---|" * 10]
        for model in euclidean:
            for d in profile.durations:
                g = f[(f.model == model) & (f.duration_s == d)]
                cells = [_value(g[(g.subset == s) & (g.quantity == q)], False) for s in ("lk", "lc")
                         for q in ("euclid_rmse_1s", "euclid_rmse_2s", "euclid_rmse_3s", "ade")]
                lines.append(f"| {labels[model]} | {d} s | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)
