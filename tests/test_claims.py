"""The claims machinery: the two-level bootstrap, the verdicts, and the store of finished runs.

The unit tests use fake runs (:func:`protocol_fixtures.write_fake_runs`) and toy predictions with
known answers; the end-to-end test runs ``make claims-6s claims-table`` on the ``claims-smoke``
profile: a killed run resumes, every run is stored, a second results directory (a fresh clone's)
trains nothing and gets the same table, and a damaged stored run stops make with its name.
"""

from __future__ import annotations

import io as _io
import json
import os
import signal
import subprocess
import sys
import tarfile
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from protocol_fixtures import make_data_dir, write_fake_data, write_fake_runs
from replication import profiles
from replication.errors import InputError
from replication.experiments import bootstrap, claims
from replication.scheduling import identity, store

P = profiles.get_profile("claims-smoke")
ROOT = Path(__file__).resolve().parent.parent


def _cell(offsets, vehicles=20, windows=3, spread=0.0) -> list[bootstrap.Predictions]:
    """One run per offset: a longitudinal prediction that is the truth plus ``offset`` (plus a per-vehicle
    ``spread``), so each run's RMSE is known."""
    keys = np.repeat(np.array([f"v{i:02d}" for i in range(vehicles)]), windows)
    truth = np.zeros((len(keys), 4), np.float32)
    per_vehicle = np.repeat(np.linspace(-spread, spread, vehicles), windows)[:, None]
    return [bootstrap.Predictions(keys, truth, truth + off + per_vehicle) for off in offsets]


# --- the two-level bootstrap ------------------------------------------------------------------
def test_identical_cells_differ_by_exactly_zero():
    c = claims.two_level(_cell([1.0, 2.0, 0.5]), _cell([1.0, 2.0, 0.5]), "rmse", 300, "t")
    assert c["diff"] == 0.0 and c["lo"] == 0.0 and c["hi"] == 0.0 and c["per_fold"] == [0.0, 0.0, 0.0]
    assert claims.verdict(c["lo"], c["hi"], -1) == "not resolved"


def test_the_fold_level_carries_the_training_variance():
    # every vehicle has the same error in a run, so the vehicle level adds nothing; the folds disagree:
    # differences -0.5, +0.5, -0.7. A resample that draws one fold three times (1 in 27 for each)
    # lies beyond the 2.5 % tails, so the interval runs from the worst fold to the best.
    a, b = _cell([0.5, 1.5, 0.3]), _cell([1.0, 1.0, 1.0])
    c = claims.two_level(a, b, "rmse", 1000, "t")
    assert c["per_fold"] == pytest.approx([-0.5, 0.5, -0.7], abs=1e-6)
    assert c["diff"] == pytest.approx(-0.7 / 3, abs=1e-6)
    assert c["lo"] == pytest.approx(-0.7, abs=1e-6) and c["hi"] == pytest.approx(0.5, abs=1e-6)
    assert claims.verdict(c["lo"], c["hi"], -1) == "not resolved"
    # the same mean difference on folds that agree is resolved
    agree = claims.two_level(_cell([0.8, 0.75, 0.7]), b, "rmse", 1000, "t")
    assert agree["hi"] < 0 and claims.verdict(agree["lo"], agree["hi"], -1) == "supported"
    assert claims.verdict(agree["lo"], agree["hi"], +1) == "contradicted"


def test_the_vehicle_level_carries_the_test_set_variance():
    # identical folds, errors that differ between vehicles: the interval is the vehicle bootstrap's
    a, b = _cell([0.0] * 3, spread=1.0), _cell([0.0] * 3, spread=0.9)
    c = claims.two_level(a, b, "rmse", 1000, "t")
    one = bootstrap.compare(a[:1], b[:1], "rmse", 1000, "t")
    assert c["diff"] == pytest.approx(one["diff"]) and c["lo"] < c["diff"] < c["hi"]
    assert c["hi"] - c["lo"] == pytest.approx(one["hi"] - one["lo"], rel=0.25)
    with pytest.raises(ValueError, match="same number of runs"):
        claims.two_level(a, b[:2], "rmse", 10, "t")


# --- verdicts on fake runs --------------------------------------------------------------------
def _fake(tmp_path, tmmoe_lon, lstm_lon=1.0):
    def model_value(spec):
        lon = tmmoe_lon[spec.fold] if spec.model == "tmmoe" else lstm_lon
        return (0.9 if spec.model == "tmmoe" else 0.8), lon, 0.2
    results = tmp_path / "claims-smoke"
    write_fake_runs(results, P, model_value, lambda name, spec: 0.5 if name in ("majority", "logistic_regression")
                    else 2.0)
    return results


def test_claims_of_fake_runs_are_decided_fold_by_fold(tmp_path):
    results = _fake(tmp_path, tmmoe_lon=(0.6, 0.7))
    cells, table, _ = claims.collect([(P, results), (profiles.get_profile("claims-smoke-causal"), tmp_path / "c")])
    lon = table[(table.task == "lon") & (table.cell == "6 s, random split")].iloc[0]
    assert lon.claim == "TMMOE beats LSTM" and lon.n == 2 and lon.verdict == "supported"
    assert lon["diff"] == pytest.approx(-0.35, abs=1e-4) and lon.per_fold == "-0.4000 -0.3000"
    acc = table[(table.task == "intent") & (table.cell == "6 s, random split")].iloc[0]
    assert acc.verdict == "supported" and acc["diff"] > 0
    t = cells[(cells.cell == "6 s, vehicle split") & (cells.model == "tmmoe") & (cells.task == "lon")].iloc[0]
    assert t.n == 2 and t["mean"] == pytest.approx(0.65, abs=1e-5) and t.sd == pytest.approx(np.std([0.6, 0.7], ddof=1), abs=1e-5)
    # the causal cell has no run yet: said so, never decided
    causal = table[table.cell == "6 s, vehicle split, causal inputs"]
    assert len(causal) == 3 and set(causal.verdict) == {"not yet computed"}
    md = claims.markdown(P, cells, table, ["Made from nothing."], claims.timing_frame([(P, results)]))
    assert "| TMMOE beats LSTM | 6 s, random split | Lon RMSE (m) | 2.323 vs 8.28 |" in md
    assert "0.6500 ± 0.0707 (n = 2) vs 1.0000 ± 0.0000 (n = 2)" in md
    assert "| not yet computed (0 of 2 models) |" in md and "none of 2 done vs none of 2 done" in md


def test_folds_that_disagree_leave_the_claim_unresolved_and_a_missing_fold_undecided(tmp_path):
    results = _fake(tmp_path, tmmoe_lon=(0.5, 1.6))
    _, table, _ = claims.collect([(P, results)])
    lon = table[(table.task == "lon") & (table.cell == "6 s, random split")].iloc[0]
    assert lon.verdict == "not resolved" and lon.lo < 0 < lon.hi
    for f in P.fold_ids[1:]:
        for path in (results / "runs").glob(f"lstm_6s_vehicle_f{f}.*"):
            path.unlink()
    _, table, _ = claims.collect([(P, results)])
    veh = table[table.cell == "6 s, vehicle split"]
    assert set(veh.verdict) == {"not yet computed"} and set(veh.n) == {1}


# --- the store --------------------------------------------------------------------------------
def _runs(tmp_path):
    results = _fake(tmp_path, tmmoe_lon=(0.6, 0.7))
    specs = store.planned(P)
    directory = tmp_path / "store"
    data = write_fake_data(tmp_path / "data", durations=(6,))
    for spec in specs:
        spec.files(results).timing.write_text(json.dumps({"wall_s": 12.5, "epoch_s": [6.0, 6.5]}))
        if spec.kind == "model":            # a stand-in for the Keras archive: a zip with a config
            with zipfile.ZipFile(spec.files(results).model, "w") as zf:
                zf.writestr("config.json", json.dumps({"run": spec.name}))
        store.put(spec.path(results), directory, data_dir=data)
    return results, specs, directory


def test_stored_runs_restore_byte_for_byte_and_newer_than_the_checkout(tmp_path):
    results, specs, directory = _runs(tmp_path)
    assert len(store.stored_names(directory)) == len(specs) == 8      # the model runs only
    # the test set's truths are kept once for all runs (they share one test set), spliced back exactly
    shared = sorted((directory / store.SHARED_DIR).iterdir())
    assert len(shared) == len(store.SHARED_ARRAYS)
    record = store.read_record(directory, specs[0].name)
    assert [c["member"] for c in record["spliced"][f"{specs[0].name}.predictions.npz"]] == list(store.SHARED_ARRAYS)
    fresh = tmp_path / "fresh"
    before = time.time() - 1
    out = store.restore(P, fresh, directory, data_dir=tmp_path / 'data')
    assert len(out["restored"]) == 8 and not out["present"] and not out["not stored"]
    for spec in specs:
        for role in ("result", "predictions", "history", "timing", "model"):
            src, dst = getattr(spec.files(results), role), getattr(spec.files(fresh), role)
            assert src.is_file() == dst.is_file()
            if src.is_file():
                assert dst.read_bytes() == src.read_bytes() and dst.stat().st_mtime >= before
    data = tmp_path / "data"
    assert store.restore(P, fresh, directory, data_dir=data)["present"] == [s.name for s in specs]   # restores nothing
    assert store.put(specs[0].path(results), directory, data_dir=data) == store.read_record(directory, specs[0].name)
    # every record names the samples file its run was made from, by content
    assert {store.read_record(directory, s.name)["samples"]["sha256"] for s in specs} == \
        {identity.samples_sha256(data / "samples_6s.npz")}
    assert not [p for p in (fresh / "runs").iterdir() if p.name.startswith(".")]


def _rewrite_archive(directory: Path, name: str, edit) -> None:
    path = directory / f"{name}.tar.xz"
    with tarfile.open(path, "r:xz") as tar:
        members = {m.name: tar.extractfile(m).read() for m in tar.getmembers()}
    edit(members)
    with tarfile.open(path, "w:xz") as tar:
        for n, data in members.items():
            info = tarfile.TarInfo(n)
            info.size = len(data)
            tar.addfile(info, _io.BytesIO(data))


@pytest.mark.parametrize("damage", ["archive byte", "result edited", "consistent edit", "record missing file",
                                    "shared part"])
def test_a_damaged_or_edited_stored_run_is_refused_by_name_and_nothing_is_served(tmp_path, damage):
    results, specs, directory = _runs(tmp_path)
    name = "tmmoe_6s_random_f0"
    if damage == "archive byte":
        path = directory / f"{name}.tar.xz"
        raw = bytearray(path.read_bytes())
        raw[len(raw) // 2] ^= 0xFF
        path.write_bytes(bytes(raw))
        where = path
    elif damage == "result edited":
        path = directory / f"{name}.json"
        path.write_text(path.read_text().replace('"acc"', '"acc" ', 1))
        where = path
    elif damage == "consistent edit":
        # predictions edited inside the archive and the store's record recomputed to match: the run's
        # own digests (in its result file) still refuse it
        def edit(members):      # a byte of the zip's central directory (the end of the file), not a spliced part
            members[f"{name}.predictions.npz"] = members[f"{name}.predictions.npz"][:-10] + b"0123456789"
        _rewrite_archive(directory, name, edit)
        record = json.loads((directory / f"{name}.store.json").read_text())
        with tarfile.open(directory / f"{name}.tar.xz", "r:xz") as tar:
            for m in tar.getmembers():
                data = tar.extractfile(m).read()
                if m.name in record["spliced"]:
                    pieces = {c["sha256"]: (directory / store.SHARED_DIR / c["sha256"]).read_bytes()
                              for c in record["spliced"][m.name]}
                    data = store.splice(data, record["spliced"][m.name], pieces)
                record["members"][m.name] = store._digest(data)
        record["archive"] = store._digest((directory / f"{name}.tar.xz").read_bytes())
        (directory / f"{name}.store.json").write_text(json.dumps(record))
        where = directory / f"{name}.json"
    elif damage == "record missing file":
        (directory / f"{name}.tar.xz").unlink()
        where = directory / f"{name}.tar.xz"
    else:                 # a shared piece cut short: every run that splices it in is refused
        cut = store.read_record(directory, name)["spliced"][f"{name}.predictions.npz"][0]
        where = directory / store.SHARED_DIR / cut["sha256"]
        where.write_bytes(where.read_bytes()[:-1])
    fresh = tmp_path / "fresh"
    with pytest.raises(InputError) as err:
        store.restore(P, fresh, directory, data_dir=tmp_path / 'data')
    msg = err.value.format()
    assert f"stored run {name} is refused" in msg and str(where) in msg and "make claims" in msg
    assert not (fresh / "runs" / f"{name}.json").exists()
    assert not [p for p in (fresh / "runs").glob(f"{name}*")]
    assert not [p for p in (fresh / "runs").glob(".*")]


def test_a_stored_run_made_from_other_data_is_refused_by_name_and_nothing_is_restored(tmp_path):
    results, specs, directory = _runs(tmp_path)
    data = tmp_path / "data"
    before = identity.samples_sha256(data / "samples_6s.npz")
    with np.load(data / "samples_6s.npz") as z:       # another processing: one target moved by a millimetre
        arrays = {k: z[k] for k in z.files}
    arrays["y_lon"][0, 0] += 1e-3
    np.savez_compressed(data / "samples_6s.npz", **arrays)
    after = identity.samples_sha256(data / "samples_6s.npz")
    assert after != before
    fresh = tmp_path / "fresh"
    with pytest.raises(InputError) as err:
        store.restore(P, fresh, directory, data_dir=data)
    msg = err.value.format()
    name = specs[0].name
    assert f"stored run {name} is refused" in msg and "samples_6s.npz" in msg and before[:12] in msg
    assert after[:12] in msg and f"{name}.store.json" in msg and "RETRAIN=1" in msg
    assert not (fresh / "runs").exists() or not list((fresh / "runs").iterdir())
    # the same arrays written again (another write time in the zip) are the same data
    arrays["y_lon"][0, 0] -= 1e-3
    np.savez_compressed(data / "samples_6s.npz", **arrays)
    assert identity.samples_sha256(data / "samples_6s.npz") == before
    assert len(store.restore(P, fresh, directory, data_dir=data)["restored"]) == len(specs)


def _stored_real_layout_run(tmp_path):
    """A stored run whose test targets are the test part that real-format samples give its split and fold,
    with its record's samples digest removed (a run stored before records carried one)."""
    from replication.experiments import dataset
    from replication.scheduling import verify

    data = make_data_dir(tmp_path / "data", durations=(6,), n_vehicles=30, windows=8)
    spec = store.planned(P)[0]
    samples, part = dataset.prepare(data, spec.duration, P, spec.split, spec.fold)
    test = samples.take(part.test)
    results = tmp_path / "results"
    arrays = {"sample_index": test.index, "recording": test.recording, "car_id": test.car_id, "t_end": test.t_end,
              "intent_true": test.y_intent, "lon_true": test.y_lon, "lat_true": test.y_lat,
              "intent_prob": np.eye(3, dtype=np.float32)[test.y_intent], "lon_pred": test.y_lon, "lat_pred": test.y_lat}
    from replication import io
    io.write_npz(spec.files(results).predictions, **arrays)
    io.write_json(spec.path(results), {"run": {"kind": "model", "profile": P.name, "duration": spec.duration,
                                               "split": spec.split, "fold": spec.fold, "drop": None,
                                               "model": spec.model},
                                       "data": {"file": "samples_6s.npz"},
                                       "files": verify.digests(spec.path(results))})
    with zipfile.ZipFile(spec.files(results).model, "w") as zf:      # a stand-in for the Keras archive
        zf.writestr("config.json", "{}")
    directory = tmp_path / "store"
    store.put(spec.path(results), directory, data_dir=data)
    path = directory / f"{spec.name}.store.json"
    record = json.loads(path.read_text())
    del record["samples"]
    path.write_text(json.dumps(record))
    return spec, data, directory


def test_attest_records_the_digest_only_where_the_stored_targets_equal_the_local_samples(tmp_path):
    spec, data, directory = _stored_real_layout_run(tmp_path)
    with pytest.raises(InputError, match="names no samples digest"):      # an old record is not served unchecked
        store.restore(P, tmp_path / "fresh", directory, data_dir=data)
    with np.load(data / "samples_6s.npz") as z:
        original = {k: z[k] for k in z.files}
    moved = {**original, "y_lat": original["y_lat"] + np.float32(0.01)}
    np.savez_compressed(data / "samples_6s.npz", **moved)
    assert store.attest(P, directory, data) == {"attested": [], "carried": [], "differ": [spec.name]}
    assert "samples" not in store.read_record(directory, spec.name)
    np.savez_compressed(data / "samples_6s.npz", **original)
    assert store.attest(P, directory, data) == {"attested": [spec.name], "carried": [], "differ": []}
    entry = store.read_record(directory, spec.name)["samples"]
    assert entry["file"] == "samples_6s.npz" and entry["sha256"] == identity.samples_sha256(data / "samples_6s.npz")
    assert "window by window" in entry["checked"]
    assert store.attest(P, directory, data)["carried"] == [spec.name]
    assert store.restore(P, tmp_path / "fresh", directory, data_dir=data)["restored"] == [spec.name]


def test_a_different_run_under_a_stored_name_is_refused(tmp_path):
    results, specs, directory = _runs(tmp_path)
    spec = specs[0]
    other = tmp_path / "other"
    write_fake_runs(other, P, lambda s: (0.5, 3.0, 0.4), lambda name, s: 0.6 if name in ("majority",
                    "logistic_regression") else 3.0)
    with zipfile.ZipFile(spec.files(other).model, "w") as zf:
        zf.writestr("config.json", "{}")
    with pytest.raises(InputError, match="a different run"):
        store.put(spec.path(other), directory, data_dir=tmp_path / 'data')
    with pytest.raises(InputError, match="differs from the stored run"):
        store.restore(P, other, directory, data_dir=tmp_path / 'data')


def test_every_run_stored_in_the_repository_is_intact_and_planned():
    root = ROOT / "store"
    for directory in sorted(d for d in root.iterdir() if d.is_dir()) if root.is_dir() else []:
        prof = profiles.get_profile(directory.name)
        planned = {s.name for s in store.planned(prof)}
        for name in store.stored_names(directory):
            assert name in planned, f"{directory}/{name} is not a run of profile {prof.name}"
            data = store.read_stored(directory, name)
            result = json.loads(data[f"{name}.json"])
            assert result["run"]["profile"] == prof.name and f"{name}.predictions.npz" in data
            # every stored run names the samples it was made from (store put, or store attest after its
            # test targets were checked equal to the samples, window by window)
            samples = store.read_record(directory, name).get("samples") or {}
            assert samples.get("file") == result["data"]["file"] and len(samples.get("sha256", "")) == 64, name
        leftovers = {p.name.split(".")[0] for p in directory.iterdir() if p.is_file()} - set(store.stored_names(directory))
        assert not leftovers, f"files in {directory} without a record: {sorted(leftovers)}"
        used = {c["sha256"] for n in store.stored_names(directory)
                for cuts in store.read_record(directory, n).get("spliced", {}).values() for c in cuts}
        pieces = {p.name for p in (directory / store.SHARED_DIR).glob("*")}
        assert pieces == used, f"shared pieces no run splices in: {sorted(pieces - used)}"


# --- make claims on the smoke profile ----------------------------------------------------------
KILLER = """
import os, signal, sys
from replication.experiments import protocol_log
class Killing(protocol_log.ProtocolLog):
    def on_train_batch_end(self, batch, logs=None):
        if self.entries and batch == 0:       # epoch 0 is logged and backed up; epoch 1 is under way
            os.kill(os.getpid(), signal.SIGKILL)
protocol_log.ProtocolLog = Killing
from replication import cli
sys.exit(cli.main(sys.argv[1:]))
"""


def _env() -> dict:
    return {**os.environ, "TF_CPP_MIN_LOG_LEVEL": "2", "PYTHONHASHSEED": "0"}


@pytest.mark.e2e
@pytest.mark.slow
def test_make_claims_stores_resumes_restores_and_refuses(tmp_path):
    data = make_data_dir(tmp_path / "data", durations=(6,), n_vehicles=30, windows=8)
    (data / ".done").touch()
    (tmp_path / "no-csv").mkdir()
    st = tmp_path / "store"

    def make(results, *goals):
        cmd = ["make", "--no-print-directory", *goals, "CLAIMS=claims-smoke", "JOBS=1", f"DATA_DIR={data}",
               f"STORE_ROOT={st}", f"CLAIMS_RESULTS_DIR={results}", f"CLAIMS_CAUSAL_RESULTS_DIR={results}-causal",
               f"CITYSIM_DIR={tmp_path / 'no-csv'}"]
        return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=_env(), timeout=1500)

    a = tmp_path / "a"
    name = "tmmoe_6s_random_f0"
    killed = subprocess.run([sys.executable, "-c", KILLER, "run", "--profile", "claims-smoke", "--model", "tmmoe",
                             "--duration", "6", "--split", "random", "--fold", "0", "--data-dir", str(data),
                             "--out", str(a / "runs" / f"{name}.json"), "--verbose", "0"],
                            cwd=ROOT, capture_output=True, text=True, env=_env(), timeout=600)
    assert killed.returncode == -signal.SIGKILL, killed.stderr[-2000:]
    r = make(a, "claims-6s", "claims-table")
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    # the killed run resumed from its checkpoint: only its second epoch was trained again
    assert len(json.loads((a / "runs" / f"{name}.timing.json").read_text())["epoch_s"]) == 1
    n_runs = len(store.planned(P))
    assert len(store.stored_names(st / "claims-smoke")) == n_runs == 8
    assert "store: 0 run(s) restored" in r.stdout
    md = (a / "claims.md").read_text()
    assert "# The paper's claims on two models per cell" in md and "(2 of 2 models)" in md
    assert "not yet computed (0 of 2 models)" in md        # the causal cell was not asked for

    # a fresh clone's results: everything restored, nothing trained, the same tables
    b = tmp_path / "b"
    r = make(b, "claims-6s", "claims-table")
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert f"store: {n_runs} run(s) restored" in r.stdout
    assert "tmmoe run " not in r.stdout and "tmmoe baselines " not in r.stdout
    assert not (a / "runs" / "baselines_6s_random_f0.json").exists()     # the claims make no baselines run
    for f in ("claims.md", "claims.csv", "claims_cells.csv"):
        assert (b / f).read_bytes() == (a / f).read_bytes(), f

    # a damaged stored run stops make with its name, before anything trains or is collected
    archive = st / "claims-smoke" / "lstm_6s_vehicle_f1.tar.xz"
    archive.write_bytes(archive.read_bytes()[:-50])
    c = tmp_path / "c"
    r = make(c, "claims-6s")
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("error: ")]
    assert r.returncode != 0 and len(errors) == 1, r.stderr[-2000:]
    assert str(archive) in errors[0] and "lstm_6s_vehicle_f1 is refused" in errors[0]
    assert "Traceback" not in r.stderr and not (c / "runs" / "lstm_6s_vehicle_f1.json").exists()
    assert "tmmoe run " not in r.stdout


def test_the_numbers_docs_claims_md_quotes_are_the_stored_runs():
    """docs/claims.md's window counts and store sizes are those of the stored run it names."""
    text = " ".join((ROOT / "docs" / "claims.md").read_text().split())
    directory, name = ROOT / "store" / "claims", "tmmoe_6s_random_f0"
    result = json.loads((directory / f"{name}.json").read_text())
    assert f"{result['data']['n_fit']:,} fitting and {result['data']['n_val']:,} validation windows at 6 s" in text
    record = store.read_record(directory, name)
    size = sum((directory / f"{name}{suffix}").stat().st_size for suffix in (".json", ".tar.xz", ".store.json"))
    files = sum(m["bytes"] for m in record["members"].values())
    shared = sum(c["bytes"] for cuts in record["spliced"].values() for c in cuts)
    assert f"a TMMOE run at 6 s takes {size / 1e6:.2f} MB (of {files / 1e6:.1f} MB of files, its model not kept), " \
           f"and the truths of a cell {shared / 1e6:.2f} MB once" in text
    assert f"{profiles.CLAIMS.bootstrap:,} resamples" in text
