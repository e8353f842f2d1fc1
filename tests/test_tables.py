"""Table 1 and Table 2: aggregation over folds, paper values, baseline and claim verdicts."""

from __future__ import annotations

import argparse
import dataclasses

import pandas as pd
import pytest

from protocol_fixtures import write_fake_runs
from replication.errors import InputError
from replication.experiments import plan, profiles, tables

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
    return {"constant_velocity": 4.0, "constant_acceleration": 3.0, "ridge": 3.5,
            "majority": 0.5, "logistic_regression": 0.85}[name]


@pytest.fixture()
def results(tmp_path, monkeypatch):
    monkeypatch.setitem(profiles.PROFILES, "smoke", P)
    write_fake_runs(tmp_path, P, model_value, baseline_value)
    return tmp_path


def _get(frame, **kw):
    sel = frame
    for k, v in kw.items():
        sel = sel[sel[k] == v]
    assert len(sel) == 1, kw
    return sel.iloc[0]


def test_table1_means_sds_paper_values_and_baseline_flags(results):
    f = tables.table1_frame(P, results)
    r = _get(f, split="vehicle", model="tmmoe", duration_s=6, task="intent", metric="acc")
    assert r["mean"] == pytest.approx(0.95) and r["sd"] == pytest.approx(0.0141421, abs=1e-6)
    assert r["n_folds"] == 2 and r["paper"] == 0.9544
    assert r["best_baseline"] == "logistic_regression" and bool(r["beats_best_baseline"]) is True
    lstm = _get(f, split="random", model="lstm", duration_s=3, task="lon", metric="rmse")
    assert lstm["paper"] == 7.831 and lstm["best_baseline"] == "constant_acceleration"
    assert bool(lstm["beats_best_baseline"]) is False
    assert _get(f, split="random", model="lstm", duration_s=3, task="intent", metric="acc")["beats_best_baseline"] == False  # noqa: E712
    cv = _get(f, split="random", model="constant_velocity", duration_s=9, task="lon", metric="mae")
    assert cv["mean"] == pytest.approx(3.2) and pd.isna(cv["paper"])
    assert pd.isna(_get(f, split="random", model="tmmoe", duration_s=3, task="intent", metric="auc_LCR")["mean"])


def test_table1_markdown_and_command(results, capsys):
    args = argparse.Namespace(table="table1", profile="smoke", results_dir=str(results), quiet=False)
    assert tables.command(args) == 0
    printed = capsys.readouterr().out
    md = (results / "table1.md").read_text()
    assert md in printed
    assert "## Random split over samples (the paper's)" in md and "## Vehicle-level split" in md
    assert "| TMMOE | Inte | 0.9100 ± 0.0141 (0.9222) |" in md
    assert "| Majority class | Inte | 0.5000 ± 0.0000 | -- | -- |" in md
    assert "* LSTM 3 s: Inte Acc no (0.8100 vs 0.8500, logistic regression (last step)); Lon RMSE no" in md
    assert "* TMMOE better than LSTM on Inte Acc: 3 s yes, 6 s yes, 9 s yes" in md
    assert "* TMMOE best at 6 s on Lon RMSE: yes (best at 6 s)" in md
    assert "* TMMOE best at 6 s on Lat RMSE: no" in md  # all equal: the first (3 s) wins
    csv = (results / "table1.csv").read_bytes()
    assert tables.command(args) == 0
    assert (results / "table1.csv").read_bytes() == csv and (results / "table1.md").read_text() == md
    assert (results / "table1.timings.csv").exists()


def test_table2_removal_verdicts(results):
    f = tables.table2_frame(P, results)
    assert _get(f, split="random", removed="coupling", task="intent", metric="acc")["paper"] == 0.9157
    c = _get(f, split="random", removed="conflict", task="intent", metric="acc")
    assert c["change_vs_full"] == pytest.approx(-0.10) and bool(c["removing_hurts"]) is True
    lat = _get(f, split="vehicle", removed="coupling", task="lat", metric="rmse")
    assert bool(lat["removing_hurts"]) is False
    md = tables.table2_markdown(f, P)
    assert "| None (full TMMOE) | Inte | 0.9500 ± 0.0141 (0.9544) |" in md
    assert "* without the coupling degree, worse on: Inte Acc yes (-0.0500); Lon RMSE yes (+1.0000)" in md
    assert "Lat RMSE no (-0.0100)" in md


def test_missing_or_foreign_runs_are_input_errors(results):
    spec = plan.table1_runs(P)[3]
    spec.path(results).unlink()
    with pytest.raises(InputError, match=r"1 of 24 run files are missing.*make table1 PROFILE=smoke"):
        tables.table1_frame(P, results)
    with pytest.raises(InputError, match="made with profile 'smoke', not 'fast'"):
        tables.read_runs(plan.table2_runs(P)[:1], results, profiles.FAST)
