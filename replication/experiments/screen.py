"""The screen of TMMOE's longitudinal error (``tmmoe screen``, ``make diagnosis-screen``; docs/diagnosis.md).

Each diagnosis variant (:data:`replication.profiles.DIAGNOSES`, never the paper's TMMOE) is trained on
``fast``'s windows and partition at 6 s on the random split, fold 0 first, and paired window by window
with the ``fast`` LSTM of the same fold (fold 0: ``fast``'s own run; folds 1 and 2: ``diag-reference``'s).
Per variant, the page gives accuracy, lon and lat RMSE (mean ± sd over the folds done, n), the paired
lon difference to the LSTM with the two-level interval of docs/claims.md (with one fold it is the
bootstrap over the test vehicles; such rows are marked n = 1), the share of TMMOE's gap to the LSTM that
the variant closes, its training and validation losses at the reported epoch, its epochs and wall time.

A variant **explains** the gap where its paired lon difference to the LSTM holds 0, or where it closes at
least half of the paper's TMMOE's gap (``closes half``); else ``does not explain``.

    tmmoe screen                   # results/diagnosis-screen/screen.{csv,md}
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from replication import config, io, profiles, versions
from replication.experiments import claims
from replication.experiments.collect import RunPredictions
from replication.experiments.metrics import rounded
from replication.experiments.provenance import provenance_note
from replication.scheduling.plan import RunSpec

CELL = (6, "random")
REFERENCE = "diag-reference"
OUT_DIR = Path("results") / "diagnosis-screen"
LOSS_KEYS = ("intent_loss", "lon_loss", "lat_loss")


def _results(name: str) -> Path:
    return profiles.default_dir("results", profiles.get_profile(name))


def reference_runs(model: str, fold: int) -> tuple[str, RunSpec]:
    """Where the reference run of ``model`` (``tmmoe``, ``lstm``) and ``fold`` lives: ``fast``'s fold 0, else
    ``diag-reference``'s."""
    prof = profiles.FAST.name if fold in profiles.FAST.fold_ids else REFERENCE
    return prof, RunSpec("model", CELL[0], CELL[1], fold, model=model)


class Screen:
    """The runs of the screen, each read and checked once."""

    def __init__(self, results: dict[str, Path] | None = None):
        self.results = results or {}
        self.preds: dict[str, RunPredictions] = {}
        self.read: dict[str, dict] = {}

    def run(self, prof: str, spec: RunSpec) -> dict | None:
        d = Path(self.results.get(prof) or _results(prof))
        if not spec.path(d).is_file():
            return None
        preds = self.preds.setdefault(prof, RunPredictions(d))
        got = preds.runs([spec], profiles.get_profile(prof))[spec.name]
        self.read[f"{prof}/{spec.name}"] = got
        return got

    def task(self, prof: str, spec: RunSpec, task: str):
        return self.preds[prof].task(spec, task)

    def history_at(self, prof: str, spec: RunSpec, result: dict) -> dict:
        """Training and validation task losses at the reported epoch."""
        d = Path(self.results.get(prof) or _results(prof))
        path = spec.files(d).history
        if not path.is_file():
            return {}
        h = json.loads(path.read_text())
        best = result.get("training", {}).get("best_epoch") or len(h.get("lon_loss", []))
        i = max(0, int(best) - 1)
        return {f"{p}{k}": rounded(h[f"{p}{k}"][i]) for p in ("", "val_") for k in LOSS_KEYS if f"{p}{k}" in h}


def frame(screen: Screen) -> pd.DataFrame:
    """One row per variant (and the paper's TMMOE first): metrics, the paired lon difference to the LSTM,
    the share of the gap closed, the losses at the reported epoch, epochs and wall time."""
    folds = profiles.DIAGNOSIS_BASE.fold_ids
    lstm = {k: reference_runs("lstm", k) for k in folds}
    tmmoe = {k: reference_runs("tmmoe", k) for k in folds}
    gap = {}
    for k in folds:
        a, b = screen.run(*tmmoe[k]), screen.run(*lstm[k])
        if a and b:
            gap[k] = a["test"]["lon"]["rmse"] - b["test"]["lon"]["rmse"]
    rows = []
    entries = [("tmmoe (the paper's)", {k: tmmoe[k] for k in folds})] + [
        (name, {k: (name, RunSpec("model", CELL[0], CELL[1], k, model="tmmoe")) for k in folds})
        for name in profiles.DIAGNOSES if name != REFERENCE]
    for label, specs in entries:
        done = {k: ps for k, ps in specs.items() if screen.run(*ps) is not None and screen.run(*lstm[k]) is not None}
        results = {k: screen.run(*ps) for k, ps in done.items()}
        row = {"variant": label, "what": profiles.DIAGNOSES[label].diagnosis if label in profiles.DIAGNOSES
               else "the paper's TMMOE (fast)", "n": len(done)}
        for task, metric in claims.TASKS:
            vals = [r["test"][task][metric] for r in results.values()]
            row[f"{task}_{metric}"] = rounded(np.mean(vals)) if vals else None
            row[f"{task}_{metric}_sd"] = rounded(np.std(vals, ddof=1)) if len(vals) > 1 else None
        if done:
            a = [screen.task(*done[k], "lon") for k in sorted(done)]
            b = [screen.task(*lstm[k], "lon") for k in sorted(done)]
            c = claims.two_level(a, b, "rmse", profiles.FAST.bootstrap, ("screen", label))
            share = [1 - (results[k]["test"]["lon"]["rmse"] - screen.run(*lstm[k])["test"]["lon"]["rmse"]) / gap[k]
                     for k in sorted(done) if gap.get(k)]
            closes = float(np.mean(share)) if share else None
            row.update(diff=rounded(c["diff"]), lo=rounded(c["lo"]), hi=rounded(c["hi"]),
                       gap_closed=rounded(closes) if closes is not None else None,
                       explains=("holds 0" if c["lo"] <= 0 <= c["hi"] else
                                 "closes half" if closes is not None and closes >= 0.5 else "does not explain")
                       if label != "tmmoe (the paper's)" else "",
                       epochs=" ".join(str(r["training"]["epochs_run"]) for r in results.values()),
                       **screen.history_at(*done[min(done)], results[min(done)]),
                       wall_min=rounded(sum(_wall(screen, *done[k]) for k in done) / 60))
        rows.append(row)
    return pd.DataFrame(rows)


def _wall(screen: Screen, prof: str, spec: RunSpec) -> float:
    path = spec.files(Path(screen.results.get(prof) or _results(prof))).timing
    return float(json.loads(path.read_text()).get("wall_s", 0.0)) if path.is_file() else 0.0


def markdown(f: pd.DataFrame, provenance: list[str]) -> str:
    lines = ["# Why TMMOE loses to the LSTM longitudinally: the screen", "",
             "Each variant is a diagnosis (docs/diagnosis.md), never the paper's TMMOE: `fast`'s windows, batch, "
             "schedule and partition at 6 s on the random split, paired window by window with the `fast` LSTM of "
             "the same fold. Lon difference: variant minus LSTM, with the two-level interval of docs/claims.md "
             "(n = 1: the bootstrap over the test vehicles alone, marked). Gap closed: the share of the paper's "
             "TMMOE's lon gap to the LSTM that the variant closes. Explains: the interval holds 0, or it closes "
             "at least half of the gap. Losses at the reported epoch, fold 0 (normalised units): training / "
             "validation. Every number is on the SUMO surrogate of Freeway B.", "",
             "| Variant | n | Acc | Lon RMSE | Lat RMSE | Lon vs LSTM [95 %] | Gap closed | Explains | "
             "Lon loss (train / val) | Intent loss (train / val) | Epochs | Wall (min) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in f.to_dict("records"):
        if not r["n"]:
            lines.append(f"| `{r['variant']}`: {r['what']} | 0 | not yet computed (`make diagnosis-screen`) "
                         "|  |  |  |  |  |  |  |  |  |")
            continue

        def cell(key):
            sd = r.get(f"{key}_sd")
            return f"{r[key]:.4f}" + ("" if sd is None or pd.isna(sd) else f" ± {sd:.4f}")

        mark = " (n = 1)" if r["n"] == 1 else ""
        gap = "" if r.get("gap_closed") is None or pd.isna(r.get("gap_closed")) else f"{r['gap_closed'] * 100:.0f} %"
        losses = [f"{r.get(k, float('nan')):.4f} / {r.get('val_' + k, float('nan')):.4f}" for k in ("lon_loss",
                                                                                                 "intent_loss")]
        lines.append(f"| `{r['variant']}`: {r['what']} | {r['n']} | {cell('intent_acc')} | {cell('lon_rmse')} | "
                     f"{cell('lat_rmse')} | {r['diff']:+.4f} [{r['lo']:+.4f}, {r['hi']:+.4f}]{mark} | {gap} | "
                     f"{r['explains']} | {losses[0]} | {losses[1]} | {r['epochs']} | {r['wall_min']:.1f} |")
    return "\n".join(lines + [""] + provenance + [""])


def make_screen(out_dir: str | Path | None = None, results: dict[str, Path] | None = None, quiet: bool = False) -> int:
    """``out_dir/screen.{csv,md}`` from the screen's runs there are."""
    out_dir = Path(out_dir) if out_dir else config.ROOT / OUT_DIR
    screen = Screen(results)
    f = frame(screen)
    md = markdown(f, provenance_note(screen.read, versions.environment()))
    io.write_csv(out_dir / "screen.csv", f)
    io.write_text(out_dir / "screen.md", md)
    if not quiet:
        print(md)
    return 0


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out-dir", default=None, help=f"default: {OUT_DIR}")
    parser.add_argument("--quiet", action="store_true")


def command(args: argparse.Namespace) -> int:
    return make_screen(args.out_dir, quiet=args.quiet)
