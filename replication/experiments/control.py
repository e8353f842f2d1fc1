"""The under-training control (``tmmoe control``, ``make control``).

A deep model that loses to constant velocity could be a weak model or an
under-trained one. The ``control`` profile trains one ``fast`` configuration
(TMMOE, D = 3 s, vehicle split, fold 0: same data, schedule and batch) for
three times ``fast``'s epoch cap without early stopping. This command sets
the two runs side by side: the per-epoch validation and test task losses
(standardised units, the early-stopping score of ``fast``), the test metrics
of the weights each reports; :mod:`replication.plots.convergence` draws both
learning curves and is the command.

    make table1 && make control      # results/control/convergence.md, figures/control/convergence.png
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from replication import io, profiles
from replication.errors import InputError
from replication.experiments import stopping
from replication.scheduling import plan
from replication.experiments.collect import read_runs
from replication.experiments.provenance import provenance_note

TASKS = ("intent", "lon", "lat")


def _history(spec: plan.RunSpec, results_dir: Path) -> dict:
    path = spec.files(results_dir).history
    if not path.is_file():
        raise InputError("history file not found", path=path, hint="run `make table1` and `make control` first")
    return json.loads(path.read_text())


def _losses(history: dict, prefix: str) -> dict[str, np.ndarray]:
    """Per-task losses per epoch (all NaN when the run did not log ``prefix``)."""
    n = len(history["epoch"])
    return {t: np.array([np.nan if v is None else v for v in history.get(f"{prefix}{t}_loss", [None] * n)], float)
            for t in TASKS}


def _score(losses: dict[str, np.ndarray]) -> np.ndarray:
    """The early-stopping score per epoch of per-task ``losses`` (:func:`_losses`;
    :func:`replication.experiments.stopping.stopping_score`: the lon and lat losses, summed)."""
    return np.sum([losses[k.removeprefix("val_").removesuffix("_loss")] for k in stopping.STOPPING_KEYS], axis=0)


def _reported_test_score(spec: plan.RunSpec, results_dir: Path) -> float:
    """The stopping score on the test set for the weights a run reports, from its predictions
    (the standardised lon and lat MSE, as the training logs them)."""
    path = spec.files(results_dir).predictions
    p = io.load_npz(path, rebuild="`make table1` (or `make control`) after deleting the run's files")
    return float(sum(np.mean(((p[f"{t}_pred"] - p[f"{t}_true"]) / p[f"norm_{t}_std"]) ** 2) for t in ("lon", "lat")))


def control_spec() -> plan.RunSpec:
    p = profiles.CONTROL
    return plan.RunSpec("model", p.durations[0], p.splits[0], p.fold_ids[0], model=p.models[0])


def report(fast_dir: Path, control_dir: Path) -> tuple[str, dict]:
    """Markdown comparing the ``fast`` run with its ``control`` twin, and the curves drawn."""
    spec = control_spec()
    runs = {"fast": read_runs([spec], fast_dir, profiles.FAST)[spec.name],
            "control": read_runs([spec], control_dir, profiles.CONTROL)[spec.name]}
    hist = {"fast": _history(spec, fast_dir), "control": _history(spec, control_dir)}
    curves = {}
    for k, h in hist.items():
        val, test = _losses(h, "val_"), _losses(h, "test_")
        curves[k] = {"val": _score(val), "test": _score(test), "val_tasks": val, "test_tasks": test}
    lines = [f"# Under-training control: {spec.name}", "", *provenance_note(runs), "",
             f"The `fast` run stops early (patience {profiles.FAST.patience}, cap {profiles.FAST.epochs} epochs); "
             f"the `control` run trains the same configuration for {profiles.CONTROL.epochs} epochs without "
             "early stopping, with its rate schedule stretched three times, and evaluates the test set after "
             "every epoch. Score: the early-stopping score, the lon and lat validation losses summed (MSE of the "
             "standardised displacements); the per-task columns are the validation losses at the best epoch "
             "(intent: cross-entropy). "
             "The test columns are for the weights each run reports (`fast`: its best validation epoch; "
             "`control`: its last epoch); the test score is the same score on the test set, and for the "
             "control also at its best validation epoch (it logs the test set every epoch).", "",
             "| run | epochs | updates | stopped | best validation score (epoch) | intent | lon | lat | "
             "test score | test score at the best epoch | test Acc | test Lon RMSE (m) | test Lat RMSE (m) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    reported = {name: _reported_test_score(spec, d) for name, d in (("fast", fast_dir), ("control", control_dir))}
    for name, r in runs.items():
        val = curves[name]["val"]
        best = int(np.nanargmin(val))
        t, tr = r["test"], r["training"]
        at_best = curves[name]["test"][best]
        at_best = reported[name] if name == "fast" else at_best  # fast reports its best epoch's weights
        lines.append(f"| {name} | {tr['epochs_run']} | {tr.get('updates')} | {tr.get('stopped')} | "
                     f"{val[best]:.4f} ({best + 1}) | "
                     + " | ".join(f"{curves[name]['val_tasks'][k][best]:.4f}" for k in TASKS)
                     + f" | {reported[name]:.4f} | {'n/a' if np.isnan(at_best) else format(at_best, '.4f')}"
                     f" | {t['intent']['acc']:.4f} | {t['lon']['rmse']:.4f} | {t['lat']['rmse']:.4f} |")
    fast_epochs = runs["fast"]["training"]["epochs_run"]
    if fast_epochs != profiles.CONTROL_EPOCHS_OF_FAST:
        lines += ["", f"**Note:** the `control` profile is set for a `fast` run of "
                  f"{profiles.CONTROL_EPOCHS_OF_FAST} epochs; this `fast` run trained {fast_epochs}, so the "
                  f"control trains {profiles.CONTROL.epochs / fast_epochs:.1f} times as long, not 3 "
                  "(`CONTROL_EPOCHS_OF_FAST` in replication/profiles.py)."]
    fast_best = float(np.nanmin(curves["fast"]["val"]))
    gain = fast_best - float(np.nanmin(curves["control"]["val"]))
    control_best = int(np.nanargmin(curves["control"]["val"]))
    test_gain = reported["fast"] - curves["control"]["test"][control_best]
    lines += ["", f"Training {len(curves['control']['val'])} instead of {len(curves['fast']['val'])} epochs "
              f"lowers the best validation score by {gain:+.4f} ({100 * gain / fast_best:+.1f} % of the `fast` "
              "run's best)"
              + ("" if np.isnan(test_gain) else
                 f" and the test score at that epoch by {test_gain:+.4f} ({100 * test_gain / reported['fast']:+.1f} %)")
              + f"; at its last epoch the control's test score is {reported['control']:.4f} against the `fast` "
              f"run's {reported['fast']:.4f}. Figure: `figures/control/convergence.png`.", ""]
    return "\n".join(lines), curves
