"""Whether the extension models reach their goal (``tmmoe extension``; docs/extension.md).

    make table1 PROFILE=fast && make table1 PROFILE=extension    # the runs both sides pair
    tmmoe extension --profile extension      # results/extension/goal.{csv,md}
    tmmoe extension --allow-missing          # the cells that are done; the others named, not yet computed
    tmmoe extension-summary --goal extension results/extension results ...   # every profile on one page

The goal, at every D and split: longitudinal RMSE below ridge's (on the last
step, the best longitudinal baseline of the ``fast`` Table 1), lateral RMSE
no worse than the paper's model the extension is built on, intention accuracy
no worse. Each is a paired bootstrap over the test vehicles (the same test
windows on both sides, checked): *below* means the 95 % interval of the
difference lies under 0, *no worse* that it does not lie above 0. The
extension's runs come from its profile, the paper's models' from the profile
it pairs with (:data:`replication.profiles.PAPER_RUNS_OF`), ridge from the
extension's own baselines runs (the same partition, so the same numbers as
the paper's Table 1).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from replication import extension, io, profiles, versions
from replication.errors import InputError
from replication.experiments import bootstrap
from replication.experiments.collect import RunPredictions, baseline_specs, model_specs
from replication.experiments.metrics import rounded
from replication.experiments.provenance import provenance_note

CHECKS = (("lon", "rmse", "ridge", "below"), ("lon", "rmse", "paper", "below"),
          ("lat", "rmse", "paper", "no worse"), ("intent", "acc", "paper", "no worse"))
"""(task, metric, rival, what the goal asks): ``ridge`` is the ridge baseline, ``paper`` the paper's
network the extension model is built on (TMMOE for ``tmmoe-cv``). Lon against the paper's model is
reported beside the goal (what the path gains), not part of it."""
GOAL = ((0, "below"), (2, "no worse"), (3, "no worse"))
"""The checks of :data:`CHECKS` the goal is made of, by index."""
NOT_YET = "not yet computed"


def _met(verdict: str, asks: str) -> bool:
    """``below``: resolved better; ``no worse``: not resolved worse (the verdicts of :func:`bootstrap.compare`)."""
    return verdict == "better" if asks == "below" else verdict != "worse"


def _same_windows(a: RunPredictions, b: RunPredictions, spec_a, spec_b) -> None:
    x, y = a.arrays(spec_a), b.arrays(spec_b)
    if not all(np.array_equal(x[k], y[k]) for k in ("recording", "car_id", "t_end")):
        raise InputError(f"{spec_a.name} and {spec_b.name} were tested on different windows",
                         path=b.results_dir / "runs" / f"{spec_b.name}.json", column="sample_index",
                         hint="make both profiles' runs from the same `make data`")


def goal_frame(profile: profiles.Profile, results_dir: Path, paper: profiles.Profile,
               paper_dir: Path, allow_missing: bool = False) -> tuple[pd.DataFrame, dict]:
    """One row per (split, D, extension model, check) and the runs read (for the provenance line).

    With ``allow_missing``, a cell that lacks a run gets rows without values, its verdict
    ``not yet computed`` and the missing runs named (``missing``), as the claims table does.
    """
    ext_preds, paper_preds = RunPredictions(results_dir), RunPredictions(paper_dir)
    rows, runs = [], {}
    for split in profile.splits:
        for d in profile.durations:
            if (d, split) not in profile.cell_ids:
                continue
            base = baseline_specs(profile, d, split)
            for model in profile.models:
                ext = extension.EXTENSIONS[model]
                mine, theirs = model_specs(profile, model, d, split), model_specs(paper, ext.base, d, split)
                read = {**ext_preds.runs(mine + base, profile, allow_missing),
                        **paper_preds.runs(theirs, paper, allow_missing)}
                missing = [s.name for s in mine + theirs + base if s.name not in read]
                if missing:
                    rows += [{"split": split, "duration_s": d, "model": model, "task": task, "metric": metric,
                              "rival": "ridge" if rival == "ridge" else ext.base, "asks": asks,
                              "verdict": NOT_YET, "met": None, "missing": " ".join(missing)}
                             for task, metric, rival, asks in CHECKS]
                    continue
                runs.update(read)
                for a, b, c in zip(mine, theirs, base):
                    _same_windows(ext_preds, paper_preds, a, b)
                    _same_windows(ext_preds, ext_preds, a, c)
                for task, metric, rival, asks in CHECKS:
                    other = ext_preds.cell(base, task, "ridge") if rival == "ridge" else paper_preds.cell(theirs, task)
                    c = bootstrap.compare(ext_preds.cell(mine, task), other, metric, profile.bootstrap,
                                          ("goal", split, d, model, task, rival))
                    rows.append({"split": split, "duration_s": d, "model": model, "task": task, "metric": metric,
                                 "rival": "ridge" if rival == "ridge" else ext.base, "asks": asks,
                                 "a": rounded(c["a"]), "b": rounded(c["b"]), "diff": rounded(c["diff"]),
                                 "lo": rounded(c["lo"]), "hi": rounded(c["hi"]), "verdict": c["verdict"],
                                 "met": _met(c["verdict"], asks), "missing": ""})
    return pd.DataFrame(rows), runs


def goal_markdown(frame: pd.DataFrame, profile: profiles.Profile, paper: profiles.Profile, notes: list[str]) -> str:
    inputs = "causal inputs" if profile.inputs == "causal" else "the paper's processing"
    lines = [f"# The extension's goal (profile `{profile.name}` against `{paper.name}`, {inputs})", "",
             *notes, "",
             "The extension models are not the paper's (docs/extension.md). Goal at each D and split: "
             "longitudinal RMSE below ridge's (last step), lateral RMSE and intention accuracy no worse than "
             "the paper's model the extension is built on. Paired bootstrap over the test vehicles "
             f"({profile.bootstrap} resamples), extension minus rival with its 95 % interval: below / better "
             "when the interval excludes 0 on the extension's side, no worse unless it excludes 0 on the "
             "other. Lon vs the paper's model: what the linear path gains (not part of the goal).", "",
             "| D | Split | Model | Lon RMSE vs ridge | Lon RMSE vs the paper's | Lat RMSE vs the paper's "
             "| Acc vs the paper's | Goal |", "|---|---|---|---|---|---|---|---|"]
    held, waiting = [], []
    for (split, d, model), g in frame.groupby(["split", "duration_s", "model"], sort=False):
        label = extension.EXTENSIONS[model].label
        if g.iloc[0].verdict == NOT_YET:
            waiting.append(g.iloc[0].missing.split())
            lines.append(f"| {d} s | {split} | {label} | " + " | ".join(["-"] * len(CHECKS)) + f" | {NOT_YET} |")
            continue
        cells = []
        for task, metric, rival, asks in CHECKS:
            r = g[(g.task == task) & (g.rival == ("ridge" if rival == "ridge" else extension.EXTENSIONS[model].base))]
            r = r.iloc[0]
            cells.append(f"{r.a:.4f} vs {r.b:.4f}, {r['diff']:+.4f} [{r.lo:+.4f}, {r.hi:+.4f}] {r.verdict}")
        met = all(g.iloc[i].met for i, _ in GOAL)
        held.append(met)
        lines.append(f"| {d} s | {split} | {label} | " + " | ".join(cells) + f" | {'holds' if met else 'not met'} |")
    summary = f"The goal holds in {sum(held)} of {len(held)} (D, split, model) cells computed."
    if waiting:
        names = sorted({n for w in waiting for n in w})
        are = "cell is" if len(waiting) == 1 else "cells are"
        summary += f" {len(waiting)} {are} not yet computed; the runs they lack: {', '.join(names)} (`make extension`)."
    return "\n".join(lines + ["", summary, ""])


SUMMARY_CHECK = {("lon", "ridge"): "lon vs ridge", ("lat", "paper"): "lat", ("intent", "paper"): "acc"}
"""The goal's checks (:data:`GOAL`) as the summary names one that fails."""


def summary_cell(g: pd.DataFrame) -> tuple[bool | None, str]:
    """One (D, split, model) cell of the summary: whether the goal holds (``None``: not yet computed) and
    its text, ``holds (lon vs ridge -0.0626)``, ``not met: lat +0.0121 worse`` or ``-``."""
    if g.iloc[0].verdict == NOT_YET:
        return None, "-"
    rows = [g.iloc[i] for i, _ in GOAL]
    failed = [r for r in rows if not r.met]
    shown = failed or rows[:1]
    text = ", ".join(f"{SUMMARY_CHECK[(r.task, 'ridge' if r.rival == 'ridge' else 'paper')]} {r['diff']:+.4f}"
                     + (f" {r.verdict}" if failed else "") for r in shown)
    return (False, f"not met: {text}") if failed else (True, f"holds ({text})")


def summary_markdown(goals: list[tuple[profiles.Profile, pd.DataFrame]], notes: list[str]) -> str:
    """Every extension profile's goal on one page: rows (inputs, D, split), a column per extension model."""
    models = list(dict.fromkeys(m for p, _ in goals for m in p.models))
    lines = ["# Where the extension reaches its goal (every extension model, both processings)", "", *notes, "",
             "The extension models are not the paper's (docs/extension.md): `-cv` adds a constant-velocity path "
             "to both positions, `-cv-lon` to the longitudinal position only. A cell holds when lon RMSE is below "
             "ridge's and lat RMSE and accuracy are no worse than the paper's model the extension is built on "
             "(paired bootstrap over the test vehicles, extension minus rival); it shows lon vs ridge where it "
             "holds and the checks it misses where it does not; - : not yet computed. Every interval: the goal "
             "pages (docs/extension.md).", "",
             "| Inputs | D | Split | " + " | ".join(f"`{m}`" for m in models) + " |",
             "|---|---|---|" + "---|" * len(models)]
    cells: dict[tuple, dict[str, tuple[bool | None, str]]] = {}
    for profile, frame in goals:
        inputs = "causal" if profile.inputs == "causal" else "paper's"
        for (split, d, model), g in frame.groupby(["split", "duration_s", "model"], sort=False):
            cells.setdefault((inputs, split, d), {})[model] = summary_cell(g)
    order = sorted(cells, key=lambda k: (k[0] != "paper's", k[1] != "random", k[2]))
    for inputs, split, d in order:
        row = cells[(inputs, split, d)]
        lines.append(f"| {inputs} | {d} s | {split} | " + " | ".join(row.get(m, (None, "-"))[1] for m in models) + " |")
    # per model, whether the goal holds in each cell computed
    held = {m: [row[m][0] for row in cells.values() if m in row and row[m][0] is not None] for m in models}
    done = sum(len(h) for h in held.values())
    by_model = "; ".join(f"`{m}` {sum(held[m])} of {len(held[m])}" for m in models)
    lines += ["", f"The goal holds in {sum(sum(h) for h in held.values())} of {done} cells computed ({by_model}); "
              f"{sum(len(row) for row in cells.values()) - done} not yet computed.", ""]
    return "\n".join(lines)


def write_summary(goals: list[tuple[str, str | Path, str | Path]], out: str | Path) -> Path:
    """``out`` (Markdown): the goal of each ``(extension profile, its results, the paper's runs' results)``,
    cells without their runs marked not yet computed."""
    frames, runs = [], {}
    for name, results_dir, paper_dir in goals:
        try:
            profile = profiles.get_profile(name)
            paper = profiles.paper_runs_profile(profile)
        except InputError as exc:   # named by the flag this command reads it from
            raise InputError(exc.message, column="--goal", hint=exc.hint) from None
        frame, read = goal_frame(profile, Path(results_dir), paper, Path(paper_dir), allow_missing=True)
        frames.append((profile, frame))
        runs.update({f"{results_dir}:{paper_dir}:{run}": r for run, r in read.items()})
    md = summary_markdown(frames, provenance_note(runs, versions.environment()))
    io.write_text(Path(out), md)
    print(md)
    return Path(out)


def configure_summary_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--goal", nargs=3, action="append", required=True,
                        metavar=("PROFILE", "RESULTS_DIR", "PAPER_RESULTS_DIR"),
                        help="an extension profile, its runs and the runs of the paper's models it pairs with "
                             "(repeat for each profile)")
    parser.add_argument("--out", required=True, help="the Markdown page to write")


def summary_command(args: argparse.Namespace) -> int:
    """``tmmoe extension-summary``: the parsed arguments handed to :func:`write_summary`."""
    write_summary([tuple(g) for g in args.goal], args.out)
    return 0


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--profile", default="extension", help="an extension profile (default extension)")
    parser.add_argument("--results-dir", default=None, help="its runs (default: the profile's)")
    parser.add_argument("--paper-results-dir", default=None,
                        help="the runs of the paper's models it pairs with (default: that profile's)")
    parser.add_argument("--allow-missing", action="store_true",
                        help="decide the cells whose runs are done, the others marked not yet computed")


def command(args: argparse.Namespace) -> int:
    """``tmmoe extension``: the parsed arguments handed to :func:`write_goal`."""
    write_goal(profiles.get_profile(args.profile), results_dir=args.results_dir, paper_dir=args.paper_results_dir,
               allow_missing=args.allow_missing)
    return 0


def write_goal(profile: profiles.Profile, *, results_dir: str | Path | None = None,
               paper_dir: str | Path | None = None, allow_missing: bool = False) -> Path:
    """``goal.{csv,md}`` in the extension profile's results; returns the Markdown file."""
    paper = profiles.paper_runs_profile(profile)
    results_dir = Path(profiles.default_dir("results", profile) if results_dir is None else results_dir)
    paper_dir = Path(profiles.default_dir("results", paper) if paper_dir is None else paper_dir)
    frame, runs = goal_frame(profile, results_dir, paper, paper_dir, allow_missing)
    md = goal_markdown(frame, profile, paper, provenance_note(runs, versions.environment()))
    io.write_csv(results_dir / "goal.csv", frame)
    io.write_text(results_dir / "goal.md", md)
    print(md)
    return results_dir / "goal.md"
