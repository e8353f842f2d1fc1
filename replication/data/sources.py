"""The trajectory interface between a dataset's reader and the processing chain.

Every reader hands :func:`replication.processing.pipeline.run_chain` the same
two tables (docs/design.md, "Reader output"), so that a new dataset is one
adapter module:

* ``tracks``: one row per vehicle and frame of the chain's 30 Hz clock
  (``t = frame / 30`` s, shared by every vehicle of a recording), sorted by
  ``recording, car_id, frame``: the centre, head, tail and the four box corners
  (1 front-right, 2 rear-right, 3 rear-left, 4 front-left) in image metres
  (x right, y down), ``speed`` (m/s), ``heading``, ``course`` (degrees),
  ``lane_id`` and ``lat``/``lon`` (degrees; NaN where the dataset has none);
* ``markings``: ``line_id, x, y`` (m), the marking lines of the road's
  through lanes (edges and dividers), in the same frame.

Adapters: :mod:`.citysim` (the paper's data and the surrogate), :mod:`.highd`
(levelXData highD, 25 Hz, resampled) and :mod:`.ngsim` (NGSIM US-101 / I-80,
10 Hz, resampled); :mod:`.formats` picks one (``tmmoe data --format
citysim|highd|ngsim``, or ``auto``: detected from the files present).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from replication import config
from replication.errors import InputError

TRACK_COLUMNS: tuple[str, ...] = (
    "recording", "car_id", "frame", "t", "x", "y", "head_x", "head_y", "tail_x", "tail_y",
    *[f"bb{i}_{a}" for i in range(1, 5) for a in ("x", "y")],
    "speed", "heading", "course", "lane_id", "lat", "lon")
"""The columns of ``tracks``, in order (the CitySim reader's ``OUTPUT_COLUMNS``)."""


@dataclasses.dataclass
class Source:
    """What a reader hands the chain (module docstring).

    Attributes:
        tracks: the trajectories (:data:`TRACK_COLUMNS`).
        markings: ``line_id, x, y`` (m).
        markings_path: where the markings came from (named in the chain's errors).
        format: ``citysim``, ``highd`` or ``ngsim``.
        dropped: vehicles dropped as implausible: ``(recording, car_id, reason)``.
        report: what the adapter did (resampling, files, lanes), for the data report.
        save_cache: writes the reader's cache once every input has passed validation.
    """

    tracks: pd.DataFrame
    markings: pd.DataFrame
    markings_path: str
    format: str
    dropped: list = dataclasses.field(default_factory=list)
    report: dict = dataclasses.field(default_factory=dict)
    save_cache: Callable[[], None] = lambda: None


def read_table(path: Path, numeric: tuple[str, ...], text: tuple[str, ...] = (), what: str = "",
               hint: str = "") -> pd.DataFrame:
    """A CSV with the ``numeric`` columns parsed as finite numbers and the ``text`` ones kept as strings.

    Blank lines are skipped. A missing column, or a value that is empty or not a finite number, is an
    :class:`InputError` naming the file, its 1-based line (the header is line 1) and the column.
    """
    try:
        raw = pd.read_csv(path, dtype=str, keep_default_na=False, skip_blank_lines=False)
    except (OSError, UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise InputError(f"could not be read as CSV ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})",
                         path=path, hint=hint or "check that it is the dataset's CSV file") from None
    raw.columns = [c.strip() for c in raw.columns]
    missing = [c for c in numeric + text if c not in raw.columns]
    if missing:
        raise InputError(f"missing column {missing[0]}{' of a ' + what if what else ''}", path=path, row=1,
                         column=missing[0], hint=hint or "give the file as the dataset publishes it")
    line = np.arange(len(raw)) + 2
    blank = (raw.apply(lambda c: c.str.strip()) == "").all(axis=1).to_numpy()
    raw, line = raw[~blank].reset_index(drop=True), line[~blank]
    out = pd.DataFrame({c: raw[c].str.strip() for c in text})
    for c in numeric:
        values = pd.to_numeric(raw[c].str.strip(), errors="coerce").to_numpy(float)
        bad = ~np.isfinite(values)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            shown = raw[c].iloc[i].strip()
            why = "the value is missing" if shown == "" else f"value {shown!r} is not a finite number"
            raise InputError(why, path=path, row=int(line[i]), column=c,
                             hint="fix or delete that line (every value of this column is a number)")
        out[c] = values
    out["_line"] = line
    return out


def resample(t: np.ndarray, columns: dict[str, np.ndarray], step_ok: float) -> tuple[np.ndarray, dict]:
    """One vehicle's samples at times ``t`` (ascending, seconds) onto the chain's 30 Hz frames.

    Linear interpolation between consecutive samples no more than ``step_ok`` s apart (a longer gap
    stays a gap). Returns the 30 Hz frame numbers and the interpolated columns.
    """
    frames, pieces = [], {k: [] for k in columns}
    start = 0
    breaks = np.flatnonzero(np.diff(t) > step_ok + 1e-9) + 1
    for stop in list(breaks) + [len(t)]:
        seg = slice(start, stop)
        ts = t[seg]
        if len(ts) >= 2:
            f = np.arange(int(np.ceil(ts[0] * config.FPS - 1e-6)), int(np.floor(ts[-1] * config.FPS + 1e-6)) + 1)
            frames.append(f)
            for k, v in columns.items():
                pieces[k].append(np.interp(f / config.FPS, ts, v[seg]))
        start = stop
    if not frames:
        return np.zeros(0, np.int64), {k: np.zeros(0) for k in columns}
    return np.concatenate(frames).astype(np.int64), {k: np.concatenate(v) for k, v in pieces.items()}


def boxes(recording: str, car_id: int, frame: np.ndarray, cx: np.ndarray, cy: np.ndarray, forward: np.ndarray,
          length: float, width: float, speed: np.ndarray, lane: np.ndarray) -> pd.DataFrame:
    """Interface rows of one vehicle from its centre, its unit driving direction ``forward`` (2,) in image
    axes (y down), its length and width: head, tail and the corners (1 front-right ... 4 front-left)."""
    fwd = np.asarray(forward, float)
    right = np.array([-fwd[1], fwd[0]])        # the driver's right in a y-down image
    c = np.column_stack([cx, cy])
    head, tail = c + 0.5 * length * fwd, c - 0.5 * length * fwd
    corners = {1: head + 0.5 * width * right, 2: tail + 0.5 * width * right,
               3: tail - 0.5 * width * right, 4: head - 0.5 * width * right}
    out = {"recording": recording, "car_id": np.int64(car_id), "frame": frame, "t": frame / config.FPS,
           "x": cx, "y": cy, "head_x": head[:, 0], "head_y": head[:, 1], "tail_x": tail[:, 0], "tail_y": tail[:, 1]}
    for i, p in corners.items():
        out[f"bb{i}_x"], out[f"bb{i}_y"] = p[:, 0], p[:, 1]
    out.update({"speed": speed, "heading": np.nan, "course": float(np.degrees(np.arctan2(fwd[1], fwd[0]))),
                "lane_id": lane.astype(np.int64), "lat": np.nan, "lon": np.nan})
    return pd.DataFrame(out)


def finish(frames: list[pd.DataFrame], path: Path) -> pd.DataFrame:
    """The vehicles' rows as one interface table, sorted by ``recording, car_id, frame``."""
    if not frames:
        raise InputError("no vehicle has two samples to resample", path=path,
                         hint="check that the file holds trajectories")
    out = pd.concat(frames, ignore_index=True)
    order = np.lexsort((out["frame"].to_numpy(), out["car_id"].to_numpy(),
                        pd.factorize(out["recording"], sort=True)[0]))
    return out.iloc[order].reset_index(drop=True)[list(TRACK_COLUMNS)]


def implausible_vehicles(tracks: pd.DataFrame) -> dict[tuple[str, int], str]:
    """Vehicles whose centre moves faster than the CitySim reader's limit between two frames:
    ``(recording, car_id) -> reason``."""
    from replication.data.plausibility import V_MAX_MS, too_fast

    rec, car = tracks["recording"].to_numpy(), tracks["car_id"].to_numpy()
    same = (rec[1:] == rec[:-1]) & (car[1:] == car[:-1])
    dt = np.diff(tracks["t"].to_numpy(float))
    jump, fast = too_fast(np.diff(tracks["x"].to_numpy(float)), np.diff(tracks["y"].to_numpy(float)), dt)
    bad = same & fast
    out = {}
    for i in np.flatnonzero(bad):
        key = (str(rec[i + 1]), int(car[i + 1]))
        out.setdefault(key, f"moves {jump[i]:.3g} m in {dt[i]:.3g} s at t = {tracks['t'].iloc[i + 1]:.2f} s, "
                            f"faster than {V_MAX_MS:.0f} m/s")
    return out


def apply_implausible(tracks: pd.DataFrame, path: Path, mode: str, dropped: list) -> pd.DataFrame:
    """Raise on the first implausible vehicle (``error``) or drop them all and list them (``drop``)."""
    bad = implausible_vehicles(tracks)
    if not bad:
        return tracks
    if mode == "error":
        (rec, car), why = next(iter(bad.items()))
        raise InputError(f"vehicle {car} of recording '{rec}' {why}", path=path, column="position",
                         hint="rerun with --implausible drop to drop such vehicles and count them")
    for (rec, car), why in bad.items():
        dropped.append((rec, car, why))
    key = list(zip(tracks["recording"].tolist(), tracks["car_id"].tolist()))
    keep = np.array([k not in bad for k in key])
    return tracks[keep].reset_index(drop=True)
