"""Table 1 and Table 2: aggregation over folds, paper values, baseline and claim verdicts."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import pandas as pd
import pytest

from protocol_fixtures import write_fake_data, write_fake_runs
from replication.errors import InputError
from replication.experiments import collect, tables
from replication import profiles
from replication.scheduling import plan

# the smoke profile widened to the full table layout: 2 folds, D = 3, 6, 9, both splits everywhere
P = dataclasses.replace(profiles.SMOKE, durations=(3, 6, 9), table2_splits=("random", "vehicle"))


def model_value(spec):
    """TMMOE better than LSTM, best at 6 s; fold 1 adds 0.02 to acc; drops hurt except lat."""
    acc = {"tmmoe": 0.90, "lstm": 0.80}[spec.model] + (0.04 if spec.duration == 6 else 0) + 0.02 * spec.fold
    lon = {"tmmoe": 2.0, "lstm": 5.0}[spec.model] - (0.5 if spec.duration == 6 else 0)
    lat = 0.3
    if spec.drop == "coupling":
        acc, lon, lat = acc - 0.05, lon + 1.0, lat - 0.01
    if spec.drop == "conflict":
        acc, lon, lat = acc - 0.10, lon + 2.0, lat + 0.02
    return round(acc, 6), lon, lat


def baseline_value(name, spec):
    # lon RMSE 3 m (constant acceleration) beats LSTM but not TMMOE; logistic regression 0.85
    return {"constant_velocity": 4.0, "constant_acceleration": 3.0, "ridge": 3.5, "kalman_cv": 3.8,
            "kalman_ca": 3.2, "idm": 3.3, "majority": 0.5, "logistic_regression": 0.85}[name]


@pytest.fixture()
def results(tmp_path, monkeypatch):
    monkeypatch.setitem(profiles.PROFILES, "smoke", P)
    write_fake_runs(tmp_path, P, model_value, baseline_value)
    write_fake_data(tmp_path / "data")
    return tmp_path


def _get(frame, **kw):
    sel = frame
    for k, v in kw.items():
        sel = sel[sel[k] == v]
    assert len(sel) == 1, kw
    return sel.iloc[0]


def test_table1_means_sds_intervals_paper_values_and_baseline_verdicts(results):
    f = collect.table1_frame(P, results)
    r = _get(f, split="vehicle", model="tmmoe", duration_s=6, task="intent", metric="acc")
    assert r["mean"] == pytest.approx(0.95, abs=0.01) and r["sd"] == pytest.approx(0.0141, abs=0.006)
    assert r["ci_lo"] < r["mean"] < r["ci_hi"] and r["ci_hi"] - r["ci_lo"] < 0.1
    assert r["n_folds"] == 2 and r["paper"] == 0.9544
    assert r["best_baseline"] == "logistic_regression" and r["vs_best_baseline"] == "better"
    lstm = _get(f, split="random", model="lstm", duration_s=3, task="lon", metric="rmse")
    assert lstm["mean"] == pytest.approx(5.0) and lstm["paper"] == 7.831
    assert lstm["best_baseline"] == "constant_acceleration" and lstm["vs_best_baseline"] == "worse"
    assert lstm["diff"] == pytest.approx(2.0) and lstm["diff_lo"] == pytest.approx(2.0)  # constant errors
    tm = _get(f, split="random", model="tmmoe", duration_s=3, task="lon", metric="rmse")
    assert tm["vs_best_baseline"] == "better" and tm["ci_lo"] == pytest.approx(2.0)
    cv = _get(f, split="random", model="constant_velocity", duration_s=9, task="lon", metric="mae")
    assert cv["mean"] == pytest.approx(4.0) and pd.isna(cv["paper"])
    assert _get(f, split="random", model="tmmoe", duration_s=6, task="intent", metric="recall_LK")["mean"] > 0.8
    assert _get(f, split="random", model="majority", duration_s=6, task="intent", metric="macro_f1")["mean"] < 0.9


def test_table1_markdown_claims_horizons_anticipation_and_command(results, capsys):
    args = argparse.Namespace(table="table1", profile="smoke", results_dir=str(results), quiet=False,
                              data_dir=str(results / "data"), allow_missing=False)
    assert tables.command(args) == 0
    printed = capsys.readouterr().out
    md = (results / "table1.md").read_text()
    assert md in printed
    assert "## Random split over samples (the paper's)" in md and "## Vehicle-level split" in md
    assert "mean ± sd over 2 folds; in brackets the 95 % interval" in md
    assert "Training: 24 run(s) plateau" in md and "epoch cap, not on a plateau" not in md
    assert "| TMMOE | Inte | 0.9" in md and "(0.9222) |" in md
    assert "* LSTM 3 s: Inte Acc: worse against logistic regression (last step)" in md
    assert "Lon RMSE: worse against constant acceleration (5.0000 vs 3.0000, +2.0000 [+2.0000, +2.0000])" in md
    assert "* TMMOE vs LSTM at 3 s: Inte Acc better" in md
    assert "Lon RMSE better (2.0000 vs 5.0000, -3.0000 [-3.0000, -3.0000])" in md
    assert "* TMMOE 6 s vs 3 s: Inte Acc better" in md and "Lat RMSE not resolved" in md
    assert "| IDM car following | Lon | -- | 3.3000 ± 0.0000 [3.3000, 3.3000] |" in md
    assert "| Kalman filter, constant velocity | Lon |" in md and "| Kalman filter, constant acceleration | Lon |" in md
    claims = pd.read_csv(results / "table1_claims.csv")
    assert set(claims.verdict) <= {"better", "worse", "not resolved"}
    # the field's evaluation: a fake prediction is the truth plus a constant at every step
    hz = pd.read_csv(results / "horizons.csv")
    e = _get(hz, split="random", duration_s=3, model="tmmoe", subset="all", quantity="euclid_rmse_1s")
    assert e["mean"] == pytest.approx((2.0 ** 2 + 0.3 ** 2) ** 0.5, abs=1e-4) and e["sd"] == pytest.approx(0)
    assert _get(hz, split="random", duration_s=6, model="tmmoe", subset="lk", quantity="lon_rmse_2s")["mean"] \
        == pytest.approx(1.5, abs=1e-4)
    assert pd.isna(_get(hz, split="vehicle", duration_s=9, model="idm", subset="lc", quantity="ade")["mean"])
    assert _get(hz, split="vehicle", duration_s=9, model="idm", subset="lc", quantity="lon_rmse_3s")["mean"] \
        == pytest.approx(3.3, abs=1e-4)
    md_h = (results / "horizons.md").read_text()
    assert "| IDM car following | 9 s | 3.300 ± 0.000 | 3.300 ± 0.000 |" in md_h and "| IDM car following | 9 s | n/a" not in md_h
    ant = pd.read_csv(results / "anticipation.csv")
    assert set(ant.model) == {"tmmoe", "lstm", "logistic_regression"} and (ant.n_crossings_known == 14).all()
    assert ((ant.false_alarm_share <= 0.05 + 1e-9) | (ant.threshold >= 1)).all()
    curve = pd.read_csv(results / "anticipation_curve.csv")
    assert (curve.lo <= curve.recall + 1e-9).all() and (curve.recall <= curve.hi + 1e-9).all()
    assert "Recall 1 s" in (results / "anticipation.md").read_text()
    csv = (results / "table1.csv").read_bytes()
    # the library call under the command: the same tables
    assert tables.make_table("table1", P, results_dir=results, data_dir=results / "data", quiet=True) == 0
    assert (results / "table1.csv").read_bytes() == csv and (results / "table1.md").read_text() == md
    assert (results / "table1.timings.csv").exists()


def test_capped_runs_are_named(results):
    spec = plan.table1_runs(P)[0]
    r = json.loads(spec.path(results).read_text())
    r["training"] = {"stopped": "cap", "epochs_run": 30, "updates": 2880}
    spec.path(results).write_text(json.dumps(r))
    specs = plan.table1_runs(P)
    notes = tables.training_notes(collect.read_runs(specs, results, P), specs)
    assert notes[0].startswith("Training: 1 run(s) cap, 23 run(s) plateau")
    assert f"{spec.name} (30 epochs, 2880 updates)" in notes[1]


def test_a_task_whose_training_loss_rounds_to_zero_has_no_sigma_ratio(results):
    """A run whose intention fits its training windows exactly (loss 0 at 6 decimals): no ratio, named n/a."""
    spec = plan.table1_runs(P)[0]
    r = json.loads(spec.path(results).read_text())
    fine = {"ratio": 1.01, "sigma2": 0.05, "stationary": 0.0495}
    r["training"]["sigmas"] = {"intent": {"ratio": None, "sigma2": 1e-06, "stationary": 0.0}, "lon": fine,
                               "lat": fine, "within_tolerance": False}
    spec.path(results).write_text(json.dumps(r))
    specs = plan.table1_runs(P)
    note = next(n for n in tables.training_notes(collect.read_runs(specs, results, P), specs) if "sigmas" in n)
    assert f"{spec.name} (intent n/a, lon 1.01, lat 1.01)" in note
    assert "n/a (1 task(s)): the stationary value rounds to 0" in note


def test_table2_removal_verdicts(results):
    f = collect.table2_frame(P, results)
    assert _get(f, split="random", removed="coupling", task="intent", metric="acc")["paper"] == 0.9157
    c = _get(f, split="random", removed="conflict", task="intent", metric="acc")
    assert c["change_vs_full"] == pytest.approx(-0.10, abs=0.02) and c["removing"] == "worse"
    lon = _get(f, split="random", removed="coupling", task="lon", metric="rmse")
    assert lon["change_vs_full"] == pytest.approx(1.0) and lon["removing"] == "worse"
    lat = _get(f, split="vehicle", removed="coupling", task="lat", metric="rmse")
    assert lat["removing"] == "better"
    md = tables.table2_markdown(f, P)
    assert "| None (full TMMOE) | Inte | 0.9" in md and "(0.9544) |" in md
    assert "* without the coupling degree: Inte Acc worse" in md
    assert "Lon RMSE worse (+1.0000 [+1.0000, +1.0000])" in md
    assert "Lat RMSE better (-0.0100 [-0.0100, -0.0100])" in md


def test_missing_or_foreign_runs_are_input_errors(results):
    spec = plan.table1_runs(P)[3]
    spec.path(results).unlink()
    with pytest.raises(InputError, match=r"1 of 24 run files are missing.*make table1 PROFILE=smoke"):
        collect.table1_frame(P, results)
    with pytest.raises(InputError, match="made with profile 'smoke', not 'fast'"):
        collect.read_runs(plan.table2_runs(P)[:1], results, profiles.FAST)
    other = plan.table1_runs(P)[4]
    other.files(results).predictions.write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(InputError, match=r"predictions.npz.*damaged.*make table1"):
        collect.RunPredictions(results).task(other, "lon")


def test_allow_missing_prints_the_partial_table_with_the_missing_cells_marked(results, capsys):
    gone = plan.RunSpec("model", 9, "vehicle", 1, model="lstm")
    gone.path(results).unlink()
    base = plan.RunSpec("baselines", 3, "random", 0)
    base.path(results).unlink()
    drop = plan.RunSpec("model", 6, "random", 0, model="tmmoe", drop="conflict")
    drop.path(results).unlink()
    f = collect.table1_frame(P, results, allow_missing=True)
    miss = _get(f, split="vehicle", model="lstm", duration_s=9, task="lon", metric="rmse")
    assert miss["missing"] and pd.isna(miss["mean"]) and pd.isna(miss["vs_best_baseline"])
    kept = _get(f, split="vehicle", model="lstm", duration_s=6, task="lon", metric="rmse")
    assert not kept["missing"] and kept["mean"] == pytest.approx(4.5) and kept["vs_best_baseline"] == "worse"
    # no baselines at 3 s on the random split: no verdict there, but the models' own cells are kept
    t3 = _get(f, split="random", model="tmmoe", duration_s=3, task="lon", metric="rmse")
    assert t3["mean"] == pytest.approx(2.0) and pd.isna(t3["best_baseline"])
    assert _get(f, split="random", model="ridge", duration_s=3, task="lon", metric="rmse")["missing"]

    assert tables.make_table("table1", P, results_dir=results, allow_missing=True) == 0
    out = capsys.readouterr().out
    assert out.startswith("PARTIAL: 2 of 36 runs are missing")
    assert "| missing | missing | missing |" in out
    assert "| LSTM | Inte | " in out and "| missing | missing | missing |" in out.split("## Vehicle")[1]
    assert "* LSTM 9 s: missing" in out
    assert not (results / "table1.md").exists() and not (results / "table1.csv").exists()
    # vehicle split: TMMOE vs LSTM at 9 s cannot be decided without the LSTM run; at 6 s it is
    claims = collect.claims_frame(P, results, allow_missing=True)
    assert set(claims[claims.split == "vehicle"].claim) == {"TMMOE vs LSTM at 3 s", "TMMOE vs LSTM at 6 s",
                                                           "TMMOE 6 s vs 3 s", "TMMOE 6 s vs 9 s"}

    t2 = collect.table2_frame(P, results, allow_missing=True)
    assert _get(t2, split="random", removed="conflict", task="intent", metric="acc")["missing"]
    c = _get(t2, split="random", removed="coupling", task="intent", metric="acc")
    assert not c["missing"] and c["removing"] == "worse"
    assert tables.make_table("table2", P, results_dir=results, allow_missing=True) == 0
    out = capsys.readouterr().out
    assert "| Conflict indicator | Inte | missing | -- | -- |" in out and "conflict indicator: missing" in out

    # without --allow-missing the error stays
    with pytest.raises(InputError, match="1 of 12 run files are missing"):
        tables.make_table("table2", P, results_dir=results)


def test_each_runs_files_are_checked_once_for_all_the_tables(results, monkeypatch):
    """read_runs checks a run's predictions and history; the predictions are then read without a second check."""
    from collections import Counter

    from replication.scheduling import verify

    calls, check = Counter(), verify.verify_run

    def counting(path, *args, **kwargs):
        if not kwargs.get("model", True):
            calls[Path(path).name] += 1
        return check(path, *args, **kwargs)

    monkeypatch.setattr(verify, "verify_run", counting)
    assert tables.make_table("table1", P, results_dir=results, data_dir=results / "data", quiet=True) == 0
    assert len(calls) == len(plan.table1_runs(P)) + len(plan.baseline_runs(P))
    assert set(calls.values()) == {1}, calls
