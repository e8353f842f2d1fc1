"""Table 1 and Table 2 from the run files (``tmmoe table1`` / ``tmmoe table2``).

    tmmoe table1 --profile fast --results-dir results   # results/table1.{csv,md}
    tmmoe table2 --profile fast --results-dir results   # results/table2.{csv,md}

Every cell is the mean and the sample standard deviation over the folds of
the profile (each fold's model is evaluated on the same held-out test set),
with the paper's value beside it. Both splits are reported side by side, the
non-deep baselines are extra rows, and the Markdown says for each deep model
whether it beats the best baseline and whether the paper's claims (TMMOE beats
LSTM, 6 s is best, removing a feature group hurts) hold on this data.

The CSV and Markdown files hold no wall times, so identical runs give
byte-identical tables; run times go to ``RESULTS_DIR/table{1,2}.timings.csv``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from replication import config, io, versions
from replication.errors import InputError
from replication.experiments import bootstrap, plan, profiles, splits, verify
from replication.experiments.metrics import rounded

# --- what the paper reports (quoted from its Table 1 and Table 2) -----------
# Table 1 "Model performance comparison": (model, D) -> task -> metric -> value.
PAPER_TABLE1: dict[tuple[str, int], dict[str, dict[str, float]]] = {
    ("tmmoe", 3): {"intent": {"acc": 0.9222}, "lon": {"rmse": 2.5756, "mae": 1.878}, "lat": {"rmse": 0.3067, "mae": 0.2039}},
    ("tmmoe", 6): {"intent": {"acc": 0.9544}, "lon": {"rmse": 2.323, "mae": 1.785}, "lat": {"rmse": 0.2963, "mae": 0.199}},
    ("tmmoe", 9): {"intent": {"acc": 0.9123}, "lon": {"rmse": 3.081, "mae": 2.197}, "lat": {"rmse": 0.415, "mae": 0.362}},
    ("lstm", 3): {"intent": {"acc": 0.8471}, "lon": {"rmse": 7.831, "mae": 5.8726}, "lat": {"rmse": 0.646, "mae": 0.4768}},
    ("lstm", 6): {"intent": {"acc": 0.8796}, "lon": {"rmse": 8.280, "mae": 6.1573}, "lat": {"rmse": 0.6274, "mae": 0.4839}},
    ("lstm", 9): {"intent": {"acc": 0.8931}, "lon": {"rmse": 9.723, "mae": 7.3337}, "lat": {"rmse": 0.645, "mae": 0.4785}},
}
# Table 2 "Evaluation metrics of the TMMOE model when one of the decision
# variables is removed" (D = 6 s); "none" is TMMOE at 6 s from Table 1.
PAPER_TABLE2: dict[str, dict[str, dict[str, float]]] = {
    "none": PAPER_TABLE1[("tmmoe", 6)],
    "coupling": {"intent": {"acc": 0.9157}, "lon": {"rmse": 2.4021, "mae": 2.848}, "lat": {"rmse": 0.2888, "mae": 0.201}},
    "conflict": {"intent": {"acc": 0.8907}, "lon": {"rmse": 3.1512, "mae": 2.592}, "lat": {"rmse": 0.3013, "mae": 0.2041}},
}

TASK_METRICS = (("intent", "acc"), ("lon", "rmse"), ("lon", "mae"), ("lat", "rmse"), ("lat", "mae"))
TASK_LABEL = {"intent": "Inte", "lon": "Lon", "lat": "Lat"}
METRIC_LABEL = {"acc": "Acc", "rmse": "RMSE", "mae": "MAE"}
MODEL_LABEL = {"tmmoe": "TMMOE", "lstm": "LSTM", "constant_velocity": "Constant velocity",
               "constant_acceleration": "Constant acceleration", "ridge": "Ridge (last step)",
               "kalman_cv": "Kalman filter, constant velocity", "kalman_ca": "Kalman filter, constant acceleration",
               "idm": "IDM car following", "majority": "Majority class",
               "logistic_regression": "Logistic regression (last step)"}
BASELINE_TASKS = {"constant_velocity": ("lon", "lat"), "constant_acceleration": ("lon", "lat"),
                  "ridge": ("lon", "lat"), "kalman_cv": ("lon", "lat"), "kalman_ca": ("lon", "lat"),
                  "idm": ("lon",), "majority": ("intent",), "logistic_regression": ("intent",)}
ALARM_BASELINES = ("logistic_regression",)
"""Intention baselines of the anticipation table (the majority class never predicts a lane change)."""
SPLIT_LABEL = {"random": "random split over samples (the paper's)",
               "vehicle": "vehicle-level split (all windows of a vehicle on one side)"}
DROP_LABEL = {"none": "None (full TMMOE)", "coupling": "Coupling degree", "conflict": "Conflict indicator"}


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
    """The test-set predictions of the runs of a table, each file read once.

    ``task(spec, task, model)`` gives a :class:`bootstrap.Predictions` of one
    run's task (``intent``, ``lon``, ``lat``); ``model`` names the baseline
    inside a baselines run.
    """

    def __init__(self, results_dir: Path):
        self.results_dir = Path(results_dir)
        self._files: dict[str, dict[str, np.ndarray]] = {}

    def arrays(self, spec: plan.RunSpec) -> dict[str, np.ndarray]:
        """Every array of the run's ``X.predictions.npz`` (checked against its digest, read once)."""
        if spec.name not in self._files:
            verify.verify_run(spec.path(self.results_dir), model=False)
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


def _missing(x) -> bool:
    return x is None or (isinstance(x, float) and np.isnan(x))


def _fmt(mean, sd, digits=4, lo=None, hi=None) -> str:
    if _missing(mean):
        return "n/a"
    text = f"{mean:.{digits}f}" + ("" if _missing(sd) else f" ± {sd:.{digits}f}")
    if not _missing(lo):
        text += f" [{lo:.{digits}f}, {hi:.{digits}f}]"
    return text


def _interval(preds: "RunPredictions", cell: tuple, task: str, metric: str, profile, label) -> tuple:
    ci = bootstrap.interval(preds.cell(cell[0], task, cell[1]), metric, profile.bootstrap, label)
    return rounded(ci["lo"]), rounded(ci["hi"])


def _comparison(preds: "RunPredictions", a: tuple, b: tuple, task: str, metric: str, profile, label) -> dict:
    """Paired bootstrap of cell ``a`` against cell ``b``; a cell is ``(specs, baseline name or None)``."""
    c = bootstrap.compare(preds.cell(a[0], task, a[1]), preds.cell(b[0], task, b[1]), metric,
                          profile.bootstrap, label)
    return {k: (rounded(v) if isinstance(v, float) else v) for k, v in c.items()}


MISSING = (None, None, 0)


def _model_keys() -> list[tuple[str, str]]:
    """The (task, metric) keys of :func:`model_values`, for a cell whose runs are missing."""
    return list(TASK_METRICS) + [("intent", "macro_f1")] + [("intent", f"auc_{c}") for c in config.INTENT_CLASSES] \
        + [("intent", f"recall_{c}") for c in config.INTENT_CLASSES]


def _model_specs(profile, model, d, split, drop=None) -> list[plan.RunSpec]:
    return [plan.RunSpec("model", d, split, k, model=model, drop=drop) for k in profile.fold_ids]


def _baseline_specs(profile, d, split) -> list[plan.RunSpec]:
    return [plan.RunSpec("baselines", d, split, k) for k in profile.fold_ids]


def _baseline_stats(folds: list[dict], tasks: tuple[str, ...]) -> dict:
    stats = {(task, m): summarise([f[task][m] for f in folds]) for task, m in TASK_METRICS if task in tasks}
    if "intent" in tasks:
        stats[("intent", "macro_f1")] = summarise([f["intent"].get("macro_f1") for f in folds])
        for cls in config.INTENT_CLASSES:
            stats[("intent", f"auc_{cls}")] = summarise([f["intent"]["auc"][cls] for f in folds])
            stats[("intent", f"recall_{cls}")] = summarise([f["intent"].get("recall", {}).get(cls) for f in folds])
    return stats


# --- Table 1 -----------------------------------------------------------------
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
    runs = read_runs(plan.table1_runs(profile), results_dir, profile, allow_missing)
    base = read_runs(plan.baseline_runs(profile), results_dir, profile, allow_missing)
    absent = set()
    preds = RunPredictions(results_dir) if preds is None else preds
    rows = []
    for split in profile.splits:
        for d in profile.durations:
            per_model, cells = {}, {}
            for model in profile.models:
                specs = _model_specs(profile, model, d, split)
                cells[model] = (specs, None)
                if any(s.name not in runs for s in specs):
                    per_model[model] = {key: MISSING for key in _model_keys()}
                    absent.add((split, d, model))
                    continue
                folds = [model_values(runs[s.name]) for s in specs]
                per_model[model] = {key: summarise([f.get(key) for f in folds]) for key in folds[0]}
            for name, tasks in BASELINE_TASKS.items():
                specs = _baseline_specs(profile, d, split)
                cells[name] = (specs, name)
                if any(s.name not in base for s in specs):
                    per_model[name] = {key: MISSING for key in _model_keys() if key[0] in tasks}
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
                           "paper": PAPER_TABLE1.get((model, d), {}).get(task, {}).get(metric),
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


def _cell(df: pd.DataFrame, paper: bool = True) -> str:
    if df.empty:
        return "--"
    r = df.iloc[0]
    if bool(r.get("missing", False)):
        return "missing"
    text = _fmt(r["mean"], r["sd"], lo=r["ci_lo"], hi=r["ci_hi"])
    if paper and pd.notna(r["paper"]):
        text += f" ({r['paper']:g})"
    return text


def _uncertainty_note(profile: profiles.Profile) -> str:
    n = len(profile.fold_ids)
    spread = f"mean ± sd over {n} folds" if n > 1 else "one fold"
    return (f"{spread}; in brackets the 95 % interval of a bootstrap over the test vehicles "
            f"({profile.bootstrap} resamples, all windows of a vehicle drawn together)")


def _protocol_note(profile: profiles.Profile) -> str:
    n = len(profile.fold_ids)
    which = f"{n} of {profile.folds} folds" if n < profile.folds else f"{profile.folds} folds"
    inputs = ("Inputs: the paper's processing (centred smoothing, up to 0.43 s past the window end). "
              if profile.inputs == "paper" else
              "Inputs: causal (every input uses only frames up to the window end; the windows, labels and "
              "targets are the paper's; docs/deviations.md). ")
    return (inputs + f"Test-set metrics on every window of the 20 % test part, {_uncertainty_note(profile)}. "
            f"{which.capitalize()}: each fold's model fits on {profile.folds - 1}/{profile.folds} of the "
            f"80 % training part and is early-stopped / monitored on the other 1/{profile.folds}. "
            "In parentheses: the paper's Table 1 (random split, 10 folds, CitySim freeway-B). Acc: intention "
            "accuracy; RMSE and MAE in metres over the 3 s horizon, of the displacement from the last "
            "observed point (docs/deviations.md).")


def training_notes(runs: dict[str, dict], specs: list[plan.RunSpec]) -> list[str]:
    """How the model runs of a table stopped; the runs that hit the epoch cap, by name."""
    stops = {s.name: runs[s.name].get("training", {}) for s in specs}
    counts: dict[str, int] = {}
    for t in stops.values():
        counts[t.get("stopped", "unknown")] = counts.get(t.get("stopped", "unknown"), 0) + 1
    lines = ["Training: " + ", ".join(f"{n} run(s) {reason}" for reason, n in sorted(counts.items())) +
             " (plateau: early stopping on the validation losses; cap: the epoch limit; fixed: all epochs "
             "without early stopping)."]
    capped = [f"{name} ({t.get('epochs_run')} epochs, {t.get('updates')} updates)"
              for name, t in stops.items() if t.get("stopped") == "cap"]
    if capped:
        lines.append("Stopped on the epoch cap, not on a plateau: " + ", ".join(capped) + ".")
    checked = {name: t["sigmas"] for name, t in stops.items() if "sigmas" in t}
    if checked:
        def ratio(c: dict, task: str) -> str:     # None: the task's training loss rounds to 0
            return "n/a" if c[task]["ratio"] is None else f"{c[task]['ratio']:.2f}"

        off = [f"{name} (" + ", ".join(f"{task} {ratio(c, task)}" for task in ("intent", "lon", "lat")) + ")"
               for name, c in checked.items() if not c["within_tolerance"]]
        ratios = [c[task]["ratio"] for c in checked.values() for task in ("intent", "lon", "lat")
                  if c[task]["ratio"] is not None]
        span = f"{min(ratios):.2f}-{max(ratios):.2f}" if ratios else "n/a"
        zero = sum(c[task]["ratio"] is None for c in checked.values() for task in ("intent", "lon", "lat"))
        lines.append(f"Eq. 16's sigmas at the reported epoch: sigma^2 over its stationary value (the task's "
                     f"training loss, twice it for the intention) {span} over "
                     f"{len(checked)} run(s); " + (f"{len(checked) - len(off)} within 25 %, not: " + ", ".join(off)
                                                   if off else "all within 25 %") + "."
                     + (f" n/a ({zero} task(s)): the stationary value rounds to 0 (the task's training loss at "
                        "that epoch is 0 to six decimals), so no ratio exists." if zero else ""))
    return lines


PROVENANCE = "Made from"
"""The provenance line's opening words: :func:`replication.tools.readme.check_provenance` reads the commits after them."""
RUN_KINDS = {"model": "model runs", "baselines": "baselines runs"}


def _commits_text(envs: list[dict]) -> str:
    commits = sorted({(e.get("git") or {}).get("commit") or "unknown" for e in envs})
    modified = any((e.get("git") or {}).get("code_modified") for e in envs)
    state = "with uncommitted changes under replication/" if modified else "clean checkout"
    return f"{', '.join(f'`{c[:12]}`' for c in commits)} ({state})"


def provenance_note(runs: dict[str, dict], rendered: dict | None = None) -> list[str]:
    """Which code and libraries made a table: the commit(s) of its model runs and of its baselines runs
    (each kind checked against its own code by ``tmmoe readme --check``), the commit that rendered it,
    whether each checkout was clean, Python and the library versions (from each result's ``environment``).

    Args:
        rendered: the ``environment`` of the process writing the table (``None``: not stated).
    """
    by_kind: dict[str, list[dict]] = {}
    for r in runs.values():
        by_kind.setdefault(r.get("run", {}).get("kind", "model"), []).append(r.get("environment") or {})
    envs = [e for group in by_kind.values() for e in group]
    libs: dict[str, set] = {}
    for e in envs:
        for name, version in (e.get("libraries") or {}).items():
            libs.setdefault(name, set()).add(version)
    pythons = sorted({e.get("python") or "unknown" for e in envs})
    lib_text = ", ".join(f"{n} {'/'.join(sorted(v))}" for n, v in libs.items())
    parts = [f"{RUN_KINDS.get(kind, kind)} of commit {_commits_text(group)}" for kind, group in sorted(by_kind.items(),
             key=lambda kv: list(RUN_KINDS).index(kv[0]) if kv[0] in RUN_KINDS else 9)]
    if rendered is not None:
        parts.append(f"rendered at commit {_commits_text([rendered])}")
    return [f"{PROVENANCE} {'; '.join(parts)}; Python {'/'.join(pythons)}" + (f", {lib_text}." if lib_text else ".")]


def table1_markdown(frame: pd.DataFrame, profile: profiles.Profile, notes: list[str] = ()) -> str:
    durations = profile.durations
    lines = [f"# Table 1: model performance comparison (profile `{profile.name}`)", "", _protocol_note(profile), ""]
    if notes:
        lines += list(notes) + [""]
    header = "| Model | Task | " + " | ".join(f"{d} s {METRIC_LABEL[m]}" for d in durations
                                             for m in ("acc", "rmse", "mae")) + " |"
    for split in profile.splits:
        f = frame[frame.split == split]
        lines += [f"## {SPLIT_LABEL[split].capitalize()}", "", header,
                  "|" + "---|" * (2 + 3 * len(durations))]
        for model in list(profile.models) + list(BASELINE_TASKS):
            tasks = ("intent", "lon", "lat") if model in profile.models else BASELINE_TASKS[model]
            for i, task in enumerate(tasks):
                cells = []
                for d in durations:
                    for m in ("acc", "rmse", "mae"):
                        sel = f[(f.model == model) & (f.duration_s == d) & (f.task == task) & (f.metric == m)]
                        cells.append(_cell(sel))
                lines.append(f"| {MODEL_LABEL[model] if i == 0 else ''} | {TASK_LABEL[task]} | " + " | ".join(cells) + " |")
        lines += ["", "Against the best baseline (by mean; paired bootstrap over the test vehicles, deep minus "
                  "baseline with its 95 % interval):", ""]
        for model in profile.models:
            for d in durations:
                parts = []
                for task, m in (("intent", "acc"), ("lon", "rmse"), ("lat", "rmse")):
                    r = f[(f.model == model) & (f.duration_s == d) & (f.task == task) & (f.metric == m)].iloc[0]
                    if _missing(r["vs_best_baseline"]):
                        continue
                    parts.append(f"{TASK_LABEL[task]} {METRIC_LABEL[m]}: {r['vs_best_baseline']} against "
                                 f"{MODEL_LABEL[r['best_baseline']].lower()} ({r['mean']:.4f} vs "
                                 f"{r['best_baseline_mean']:.4f}, {r['diff']:+.4f} [{r['diff_lo']:+.4f}, "
                                 f"{r['diff_hi']:+.4f}])")
                lines.append(f"* {MODEL_LABEL[model]} {d} s: " + ("; ".join(parts) or "missing"))
        lines.append("")
        lines += intention_markdown(f, profile)
    return "\n".join(lines)


def intention_markdown(f: pd.DataFrame, profile: profiles.Profile) -> list[str]:
    """Accuracy, macro-F1 and per-class recall of every intention model of one split."""
    models = list(profile.models) + [m for m, t in BASELINE_TASKS.items() if "intent" in t]
    cols = [("acc", "Acc"), ("macro_f1", "macro-F1")] + [(f"recall_{c}", f"recall {c}") for c in config.INTENT_CLASSES]
    lines = ["Intention on every test window (recall: share of a class's windows predicted as that class):", "",
             "| Model | D | " + " | ".join(label for _, label in cols) + " |", "|" + "---|" * (2 + len(cols))]
    for model in models:
        for d in profile.durations:
            cells = [_cell(f[(f.model == model) & (f.duration_s == d) & (f.task == "intent") & (f.metric == m)],
                           paper=False) for m, _ in cols]
            lines.append(f"| {MODEL_LABEL[model]} | {d} s | " + " | ".join(cells) + " |")
    return lines + [""]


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
        for claim, (ma, da), (mb, db) in pairs:
            if allow_missing and not all(s.path(results_dir).exists() for s in
                                         _model_specs(profile, ma, da, split) + _model_specs(profile, mb, db, split)):
                continue
            for task, metric in (("intent", "acc"), ("lon", "rmse"), ("lat", "rmse")):
                c = _comparison(preds, (_model_specs(profile, ma, da, split), None),
                                (_model_specs(profile, mb, db, split), None), task, metric, profile,
                                (split, claim, task))
                rows.append({"split": split, "claim": claim, "task": task, "metric": metric, **c})
    return pd.DataFrame(rows, columns=["split", "claim", "task", "metric", "a", "b", "diff", "lo", "hi",
                                       "vehicles", "verdict"])


def claims_markdown(claims: pd.DataFrame, profile: profiles.Profile) -> str:
    lines = ["## The paper's claims on this data", "",
             "Paired bootstrap over the test vehicles both runs hold "
             f"({profile.bootstrap} resamples): better / worse when the 95 % interval of the difference "
             "(first minus second) excludes 0, else not resolved.", ""]
    for split in profile.splits:
        c = claims[claims.split == split]
        if c.empty:
            continue
        lines += [f"{SPLIT_LABEL[split].capitalize()}:", ""]
        for claim in dict.fromkeys(c.claim):
            parts = [f"{TASK_LABEL[r.task]} {METRIC_LABEL[r.metric]} {r.verdict} ({r.a:.4f} vs {r.b:.4f}, "
                     f"{r.diff:+.4f} [{r.lo:+.4f}, {r.hi:+.4f}])" for r in c[c.claim == claim].itertuples()]
            lines.append(f"* {claim}: " + "; ".join(parts))
        lines.append("")
    return "\n".join(lines)


# --- Table 2 -----------------------------------------------------------------
def table2_frame(profile: profiles.Profile, results_dir: Path, allow_missing: bool = False) -> pd.DataFrame:
    """Long-form Table 2: one row per (split, removed group, task, metric).

    ``removing`` is the paired-bootstrap verdict of the reduced model against
    the full TMMOE on the same test vehicles: ``worse`` means removing the
    group hurts, as the paper claims.
    """
    runs = read_runs(plan.table2_runs(profile), results_dir, profile, allow_missing)
    preds = RunPredictions(results_dir)
    d = plan.TABLE2_DURATION
    absent = set()
    rows = []
    for split in profile.table2_splits:
        stats, cells = {}, {}
        for drop in ("none",) + profiles.DROPS:
            specs = _model_specs(profile, "tmmoe", d, split, None if drop == "none" else drop)
            cells[drop] = (specs, None)
            if any(s.name not in runs for s in specs):
                stats[drop] = {key: MISSING for key in _model_keys()}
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
                       "paper": PAPER_TABLE2[drop].get(task, {}).get(metric), "change_vs_full": change,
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


def table2_markdown(frame: pd.DataFrame, profile: profiles.Profile, notes: list[str] = ()) -> str:
    lines = [f"# Table 2: TMMOE at 6 s with one decision variable removed (profile `{profile.name}`)", "",
             f"Test-set metrics, {_uncertainty_note(profile)}; in parentheses the paper's Table 2 "
             "(its first row is TMMOE at 6 s from Table 1).", ""]
    if notes:
        lines += list(notes) + [""]
    for split in profile.table2_splits:
        f = frame[frame.split == split]
        lines += [f"## {SPLIT_LABEL[split].capitalize()}", "", "| Remove variable | Task | Acc | RMSE | MAE |",
                  "|---|---|---|---|---|"]
        for drop in ("none",) + profiles.DROPS:
            for i, task in enumerate(("intent", "lon", "lat")):
                cells = [_cell(f[(f.removed == drop) & (f.task == task) & (f.metric == m)]) for m in ("acc", "rmse", "mae")]
                lines.append(f"| {DROP_LABEL[drop] if i == 0 else ''} | {TASK_LABEL[task]} | " + " | ".join(cells) + " |")
        lines += ["", "The paper's claim (removing either variable lowers Acc and raises RMSE and MAE) on this data: "
                  "reduced minus full model with its 95 % paired-bootstrap interval; worse: removing the variable "
                  "hurts, better: it helps, not resolved: the interval holds 0.", ""]
        for drop in profiles.DROPS:
            parts = []
            for task, m in TASK_METRICS:
                r = f[(f.removed == drop) & (f.task == task) & (f.metric == m)].iloc[0]
                if not _missing(r["removing"]):
                    parts.append(f"{TASK_LABEL[task]} {METRIC_LABEL[m]} {r['removing']} ({r['change_vs_full']:+.4f} "
                                 f"[{r['change_lo']:+.4f}, {r['change_hi']:+.4f}])")
            lines.append(f"* without the {DROP_LABEL[drop].lower()}: " + ("; ".join(parts) or "missing"))
        lines.append("")
    return "\n".join(lines)


# --- timings -----------------------------------------------------------------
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


# --- command -------------------------------------------------------------------
def configure_parser(parser: argparse.ArgumentParser, table: str = "table1") -> None:
    parser.set_defaults(table=table)
    parser.add_argument("--profile", default="fast", help="smoke, fast or paper (default fast)")
    parser.add_argument("--results-dir", default=None,
                        help="directory holding runs/ (default: the profile's, RESULTS_DIR if set)")
    if table == "table1":
        parser.add_argument("--data-dir", default=None,
                            help="the runs' data (samples, events.csv, road.json) for the anticipation table "
                                 "(default: the profile's, DATA_DIR if set)")
    parser.add_argument("--quiet", action="store_true", help="write the files without printing the table")
    parser.add_argument("--allow-missing", action="store_true",
                        help="with runs still missing, print the partial table (missing cells marked) "
                             "instead of an error; writes no file")


TRAJECTORY_SOURCES = {"tmmoe": "model", "lstm": "model",
                      **{m: "baselines" for m, t in BASELINE_TASKS.items() if "lon" in t}}
INTENT_SOURCES = {"tmmoe": "model", "lstm": "model", **{m: "baselines" for m in ALARM_BASELINES}}


def evaluation_tables(profile: profiles.Profile, results_dir: Path, data_dir: Path, notes: list[str],
                      preds: RunPredictions | None = None) -> dict[str, str | pd.DataFrame]:
    """The field's evaluation beside Table 1 (:mod:`.horizons`, :mod:`.anticipation`): file name -> content."""
    from replication.experiments import anticipation, horizons

    models = {m: k for m, k in TRAJECTORY_SOURCES.items() if k == "baselines" or m in profile.models}
    preds = RunPredictions(results_dir) if preds is None else preds
    per_horizon = horizons.horizons_frame(profile, results_dir, models, preds)
    intent = {m: k for m, k in INTENT_SOURCES.items() if k == "baselines" or m in profile.models}
    table, curve = anticipation.anticipation_frames(profile, results_dir, data_dir, intent, preds)
    md_h = horizons.horizons_markdown(per_horizon, profile, MODEL_LABEL, SPLIT_LABEL, notes)
    md_a = anticipation.anticipation_markdown(table, profile, MODEL_LABEL, SPLIT_LABEL, notes)
    return {"horizons.csv": per_horizon, "horizons.md": md_h, "anticipation.csv": table,
            "anticipation_curve.csv": curve, "anticipation.md": md_a}


def command(args: argparse.Namespace) -> int:
    profile = profiles.get_profile(args.profile)
    kinds = {"results_dir": "results"} if args.table != "table1" else {"results_dir": "results", "data_dir": "data"}
    profiles.fill_default_dirs(args, **kinds)
    results_dir = Path(args.results_dir)
    if args.table not in ("table1", "table2"):
        raise InputError(f"unknown table '{args.table}'", hint="use table1 or table2")
    needed = plan.table1_runs(profile) + plan.baseline_runs(profile) if args.table == "table1" \
        else plan.table2_runs(profile)
    absent = [s for s in needed if not s.path(results_dir).exists()]
    partial = bool(absent) and args.allow_missing
    rendered = versions.environment()
    extra: dict[str, str | pd.DataFrame] = {}
    if args.table == "table1":
        specs = plan.table1_runs(profile)
        preds = RunPredictions(results_dir)     # each predictions file read and checked once for all tables
        frame = table1_frame(profile, results_dir, partial, preds)
        claims = claims_frame(profile, results_dir, partial, preds)
        present = [s for s in specs if s.path(results_dir).exists()] if partial else specs
        everything = present + [s for s in plan.baseline_runs(profile) if s.path(results_dir).exists()]
        provenance = provenance_note(read_runs(everything, results_dir, profile), rendered) if everything else []
        notes = (provenance + training_notes(read_runs(present, results_dir, profile), present)) if present else []
        md = "\n".join([table1_markdown(frame, profile, notes), claims_markdown(claims, profile)])
        if not partial:
            extra = evaluation_tables(profile, results_dir, Path(args.data_dir), provenance, preds)
    else:
        frame = table2_frame(profile, results_dir, partial)
        specs = plan.table2_runs(profile)
        present = [s for s in specs if s.path(results_dir).exists()]
        md = table2_markdown(frame, profile, provenance_note(read_runs(present, results_dir, profile), rendered)
                             if present else [])
    if partial:
        print(f"PARTIAL: {len(absent)} of {len(needed)} runs are missing; their cells read \"missing\" "
              f"(nothing written; `tmmoe status --profile {profile.name}` shows the progress)\n")
        print(md)
        return 0
    io.write_csv(results_dir / f"{args.table}.csv", frame)
    io.write_text(results_dir / f"{args.table}.md", md)
    if args.table == "table1":
        io.write_csv(results_dir / "table1_claims.csv", claims)
        for name, content in extra.items():
            (io.write_csv if name.endswith(".csv") else io.write_text)(results_dir / name, content)
    timing_path = results_dir / f"{args.table}.timings.csv"
    timings = write_timings(specs, timing_path)
    if not args.quiet:
        print(md)
        for name, content in extra.items():
            if name.endswith(".md"):
                print(content)
    also = f" and {', '.join(n for n in extra)}" if extra else ""
    print(f"wrote {results_dir / args.table}.csv and .md{also}; its {len(timings)} model runs took "
          f"{timings['wall_s'].sum():.0f} s of run wall time in all (per run: {timing_path})")
    return 0
