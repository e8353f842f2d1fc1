"""The record's Table 1 and Table 2 (``tmmoe record``; ``make table1``, ``make table2``; docs/record.md).

The record is the claims runs and the cells they grow by (:mod:`replication.scheduling.record`): three
models per cell (folds 0-2 of a 5-fold partition of the training part, each with its own fitting and
validation part and its own seed, every training window), all tested on the same held-out test set,
and the non-deep baselines fitted per fold on that fold's fitting windows. Every number is on the SUMO
surrogate of Freeway B; the paper's, beside it, are on CitySim.

Each table cell is the mean ± sd over the folds done, with their number n. A verdict is decided on
three models or not at all, with the two-level bootstrap of :func:`replication.experiments.claims.two_level`
(the folds, then the test vehicles), first minus second:

* the paper's claims (TMMOE beats the LSTM; 6 s beats 3 s and 9 s), as in docs/claims.md;
* each network against the best baseline of the task (best by its mean over the three folds), paired by
  fold and test vehicle: ``network better`` where the interval excludes 0 on the network's side,
  ``baseline better`` on the other, else ``not resolved``;
* Table 2: TMMOE without a feature group against the full TMMOE, in the paper's direction.

Before anything is paired, the samples digest that the store recorded for each restored model run is
compared with the local samples file's, which the baselines beside it are fitted on
(:mod:`replication.scheduling.identity`): nothing is paired across different data.

    tmmoe record --table 1        # results/record/table1.{csv,md}
    tmmoe record --table 2        # results/record/table2.{csv,md}
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from replication import config, datafiles, io, paper, profiles, versions
from replication.errors import InputError
from replication.experiments import claims, collect, dataset
from replication.experiments.collect import RunPredictions
from replication.experiments.metrics import rounded
from replication.experiments.provenance import provenance_note
from replication.experiments.tables import DROP_LABEL, MODEL_LABEL
from replication.scheduling import identity, store, verify
from replication.scheduling import record as cells_of
from replication.scheduling.plan import RunSpec

NETWORKS: tuple[str, ...] = cells_of.PAPER_MODELS + (cells_of.OWN_MODEL,)
"""The trained models of the record's rows: the paper's two and the package's own (not the paper's)."""
BASELINES: dict[str, tuple[str, ...]] = {
    task: tuple(name for name, tasks in collect.baseline_tasks(profiles.CLAIMS).items() if task in tasks)
    for task in ("intent", "lon", "lat")}
"""The baselines of each task, in the tables' order."""
COLUMNS = (("intent", "acc"), ("lon", "rmse"), ("lon", "mae"), ("lat", "rmse"), ("lat", "mae"))
TASK_LABEL = {"intent": "Inte", "lon": "Lon", "lat": "Lat"}
METRIC_LABEL = {"acc": "Acc", "rmse": "RMSE", "mae": "MAE"}
HIGHER_IS_BETTER = {"acc": True, "rmse": False, "mae": False}
SECTIONS = ((cells_of.PAPER, "random"), (cells_of.PAPER, "vehicle"), (cells_of.CAUSAL, "vehicle"),
            (cells_of.CAUSAL, "random"))
"""The pages' sections, in order: the paper's processing and split first."""
INPUTS_LABEL = {cells_of.PAPER: "the paper's processing (centred smoothing)",
                cells_of.CAUSAL: "causal inputs (the past only)"}
SPLIT_LABEL = {"random": "random split over windows (the paper's)", "vehicle": "vehicle split"}
OUT_DIR = Path("results") / "record"


def row_label(name: str) -> str:
    if name == cells_of.OWN_MODEL:
        return f"`{name}` (the package's own, not the paper's)"
    return MODEL_LABEL.get(name, name)


def cell_label(prof: str, d: int, split: str) -> str:
    return claims.cell_label(profiles.get_profile(prof), d, split)


def retrain_target(prof: str, d: int, split: str, model: str, drop: str | None = None) -> str:
    """The make command that trains the record group of a cell's runs."""
    for g in cells_of.GROUPS:
        for p, spec in g.runs():
            if (p, spec.duration, spec.split, spec.model or "baselines", spec.drop) == (prof, d, split, model, drop):
                return "make record-runs" if g.key == "claims" else f"make record-runs GROUP={g.key}"
    return "make record-runs"


class Record:
    """Every record run there is, read and checked once: results, test-set predictions and samples digests.

    Args:
        results: ``{profile: results_dir}`` of the record's two profiles.
        store_root: the repository's ``store/`` (the store records hold the model runs' samples digests).
    """

    def __init__(self, results: dict[str, Path], store_root: Path | None = None):
        self.results = {p: Path(d) for p, d in results.items()}
        self.store_root = Path(store_root) if store_root else config.ROOT / "store"
        self.preds = {p: RunPredictions(d) for p, d in self.results.items()}
        self.read: dict[str, dict] = {}
        self.specs: dict[str, RunSpec] = {}
        self._stored: dict[str, dict | None] = {}

    def runs(self, prof: str, spec_of, folds=cells_of.FOLDS) -> list[RunSpec]:
        """The runs of ``prof`` that are done among ``spec_of(fold)`` for every fold."""
        specs = [spec_of(k) for k in folds]
        present = [s for s in specs if s.path(self.results[prof]).is_file()]
        got = self.preds[prof].runs(present, profiles.get_profile(prof))
        self.read.update({f"{prof}/{k}": v for k, v in got.items()})
        self.specs.update({f"{prof}/{s.name}": s for s in present})
        return present

    def model(self, prof: str, d: int, split: str, model: str, drop: str | None = None) -> list[RunSpec]:
        return self.runs(prof, lambda k: RunSpec("model", d, split, k, model=model, drop=drop))

    def baselines(self, prof: str, d: int, split: str) -> list[RunSpec]:
        return self.runs(prof, lambda k: RunSpec("baselines", d, split, k))

    def value(self, prof: str, spec: RunSpec, task: str, metric: str, name: str | None = None) -> float:
        r = self.read[f"{prof}/{spec.name}"]
        return r["test"][task][metric] if spec.kind == "model" else r["baselines"][name][task][metric]

    def predictions(self, prof: str, specs: list[RunSpec], task: str, name: str | None = None):
        return [self.preds[prof].task(s, task, None if s.kind == "model" else name) for s in specs]

    def stored_record(self, prof: str, spec: RunSpec) -> dict | None:
        """The store's record of a run whose result file is the stored one (a run restored from ``store/``),
        else ``None`` (a run trained in this checkout); read and compared once per run."""
        key = f"{prof}/{spec.name}"
        if key not in self._stored:
            directory = self.store_root / prof
            rec = store.read_record(directory, spec.name) if (directory / f"{spec.name}.store.json").is_file() \
                else None
            result = spec.path(self.results[prof])
            same = rec is not None and rec["members"].get(result.name, {}).get("sha256") == verify.sha256(result)
            self._stored[key] = rec if same else None
        return self._stored[key]

    def stored_samples(self, prof: str, spec: RunSpec) -> str | None:
        rec = self.stored_record(prof, spec)
        return ((rec or {}).get("samples") or {}).get("sha256")

    def check_identity(self, prof: str, d: int, split: str, data_dir: Path | None) -> None:
        """Refuse a cell whose restored model runs were made from other samples than ``data_dir``'s, which
        the baselines beside them were fitted on (:mod:`replication.scheduling.identity`)."""
        if data_dir is None:
            return
        path = datafiles.samples_path(data_dir, d, profiles.get_profile(prof).inputs)
        for name in NETWORKS:
            for spec in self.model(prof, d, split, name):
                stored = self.stored_samples(prof, spec)
                local = identity.samples_sha256(path) if stored else None
                if stored and stored != local:
                    raise InputError(f"run {spec.name} was made from other data than the local samples that its "
                                     f"baselines are fitted on (samples {stored[:12]}... against {local[:12]}...)",
                                     path=self.store_root / prof / f"{spec.name}.store.json",
                                     hint=identity.RETRAIN_HINT)


def _summary(values: list[float]) -> dict:
    return {"n": len(values), "mean": rounded(np.mean(values)) if values else None,
            "sd": rounded(np.std(values, ddof=1)) if len(values) > 1 else None}


def _fmt(s: dict, paper_value: float | None = None) -> str:
    if not s["n"]:
        return "-"
    sd = "" if s["sd"] is None else f" ± {s['sd']:.4f}"
    text = f"{s['mean']:.4f}{sd} (n = {s['n']})"
    return text + (f" ({paper_value:g})" if paper_value is not None else "")


def _decided(vs: list[float]) -> bool:
    return len(vs) == len(cells_of.FOLDS)


def table1_frames(rec: Record, data_dir: Path | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``(cells, verdicts)``: one row per (cell, row, task, metric) with mean, sd and n; one row per verdict
    (the paper's claims and every network against the best baseline of each task)."""
    rows, verdicts = [], []
    for prof, d, split in cells_of.CELLS:
        rec.check_identity(prof, d, split, data_dir)
        key = cell_label(prof, d, split)
        nets = {m: rec.model(prof, d, split, m) for m in NETWORKS}
        base = rec.baselines(prof, d, split)
        for task, metric in COLUMNS:
            for m, specs in nets.items():
                rows.append({"cell": key, "profile": prof, "duration": d, "split": split, "row": m, "kind": "model",
                             "task": task, "metric": metric,
                             **_summary([rec.value(prof, s, task, metric) for s in specs]),
                             "paper": paper.TABLE1.get((m, d), {}).get(task, {}).get(metric)})
            for b in BASELINES[task]:
                rows.append({"cell": key, "profile": prof, "duration": d, "split": split, "row": b, "kind": "baseline",
                             "task": task, "metric": metric,
                             **_summary([rec.value(prof, s, task, metric, b) for s in base]), "paper": None})
        # each network against the best baseline of the task (the headline metric of each task)
        for task, metric in claims.TASKS:
            done = {b: [rec.value(prof, s, task, metric, b) for s in base] for b in BASELINES[task]}
            done = {b: v for b, v in done.items() if _decided(v)}
            best = (max if HIGHER_IS_BETTER[metric] else min)(done, key=lambda b: np.mean(done[b])) if done else None
            for m, specs in nets.items():
                row = {"kind": "network vs best baseline", "cell": key, "task": task, "metric": metric,
                       "a": m, "b": best, "n": min(len(specs), len(base)), "diff": None, "lo": None, "hi": None,
                       "per_fold": None, "verdict": "not yet computed", "train": retrain_target(prof, d, split, m),
                       "train_cell": key}
                if best is not None and _decided(specs):
                    c = claims.two_level(rec.predictions(prof, specs, task), rec.predictions(prof, base, task, best),
                                         metric, profiles.get_profile(prof).bootstrap, ("record", key, m, best, task))
                    sign = 1 if HIGHER_IS_BETTER[metric] else -1
                    row.update(diff=rounded(c["diff"]), lo=rounded(c["lo"]), hi=rounded(c["hi"]),
                               per_fold=" ".join(f"{x:+.4f}" for x in c["per_fold"]),
                               verdict={"supported": "network better", "contradicted": "baseline better"}.get(
                                   claims.verdict(c["lo"], c["hi"], sign), "not resolved"))
                verdicts.append(row)
    verdicts = _claim_rows(rec) + verdicts
    return pd.DataFrame(rows), pd.DataFrame(verdicts)


def _claim_rows(rec: Record) -> list[dict]:
    """The paper's claims on every record cell where both sides exist (docs/claims.md)."""
    cells = {cell_label(p, d, s): (profiles.get_profile(p), d, s) for p, d, s in cells_of.CELLS}
    out = []
    for claim, key, (ma, da), (mb, db) in claims.claim_list(cells):
        prof, _, split = cells[key]
        key_b = next(k for k, (p, d, s) in cells.items() if p is prof and d == db and s == split)
        sa, sb = rec.model(prof.name, da, split, ma), rec.model(prof.name, db, split, mb)
        folds = sorted({s.fold for s in sa} & {s.fold for s in sb})
        for task, metric in claims.TASKS:
            pa, pb = paper.TABLE1[(ma, da)][task][metric], paper.TABLE1[(mb, db)][task][metric]
            row = {"kind": "paper's claim", "claim": claim, "cell": key, "cell_b": key_b, "task": task,
                   "metric": metric, "a": ma, "b": mb, "paper_a": pa, "paper_b": pb, "n": len(folds), "diff": None,
                   "lo": None, "hi": None, "per_fold": None, "verdict": "not yet computed",
                   "train": retrain_target(prof.name, da if len(sa) < len(cells_of.FOLDS) else db, split,
                                           ma if len(sa) < len(cells_of.FOLDS) else mb),
                   "train_cell": key if len(sa) < len(cells_of.FOLDS) else key_b}
            if len(folds) == len(cells_of.FOLDS):
                c = claims.two_level(rec.predictions(prof.name, sa, task), rec.predictions(prof.name, sb, task),
                                     metric, prof.bootstrap, (claim, key, task))
                row.update(diff=rounded(c["diff"]), lo=rounded(c["lo"]), hi=rounded(c["hi"]),
                           per_fold=" ".join(f"{x:+.4f}" for x in c["per_fold"]),
                           verdict=claims.verdict(c["lo"], c["hi"], np.sign(pa - pb)))
            out.append(row)
    return out


def table2_frames(rec: Record, data_dir: Path | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``(cells, verdicts)`` of Table 2: TMMOE at 6 s on the random split with every feature, without the
    coupling degree and without the conflict indicators; each removal against the full model."""
    prof, d, split = cells_of.TABLE2_CELL
    key = cell_label(prof, d, split)
    rec.check_identity(prof, d, split, data_dir)
    runs = {drop: rec.model(prof, d, split, "tmmoe", None if drop == "none" else drop)
            for drop in ("none",) + profiles.DROPS}
    rows = [{"drop": drop, "task": task, "metric": metric,
             **_summary([rec.value(prof, s, task, metric) for s in specs]),
             "paper": paper.TABLE2[drop][task][metric]}
            for drop, specs in runs.items() for task, metric in COLUMNS]
    verdicts = []
    for drop in profiles.DROPS:
        for task, metric in COLUMNS:
            pa, pb = paper.TABLE2[drop][task][metric], paper.TABLE2["none"][task][metric]
            row = {"cell": key, "drop": drop, "task": task, "metric": metric, "paper_a": pa, "paper_b": pb,
                   "n": min(len(runs[drop]), len(runs["none"])), "diff": None, "lo": None, "hi": None,
                   "per_fold": None, "verdict": "not yet computed",
                   "train": retrain_target(prof, d, split, "tmmoe", drop)}
            if _decided(runs[drop]) and _decided(runs["none"]):
                c = claims.two_level(rec.predictions(prof, runs[drop], task), rec.predictions(prof, runs["none"], task),
                                     metric, profiles.get_profile(prof).bootstrap, ("table2", drop, task, metric))
                row.update(diff=rounded(c["diff"]), lo=rounded(c["lo"]), hi=rounded(c["hi"]),
                           per_fold=" ".join(f"{x:+.4f}" for x in c["per_fold"]),
                           verdict=claims.verdict(c["lo"], c["hi"], np.sign(pa - pb)))
            verdicts.append(row)
    return pd.DataFrame(rows), pd.DataFrame(verdicts)


HORIZONS_S = (1.0, 2.0, 3.0)
"""The horizons of the record's per-horizon RMSE (s ahead of the window's last step)."""


def horizon_frame(rec: Record) -> pd.DataFrame:
    """RMSE at :data:`HORIZONS_S` of every network and of ridge, per cell: mean ± sd over the folds done."""
    rows = []
    for prof, d, split in cells_of.CELLS:
        key = cell_label(prof, d, split)
        base = rec.baselines(prof, d, split)
        sources = [(m, rec.model(prof, d, split, m), None) for m in NETWORKS] + [("ridge", base, "ridge")]
        for name, specs, baseline in sources:
            for task in ("lon", "lat"):
                for h in HORIZONS_S:
                    step = int(round(h * config.STEP_HZ)) - 1
                    values = []
                    for spec in specs:
                        a = rec.preds[prof].arrays(spec)
                        pred = a[f"{task}_pred"] if baseline is None else a[f"{baseline}_{task}"]
                        values.append(float(np.sqrt(np.mean((pred[:, step] - a[f"{task}_true"][:, step]) ** 2))))
                    rows.append({"cell": key, "row": name, "task": task, "horizon_s": h, **_summary(values)})
    return pd.DataFrame(rows)


def horizon_markdown(frame: pd.DataFrame) -> list[str]:
    """The cells with a network done: RMSE at 1, 2 and 3 s of each network and of ridge (m)."""
    lines = ["## Errors at 1, 2 and 3 s ahead", "",
             "RMSE (m) of the position 1, 2 and 3 s after the window's last step, mean ± sd over the folds "
             "(n); ridge regression on the last step beside the networks.", "",
             "| Cell | Model | Task | " + " | ".join(f"{h:g} s" for h in HORIZONS_S) + " |",
             "|---|---|---|" + "---|" * len(HORIZONS_S)]
    done = set(frame[(frame.row.isin(NETWORKS)) & (frame.n > 0)].cell)
    for cell in dict.fromkeys(frame.cell):
        if cell not in done:
            continue
        for name in list(NETWORKS) + ["ridge"]:
            for task in ("lon", "lat"):
                g = frame[(frame.cell == cell) & (frame.row == name) & (frame.task == task)]
                if not g.n.any():
                    continue
                cols = [_fmt(r) for r in g.sort_values("horizon_s").to_dict("records")]
                lines.append(f"| {cell} | {row_label(name) if name in NETWORKS else MODEL_LABEL['ridge']} | "
                             f"{TASK_LABEL[task]} | " + " | ".join(cols) + " |")
    return lines + [""]


OVERLAP_GAPS_S = (0.1, 0.5)
"""How far apart two windows of one vehicle end (s) for :func:`overlap` to count them as near twins."""


def overlap(data_dir: str | Path, prof: str = cells_of.PAPER, durations=(3, 6, 9), splits=profiles.SPLITS) -> pd.DataFrame:
    """How close the test windows are to training windows: per D, split and fold, the share of test windows
    that have a window of the same vehicle ending at most :data:`OVERLAP_GAPS_S` s from theirs, among the
    fitting windows and among the fitting and validation windows (the training part).

    Two windows of one vehicle whose ends are 0.5 s apart share all but 0.5 s of their history and of their
    3 s future: under the random split a test window is then nearly a training window (docs/record.md).
    """
    profile = profiles.get_profile(prof)
    rows = []
    for d in durations:
        samples = dataset.load_samples(datafiles.samples_path(data_dir, d, profile.inputs))
        keys = samples.keys()
        for split in splits:
            for fold in cells_of.FOLDS:
                # the partition of dataset.prepare, on the samples loaded once
                part = dataset.partition(samples, split, fold, profile.folds, profile.test_fraction,
                                         profile.window_stride, profile.max_samples, seed_label=d)
                test = part.test
                for name, train in (("fitting", part.fit), ("fitting + validation", np.concatenate([part.fit, part.val]))):
                    near = {gap: np.zeros(len(test), bool) for gap in OVERLAP_GAPS_S}
                    order = np.lexsort((samples.t_end[train], keys[train]))
                    tk, tt = keys[train][order], samples.t_end[train][order]
                    lo = np.searchsorted(tk, keys[test], "left")
                    hi = np.searchsorted(tk, keys[test], "right")
                    for i, (a, b) in enumerate(zip(lo, hi)):
                        if a == b:
                            continue
                        gap = np.min(np.abs(tt[a:b] - samples.t_end[test[i]]))
                        for g in OVERLAP_GAPS_S:
                            near[g][i] = gap <= g + 1e-6
                    rows.append({"duration": d, "split": split, "fold": fold, "training": name,
                                 "test_windows": int(len(test)),
                                 **{f"share_{g:g}s": rounded(float(near[g].mean())) for g in OVERLAP_GAPS_S}})
    return pd.DataFrame(rows)


def overlap_markdown(frame: pd.DataFrame) -> list[str]:
    """The overlap as a table: per D and split, the share of test windows with a near twin in training
    (the range over the three folds where they differ)."""
    def share(g: pd.DataFrame, col: str) -> str:
        lo, hi = g[col].min() * 100, g[col].max() * 100
        return f"{lo:.1f} %" if round(lo, 1) == round(hi, 1) else f"{lo:.1f}-{hi:.1f} %"

    cols = [f"share_{g:g}s" for g in OVERLAP_GAPS_S]
    lines = ["| D | Split | Test windows | " + " | ".join(
        f"a fitting window within {g:g} s | a training window within {g:g} s" for g in OVERLAP_GAPS_S) + " |",
        "|---|---|---|" + "---|---|" * len(OVERLAP_GAPS_S)]
    for (d, split), g in frame.groupby(["duration", "split"], sort=True):
        cells = []
        for col in cols:
            cells += [share(g[g.training == "fitting"], col), share(g[g.training == "fitting + validation"], col)]
        lines.append(f"| {d} s | {split} | {int(g.test_windows.iloc[0]):,} | " + " | ".join(cells) + " |")
    return lines


# --- the pages --------------------------------------------------------------------------------------
def _interval(r) -> str:
    return "" if r.diff is None or pd.isna(r.diff) else f"{r.diff:+.4f} [{r.lo:+.4f}, {r.hi:+.4f}]"


def _verdict(r) -> str:
    n = int(r.n)
    if r.verdict == "not yet computed":
        return f"not yet computed ({n} of {len(cells_of.FOLDS)} models; `{r.train}`)"
    return f"{r.verdict} ({n} of {len(cells_of.FOLDS)} models)"


def header(title: str) -> list[str]:
    n = len(cells_of.FOLDS)
    return [f"# {title}", "",
            f"Every number is on the SUMO surrogate of Freeway B (docs/surrogate.md); the paper's, in brackets, are "
            f"on CitySim (random split, 10 folds). Each cell: the mean ± sd over the models that are done (n), "
            f"folds 0-{n - 1} of a 5-fold partition of the training part (each with its own fitting and validation "
            "windows and its own seed; every training window, batch 256; profiles `claims` and `claims-causal`), "
            "all tested on the same held-out test set; each baseline fitted per fold on that fold's fitting "
            "windows. RMSE and MAE in metres over the 3 s horizon. A verdict is decided on three models or not "
            "at all: first minus second, paired by fold on the test vehicles both hold, with the 95 % interval of "
            "a two-level bootstrap (the folds, then the test vehicles; docs/claims.md). docs/record.md says what "
            "the record is and how it grows.", ""]


def _pending(verdicts: pd.DataFrame) -> list[str]:
    """One line per cell and make target whose verdicts have no model yet (instead of a row each)."""
    rows = verdicts[verdicts.n == 0]
    out = {}
    for r in rows.itertuples():
        out.setdefault(r.train, []).append(r.train_cell)
    return [f"* `{target}`: {'; '.join(dict.fromkeys(cells))}" for target, cells in out.items()]


def table1_markdown(frame: pd.DataFrame, verdicts: pd.DataFrame, provenance: list[str], retrain: list[str],
                    overlap_lines: list[str] = (), horizon_lines: list[str] = ()) -> str:
    lines = header("The record, Table 1: three models per cell with the baselines beside them")
    durations = sorted(frame.duration.unique())
    for prof, split in SECTIONS:
        sec = frame[(frame.profile == prof) & (frame.split == split)]
        if sec.empty:
            continue
        lines += [f"## {INPUTS_LABEL[prof][0].upper()}{INPUTS_LABEL[prof][1:]}, {SPLIT_LABEL[split]}", ""]
        present = [d for d in durations if d in set(sec.duration)]
        head = [f"{d} s {METRIC_LABEL[m]}" for d in present for m in ("acc", "rmse", "mae")]
        lines += ["| Model | Task | " + " | ".join(head) + " |", "|---|---|" + "---|" * len(head)]
        missing = []
        for name in list(NETWORKS) + list(dict.fromkeys(b for t in BASELINES.values() for b in t)):
            if not sec[sec.row == name].n.any():
                missing.append(name)
                continue
            for task in ("intent", "lon", "lat"):
                if name not in NETWORKS and name not in BASELINES[task]:
                    continue
                cols = []
                for d in present:
                    for metric in ("acc", "rmse", "mae"):
                        r = sec[(sec.duration == d) & (sec.row == name) & (sec.task == task) & (sec.metric == metric)]
                        paper_value = r.iloc[0].paper if len(r) and not pd.isna(r.iloc[0].paper) else None
                        cols.append(_fmt(r.iloc[0], paper_value) if len(r) else "--")
                first = task == ("intent" if name in NETWORKS or name in BASELINES["intent"] else "lon")
                lines.append(f"| {row_label(name) if first else ''} | {TASK_LABEL[task]} | " + " | ".join(cols) + " |")
        lines.append("")
        if missing:
            lines += ["Not yet computed in this section: " + ", ".join(
                f"{row_label(m)} (`{retrain_target(prof, present[0], split, m)}`)" for m in missing) + ".", ""]
    lines += list(horizon_lines)
    if overlap_lines:
        lines += ["## How near the test windows are to the training windows", "",
                  "Share of the test windows that have a window of the same vehicle ending at most 0.1 s or 0.5 s "
                  "from theirs among the fitting windows, and among the fitting and validation windows (the "
                  "training part), over the three folds (the paper's processing; causal inputs have the same "
                  "windows). Two such windows share all but that much of their history and of their 3 s future: "
                  "under the random split most test windows have a near twin the network was fitted on, under "
                  "the vehicle split none has.", ""] + list(overlap_lines) + [""]
    done = verdicts[verdicts.n > 0]
    claims_rows = done[done.kind == "paper's claim"]
    lines += ["## The paper's claims", "",
              "Supported: the interval excludes 0 in the paper's direction; contradicted: in the other; not "
              "resolved: it holds 0.", "",
              "| Claim | Cell | Task | Paper (CitySim) | Difference [95 %] | Verdict |", "|---|---|---|---|---|---|"]
    for r in claims_rows.itertuples():
        lines.append(f"| {r.claim} | {r.cell} | {claims.LABEL[r.task]} | {r.paper_a:g} vs {r.paper_b:g} | "
                     f"{_interval(r)} | {_verdict(r)} |")
    lines += ["", "## Each network against the best baseline", "",
              "Per task, the baseline with the best mean over the three folds (accuracy for the intention, RMSE "
              "for the positions); the difference is the network's metric minus the baseline's. Network better: "
              "the interval excludes 0 on the network's side; baseline better: on the other; not resolved: it "
              "holds 0.", "",
              "| Cell | Network | Task | Best baseline | Difference [95 %] | Verdict |", "|---|---|---|---|---|---|"]
    for r in done[done.kind == "network vs best baseline"].itertuples():
        best = MODEL_LABEL.get(r.b, "-") if isinstance(r.b, str) else "-"
        lines.append(f"| {r.cell} | {row_label(r.a)} | {claims.LABEL[r.task]} | {best} | {_interval(r)} | "
                     f"{_verdict(r)} |")
    pending = _pending(verdicts)
    if pending:
        lines += ["", "Not yet computed (no model of the cell is done), with the target that trains it:", ""] + pending
    return "\n".join(lines + [""] + retrain + [""] + provenance + [""])


def table2_markdown(frame: pd.DataFrame, verdicts: pd.DataFrame, provenance: list[str], retrain: list[str]) -> str:
    lines = header("The record, Table 2: TMMOE without a feature group, 6 s, random split, paper's processing")
    head = [f"{TASK_LABEL[t]} {METRIC_LABEL[m]}" for t, m in COLUMNS]
    lines += ["| Removed features | " + " | ".join(head) + " |", "|---|" + "---|" * len(head)]
    for drop in ("none",) + profiles.DROPS:
        cols = [_fmt(r, r.paper) for r in (frame[(frame["drop"] == drop) & (frame.task == t) & (frame.metric == m)].iloc[0]
                                             for t, m in COLUMNS)]
        lines.append(f"| {DROP_LABEL[drop]} | " + " | ".join(cols) + " |")
    lines += ["", "## Does removing a feature group hurt?", "",
              "Difference: TMMOE without the group minus the full TMMOE. Supported: the interval excludes 0 in the "
              "direction of the paper's Table 2; contradicted: in the other; not resolved: it holds 0.", "",
              "| Removed | Task | Paper (CitySim) | Difference [95 %] | Verdict |", "|---|---|---|---|---|"]
    for r in verdicts.itertuples():
        lines.append(f"| {DROP_LABEL[r.drop]} | {TASK_LABEL[r.task]} {METRIC_LABEL[r.metric]} | "
                     f"{r.paper_a:g} vs {r.paper_b:g} | {_interval(r)} | {_verdict(r)} |")
    return "\n".join(lines + [""] + retrain + [""] + provenance + [""])


def retrain_lines(rec: Record) -> list[str]:
    """Which runs came from the store, and what retraining every one of them from scratch costs."""
    walls, stored, commits = [], 0, set()
    for key, result in rec.read.items():
        prof, name = key.split("/", 1)
        if result["run"]["kind"] != "model":
            continue
        if rec.stored_record(prof, rec.specs[key]) is not None:
            stored += 1
            commits.add(((result.get("environment") or {}).get("git") or {}).get("commit", "?")[:12])
        timing = rec.results[prof] / "runs" / f"{name}.timing.json"
        if timing.is_file():
            walls.append(float(json.loads(timing.read_text()).get("wall_s") or 0.0))
    n_models = sum(1 for r in rec.read.values() if r["run"]["kind"] == "model")
    return [f"Model runs read: {n_models}, {stored} of them restored from `store/` (made at commit "
            f"{', '.join(f'`{c}`' for c in sorted(commits)) or '-'}; docs/record.md); no network was trained to "
            f"print this page. To retrain every one of them from scratch instead: `make table1 RETRAIN=1` "
            f"({sum(walls) / 3600:.1f} h of run wall time as measured, one core per run, two runs at a time on two "
            "cores; the runs not yet computed come on top)."]


def _span(values) -> str:
    lo, hi = min(values), max(values)
    return f"{lo:+.3f}" if round(lo, 3) == round(hi, 3) else f"{lo:+.3f} to {hi:+.3f}"


CLAIM_VERDICTS = ("supported", "contradicted", "not resolved")


def _tally(rows: pd.DataFrame, verdicts: tuple[str, ...], unit: str = "") -> str:
    """``supported in 3 of 5 cells, not resolved in 2 of 5 cells``: how many rows hold each verdict there is."""
    return ", ".join(f"{v} in {(rows.verdict == v).sum()} of {len(rows)}{unit}" for v in verdicts
                     if (rows.verdict == v).any())


def summary_markdown(verdicts: pd.DataFrame, table2: pd.DataFrame, near: pd.DataFrame | None,
                     provenance: list[str]) -> str:
    """The README's findings, each from the record's verdicts (cells at n = 3 only), with what they rest on."""
    done = verdicts[verdicts.verdict != "not yet computed"]
    claim = done[(done.kind == "paper's claim") & (done.claim == "TMMOE beats LSTM")]
    vs = done[done.kind == "network vs best baseline"]
    lines = ["# The record's findings", "",
             "Every finding is on the SUMO surrogate of Freeway B (docs/surrogate.md), never on CitySim; the "
             "paper's numbers are CitySim's. Each rests on the cells of the record's Table 1 "
             "(results/record/table1.md) that hold three models, n = 3 per model and cell (folds 0-2, every "
             "training window), with the two-level interval of docs/claims.md.", ""]
    cells = sorted(set(claim.cell), key=list(dict.fromkeys(verdicts.cell)).index)
    lines.append(f"* **TMMOE against the LSTM** (the paper's main claim), in {len(cells)} cells "
                 f"({'; '.join(cells)}):")
    for task, label in (("lon", "longitudinal RMSE"), ("lat", "lateral RMSE"), ("intent", "intention accuracy")):
        rows = claim[claim.task == task]
        if rows.empty:
            continue
        lines.append(f"  - {label} {_tally(rows, CLAIM_VERDICTS, ' cells')} (TMMOE minus LSTM {_span(rows['diff'])}"
                     f"{' m' if task != 'intent' else ''}).")
    for split, words in (("random", "random split"), ("vehicle", "vehicle split")):
        rows = vs[vs.cell.str.contains(f"{split} split")]
        if rows.empty:
            continue
        lines.append(f"* **The networks against the best baseline, {words}** ({len(set(rows.cell))} cells):")
        for task, label in (("lon", "longitudinal RMSE"), ("lat", "lateral RMSE"), ("intent", "intention accuracy")):
            for net in NETWORKS:
                r = rows[(rows.task == task) & (rows.a == net)]
                if r.empty:
                    continue
                best = ", ".join(sorted({MODEL_LABEL.get(b, b) for b in r.b}))
                lines.append(f"  - {row_label(net)}, {label} against {best}: "
                             f"{_tally(r, ('network better', 'baseline better', 'not resolved'))} "
                             f"(network minus baseline {_span(r['diff'])}{' m' if task != 'intent' else ''}).")
    if near is not None and not near.empty:
        six = near[near.duration == 6]
        pick = {s: six[(six.split == s) & (six.training == "fitting + validation")] for s in profiles.SPLITS}
        lines.append(f"* **Why the splits differ:** under the random split {pick['random']['share_0.5s'].min() * 100:.1f} % "
                     f"of the 6 s test windows have a training window of the same vehicle ending at most 0.5 s from "
                     f"theirs ({pick['random']['share_0.1s'].min() * 100:.1f} % at most 0.1 s), so that the two share "
                     f"all but that of their history and future; under the vehicle split "
                     f"{pick['vehicle']['share_0.5s'].max() * 100:.1f} % (every D: the Table 1 page).")
    t2 = table2[table2.verdict != "not yet computed"]
    if t2.empty:
        lines.append("* **Table 2** (TMMOE without the coupling degree or the conflict indicators, 6 s, random split): "
                     "not yet computed on three models (`make record-runs GROUP=b`).")
    else:
        for drop in profiles.DROPS:
            r = t2[t2["drop"] == drop]
            if r.empty:
                continue
            lines.append(f"* **Table 2, without the {DROP_LABEL[drop].lower()}** (6 s, random split, n = 3), "
                         f"the paper's direction on each metric: {_tally(r, CLAIM_VERDICTS)} metrics.")
    return "\n".join(lines + [""] + provenance + [""])


def make_record(table: int, results: dict[str, Path] | None = None, out_dir: str | Path | None = None,
                store_root: str | Path | None = None, data_dir: str | Path | None = None, quiet: bool = False) -> int:
    """``out_dir/table{table}.{csv,md}`` and ``table{table}_verdicts.csv`` from the record runs there are; with
    Table 1, ``summary.md`` too (the README's findings)."""
    results = results or {p: profiles.default_dir("results", profiles.get_profile(p)) for p in cells_of.PROFILES}
    out_dir = Path(out_dir) if out_dir else config.ROOT / OUT_DIR
    rec = Record(results, Path(store_root) if store_root else None)
    if table == 1:
        frame, verdicts = table1_frames(rec, data_dir and Path(data_dir))
        near = out_dir / "overlap.csv"
        horizons = horizon_frame(rec)
        io.write_csv(out_dir / "table1_horizons.csv", horizons)
        md = table1_markdown(frame, verdicts, provenance_note(rec.read, versions.environment()), retrain_lines(rec),
                             overlap_markdown(pd.read_csv(near)) if near.is_file() else (), horizon_markdown(horizons))
        io.write_csv(out_dir / "table1_verdicts.csv", verdicts)
        _, t2 = table2_frames(rec, data_dir and Path(data_dir))
        io.write_text(out_dir / "summary.md", summary_markdown(
            verdicts, t2, pd.read_csv(near) if near.is_file() else None,
            provenance_note(rec.read, versions.environment())))
    else:
        frame, verdicts = table2_frames(rec, data_dir and Path(data_dir))
        md = table2_markdown(frame, verdicts, provenance_note(rec.read, versions.environment()), retrain_lines(rec))
        io.write_csv(out_dir / "table2_verdicts.csv", verdicts)
    io.write_csv(out_dir / f"table{table}.csv", frame)
    io.write_text(out_dir / f"table{table}.md", md)
    if not quiet:
        print(md)
    return 0


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--table", type=int, choices=(1, 2), default=1)
    parser.add_argument("--overlap", action="store_true",
                        help="instead of a table: how near the test windows are to training windows -> "
                             "OUT_DIR/overlap.{csv,md} (from --data-dir)")
    parser.add_argument("--data-dir", default=None,
                        help="the samples that the restored runs must have been made from, and of --overlap "
                             "(default: the profile's)")
    for prof in cells_of.PROFILES:
        parser.add_argument(f"--{prof}-results-dir", default=None, help=f"the results of profile {prof} "
                                                                        "(default: the profile's)")
    parser.add_argument("--out-dir", default=None, help=f"default: {OUT_DIR}")
    parser.add_argument("--store-root", default=None, help="the store/ whose records name the runs' samples "
                                                           "(default: the repository's)")
    parser.add_argument("--quiet", action="store_true")


def make_overlap(data_dir: str | Path, out_dir: str | Path | None = None) -> int:
    """``out_dir/overlap.{csv,md}``: :func:`overlap` of every D and split."""
    out_dir = Path(out_dir) if out_dir else config.ROOT / OUT_DIR
    frame = overlap(data_dir)
    io.write_csv(out_dir / "overlap.csv", frame)
    io.write_text(out_dir / "overlap.md", "\n".join(["# How near the test windows are to the training windows", ""]
                                                     + overlap_markdown(frame)) + "\n")
    return 0


def command(args: argparse.Namespace) -> int:
    data_dir = args.data_dir or profiles.default_dir("data", profiles.get_profile(cells_of.PAPER))
    if args.overlap:
        return make_overlap(data_dir, args.out_dir)
    results = {p: Path(getattr(args, f"{p.replace('-', '_')}_results_dir") or
                       profiles.default_dir("results", profiles.get_profile(p))) for p in cells_of.PROFILES}
    return make_record(args.table, results, args.out_dir, args.store_root, data_dir, args.quiet)

