"""Two clean ``make table1 PROFILE=smoke`` runs give byte-identical result files.

Both runs read the same synthetic samples file (the data step's determinism is
tested on its own in test_surrogate.py and test_processing_pipeline.py) and
write to their own RESULTS_DIR; they run side by side, one job each. Result,
history, prediction, baseline and table files must be equal byte for byte.
Only the wall-time files (``*.timing.json``, ``table1.timings.csv``) and the
``.keras`` models (Keras stores the save date in them) may differ.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from smoke_runs import ROOT, env, result_files, smoke_table1

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

def test_two_clean_make_table1_smoke_runs_are_byte_identical(tmp_path_factory):
    runs = smoke_table1(tmp_path_factory)
    a, b = runs["a"], runs["b"]
    files = result_files(a)
    assert result_files(b) == files
    runs_json = [f for f in files if f.parent.name == "runs" and f.name.count(".") == 1]
    # smoke: 2 models x 2 splits x 2 folds model runs, plus the baselines of each (split, fold)
    assert sum(f.name.startswith(("tmmoe_", "lstm_")) for f in runs_json) == 8, files
    assert Path("table1.csv") in files and Path("table1.md") in files
    for rel in files:
        assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel
    # test-set predictions of every model run (equal bytes mean equal trained weights) and of
    # the baselines of each (split, fold), which the bootstrap intervals of the table read
    assert sum(f.name.endswith(".predictions.npz") and f.name.startswith(("tmmoe_", "lstm_")) for f in files) == 8
    assert sum(f.name.endswith(".predictions.npz") and f.name.startswith("baselines_") for f in files) == 4
    # nothing half-written is left behind (atomic writes, finished runs clean their state)
    assert not [p for p in a.rglob("*") if ".tmp" in p.name or p.name.endswith(".partial")]


def test_damaged_run_files_stop_make_table1_naming_the_file_and_the_rebuild(tmp_path_factory, tmp_path):
    import shutil

    runs = smoke_table1(tmp_path_factory)
    copy = tmp_path / "results"
    shutil.copytree(runs["a"], copy)                 # mtimes kept: make sees every run as done
    run_dir = copy / "runs"
    model = sorted(run_dir.glob("tmmoe_*.keras"))[0]
    model.write_bytes(model.read_bytes()[: model.stat().st_size // 2])
    table_before = (copy / "table1.md").read_bytes()
    cmd = ["make", "--no-print-directory", "table1", "PROFILE=smoke", "JOBS=1", f"DATA_DIR={runs['data']}",
           f"RESULTS_DIR={copy}", f"CITYSIM_DIR={runs['data'].parent / 'no-csv'}"]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=env(), timeout=600)
    assert r.returncode != 0, r.stdout[-2000:]
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("error: ")]
    assert len(errors) == 1 and model.name in errors[0] and "Keras model archive" in errors[0], r.stderr
    assert "`make table1` trains it again" in errors[0] and "Table 1" not in r.stdout
    # the same for a damaged predictions file (the model restored), and nothing is collected from it
    shutil.copy2(runs["a"] / "runs" / model.name, model)
    pred = sorted(run_dir.glob("lstm_*.predictions.npz"))[0]
    pred.write_bytes(pred.read_bytes()[:-100])
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=env(), timeout=600)
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("error: ")]
    assert r.returncode != 0 and len(errors) == 1 and pred.name in errors[0] and "damaged" in errors[0], r.stderr
    assert (copy / "table1.md").read_bytes() == table_before
    # the table command itself refuses it too (not only make's check)
    t = subprocess.run([str(ROOT / ".venv" / "bin" / "tmmoe"), "table1", "--profile", "smoke", "--results-dir",
                        str(copy), "--quiet"], cwd=ROOT, capture_output=True, text=True, env=env(), timeout=600)
    assert t.returncode == 2 and pred.name in t.stderr and "Traceback" not in t.stderr
    # restored: make table1 goes through again without retraining
    shutil.copy2(runs["a"] / "runs" / pred.name, pred)
    ok = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=env(), timeout=600)
    assert ok.returncode == 0 and "verify-runs:" in ok.stdout and "Table 1" in ok.stdout, ok.stderr[-2000:]


def test_runs_back_from_the_store_without_their_model_make_the_same_table1(tmp_path_factory, tmp_path):
    """A stored TMMOE run comes back without its ``.keras`` (the store keeps a model under 1 MB only):
    ``make table1`` refuses it by name, ``make table1-stored`` (``make extension``'s) makes the same table."""
    import shutil

    runs = smoke_table1(tmp_path_factory)
    copy = tmp_path / "results"
    shutil.copytree(runs["a"], copy)
    models = sorted((copy / "runs").glob("tmmoe_*.keras"))
    assert models
    for model in models:
        model.unlink()
    (copy / "table1.md").unlink()                    # make must render it again
    args = ["PROFILE=smoke", "JOBS=1", f"DATA_DIR={runs['data']}", f"RESULTS_DIR={copy}",
            f"CITYSIM_DIR={runs['data'].parent / 'no-csv'}"]

    def make(target):
        return subprocess.run(["make", "--no-print-directory", target, *args], cwd=ROOT, capture_output=True,
                              text=True, env=env(), timeout=600)

    refused = make("table1")
    errors = [ln for ln in refused.stderr.splitlines() if ln.startswith("error: ")]
    assert refused.returncode != 0 and len(errors) == 1 and "the run's model file is missing" in errors[0], \
        refused.stderr[-2000:]
    assert not (copy / "table1.md").exists()
    ok = make("table1-stored")
    assert ok.returncode == 0, ok.stdout[-2000:] + ok.stderr[-2000:]
    assert "tmmoe run " not in ok.stdout and "Table 1" in ok.stdout     # nothing trained again
    assert (copy / "table1.md").read_bytes() == (runs["a"] / "table1.md").read_bytes()
    assert not list((copy / "runs").glob("tmmoe_*.keras"))
