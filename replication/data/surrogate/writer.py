"""The CitySim schema and a fast, exact, deterministic CSV writer for it (surrogate, step 5).

The 48 columns of a CitySim trajectory file in the published order, the names of the
three files of a surrogate source directory, and :func:`write_citysim_csv`, which
writes the columns with fixed decimals per column, byte-identical for identical input.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from replication.io import atomic_path

# --- the CitySim schema ----------------------------------------------------
_POINTS = ("carCenter", "head", "tail", "boundingBox1", "boundingBox2", "boundingBox3", "boundingBox4")
CITYSIM_COLUMNS: tuple[str, ...] = (
    ("frameNum", "carId")
    + tuple(f"{p}{a}" for p in _POINTS for a in ("X", "Y"))
    + tuple(f"{p}{a}ft" for p in _POINTS for a in ("X", "Y"))
    + tuple(f"{p}{a}" for p in _POINTS for a in ("Lat", "Lon"))
    + ("speed", "heading", "course", "laneId")
)
"""The 48 columns of a CitySim trajectory file, in the published order."""

TRAJECTORY_FILE = "freewayb_surrogate.csv"
LANE_FILE = "lane_markings.csv"
SETTINGS_FILE = "simulation.json"


# --- a fast, exact, deterministic CSV writer ---------------------------------
_DECIMALS = {"frameNum": 0, "carId": 0, "laneId": 0, "speed": 3, "heading": 3, "course": 3}


def _decimals(col: str) -> int:
    if col in _DECIMALS:
        return _DECIMALS[col]
    return 8 if col.endswith(("Lat", "Lon")) else 3


def _fixed_point_width(k: np.ndarray, decimals: int) -> int:
    """Characters needed for the scaled integers ``k``: sign, integer digits, "." and decimals."""
    top = int(np.abs(k).max(initial=0)) // 10 ** decimals
    n_int = len(str(top))
    return 1 + n_int + (decimals + 1 if decimals else 0)


def _fixed_point_bytes(k: np.ndarray, decimals: int, out: np.ndarray) -> None:
    """Right-aligned ASCII of ``k / 10**decimals`` into the zeroed uint8 view ``out`` (n, width).

    Zero bytes pad the left; removing them row-major gives the text.
    """
    neg = k < 0
    ip, fp = np.divmod(np.abs(k), 10 ** decimals)
    if ip.size and ip.max() < 2**31 and 10 ** decimals < 2**31:
        ip, fp = ip.astype(np.int32), fp.astype(np.int32)   # twice as fast to divide
    col = out.shape[1] - 1
    if decimals:
        for _ in range(decimals):                       # fraction digits, right to left
            fp, digit = np.divmod(fp, 10)
            out[:, col] = 48 + digit
            col -= 1
        out[:, col] = 46                                # "."
        col -= 1
    ip, digit = np.divmod(ip, 10)                       # the units digit is always written
    out[:, col] = 48 + digit
    col -= 1
    signed = ~neg
    while col >= 0:
        more = ip > 0
        ip, digit = np.divmod(ip, 10)
        sign_here = ~more & ~signed                     # a negative number's digits just ended
        out[:, col] = np.where(more, 48 + digit, np.where(sign_here, 45, 0))
        signed |= sign_here
        col -= 1


def write_citysim_csv(path: Path, cols: dict[str, np.ndarray], chunk: int = 100_000) -> Path:
    """Write CitySim columns as CSV (header, then fixed decimals per column), atomically.

    A vectorised fixed-point formatter: each chunk of rows becomes one
    right-aligned byte matrix whose padding is dropped; about 10x faster than
    ``DataFrame.to_csv`` and byte-identical for identical input.
    """
    with atomic_path(path) as tmp:
        _write_citysim_file(tmp, cols, chunk)
    return Path(path)


def _write_citysim_file(path: Path, cols: dict[str, np.ndarray], chunk: int = 100_000) -> None:
    """The body of :func:`write_citysim_csv`, written to ``path`` directly."""
    names = list(cols)
    n = len(cols[names[0]])
    with open(path, "wb") as fh:
        fh.write((",".join(names) + "\n").encode())
        for a in range(0, n, chunk):
            b = min(n, a + chunk)
            scaled = []
            for name in names:
                d = _decimals(name)
                k = np.rint(np.asarray(cols[name][a:b], dtype=np.float64) * 10.0 ** d).astype(np.int64)
                scaled.append((k, d, _fixed_point_width(k, d)))
            block = np.zeros((b - a, sum(w for *_, w in scaled) + len(names)), dtype=np.uint8)
            pos = 0
            for i, (k, d, w) in enumerate(scaled):
                _fixed_point_bytes(k, d, block[:, pos:pos + w])
                pos += w
                block[:, pos] = 10 if i == len(names) - 1 else 44
                pos += 1
            fh.write(block[block != 0].tobytes())
