"""Which runs a profile needs, and the make fragment that builds them.

The number of folds, the splits and the input lengths live in the profile
(Python), so make learns the run list from here:

    python -m replication.scheduling.plan --profile fast > results/.runs-fast.mk

The fragment defines ``RUNS_TABLE1``, ``RUNS_BASELINES`` and ``RUNS_TABLE2``
and one rule per run file (``tmmoe run`` / ``tmmoe baselines``, then
``$(AFTER_RUN)``, which stores a claims run in the repository). It uses the
including Makefile's ``$(RESULTS_DIR)``, ``$(DATA_DIR)``, ``$(PROFILE)``,
``$(TMMOE)``, ``$(RUN_DEPS)`` and ``$(AFTER_RUN)``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from replication import datafiles, extension, profiles
from replication.errors import InputError
from replication.profiles import Profile

TABLE2_DURATION = 6  # paper, Table 2: the TMMOE model at D = 6 s


@dataclasses.dataclass(frozen=True)
class RunFiles:
    """Every file of one run, derived from its result file ``X.json``.

    * ``result`` ``X.json``: written last; a run whose result exists is done;
    * ``history`` ``X.history.json``: per-epoch losses (model runs);
    * ``predictions`` ``X.predictions.npz``: test-set predictions and truths;
    * ``model`` ``X.keras``: the trained prediction model (model runs);
    * ``timing`` ``X.timing.json``: wall times (kept out of the result);
    * ``partial`` ``X.partial/``: checkpoint and epoch log of an unfinished run;
    * ``lock`` ``X.lock``: held while a process works on the run (:mod:`.lock`).
    """

    result: Path

    @classmethod
    def of(cls, result: str | Path) -> "RunFiles":
        return cls(Path(result))

    def _sibling(self, suffix: str) -> Path:
        return self.result.with_name(self.result.stem + suffix)

    history = property(lambda self: self._sibling(".history.json"))
    predictions = property(lambda self: self._sibling(".predictions.npz"))
    model = property(lambda self: self._sibling(".keras"))
    timing = property(lambda self: self._sibling(".timing.json"))
    partial = property(lambda self: self._sibling(".partial"))
    lock = property(lambda self: self._sibling(".lock"))


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One run file: a model run (``model`` set) or a baselines run."""

    kind: str  # "model" or "baselines"
    duration: int
    split: str
    fold: int
    model: str | None = None
    drop: str | None = None

    @property
    def name(self) -> str:
        """File stem, e.g. ``tmmoe_6s_random_f0``, ``tmmoe_6s_vehicle_f1_no-coupling``, ``baselines_6s_random_f0``."""
        stem = f"{self.model if self.kind == 'model' else 'baselines'}_{int(self.duration)}s_{self.split}_f{int(self.fold)}"
        return f"{stem}_no-{self.drop}" if self.drop else stem

    def path(self, results_dir: str | Path) -> Path:
        """The result file ``RESULTS_DIR/runs/<name>.json``."""
        return Path(results_dir) / "runs" / f"{self.name}.json"

    def files(self, results_dir: str | Path) -> RunFiles:
        """Every file of the run (:class:`RunFiles`)."""
        return RunFiles.of(self.path(results_dir))

    def argv(self, profile: str, data_dir: str | Path, out: str | Path) -> list[str]:
        """The ``tmmoe`` sub-command and arguments of the run (what make and ``tmmoe runs`` execute)."""
        common = ["--profile", str(profile), "--duration", str(self.duration), "--split", self.split,
                  "--fold", str(self.fold), "--data-dir", str(data_dir), "--out", str(out)]
        if self.kind == "baselines":
            return ["baselines", *common]
        return ["run", "--model", self.model, *common, *(["--drop", self.drop] if self.drop else [])]

    def command(self) -> str:
        """The make recipe (make variables unexpanded)."""
        return "$(TMMOE) " + " ".join(self.argv("$(PROFILE)", "$(DATA_DIR)", "$@")) + "$(AFTER_RUN)"


def table1_runs(p: Profile) -> list[RunSpec]:
    cells = p.cell_ids
    return [RunSpec("model", d, s, k, model=m)
            for d in p.durations for m in p.models for s in p.splits if (d, s) in cells for k in p.fold_ids]


def baseline_runs(p: Profile) -> list[RunSpec]:
    cells = p.cell_ids
    return [RunSpec("baselines", d, s, k) for d in p.durations for s in p.splits if (d, s) in cells
            for k in p.fold_ids]


def table2_runs(p: Profile) -> list[RunSpec]:
    """The feature-removal runs and the full TMMOE runs they are compared with."""
    drops = [RunSpec("model", TABLE2_DURATION, s, k, model="tmmoe", drop=g)
             for g in profiles.DROPS for s in p.table2_splits for k in p.fold_ids]
    full = [RunSpec("model", TABLE2_DURATION, s, k, model="tmmoe") for s in p.table2_splits for k in p.fold_ids]
    return drops + full


def _cost(r: RunSpec) -> tuple:
    """Longest first, so that ``make -j`` ends with short runs."""
    return (r.kind != "model", extension.network_of(r.model) != "tmmoe", -r.duration, r.name)


def make_fragment(p: Profile) -> str:
    """The make fragment for profile ``p`` (see the module docstring)."""
    t1, bl, t2 = table1_runs(p), baseline_runs(p), table2_runs(p)
    lines = [f"# generated by `python -m replication.scheduling.plan --profile {p.name}`; do not edit", ""]
    for var, runs in (("RUNS_TABLE1", t1), ("RUNS_BASELINES", bl), ("RUNS_TABLE2", t2)):
        paths = " \\\n  ".join(f"$(RESULTS_DIR)/runs/{r.name}.json" for r in sorted(runs, key=_cost))
        lines += [f"{var} := \\\n  {paths}", ""]
    seen = set()
    for r in sorted(t1 + bl + t2, key=_cost):
        if r.name in seen:
            continue
        seen.add(r.name)
        samples = datafiles.samples_path("$(DATA_DIR)", r.duration, p.inputs).as_posix()
        lines += [f"$(RESULTS_DIR)/runs/{r.name}.json: {samples} $(RUN_DEPS)",
                  f"\t{r.command()}", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="print the make fragment of a profile's runs")
    profiles.add_argument(parser, what="the profile whose runs to list")
    args = parser.parse_args(argv)
    try:
        profile = profiles.get_profile(args.profile)
    except InputError as exc:
        print(f"error: {exc.format()}", file=sys.stderr)
        return 2
    sys.stdout.write(make_fragment(profile))
    return 0


if __name__ == "__main__":
    sys.exit(main())
