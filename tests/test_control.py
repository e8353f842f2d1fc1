"""The under-training control report and the per-epoch progress line of a run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from replication.experiments import control, stopping
from replication import profiles
from replication.plots import convergence


def _write_run(results_dir: Path, profile: profiles.Profile, val: dict, test: dict | None, stopped: str,
               lon_error: float) -> None:
    spec = control.control_spec()
    files = spec.files(results_dir)
    files.result.parent.mkdir(parents=True, exist_ok=True)
    n = len(val["lon"])
    history = {"epoch": list(range(n))}
    for task in control.TASKS:
        history[f"val_{task}_loss"] = val[task]
        if test is not None:
            history[f"test_{task}_loss"] = test[task]
    files.history.write_text(json.dumps(history))
    result = {"run": {"profile": profile.name, "name": spec.name},
              "training": {"epochs_run": n, "updates": 10 * n, "stopped": stopped},
              "test": {"intent": {"acc": 0.97}, "lon": {"rmse": 1.5}, "lat": {"rmse": 0.2}}}
    zeros, std = np.zeros((4, 30), np.float32), np.full(30, 2.0, np.float32)
    np.savez(files.predictions, lon_true=zeros, lon_pred=zeros + lon_error, lat_true=zeros, lat_pred=zeros,
             norm_lon_std=std, norm_lat_std=std)
    from replication.scheduling import verify
    result["files"] = verify.digests(files.result)
    files.result.write_text(json.dumps(result))


def test_control_report_names_the_best_epoch_and_per_task_losses(tmp_path):
    fast, ctrl = tmp_path / "fast", tmp_path / "control"
    _write_run(fast, profiles.FAST, {"intent": [0.2, 0.1, 0.12], "lon": [0.5, 0.2, 0.19], "lat": [0.3, 0.1, 0.1]},
               None, "plateau", lon_error=1.0)
    ctrl_val = {"intent": [0.2, 0.1, 0.11, 0.12], "lon": [0.5, 0.2, 0.1, 0.12], "lat": [0.3, 0.1, 0.09, 0.1]}
    _write_run(ctrl, profiles.CONTROL, ctrl_val, ctrl_val, "fixed", lon_error=2.0)
    md, curves = control.report(fast, ctrl)
    rows = {line.split(" | ")[0].strip("| "): line for line in md.splitlines() if line.startswith("| fast")
            or line.startswith("| control")}
    # score = lon + lat: fast best 0.29 at epoch 3; control 0.19 at epoch 3, with its per-task losses;
    # test score of the reported weights from the predictions: ((error / std) ** 2), at the best epoch
    # from the control's per-epoch test log
    assert "| 0.2900 (3) | 0.1200 | 0.1900 | 0.1000 | 0.2500 | 0.2500 |" in rows["fast"]
    assert "| 0.1900 (3) | 0.1100 | 0.1000 | 0.0900 | 1.0000 | 0.1900 |" in rows["control"]
    assert "lowers the best validation score by +0.1000 (+34.5 %" in md
    assert "and the test score at that epoch by +0.0600 (+24.0 %)" in md
    assert "at its last epoch the control's test score is 1.0000 against the `fast` run's 0.2500" in md
    assert np.isnan(curves["fast"]["test_tasks"]["lon"]).all()
    assert "this `fast` run trained 3, so the control trains" in md  # the toy fast run is not the measured one
    fig = convergence.figure(curves)
    assert len(fig.axes) == len(control.TASKS)


def test_epoch_line_names_the_run_and_its_best_epoch():
    entry = {"epoch": 4, "learning_rate": 0.00049, "val_intent_loss": 0.1, "val_lon_loss": 0.2,
             "val_lat_loss": 0.05}
    line = stopping.epoch_line("tmmoe_3s_vehicle_f0", entry, {"epoch": 2}, 30, 12.34)
    assert line == ("run tmmoe_3s_vehicle_f0: epoch 5/30, validation intent 0.1000 lon 0.2000 lat 0.0500 "
                    "(score 0.2500, best epoch 3), lr 0.00049, 12.3 s")
