"""highD adapter: levelXData highD recordings into the chain's interface (:mod:`.sources`).

highD (Krajewski et al., ITSC 2018; https://www.highd-dataset.com) publishes
per recording ``XX``:

* ``XX_recordingMeta.csv``: one row; ``frameRate`` (25), ``locationId``,
  ``upperLaneMarkings`` and ``lowerLaneMarkings`` (the y of each marking line
  in metres, ``;``-separated; the road is straight along the image's x axis);
* ``XX_tracksMeta.csv``: one row per vehicle; ``id``, ``width`` (its length
  along x), ``height`` (its width), ``drivingDirection`` (1: upper lanes,
  driving towards -x; 2: lower lanes, towards +x);
* ``XX_tracks.csv``: one row per vehicle and frame; ``frame``, ``id``, ``x``,
  ``y`` (the upper-left corner of the axis-aligned bounding box, m, y down),
  ``width``, ``height``, ``xVelocity``, ``yVelocity`` (m/s), ``laneId``.

The adapter takes the box's centre, builds head, tail and corners from the
driving direction and the box size, and resamples every vehicle linearly from
its frame times (``frame / frameRate``) onto the chain's 30 Hz frames
(docs/deviations.md). The marking lines are horizontal lines at the published
y values across the recorded extent. All recordings of one folder must come
from one location with the same markings (the chain processes one road).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

from replication.data import sources
from replication.errors import InputError

NAME = "highd"
TRACK_NUMERIC = ("frame", "id", "x", "y", "width", "height", "xVelocity", "yVelocity", "laneId")
META_NUMERIC = ("id", "width", "height", "drivingDirection")
RECORDING_NUMERIC = ("frameRate", "locationId")
RECORDING_TEXT = ("upperLaneMarkings", "lowerLaneMarkings")
MARKING_TOLERANCE_M = 0.5
"""How far the same line of two recordings of one folder may lie apart."""
HINT = "give the files as highD publishes them (data/XX_tracks.csv, XX_tracksMeta.csv, XX_recordingMeta.csv)"


def recordings(source: Path) -> list[str]:
    """The recording ids (``01``, ``02``, ...) of ``source``: every ``XX_tracks.csv`` with both meta files."""
    ids = []
    for p in sorted(Path(source).glob("*_tracks.csv")):
        rid = p.name[: -len("_tracks.csv")]
        for other in (f"{rid}_tracksMeta.csv", f"{rid}_recordingMeta.csv"):
            if not (p.parent / other).is_file():
                raise InputError(f"{other} is missing beside {p.name}", path=p.parent, hint=HINT)
        ids.append(rid)
    if not ids:
        raise InputError("holds no highD recording (XX_tracks.csv)", path=source, hint=HINT)
    return ids


def _markings(path: Path, meta: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    out = []
    for col in RECORDING_TEXT:
        text = str(meta[col].iloc[0])
        try:
            ys = np.array([float(v) for v in re.split(r"[;,\s]+", text.strip()) if v != ""])
        except ValueError:
            raise InputError(f"{text!r} is not a ';'-separated list of numbers", path=path,
                             row=int(meta["_line"].iloc[0]), column=col, hint=HINT) from None
        if len(ys) < 2 or not np.isfinite(ys).all():
            raise InputError(f"{len(ys)} marking line(s): a carriageway needs at least two", path=path,
                             row=int(meta["_line"].iloc[0]), column=col, hint=HINT)
        out.append(np.sort(ys))
    return out[0], out[1]


def detect(source: Path) -> bool:
    """A highD folder: ``*_tracks.csv`` with ``*_recordingMeta.csv``."""
    return any(Path(source).glob("*_tracks.csv")) and any(Path(source).glob("*_recordingMeta.csv"))


def read(source: str | Path, *, implausible: str = "error", cache_dir: str | Path | None = None,
         location: str | None = None) -> sources.Source:
    """Every recording of ``source`` in the chain's interface (module docstring; ``cache_dir``, ``location``:
    unused)."""
    source = Path(source)
    frames, lines, report = [], None, {"format": "highd", "recordings": []}
    extent = [np.inf, -np.inf]
    first_path = None
    for rid in recordings(source):
        rec_path = source / f"{rid}_recordingMeta.csv"
        meta_rec = sources.read_table(rec_path, RECORDING_NUMERIC, RECORDING_TEXT, "highD recordingMeta file", HINT)
        if len(meta_rec) != 1:
            raise InputError(f"{len(meta_rec)} rows: a recordingMeta file holds one", path=rec_path, hint=HINT)
        rate = float(meta_rec["frameRate"].iloc[0])
        if rate <= 0:
            raise InputError(f"frame rate {rate:g} must be positive", path=rec_path, row=2, column="frameRate",
                             hint=HINT)
        upper, lower = _markings(rec_path, meta_rec)
        if lines is None:
            lines, first_path = (upper, lower), rec_path
        else:
            for name, a, b in (("upperLaneMarkings", lines[0], upper), ("lowerLaneMarkings", lines[1], lower)):
                if len(a) != len(b) or np.max(np.abs(a - b)) > MARKING_TOLERANCE_M:
                    raise InputError(f"its {name} differ from those of {first_path.name} (another location or "
                                     "camera position)", path=rec_path, row=2, column=name,
                                     hint="put the recordings of one location with one camera position in a "
                                          "folder of their own (the chain processes one road)")
        meta_path = source / f"{rid}_tracksMeta.csv"
        meta = sources.read_table(meta_path, META_NUMERIC, (), "highD tracksMeta file", HINT)
        bad = ~np.isin(meta["drivingDirection"], (1, 2))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InputError(f"driving direction {meta['drivingDirection'].iloc[i]:g} is neither 1 (upper lanes) "
                             "nor 2 (lower lanes)", path=meta_path, row=int(meta["_line"].iloc[i]),
                             column="drivingDirection", hint=HINT)
        tracks_path = source / f"{rid}_tracks.csv"
        tr = sources.read_table(tracks_path, TRACK_NUMERIC, (), "highD tracks file", HINT)
        small = ~((tr["width"] > 0) & (tr["height"] > 0))
        if small.any():
            i = int(np.flatnonzero(small)[0])
            raise InputError("a bounding box needs a positive width and height", path=tracks_path,
                             row=int(tr["_line"].iloc[i]), column="width" if tr["width"].iloc[i] <= 0 else "height",
                             hint=HINT)
        direction = dict(zip(meta["id"].astype(np.int64), meta["drivingDirection"].astype(np.int64)))
        unknown = ~tr["id"].astype(np.int64).isin(list(direction))
        if unknown.any():
            i = int(np.flatnonzero(unknown.to_numpy())[0])
            raise InputError(f"vehicle {int(tr['id'].iloc[i])} is not in {meta_path.name}", path=tracks_path,
                             row=int(tr["_line"].iloc[i]), column="id", hint=HINT)
        tr = tr.sort_values(["id", "frame"], kind="stable")
        n_cars = 0
        for car, g in tr.groupby("id", sort=True):
            t = g["frame"].to_numpy(float) / rate
            if np.any(np.diff(t) <= 0):
                i = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
                raise InputError(f"vehicle {int(car)} has frame {int(g['frame'].iloc[i])} twice", path=tracks_path,
                                 row=int(g["_line"].iloc[i]), column="frame", hint=HINT)
            cx = g["x"].to_numpy() + 0.5 * g["width"].to_numpy()
            cy = g["y"].to_numpy() + 0.5 * g["height"].to_numpy()
            f30, v = sources.resample(t, {"x": cx, "y": cy,
                                          "speed": np.hypot(g["xVelocity"].to_numpy(), g["yVelocity"].to_numpy()),
                                          "lane": g["laneId"].to_numpy()}, step_ok=1.5 / rate)
            if not len(f30):
                continue
            forward = np.array([1.0, 0.0]) if direction[int(car)] == 2 else np.array([-1.0, 0.0])
            frames.append(sources.boxes(rid, int(car), f30, v["x"], v["y"], forward,
                                        float(np.median(g["width"])), float(np.median(g["height"])),
                                        v["speed"], np.rint(v["lane"])))
            extent = [min(extent[0], float(cx.min())), max(extent[1], float(cx.max()))]
            n_cars += 1
        report["recordings"].append({"id": rid, "frame_rate_hz": rate, "vehicles": n_cars,
                                     "location": int(meta_rec["locationId"].iloc[0])})
    tracks = sources.finish(frames, source)
    dropped: list = []
    tracks = sources.apply_implausible(tracks, source, implausible, dropped)
    xs = np.linspace(extent[0], extent[1], 9)
    rows = [{"line_id": f"{side}{k}", "x": x, "y": y}
            for side, ys in (("U", lines[0]), ("L", lines[1])) for k, y in enumerate(ys) for x in xs]
    report["resampled_to_hz"] = 30
    return sources.Source(tracks, pd.DataFrame(rows), str(first_path), "highd", dropped=dropped, report=report)
