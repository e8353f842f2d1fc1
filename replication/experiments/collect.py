"""The run files of Table 1 and Table 2 collected: read, checked and summarised (``tmmoe table1``).

Every cell is the mean and the sample standard deviation over the folds of
the profile (each fold's model is evaluated on the same held-out test set),
with the paper's value beside it (:mod:`replication.paper`), the 95 % interval
of a bootstrap over the test vehicles, and, for the deep models, the
paired-bootstrap verdict against the best baseline. :mod:`.tables` renders
what this module collects.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from replication import config, io, paper, profiles
from replication.errors import InputError
from replication.experiments import bootstrap, splits
from replication.experiments.metrics import rounded
from replication.scheduling import plan, verify


TASK_METRICS = (("intent", "acc"), ("lon", "rmse"), ("lon", "mae"), ("lat", "rmse"), ("lat", "mae"))


BASELINE_TASKS = {"constant_velocity": ("lon", "lat"), "constant_acceleration": ("lon", "lat"),
                  "ridge": ("lon", "lat"), "kalman_cv": ("lon", "lat"), "kalman_ca": ("lon", "lat"),
                  "idm": ("lon",), "majority": ("intent",), "logistic_regression": ("intent",)}
FIT_BASELINE_TASKS = {"constant_velocity_fit": ("lon", "lat"), "constant_acceleration_fit": ("lon", "lat")}
"""The trailing-fit baselines of profiles with ``trailing_fits`` (:mod:`.baselines`)."""


def baseline_tasks(profile: profiles.Profile) -> dict[str, tuple[str, ...]]:
    """The baselines of the profile's tables and their tasks, in table order."""
    if not profile.trailing_fits:
        return BASELINE_TASKS
    out = {}
    for name, tasks in BASELINE_TASKS.items():
        out[name] = tasks
        fitted = f"{name}_fit"          # each trailing fit beside the baseline it mends
        if fitted in FIT_BASELINE_TASKS:
            out[fitted] = FIT_BASELINE_TASKS[fitted]
    return out


def higher_is_better(metric: str) -> bool:
    return metric in ("acc",) or metric.startswith("auc")


def read_run(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise
    except (OSError, ValueError) as exc:
        raise InputError(f"not a readable result file ({exc})", path=path,
                         hint="delete it and rerun `make table1`") from None


def read_runs(specs: list[plan.RunSpec], results_dir: Path, profile: profiles.Profile,
              allow_missing: bool = False) -> dict[str, dict]:
    """Result of every spec, by name; :class:`InputError` naming missing runs
    (with ``allow_missing``, the missing runs are left out instead)."""
    missing = [s for s in specs if not s.path(results_dir).exists()]
    if allow_missing:
        specs = [s for s in specs if s not in missing]
    elif missing:
        names = ", ".join(s.name for s in missing[:4]) + (" ..." if len(missing) > 4 else "")
        raise InputError(f"{len(missing)} of {len(specs)} run files are missing ({names})",
                         path=results_dir / "runs",
                         hint=f"run `make {'table2' if any(s.drop for s in specs) else 'table1'} "
                              f"PROFILE={profile.name}` (or `make runs`)")
    out = {}
    for s in specs:
        r = read_run(s.path(results_dir))
        got = r.get("run", {}).get("profile")
        if got != profile.name:
            raise InputError(f"run was made with profile '{got}', not '{profile.name}'",
                             path=s.path(results_dir), column="run.profile",
                             hint="use a separate --results-dir per profile")
        verify.verify_run(s.path(results_dir), r, model=False)   # its predictions and history as the run wrote them
        out[s.name] = r
    return out


# --- test-set predictions, per task ---------------------------------------------
class RunPredictions:
    """The result files and test-set predictions of the runs of the tables, each file read and checked once.

    ``runs(specs, profile)`` gives the results (:func:`read_runs`); ``task(spec, task, model)`` a
    :class:`bootstrap.Predictions` of one run's task (``intent``, ``lon``, ``lat``); ``model`` names the
    baseline inside a baselines run. ``verified``: the runs whose files are checked already.
    """

    def __init__(self, results_dir: Path, verified=()):
        self.results_dir = Path(results_dir)
        self.verified = set(verified)
        self._files: dict[str, dict[str, np.ndarray]] = {}
        self._results: dict[str, dict] = {}

    def runs(self, specs: list[plan.RunSpec], profile: profiles.Profile, allow_missing: bool = False) -> dict[str, dict]:
        """:func:`read_runs` of ``specs``, each run read and checked once for all callers."""
        todo = [s for s in specs if s.name not in self._results]
        if todo:
            read = read_runs(todo, self.results_dir, profile, allow_missing)
            self._results.update(read)
            self.verified.update(read)
        return {s.name: self._results[s.name] for s in specs if s.name in self._results}

    def arrays(self, spec: plan.RunSpec) -> dict[str, np.ndarray]:
        """Every array of the run's ``X.predictions.npz`` (checked against its digest once, read once)."""
        if spec.name not in self._files:
            if spec.name not in self.verified:
                verify.verify_run(spec.path(self.results_dir), model=False)
                self.verified.add(spec.name)
            self._files[spec.name] = io.load_npz(
                spec.files(self.results_dir).predictions,
                rebuild=f"`make table1` after deleting {spec.path(self.results_dir).name}")
        return self._files[spec.name]

    def task(self, spec: plan.RunSpec, task: str, model: str | None = None) -> bootstrap.Predictions:
        a = self.arrays(spec)
        truth = a["intent_true" if task == "intent" else f"{task}_true"]
        if spec.kind == "model":
            pred = a["intent_prob" if task == "intent" else f"{task}_pred"]
        else:
            pred = a[f"{model}_prob" if task == "intent" else f"{model}_{task}"]
        return bootstrap.Predictions(splits.vehicle_keys(a["recording"], a["car_id"]), truth, pred)

    def cell(self, specs: list[plan.RunSpec], task: str, model: str | None = None) -> list[bootstrap.Predictions]:
        return [self.task(s, task, model) for s in specs]


def model_values(result: dict) -> dict[tuple[str, str], float | None]:
    """(task, metric) -> test value of one model run, macro-F1, AUC and recall included."""
    t = result["test"]
    vals = {(task, m): t[task][m] for task, m in TASK_METRICS}
    vals[("intent", "macro_f1")] = t["intent"].get("macro_f1")
    for cls, auc in t["intent"]["auc"].items():
        vals[("intent", f"auc_{cls}")] = auc
    for cls, rec in t["intent"].get("recall", {}).items():
        vals[("intent", f"recall_{cls}")] = rec
    return vals


def summarise(values: list[float | None]) -> tuple[float | None, float | None, int]:
    """Mean, sample sd (``None`` for one fold) and count of the non-missing values."""
    v = np.array([x for x in values if x is not None], dtype=np.float64)
    if len(v) == 0:
        return None, None, 0
    return rounded(v.mean()), (rounded(v.std(ddof=1)) if len(v) > 1 else None), len(v)


def is_missing(x) -> bool:
    return x is None or (isinstance(x, float) and np.isnan(x))


def _interval(preds: "RunPredictions", cell: tuple, task: str, metric: str, profile, label) -> tuple:
    ci = bootstrap.interval(preds.cell(cell[0], task, cell[1]), metric, profile.bootstrap, label)
    return rounded(ci["lo"]), rounded(ci["hi"])


def _comparison(preds: "RunPredictions", a: tuple, b: tuple, task: str, metric: str, profile, label) -> dict:
    """Paired bootstrap of cell ``a`` against cell ``b``; a cell is ``(specs, baseline name or None)``."""
    c = bootstrap.compare(preds.cell(a[0], task, a[1]), preds.cell(b[0], task, b[1]), metric,
                          profile.bootstrap, label)
    return {k: (rounded(v) if isinstance(v, float) else v) for k, v in c.items()}


MISSING = (None, None, 0)


def model_keys() -> list[tuple[str, str]]:
    """The (task, metric) keys of :func:`model_values`, for a cell whose runs are missing."""
    return list(TASK_METRICS) + [("intent", "macro_f1")] + [("intent", f"auc_{c}") for c in config.INTENT_CLASSES] \
        + [("intent", f"recall_{c}") for c in config.INTENT_CLASSES]


def model_specs(profile, model, d, split, drop=None) -> list[plan.RunSpec]:
    return [plan.RunSpec("model", d, split, k, model=model, drop=drop) for k in profile.fold_ids]


def baseline_specs(profile, d, split) -> list[plan.RunSpec]:
    return [plan.RunSpec("baselines", d, split, k) for k in profile.fold_ids]


def _baseline_stats(folds: list[dict], tasks: tuple[str, ...]) -> dict:
    stats = {(task, m): summarise([f[task][m] for f in folds]) for task, m in TASK_METRICS if task in tasks}
    if "intent" in tasks:
        stats[("intent", "macro_f1")] = summarise([f["intent"].get("macro_f1") for f in folds])
        for cls in config.INTENT_CLASSES:
            stats[("intent", f"auc_{cls}")] = summarise([f["intent"]["auc"][cls] for f in folds])
            stats[("intent", f"recall_{cls}")] = summarise([f["intent"].get("recall", {}).get(cls) for f in folds])
    return stats


def table1_frame(profile: profiles.Profile, results_dir: Path, allow_missing: bool = False,
                 preds: "RunPredictions | None" = None) -> pd.DataFrame:
    """Long-form Table 1: one row per (split, model, D, task, metric).

    Columns: ``mean`` and ``sd`` over the folds, ``ci_lo``/``ci_hi`` (95 %
    bootstrap over the test vehicles of the fold mean), ``paper``, and for
    the deep models the best baseline by mean with the paired-bootstrap
    verdict against it (``vs_best_baseline``: better / worse / not resolved;
    ``diff`` deep minus baseline and its interval ``diff_lo``/``diff_hi``).

    With ``allow_missing``, a cell with a missing run has no values and a
    ``missing`` column is set for it (``tmmoe table1 --allow-missing``).
    ``preds``: the predictions already read for the other tables (read here if ``None``).
    """
    preds = RunPredictions(results_dir) if preds is None else preds
    runs = preds.runs(plan.table1_runs(profile), profile, allow_missing)
    base = preds.runs(plan.baseline_runs(profile), profile, allow_missing)
    absent = set()
    rows = []
    for split in profile.splits:
        for d in profile.durations:
            per_model, cells = {}, {}
            for model in profile.models:
                specs = model_specs(profile, model, d, split)
                cells[model] = (specs, None)
                if any(s.name not in runs for s in specs):
                    per_model[model] = {key: MISSING for key in model_keys()}
                    absent.add((split, d, model))
                    continue
                folds = [model_values(runs[s.name]) for s in specs]
                per_model[model] = {key: summarise([f.get(key) for f in folds]) for key in folds[0]}
            for name, tasks in baseline_tasks(profile).items():
                specs = baseline_specs(profile, d, split)
                cells[name] = (specs, name)
                if any(s.name not in base for s in specs):
                    per_model[name] = {key: MISSING for key in model_keys() if key[0] in tasks}
                    absent.add((split, d, name))
                    continue
                for s in specs:
                    if name not in base[s.name].get("baselines", {}):
                        raise InputError(f"the baselines run has no '{name}' (made before that baseline was added)",
                                         path=s.path(results_dir), column=f"baselines.{name}",
                                         hint=f"delete results/runs/baselines_* of this profile and rerun "
                                              f"`make table1 PROFILE={profile.name}` (seconds per run)")
                per_model[name] = _baseline_stats([base[s.name]["baselines"][name] for s in specs], tasks)
            for model, stats in per_model.items():
                for (task, metric), (mean, sd, n) in stats.items():
                    row = {"split": split, "model": model, "duration_s": d, "task": task, "metric": metric,
                           "mean": mean, "sd": sd, "ci_lo": None, "ci_hi": None, "n_folds": n,
                           "paper": paper.TABLE1.get((model, d), {}).get(task, {}).get(metric),
                           "best_baseline": None, "best_baseline_mean": None, "vs_best_baseline": None,
                           "diff": None, "diff_lo": None, "diff_hi": None}
                    if allow_missing:
                        row["missing"] = (split, d, model) in absent
                    if metric in bootstrap.HIGHER_IS_BETTER and mean is not None:
                        row["ci_lo"], row["ci_hi"] = _interval(preds, cells[model], task, metric, profile,
                                                               (split, d, model, task))
                    if model in profile.models and metric in ("acc", "rmse", "mae") and mean is not None:
                        rivals = [(s[(task, metric)][0], b) for b, s in per_model.items()
                                  if b not in profile.models and (task, metric) in s and s[(task, metric)][0] is not None]
                        if rivals:
                            best = max(rivals) if higher_is_better(metric) else min(rivals)
                            c = _comparison(preds, cells[model], cells[best[1]], task, metric, profile,
                                            (split, d, model, best[1]))
                            row.update(best_baseline=best[1], best_baseline_mean=best[0], vs_best_baseline=c["verdict"],
                                       diff=c["diff"], diff_lo=c["lo"], diff_hi=c["hi"])
                    rows.append(row)
    return pd.DataFrame(rows)


def claims_frame(profile: profiles.Profile, results_dir: Path, allow_missing: bool = False,
                 preds: "RunPredictions | None" = None) -> pd.DataFrame:
    """The paper's Table 1 claims, each decided by a paired bootstrap over the test vehicles.

    Rows: ``claim`` (TMMOE vs LSTM at each D; TMMOE at 6 s vs 3 s and vs
    9 s), split, task, metric, the two values ``a`` and ``b``, ``diff``
    with its 95 % interval ``lo``/``hi``, and the ``verdict`` for the first
    of the pair (better / worse / not resolved).
    """
    preds = RunPredictions(results_dir) if preds is None else preds
    rows = []
    for split in profile.splits:
        pairs = []
        if {"tmmoe", "lstm"} <= set(profile.models):
            pairs += [(f"TMMOE vs LSTM at {d} s", ("tmmoe", d), ("lstm", d)) for d in profile.durations]
        if 6 in profile.durations and "tmmoe" in profile.models:
            pairs += [(f"TMMOE 6 s vs {d} s", ("tmmoe", 6), ("tmmoe", d)) for d in profile.durations if d != 6]
        if {"tmmoe-cv", "lstm-cv"} <= set(profile.models):     # the same comparison within the extension
            pairs += [(f"TMMOE-CV vs LSTM-CV at {d} s", ("tmmoe-cv", d), ("lstm-cv", d)) for d in profile.durations]
        for claim, (ma, da), (mb, db) in pairs:
            if allow_missing and not all(s.path(results_dir).exists() for s in
                                         model_specs(profile, ma, da, split) + model_specs(profile, mb, db, split)):
                continue
            for task, metric in (("intent", "acc"), ("lon", "rmse"), ("lat", "rmse")):
                c = _comparison(preds, (model_specs(profile, ma, da, split), None),
                                (model_specs(profile, mb, db, split), None), task, metric, profile,
                                (split, claim, task))
                rows.append({"split": split, "claim": claim, "task": task, "metric": metric, **c})
    return pd.DataFrame(rows, columns=["split", "claim", "task", "metric", "a", "b", "diff", "lo", "hi",
                                       "vehicles", "verdict"])


def table2_frame(profile: profiles.Profile, results_dir: Path, allow_missing: bool = False,
                 preds: "RunPredictions | None" = None) -> pd.DataFrame:
    """Long-form Table 2: one row per (split, removed group, task, metric).

    ``removing`` is the paired-bootstrap verdict of the reduced model against
    the full TMMOE on the same test vehicles: ``worse`` means removing the
    group hurts, as the paper claims.
    """
    preds = RunPredictions(results_dir) if preds is None else preds
    runs = preds.runs(plan.table2_runs(profile), profile, allow_missing)
    d = plan.TABLE2_DURATION
    absent = set()
    rows = []
    for split in profile.table2_splits:
        stats, cells = {}, {}
        for drop in ("none",) + profiles.DROPS:
            specs = model_specs(profile, "tmmoe", d, split, None if drop == "none" else drop)
            cells[drop] = (specs, None)
            if any(s.name not in runs for s in specs):
                stats[drop] = {key: MISSING for key in model_keys()}
                absent.add((split, drop))
                continue
            folds = [model_values(runs[s.name]) for s in specs]
            stats[drop] = {key: summarise([fv.get(key) for fv in folds]) for key in folds[0]}
        for drop, s in stats.items():
            for (task, metric), (mean, sd, n) in s.items():
                full = stats["none"].get((task, metric), MISSING)[0]
                change = None if mean is None or full is None else rounded(mean - full)
                row = {"split": split, "removed": drop, "duration_s": d, "task": task, "metric": metric,
                       "mean": mean, "sd": sd, "ci_lo": None, "ci_hi": None, "n_folds": n,
                       "paper": paper.TABLE2[drop].get(task, {}).get(metric), "change_vs_full": change,
                       "change_lo": None, "change_hi": None, "removing": None}
                if allow_missing:
                    row["missing"] = (split, drop) in absent
                if metric in bootstrap.HIGHER_IS_BETTER and mean is not None:
                    row["ci_lo"], row["ci_hi"] = _interval(preds, cells[drop], task, metric, profile,
                                                           (split, drop, task))
                    if drop != "none" and (split, "none") not in absent:
                        c = _comparison(preds, cells[drop], cells["none"], task, metric, profile, (split, drop, task))
                        row.update(change_lo=c["lo"], change_hi=c["hi"], removing=c["verdict"])
                rows.append(row)
    return pd.DataFrame(rows)


def write_timings(specs: list[plan.RunSpec], path: Path) -> pd.DataFrame:
    """``path`` (e.g. ``RESULTS_DIR/table1.timings.csv``): wall time of each model run; returns the rows."""
    rows = []
    for s in specs:
        p = s.path(path.parent).with_name(s.name + ".timing.json")
        if p.exists():
            t = read_run(p)
            rows.append({"run": s.name, "wall_s": t["wall_s"], "epochs": len(t["epoch_s"])})
    frame = pd.DataFrame(rows, columns=["run", "wall_s", "epochs"])
    io.write_csv(path, frame)
    return frame
