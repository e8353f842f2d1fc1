"""The record (docs/record.md): its cells, its make rules, its pages on fake runs, and the overlap."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import subprocess

import numpy as np
import pandas as pd
import pytest

from protocol_fixtures import make_data_dir, write_fake_data, write_fake_runs
from replication import config, profiles
from replication.errors import InputError
from replication.experiments import dataset, record
from replication.scheduling import identity, store
from replication.scheduling import record as cells

CLAIMS, CAUSAL = (profiles.get_profile(p) for p in cells.PROFILES)


# --- the cells ----------------------------------------------------------------------------------
def test_the_record_starts_from_the_claims_runs_and_grows_in_the_issue_order():
    assert [g.key for g in cells.GROUPS] == ["claims", "a", "b", "c", "d", "e", "f"]
    claims_runs = {(p, s.name) for p, s in cells.group("claims").runs()}
    # the claims group is exactly the claims profiles' own model runs: the record reuses them as they are
    from replication.scheduling import plan
    assert claims_runs == {(p, s.name) for p in cells.PROFILES for s in plan.table1_runs(profiles.get_profile(p))}
    b = cells.group("b").runs()
    assert {s.name for _, s in b} == {f"tmmoe_6s_random_f{k}_no-{g}" for k in range(3) for g in ("coupling", "conflict")}
    assert {(p, s.duration, s.split) for p, s in cells.group("e").runs()} == \
        {(cells.CAUSAL, d, "random") for d in (3, 6, 9)}
    assert {s.model for _, s in cells.group("f").runs()} == {"lstm-cv-lon"}
    assert len(cells.CELLS) == 12 and len(set(cells.CELLS)) == 12
    assert all(s.kind == "baselines" for _, s in cells.group("a").runs())
    with pytest.raises(InputError, match="unknown record group"):
        cells.group("z")


def test_the_cell_list_is_no_part_of_a_runs_identity():
    # a record run is a run of its profile: growing the cells changes no profile, so no stored run's identity
    assert "record" not in json.dumps(CLAIMS.as_dict()) and CLAIMS.cell_ids == ((6, "random"), (6, "vehicle"),
                                                                                (3, "random"), (9, "random"))
    planned = {s.name for s in store.planned(CLAIMS)}
    assert {s.name for s in cells.model_runs(cells.PAPER)} <= planned       # restored like the claims runs
    assert not [s for s in store.planned(profiles.FAST) if s.drop and s.split == "random"]


def test_the_make_rules_store_every_model_run_and_no_baselines_run():
    frag = cells.make_fragment()
    for prof, spec in cells.runs():
        target = f"$(RECORD_RESULTS_{prof})/runs/{spec.name}.json:"
        assert target in frag, target
        recipe = frag.split(target, 1)[1].split("\n")[1]
        assert f"--profile {prof}" in recipe and "--out $@" in recipe
        assert ("RECORD_PUT" in recipe) == (spec.kind == "model")
    for g in cells.GROUPS:
        assert f"RECORD_RUNS_{g.key} :=" in frag


@pytest.mark.e2e
def test_make_record_runs_trains_the_group_it_is_given_and_nothing_else(tmp_path):
    (tmp_path / ".done").touch()
    r = subprocess.run(["make", "-n", "--no-print-directory", "record-runs", "GROUP=b", f"DATA_DIR={tmp_path}",
                        f"STORE_ROOT={tmp_path / 'store'}"], cwd=config.ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "for p in claims claims-causal; do" in r.stdout and "store restore --profile $p" in r.stdout
    assert "for g in b; do" in r.stdout and "record-group G=$g" in r.stdout
    table = subprocess.run(["make", "-n", "--no-print-directory", "table1", f"DATA_DIR={tmp_path}"], cwd=config.ROOT,
                           capture_output=True, text=True)
    assert table.returncode == 0 and "record-table TABLE=1" in table.stdout and "tmmoe run " not in table.stdout
    fast = subprocess.run(["make", "-n", "--no-print-directory", "table1", "PROFILE=fast", f"DATA_DIR={tmp_path}"],
                          cwd=config.ROOT, capture_output=True, text=True)
    assert fast.returncode == 0 and "record-table" not in fast.stdout and "tmmoe run " in fast.stdout


# --- the pages on fake runs ----------------------------------------------------------------------
def _fake_record(tmp_path, tmmoe_lon=(0.6, 0.7, 0.65), lstm_lon=1.0, ridge=0.8):
    """Fake runs of every claims cell (folds 0-2) with the baselines, and Table 2's removals at 6 s."""
    def model_value(spec):
        lon = tmmoe_lon[spec.fold] if spec.model == "tmmoe" else lstm_lon
        if spec.drop:
            lon += 0.5
        return (0.9 if spec.model == "tmmoe" else 0.8), lon, 0.2

    def baseline_value(name, spec):
        return 0.5 if name in ("majority", "logistic_regression") else (ridge if name == "ridge" else 2.0)

    results = {p: tmp_path / p for p in cells.PROFILES}
    write_fake_runs(results[cells.PAPER], dataclasses.replace(CLAIMS, table2_splits=("random",)), model_value,
                    baseline_value)
    write_fake_runs(results[cells.CAUSAL], CAUSAL, model_value, baseline_value)
    return results


def test_the_record_decides_only_cells_of_three_models_and_names_the_target_of_the_rest(tmp_path):
    results = _fake_record(tmp_path)
    rec = record.Record(results, tmp_path / "no-store")
    frame, verdicts = record.table1_frames(rec)
    lon = verdicts[(verdicts.kind == "paper's claim") & (verdicts.claim == "TMMOE beats LSTM")
                   & (verdicts.cell == "6 s, random split") & (verdicts.task == "lon")].iloc[0]
    assert lon.n == 3 and lon.verdict == "supported" and lon["diff"] == pytest.approx(-0.35, abs=1e-4)
    # against the best baseline: ridge (0.8 m) is the best longitudinal baseline; TMMOE beats it, the LSTM does not
    vs = verdicts[(verdicts.kind == "network vs best baseline") & (verdicts.cell == "6 s, random split")
                  & (verdicts.task == "lon")]
    assert set(vs.b.dropna()) == {"ridge"}
    assert vs[vs.a == "tmmoe"].iloc[0].verdict == "network better"
    assert vs[vs.a == "lstm"].iloc[0].verdict == "baseline better"
    assert vs[vs.a == "lstm-cv-lon"].iloc[0].verdict == "not yet computed"
    tm = frame[(frame.cell == "6 s, random split") & (frame.row == "tmmoe") & (frame.task == "lon")
               & (frame.metric == "rmse")].iloc[0]
    assert tm.n == 3 and tm["mean"] == pytest.approx(0.65, abs=1e-5) and tm.paper == 2.323
    grown = frame[(frame.cell == "3 s, vehicle split") & (frame.row == "tmmoe")]
    assert set(grown.n) == {0}
    md = record.table1_markdown(frame, verdicts, ["Made from fakes."], record.retrain_lines(rec))
    assert "SUMO surrogate of Freeway B" in md and "CitySim" in md
    assert "0.6500 ± 0.0500 (n = 3) (2.323)" in md
    assert "`make record-runs GROUP=c`: 3 s, vehicle split; 9 s, vehicle split" in md
    assert "| 6 s, random split | TMMOE | Lon RMSE (m) | Ridge (last step) |" in md
    # a missing fold: shown with its n, never decided
    for path in (results[cells.PAPER] / "runs").glob("lstm_6s_random_f2.*"):
        path.unlink()
    rec = record.Record(results, tmp_path / "no-store")
    _, verdicts = record.table1_frames(rec)
    lon = verdicts[(verdicts.kind == "paper's claim") & (verdicts.claim == "TMMOE beats LSTM")
                   & (verdicts.cell == "6 s, random split") & (verdicts.task == "lon")].iloc[0]
    assert lon.n == 2 and lon.verdict == "not yet computed" and lon.train == "make record-runs"


def test_the_per_horizon_errors_are_each_folds_rmse_at_that_step(tmp_path):
    results = _fake_record(tmp_path)                  # a fake prediction is the truth plus a constant
    frame = record.horizon_frame(record.Record(results, tmp_path / "no-store"))
    tm = frame[(frame.cell == "6 s, random split") & (frame.row == "tmmoe") & (frame.task == "lon")]
    assert list(tm.horizon_s) == list(record.HORIZONS_S) and set(tm.n) == {3}
    assert tm["mean"].to_numpy() == pytest.approx([0.65] * 3, abs=1e-5)
    ridge = frame[(frame.cell == "6 s, random split") & (frame.row == "ridge") & (frame.task == "lon")]
    assert ridge["mean"].to_numpy() == pytest.approx([0.8] * 3, abs=1e-5)
    lines = "\n".join(record.horizon_markdown(frame))
    assert "| 6 s, random split | TMMOE | Lon | 0.6500 ± 0.0500 (n = 3) |" in lines
    assert "3 s, vehicle split |" not in lines                           # no network done there


def test_the_findings_count_the_verdicts_of_the_cells_of_three_models_and_name_the_surrogate(tmp_path):
    results = _fake_record(tmp_path)
    rec = record.Record(results, tmp_path / "no-store")
    _, verdicts = record.table1_frames(rec)
    _, t2 = record.table2_frames(rec)
    md = record.summary_markdown(verdicts, t2, None, ["Made from fakes."])
    assert "SUMO surrogate of Freeway B" in md and "never on CitySim" in md
    assert "longitudinal RMSE supported in 5 of 5 cells (TMMOE minus LSTM -0.350 m)" in md
    assert "TMMOE, longitudinal RMSE against Ridge (last step): network better in 3 of 3" in md
    assert "**Table 2, without the coupling degree** (6 s, random split, n = 3)" in md


def test_table2_of_the_record_says_whether_a_removal_hurts(tmp_path):
    results = _fake_record(tmp_path)
    frame, verdicts = record.table2_frames(record.Record(results, tmp_path / "no-store"))
    lon = verdicts[(verdicts["drop"] == "coupling") & (verdicts.task == "lon") & (verdicts.metric == "rmse")].iloc[0]
    # the paper: removing the coupling degree raises the lon RMSE (2.4021 against 2.323); here by 0.5 m, every fold
    assert lon.n == 3 and lon.verdict == "supported" and lon["diff"] == pytest.approx(0.5, abs=1e-4)
    md = record.table2_markdown(frame, verdicts, ["Made from fakes."], [])
    assert "| Coupling degree |" in md and "supported (3 of 3 models)" in md


def test_a_restored_run_made_from_other_samples_than_the_baselines_is_refused(tmp_path):
    results = _fake_record(tmp_path)
    data = write_fake_data(tmp_path / "data", durations=(6,))
    name = "tmmoe_6s_random_f0"
    result = results[cells.PAPER] / "runs" / f"{name}.json"
    root = tmp_path / "store"
    (root / cells.PAPER).mkdir(parents=True)
    entry = {"file": "samples_6s.npz", "sha256": "f" * 64, "checked": "by hand"}
    (root / cells.PAPER / f"{name}.store.json").write_text(json.dumps(
        {"archive": {"bytes": 0, "sha256": ""},
         "members": {result.name: {"sha256": hashlib.sha256(result.read_bytes()).hexdigest()}}, "samples": entry}))
    rec = record.Record(results, root)
    with pytest.raises(InputError) as err:
        record.table1_frames(rec, data)
    assert f"run {name} was made from other data" in err.value.format() and "RETRAIN=1" in err.value.format()
    entry["sha256"] = identity.samples_sha256(data / "samples_6s.npz")
    (root / cells.PAPER / f"{name}.store.json").write_text(json.dumps(
        {"archive": {"bytes": 0, "sha256": ""},
         "members": {result.name: {"sha256": hashlib.sha256(result.read_bytes()).hexdigest()}}, "samples": entry}))
    served = record.Record(results, root)
    record.table1_frames(served, data)         # the same samples: served
    spec = next(s for s in store.planned(CLAIMS) if s.name == name)
    assert served.stored_samples(cells.PAPER, spec) == entry["sha256"]
    # a run trained here (its result differs from the stored one) is not a restored run: no store record applies
    result.write_text(result.read_text() + " ")
    assert record.Record(results, root).stored_samples(cells.PAPER, spec) is None


# --- the overlap ---------------------------------------------------------------------------------
def test_overlap_is_the_share_of_test_windows_with_a_near_twin_in_training(tmp_path):
    data = make_data_dir(tmp_path / "data", durations=(6,), n_vehicles=30, windows=8)
    frame = record.overlap(data, durations=(6,))
    assert set(frame[frame.split == "vehicle"]["share_0.5s"]) == {0.0}       # no test vehicle is in training
    row = frame[(frame.split == "random") & (frame.fold == 0) & (frame.training == "fitting")].iloc[0]
    samples, part = dataset.prepare(data, 6, CLAIMS, "random", 0)
    keys, t = samples.keys(), samples.t_end
    expected = {g: np.mean([np.any((keys[part.fit] == keys[i]) & (np.abs(t[part.fit] - t[i]) <= g + 1e-6))
                            for i in part.test]) for g in record.OVERLAP_GAPS_S}
    assert row["share_0.1s"] == pytest.approx(expected[0.1], abs=1e-6)
    assert row["share_0.5s"] == pytest.approx(expected[0.5], abs=1e-6) and row["share_0.5s"] > 0
    wider = frame[(frame.split == "random") & (frame.training == "fitting + validation")]
    assert (wider["share_0.5s"].to_numpy() >= frame[(frame.split == "random") &
                                                    (frame.training == "fitting")]["share_0.5s"].to_numpy()).all()
    assert "| 6 s | random |" in "\n".join(record.overlap_markdown(frame))


# --- the diagnosis screen (issue 47) --------------------------------------------------------------
def fake_screen_runs(results: dict, tmp_path, name, profile, lon_of, keep_folds=None):
    """Fake runs of ``profile`` (accuracy 0.9, lon RMSE ``lon_of(spec)``, lat 0.2) in ``tmp_path/name``, recorded
    in ``results``; ``keep_folds``: only those folds' model runs are kept."""
    results[name] = tmp_path / name
    write_fake_runs(results[name], profile, lambda s: (0.9, lon_of(s), 0.2),
                    lambda n, s: 0.5 if n in ("majority", "logistic_regression") else 2.0)
    for path in [*(results[name] / "runs").glob("tmmoe_*"), *(results[name] / "runs").glob("lstm_*")]:
        if keep_folds is not None and not any(f"_f{k}." in path.name for k in keep_folds):
            path.unlink()


def test_the_screen_pairs_each_variant_with_the_lstm_and_says_what_explains_the_gap(tmp_path):
    from replication.experiments import screen

    def fake(name, profile, lon_of, keep_folds=None):
        fake_screen_runs(results, tmp_path, name, profile, lon_of, keep_folds)

    results = {}
    fake("fast", profiles.FAST, lambda s: 1.3 if s.model == "tmmoe" else 1.0)
    fake("fast-causal", profiles.get_profile("fast-causal"), lambda s: 1.6 if s.model == "tmmoe" else 1.4)
    fake("claims", profiles.CLAIMS, lambda s: 1.1 if s.model == "tmmoe" else 1.0)
    for name, lon in (("diag-fixed-sigma", 1.05), ("diag-one-expert", 1.3), ("diag-literal-eq16", 1.35),
                      ("diag-regression-only", 1.25)):
        fake(name, profiles.DIAGNOSES[name], lambda s, lon=lon: lon, keep_folds=(0,))   # the first pass: fold 0
    fake("diag-fixed-sigma-causal", profiles.get_profile("diag-fixed-sigma-causal"), lambda s: 1.45, (0,))
    fake("diag-fixed-sigma-claims", profiles.CONFIRMATIONS["diag-fixed-sigma-claims"], lambda s: 1.02)

    frame = screen.frame(screen.Screen(results))
    f = frame[frame.section == "paper"].set_index("variant")
    assert f.loc[screen.PAPERS, "n"] == 1 and f.loc[screen.PAPERS, "diff"] == pytest.approx(0.3, abs=1e-4)
    fixed = f.loc["diag-fixed-sigma"]
    assert fixed.n == 1 and fixed["diff"] == pytest.approx(0.05, abs=1e-4) and fixed.lat_diff == pytest.approx(0)
    assert fixed.gap_closed == pytest.approx(1 - 0.05 / 0.3, abs=1e-3) and fixed.explains == "closes half"
    assert f.loc["diag-one-expert", "explains"] == "does not move" and f.loc["diag-one-expert", "gap_closed"] == 0
    # against the paper's TMMOE on the same windows: level (one expert) does not move the gap, worse moves it
    assert f.loc["diag-one-expert", "tmmoe_diff"] == pytest.approx(0, abs=1e-4)
    lit = f.loc["diag-literal-eq16"]
    assert lit.tmmoe_diff == pytest.approx(0.05, abs=1e-4) and lit.tmmoe_lo > 0
    assert lit.explains == "moves, does not explain" and pd.isna(f.loc[screen.PAPERS, "tmmoe_diff"])
    assert f.loc["diag-no-tcn", "n"] == 0
    # trained without the intention: its untrained intention head is no accuracy
    assert pd.isna(f.loc["diag-regression-only", "intent_acc"]) and f.loc["diag-regression-only", "n"] == 1
    # the causal vehicle-split cell pairs the twin with fast-causal's LSTM; the confirmation with the claims LSTM
    c = frame[frame.section == "causal"].set_index("variant")
    assert c.loc["diag-fixed-sigma", "n"] == 1 and c.loc["diag-fixed-sigma", "diff"] == pytest.approx(0.05, abs=1e-4)
    assert c.loc["diag-fixed-sigma", "gap_closed"] == pytest.approx(0.75, abs=1e-3)
    k = frame[frame.section == "confirmation"].set_index("variant")
    assert k.loc[screen.PAPERS, "n"] == 3 and k.loc["diag-fixed-sigma", "n"] == 3
    assert k.loc["diag-fixed-sigma", "gap_closed"] == pytest.approx(0.8, abs=1e-3)
    assert screen.decisive(frame) == "diag-fixed-sigma" and set(screen.COSTS) == set(screen.VARIANTS)
    assert screen.drawn(frame) == ("diag-fixed-sigma",)
    text = screen.answer(frame)
    assert "`diag-fixed-sigma`" in text and "closing 80 % of the gap" in text and "n = 3" in text
    assert "(on every window, the claims protocol) goes from +0.100 m [" in text     # the claims TMMOE's gap
    assert "; so does" not in text          # no other variant explains the gap in the fakes
    # beside a confirmed answer: another confirmed variant with its own numbers, one screened only with fast's
    two = frame.copy()
    two.loc[(two.section == "confirmation") & (two.variant == "diag-one-expert"),
            ["n", "explains", "gap_closed", "diff", "lo", "hi"]] = [3, "closes half", 0.7, 0.03, 0.01, 0.05]
    two.loc[(two.section == "paper") & (two.variant == "diag-one-expert"), ["explains", "gap_closed"]] = \
        ["closes half", 0.6]
    two.loc[(two.section == "paper") & (two.variant == "diag-literal-eq16"), ["explains", "gap_closed"]] = \
        ["closes half", 0.55]
    both = screen.answer(two)
    assert screen.drawn(two) == ("diag-fixed-sigma", "diag-one-expert") and screen.drawn(two, 3)[2] == "diag-literal-eq16"
    assert "; so does the twelve experts (one instead), `diag-one-expert`: +0.030 m [+0.010, +0.050] (n = 3), " \
           "closing 70 %" in both and both.count("`diag-one-expert`") == 1
    assert "`diag-literal-eq16`: +0.350 m" in both and "(n = 1, on `fast`'s windows), closing 55 %" in both
    assert "+0.020 m [" in text and "`diag-literal-eq16`" in text and "not what costs" in text
    md = screen.markdown(frame, ["Made from fakes."], text)
    assert "| `diag-regression-only`: (d) TMMOE on the two regression tasks only (eq. 16 without the intention) | 1 | " \
           "not trained |" in md
    assert "(n = 1)" in md and "not yet computed (`make diagnosis-screen`)" in md and "never the paper's TMMOE" in md
    assert "| moves, does not explain; n = 3 wanted |" in md and "| does not move |" in md
    assert md.count("## 6 s") == 3 and "## The answer" in md
    # a confirmation on fewer than three folds is reported beside the screen's answer, not as it
    partial = frame[~((frame.section == "confirmation") & (frame.variant == "diag-fixed-sigma"))].copy()
    row = frame[(frame.section == "confirmation") & (frame.variant == "diag-fixed-sigma")].iloc[0].to_dict()
    partial = pd.concat([partial, pd.DataFrame([{**row, "n": 1}])], ignore_index=True)
    text = screen.answer(partial)
    assert "(n = 1), closing 83 % of the gap (so far on 1 of 3 folds" in text and "so far: +0.020 m" in text
    other = partial.copy()
    other.loc[(other.section == "paper") & (other.variant == "diag-one-expert"), ["explains", "gap_closed"]] = \
        ["holds 0", 0.6]
    assert "; so does the twelve experts (one instead), `diag-one-expert`: +0.300 m" in screen.answer(other)
    # nothing screened yet: the answer says so, and names no variant
    bare = screen.frame(screen.Screen({"fast": results["fast"]}))
    assert screen.decisive(bare) is None and screen.answer(bare).startswith("No variant screened so far (0 of 7")


def test_a_variant_under_another_schedule_is_decided_against_its_own_lstm_trained_as_long(tmp_path):
    """(g) closes 67 % of the gap against fast's LSTM; against its own LSTM, trained as long (and 0.15 m better
    for it), it closes 17 %: that row decides, and the answer says that the schedule is not what costs it."""
    from replication.experiments import screen

    results = {}
    fake_screen_runs(results, tmp_path, "fast", profiles.FAST, lambda s: 1.3 if s.model == "tmmoe" else 1.0)
    fake_screen_runs(results, tmp_path, "diag-no-tcn", profiles.DIAGNOSES["diag-no-tcn"], lambda s: 0.95, (0,))
    fake_screen_runs(results, tmp_path, "diag-longer", profiles.DIAGNOSES["diag-longer"], lambda s: 1.1, (0,))
    own = screen.OWN_LSTM["diag-longer"]
    assert profiles.DIAGNOSES[own].models == ("lstm",) and own not in screen.VARIANTS
    assert (profiles.DIAGNOSES[own].epochs, profiles.DIAGNOSES[own].patience) == \
        (profiles.DIAGNOSES["diag-longer"].epochs, profiles.DIAGNOSES["diag-longer"].patience)
    fake_screen_runs(results, tmp_path, own, profiles.DIAGNOSES[own], lambda s: 0.85, (0,))
    frame = screen.frame(screen.Screen(results))
    f = frame[frame.section == "paper"].set_index("variant")
    lit, mine = f.loc["diag-longer"], f.loc["diag-longer" + screen.AGAINST_OWN]
    assert lit.explains == "closes half" and lit.gap_closed == pytest.approx(2 / 3, abs=1e-3) and lit.overridden
    assert mine.n == 1 and mine["diff"] == pytest.approx(0.25, abs=1e-4) and mine.lat_diff == pytest.approx(0)
    assert mine.gap_closed == pytest.approx(1 - 0.25 / 0.3, abs=1e-3) and mine.explains == "does not explain"
    assert pd.isna(mine.tmmoe_diff) and mine.against == own and not mine.overridden
    assert screen.decisive(frame) == "diag-no-tcn" and screen.drawn(frame) == ("diag-no-tcn",)
    text = screen.answer(frame)
    assert "; so does" not in text and "`diag-longer` closes 67 % of it against `fast`'s LSTM, but paired with its " \
        f"own LSTM, `{own}`, trained as long, it gives +0.250 m [" in text and "closing 17 %." in text
    md = screen.markdown(frame, ["Made from fakes."], text)
    assert "| closes half; n = 3 wanted; see the row below |" in md
    assert f"| `diag-longer` against its own LSTM: (g) TMMOE trained longer, paired with `{own}`: the LSTM trained " \
        "as long" in md and "(its numbers: that LSTM's) | 1 | 0.9000 | 0.8500 | 0.2000 | +0.2500 [" in md
    # against its own LSTM, explaining: that row is the one the answer names; the row above is not counted twice
    fake_screen_runs(results, tmp_path, own, profiles.DIAGNOSES[own], lambda s: 1.05, (0,))
    frame = screen.frame(screen.Screen(results))
    text = screen.answer(frame)
    assert f"; so does too short a training (a schedule three times as long instead), `diag-longer` paired with its " \
        f"own LSTM, `{own}`: +0.050 m [" in text and text.count("`diag-longer`") == 1
    assert screen.drawn(frame) == ("diag-no-tcn", "diag-longer")
    # own LSTM on fewer folds than the variant: it asks for them, decides nothing yet, and the variant is named once
    fake_screen_runs(results, tmp_path, "diag-longer", profiles.DIAGNOSES["diag-longer"], lambda s: 1.1)
    fake_screen_runs(results, tmp_path, screen.REFERENCE, profiles.DIAGNOSES[screen.REFERENCE],   # folds 1 and 2
                     lambda s: 1.3 if s.model == "tmmoe" else 1.0)
    frame = screen.frame(screen.Screen(results))
    f = frame[frame.section == "paper"].set_index("variant")
    assert f.loc["diag-longer", "n"] == 3 and not f.loc["diag-longer", "overridden"]
    assert screen.wanted(f.loc["diag-longer" + screen.AGAINST_OWN].to_dict() | {"variant": "diag-longer"
                                                                             + screen.AGAINST_OWN}) == "; n = 3 wanted"
    text = screen.answer(frame)
    assert screen.decisive(frame) == "diag-longer" and text.count("`diag-longer`") == 1     # not again as its own row
    assert "; so does the TCN shared layer" in text and "paired with its own LSTM" not in text
    # beside another decisive variant, (g) is named once, by its row against its own LSTM
    fake_screen_runs(results, tmp_path, "diag-no-tcn", profiles.DIAGNOSES["diag-no-tcn"], lambda s: 0.95)
    frame = screen.frame(screen.Screen(results))
    text = screen.answer(frame)
    assert screen.decisive(frame) == "diag-no-tcn" and text.count("`diag-longer`") == 1
    assert f"; so does too short a training (a schedule three times as long instead), `diag-longer` paired with its " \
        f"own LSTM, `{own}`: +0.050 m [" in text
    # nothing explains but (g) against fast's LSTM, which its own LSTM overrides: the answer says both
    bare = {k: v for k, v in results.items() if k != "diag-no-tcn"}
    fake_screen_runs(bare, tmp_path, own, profiles.DIAGNOSES[own], lambda s: 0.85)
    frame = screen.frame(screen.Screen(bare))
    text = screen.answer(frame)
    assert screen.decisive(frame) is None and text.startswith(f"No variant screened so far (1 of {len(screen.VARIANTS)}")
    assert "or closes half the gap; not too short a training" in text and "(n = 3), closing 17 %." in text
    # a variant's own LSTM not yet trained: its row is named as it is, and waits for its runs
    md = screen.markdown(screen.frame(screen.Screen({"fast": results["fast"]})), [], "")
    assert f"| `diag-longer`{screen.AGAINST_OWN}: (g) TMMOE trained longer, paired with `{own}`:" in md


def test_the_answer_rests_on_the_screen_where_the_confirmation_does_not_explain(tmp_path):
    """A variant that explains on `fast`'s windows but not on every window: the answer gives the screen's
    numbers and says the confirmation does not confirm it."""
    from replication.experiments import screen

    results = {}
    fake_screen_runs(results, tmp_path, "fast", profiles.FAST, lambda s: 1.3 if s.model == "tmmoe" else 1.0)
    fake_screen_runs(results, tmp_path, "claims", profiles.CLAIMS, lambda s: 1.1 if s.model == "tmmoe" else 1.0)
    fake_screen_runs(results, tmp_path, "diag-no-tcn", profiles.DIAGNOSES["diag-no-tcn"], lambda s: 1.0, (0,))
    fake_screen_runs(results, tmp_path, "diag-no-tcn-claims", profiles.CONFIRMATIONS["diag-no-tcn-claims"],
                     lambda s: 1.09)
    frame = screen.frame(screen.Screen(results))
    k = frame[frame.section == "confirmation"].set_index("variant")
    assert k.loc["diag-no-tcn", "n"] == 3 and k.loc["diag-no-tcn", "explains"] not in screen.EXPLAINING
    assert screen.decisive(frame) == "diag-no-tcn"
    text = screen.answer(frame)
    assert "(on `fast`'s windows) goes from +0.300 m [" in text and "(n = 1), closing 100 % of the gap" in text
    assert "On every window (the claims protocol) it is not confirmed: +0.090 m [" in text and "on 3 of 3 folds" in text


def test_a_variant_explains_the_gap_where_its_interval_holds_0_or_it_closes_half_else_it_may_move_it():
    from replication.experiments import screen

    assert screen.verdict(-0.01, 0.02, 0.9, moves=True) == "holds 0"
    assert screen.verdict(0.01, 0.05, 0.5, moves=True) == "closes half"
    assert screen.verdict(0.01, 0.05, 0.49, moves=True) == "moves, does not explain"
    assert screen.verdict(0.01, 0.05, -0.4, moves=True) == "moves, does not explain"     # worse moves it too
    assert screen.verdict(0.01, 0.05, None, moves=False) == "does not move"
    row = {"variant": "diag-one-expert", "n": 1, "explains": "moves, does not explain", "tmmoe_lo": 0.02,
           "tmmoe_hi": 0.1}
    assert screen.wanted(row) == "; n = 3 wanted" and screen.wanted({**row, "n": 3}) == ""
    assert screen.wanted({**row, "tmmoe_lo": -0.02, "explains": "does not move"}) == ""


def test_a_resumed_runs_wall_time_is_its_last_legs_mean_epoch_times_its_epochs(tmp_path):
    from replication.experiments import screen
    from replication.scheduling.plan import RunSpec

    spec = RunSpec("model", 6, "random", 0, model="tmmoe")
    s = screen.Screen({"fast": tmp_path})
    timing = spec.files(tmp_path).timing
    timing.parent.mkdir(parents=True)
    timing.write_text(json.dumps({"epoch_s": [10.0, 30.0], "wall_s": 42.0}))
    assert s.wall("fast", spec, 2) == (42.0, False)
    assert s.wall("fast", spec, 5) == (pytest.approx(105.0), True)      # resumed: 2 of its 5 epochs timed
    assert s.wall("other", spec, 5) == (0.0, False)


def test_the_screen_writes_its_page_answer_and_curves(tmp_path):
    from replication.experiments import screen

    results = {"fast": tmp_path / "fast"}
    write_fake_runs(results["fast"], profiles.FAST, lambda s: (0.9, 1.2 if s.model == "tmmoe" else 1.0, 0.2),
                    lambda n, s: 1.0)
    for model in ("tmmoe", "lstm"):
        io_path = results["fast"] / "runs" / f"{model}_6s_random_f0.history.json"
        io_path.write_text(json.dumps({k: [0.5, 0.1, 0.02] for k in ("loss", "intent_loss", "lon_loss", "lat_loss",
                                                                   "val_intent_loss", "val_lon_loss", "sigma_intent")}))
    assert screen.make_screen(tmp_path / "out", results, quiet=True, figures_dir=tmp_path / "fig") == 0
    answer = (tmp_path / "out" / "answer.md").read_text()
    assert answer.startswith("**Why TMMOE loses longitudinally**") and "Made from" in answer
    assert (tmp_path / "fig" / "loss_curves.png").stat().st_size > 0
    f = screen.frame(screen.Screen(results))
    row = f[(f.section == "paper") & (f.variant == screen.PAPERS)].iloc[0]
    # at the reported epoch: the last one where the run names none
    assert row.lon_loss == pytest.approx(0.02) and row.intent_sigma2 == pytest.approx(4e-4)


def test_each_confirmation_is_its_variant_on_the_claims_protocol():
    from replication.scheduling import plan

    assert set(profiles.CONFIRMATIONS) == {n + profiles.CONFIRM_SUFFIX for n in profiles.DIAGNOSES if n != "diag-reference"}
    claims_fields = ("batch_size", "window_stride", "max_samples", "folds", "folds_run", "min_delta", "inputs")
    for name, conf in profiles.CONFIRMATIONS.items():
        diag = profiles.DIAGNOSES[name.removesuffix(profiles.CONFIRM_SUFFIX)]
        own = diag.name in profiles.REFERENCES_OF.values()      # a variant's own LSTM: the LSTM alone
        assert profiles.get_profile(name) is conf and conf.models == (("lstm",) if own else ("tmmoe",))
        assert conf.cell_ids == ((6, "random"),)
        assert all(getattr(conf, k) == getattr(profiles.CLAIMS, k) for k in claims_fields), name
        assert (conf.tmmoe_kwargs, conf.loss_kwargs, conf.log_sigma_scale) == \
            (diag.tmmoe_kwargs, diag.loss_kwargs, diag.log_sigma_scale)
        assert conf.diagnosis.startswith(diag.diagnosis) and "diagnosis" in conf.as_dict()
        # its runs have the claims runs' test windows: the same cell, folds and partition
        assert [s.name for s in plan.table1_runs(conf)] == [f"{conf.models[0]}_6s_random_f{k}" for k in range(3)]
    for longer in (profiles.CONFIRMATIONS["diag-longer-claims"], profiles.CONFIRMATIONS["diag-longer-reference-claims"]):
        assert (longer.epochs, longer.patience, longer.lr_decay_after) == (3 * profiles.CLAIMS.epochs,
                                                                          3 * profiles.CLAIMS.patience,
                                                                          3 * profiles.CLAIMS.lr_decay_after)
        assert longer.lr_decay ** 3 == pytest.approx(profiles.CLAIMS.lr_decay, rel=1e-5)
    assert profiles.CONFIRMATIONS["diag-fixed-sigma-claims"].epochs == profiles.CLAIMS.epochs


@pytest.mark.e2e
def test_the_screen_targets_train_only_the_variants_named(tmp_path):
    from replication.experiments import screen

    def make_var(name, *args, expr=None):
        show = tmp_path / "show.mk"                       # read after the Makefile: its variables are set
        show.write_text(f"$(info {name}={expr or f'$({name})'})\n")
        out = subprocess.run(["make", "--no-print-directory", "-s", "-f", "Makefile", "-f", str(show), *args, "help"],
                             cwd=config.ROOT, capture_output=True, text=True, check=True).stdout
        return out.splitlines()[0].removeprefix(f"{name}=").split()

    assert sorted(make_var("DIAG")) == sorted(screen.VARIANTS)      # neither the references nor a variant's own LSTM
    # the screen and the confirmation train a variant's own LSTM beside it, and only its
    assert make_var("OWN", expr="$(call OWN_LSTM,diag-longer diag-no-tcn)") == [profiles.REFERENCES_OF["diag-longer"]]
    assert make_var("SCREEN_CELL", "SCREEN_INPUTS=causal") == ["6s_vehicle"]
    assert set(make_var("SCREEN_STORED")) == {"fast", "fast-causal", "claims"} | {
        n for n in profiles.PROFILES if n.startswith("diag-")}
    missing = subprocess.run(["make", "--no-print-directory", "diagnosis-confirm"], cwd=config.ROOT,
                             capture_output=True, text=True)
    assert missing.returncode == 2 and "CONFIRM=diag-" in missing.stderr
