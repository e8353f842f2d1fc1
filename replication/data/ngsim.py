"""NGSIM adapter: the US-101 / I-80 vehicle trajectories into the chain's interface (:mod:`.sources`).

NGSIM (FHWA, public domain; the "Next Generation Simulation (NGSIM) Vehicle
Trajectories and Supporting Data" table of data.transportation.gov) gives one
row per vehicle and 0.1 s frame: ``Vehicle_ID``, ``Frame_ID``, ``Local_X``
(lateral, ft, from the left edge of the section in the driving direction),
``Local_Y`` (longitudinal, ft, in the driving direction), both of the front
centre of the vehicle, ``v_Length``, ``v_Width`` (ft), ``v_Vel`` (ft/s) and
``Lane_ID`` (1 = the leftmost lane); the combined file adds ``Location``
(``us-101``, ``i-80``, ``lankershim``, ``peachtree``).

The image frame of the chain: ``x = Local_Y``, ``y = Local_X`` (metres), so
traffic drives towards +x and the driver's left is up, as on CitySim's lower
carriageway. The centre is the front centre moved back half a length. Every
vehicle is resampled linearly from its 10 Hz frames onto the chain's 30 Hz
frames (docs/deviations.md). A row repeated for a vehicle and frame (the
combined file holds such) is kept once and counted.

Lane lines: the FHWA fact sheets describe US-101 (Hollywood Freeway, Los
Angeles; 640 m, five mainline lanes plus an auxiliary lane between an on- and
an off-ramp) and I-80 (Emeryville; about 500 m, six mainline lanes, the
leftmost an HOV lane, plus an on-ramp lane), lanes about 12 ft wide. The
package's scope is a basic segment, so the lines are those of the mainline
lanes (:data:`MAINLINE_LANES`; every lane of another location), placed from
the data's own ``Lane_ID``: between lanes k and k + 1 at the midpoint of their
vehicles' median ``Local_X``, the outer edges half a lane spacing beyond the
outer lanes' medians; vehicles of the ramps and the auxiliary lane keep their
rows and the chain leaves out those that are off the mainline.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from replication import config
from replication.data import sources
from replication.errors import InputError

NAME = "ngsim"
NUMERIC = ("Vehicle_ID", "Frame_ID", "Local_X", "Local_Y", "v_Length", "v_Width", "v_Vel", "Lane_ID")
FRAME_S = 0.1
MAINLINE_LANES = {"us-101": 5, "i-80": 6}
"""Mainline lanes by location (FHWA NGSIM fact sheets; the higher Lane_IDs are ramps or auxiliary lanes)."""
HINT = "give the NGSIM trajectories CSV as published (Vehicle_ID, Frame_ID, Local_X, Local_Y, v_Length, ...)"


def _is_trajectories(path: Path) -> bool:
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            head = f.readline()
    except OSError:
        return False
    return "Vehicle_ID" in head and "Local_Y" in head


def detect(source: Path) -> bool:
    """An NGSIM folder: a CSV whose header holds ``Vehicle_ID`` and ``Local_Y``."""
    return any(_is_trajectories(p) for p in sorted(Path(source).glob("*.csv")))


def _files(source: Path) -> list[Path]:
    files = [p for p in sorted(Path(source).glob("*.csv")) if _is_trajectories(p)]
    if not files:
        raise InputError("holds no NGSIM trajectories CSV (a header with Vehicle_ID, Local_X, Local_Y)",
                         path=source, hint=HINT)
    return files


def _spelling(path: Path) -> dict[str, str]:
    """The file's spelling of each column of :data:`NUMERIC` and ``Location`` (the releases differ in case)."""
    with open(path, encoding="utf-8", errors="replace") as f:
        header = [c.strip() for c in f.readline().rstrip("\r\n").split(",")]
    by_lower = {c.lower(): c for c in header}
    return {n: by_lower.get(n.lower(), n) for n in NUMERIC + ("Location",) if n != "Location" or n.lower() in by_lower}


def read(source: str | Path, *, implausible: str = "error", cache_dir: str | Path | None = None,
         location: str | None = None) -> sources.Source:
    """The NGSIM trajectories of ``source`` (one location) in the chain's interface (module docstring)."""
    source = Path(source)
    frames, medians, report = [], {}, {"format": "ngsim", "files": [], "duplicate_rows": 0}
    extent = [np.inf, -np.inf]
    chosen = location.lower() if location else None
    for path in _files(source):
        spelling = _spelling(path)
        raw = sources.read_table(path, tuple(spelling[n] for n in NUMERIC),
                                 (spelling["Location"],) if "Location" in spelling else (), "NGSIM trajectories file", HINT)
        raw = raw.rename(columns={actual: name for name, actual in spelling.items()})
        if "Location" in raw.columns:
            found = sorted(set(raw["Location"].str.lower()))
            if chosen is None and len(found) > 1:
                raise InputError(f"holds {len(found)} locations ({', '.join(found)}), each a road of its own",
                                 path=path, column="Location", hint="pass --location with one of them")
            chosen = chosen or found[0]
            if chosen not in found:
                raise InputError(f"holds no location '{chosen}' (it holds {', '.join(found)})", path=path,
                                 column="Location", hint="pass --location with one of those")
            raw = raw[raw["Location"].str.lower() == chosen].reset_index(drop=True)
        small = ~((raw["v_Length"] > 0) & (raw["v_Width"] > 0))
        if small.any():
            i = int(np.flatnonzero(small.to_numpy())[0])
            raise InputError("a vehicle needs a positive length and width", path=path, row=int(raw["_line"].iloc[i]),
                             column="v_Length" if raw["v_Length"].iloc[i] <= 0 else "v_Width", hint=HINT)
        dup = raw.duplicated(["Vehicle_ID", "Frame_ID"], keep="first")
        report["duplicate_rows"] += int(dup.sum())
        raw = raw[~dup].sort_values(["Vehicle_ID", "Frame_ID"], kind="stable")
        ft = config.FT_TO_M
        recording = path.stem if chosen is None else f"{path.stem}-{chosen}"
        cars = 0
        for car, g in raw.groupby("Vehicle_ID", sort=True):
            t = g["Frame_ID"].to_numpy(float) * FRAME_S
            length = float(np.median(g["v_Length"])) * ft
            # front centre -> centre: half a length back along the driving direction (+x)
            cx = g["Local_Y"].to_numpy() * ft - 0.5 * length
            cy = g["Local_X"].to_numpy() * ft
            f30, v = sources.resample(t, {"x": cx, "y": cy, "speed": g["v_Vel"].to_numpy() * ft,
                                          "lane": g["Lane_ID"].to_numpy()}, step_ok=1.5 * FRAME_S)
            if not len(f30):
                continue
            frames.append(sources.boxes(recording, int(car), f30, v["x"], v["y"], np.array([1.0, 0.0]), length,
                                        float(np.median(g["v_Width"])) * ft, v["speed"], np.rint(v["lane"])))
            extent = [min(extent[0], float(cx.min())), max(extent[1], float(cx.max()))]
            cars += 1
        for lane, lat in pd.Series(raw["Local_X"].to_numpy() * ft).groupby(raw["Lane_ID"].to_numpy()):
            medians.setdefault(int(lane), []).append(lat.to_numpy())
        report["files"].append({"file": path.name, "vehicles": cars, "location": chosen})
    tracks = sources.finish(frames, source)
    dropped: list = []
    tracks = sources.apply_implausible(tracks, source, implausible, dropped)
    n = MAINLINE_LANES.get(chosen or "", max(medians))
    lanes = list(range(1, n + 1))
    missing = [k for k in lanes if k not in medians]
    if missing:
        raise InputError(f"no vehicle in lane {missing[0]} of the {n} mainline lanes", path=source, column="Lane_ID",
                         hint="give the full trajectories of the location")
    centre = np.array([np.median(np.concatenate(medians[k])) for k in lanes])
    spacing = np.diff(centre) if n > 1 else np.array([12 * config.FT_TO_M])
    edges = np.concatenate([[centre[0] - 0.5 * spacing[0]], 0.5 * (centre[1:] + centre[:-1]),
                            [centre[-1] + 0.5 * spacing[-1]]])
    xs = np.linspace(extent[0], extent[1], 9)
    rows = [{"line_id": f"N{k}", "x": x, "y": y} for k, y in enumerate(edges) for x in xs]
    report.update({"resampled_to_hz": 30, "mainline_lanes": n,
                   "lane_spacing_m": [round(float(s), 3) for s in spacing]})
    return sources.Source(tracks, pd.DataFrame(rows), f"{source} (lane lines from the mainline Lane_ID medians)",
                          "ngsim", dropped=dropped, report=report)
