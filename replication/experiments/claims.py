"""The paper's claims on several trained models per cell (``tmmoe claims``, docs/claims.md).

A cell (D, split, inputs) holds one model per fold; each fold has its own
fitting and validation part and its own seed, and every fold is tested on the
same held-out test set. A claim compares two cells fold by fold (fold k of
the one against fold k of the other) on the test vehicles both hold, with a
two-level bootstrap (:func:`two_level`): each resample draws the folds with
replacement, then the test vehicles with replacement (all windows of a drawn
vehicle together), and averages the drawn folds' paired differences. The
first level carries the training's variance (another partition, another
seed), the second the test set's. A claim is ``supported`` where the 95 %
interval excludes 0 in the paper's direction, ``contradicted`` where it
excludes 0 in the other, else ``not resolved``.

    tmmoe claims                      # results/claims/claims.{csv,md}
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from replication import config, io, paper, profiles, versions
from replication.errors import InputError
from replication.experiments import bootstrap
from replication.experiments.collect import RunPredictions, read_runs
from replication.experiments.metrics import rounded
from replication.experiments.provenance import provenance_note
from replication.scheduling import plan

TASKS = (("intent", "acc"), ("lon", "rmse"), ("lat", "rmse"))
LABEL = {"intent": "Intention Acc", "lon": "Lon RMSE (m)", "lat": "Lat RMSE (m)"}
MODEL = {"tmmoe": "TMMOE", "lstm": "LSTM"}


def two_level(a: list[bootstrap.Predictions], b: list[bootstrap.Predictions], metric: str,
              resamples: int = 1000, label: object = "") -> dict:
    """Fold-paired difference ``metric(a_k) - metric(b_k)``, averaged over the folds, and its
    two-level bootstrap interval (folds, then test vehicles).

    Args:
        a, b: the runs of two cells, fold k of ``a`` paired with fold k of ``b``.

    Returns:
        ``{"diff", "lo", "hi", "per_fold", "vehicles", "folds"}``: the mean paired difference on
        the vehicles every run holds, its 95 % percentile interval, and each fold's difference.
    """
    if len(a) != len(b) or not a:
        raise ValueError(f"fold-paired cells need the same number of runs ({len(a)} and {len(b)})")
    vehicles = np.unique(np.concatenate([p.keys for p in a]))
    for p in [*a[1:], *b]:
        vehicles = np.intersect1d(vehicles, np.unique(p.keys))
    n = len(a)
    w = bootstrap.weights(len(vehicles), resamples, "two-level", label)   # row 0: every vehicle once
    # Shape: (folds, resamples + 1): the paired difference of each fold under each vehicle resample
    per_fold = np.stack([bootstrap._finish(w @ bootstrap._per_vehicle(pa, metric, vehicles), metric)
                         - bootstrap._finish(w @ bootstrap._per_vehicle(pb, metric, vehicles), metric)
                         for pa, pb in zip(a, b)])
    draws = config.rng("two-level", "folds", n, resamples, label).integers(0, n, size=(resamples, n))
    # Shape: (resamples,): the drawn folds' mean difference under the same resample's vehicle weights
    resampled = per_fold[draws, np.arange(1, resamples + 1)[:, None]].mean(axis=1)
    lo, hi = bootstrap._bounds(resampled)
    return {"diff": float(per_fold[:, 0].mean()), "lo": lo, "hi": hi,
            "per_fold": [float(x) for x in per_fold[:, 0]], "vehicles": int(len(vehicles)), "folds": n}


def verdict(lo: float, hi: float, paper_sign: float) -> str:
    """``supported`` when the interval excludes 0 on the paper's side (``paper_sign`` of the
    difference the paper reports), ``contradicted`` on the other, else ``not resolved``."""
    if paper_sign > 0:
        return "supported" if lo > 0 else "contradicted" if hi < 0 else "not resolved"
    return "supported" if hi < 0 else "contradicted" if lo > 0 else "not resolved"


def claim_list(cells: dict[str, tuple]) -> list[tuple]:
    """``(claim, cell key, (model, D), (model, D))`` of every claim the cells allow.

    ``cells``: ``{key: (profile, D, split)}``, e.g. ``{"6 s, random split": (CLAIMS, 6, "random")}``.
    """
    out = []
    for key, (prof, d, split) in cells.items():
        out.append(("TMMOE beats LSTM", key, ("tmmoe", d), ("lstm", d)))
    by_split: dict[tuple, dict[int, str]] = {}
    for key, (prof, d, split) in cells.items():
        by_split.setdefault((prof.name, split), {})[d] = key
    for durations in by_split.values():
        if 6 in durations:
            for d in sorted(durations):
                if d != 6:
                    out.append((f"6 s beats {d} s (TMMOE)", durations[6], ("tmmoe", 6), ("tmmoe", d)))
    return out


def cell_label(prof: profiles.Profile, d: int, split: str) -> str:
    inputs = ", causal inputs" if prof.inputs == "causal" else ""
    return f"{d} s, {split} split{inputs}"


def collect(entries: list[tuple[profiles.Profile, Path]]) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """The cells' summaries and the claims' verdicts from the runs there are.

    Args:
        entries: ``(profile, results_dir)`` pairs (``claims`` and ``claims-causal``).

    Returns:
        ``(cells, claims, runs)``: one row per (cell, model, task) with the mean, sd and n over the
        folds that are done; one row per (claim, cell, task) with the paper's numbers, ours and the
        verdict (``not yet computed`` where a cell lacks a fold); the result of every run read.
    """
    cells, done, runs, preds = {}, {}, {}, {}
    for prof, results_dir in entries:
        preds[prof.name] = RunPredictions(results_dir)
        for d, split in prof.cell_ids:
            key = cell_label(prof, d, split)
            cells[key] = (prof, d, split)
            for model in prof.models:
                specs = [plan.RunSpec("model", d, split, k, model=model) for k in prof.fold_ids]
                present = [s for s in specs if s.path(results_dir).is_file()]
                read = read_runs(present, Path(results_dir), prof)
                preds[prof.name].verified.update(read)
                runs.update({f"{prof.name}/{k}": v for k, v in read.items()})
                done[(key, model)] = (present, len(specs))
    cell_rows = []
    for key, (prof, d, split) in cells.items():
        for model in prof.models:
            present, planned = done[(key, model)]
            for task, metric in TASKS:
                values = [runs[f"{prof.name}/{s.name}"]["test"][task][metric] for s in present]
                cell_rows.append({"cell": key, "model": model, "task": task, "metric": metric, "n": len(values),
                                  "planned": planned, "mean": rounded(np.mean(values)) if values else None,
                                  "sd": rounded(np.std(values, ddof=1)) if len(values) > 1 else None,
                                  "paper": paper.TABLE1.get((model, d), {}).get(task, {}).get(metric)})
    claim_rows = []
    for claim, key, (ma, da), (mb, db) in claim_list(cells):
        prof, _, split = cells[key]
        key_b = next(k for k, (p, d, s) in cells.items() if p is prof and d == db and s == split)
        (sa, na), (sb, nb) = done[(key, ma)], done[(key_b, mb)]
        folds = sorted({s.fold for s in sa} & {s.fold for s in sb})
        for task, metric in TASKS:
            pa = paper.TABLE1[(ma, da)][task][metric]
            pb = paper.TABLE1[(mb, db)][task][metric]
            row = {"claim": claim, "cell": key, "model_a": ma, "cell_b": key_b, "model_b": mb,
                   "task": task, "metric": metric,
                   "paper_a": pa, "paper_b": pb, "n": len(folds), "planned": min(na, nb),
                   "diff": None, "lo": None, "hi": None, "per_fold": None, "vehicles": None,
                   "verdict": "not yet computed"}
            if len(folds) == min(na, nb):
                a = [preds[prof.name].task(s, task) for s in sa if s.fold in folds]
                b = [preds[prof.name].task(s, task) for s in sb if s.fold in folds]
                c = two_level(a, b, metric, prof.bootstrap, (claim, key, task))
                row.update(diff=rounded(c["diff"]), lo=rounded(c["lo"]), hi=rounded(c["hi"]),
                           per_fold=" ".join(f"{x:+.4f}" for x in c["per_fold"]), vehicles=c["vehicles"],
                           verdict=verdict(c["lo"], c["hi"], np.sign(pa - pb)))
            claim_rows.append(row)
    return pd.DataFrame(cell_rows), pd.DataFrame(claim_rows), runs


def _ours(cells: pd.DataFrame, key: str, model: str, task: str) -> str:
    r = cells[(cells.cell == key) & (cells.model == model) & (cells.task == task)].iloc[0]
    if r["n"] == 0:
        return f"none of {r['planned']} done"
    sd = "" if r["sd"] is None or pd.isna(r["sd"]) else f" ± {r['sd']:.4f}"
    return f"{r['mean']:.4f}{sd} (n = {r['n']})"


WORDS = {2: "two", 3: "three", 4: "four", 5: "five"}


def markdown(profile: profiles.Profile, cells: pd.DataFrame, claims: pd.DataFrame, provenance: list[str],
             timings: pd.DataFrame) -> str:
    n = len(profile.fold_ids)
    windows = "every training window" if profile.max_samples is None and profile.window_stride == 1 else \
        f"training windows thinned (stride {profile.window_stride}, at most {profile.max_samples})"
    lines = [f"# The paper's claims on {WORDS.get(n, n)} models per cell", "",
             f"Each cell is {WORDS.get(n, n)} models (folds 0-{n - 1} of a {profile.folds}-fold partition of the "
             "training part, each with its own fitting and validation windows and its own seed; "
             f"{windows}, batch {profile.batch_size}; profile `{profile.name}`), all tested on the same held-out "
             "test set. Ours: mean ± sd over the models that are done "
             "(n). Difference: first minus second, paired by fold, on the test vehicles both hold, with the 95 % "
             "interval of a two-level bootstrap (the folds, then the test vehicles; docs/claims.md). "
             "Supported: the interval excludes 0 in the paper's direction; contradicted: in the other; "
             "not resolved: it holds 0.", ""]
    lines += ["| Claim | Cell | Task | Paper | Ours | Difference [95 %] | Verdict |", "|---|---|---|---|---|---|---|"]
    for r in claims.itertuples():
        ours = f"{_ours(cells, r.cell, r.model_a, r.task)} vs {_ours(cells, r.cell_b, r.model_b, r.task)}"
        diff = "" if r.diff is None or pd.isna(r.diff) else f"{r.diff:+.4f} [{r.lo:+.4f}, {r.hi:+.4f}]"
        lines.append(f"| {r.claim} | {r.cell} | {LABEL[r.task]} | {r.paper_a:g} vs {r.paper_b:g} | {ours} | "
                     f"{diff} | {r.verdict} ({r.n} of {r.planned} models) |")
    lines += [""] + progress_lines(timings) + [""]
    return "\n".join(lines + provenance + [""])


def progress_lines(timings: pd.DataFrame) -> list[str]:
    """What is done and what is left: per cell and model, each fold's wall time (min) or ``-``."""
    done = timings.dropna(subset=["wall_s"])
    lines = [f"Runs done: {len(done)} of {len(timings)}; wall time {done.wall_s.sum() / 3600:.2f} h in all "
             "(one thread per run, on the two cores of the machine that made it, shared with the runs made "
             "beside it; a resumed run counts the time since it resumed; docs/claims.md). Wall time per run "
             "in minutes, by fold (- not yet run):", "",
             "| Cell | TMMOE | LSTM |", "|---|---|---|"]
    for cell, group in timings.groupby("cell", sort=False):
        row = []
        for kind in ("tmmoe", "lstm"):
            g = group[group.kind == kind].sort_values("fold")
            row.append(", ".join("-" if pd.isna(w) else f"{w / 60:.1f}" for w in g.wall_s))
        lines.append(f"| {cell} | " + " | ".join(row) + " |")
    return lines


def timing_frame(entries: list[tuple[profiles.Profile, Path]]) -> pd.DataFrame:
    """One row per planned run of the cells: its cell, kind, fold and wall time (NaN: not done)."""
    rows = []
    for prof, results_dir in entries:
        specs = plan.table1_runs(prof)
        for spec in sorted(specs, key=lambda s: prof.cell_ids.index((s.duration, s.split))):
            files, wall = spec.files(results_dir), None
            if files.result.is_file() and files.timing.is_file():
                wall = io.read_json(files.timing, rebuild=f"the run {spec.name}").get("wall_s")
            rows.append({"cell": cell_label(prof, spec.duration, spec.split), "run": spec.name,
                         "kind": spec.model or "baselines", "fold": spec.fold,
                         "wall_s": np.nan if wall is None else float(wall)})
    return pd.DataFrame(rows, columns=["cell", "run", "kind", "fold", "wall_s"])


def make_claims(profile: profiles.Profile = profiles.CLAIMS, results_dir: str | Path | None = None,
                causal_results_dir: str | Path | None = None, quiet: bool = False) -> int:
    """``results_dir/claims.{csv,md}`` (and ``claims_cells.csv``) from the runs of ``profile`` and its
    causal twin that are done."""
    base = profile
    twin = profiles.get_profile(profile.name + profiles.CAUSAL_SUFFIX)
    results_dir = Path(results_dir or profiles.default_dir("results", base))
    causal_results_dir = Path(causal_results_dir or profiles.default_dir("results", twin))
    entries = [(base, results_dir), (twin, causal_results_dir)]
    cells, claims, runs = collect(entries)
    provenance = provenance_note(runs, versions.environment())   # names the rendering commit with no run done too
    md = markdown(base, cells, claims, provenance, timing_frame(entries))
    io.write_csv(results_dir / "claims_cells.csv", cells)
    io.write_csv(results_dir / "claims.csv", claims)
    io.write_text(results_dir / "claims.md", md)
    if not quiet:
        print(md)
    return 0


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--profile", default="claims", help="claims or claims-smoke (with its -causal twin)")
    parser.add_argument("--results-dir", default=None, help="default: the profile's")
    parser.add_argument("--causal-results-dir", default=None, help="default: the causal twin's")
    parser.add_argument("--quiet", action="store_true")


def command(args: argparse.Namespace) -> int:
    if args.profile.endswith(profiles.CAUSAL_SUFFIX):
        raise InputError(f"name the base profile, not its causal twin '{args.profile}'", column="--profile",
                         hint="use claims or claims-smoke; the causal twin's runs are read beside it")
    return make_claims(profiles.get_profile(args.profile), args.results_dir, args.causal_results_dir, args.quiet)
