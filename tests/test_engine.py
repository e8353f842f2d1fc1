"""`tmmoe runs`: concurrent engines train each run once; the Ray engine reproduces make byte for byte
and resumes a run whose task was killed.

The Ray tests start a local cluster on the loopback interface with a small
object store (``ray.init``), and are skipped where ``ray`` is not installed
(it is an optional extra, ``pip install '.[ray]'``).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from protocol_fixtures import make_data_dir
from replication import cli, profiles
from replication.scheduling import lock, plan
from smoke_runs import ROOT, env, result_files, smoke_table1

TMMOE = str(ROOT / ".venv" / "bin" / "tmmoe")


@pytest.mark.e2e
def test_two_concurrent_engines_on_one_results_directory_make_each_run_once(tmp_path):
    data = make_data_dir(tmp_path / "data", durations=(6,), n_vehicles=30, windows=8)
    results = tmp_path / "results"
    cmd = [TMMOE, "runs", "--profile", "smoke", "--engine", "local", "--jobs", "1", "--match", "baselines_*",
           "--results-dir", str(results), "--data-dir", str(data)]
    procs = [subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env())
             for _ in range(2)]
    outs = [p.communicate(timeout=900) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [o[1][-2000:] for o in outs]
    specs = plan.baseline_runs(profiles.SMOKE)
    for s in specs:
        assert s.path(results).exists()
        log = (results / "logs" / f"{s.name}.log").read_text()
        assert log.count("test acc majority") == 1, log       # evaluated by one process only
        assert log.count("# ") >= 2                            # both engines started it
    made = [int(o[0].strip().splitlines()[-1].split()[0]) for o in outs]   # "N run(s) made in ..."
    assert sum(made) == len(specs)
    skipped = sum(o[0].count("running elsewhere") for o in outs)
    assert skipped >= 1                                        # they met on at least one run
    assert not list(results.rglob("*.lock"))


@pytest.mark.e2e
def test_ray_engine_without_ray_is_one_clear_error(tmp_path):
    data = make_data_dir(tmp_path / "data", durations=(6,), n_vehicles=30, windows=8)
    code = ("import sys; sys.modules['ray'] = None; from replication import cli; "
            f"sys.exit(cli.main(['runs', '--profile', 'smoke', '--engine', 'ray', '--data-dir', {str(data)!r}, "
            f"'--results-dir', {str(tmp_path / 'r')!r}]))")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, env=env())
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        "error: column '--engine': the ray engine needs the `ray` package, which is not installed. "
        "install it with `pip install '.[ray]'` (or `pip install ray`), or use --engine local"]


def test_missing_samples_are_one_clear_error(tmp_path, capsys):
    assert cli.main(["runs", "--profile", "smoke", "--data-dir", str(tmp_path), "--results-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "samples_6s.npz: samples file not found" in err and "\n" not in err


@pytest.fixture()
def local_ray():
    ray = pytest.importorskip("ray")
    ray.init(address="local", num_cpus=2, include_dashboard=False, object_store_memory=80 * 2 ** 20, _node_ip_address="127.0.0.1",
             log_to_driver=False)
    try:
        yield ray
    finally:
        ray.shutdown()


@pytest.mark.slow
def test_ray_engine_reproduces_make_table1_smoke_byte_for_byte(tmp_path_factory, tmp_path, local_ray, monkeypatch):
    runs = smoke_table1(tmp_path_factory, names=("a",))
    monkeypatch.setenv("PYTHONHASHSEED", "0")
    results = tmp_path / "ray"
    assert cli.main(["runs", "--profile", "smoke", "--engine", "ray", "--table", "table1",
                     "--results-dir", str(results), "--data-dir", str(runs["data"])]) == 0
    assert cli.main(["table1", "--profile", "smoke", "--results-dir", str(results), "--quiet"]) == 0
    files = result_files(runs["a"])
    assert result_files(results) == files
    assert sum(f.name.endswith(".predictions.npz") for f in files) == 12    # 8 model runs, 4 baselines
    for rel in files:
        assert (results / rel).read_bytes() == (runs["a"] / rel).read_bytes(), rel


def _parent_pid(pid: int) -> int:
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])


@pytest.mark.slow
def test_a_killed_ray_task_is_retried_and_resumes_from_its_checkpoint(tmp_path, local_ray):
    data = make_data_dir(tmp_path / "data", durations=(6,), n_vehicles=30, windows=8)
    name = "tmmoe_6s_vehicle_f0"
    spec = next(s for s in plan.table1_runs(profiles.SMOKE) if s.name == name)
    reference = spec.files(tmp_path / "reference")       # the same run, uninterrupted, as make runs it
    r = subprocess.run([TMMOE, *spec.argv("smoke", data, reference.result)], cwd=ROOT, capture_output=True,
                       text=True, env=env(), timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    results = tmp_path / "ray"
    files = spec.files(results)
    killed = {}

    def kill_worker_after_first_epoch():
        deadline = time.time() + 900
        while time.time() < deadline and "worker" not in killed:
            # the first epoch's checkpoint is complete (it is swapped in whole, replication/scheduling/checkpoint.py)
            if (files.partial / "backup" / "training_metadata.json").exists() and not files.result.exists():
                run_pid = lock.read_holder(files.lock)["pid"]
                killed["run"], killed["worker"] = run_pid, _parent_pid(run_pid)   # the Ray worker of the task
                os.kill(killed["worker"], signal.SIGKILL)
            time.sleep(0.02)

    killer = threading.Thread(target=kill_worker_after_first_epoch)
    killer.start()
    rc = cli.main(["runs", "--profile", "smoke", "--engine", "ray", "--match", name,
                   "--results-dir", str(results), "--data-dir", str(data)])
    killer.join()
    assert "worker" in killed and rc == 0
    assert (results / "logs" / f"{name}.log").read_text().count("# ") >= 2   # started, killed, started again
    assert len(json.loads(files.timing.read_text())["epoch_s"]) == 1          # only epoch 2 trained again
    assert json.loads(files.history.read_text())["epoch"] == [0, 1]
    for path, ref in ((files.result, reference.result), (files.history, reference.history),
                      (files.predictions, reference.predictions)):
        assert path.read_bytes() == ref.read_bytes(), path
    assert not files.partial.exists() and not files.lock.exists()


def test_an_address_where_no_cluster_answers_is_one_clear_error():
    import socket

    from replication.errors import InputError
    from replication.scheduling import engine

    with socket.socket() as s:            # a port that was free a moment ago
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(InputError, match=rf"no Ray cluster answers at '127.0.0.1:{port}'"):
        engine._check_reachable(f"127.0.0.1:{port}")
    for address in (None, "auto", "ray://head:10001"):
        engine._check_reachable(address)  # left to Ray
