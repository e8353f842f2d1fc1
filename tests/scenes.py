"""highD and NGSIM scenes of known events, in each dataset's published format (a helper module, no tests).

The columns of highD's ``XX_tracks.csv``/``XX_tracksMeta.csv``/``XX_recordingMeta.csv`` and of
NGSIM's trajectories CSV, with vehicles that keep their lanes and one lane change whose centre
crosses the line at a known time; the traffic writers fill a longer scene with many vehicles.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd


HIGHD_UPPER = [8.51, 12.31, 16.11, 19.91]     # the y (m) of the upper carriageway's lines: 3 lanes towards -x
HIGHD_LOWER = [22.91, 26.71, 30.51, 34.31]    # the lower carriageway: 3 lanes towards +x
HIGHD_IMAGE_M = 420.0
NGSIM_LANE_FT = 12.0


def lateral(t, t0, duration, d0, dd):
    """A cosine lane change: ``d0`` until ``t0``, then ``d0 + dd`` after ``duration`` s."""
    u = np.clip((t - t0) / duration, 0, 1)
    return d0 + dd * 0.5 * (1 - np.cos(np.pi * u))


def lane_centre(lines, k):
    return 0.5 * (lines[k] + lines[k + 1])


def highd_vehicle(vid, t, frames, s0, v, y_centre, direction, length=4.6, width=1.9):
    """highD rows (tracks, tracksMeta) of one vehicle at speed ``v`` with centre ``y_centre(t)``."""
    x_c = s0 + v * t if direction == 2 else HIGHD_IMAGE_M - (s0 + v * t)
    y_c = y_centre(t)
    seen = (x_c > 0) & (x_c < HIGHD_IMAGE_M)
    vy = np.gradient(y_c, t)
    zeros = dict.fromkeys(("xAcceleration", "yAcceleration", "dhw", "thw", "ttc", "precedingXVelocity"), 0.0)
    ids = dict.fromkeys(("precedingId", "followingId", "leftPrecedingId", "leftAlongsideId", "leftFollowingId",
                         "rightPrecedingId", "rightAlongsideId", "rightFollowingId"), 0)
    # highD's laneId counts the strips between the sorted markings from the top, 1 above the first line
    # (3 + 3 lanes: 2-4 the upper carriageway, 5 the median, 6-8 the lower)
    lane_id = 1 + np.searchsorted(np.sort(HIGHD_UPPER + HIGHD_LOWER), y_c)
    tracks = [{"frame": int(frames[k]), "id": vid, "x": round(x_c[k] - length / 2, 2),
               "y": round(y_c[k] - width / 2, 2), "width": length, "height": width,
               "xVelocity": v if direction == 2 else -v, "yVelocity": round(vy[k], 3), **zeros,
               "frontSightDistance": 100.0, "backSightDistance": 100.0, **ids, "laneId": int(lane_id[k])}
              for k in np.flatnonzero(seen)]
    meta = {"id": vid, "width": length, "height": width, "initialFrame": int(frames[seen][0]),
            "finalFrame": int(frames[seen][-1]), "numFrames": int(seen.sum()), "class": "Car",
            "drivingDirection": direction, "traveledDistance": 0.0, "minXVelocity": v, "maxXVelocity": v,
            "meanXVelocity": v, "minDHW": -1, "minTHW": -1, "minTTC": -1,
            "numLaneChanges": int(np.count_nonzero(np.diff(lane_id[seen])))}
    return tracks, meta


def write_highd_recording(out: Path, rid: str, rate: float, seconds: float, n_vehicles: int) -> None:
    """``{rid}_recordingMeta.csv``: the recording's rate and duration and the lines of both carriageways."""
    recording = {"id": int(rid), "frameRate": int(rate), "locationId": 2, "speedLimit": -1, "month": "09.2017",
                 "weekDay": "Tue", "startTime": "08:38", "duration": seconds, "totalDrivenDistance": 0.0,
                 "totalDrivenTime": 0.0, "numVehicles": n_vehicles, "numCars": n_vehicles, "numTrucks": 0,
                 "upperLaneMarkings": ";".join(map(str, HIGHD_UPPER)),
                 "lowerLaneMarkings": ";".join(map(str, HIGHD_LOWER))}
    pd.DataFrame([recording]).to_csv(out / f"{rid}_recordingMeta.csv", index=False)


def write_highd_scene(out: Path, rid="01", rate=25.0, seconds=30.0):
    """Recording ``rid``: three lane keepers per lane on both carriageways, and one vehicle of the lower
    carriageway that changes from its middle lane to the lane above it (the driver's left) from 10 s
    over 4 s: its centre crosses the line at 12 s."""
    out.mkdir(parents=True, exist_ok=True)
    frames = np.arange(1, int(seconds * rate) + 1)
    t = frames / rate
    cars = []
    for k in range(3):
        for s0 in (0.0, 60.0, 120.0):
            for lines, direction, offset, v in ((HIGHD_LOWER, 2, 40, 24.0), (HIGHD_UPPER, 1, 30, 25.0)):
                y = lane_centre(lines, k)
                cars.append((s0 - offset * k, v + k, lambda tt, y=y: np.full_like(tt, y), direction))
    d0 = lane_centre(HIGHD_LOWER, 1)
    cars.append((-20.0, 25.0, lambda tt: lateral(tt, 10.0, 4.0, d0, lane_centre(HIGHD_LOWER, 0) - d0), 2))
    rows, meta = [], []
    for vid, (s0, v, y_centre, direction) in enumerate(cars, start=1):
        tracks, info = highd_vehicle(vid, t, frames, s0, v, y_centre, direction)
        rows += tracks
        meta.append(info)
    pd.DataFrame(rows).to_csv(out / f"{rid}_tracks.csv", index=False)
    pd.DataFrame(meta).to_csv(out / f"{rid}_tracksMeta.csv", index=False)
    write_highd_recording(out, rid, rate, seconds, len(cars))


def ngsim_lane(local_x_ft):
    return min(5, max(1, int(local_x_ft // NGSIM_LANE_FT) + 1))


def ngsim_rows(vid, frame, local_x, local_y, v, location) -> list[dict]:
    """The NGSIM rows of one vehicle (``Local_X``/``Local_Y`` in ft, ``v`` in ft/s) while it is on the
    2,100 ft segment."""
    seen = (local_y > 0) & (local_y < 2100)
    return [{"Vehicle_ID": vid, "Frame_ID": int(frame[k]), "Total_Frames": int(seen.sum()),
             "Global_Time": 1118846980200 + int(frame[k]) * 100, "Local_X": round(local_x[k], 3),
             "Local_Y": round(local_y[k], 3), "Global_X": 6451000.0, "Global_Y": 1873000.0, "v_length": 15.0,
             "v_Width": 6.0, "v_Class": 2, "v_Vel": v, "v_Acc": 0.0, "Lane_ID": ngsim_lane(local_x[k]),
             "O_Zone": 0, "D_Zone": 0, "Int_ID": 0, "Section_ID": 0, "Direction": 2, "Movement": 1,
             "Preceding": 0, "Following": 0, "Space_Headway": 0.0, "Time_Headway": 0.0, "Location": location}
            for k in np.flatnonzero(seen)]


def write_ngsim_scene(out: Path, seconds=40.0, location="us-101"):
    """US-101-like: five 12 ft lanes (lane 1 leftmost), three lane keepers per lane, and one vehicle that
    changes from lane 3 to lane 4 (the driver's right) from 12 s after the first frame (1000, i.e. 100 s)
    over 4 s: its centre crosses the line at 114 s."""
    out.mkdir(parents=True, exist_ok=True)
    frame = np.arange(1000, 1000 + int(seconds * 10))
    t = (frame - frame[0]) / 10.0
    cars = [(y0 - 30 * k, 70.0 + 2 * k, np.full_like(t, (k - 0.5) * NGSIM_LANE_FT))
            for k in range(1, 6) for y0 in (0.0, 200.0, 400.0)]
    cars.append((100.0, 75.0, lateral(t, 12.0, 4.0, 2.5 * NGSIM_LANE_FT, NGSIM_LANE_FT)))
    rows = []
    for vid, (y0, v, local_x) in enumerate(cars, start=1):
        rows += ngsim_rows(vid, frame, local_x, y0 + v * t, v, location)    # Local_Y: the front centre, ft
    pd.DataFrame(rows).to_csv(out / "trajectories-0750am-0805am.csv", index=False)


def write_highd_traffic(out: Path, seconds=90.0, headway_s=3.0, seed=0, rate=25.0):
    """A busier highD recording for ``make table1``: on both carriageways a car enters each lane every
    ``headway_s`` (each lane at its own speed), and every third car changes to a neighbouring lane (left
    or right, as the lanes allow) over 4 s, 6-8 s after it enters."""
    out.mkdir(parents=True, exist_ok=True)
    gen = np.random.default_rng(seed)
    frames = np.arange(1, int(seconds * rate) + 1)
    t = frames / rate
    rows, meta, vid = [], [], 0
    for lines, direction in ((HIGHD_LOWER, 2), (HIGHD_UPPER, 1)):
        for lane in range(3):
            v = 23.0 + 2.0 * lane
            for t_in in np.arange(0.0, seconds - 18.0, headway_s) + gen.uniform(0, 1, 1):
                vid += 1
                y0 = lane_centre(lines, lane)
                dy, t0 = 0.0, 0.0
                if vid % 3 == 0:
                    to = lane + (1 if lane == 0 else -1 if lane == 2 else int(gen.choice([-1, 1])))
                    dy, t0 = lane_centre(lines, to) - y0, t_in + gen.uniform(6.0, 8.0)

                def y_centre(tt, t0=t0, y0=y0, dy=dy):
                    return lateral(tt, t0, 4.0, y0, dy)
                tracks, info = highd_vehicle(vid, t, frames, -v * t_in, v, y_centre, direction)
                rows += tracks
                meta.append(info)
    pd.DataFrame(rows).to_csv(out / "01_tracks.csv", index=False)
    pd.DataFrame(meta).to_csv(out / "01_tracksMeta.csv", index=False)
    write_highd_recording(out, "01", rate, seconds, vid)


def write_ngsim_traffic(out: Path, seconds=90.0, headway_s=3.0, seed=0, location="us-101"):
    """A busier NGSIM file for ``make table1``: a car enters each of the five lanes every ``headway_s``
    (each lane at its own speed), and every third car changes to a neighbouring lane over 4 s, 3-6 s after
    it enters."""
    out.mkdir(parents=True, exist_ok=True)
    gen = np.random.default_rng(seed)
    frame = np.arange(1000, 1000 + int(seconds * 10))
    t = (frame - frame[0]) / 10.0
    rows, vid = [], 0
    for lane in range(1, 6):
        v = 62.0 + 4.0 * lane                                   # ft/s
        for t_in in np.arange(0.0, seconds - 25.0, headway_s) + gen.uniform(0, 1, 1):
            vid += 1
            x0 = (lane - 0.5) * NGSIM_LANE_FT
            if vid % 3 == 0:
                to = lane + (1 if lane == 1 else -1 if lane == 5 else int(gen.choice([-1, 1])))
                local_x = lateral(t, t_in + gen.uniform(3.0, 6.0), 4.0, x0, (to - lane) * NGSIM_LANE_FT)
            else:
                local_x = np.full_like(t, x0)
            rows += ngsim_rows(vid, frame, local_x, v * (t - t_in), v, location)
    pd.DataFrame(rows).to_csv(out / "trajectories-0750am-0805am.csv", index=False)


HIGHD_CROSSING_S = 12.0      # the highD lane changer's centre crosses the line (cosine from 10 s over 4 s)
NGSIM_CROSSING_S = 114.0     # the NGSIM one: frames from 1000 (100 s), cosine from 112 s over 4 s
