"""docs/cluster.md's commands start a Ray cluster that ``tmmoe runs --engine ray`` can use.

The Ray of the ``ray`` extra (2.52 and newer) enables token authentication:
``ray start`` needs a token, and a client needs the cluster's token. This
runs the documented commands as processes, each node with a fresh home
directory: ``ray get-auth-token --generate`` and ``ray start --head`` on the
head, then ``tmmoe runs --engine ray --address ...`` from a client that gets
the token through ``RAY_AUTH_TOKEN_PATH``. Skipped where Ray is not installed.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from protocol_fixtures import make_data_dir

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

BIN = Path(sys.executable).parent
ROOT = Path(__file__).resolve().parent.parent


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env(home: Path, **extra) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    return {**env, "HOME": str(home), "TF_CPP_MIN_LOG_LEVEL": "2", "PYTHONHASHSEED": "0", **extra}


def test_the_documented_ray_start_runs_a_run_on_the_cluster(tmp_path):
    pytest.importorskip("ray")
    ray = BIN / "ray"
    head, client = tmp_path / "head-home", tmp_path / "client-home"
    head.mkdir()
    client.mkdir()
    port = _free_port()
    gen = subprocess.run([str(ray), "get-auth-token", "--generate"], env=_env(head), capture_output=True,
                         text=True, timeout=120)
    has_tokens = gen.returncode == 0
    token = head / ".ray" / "auth_token"
    if has_tokens:
        assert token.is_file()
    start = subprocess.run([str(ray), "start", "--head", "--port", str(port), "--num-cpus", "2",
                            "--node-ip-address", "127.0.0.1", "--include-dashboard=false",
                            "--disable-usage-stats"], env=_env(head), capture_output=True, text=True, timeout=300)
    try:
        assert start.returncode == 0 and "Error" not in start.stdout + start.stderr, start.stdout + start.stderr
        data = make_data_dir(tmp_path / "data", durations=(6,), n_vehicles=30, windows=4)
        results = tmp_path / "results"
        extra = {"RAY_AUTH_TOKEN_PATH": str(token)} if has_tokens else {}
        run = subprocess.run([str(BIN / "tmmoe"), "runs", "--profile", "smoke", "--engine", "ray", "--address",
                              f"127.0.0.1:{port}", "--match", "baselines_6s_random_f0", "--data-dir", str(data),
                              "--results-dir", str(results)], env=_env(client, **extra), cwd=ROOT,
                             capture_output=True, text=True, timeout=900)
        assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
        assert (results / "runs" / "baselines_6s_random_f0.json").is_file()
        if has_tokens:      # the handover is what makes it work: without the token the client is refused
            bare = subprocess.run([str(BIN / "tmmoe"), "runs", "--profile", "smoke", "--engine", "ray",
                                   "--address", f"127.0.0.1:{port}", "--match", "baselines_6s_random_f1",
                                   "--data-dir", str(data), "--results-dir", str(results)],
                                  env=_env(tmp_path / "client-home"), cwd=ROOT, capture_output=True, text=True,
                                  timeout=600)
            assert bare.returncode == 2 and not (results / "runs" / "baselines_6s_random_f1.json").exists()
            lines = [ln for ln in bare.stderr.splitlines() if ln.strip()]
            assert len(lines) == 1 and "RAY_AUTH_TOKEN_PATH" in lines[-1], bare.stderr[-2000:]
    finally:
        subprocess.run([str(ray), "stop", "--force"], env=_env(head), capture_output=True, timeout=300)
