"""The per-run lock: one holder at a time, heartbeat, stale locks taken over, races between processes."""

from __future__ import annotations

import json
import multiprocessing
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from replication.scheduling import lock


def test_second_holder_is_refused_until_the_first_releases(tmp_path):
    path = tmp_path / "runs" / "x.lock"
    first = lock.RunLock(path, wait=False)
    assert first.acquire()
    holder = json.loads(path.read_text())
    assert holder["host"] == socket.gethostname() and holder["pid"] == os.getpid()
    assert lock.is_held(path)
    second = lock.RunLock(path, wait=False)
    assert not second.acquire()
    first.release()
    assert not path.exists() and not lock.is_held(path)
    assert second.acquire()
    second.release()


def test_heartbeat_refreshes_the_lock(tmp_path):
    path = tmp_path / "x.lock"
    with lock.RunLock(path, heartbeat=0.05) as held:
        assert held
        first = json.loads(path.read_text())["heartbeat"]
        time.sleep(0.3)
        later = json.loads(path.read_text())["heartbeat"]
    assert later > first


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


@pytest.mark.e2e
def test_lock_of_a_dead_process_on_this_host_is_taken_over_at_once(tmp_path):
    path = tmp_path / "x.lock"
    path.write_text(json.dumps({"host": socket.gethostname(), "pid": _dead_pid(), "token": "old",
                                "started": time.time(), "heartbeat": time.time()}))
    assert not lock.is_held(path)
    with lock.RunLock(path, wait=False) as held:
        assert held
        assert json.loads(path.read_text())["token"] != "old"


def test_lock_with_an_old_heartbeat_is_stale_and_a_fresh_one_is_not(tmp_path):
    path = tmp_path / "x.lock"
    old = time.time() - 1000
    path.write_text(json.dumps({"host": "elsewhere", "pid": 1, "token": "old", "started": old, "heartbeat": old}))
    os.utime(path, (old, old))
    assert not lock.is_held(path)
    path.write_text(json.dumps({"host": "elsewhere", "pid": 1, "token": "fresh", "started": old,
                                "heartbeat": time.time()}))
    assert lock.is_held(path)
    assert not lock.RunLock(path, wait=False).acquire()
    stale_after = lock.RunLock(path, wait=False, stale_after=0.0)
    assert stale_after.acquire()
    stale_after.release()


@pytest.mark.e2e
def test_a_holder_waits_for_a_live_lock_and_gets_it_when_released(tmp_path):
    path = tmp_path / "x.lock"
    first = lock.RunLock(path)
    first.acquire()
    proc = subprocess.Popen([sys.executable, "-c",
                             "import sys; from replication.scheduling import lock; "
                             "l = lock.RunLock(sys.argv[1], poll=0.05); l.acquire(); print('got'); l.release()",
                             str(path)], stdout=subprocess.PIPE, text=True)
    time.sleep(1.0)
    assert proc.poll() is None          # still waiting
    first.release()
    out, _ = proc.communicate(timeout=30)
    assert "got" in out and proc.returncode == 0


def _race(out: str, counter: str, start: float) -> str:
    while time.time() < start:
        time.sleep(0.001)

    def work():
        with open(counter, "a") as fh:
            fh.write(f"{os.getpid()}\n")
        time.sleep(0.5)
        Path(out).write_text("{}")

    return lock.run_unless_done(out, "run", work, wait=True)


@pytest.mark.e2e
@pytest.mark.parametrize("stale_first", [False, True])
def test_racing_processes_run_the_work_once(tmp_path, stale_first):
    out, counter = tmp_path / "runs" / "r.json", tmp_path / "counter"
    out.parent.mkdir()
    if stale_first:   # every process finds the same stale lock and tries to take it over
        out.with_suffix(".lock").write_text(json.dumps({"host": socket.gethostname(), "pid": _dead_pid(),
                                                        "token": "dead", "started": 0, "heartbeat": 0}))
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(4) as pool:
        start = time.time() + 2.0
        outcomes = pool.starmap(_race, [(str(out), str(counter), start)] * 4)
    assert counter.read_text().count("\n") == 1
    assert sorted(outcomes) == ["done", "done", "done", "ran"]
    assert not out.with_suffix(".lock").exists()
