"""How a run is scored: the protocol of the paper's experiments, apart from how runs are scheduled.

* the data of a run: :mod:`.dataset` (its windows), :mod:`.splits` (random and vehicle-level splits, folds),
  :mod:`.normalise` (the standardisation fitted on the fit part);
* the runs: :mod:`.run` (TMMOE and the LSTM, ``tmmoe run``), :mod:`.baselines` (with :mod:`.kalman` and
  :mod:`.idm`, ``tmmoe baselines``), :mod:`.metrics`;
* the tables: :mod:`.collect` (the run files read and summarised), :mod:`.bootstrap` (intervals and paired
  verdicts over the test vehicles), :mod:`.tables` (Table 1 and 2), :mod:`.horizons`, :mod:`.anticipation`,
  :mod:`.lookahead`, :mod:`.provenance`;
* beside the protocol: :mod:`.control` (the under-training control), :mod:`.diagnosis` (docs/diagnosis.md).

The profiles that fix a protocol are :mod:`replication.profiles`; the scheduling (run lists, locks,
checkpoints, the engine) is :mod:`replication.scheduling`. :func:`run_experiment` is the library call under
``tmmoe run`` and ``tmmoe baselines``.
"""

from __future__ import annotations

from pathlib import Path

from replication import profiles
from replication.profiles import Profile
from replication.scheduling import plan


def run_experiment(spec: plan.RunSpec, profile: Profile, *, results_dir: str | Path | None = None,
                   data_dir: str | Path | None = None, if_locked: str = "wait") -> int:
    """One run of ``profile`` in this process, as ``tmmoe run`` / ``tmmoe baselines`` makes it
    (:func:`replication.experiments.run.run_model`, :func:`replication.experiments.baselines.run_baselines`):
    nothing if the run is done, else trained (or evaluated) and written under its lock. Returns the
    command's exit code.

    Args:
        spec: the run (:func:`replication.scheduling.plan.table1_runs` and its kin list a profile's).
        profile: the protocol. results_dir, data_dir: ``None``: the profile's folders.
        if_locked: ``wait`` for another process that holds the run, or ``skip`` it.

    Example (a notebook): ``run_experiment(plan.table1_runs(profiles.SMOKE)[0], profiles.SMOKE)``.
    """
    results_dir = profiles.default_dir("results", profile) if results_dir is None else results_dir
    data_dir = profiles.default_dir("data", profile) if data_dir is None else data_dir
    out = spec.path(results_dir)
    if spec.kind == "model":
        from replication.experiments import run

        return run.run_model(profile, spec.model, spec.duration, spec.split, spec.fold, out=out, data_dir=data_dir,
                             drop=spec.drop, if_locked=if_locked)
    from replication.experiments import baselines

    return baselines.run_baselines(profile, spec.duration, spec.split, spec.fold, out=out, data_dir=data_dir,
                                   if_locked=if_locked)
