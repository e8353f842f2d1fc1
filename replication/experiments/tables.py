"""Table 1 and Table 2 from the run files (``tmmoe table1`` / ``tmmoe table2``).

    tmmoe table1 --profile fast --results-dir results   # results/table1.{csv,md}
    tmmoe table2 --profile fast --results-dir results   # results/table2.{csv,md}

The cells are collected by :mod:`.collect` (the mean and sample standard
deviation over the folds, the paper's value beside it); this module renders
them. Both splits are reported side by side, the
non-deep baselines are extra rows, and the Markdown says for each deep model
whether it beats the best baseline and whether the paper's claims (TMMOE beats
LSTM, 6 s is best, removing a feature group hurts) hold on this data.

The CSV and Markdown files hold no wall times, so identical runs give
byte-identical tables; run times go to ``RESULTS_DIR/table{1,2}.timings.csv``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from replication import config, extension, io, profiles, versions
from replication.errors import InputError
from replication.experiments.collect import (BASELINE_TASKS, TASK_METRICS, RunPredictions, baseline_tasks, claims_frame,
                                             is_missing, table1_frame, table2_frame, write_timings)
from replication.experiments.provenance import provenance_note
from replication.scheduling import plan


TASK_LABEL = {"intent": "Inte", "lon": "Lon", "lat": "Lat"}


METRIC_LABEL = {"acc": "Acc", "rmse": "RMSE", "mae": "MAE"}


MODEL_LABEL = {"tmmoe": "TMMOE", "lstm": "LSTM", "constant_velocity": "Constant velocity",
               "constant_acceleration": "Constant acceleration", "ridge": "Ridge (last step)",
               "kalman_cv": "Kalman filter, constant velocity", "kalman_ca": "Kalman filter, constant acceleration",
               "idm": "IDM car following", "majority": "Majority class",
               "logistic_regression": "Logistic regression (last step)",
               # not the paper's (docs/extension.md)
               **{m: e.label for m, e in extension.EXTENSIONS.items()},
               "constant_velocity_fit": "Constant velocity, trailing fit",
               "constant_acceleration_fit": "Constant acceleration, trailing fit"}


ALARM_BASELINES = ("logistic_regression",)
"""Intention baselines of the anticipation table (the majority class never predicts a lane change)."""


SPLIT_LABEL = {"random": "random split over samples (the paper's)",
               "vehicle": "vehicle-level split (all windows of a vehicle on one side)"}


DROP_LABEL = {"none": "None (full TMMOE)", "coupling": "Coupling degree", "conflict": "Conflict indicator"}


def _fmt(mean, sd, digits=4, lo=None, hi=None) -> str:
    if is_missing(mean):
        return "n/a"
    text = f"{mean:.{digits}f}" + ("" if is_missing(sd) else f" ± {sd:.{digits}f}")
    if not is_missing(lo):
        text += f" [{lo:.{digits}f}, {hi:.{digits}f}]"
    return text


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


def table1_markdown(frame: pd.DataFrame, profile: profiles.Profile, notes: list[str] = ()) -> str:
    durations = profile.durations
    title = f"# Table 1: model performance comparison (profile `{profile.name}`)"
    if set(profile.models) & set(profiles.EXTENSION_MODELS):
        title += ", with the extension models (not the paper's; docs/extension.md)"
    lines = [title, "", _protocol_note(profile), ""]
    if notes:
        lines += list(notes) + [""]
    header = "| Model | Task | " + " | ".join(f"{d} s {METRIC_LABEL[m]}" for d in durations
                                             for m in ("acc", "rmse", "mae")) + " |"
    for split in profile.splits:
        f = frame[frame.split == split]
        lines += [f"## {SPLIT_LABEL[split].capitalize()}", "", header,
                  "|" + "---|" * (2 + 3 * len(durations))]
        rows = baseline_tasks(profile)
        for model in list(profile.models) + list(rows):
            tasks = ("intent", "lon", "lat") if model in profile.models else rows[model]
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
                    if is_missing(r["vs_best_baseline"]):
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


def claims_markdown(claims: pd.DataFrame, profile: profiles.Profile) -> str:
    extension_only = not set(profile.models) & set(profiles.MODELS)
    lines = ["## The paper's comparison within the extension" if extension_only else "## The paper's claims on this data", "",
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
                if not is_missing(r["removing"]):
                    parts.append(f"{TASK_LABEL[task]} {METRIC_LABEL[m]} {r['removing']} ({r['change_vs_full']:+.4f} "
                                 f"[{r['change_lo']:+.4f}, {r['change_hi']:+.4f}])")
            lines.append(f"* without the {DROP_LABEL[drop].lower()}: " + ("; ".join(parts) or "missing"))
        lines.append("")
    return "\n".join(lines)


def configure_parser(parser: argparse.ArgumentParser, table: str = "table1") -> None:
    parser.set_defaults(table=table)
    profiles.add_argument(parser)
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


DEEP_MODELS = {m: "model" for m in profiles.ALL_MODELS}


INTENT_SOURCES = {**DEEP_MODELS, **{m: "baselines" for m in ALARM_BASELINES}}


def evaluation_tables(profile: profiles.Profile, results_dir: Path, data_dir: Path, notes: list[str],
                      preds: RunPredictions | None = None) -> dict[str, str | pd.DataFrame]:
    """The field's evaluation beside Table 1 (:mod:`.horizons`, :mod:`.anticipation`): file name -> content."""
    from replication.experiments import anticipation, horizons

    sources = {**DEEP_MODELS, **{m: "baselines" for m, t in baseline_tasks(profile).items() if "lon" in t}}
    models = {m: k for m, k in sources.items() if k == "baselines" or m in profile.models}
    preds = RunPredictions(results_dir) if preds is None else preds
    per_horizon = horizons.horizons_frame(profile, results_dir, models, preds)
    intent = {m: k for m, k in INTENT_SOURCES.items() if k == "baselines" or m in profile.models}
    table, curve = anticipation.anticipation_frames(profile, results_dir, data_dir, intent, preds)
    md_h = horizons.horizons_markdown(per_horizon, profile, MODEL_LABEL, SPLIT_LABEL, notes)
    md_a = anticipation.anticipation_markdown(table, profile, MODEL_LABEL, SPLIT_LABEL, notes)
    return {"horizons.csv": per_horizon, "horizons.md": md_h, "anticipation.csv": table,
            "anticipation_curve.csv": curve, "anticipation.md": md_a}


def command(args: argparse.Namespace) -> int:
    """``tmmoe table1`` / ``tmmoe table2``: the parsed arguments handed to :func:`make_table`."""
    return make_table(args.table, profiles.get_profile(args.profile), results_dir=args.results_dir,
                      data_dir=getattr(args, "data_dir", None),
                      allow_missing=args.allow_missing, quiet=args.quiet)


def make_table(table: str, profile: profiles.Profile, *, results_dir: str | Path | None = None,
               data_dir: str | Path | None = None, allow_missing: bool = False, quiet: bool = False) -> int:
    """Table 1 (with the claims, the errors at fixed horizons and the anticipation) or Table 2 of a
    profile's runs, written to ``results_dir`` (``table1.{csv,md}`` ... ; ``None``: the profile's).

    Args:
        table: ``table1`` or ``table2``. profile: the protocol.
        data_dir: Table 1's data (the anticipation reads the events and the road; ``None``: the profile's).
        allow_missing: with runs missing, print the partial table instead of an error, and write nothing.
        quiet: write the files without printing the tables.

    Returns:
        0 (the command's exit code).
    """
    results_dir = Path(profiles.default_dir("results", profile) if results_dir is None else results_dir)
    if table == "table1" and data_dir is None:
        data_dir = profiles.default_dir("data", profile)
    if table not in ("table1", "table2"):
        raise InputError(f"unknown table '{table}'", hint="use table1 or table2")
    needed = plan.table1_runs(profile) + plan.baseline_runs(profile) if table == "table1" \
        else plan.table2_runs(profile)
    absent = [s for s in needed if not s.path(results_dir).exists()]
    partial = bool(absent) and allow_missing
    rendered = versions.environment()
    extra: dict[str, str | pd.DataFrame] = {}
    if table == "table1":
        specs = plan.table1_runs(profile)
        preds = RunPredictions(results_dir)     # each predictions file read and checked once for all tables
        frame = table1_frame(profile, results_dir, partial, preds)
        claims = claims_frame(profile, results_dir, partial, preds)
        present = [s for s in specs if s.path(results_dir).exists()] if partial else specs
        everything = present + [s for s in plan.baseline_runs(profile) if s.path(results_dir).exists()]
        provenance = provenance_note(preds.runs(everything, profile), rendered) if everything else []
        notes = (provenance + training_notes(preds.runs(present, profile), present)) if present else []
        md = "\n".join([table1_markdown(frame, profile, notes), claims_markdown(claims, profile)])
        if not partial:
            extra = evaluation_tables(profile, results_dir, Path(data_dir), provenance, preds)
    else:
        preds = RunPredictions(results_dir)
        frame = table2_frame(profile, results_dir, partial, preds)
        specs = plan.table2_runs(profile)
        present = [s for s in specs if s.path(results_dir).exists()]
        md = table2_markdown(frame, profile, provenance_note(preds.runs(present, profile), rendered)
                             if present else [])
    if partial:
        print(f"PARTIAL: {len(absent)} of {len(needed)} runs are missing; their cells read \"missing\" "
              f"(nothing written; `tmmoe status --profile {profile.name}` shows the progress)\n")
        print(md)
        return 0
    io.write_csv(results_dir / f"{table}.csv", frame)
    io.write_text(results_dir / f"{table}.md", md)
    if table == "table1":
        io.write_csv(results_dir / "table1_claims.csv", claims)
        for name, content in extra.items():
            (io.write_csv if name.endswith(".csv") else io.write_text)(results_dir / name, content)
    timing_path = results_dir / f"{table}.timings.csv"
    timings = write_timings(specs, timing_path)
    if not quiet:
        print(md)
        for name, content in extra.items():
            if name.endswith(".md"):
                print(content)
    also = f" and {', '.join(n for n in extra)}" if extra else ""
    print(f"wrote {results_dir / table}.csv and .md{also}; its {len(timings)} model runs took "
          f"{timings['wall_s'].sum():.0f} s of run wall time in all (per run: {timing_path})")
    return 0
