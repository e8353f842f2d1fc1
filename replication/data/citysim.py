"""CitySim trajectory CSV reader: validation, SI conversion, cache.

CitySim (paper, DATASET: "the dataset supplies the vehicle center, head,
tail, and bounding box vertices locations", 30 Hz) stores one row per vehicle
and frame: ``frameNum``, ``carId``, points in pixels (``carCenterX`` ...),
the same in feet (``...ft``), in degrees (``...Lat``/``...Lon``), ``speed``
(mph), ``heading`` (degrees from north), ``course`` (degrees from the image x
axis) and ``laneId``. Bounding-box vertices: 1 front-right, 2 rear-right,
3 rear-left, 4 front-left.

:func:`read_trajectories` returns the reader contract of docs/design.md
(image metres with the origin top left and y down, m/s, seconds, sorted by
``recording, car_id, frame``). Anything wrong with a file raises
:class:`~replication.errors.InputError` naming the file, the 1-based line
(the header is line 1) and the column. A validated file can be cached as an
uncompressed ``.npz`` keyed by the file's size, modification time and header,
so a second read of a 60-minute file is a memory copy; a cache that does not
load is rebuilt with a one-line notice.

Beyond the format, :func:`check_plausibility` checks every row against
physics and, given the lane markings' extent, the road: points inside the
road (with a margin), head, tail and corners near the centre, no jump faster
than :data:`V_MAX_MS`, a plausible ``speed`` column, and one consistent scale
across the pixel, feet, lat/lon and ``speed`` columns. What fails is an
error naming the row, or (``Plausibility(mode="drop")``) the whole vehicle
is dropped and listed (docs/reliability.md).
"""

from __future__ import annotations

import hashlib
import json
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import numpy as np
import pandas as pd

from replication import config
from replication.data.plausibility import (PIXEL_COLUMNS, Plausibility, check_plausibility,  # noqa: F401
                                          markings_extent)
from replication.errors import InputError
from replication.io import atomic_path

NAME = "citysim"
READER_VERSION = 2
LANE_FILE = "lane_markings.csv"

INT_COLUMNS = {"frameNum": "frame", "carId": "car_id", "laneId": "lane_id"}
FEET_COLUMNS = {
    "carCenterXft": "x", "carCenterYft": "y",
    "headXft": "head_x", "headYft": "head_y", "tailXft": "tail_x", "tailYft": "tail_y",
    **{f"boundingBox{i}{a}ft": f"bb{i}_{a.lower()}" for i in range(1, 5) for a in ("X", "Y")},
}
OTHER_COLUMNS = {"speed": "speed", "heading": "heading", "course": "course",
                 "carCenterLat": "lat", "carCenterLon": "lon"}
REQUIRED_COLUMNS: tuple[str, ...] = tuple(INT_COLUMNS) + tuple(FEET_COLUMNS) + tuple(OTHER_COLUMNS)
"""CitySim columns the reader needs."""

OUTPUT_COLUMNS: tuple[str, ...] = (
    "recording", "car_id", "frame", "t", "x", "y", "head_x", "head_y", "tail_x", "tail_y",
    *[f"bb{i}_{a}" for i in range(1, 5) for a in ("x", "y")],
    "speed", "heading", "course", "lane_id", "lat", "lon")

_CHUNK = 1 << 26


def find_trajectory_files(source_dir: str | Path) -> list[Path]:
    """Every ``*.csv`` in ``source_dir`` except ``lane_markings.csv``, sorted by name."""
    d = Path(source_dir)
    if not d.is_dir():
        raise InputError("is not a directory", path=d,
                         hint="give the folder that holds the CitySim trajectory CSVs and lane_markings.csv")
    for p in sorted(d.glob("*.csv")):
        if p.is_symlink() and not p.exists():
            raise InputError(f"is a symbolic link to {str(p.readlink())!r}, which does not exist", path=p,
                             hint="restore the file it points to, or remove the link")
    files = sorted(p for p in d.glob("*.csv") if p.name != LANE_FILE and p.is_file())
    if not files:
        raise InputError("holds no trajectory CSV (every *.csv except lane_markings.csv is one)", path=d,
                         hint="put the CitySim trajectory files there, or run `tmmoe simulate --out DIR`")
    return files


# --- raw byte checks -----------------------------------------------------------
def _line_of(path: Path, offset: int) -> int:
    """1-based line number of byte ``offset``."""
    count = 0
    with open(path, "rb") as fh:
        done = 0
        while done < offset:
            block = fh.read(min(_CHUNK, offset - done))
            if not block:
                break
            count += block.count(b"\n")
            done += len(block)
    return count + 1


def _read_line(path: Path, line: int) -> bytes:
    with open(path, "rb") as fh:
        for i, raw in enumerate(fh, start=1):
            if i == line:
                return raw
    return b""


def _check_bytes(path: Path, n_fields: int) -> np.ndarray:
    """One pass over the bytes: non-ASCII bytes (a numeric CSV has none; invalid
    UTF-8 is reported as such) and the number of fields of every line.

    Returns the 1-based numbers of the empty lines (an editor's or an export's
    trailing blank line): they carry no data and are skipped.
    """
    commas = newlines = 0
    last = b"\n"
    with open(path, "rb") as fh:
        pos = 0
        while True:
            block = fh.read(_CHUNK)
            if not block:
                break
            arr = np.frombuffer(block, dtype=np.uint8)
            bad = np.flatnonzero(arr >= 128)
            if bad.size:
                offset = pos + int(bad[0])
                line = _line_of(path, offset)
                try:
                    _read_line(path, line).decode("utf-8")
                except UnicodeDecodeError:
                    raise InputError(f"non-UTF-8 byte 0x{arr[bad[0]]:02x} at byte {offset}", path=path,
                                     row=line, hint="the file is damaged or not a CitySim CSV; "
                                     "re-export it as UTF-8 text") from None
            commas += int(np.count_nonzero(arr == 44))
            newlines += int(np.count_nonzero(arr == 10))
            last = block[-1:]
            pos += len(block)
    lines = newlines + (last != b"\n")
    if commas != (n_fields - 1) * lines:
        return _find_bad_field_count(path, n_fields)
    return np.zeros(0, dtype=np.int64)


def _find_bad_field_count(path: Path, n_fields: int) -> np.ndarray:
    """The slow path of :func:`_check_bytes`: the first line whose field count is wrong, else the empty lines."""
    blank = []
    with open(path, "rb") as fh:
        for i, raw in enumerate(fh, start=1):
            if i > 1 and not raw.rstrip(b"\r\n"):
                blank.append(i)                   # no data: skipped
                continue
            fields = raw.count(b",") + 1
            if fields != n_fields:
                if not raw.endswith(b"\n"):
                    raise InputError(f"the last line is truncated ({fields} of {n_fields} fields, no line end)",
                                     path=path, row=i, hint="the file was cut short (interrupted copy or "
                                     "download); copy it again, or delete the incomplete last line")
                what = "holds only spaces" if not raw.strip() else f"has {fields} fields, the header has {n_fields}"
                raise InputError(f"the line {what}", path=path, row=i, hint="fix or delete that line")
    return np.asarray(blank, dtype=np.int64)


def _file_lines(n: int, blank: np.ndarray) -> np.ndarray:
    """File line number (1-based, the header is line 1) of each of ``n`` data rows, around the skipped
    empty lines ``blank``."""
    lines = np.arange(2, n + 2, dtype=np.int64)
    for b in np.sort(blank):
        lines[lines >= b] += 1
    return lines


def _read_header(path: Path) -> tuple[list[str], bytes]:
    with open(path, "rb") as fh:
        raw = fh.readline()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError("the header has non-UTF-8 bytes", path=path, row=1,
                         hint="the file is damaged or not a CitySim CSV") from None
    names = text.lstrip("\ufeff").rstrip("\r\n").split(",")
    return names, raw


# --- parsing and validation ---------------------------------------------------
def _parse(path: Path, names: list[str], blank: np.ndarray) -> pd.DataFrame:
    wanted = list(REQUIRED_COLUMNS) + [c for c in PIXEL_COLUMNS if c in names]
    dtypes = {c: np.float64 for c in wanted}
    skip = bool(len(blank))                     # only empty lines are skipped (_check_bytes found them)
    try:
        return pd.read_csv(path, usecols=wanted, dtype=dtypes, engine="c",
                           skip_blank_lines=skip, encoding="utf-8-sig", low_memory=False)
    except (ValueError, pd.errors.ParserError) as exc:
        msg = str(exc)
    # Locate the offending value: re-read as text (the error path only).
    if "Expected" in msg and "fields" in msg:
        # "Error tokenizing data. C error: Expected 48 fields in line 7, saw 49"
        m = re.search(r"Expected (\d+) fields in line (\d+), saw (\d+)", msg)
        if m:
            raise InputError(f"has {m.group(3)} fields, the header has {m.group(1)}", path=path,
                             row=int(m.group(2)), hint="fix or delete that line")
    text = pd.read_csv(path, usecols=wanted, dtype=str, engine="c",
                       skip_blank_lines=skip, keep_default_na=False, encoding="utf-8-sig",
                       encoding_errors="replace")
    lines = _file_lines(len(text), blank)
    for col in wanted:
        values = text[col]
        num = pd.to_numeric(values, errors="coerce")
        bad = np.flatnonzero(num.isna().to_numpy() & (values.str.strip() != "").to_numpy())
        if bad.size:
            i = int(bad[0])
            raise InputError(f"value {values.iloc[i]!r} is not a number", path=path, row=int(lines[i]), column=col,
                             hint="every CitySim column is numeric; fix or delete that line")
    raise InputError(f"could not be parsed as CSV ({msg})", path=path, hint="check that it is a CitySim CSV")


def _first(mask: np.ndarray) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if idx.size else None


def _validate(path: Path, df: pd.DataFrame, blank: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Vectorised checks; returns the converted columns (file order). ``blank``: the skipped empty lines."""
    n = len(df)
    line = _file_lines(n, np.zeros(0, np.int64) if blank is None else blank)
    if n == 0:
        raise InputError("has a header but no data rows", path=path, row=2,
                         hint="a trajectory file needs at least one vehicle with two frames")
    present = list(REQUIRED_COLUMNS) + [c for c in PIXEL_COLUMNS if c in df.columns]
    cols = {c: df[c].to_numpy(np.float64) for c in present}
    for c in present:
        i = _first(~np.isfinite(cols[c]))
        if i is not None:
            what = "is missing (empty or NaN)" if np.isnan(cols[c][i]) else f"is not finite ({cols[c][i]})"
            raise InputError(f"the value {what}", path=path, row=int(line[i]), column=c,
                             hint="every CitySim value must be a finite number; fix or delete that line")
    ints = {}
    for c in INT_COLUMNS:
        v = cols[c]
        i = _first((v != np.rint(v)) | (np.abs(v) > 2**53))
        if i is not None:
            raise InputError(f"value {v[i]} is not an integer", path=path, row=int(line[i]), column=c,
                             hint=f"{c} counts frames/vehicles/lanes; fix that line")
        ints[c] = v.astype(np.int64)
    i = _first(ints["frameNum"] < 0)
    if i is not None:
        raise InputError(f"frame number {ints['frameNum'][i]} is negative", path=path, row=int(line[i]),
                         column="frameNum", hint="frames count from 0 at 30 per second")
    i = _first(cols["speed"] < 0)
    if i is not None:
        raise InputError(f"speed {cols['speed'][i]} mph is negative", path=path, row=int(line[i]), column="speed",
                         hint="speed is the magnitude in mph; fix that line")
    for c, lim in (("carCenterLat", 90.0), ("carCenterLon", 180.0)):
        i = _first(np.abs(cols[c]) > lim)
        if i is not None:
            raise InputError(f"value {cols[c][i]} is outside +-{lim:g} degrees", path=path, row=int(line[i]), column=c,
                             hint="latitude/longitude must be in degrees")

    car, frame = ints["carId"], ints["frameNum"]
    order = np.lexsort((np.arange(n), car))            # by car, file order within a car
    c_s, f_s = car[order], frame[order]
    same = c_s[1:] == c_s[:-1]
    step = f_s[1:] - f_s[:-1]
    i = _first(same & (step == 0))
    if i is not None:
        r0, r1 = sorted((int(order[i]), int(order[i + 1])))
        raise InputError(f"car {c_s[i]} has frame {f_s[i]} twice (also on line {line[r0]})", path=path,
                         row=int(line[r1]), column="frameNum", hint="each (carId, frameNum) must appear once; "
                         "delete the duplicated line")
    i = _first(same & (step < 0))
    if i is not None:
        row = int(order[i + 1])
        raise InputError(f"car {c_s[i]}: frame {f_s[i + 1]} comes after frame {f_s[i]} (frames of a car "
                         f"must increase down the file)", path=path, row=int(line[row]), column="frameNum",
                         hint="sort the file by frameNum (CitySim files are in frame order)")
    # A vehicle seen in a single frame is valid input; like any track shorter
    # than the smoothing window it is skipped and counted by `tmmoe data`.
    out = {
        "car_id": car, "frame": frame, "t": frame / float(config.FPS),
        **{dst: cols[src] * config.FT_TO_M for src, dst in FEET_COLUMNS.items()},
        "speed": cols["speed"] * config.MPH_TO_MS,
        "heading": cols["heading"], "course": cols["course"],
        "lane_id": ints["laneId"], "lat": cols["carCenterLat"], "lon": cols["carCenterLon"],
        "row": line,
        **{f"px_{src}": cols[src] for src in PIXEL_COLUMNS if src in cols},
    }
    return out


def _read_one(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise InputError("does not exist", path=path, hint="check the path")
    size = path.stat().st_size
    if size == 0:
        raise InputError("is empty", path=path, row=1, hint="the file has no header and no rows; copy it again")
    names, _ = _read_header(path)
    missing = [c for c in REQUIRED_COLUMNS if c not in names]
    if missing:
        raise InputError(f"missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)}", path=path,
                         row=1, column=missing[0],
                         hint="a CitySim trajectory file needs frameNum, carId, the ...ft point columns, "
                         "speed, heading, course, laneId and carCenterLat/Lon")
    dup = sorted({c for c in names if names.count(c) > 1})
    if dup:
        raise InputError(f"column {dup[0]} appears twice in the header", path=path, row=1, column=dup[0],
                         hint="remove the duplicated column")
    blank = _check_bytes(path, len(names))
    return _validate(path, _parse(path, names, blank), blank)


# --- cache -------------------------------------------------------------------
def _cache_key(path: Path) -> str:
    st = path.stat()
    _, header = _read_header(path)
    return json.dumps({"version": READER_VERSION, "size": st.st_size, "mtime_ns": st.st_mtime_ns,
                       "header": hashlib.sha256(header).hexdigest()}, sort_keys=True)


def _cache_file(cache_dir: Path, path: Path) -> Path:
    tag = hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:12]
    return cache_dir / f"{path.stem}-{tag}.npz"


def _load_cache(file: Path, key: str) -> dict[str, np.ndarray] | None:
    """The cached columns, or ``None`` when there is no usable cache (a stale
    one silently, a damaged one with a one-line notice on stderr)."""
    if not file.is_file():
        return None
    try:
        with np.load(file, allow_pickle=False) as z:
            if "key" not in z.files or str(z["key"]) != key:
                return None
            data = {c: z[c] for c in z.files if c != "key"}
        missing = [c for c in (*OUTPUT_COLUMNS, "row") if c != "recording" and c not in data]
        if missing:
            raise ValueError(f"no column {missing[0]}")
        if len({len(v) for v in data.values()}) != 1:
            raise ValueError("columns of different lengths")
    except Exception as exc:  # noqa: BLE001 - any defect of a cache file (zip, zlib, npy) means: rebuild it
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"notice: reader cache {file} does not load ({reason}); rebuilding it from the CSV",
              file=sys.stderr)
        return None
    return data


def _save_cache(file: Path, key: str, data: dict[str, np.ndarray]) -> None:
    with atomic_path(file) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, key=np.array(key), **data)


# --- public ------------------------------------------------------------------
@dataclass
class Reading:
    """Validated trajectories and the reader-cache entries not yet written."""

    tracks: pd.DataFrame
    pending: list = field(default_factory=list)

    def save_cache(self) -> None:
        """Write the pending cache entries (call once every input has passed validation)."""
        for file, key, data in self.pending:
            _save_cache(file, key, data)
        self.pending = []


def read_validated(paths: str | Path | Iterable[str | Path], cache_dir: str | Path | None = None,
                   plausibility: Plausibility | None = None) -> Reading:
    """:func:`read_trajectories` without writing anything: the cache entries are returned."""
    if isinstance(paths, (str, Path)):
        paths = [paths]
    paths = [Path(p) for p in paths]
    if not paths:
        raise InputError("no trajectory file given", hint="pass at least one CitySim CSV")
    stems = [p.stem for p in paths]
    dup = sorted({s for s in stems if stems.count(s) > 1})
    if dup:
        raise InputError(f"two files share the recording name '{dup[0]}'", path=paths[stems.index(dup[0])],
                         hint="recordings are named by file stem; rename one of them")
    if plausibility is not None and plausibility.mode not in ("error", "drop"):
        raise InputError(f"--implausible {plausibility.mode!r} must be error or drop", column="--implausible")
    frames, pending = [], []
    for path in paths:
        data = None
        if cache_dir is not None and path.is_file():
            key = _cache_key(path)
            file = _cache_file(Path(cache_dir), path)
            data = _load_cache(file, key)
        if data is None:
            data = _read_one(path)
            if cache_dir is not None:
                pending.append((file, key, data))
        if plausibility is not None:
            data = check_plausibility(path, data, plausibility, path.stem)
        df = pd.DataFrame({c: data[c] for c in OUTPUT_COLUMNS if c != "recording"})
        df.insert(0, "recording", path.stem)
        frames.append(df)
    out = pd.concat(frames, ignore_index=True) if len(frames) > 1 else frames[0]
    if not len(out):
        raise InputError("every vehicle was dropped as implausible", path=paths[0],
                         hint="rerun without --implausible drop to see the first implausible value")
    order = np.lexsort((out["frame"].to_numpy(), out["car_id"].to_numpy(),
                        pd.factorize(out["recording"], sort=True)[0]))
    out = out.iloc[order].reset_index(drop=True)
    return Reading(out[list(OUTPUT_COLUMNS)], pending)


def read_trajectories(paths: str | Path | Iterable[str | Path], cache_dir: str | Path | None = None,
                      plausibility: Plausibility | None = None) -> pd.DataFrame:
    """Read, validate and convert CitySim trajectory CSVs (each file's stem is its ``recording``).

    ``cache_dir``: a validated copy of each file is kept there as ``<stem>-<hash>.npz``, reused while
    the CSV's size, modification time and header are unchanged, written once every file has passed.
    ``plausibility``: the extent and mode of the plausibility checks; ``None``: format checks only.
    Returns :data:`OUTPUT_COLUMNS` (docs/design.md, "Reader output"), sorted by ``recording, car_id,
    frame``; :class:`InputError` names file, line and column of the first problem.
    """
    reading = read_validated(paths, cache_dir, plausibility)
    reading.save_cache()
    return reading.tracks


# --- the reader protocol (replication.data.formats) ---------------------------------------------
def detect(source: Path) -> bool:
    """A CitySim folder: trajectory CSVs beside ``lane_markings.csv``."""
    return (Path(source) / LANE_FILE).is_file()


def read(source: str | Path, *, implausible: str = "error", cache_dir: str | Path | None = None,
         location: str | None = None):
    """The folder's trajectories and lane markings in the chain's interface (``location``: unused)."""
    from replication.data import lane_markings
    from replication.data.sources import Source

    source = Path(source)
    markings_path = source / LANE_FILE
    if not markings_path.is_file():
        raise InputError(f"{LANE_FILE} is missing", path=source,
                         hint="put the site's lane markings (lineId,x_ft,y_ft) beside the trajectory files")
    paths = find_trajectory_files(source)
    markings = lane_markings.read_lane_markings(markings_path)
    plaus = Plausibility(extent=markings_extent(markings), mode=implausible)
    reading = read_validated(paths, cache_dir=cache_dir, plausibility=plaus)
    return Source(reading.tracks, markings, str(markings_path), NAME, dropped=plaus.dropped,
                  report={"format": NAME, "files": len(paths)}, save_cache=reading.save_cache)
