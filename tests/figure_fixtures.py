"""One smoke-profile pipeline per test session, built by the Makefile's figure DAG.

``make figures PROFILE=smoke`` in a temporary directory simulates a short
surrogate, processes it, trains exactly the runs the figures read (TMMOE and
LSTM at D = 6 s, random split, fold 0, and the baselines of that fold) and
draws every figure. Figure and notebook tests share the outputs: the first
caller builds them, later callers (another test module) find the marker file.
"""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

from replication import config

SIM_MINUTES = 4


def make_variables(root: Path) -> dict[str, str]:
    """Make variables (and notebook environment) pointing into ``root``."""
    return {"PROFILE": "smoke", "DATA_DIR": str(root / "data"), "RESULTS_DIR": str(root / "results"),
            "FIGURES_DIR": str(root / "figures"), "SIM_MINUTES": str(SIM_MINUTES),
            # a fresh install stamp: the test never reinstalls the package
            "STAMP": str(root / "installed")}


def smoke_outputs(base: Path) -> dict[str, str]:
    """Build (once per session) and return the make variables of the smoke outputs in ``base``."""
    root = base / "smoke-figures"
    done = root / "done"
    variables = make_variables(root)
    if done.exists():
        return variables
    root.mkdir(parents=True, exist_ok=True)
    Path(variables["STAMP"]).touch()
    start = time.perf_counter()
    proc = subprocess.run(["make", "--no-print-directory", "-j", "2", "figures",
                           *[f"{k}={v}" for k, v in variables.items()]],
                          cwd=config.ROOT, capture_output=True, text=True,
                          env={**os.environ, "TF_CPP_MIN_LOG_LEVEL": "3"})
    (root / "make.log").write_text(proc.stdout + "\n--- stderr\n" + proc.stderr)
    if proc.returncode != 0:
        raise RuntimeError(f"make figures failed ({proc.returncode}); last output:\n"
                           + (proc.stdout + proc.stderr)[-4000:])
    (root / "wall_s").write_text(f"{time.perf_counter() - start:.1f}\n")
    done.touch()
    return variables
