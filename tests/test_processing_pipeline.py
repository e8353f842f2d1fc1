"""`tmmoe data` end to end on a directory of CitySim-schema files built by hand."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from replication import cli
from replication.processing import samples
from toys import citysim_csv, make_markings, markings_csv, toy_traffic

pytest.importorskip("replication.data.citysim")

@pytest.fixture(scope="module")
def source(tmp_path_factory):
    d = tmp_path_factory.mktemp("citysim")
    citysim_csv(toy_traffic()).to_csv(d / "rec1.csv", index=False)
    markings_csv(make_markings(noise=0.1)).to_csv(d / "lane_markings.csv", index=False)
    return d


@pytest.mark.e2e
def test_tmmoe_data_writes_events_samples_and_report(source, tmp_path, capsys):
    out = tmp_path / "data"
    code = cli.main(["data", "--source", str(source), "--data-dir", str(out), "--lane-keepers", "2",
                     "--durations", "3", "6", "--stride", "4"])
    assert code == 0
    ev = pd.read_csv(out / "events.csv")
    assert list(ev.columns) == ["recording", "carId", "direction", "intention", "from_lane", "to_lane",
                                "lcd_start_s", "lce_start_s", "lce_end_s"]
    assert (ev["recording"] == "rec1").all()
    assert sorted(ev.loc[ev.intention != "LK", "carId"]) == [1, 2]
    assert (ev["intention"] == "LK").sum() == 2
    for d in (3, 6):
        with np.load(out / f"samples_{d}s.npz", allow_pickle=False) as z:
            assert z["X"].shape[1] == 10 * d and set(z["car_id"]) <= set(ev["carId"])
    assert not (out / "samples_9s.npz").exists()
    rep = json.loads((out / "data_report.json").read_text())
    assert rep["processing"]["vehicles"]["lane_changers"] == 2
    assert rep["processing"]["settings"]["stride"] == 4
    text = (out / "data_report.md").read_text()
    assert "LCD duration" in text and text.strip() in capsys.readouterr().out


@pytest.mark.e2e
def test_tmmoe_data_rejects_bad_input(source, tmp_path, capsys):
    assert cli.main(["data", "--source", str(tmp_path / "nope"), "--data-dir", str(tmp_path / "o")]) == 2
    assert "source directory does not exist" in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    assert cli.main(["data", "--source", str(empty), "--data-dir", str(tmp_path / "o")]) == 2
    assert "lane_markings.csv is missing" in capsys.readouterr().err
    assert cli.main(["data", "--source", str(source), "--data-dir", str(tmp_path / "o"), "--stride", "0"]) == 2
    assert "--stride" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_lcd_stride_adds_every_step_inside_the_lcd_stage():
    t = np.round(np.arange(200) * 0.1, 4)
    coarse = samples.window_ends(t, 30, 10, lce_start=12.0, lcd_start=10.0)
    dense = samples.window_ends(t, 30, 10, lce_start=12.0, lcd_start=10.0, lcd_stride=1)
    assert set(coarse) <= set(dense)
    inside = dense[(t[dense] >= 10.0) & (t[dense] < 12.0)]
    assert len(inside) == 20 and np.all(np.diff(inside) == 1)
    assert np.all(np.diff(dense[t[dense] < 10.0]) == 10)


@pytest.mark.e2e
@pytest.mark.slow
def test_tmmoe_data_on_the_smoke_surrogate(tmp_path_factory):
    """`make data` on a SUMO surrogate (the smoke outputs the figure tests share)."""
    from figure_fixtures import smoke_outputs

    out = Path(smoke_outputs(tmp_path_factory.getbasetemp())["DATA_DIR"])
    assert (out / "road.json").is_file() and (out / "figure_vehicles.npz").is_file()
    rep = json.loads((out / "data_report.json").read_text())["processing"]
    assert set(rep["carriageways"]) == {"+x", "-x"}
    assert all(c["lanes"] == 3 for c in rep["carriageways"].values())
    assert rep["vehicles"]["lane_changers"] > 0
    assert 0.5 < rep["durations_s"]["lcd"]["mean"] < 4.0 and 1.0 < rep["durations_s"]["lce"]["mean"] < 6.0
    ev = pd.read_csv(out / "events.csv")
    for d in (3, 6, 9):
        with np.load(out / f"samples_{d}s.npz", allow_pickle=False) as z:
            assert len(z["X"]) > 0 and np.isfinite(z["X"]).all()
            lc = ev.set_index(["recording", "carId"])
            for rec, car, t_end in zip(z["recording"][:200], z["car_id"][:200], z["t_end"][:200]):
                e = lc.loc[(rec, car)]
                assert e["intention"] == "LK" or t_end < e["lce_start_s"]


def test_lane_keeper_table_leaves_edge_causes_out_of_its_steady_share():
    """The steady column drops wide excursions, slow steps and track ends, nothing else."""
    from replication.processing import realism

    rows = []
    for car, (amp, speed) in enumerate([(0.1, 25.0), (0.6, 25.0), (0.1, 12.0)]):
        t = np.arange(100) / 10.0                                     # 10 s at 10 Hz
        d = 1.875 + amp * np.sin(2 * np.pi * t / 10.0)                 # lane 0 of 3.75 m
        rows.append(pd.DataFrame({"recording": "r", "car_id": car, "t": t, "s": speed * t, "d": d,
                                  "lane": 0, "lane_width": 3.75, "v_lon": speed,
                                  "v_lat": np.gradient(d, t)}))
    steps = pd.concat(rows, ignore_index=True)
    r = realism.lane_keeper_lateral(steps, np.ones(len(steps), bool))
    steady = sum(row["steady_steps"] for row in r["by_position"])
    # car 0 only (car 1 spans 1.2 m, car 2 drives 12 m/s), without its first and last 1.5 s
    assert steady == int(((t >= 1.5) & (t <= t[-1] - 1.5)).sum())
    assert sum(row["steps"] for row in r["by_position"]) == 300
    assert r["steady_max_over_median"] is None                      # no bin has 200 steady steps


@pytest.mark.e2e
@pytest.mark.slow
def test_make_table1_smoke_causal_trains_on_the_causal_inputs(tmp_path_factory, tmp_path):
    """The causal twin of the smoke profile end to end on the same data: its runs read
    ``samples_6s_causal.npz``, its tables say so and report the sigmas' check."""
    import os
    import subprocess

    from figure_fixtures import smoke_outputs

    from replication import config

    v = smoke_outputs(tmp_path_factory.getbasetemp())
    results = tmp_path / "smoke-causal"
    proc = subprocess.run(["make", "--no-print-directory", "table1", "PROFILE=smoke-causal", "JOBS=2",
                           f"DATA_DIR={v['DATA_DIR']}", f"RESULTS_DIR={results}", f"STAMP={v['STAMP']}"],
                          cwd=config.ROOT, capture_output=True, text=True,
                          env={**os.environ, "TF_CPP_MIN_LOG_LEVEL": "3"})
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-3000:]
    table = (results / "table1.md").read_text()
    assert "profile `smoke-causal`" in table and "Inputs: causal" in table
    assert "Eq. 16's sigmas at the reported epoch" in table
    runs = sorted((results / "runs").glob("*_f0.json"))
    assert runs
    for path in runs:
        r = json.loads(path.read_text())
        assert r["data"]["file"] == "samples_6s_causal.npz"
        if r["run"]["kind"] == "model":
            assert r["profile"]["inputs"] == "causal"
            assert set(r["training"]["sigmas"]) == {"intent", "lon", "lat", "within_tolerance"}
            with np.load(path.with_name(path.stem + ".predictions.npz")) as z:
                assert z["val_intent_prob"].shape == (r["data"]["n_val"], 3)
    # what the look-ahead is worth: the smoke Table 1 (paper inputs) against this one, cell by cell
    from replication.experiments import lookahead
    from replication import profiles

    out = tmp_path / "lookahead"
    out.mkdir()
    args = argparse.Namespace(profile="smoke", results_dir=v["RESULTS_DIR"], causal_results_dir=str(results),
                              out_dir=str(out))
    assert lookahead.command(args) == 0
    frame = pd.read_csv(out / "lookahead.csv")
    smoke = profiles.get_profile("smoke")
    cells = lookahead._cells(smoke)
    assert len(frame) == len(smoke.splits) * len(smoke.durations) * len(cells)
    assert set(frame.verdict) <= {"better", "worse", "not resolved"}
    assert np.allclose(frame["diff"], frame.causal - frame.paper, atol=2e-4)
    assert ((frame.lo <= frame["diff"] + 1e-4) & (frame["diff"] <= frame.hi + 1e-4)).all()
    md = (out / "lookahead.md").read_text()
    assert md.startswith("# What the look-ahead is worth: profile `smoke` against `smoke-causal`")
    assert "Made from model runs of commit" in md and "| TMMOE | Inte Acc |" in md
    plan_text = subprocess.run(["make", "-n", "--no-print-directory", "lookahead", "PROFILE=smoke",
                                f"STAMP={v['STAMP']}"], cwd=config.ROOT, capture_output=True, text=True).stdout
    assert "--causal-results-dir results/smoke-causal" in plan_text

