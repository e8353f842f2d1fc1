"""A smoke-profile ``tmmoe run`` killed in the middle of an epoch resumes and ends identically.

The run is started in a subprocess whose protocol callback sends itself
SIGKILL after the first batch of the second epoch, i.e. after the first epoch's
``BackupAndRestore`` checkpoint is on disk. Rerunning the same command
continues from that checkpoint (only the second epoch is trained again) and
writes a result file byte-identical to the one of an uninterrupted run with
the same seed: the run of the same name in ``make table1 PROFILE=smoke``
(test_reproducibility.py), on the same samples.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys

import pytest

from smoke_runs import ROOT, env, smoke_table1

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

NAME = "tmmoe_6s_vehicle_f0"
KILLER = """
import os, signal, sys
from replication.experiments import protocol_log
class Killing(protocol_log.ProtocolLog):
    def on_train_batch_end(self, batch, logs=None):
        if self.entries and batch == 0:       # epoch 0 is logged and backed up; epoch 1 is under way
            open(sys.argv[1], "w").close()
            os.kill(os.getpid(), signal.SIGKILL)
protocol_log.ProtocolLog = Killing
from replication import cli
sys.exit(cli.main(sys.argv[2:]))
"""


def test_killed_run_resumes_from_its_checkpoint_and_matches_an_uninterrupted_run(tmp_path_factory, tmp_path):
    runs = smoke_table1(tmp_path_factory, names=("a",))
    reference = runs["a"] / "runs" / f"{NAME}.json"
    out = tmp_path / "runs" / f"{NAME}.json"
    args = ["run", "--profile", "smoke", "--model", "tmmoe", "--duration", "6", "--split", "vehicle",
            "--fold", "0", "--data-dir", str(runs["data"]), "--out", str(out), "--verbose", "0"]
    marker = tmp_path / "killed"
    r = subprocess.run([sys.executable, "-c", KILLER, str(marker), *args], cwd=ROOT, capture_output=True,
                       text=True, env=env(), timeout=600)
    assert r.returncode == -signal.SIGKILL, (r.returncode, r.stderr[-3000:])
    assert marker.exists()
    state = out.with_name(f"{NAME}.partial")
    assert not out.exists() and (state / "backup").is_dir()
    assert [e["epoch"] for e in json.loads((state / "log.json").read_text())["entries"]] == [0]

    r = subprocess.run([str(ROOT / ".venv" / "bin" / "tmmoe"), *args], cwd=ROOT, capture_output=True,
                       text=True, env=env(), timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    timing = json.loads(out.with_name(f"{NAME}.timing.json").read_text())
    assert len(timing["epoch_s"]) == 1          # only the interrupted epoch was trained again
    assert json.loads(out.with_name(f"{NAME}.history.json").read_text())["epoch"] == [0, 1]
    assert not state.exists()
    assert out.read_bytes() == reference.read_bytes()
    assert out.with_name(f"{NAME}.history.json").read_bytes() == \
        reference.with_name(f"{NAME}.history.json").read_bytes()


@pytest.mark.parametrize("tensorflow_loaded", [True, False])
def test_tmmoe_itself_leaves_at_once_on_an_interrupt_once_tensorflow_is_loaded(tensorflow_loaded):
    """``tmmoe`` (``main()`` reading ``sys.argv``) skips the interpreter's teardown after an interrupt when
    TensorFlow is loaded (its teardown holds a stopped run for seconds); the message still comes out.
    ``main(argv)`` called by a program (the other tests) always returns."""
    code = f"""
import atexit, os, signal, sys, types
from replication import cli
if {tensorflow_loaded}:
    sys.modules.setdefault("tensorflow", types.ModuleType("tensorflow"))
atexit.register(lambda: print("teardown ran", flush=True))
old = cli.COMMANDS["convert-lanes"]
cli.COMMANDS["convert-lanes"] = cli.Command(old.configure, lambda args: os.kill(os.getpid(), signal.SIGTERM),
                                            old.help)
sys.argv = ["tmmoe", "convert-lanes", "in.npy", "out.csv", "--units", "ft"]
sys.exit(cli.main())
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 143, proc.stderr[-2000:]
    assert "interrupted; finished outputs are kept, rerun to resume" in proc.stderr
    assert ("teardown ran" in proc.stdout) is not tensorflow_loaded
