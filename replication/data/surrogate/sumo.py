"""Running SUMO on the scenario: netconvert, sumo and the checks of their output.

SUMO exits 0 when it cannot write its output (a full disk), so the floating-car output is
checked for completeness, and a failed write is told apart from a failed simulation.
"""

from __future__ import annotations

import errno
import os
import resource
import shutil
import signal
import subprocess
from pathlib import Path

from replication.data.surrogate.scenario import LANECHANGE_DURATION_S, STEP_S, WARMUP_S, write_scenario
from replication.errors import InputError


def sumo_binary(name: str) -> str:
    """Path of a SUMO tool (``sumo``, ``netconvert``) from the eclipse-sumo wheel."""
    try:
        import sumo  # the eclipse-sumo wheel
        home = Path(sumo.SUMO_HOME)
    except ImportError:
        home = Path(os.environ.get("SUMO_HOME", ""))
    exe = home / "bin" / name
    if exe.exists():
        return str(exe)
    found = shutil.which(name)
    if found:
        return found
    raise InputError(f"SUMO tool '{name}' not found", hint="install the eclipse-sumo package (make install)")


def _sumo_env() -> dict:
    env = dict(os.environ)
    try:
        import sumo
        env["SUMO_HOME"] = str(sumo.SUMO_HOME)
    except ImportError:
        pass
    return env


def run_sumo(work: Path, minutes: float, seed: int) -> tuple[Path, dict]:
    """Build the network and run SUMO; returns the FCD CSV (front-bumper positions) and the scenario."""
    scen = write_scenario(work, minutes, seed)
    env = _sumo_env()
    net = [sumo_binary("netconvert"), "-n", "road.nod.xml", "-e", "road.edg.xml", "-o", "road.net.xml",
           "--no-internal-links", "--no-turnarounds", "--offset.disable-normalization", "true",
           "--no-warnings"]
    sim = [sumo_binary("sumo"), "-n", "road.net.xml", "-r", "traffic.rou.xml",
           "--seed", str(seed), "--begin", "0", "--end", f"{scen['end']:.3f}",
           "-a", "bottleneck.add.xml",
           "--step-length", f"{STEP_S}", "--lanechange.duration", f"{LANECHANGE_DURATION_S}",
           "--default.speeddev", "0", "--threads", "1",
           "--fcd-output", "fcd.csv", "--fcd-output.filter-edges.input-file", "observed.txt",
           "--fcd-output.attributes", "x,y,angle,speed,lane,type", "--fcd-output.skip-empty",
           "--device.fcd.begin", f"{WARMUP_S - 1.0:.3f}", "--precision", "4",
           "--no-step-log", "--duration-log.disable", "--no-warnings"]
    for cmd, output in ((net, "road.net.xml"), (sim, "fcd.csv")):
        proc = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True)
        if proc.returncode != 0:
            failure = _write_failure(work / output, proc.returncode)
            if failure is not None:
                raise failure
            last = next((line.strip() for line in reversed(proc.stderr.splitlines()) if line.strip()), "no message")
            raise InputError(f"{Path(cmd[0]).name} failed with exit code {proc.returncode} ({last[:300]})",
                             path=work.parent,  # --out: the working directory is removed
                             hint="check the SUMO installation (`make install` installs eclipse-sumo; "
                                  "`tmmoe --version` shows the one in use) and rerun")
    fcd = work / "fcd.csv"
    incomplete = _fcd_incomplete(fcd, scen["end"])
    if incomplete:
        # SUMO exits 0 when it cannot write its output (a full disk): the file just stops
        raise _write_failure(fcd, 0) or OSError(None, f"the file is incomplete ({incomplete})", fcd.name)
    return fcd, scen


def _fcd_incomplete(fcd: Path, end: float) -> str | None:
    """What is missing from SUMO's FCD CSV (no rows, a cut-off last line, the last steps), or None.

    The observed segment is never empty, so the last row is within a second of ``end``.
    """
    try:
        size = fcd.stat().st_size
        with open(fcd, "rb") as fh:
            fh.seek(max(0, size - 4096))
            tail = fh.read()
    except FileNotFoundError:
        return "it is missing"
    if not tail.endswith(b"\n"):
        return "it is empty" if not tail else "its last line is cut off"
    try:
        last = float(tail.rstrip(b"\n").rsplit(b"\n", 1)[-1].split(b";", 1)[0])
    except ValueError:                   # the header alone
        return "it holds no row"
    return None if last >= end - 1.0 else f"it ends at {last:g} s of {end:g} s"


def _write_failure(output: Path, returncode: int) -> OSError | None:
    """Why a SUMO tool could not write ``output`` (a file-size limit, a full disk), or None if not that."""
    limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    try:
        size = output.stat().st_size
    except OSError:
        size = 0
    if returncode == -signal.SIGXFSZ or (limit != resource.RLIM_INFINITY and size >= limit):
        code = errno.EFBIG
    else:
        try:
            st = os.statvfs(output.parent)
        except OSError:
            return None
        free = (st.f_bfree if os.geteuid() == 0 else st.f_bavail) * st.f_frsize
        if free >= 1 << 20 and not (st.f_files and st.f_favail == 0):
            return None
        code = errno.ENOSPC
    return OSError(code, os.strerror(code), output.name)
