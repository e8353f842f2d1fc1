"""`tmmoe status` on a partly finished results directory: counts per table, running runs, ETA."""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
import time

import pytest

from replication import cli, io, profiles
from replication.scheduling import plan, status

P = profiles.SMOKE   # D = 6 s only: 8 Table 1 runs, 4 baselines, 6 Table 2 runs of which 2 are Table 1's


def _done(results, spec, wall):
    io.write_json(spec.files(results).timing, {"wall_s": wall, "epoch_s": [wall]})
    io.write_json(spec.path(results), {"run": {"profile": P.name}})


def _lock(results, spec, pid, heartbeat, started):
    path = spec.files(results).lock
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"host": socket.gethostname(), "pid": pid, "token": "t", "started": started,
                                "heartbeat": heartbeat}))
    os.utime(path, (heartbeat, heartbeat))


def _dead_pid():
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


@pytest.mark.e2e
def test_status_counts_a_partly_finished_directory_and_estimates_what_is_left(tmp_path, capsys):
    t1, bl, t2 = plan.table1_runs(P), plan.baseline_runs(P), plan.table2_runs(P)
    tm = [s for s in t1 if s.model == "tmmoe"]
    ls = [s for s in t1 if s.model == "lstm"]
    _done(tmp_path, tm[0], 60.0)            # TMMOE: 60 s at D = 6 -> 10 s per s of D
    _done(tmp_path, tm[1], 120.0)           # ... and 20: the mean rate is 15 s/s, 90 s per run
    _done(tmp_path, ls[0], 30.0)            # LSTM: 5 s/s, 30 s per run
    _done(tmp_path, bl[0], 6.0)             # baselines: 1 s/s, 6 s per run
    now = time.time()
    _lock(tmp_path, tm[2], os.getpid(), now, now - 30)           # running for 30 s: 60 s left
    _lock(tmp_path, ls[1], _dead_pid(), now, now - 10)           # its holder died: missing
    _lock(tmp_path, ls[2], 1, now - 1000, now - 2000)            # heartbeat long gone: missing
    ls[2].files(tmp_path).partial.mkdir()

    s = status.summary(P, tmp_path)
    assert s["tables"]["Table 1"] == {"done": 3, "running": 1, "missing": 4, "total": 8}
    assert s["tables"]["baselines"] == {"done": 1, "running": 0, "missing": 3, "total": 4}
    # Table 2: 4 drop runs (missing) and the 2 full TMMOE runs at 6 s on the vehicle split (Table 1's too)
    full_t2 = {r.name for r in t2 if not r.drop}
    done_t2 = sum(1 for r in (tm[0], tm[1], ls[0]) if r.name in full_t2)
    running_t2 = int(tm[2].name in full_t2)
    assert s["tables"]["Table 2"] == {"done": done_t2, "running": running_t2,
                                      "missing": 6 - done_t2 - running_t2, "total": 6}
    assert s["total"] == {"done": 4, "running": 1, "missing": 11, "total": 16}
    assert [r["run"] for r in s["running"]] == [tm[2].name]
    assert s["partly_trained"] == [ls[2].name]
    # left: TMMOE missing (tm[3] + 4 drop runs) 5 x 90 + running 60; LSTM 3 x 30; baselines 3 x 6
    assert s["work_left_s"] == pytest.approx(5 * 90 + 60 + 3 * 30 + 3 * 6, abs=1.0)
    assert s["eta_s"] == pytest.approx(s["work_left_s"], abs=1e-9)          # one run at a time
    assert status.summary(P, tmp_path, workers=2)["eta_s"] == pytest.approx(s["work_left_s"] / 2, abs=0.5)

    assert cli.main(["status", "--profile", "smoke", "--results-dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "4 of 16 runs done, 1 running, 11 missing" in out
    assert "Table 1       3/8    done    1 running     4 missing" in out
    assert re.search(rf"running: {tm[2].name} \({socket.gethostname()} pid {os.getpid()}, for 3[01] s\)", out)
    assert re.search(r"ETA 10 min 1[78] s at 1 run\(s\) at a time \(from the wall time of 4 finished run", out)
    assert f"partly trained, resumed when run again: {ls[2].name}" in out


def test_no_eta_before_a_model_run_has_finished_and_none_needed_when_all_are_done(tmp_path):
    s = status.summary(P, tmp_path)
    assert s["total"]["missing"] == 16 and s["eta_s"] is None
    assert "ETA unknown" in status.render(s)
    for spec in status.all_runs(P):
        _done(tmp_path, spec, 1.0)
    s = status.summary(P, tmp_path)
    assert s["total"]["done"] == 16 and s["eta_s"] == 0.0 and "all done" in status.render(s)
