"""The real camera and the tracker: road frame to CitySim pixels, feet and lat/lon (steps 5 and 6).

SUMO's straight road frame is bent onto the real Freeway B centre line in the image
(:func:`replication.data.freeway_b.road_to_image`), scaled to pixels at :data:`PX_PER_FT`,
projected to latitude and longitude, and given the drone tracker's noise on the centre and
the heading; bounding boxes, heads and tails are built from the noisy centre.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from replication import config
from replication.data import freeway_b
from replication.data.surrogate.scenario import LANES, VEHICLE_TYPES
from replication.data.surrogate.writer import CITYSIM_COLUMNS

# --- camera ----------------------------------------------------------------
PX_PER_FT = freeway_b.px_per_ft()   # ~2.17: the real outlines' centre line is the paper's 680 m
IMAGE_PX = (5120, 2880)          # CitySim FreewayB resolution (width, height)
REFERENCE_LATLON = (28.4419, -81.4431)   # image centre: I-4 near Orlando, Florida
EARTH_RADIUS_M = 6_371_008.8

# --- measurement error -----------------------------------------------------
POSITION_NOISE_M = 0.03          # tracker error per frame and axis (~0.2 px)
HEADING_NOISE_DEG = 0.3



# --- geometry ----------------------------------------------------------------
def image_size_m() -> tuple[float, float]:
    return (IMAGE_PX[0] / PX_PER_FT * config.FT_TO_M, IMAGE_PX[1] / PX_PER_FT * config.FT_TO_M)


def road_to_image(s: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Road frame (``s`` m along the real median centre line from the first picked point, ``y`` m up
    the image) to image metres (X right, Y down): :func:`freeway_b.road_to_image`."""
    return freeway_b.road_to_image(s, y)


def image_to_latlon(X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Local equirectangular projection; image north is up, the centre is the reference."""
    wx, wy = image_size_m()
    lat0, lon0 = REFERENCE_LATLON
    north = wy / 2 - np.asarray(Y)
    east = np.asarray(X) - wx / 2
    lat = lat0 + np.degrees(north / EARTH_RADIUS_M)
    lon = lon0 + np.degrees(east / (EARTH_RADIUS_M * math.cos(math.radians(lat0))))
    return lat, lon


def lane_id(direction: np.ndarray, sumo_lane: np.ndarray) -> np.ndarray:
    """CitySim-style laneId 1..6 counted from the top of the image.

    SUMO lane 0 is the rightmost lane in the driving direction: westbound's
    lane 0 is the top lane (1), eastbound's lane 0 the bottom lane (6).
    """
    return np.where(direction == 0, 1 + sumo_lane, 2 * LANES - sumo_lane).astype(np.int64)



def frames_to_citysim(frames: pd.DataFrame, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """CitySim columns (pixels, feet, lat/lon, mph, degrees) with tracking noise."""
    codes, names = pd.factorize(frames["type"])
    dims = {v["id"]: (v["length"], v["width"]) for v in VEHICLE_TYPES}
    L = np.array([dims[k][0] for k in names], dtype=float)[codes]
    W = np.array([dims[k][1] for k in names], dtype=float)[codes]
    n = len(frames)
    X, Y = road_to_image(frames["s"].to_numpy(), frames["y"].to_numpy())
    X = X + rng.normal(0.0, POSITION_NOISE_M, n)
    Y = Y + rng.normal(0.0, POSITION_NOISE_M, n)
    road = freeway_b.course_deg(frames["s"].to_numpy())     # the real road's own direction at s
    # SUMO angle: clockwise from road +y; course: from image +x towards image +y (down).
    course = (frames["angle"].to_numpy() - 90.0 + road + rng.normal(0.0, HEADING_NOISE_DEG, n)) % 360.0
    heading = (course + 90.0) % 360.0          # image north is up
    c = np.radians(course)
    fx, fy = np.cos(c), np.sin(c)              # forward, image axes
    rx, ry = -fy, fx                           # vehicle's right, image axes (y down)
    pts = {
        "carCenter": (X, Y),
        "head": (X + fx * L / 2, Y + fy * L / 2),
        "tail": (X - fx * L / 2, Y - fy * L / 2),
        "boundingBox1": (X + fx * L / 2 + rx * W / 2, Y + fy * L / 2 + ry * W / 2),
        "boundingBox2": (X - fx * L / 2 + rx * W / 2, Y - fy * L / 2 + ry * W / 2),
        "boundingBox3": (X - fx * L / 2 - rx * W / 2, Y - fy * L / 2 - ry * W / 2),
        "boundingBox4": (X + fx * L / 2 - rx * W / 2, Y + fy * L / 2 - ry * W / 2),
    }
    cols: dict[str, np.ndarray] = {
        "frameNum": frames["frame"].to_numpy(np.int64), "carId": frames["vid"].to_numpy(np.int64)}
    m_to_ft = 1.0 / config.FT_TO_M
    for p, (px, py) in pts.items():
        cols[f"{p}X"], cols[f"{p}Y"] = px * m_to_ft * PX_PER_FT, py * m_to_ft * PX_PER_FT
    for p, (px, py) in pts.items():
        cols[f"{p}Xft"], cols[f"{p}Yft"] = px * m_to_ft, py * m_to_ft
    for p, (px, py) in pts.items():
        cols[f"{p}Lat"], cols[f"{p}Lon"] = image_to_latlon(px, py)
    cols["speed"] = frames["speed"].to_numpy() / config.MPH_TO_MS
    cols["heading"] = heading
    cols["course"] = course
    cols["laneId"] = lane_id(frames["direction"].to_numpy(), frames["sumo_lane"].to_numpy())
    return {k: cols[k] for k in CITYSIM_COLUMNS}


def lane_markings() -> pd.DataFrame:
    """The points picked by hand on the real Freeway B image (image feet at :data:`PX_PER_FT`)."""
    return freeway_b.markings()
