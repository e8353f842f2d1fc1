"""The record: which runs make the package's Table 1 and Table 2 (docs/record.md).

The record is the claims runs, reused as they are (profiles ``claims`` and ``claims-causal``: three
folds, every training window, batch 256), and the cells it grows by, in :data:`GROUPS` order. A group
names runs of those two profiles and nothing else: a run of the record is a run of its profile, with
that profile's identity (:meth:`replication.profiles.Profile.as_dict`), stored in ``store/<profile>/``
as the claims runs are. The cell list lives here, not in the profiles, so that growing it changes no
run's identity and no provenance: this module decides which runs exist, never how one is made.

    python -m replication.scheduling.record > results/.runs-record.mk    # the make rules of every record run
    make record-runs              # train the missing runs, group by group (stored as each finishes)
    make record-runs GROUP=b      # one group only

Groups (the order in which they are trained):

* ``claims``: the claims runs (TMMOE and the LSTM at 6 s on both splits, 3 s and 9 s on the random
  split; causal inputs at 6 s on the vehicle split), stored already;
* ``a``: the non-deep baselines on every record cell, per fold (seconds each, never stored);
* ``b``: Table 2 at 6 s on the random split: TMMOE without the coupling degree, and without the
  conflict indicators;
* ``c``: the vehicle split at 3 s and 9 s (the paper's processing);
* ``d``: causal inputs on the vehicle split at 3 s and 9 s;
* ``e``: causal inputs on the random split at 3, 6 and 9 s;
* ``f``: the package's own LSTM twin without the lateral path (``lstm-cv-lon``, not the paper's;
  docs/extension.md) on every record cell.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

from replication import datafiles, profiles
from replication.scheduling import plan
from replication.scheduling.plan import RunSpec

PROFILES: tuple[str, ...] = ("claims", "claims" + profiles.CAUSAL_SUFFIX)
"""The record's two profiles: the paper's processing and causal inputs."""
FOLDS: tuple[int, ...] = profiles.CLAIMS.fold_ids
"""The three models of a cell."""
PAPER_MODELS: tuple[str, ...] = profiles.MODELS
OWN_MODEL = "lstm-cv-lon"
"""The package's own model of group ``f`` (replication/extension.py; labelled as the package's, never the paper's)."""


@dataclasses.dataclass(frozen=True)
class Group:
    """A set of record runs trained together.

    Args:
        key: its name (``claims``, ``a`` ... ``f``). title: one line for the pages and ``make help``.
        cells: ``(profile, D, split)`` of its runs. models: its models (``baselines`` for group ``a``).
        drops: the Table 2 feature groups removed (``None``: all features).
    """

    key: str
    title: str
    cells: tuple[tuple[str, int, str], ...]
    models: tuple[str, ...]
    drops: tuple[str | None, ...] = (None,)

    def runs(self) -> list[tuple[str, RunSpec]]:
        """``(profile, spec)`` of every run of the group, fold innermost."""
        out = []
        for prof, d, split in self.cells:
            for m in self.models:
                for drop in self.drops:
                    for k in FOLDS:
                        spec = RunSpec("baselines", d, split, k) if m == "baselines" else \
                            RunSpec("model", d, split, k, model=m, drop=drop)
                        out.append((prof, spec))
        return out


PAPER, CAUSAL = PROFILES
CLAIMS_CELLS = tuple((PAPER, d, s) for d, s in profiles.CLAIMS.cell_ids) + \
    tuple((CAUSAL, d, s) for d, s in profiles.PROFILES[CAUSAL].cell_ids)
GROWN_CELLS = {"c": ((PAPER, 3, "vehicle"), (PAPER, 9, "vehicle")),
               "d": ((CAUSAL, 3, "vehicle"), (CAUSAL, 9, "vehicle")),
               "e": ((CAUSAL, 3, "random"), (CAUSAL, 6, "random"), (CAUSAL, 9, "random"))}
CELLS: tuple[tuple[str, int, str], ...] = CLAIMS_CELLS + tuple(c for cells in GROWN_CELLS.values() for c in cells)
"""Every model cell of the record, ``(profile, D, split)``: the claims cells, then groups c, d and e."""
TABLE2_CELL = (PAPER, plan.TABLE2_DURATION, "random")

GROUPS: tuple[Group, ...] = (
    Group("claims", "the claims runs (TMMOE and the LSTM; stored)", CLAIMS_CELLS, PAPER_MODELS),
    Group("a", "the non-deep baselines on every record cell (seconds each)", CELLS, ("baselines",)),
    Group("b", "Table 2 at 6 s, random split: TMMOE without the coupling degree / the conflict indicators",
          (TABLE2_CELL,), ("tmmoe",), profiles.DROPS),
    Group("c", "the vehicle split at 3 s and 9 s", GROWN_CELLS["c"], PAPER_MODELS),
    Group("d", "causal inputs, vehicle split, 3 s and 9 s", GROWN_CELLS["d"], PAPER_MODELS),
    Group("e", "causal inputs, random split, 3, 6 and 9 s", GROWN_CELLS["e"], PAPER_MODELS),
    Group("f", f"the package's own {OWN_MODEL} (not the paper's) on every record cell", CELLS, (OWN_MODEL,)),
)
GROUP_KEYS = tuple(g.key for g in GROUPS)


def group(key: str) -> Group:
    for g in GROUPS:
        if g.key == key:
            return g
    from replication.errors import InputError
    raise InputError(f"unknown record group '{key}'", column="GROUP", hint=f"use one of {', '.join(GROUP_KEYS)}")


def runs(profile: str | None = None, kind: str | None = None) -> list[tuple[str, RunSpec]]:
    """Every record run, each once, in group order: ``(profile, spec)``; only ``profile``'s and only
    ``kind``'s (``model``, ``baselines``) where given."""
    seen, out = set(), []
    for g in GROUPS:
        for prof, spec in g.runs():
            if (prof, spec.name) in seen or (profile and prof != profile) or (kind and spec.kind != kind):
                continue
            seen.add((prof, spec.name))
            out.append((prof, spec))
    return out


def model_runs(profile: str) -> list[RunSpec]:
    """The record's model runs of ``profile`` (the runs its store holds or will hold)."""
    return [spec for _, spec in runs(profile, "model")]


def make_fragment() -> str:
    """The make rules of every record run: ``RECORD_RUNS_<group>`` (the result files of each group) and
    one rule per run file, in its profile's results directory ``$(RECORD_RESULTS_<profile>)``. A model run
    is stored as it finishes (``$(call RECORD_PUT,<profile>)``: ``tmmoe store put``, nothing with
    ``RETRAIN=1``); the baselines runs are not stored."""
    lines = ["# generated by `python -m replication.scheduling.record`; do not edit", ""]

    def target(prof: str, spec: RunSpec) -> str:
        return f"$(RECORD_RESULTS_{prof})/runs/{spec.name}.json"

    for g in GROUPS:
        files = " \\\n  ".join(target(p, s) for p, s in g.runs())
        lines += [f"RECORD_RUNS_{g.key} := \\\n  {files}", ""]
    for prof, spec in runs():
        inputs = profiles.PROFILES[prof].inputs
        samples = datafiles.samples_path("$(DATA_DIR)", spec.duration, inputs).as_posix()
        argv = " ".join(spec.argv(prof, "$(DATA_DIR)", "$@"))
        store = "" if spec.kind == "baselines" else f"$(call RECORD_PUT,{prof})"
        deps = "$(BASELINE_DEPS)" if spec.kind == "baselines" else "$(RUN_DEPS)"
        lines += [f"{target(prof, spec)}: {samples} {deps}", f"\t$(TMMOE) {argv}{store}", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="print the make fragment of every record run")
    parser.parse_args(argv)
    sys.stdout.write(make_fragment())
    return 0


if __name__ == "__main__":
    sys.exit(main())
