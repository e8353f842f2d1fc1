"""What the inputs' look-ahead is worth, per model (``tmmoe lookahead``, ``make lookahead``).

    make table1 && make table1 PROFILE=fast-causal && make lookahead   # results/lookahead.{csv,md}
    tmmoe lookahead --profile fast       # the same: fast against its causal twin, fast-causal

The paper smooths its trajectories with a centred filter, so a window's last
observed position, velocity and acceleration use frames up to 0.43 s after the
window end (docs/deviations.md, "Causal inputs"); the LCD start that defines
the intention label is read off the same centred lateral velocity. The causal
twin of a profile (:func:`replication.profiles.causal`) trains and
evaluates the same models on the same windows, labels and targets with inputs
from the past only. This module sets the two Table 1s side by side from their
saved test-set predictions (no retraining): for every model and baseline, D,
split and task, the paper-input value, the causal value, and the difference
causal minus paper with its 95 % paired bootstrap interval over the test
vehicles (:func:`replication.experiments.bootstrap.compare`; the same vehicles
are drawn for both, since both runs score the same test windows).

A positive RMSE difference (a negative accuracy difference) is what the
look-ahead was worth to the model: the error it adds when the model sees only
the past.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from replication import config, io, profiles, versions
from replication.errors import InputError
from replication.experiments import bootstrap, collect, provenance, tables
from replication.experiments.metrics import rounded
from replication.scheduling import plan

METRICS = (("intent", "acc"), ("lon", "rmse"), ("lat", "rmse"))
"""The Table 1 metrics compared: intention accuracy, lon and lat RMSE over the 3 s horizon."""


def _cells(profile: profiles.Profile) -> list[tuple[str, str, str]]:
    """(model, source kind, task) of every row: the deep models' three tasks, then each baseline's."""
    rows = [(m, "model", t) for m in profile.models for t, _ in METRICS]
    rows += [(m, "baselines", t) for m, tasks in collect.BASELINE_TASKS.items()
             for t in tasks if t != "intent" or m != "majority"]
    return rows


def _specs(kind: str, model: str, profile: profiles.Profile, d: int, split: str) -> list[plan.RunSpec]:
    if kind == "model":
        return collect.model_specs(profile, model, d, split)
    return collect.baseline_specs(profile, d, split)


def _same_windows(a, b, spec: plan.RunSpec, causal_dir: Path) -> None:
    for pa, pb in zip(a, b):
        if not (np.array_equal(pa.keys, pb.keys) and np.array_equal(pa.truth, pb.truth)):
            raise InputError("the causal run's test windows or truths are not the paper run's",
                             path=spec.files(causal_dir).predictions, column="recording/car_id/*_true",
                             hint="make both Table 1s from the same data (`make table1` and "
                                  "`make table1 PROFILE=<profile>-causal` on one DATA_DIR)")


def lookahead_frame(paper: profiles.Profile, paper_dir: Path, causal: profiles.Profile,
                    causal_dir: Path, verified: dict[str, set] | None = None) -> pd.DataFrame:
    """One row per (split, model, D, task): the paper-input and causal values and causal minus paper.

    Columns: ``paper``, ``causal`` (the metric of each cell, mean over its folds), ``diff`` with its 95 %
    paired bootstrap interval ``lo``/``hi`` and ``verdict`` (``worse``: causal inputs cost the model,
    ``better``: they help, ``not resolved``: the interval holds 0). ``verified``: per profile name, the runs
    whose files are checked already.
    """
    verified = verified or {}
    paper_preds = collect.RunPredictions(paper_dir, verified.get(paper.name, ()))
    causal_preds = collect.RunPredictions(causal_dir, verified.get(causal.name, ()))
    rows = []
    for split in paper.splits:
        for model, kind, task in _cells(paper):
            metric = dict(METRICS)[task]
            for d in paper.durations:
                sa, sc = _specs(kind, model, paper, d, split), _specs(kind, model, causal, d, split)
                sub = None if kind == "model" else model
                a, c = paper_preds.cell(sa, task, sub), causal_preds.cell(sc, task, sub)
                _same_windows(a, c, sc[0], causal_dir)
                cmp = bootstrap.compare(c, a, metric, paper.bootstrap, ("lookahead", model, task, d, split))
                rows.append({"split": split, "model": model, "duration_s": d, "task": task, "metric": metric,
                             "paper": rounded(cmp["b"]), "causal": rounded(cmp["a"]), "diff": rounded(cmp["diff"]),
                             "lo": rounded(cmp["lo"]), "hi": rounded(cmp["hi"]), "verdict": cmp["verdict"],
                             "vehicles": cmp["vehicles"]})
    return pd.DataFrame(rows)


def lookahead_markdown(frame: pd.DataFrame, paper: profiles.Profile, causal: profiles.Profile,
                       notes: list[str] = ()) -> str:
    lines = [f"# What the look-ahead is worth: profile `{paper.name}` against `{causal.name}`", "",
             "The same models, windows, labels and targets; the paper's inputs (centred smoothing, up to 0.43 s "
             "past the window end) against causal inputs (frames up to the window end only). Each cell: paper "
             "-> causal, and causal minus paper with its 95 % paired bootstrap interval over the test vehicles "
             f"({paper.bootstrap} resamples); worse: causal inputs cost the model, better: they help, "
             "not resolved: the interval holds 0. Acc: intention accuracy; RMSE in metres over the 3 s horizon.",
             ""]
    if notes:
        lines += list(notes) + [""]
    durations = paper.durations
    for split in paper.splits:
        f = frame[frame.split == split]
        lines += [f"## {tables.SPLIT_LABEL[split].capitalize()}", "",
                  "| Model | Task | " + " | ".join(f"{d} s" for d in durations) + " |",
                  "|" + "---|" * (2 + len(durations))]
        previous = None
        for model, _, task in _cells(paper):
            cells = []
            for d in durations:
                r = f[(f.model == model) & (f.duration_s == d) & (f.task == task)].iloc[0]
                cells.append(f"{r.paper:.4f} -> {r.causal:.4f}: {r.verdict} ({r['diff']:+.4f} "
                             f"[{r.lo:+.4f}, {r.hi:+.4f}])")
            label = tables.MODEL_LABEL[model] if model != previous else ""
            previous = model
            lines.append(f"| {label} | {tables.TASK_LABEL[task]} {tables.METRIC_LABEL[dict(METRICS)[task]]} | "
                         + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--profile", default="fast",
                        help="the paper-input profile; its causal twin is <profile>-causal (default fast)")
    parser.add_argument("--results-dir", default=None,
                        help="the paper-input profile's results (default: the profile's, RESULTS_DIR if set)")
    parser.add_argument("--causal-results-dir", default=None,
                        help="the causal twin's results (default: its profile's directory, results/<profile>-causal)")
    parser.add_argument("--out-dir", default=None, help="where lookahead.{csv,md} go (default --results-dir)")


def command(args: argparse.Namespace) -> int:
    """``tmmoe lookahead``: the parsed arguments handed to :func:`write_lookahead`."""
    write_lookahead(profiles.get_profile(args.profile), results_dir=args.results_dir, causal_results_dir=args.causal_results_dir,
                    out_dir=args.out_dir)
    return 0


def write_lookahead(profile: profiles.Profile = profiles.FAST, *, results_dir: str | Path | None = None,
                    causal_results_dir: str | Path | None = None, out_dir: str | Path | None = None) -> Path:
    """``lookahead.{csv,md}``: the Table 1 of ``profile`` (paper inputs) against its causal twin's, from both
    tables' saved predictions; returns the Markdown file.

    Args:
        profile: the paper-input profile (its twin is ``<profile>-causal``).
        results_dir: its results (``None``: the profile's). causal_results_dir: the twin's (``None``: its
            profile's). out_dir: where the files go (``None``: ``results_dir``).
    """
    paper = profile
    if paper.inputs != "paper":
        raise InputError(f"profile '{paper.name}' already has causal inputs", column="--profile",
                         hint="name the paper-input profile (e.g. fast); its causal twin is found from it")
    causal = profiles.get_profile(paper.name + profiles.CAUSAL_SUFFIX)
    paper_dir = Path(profiles.default_dir("results", paper) if results_dir is None else results_dir)
    # not RESULTS_DIR, which names the paper-input profile's directory
    causal_dir = Path(causal_results_dir) if causal_results_dir else \
        config.ROOT / profiles.default_dirs(causal)["results"]
    runs, verified = {}, {}
    for prof, where in ((paper, paper_dir), (causal, causal_dir)):
        read = collect.read_runs(plan.table1_runs(prof) + plan.baseline_runs(prof), where, prof)
        verified[prof.name] = set(read)
        runs.update({f"{prof.name}/{k}": v for k, v in read.items()})
    notes = provenance.provenance_note(runs, versions.environment())
    frame = lookahead_frame(paper, paper_dir, causal, causal_dir, verified)
    out = Path(out_dir) if out_dir else paper_dir
    md = lookahead_markdown(frame, paper, causal, notes)
    io.write_csv(out / "lookahead.csv", frame)
    io.write_text(out / "lookahead.md", md)
    print(md)
    print(f"wrote {out / 'lookahead.csv'} and lookahead.md")
    return out / "lookahead.md"
