"""`tmmoe fresh-clone`: a make target timed in a fresh clone of HEAD."""

from __future__ import annotations

import subprocess
import sys

import pytest

from replication import config
from replication.tools import fresh_clone


def test_render_reports_wall_time_commit_and_load():
    m = {"commit": "abc1234", "dirty": True, "target": "table1", "wall_s": 1940.4, "exit": 0, "cores": 2,
         "load_mean": 2.1, "load_max": 3.5, "date": "2026-12-14", "log": "/tmp/x.log"}
    text = fresh_clone.render(m)
    assert "| `make table1` | 1,940 s (32.3 min) | succeeded | 2 | 2.1 on average, at most 3.5" in text
    assert "commit abc1234 (the checkout had uncommitted changes" in text
    assert "FAILED (exit 2, see /tmp/x.log)" in fresh_clone.render({**m, "exit": 2})


def _tables(root, lon="1.5037", provenance="Made from model runs of commit `abc`."):
    (root / "record").mkdir(parents=True)
    (root / "record" / "table1.csv").write_text(
        f"model,split,task,duration,rmse\nTMMOE,vehicle,lon,9,{lon}\nLSTM,vehicle,lon,9,1.36\n")
    (root / "record" / "table1.md").write_text(f"# Table 1\n\n{provenance}\n\n| TMMOE | {lon} |\n")
    return root


def test_compare_finds_every_differing_cell_and_ignores_the_provenance_line(tmp_path):
    here = _tables(tmp_path / "here")
    same = _tables(tmp_path / "same" / "results", provenance="Made from model runs of commit `def`.")
    rows = {r["file"]: r for r in fresh_clone.compare(same, here)}
    assert rows["record/table1.csv"]["differences"] == [] and rows["record/table1.csv"]["size"] == 10
    assert rows["record/table1.md"]["differences"] == []                 # only the commits differ
    assert rows["record/overlap.csv"]["missing"] == "this checkout"
    other = _tables(tmp_path / "other" / "results", lon="1.5651")
    rows = {r["file"]: r for r in fresh_clone.compare(other, here)}
    assert rows["record/table1.csv"]["differences"] == ["row 2, column 'rmse': '1.5651' against '1.5037'"]
    assert rows["record/table1.md"]["differences"] == ["line 5: '| TMMOE | 1.5651 |' against '| TMMOE | 1.5037 |'"]
    text = fresh_clone.render_comparison(fresh_clone.compare(other, here), tmp_path / "other", "1234567", "2026-12-17")
    assert "| `record/table1.csv` | 10 cells | 1 |" in text and f"0 of {len(fresh_clone.COMPARED)} files identical." in text
    assert "- `record/table1.csv` row 2, column 'rmse': '1.5651' against '1.5037'" in text


def test_the_record_counts_tensorflows_start_up_lines():
    assert fresh_clone.TF_NOISE.search("E0000 00:00:1798 node_def_util.cc:682] NodeDef mentions attribute x")
    assert fresh_clone.TF_NOISE.search("W0000 00:00:17 gpu_device.cc] failed call to cuInit: UNKNOWN ERROR")
    assert not fresh_clone.TF_NOISE.search("store: 24 run(s) restored into results/claims/runs")
    m = {"commit": "abc1234", "dirty": False, "target": "table1", "wall_s": 540.0, "exit": 0, "cores": 2,
         "load_mean": 1.0, "load_max": 1.5, "date": "2026-12-24", "log": "/tmp/x.log", "tf_noise": 0}
    assert "Lines of TensorFlow's start-up log in its output: 0." in fresh_clone.render(m)


@pytest.mark.e2e
def test_fresh_clone_times_a_target_in_a_clone_of_head(tmp_path):
    clone = tmp_path / "clone"
    out = subprocess.run([sys.executable, "-m", "replication.cli", "fresh-clone", "--dir", str(clone),
                          "--target", "help", "--results-dir", str(tmp_path / "results")],
                         capture_output=True, text=True, cwd=config.ROOT)
    assert out.returncode == 0, out.stderr
    text = (tmp_path / "results" / "fresh_clone_help.md").read_text()
    head = subprocess.run(["git", "-C", str(config.ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                          text=True, check=True).stdout.strip()
    assert f"commit {head}" in text and "| `make help` |" in text and "succeeded" in text
    assert (clone / "Makefile").is_file() and not (clone / ".venv").exists()
    again = subprocess.run([sys.executable, "-m", "replication.cli", "fresh-clone", "--dir", str(clone)],
                           capture_output=True, text=True, cwd=config.ROOT)
    assert again.returncode == 2 and "already exists" in again.stderr
