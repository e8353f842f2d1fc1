"""The smoke pipeline the slow tests share: ``make table1 PROFILE=smoke`` from clean (a helper module, no tests).

:func:`smoke_table1` builds it once per session and results directory on one synthetic samples file;
conftest.SHARED_UNITS keeps every module that calls it on one xdist worker.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

from protocol_fixtures import make_data_dir

ROOT = Path(__file__).resolve().parent.parent
_RUNS: dict[str, Path] = {}


def env() -> dict:
    return {**os.environ, "TF_CPP_MIN_LOG_LEVEL": "2", "PYTHONHASHSEED": "0"}


def smoke_table1(tmp_path_factory, names=("a", "b")) -> dict[str, Path]:
    """``make table1 PROFILE=smoke`` from clean into RESULTS_DIR ``name`` for each of ``names``.

    Runs once per session and name (side by side, one job each) on one shared
    synthetic samples file; returns ``{"data": DATA_DIR, name: RESULTS_DIR, ...}``.
    """
    if "data" not in _RUNS:
        base = tmp_path_factory.mktemp("reproducibility")
        data = make_data_dir(base / "data", durations=(6,), n_vehicles=30, windows=8)
        (data / ".done").touch()      # the samples are given: make must not rerun `tmmoe data`
        (base / "no-csv").mkdir()
        _RUNS["data"] = data
    data = _RUNS["data"]
    procs = {}
    for name in names:
        if name in _RUNS:
            continue
        cmd = ["make", "--no-print-directory", "table1", "PROFILE=smoke", "JOBS=1", f"DATA_DIR={data}",
               f"RESULTS_DIR={data.parent / name}", f"CITYSIM_DIR={data.parent / 'no-csv'}"]
        procs[name] = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                       text=True, env=env())
    for name, proc in procs.items():
        out, err = proc.communicate(timeout=1800)
        assert proc.returncode == 0, out[-3000:] + err[-3000:]
        assert "Table 1" in out
        _RUNS[name] = data.parent / name
    return dict(_RUNS)


def result_files(results_dir: Path) -> list[Path]:
    return sorted(p.relative_to(results_dir) for p in results_dir.rglob("*")
                  if p.is_file() and p.suffix in (".json", ".csv", ".md", ".npz")
                  and not p.name.endswith((".timing.json", "timings.csv")))
