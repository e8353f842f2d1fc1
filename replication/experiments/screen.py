"""The screen of TMMOE's longitudinal error (``tmmoe screen``, ``make diagnosis-page``; docs/diagnosis.md).

Each diagnosis variant (:data:`replication.profiles.DIAGNOSES`, never the paper's TMMOE) is trained in three
places, each a section of the page (:data:`SECTIONS`):

- ``paper``: ``fast``'s windows and partition at 6 s on the random split (the paper's cell), fold 0 first,
  paired window by window with the ``fast`` LSTM of the same fold (fold 0: ``fast``'s own run; folds 1 and 2:
  ``diag-reference``'s);
- ``causal``: the variant's causal twin at 6 s on the vehicle split, against ``fast-causal``'s LSTM (folds 1
  and 2: ``diag-reference-causal``'s), where the gap is largest;
- ``confirmation``: the variant on the claims protocol (every window, :data:`replication.profiles.CONFIRMATIONS`),
  folds 0-2, against the stored claims LSTM of the same fold.

Per variant, the page gives accuracy, lon and lat RMSE (mean ± sd over the folds done, n), the paired lon and
lat differences to the LSTM with the two-level interval of docs/claims.md (with one fold it is the bootstrap
over the test vehicles; such rows are marked n = 1), the share of TMMOE's gap to the LSTM that the variant
closes, its training and validation losses and its intention sigma^2 at the reported epoch (fold 0), its epochs
and wall time.

A variant **explains** the gap where its paired lon difference to the LSTM holds 0, or where it closes at
least half of the paper's TMMOE's gap (``closes half``); else it **moves** it where its paired lon difference
to the paper's TMMOE excludes 0 (either way: ``moves, does not explain``), or ``does not move``. Those that
move or explain it are screened on three folds, the rest on fold 0 (:func:`verdict`). A variant trained under
another schedule than ``fast``'s (:data:`OWN_LSTM`) is paired with its own LSTM too, trained under the same
schedule, on a row of its own; with as many folds, that row decides whether it explains the gap. The answer
(:func:`answer`, ``answer.md``) names the variant that explains most on the most folds, and says what the
literal eq. 16 does.

    tmmoe screen                   # results/diagnosis-screen/{screen.csv,screen.md,answer.md}, the curves figure
"""

from __future__ import annotations

import argparse
import dataclasses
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

REFERENCE = "diag-reference"
COSTS = {"diag-fixed-sigma": "eq. 16's learned weighting of the tasks (the sigmas fixed at 1 instead)",
         "diag-bounded-sigma": "the intention's weight in eq. 16 (its sigma^2 bounded below instead)",
         "diag-literal-eq16": "the package's rate for eq. 16's sigmas (the literal eq. 16 instead)",
         "diag-regression-only": "the intention task trained beside the positions (TMMOE trained on the two "
                                 "regression tasks alone instead)",
         "diag-one-expert": "the twelve experts (one instead)",
         "diag-no-tcn": "the TCN shared layer (the experts on the raw window instead)",
         "diag-longer": "too short a training (a schedule three times as long instead)"}
"""What a variant's explaining the gap says costs TMMOE its longitudinal error: the part it changes."""
OUT_DIR = Path("results") / "diagnosis-screen"
FIGURES_DIR = Path("figures") / "diagnosis-screen"
LOSS_KEYS = ("intent_loss", "lon_loss", "lat_loss")
PAPERS = "tmmoe (the paper's)"
LITERAL = "diag-literal-eq16"


@dataclasses.dataclass(frozen=True)
class Section:
    """One cell of the screen: where its variants' runs and its references live.

    Args:
        key: ``paper``, ``causal`` or ``confirmation``.
        title: the section's heading.
        cell: ``(D, split)``.
        suffix: appended to a diagnosis's name to give the profile of its runs here.
        references: ``fold -> profile`` of the paper's TMMOE and the LSTM of that fold.
    """

    key: str
    title: str
    cell: tuple[int, str]
    suffix: str
    references: tuple[tuple[int, str], ...]

    @property
    def folds(self) -> tuple[int, ...]:
        return tuple(k for k, _ in self.references)

    def reference(self, model: str, fold: int) -> tuple[str, RunSpec]:
        """The profile and run of the reference ``model`` (``tmmoe``, ``lstm``) of ``fold``."""
        return dict(self.references)[fold], RunSpec("model", self.cell[0], self.cell[1], fold, model=model)

    def variant(self, name: str, fold: int, model: str = "tmmoe") -> tuple[str, RunSpec]:
        """The profile and run of diagnosis ``name`` here (``model``: ``lstm`` for a variant's own LSTM)."""
        return name + self.suffix, RunSpec("model", self.cell[0], self.cell[1], fold, model=model)


def _references(first: str, rest: str) -> tuple[tuple[int, str], ...]:
    return tuple((k, first if k in profiles.FAST.fold_ids else rest) for k in profiles.DIAGNOSIS_BASE.fold_ids)


SECTIONS = (
    Section("paper", "6 s, random split, the paper's processing (`fast`'s windows)", (6, "random"), "",
            _references(profiles.FAST.name, REFERENCE)),
    Section("causal", "6 s, vehicle split, causal inputs (`fast-causal`'s windows)", (6, "vehicle"),
            profiles.CAUSAL_SUFFIX, _references(profiles.FAST.name + profiles.CAUSAL_SUFFIX,
                                               REFERENCE + profiles.CAUSAL_SUFFIX)),
    Section("confirmation", "6 s, random split, the paper's processing, the claims protocol (every window)",
            (6, "random"), profiles.CONFIRM_SUFFIX, tuple((k, profiles.CLAIMS.name) for k in profiles.CLAIMS.fold_ids)),
)
OWN_LSTM = profiles.REFERENCES_OF
"""A variant trained under another schedule -> its own LSTM, trained under the same schedule."""
VARIANTS = tuple(name for name in profiles.DIAGNOSES if name != REFERENCE and name not in OWN_LSTM.values())
AGAINST_OWN = " against its own LSTM"
"""Appended to a variant's name for its row against its own LSTM (:data:`OWN_LSTM`)."""


def trained_tasks(prof: str) -> tuple[str, ...]:
    """The tasks eq. 16 trains in profile ``prof``'s runs (a diagnosis may leave the intention out)."""
    return tuple(dict(profiles.get_profile(prof).loss_kwargs).get("tasks", ("intent", "lon", "lat")))


EXPLAINING = ("holds 0", "closes half")
"""The verdicts of a variant that explains the gap; the others are ``moves, does not explain`` and ``does not
move`` (:func:`verdict`)."""


def verdict(lo: float, hi: float, closes: float | None, moves: bool | None) -> str:
    """Whether a variant explains the gap: its paired lon interval to the LSTM (``lo``, ``hi``) holds 0, or it
    closes at least half of the paper's TMMOE's gap; else whether it moves it (its interval to the paper's
    TMMOE excludes 0; ``None``: a row against the variant's own LSTM, which does not say)."""
    if lo <= 0 <= hi:
        return EXPLAINING[0]
    if closes is not None and closes >= 0.5:
        return EXPLAINING[1]
    if moves is None:
        return "does not explain"
    return "moves, does not explain" if moves else "does not move"


def _explains(row: dict) -> bool:
    """The row explains the gap, and no row of the same variant against its own LSTM on as many folds
    overrides it (:func:`_overridden`)."""
    return (row["variant"] != PAPERS and bool(row["n"]) and row.get("explains") in EXPLAINING
            and not row.get("overridden"))


def _base(label: str) -> str:
    """The diagnosis a row's label names (a row against the variant's own LSTM is of the variant)."""
    return label.removesuffix(AGAINST_OWN)


def _name(row: dict) -> str:
    """The diagnosis a row is of (:func:`_base` of its label)."""
    return _base(row["variant"])


def _own(row: dict) -> bool:
    """The row is a variant's against its own LSTM (:data:`AGAINST_OWN`)."""
    return row["variant"].endswith(AGAINST_OWN)


def _moves(row: dict) -> bool:
    """The variant's lon interval to the paper's TMMOE excludes 0: it moves the gap, either way."""
    lo, hi = _num(row, "tmmoe_lo"), _num(row, "tmmoe_hi")
    return lo is not None and hi is not None and not lo <= 0 <= hi


def _results(name: str) -> Path:
    return profiles.default_dir("results", profiles.get_profile(name))


class Screen:
    """The runs of the screen, each read and checked once."""

    def __init__(self, results: dict[str, Path] | None = None):
        """``results``: ``profile -> results directory``; given, the screen reads those profiles alone (the
        others have no runs); ``None``: every profile's default directory."""
        self.results = results
        self.preds: dict[str, RunPredictions] = {}
        self.read: dict[str, dict] = {}

    def dir(self, prof: str) -> Path:
        if self.results is None:
            return _results(prof)
        return Path(self.results[prof]) if prof in self.results else Path("/nonexistent/run/directory")

    def run(self, prof: str, spec: RunSpec) -> dict | None:
        if not spec.path(self.dir(prof)).is_file():
            return None
        preds = self.preds.setdefault(prof, RunPredictions(self.dir(prof)))
        got = preds.runs([spec], profiles.get_profile(prof))[spec.name]
        self.read[f"{prof}/{spec.name}"] = got
        return got

    def task(self, prof: str, spec: RunSpec, task: str):
        return self.preds[prof].task(spec, task)

    def history(self, prof: str, spec: RunSpec) -> dict:
        path = spec.files(self.dir(prof)).history
        return json.loads(path.read_text()) if path.is_file() else {}

    def history_at(self, prof: str, spec: RunSpec, result: dict) -> dict:
        """Training and validation task losses, and the intention sigma^2, at the reported epoch."""
        h = self.history(prof, spec)
        if not h:
            return {}
        best = result.get("training", {}).get("best_epoch") or len(h.get("lon_loss", []))
        i = max(0, int(best) - 1)
        out = {f"{p}{k}": rounded(h[f"{p}{k}"][i]) for p in ("", "val_") for k in LOSS_KEYS if f"{p}{k}" in h}
        if h.get("sigma_intent") and "intent" in trained_tasks(prof):
            out["intent_sigma2"] = rounded(float(h["sigma_intent"][i]) ** 2)
        return out

    def wall(self, prof: str, spec: RunSpec, epochs: int) -> tuple[float, bool]:
        """The run's training wall time in s, and whether it is estimated: a run resumed from its checkpoint
        times its last leg alone, so its time is that leg's mean epoch times the ``epochs`` it ran."""
        path = spec.files(self.dir(prof)).timing
        if not path.is_file():
            return 0.0, False
        timing = json.loads(path.read_text())
        wall, timed = float(timing.get("wall_s", 0.0)), len(timing.get("epoch_s", []))
        if 0 < timed < epochs:
            return wall * epochs / timed, True
        return wall, False


def _entries(section: Section) -> list[tuple[str, dict, dict]]:
    """``(label, variant runs, LSTM runs)`` by fold: the paper's TMMOE, then each variant against the section's
    LSTM, and a variant with its own LSTM (:data:`OWN_LSTM`) against that one too, on the row below."""
    lstm = {k: section.reference("lstm", k) for k in section.folds}
    out = [(PAPERS, {k: section.reference("tmmoe", k) for k in section.folds}, lstm)]
    for name in VARIANTS:
        specs = {k: section.variant(name, k) for k in section.folds}
        out.append((name, specs, lstm))
        if name in OWN_LSTM:
            out.append((name + AGAINST_OWN, specs, {k: section.variant(OWN_LSTM[name], k, "lstm")
                                                    for k in section.folds}))
    return out


def _rows(screen: Screen, section: Section) -> list[dict]:
    """The section's rows: the paper's TMMOE first, then each variant (:func:`_entries`)."""
    lstm = {k: section.reference("lstm", k) for k in section.folds}
    tmmoe = {k: section.reference("tmmoe", k) for k in section.folds}
    gap = {}
    for k in section.folds:
        a, b = screen.run(*tmmoe[k]), screen.run(*lstm[k])
        if a and b:
            gap[k] = a["test"]["lon"]["rmse"] - b["test"]["lon"]["rmse"]
    rows = []
    for label, specs, against in _entries(section):
        name = _base(label)
        own = label != name
        done = {k: ps for k, ps in specs.items() if screen.run(*ps) is not None and screen.run(*against[k]) is not None}
        results = {k: screen.run(*ps) for k, ps in done.items()}
        what = profiles.DIAGNOSES[name].diagnosis if name in profiles.DIAGNOSES else \
            "the paper's TMMOE (the reference runs)"
        if own:
            what = (profiles.DIAGNOSES[name].diagnosis.split(":")[0] + f", paired with `{OWN_LSTM[name]}`: "
                    + profiles.DIAGNOSES[OWN_LSTM[name]].diagnosis.split(": ", 1)[-1])
        row = {"section": section.key, "variant": label, "n": len(done), "folds": " ".join(map(str, sorted(done))),
               "what": what, "against": against[section.folds[0]][0] if own else ""}
        # the row's own numbers: the variant's, or on a row against its own LSTM that LSTM's (the variant's
        # are on the row above)
        mine = {k: against[k] for k in done} if own else done
        numbers = {k: screen.run(*ps) for k, ps in mine.items()} if own else results
        trained = trained_tasks((against if own else specs)[section.folds[0]][0])
        for task, metric in claims.TASKS:
            vals = [r["test"][task][metric] for r in numbers.values()] if task in trained else []
            row[f"{task}_{metric}"] = rounded(np.mean(vals)) if vals else None
            row[f"{task}_{metric}_sd"] = rounded(np.std(vals, ddof=1)) if len(vals) > 1 else None
        if done:
            # (task, column prefix, reference, folds, bootstrap key): lon and lat against the LSTM, and lon
            # against the paper's TMMOE on the folds it has too
            pairs = [("lon", "", against, sorted(done), "lon"), ("lat", "lat_", against, sorted(done), "lat")]
            paired = sorted(k for k in done if k in gap)
            if label != PAPERS and paired and not own:
                pairs.append(("lon", "tmmoe_", tmmoe, paired, "tmmoe"))
            for task, prefix, ref, folds, key in pairs:
                a = [screen.task(*done[k], task) for k in folds]
                b = [screen.task(*ref[k], task) for k in folds]
                c = claims.two_level(a, b, "rmse", profiles.FAST.bootstrap, ("screen", section.key, label, key))
                row.update({f"{prefix}diff": rounded(c["diff"]), f"{prefix}lo": rounded(c["lo"]),
                            f"{prefix}hi": rounded(c["hi"])})
            share = [1 - (results[k]["test"]["lon"]["rmse"] - screen.run(*against[k])["test"]["lon"]["rmse"]) / gap[k]
                     for k in sorted(done) if gap.get(k)]
            closes = float(np.mean(share)) if share else None
            row.update(gap_closed=rounded(closes) if closes is not None else None,
                       explains=verdict(row["lo"], row["hi"], closes, None if own else _moves(row))
                       if label != PAPERS else "",
                       epochs=" ".join(str(numbers[k]["training"]["epochs_run"]) for k in sorted(done)),
                       **screen.history_at(*mine[min(done)], numbers[min(done)]),
                       **_wall(screen, mine, numbers))
        rows.append(row)
    return _overridden(rows)


def _overridden(rows: list[dict]) -> list[dict]:
    """Mark each variant's row against the section's LSTM ``overridden`` where its row against its own LSTM
    has as many folds: what the variant explains is then what it explains against an LSTM trained as it was
    (the schedule it changes would give the LSTM something too)."""
    n_own = {_name(r): r["n"] for r in rows if _own(r)}
    n_of = {r["variant"]: r["n"] for r in rows}
    for r in rows:
        r["overridden"] = bool(r["n"]) and r["variant"] in n_own and n_own[r["variant"]] >= r["n"]
        r["variant_n"] = n_of[_name(r)] if _own(r) else None
    return rows


def _wall(screen: Screen, done: dict, results: dict) -> dict:
    walls = [screen.wall(*done[k], int(results[k]["training"]["epochs_run"])) for k in sorted(done)]
    return {"wall_min": rounded(sum(w for w, _ in walls) / 60), "wall_estimated": any(e for _, e in walls)}


def frame(screen: Screen) -> pd.DataFrame:
    """One row per section and variant (the paper's TMMOE first in each): metrics, the paired lon and lat
    differences to the LSTM, the share of the gap closed, the losses at the reported epoch, epochs and wall
    time."""
    return pd.DataFrame([row for section in SECTIONS for row in _rows(screen, section)])


def _num(r: dict, key: str) -> float | None:
    v = r.get(key)
    return None if v is None or pd.isna(v) else float(v)


def _table(rows: list[dict], train_hint: str) -> list[str]:
    lines = ["| Variant | n | Acc | Lon RMSE | Lat RMSE | Lon vs LSTM [95 %] | Lat vs LSTM [95 %] | Lon vs TMMOE [95 %] | "
             "Gap closed | Explains | Lon loss (train / val) | Intent loss (train / val) | Intent σ² | Epochs | "
             "Wall (min) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        label = f"`{r['variant']}`: {r['what']}" if r["variant"] != PAPERS else f"{r['variant']}"
        if _own(r):     # the variant's numbers are on the row above, its LSTM's here
            label = f"`{_name(r)}`{AGAINST_OWN}: {r['what']} (its numbers: that LSTM's)"
        if not r["n"]:
            lines.append(f"| {label} | 0 | not yet computed (`{train_hint}`) "
                         "|  |  |  |  |  |  |  |  |  |  |  |  |")
            continue

        mark = " (n = 1)" if r["n"] == 1 else ""

        def cell(key):
            if _num(r, key) is None:
                return "not trained"
            sd = _num(r, f"{key}_sd")
            return f"{r[key]:.4f}" + ("" if sd is None else f" ± {sd:.4f}")

        def pair(prefix):
            if _num(r, prefix + "diff") is None:
                return ""
            return f"{r[prefix + 'diff']:+.4f} [{r[prefix + 'lo']:+.4f}, {r[prefix + 'hi']:+.4f}]{mark}"

        def fmt(key, spec=".4f"):
            v = _num(r, key)
            return "" if v is None else format(v, spec)

        gap = "" if _num(r, "gap_closed") is None else f"{r['gap_closed'] * 100:.0f} %"
        losses = [f"{fmt(k)} / {fmt('val_' + k)}" for k in ("lon_loss", "intent_loss")]
        wall = ("≈ " if r.get("wall_estimated") is True else "") + f"{r['wall_min']:.1f}"
        verdict_ = r["explains"] + wanted(r) + ("; see the row below" if r.get("overridden") else "")
        lines.append(f"| {label} | {r['n']} | {cell('intent_acc')} | {cell('lon_rmse')} | {cell('lat_rmse')} | "
                     f"{pair('')} | {pair('lat_')} | {pair('tmmoe_')} | {gap} | {verdict_} | "
                     f"{losses[0]} | {losses[1]} | {fmt('intent_sigma2', '.1e')} | {r['epochs']} | {wall} |")
    return lines


def wanted(r: dict) -> str:
    """`` n = 3 wanted`` on a variant that moves or explains the gap on fewer than three folds, and on a row
    against a variant's own LSTM with fewer folds than the variant's row (it decides only with as many)."""
    folds = len(profiles.DIAGNOSIS_BASE.fold_ids)
    behind = _own(r) and r["n"] < (_num(r, "variant_n") or 0)
    return f"; n = {folds} wanted" if r["n"] < folds and (_moves(r) or _explains(r) or behind) else ""


TRAIN_HINT = {"paper": "make diagnosis-screen", "causal": "make diagnosis-screen SCREEN_INPUTS=causal",
              "confirmation": "make diagnosis-confirm CONFIRM=<variant>"}


def markdown(f: pd.DataFrame, provenance: list[str], answer_text: str = "") -> str:
    lines = ["# Why TMMOE loses to the LSTM longitudinally: the screen", "",
             "Each variant is a diagnosis (docs/diagnosis.md), never the paper's TMMOE, paired window by window with "
             "the LSTM of the same fold and test windows. Lon (lat) vs LSTM: variant minus LSTM RMSE in m, with the "
             "two-level interval of docs/claims.md (n = 1: the bootstrap over the test vehicles alone, marked). Gap "
             "closed: the share of the paper's TMMOE's lon gap to the LSTM, fold by fold, that the variant closes. "
             "Explains: the lon interval holds 0, or the variant closes at least half of the gap. Lon vs TMMOE: "
             "variant minus the paper's TMMOE on the same folds and windows; a variant whose interval there "
             "excludes 0 moves the gap (either way) and is screened on three folds, the rest stay at n = 1 (marked; "
             "`n = 3 wanted` where a mover has fewer). A variant trained under another schedule than `fast`'s is "
             "paired with its own LSTM too, trained under the same schedule, on the row below it (against its own "
             "LSTM: that LSTM's accuracy, RMSE, losses, epochs and wall, and the variant minus it); where that row "
             "has as many folds, it decides whether the variant explains the gap, since the "
             "schedule gives the LSTM something too. Losses and the "
             "intention σ² at the reported epoch of the first fold done (normalised units): training / validation. "
             "Epochs: per fold. Wall: training time summed over the folds (≈: one run or more resumed from "
             "its checkpoint, its last leg's mean epoch times the epochs it ran). "
             "Every number is on the SUMO surrogate of Freeway B.", ""]
    if answer_text:
        lines += ["## The answer", "", answer_text, ""]
    for section in SECTIONS:
        rows = [r for r in f.to_dict("records") if r["section"] == section.key]
        shown = rows if section.key == "paper" else [r for r in rows if r["n"] or r["variant"] == PAPERS]
        lines += [f"## {section.title}", ""]
        if not any(r["n"] for r in rows if r["variant"] != PAPERS):
            lines += [f"No variant trained here yet (`{TRAIN_HINT[section.key]}`).", ""]
            if not any(r["n"] for r in rows):
                continue
        lines += _table(shown, TRAIN_HINT[section.key]) + [""]
    return "\n".join(lines + provenance + [""])


def _rank(row: dict) -> tuple[int, float]:
    """How much a variant explains: on the most folds, then closing the largest share of the gap."""
    return row["n"], _num(row, "gap_closed") or 0.0


def _best(rows: list[dict]) -> dict | None:
    """The variant that explains most (:func:`_rank`)."""
    return max((r for r in rows if _explains(r)), key=_rank, default=None)


def decisive(f: pd.DataFrame) -> str | None:
    """The label of the variant's row the answer rests on (its name, or its name and :data:`AGAINST_OWN`): the
    best of the confirmation, else of the paper's cell."""
    for key in ("confirmation", "paper"):        # the confirmation once it holds its three folds
        best = _best([r for r in f.to_dict("records") if r["section"] == key and (key == "paper" or r["n"] >= 3)])
        if best:
            return best["variant"]
    return None


def _others(f: pd.DataFrame, name: str, where: str) -> list[tuple[dict, str]]:
    """The other variants that explain the gap, each with where its numbers are from: beside a confirmed
    answer, those confirmed too, then those of the paper's cell alone (``on `fast`'s windows``)."""
    rows = [r for r in f.to_dict("records") if _name(r) != _base(name) and _explains(r)]
    # one row a variant and section: against its own LSTM where that row explains too
    mine = {(r["section"], _name(r)) for r in rows if _own(r)}
    rows = [r for r in rows if _own(r) or (r["section"], r["variant"]) not in mine]
    confirmed = [r for r in rows if where == "confirmation" and r["section"] == where and r["n"] >= 3]
    done = {_name(r) for r in confirmed}
    return ([(r, "") for r in confirmed] +
            [(r, ", on `fast`'s windows" if where == "confirmation" else "") for r in rows
             if r["section"] == "paper" and _name(r) not in done])


def _tag(label: str) -> str:
    """A row's variant as the answer names it: `` `diag-longer` `` or, against its own LSTM,
    `` `diag-longer` paired with `diag-longer-reference` ``."""
    name = _base(label)
    return f"`{name}`" + (f" paired with its own LSTM, `{OWN_LSTM[name]}`" if label != name else "")


def _not_so(rows: dict[tuple[str, str], dict], where: str) -> str:
    """The clause on each variant that explains the gap against the section's LSTM but not against its own LSTM,
    trained under the variant's schedule (:func:`_overridden`), in ``where``'s section where it is overridden
    there, else in the paper's cell; ``rows``: ``(section, label) -> row``."""
    out = []
    for name in OWN_LSTM:
        section = where if rows.get((where, name), {}).get("overridden") else "paper"
        on = ", on `fast`'s windows" if where == "confirmation" and section == "paper" else ""
        lit, own = rows.get((section, name)), rows.get((section, name + AGAINST_OWN))
        if lit and own and lit.get("overridden") and lit["explains"] in EXPLAINING and not _explains(own):
            out.append(f"; not {COSTS[name]}: `{name}` closes {(_num(lit, 'gap_closed') or 0) * 100:.0f} % of it "
                       f"against `{profiles.CLAIMS.name if section == 'confirmation' else profiles.FAST.name}`'s "
                       f"LSTM, but paired with its own LSTM, `{OWN_LSTM[name]}`, trained as long, "
                       f"it gives {own['diff']:+.3f} m [{own['lo']:+.3f}, {own['hi']:+.3f}] (n = {own['n']}{on}), "
                       f"closing {(_num(own, 'gap_closed') or 0) * 100:.0f} %")
    return "".join(out)


def answer(f: pd.DataFrame) -> str:
    """Two sentences from the page: which part of TMMOE costs the longitudinal error, with its number, and
    whether the package's TMMOE is the paper's as written (the literal eq. 16)."""
    rows = {(r["section"], r["variant"]): r for r in f.to_dict("records")}
    ref = rows.get(("paper", PAPERS))
    if not ref or not ref["n"]:
        return ""
    name = decisive(f)
    confirmed = rows.get(("confirmation", name), {}) if name else {}
    # the confirmation's numbers once it holds its three folds and explains the gap there too
    where = "confirmation" if confirmed.get("n", 0) >= 3 and _explains(confirmed) else "paper"
    base = rows[(where, PAPERS)]
    if name is None:
        tried = [r for r in f.to_dict("records") if r["section"] == "paper" and r["variant"] in VARIANTS and r["n"]]
        first = (f"No variant screened so far ({len(tried)} of {len(VARIANTS)} at 6 s on the random split) "
                 f"explains TMMOE's longitudinal gap to the LSTM ({ref['diff']:+.3f} m [{ref['lo']:+.3f}, "
                 f"{ref['hi']:+.3f}], n = {ref['n']}): none holds 0 in its paired interval or closes half the gap"
                 + _not_so(rows, "paper") + ".")
    else:
        r = rows[(where, name)]
        protocol = "on every window, the claims protocol" if where == "confirmation" else "on `fast`'s windows"
        first = (f"On this data what costs TMMOE its longitudinal error is {COSTS[_name(r)]}, {_tag(name)}: "
                 f"TMMOE minus LSTM longitudinal RMSE at 6 s on the random split ({protocol}) goes from "
                 f"{base['diff']:+.3f} m [{base['lo']:+.3f}, {base['hi']:+.3f}] (n = {base['n']}) to "
                 f"{r['diff']:+.3f} m [{r['lo']:+.3f}, {r['hi']:+.3f}] (n = {r['n']}), closing "
                 f"{r['gap_closed'] * 100:.0f} % of the gap"
                 + ("" if r["n"] >= 3 else f" (so far on {r['n']} of 3 folds, so not yet decided)"))
        first += "".join(f"; so does {COSTS[_name(o)]}, {_tag(o['variant'])}: {o['diff']:+.3f} m [{o['lo']:+.3f}, "
                         f"{o['hi']:+.3f}] (n = {o['n']}{on}), closing {(_num(o, 'gap_closed') or 0) * 100:.0f} %"
                         for o, on in _others(f, name, where)) + _not_so(rows, where) + "."
        if where == "paper" and confirmed.get("n"):
            first += (" On every window (the claims protocol) "
                      + ("so far" if confirmed["n"] < 3 else "it is not confirmed") + f": {confirmed['diff']:+.3f} m "
                      f"[{confirmed['lo']:+.3f}, {confirmed['hi']:+.3f}] on {confirmed['n']} of 3 folds, closing "
                      f"{(_num(confirmed, 'gap_closed') or 0) * 100:.0f} % of the gap on the same folds.")
        elif where == "paper":
            first += (f" Its confirmation on every window (`make diagnosis-confirm CONFIRM={_name(r)}`) is not yet "
                      "run.")
    lit = rows.get(("paper", LITERAL))
    if lit and lit["n"]:
        second = (f"The literal eq. 16 (log σ trained at Adam's rate, `{LITERAL}`, the paper as written) gives "
                  f"{lit['diff']:+.3f} m [{lit['lo']:+.3f}, {lit['hi']:+.3f}] against the LSTM (n = {lit['n']}), "
                  f"closing {(_num(lit, 'gap_closed') or 0) * 100:.0f} % of the package's TMMOE's gap on the same "
                  f"fold{'s' if lit['n'] > 1 else ''}: "
                  + ("the package's choice (docs/deviations.md) is not what costs the longitudinal error."
                     if lit["lo"] > 0 and (_num(lit, "gap_closed") or 0) < 0.5 else
                     "the package's choice of eq. 16's rate (docs/deviations.md) is part of the longitudinal "
                     "error."))
    else:
        second = f"The literal eq. 16 (`{LITERAL}`) is not yet screened."
    return first + " " + second


def make_screen(out_dir: str | Path | None = None, results: dict[str, Path] | None = None, quiet: bool = False,
                figures_dir: str | Path | None = None) -> int:
    """``out_dir/{screen.csv,screen.md,answer.md}`` from the screen's runs there are, and the loss curves of
    TMMOE, the LSTM and the variants that explain the gap (:func:`drawn`; ``figures_dir/loss_curves.{png,pdf}``)."""
    from replication.plots import diagnosis as diagnosis_plot

    out_dir = Path(out_dir) if out_dir else config.ROOT / OUT_DIR
    figures_dir = Path(figures_dir) if figures_dir else config.ROOT / FIGURES_DIR
    screen = Screen(results)
    f = frame(screen)
    text = answer(f)
    provenance = provenance_note(screen.read, versions.environment())
    md = markdown(f, provenance, text)
    io.write_csv(out_dir / "screen.csv", f)
    io.write_text(out_dir / "screen.md", md)
    io.write_text(out_dir / "answer.md", "\n".join(
        ["**Why TMMOE loses longitudinally** (docs/diagnosis.md, the screen): "
         + (text or "not yet screened (`make diagnosis-screen`)."), ""] + provenance + [""]))
    curves = loss_curves(screen, drawn(f))
    if curves:
        diagnosis_plot.save_curves(curves, figures_dir)
    if not quiet:
        print(md)
    return 0


def drawn(f: pd.DataFrame, most: int = 2) -> tuple[str, ...]:
    """The variants the loss curves show beside TMMOE and the LSTM: the decisive one, then the others that
    explain the gap in the paper's cell (most first), ``most`` in all."""
    first = decisive(f)
    rest = sorted((r for r in f.to_dict("records") if r["section"] == "paper" and _explains(r)
                   and r["variant"] != first), key=_rank, reverse=True)
    names = ([first] if first else []) + [r["variant"] for r in rest]
    return tuple(dict.fromkeys(_base(n) for n in names))[:most]


def loss_curves(screen: Screen, variants: tuple[str, ...] = ()) -> dict[str, dict]:
    """``label -> history`` of fold 0 at the paper's cell: the paper's TMMOE, the LSTM and ``variants``."""
    section = SECTIONS[0]
    fold = section.folds[0]
    out = {}
    for label, (prof, spec) in (("TMMOE (the paper's)", section.reference("tmmoe", fold)),
                                ("LSTM", section.reference("lstm", fold)),
                                *((f"{v} (diagnosis)", section.variant(v, fold)) for v in variants)):
        h = screen.history(prof, spec)
        if h and "intent" not in trained_tasks(prof):
            # trained without the intention: its intention head and sigma are untrained, not drawn
            h = {k: v for k, v in h.items() if k not in ("intent_loss", "val_intent_loss", "sigma_intent")}
        if h:
            out[label] = h
    return out if len(out) >= 2 else {}


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out-dir", default=None, help=f"default: {OUT_DIR}")
    parser.add_argument("--figures-dir", default=None, help=f"default: {FIGURES_DIR}")
    parser.add_argument("--quiet", action="store_true")


def command(args: argparse.Namespace) -> int:
    return make_screen(args.out_dir, quiet=args.quiet, figures_dir=args.figures_dir)
