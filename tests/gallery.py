"""The bad-input gallery's shared parts (a helper module, no tests): a valid source, ways to
break it, and the check of an answer.

Every case runs ``tmmoe data --source DIR --data-dir OUT`` (or ``tmmoe
convert-lanes``) in a subprocess and checks the contract of
replication/errors.py: exit code 2, one line on stderr naming the file, the
row and/or column, what is wrong and what to do, no traceback, and nothing
written (no cache, no output directory). The reader's error paths are
covered function by function in test_citysim.py; here they are end to end.
Valid tracks that cannot be used are skipped and counted, not fatal.

Beyond malformed files: physically implausible values (glitched
coordinates, jumps, scales), damaged intermediate files, file-system failures
(of `tmmoe simulate` too), the order of validation and make's stamps. The exact message each case prints is in
docs/reliability.md.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd

from toys import citysim_csv, make_markings, markings_csv, toy_traffic

ROOT = Path(__file__).resolve().parent.parent


TMMOE = ROOT / ".venv" / "bin" / "tmmoe"


# --- a valid source directory and ways to break it ---------------------------------
def valid_tracks() -> pd.DataFrame:
    return toy_traffic(westbound=False)


def lines_of(path: Path) -> list[str]:
    return path.read_text().splitlines(keepends=True)


def header_of(path: Path) -> list[str]:
    return lines_of(path)[0].rstrip("\n").split(",")


def set_field(path: Path, line: int, column: str, value: str) -> None:
    """Replace one field of 1-based ``line`` (the header is line 1)."""
    lines = lines_of(path)
    k = header_of(path).index(column)
    fields = lines[line - 1].rstrip("\n").split(",")
    fields[k] = value
    lines[line - 1] = ",".join(fields) + "\n"
    path.write_text("".join(lines))


def field_of(path: Path, line: int, column: str) -> str:
    return lines_of(path)[line - 1].rstrip("\n").split(",")[header_of(path).index(column)]


# --- running the CLI and checking the answer ----------------------------------------
def env() -> dict:
    return {**os.environ, "TF_CPP_MIN_LOG_LEVEL": "2", "PYTHONHASHSEED": "0"}


def tmmoe(*args) -> subprocess.CompletedProcess:
    return subprocess.run([str(TMMOE), *map(str, args)], cwd=ROOT, capture_output=True, text=True,
                          env=env(), timeout=120)


def assert_clear_error(r: subprocess.CompletedProcess, *needles: str, after_progress: bool = False) -> str:
    """Exit 2, no traceback, one ``error:`` line on stderr containing every needle; returns it.

    With ``after_progress`` (a failure found while writing, after processing)
    the progress bar's lines may come first; the error still has a line of its own.
    """
    assert r.returncode == 2, (r.returncode, r.stdout[-2000:], r.stderr[-2000:])
    assert "Traceback" not in r.stderr and "Traceback" not in r.stdout, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    if after_progress:
        lines = [ln for ln in lines if not ln.startswith("processing:")]
    assert len(lines) == 1, r.stderr
    message = lines[0]
    assert message.startswith("error: "), message
    for needle in needles:
        assert needle in message, (needle, message)
    # every message ends with what to do about it (the hint after the last ". ")
    assert message.count(". ") >= 1, message
    record_message(message)
    return message


def record_message(message: str) -> None:
    """Collect ``message`` for docs/reliability.md (with TMMOE_GALLERY set)."""
    if os.environ.get("TMMOE_GALLERY"):
        with open(os.environ["TMMOE_GALLERY"], "a", encoding="utf-8") as fh:
            fh.write(f"{os.environ.get('PYTEST_CURRENT_TEST', '?').split(' ')[0]}\t{message}\n")


def run_data(source: Path, out: Path, *needles: str) -> str:
    """``tmmoe data`` on ``source``: a clear error, and nothing written to ``out``."""
    message = assert_clear_error(tmmoe("data", "--source", source, "--data-dir", out), *needles)
    assert not out.exists(), sorted(p.name for p in out.rglob("*"))
    return message


def pickled_lanes(path: Path) -> Path:
    """A CitySim-like lane file: a pickled object array of lane outlines (pixels)."""
    lanes = np.empty(3, dtype=object)
    for k in range(3):
        y0 = 100.0 + 37.5 * k
        lanes[k] = np.array([[0, y0], [2000, y0], [2000, y0 + 37.5], [0, y0 + 37.5]], float)
    with open(path, "wb") as fh:
        np.save(fh, lanes, allow_pickle=True)
    return path


def write_valid_source(d: Path) -> Path:
    """A valid CitySim source in ``d``: one recording of toy traffic and its lane markings
    (the ``valid`` fixture of conftest.py; ``source`` is a fresh copy of it for a test to break)."""
    citysim_csv(valid_tracks()).to_csv(d / "rec1.csv", index=False)
    markings_csv(make_markings(noise=0.1)).to_csv(d / "lane_markings.csv", index=False)
    return d
