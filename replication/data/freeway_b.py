"""The real Freeway B road: CitySim's lane outlines as the surrogate's road and camera.

CitySim published the lane outlines of its sites (``citysim_lanes/``, with
provenance and licence). Freeway B's six outlines, picked by hand on the
drone image, give everything the surrogate needs about the paper's site:

* **the picked points**: :func:`markings` is ``tmmoe convert-lanes`` of the
  real file (8 lines: the outer edges, the dividers, the two median edges),
  the surrogate's ``lane_markings.csv``;
* **the scale**: :data:`PX_PER_FT` makes the median centre line of the
  outlines 680 m long (the paper: "a 680 meters basic freeway segment"); the
  file itself carries no scale;
* **the lane spacing and the median**, measured between the real lines
  (:func:`geometry`): about 3.5 and 3.6 m per carriageway and a 3 m median,
  not the paper's nominal 3.75 m (docs/surrogate.md);
* **the bend**: the median centre line, a smooth curve (the package's own
  moving average, :func:`replication.data.line_fit.smooth_line`,
  through all 8 lines' points moved onto it) that rises about 34 px over the
  first 1500 px of the image and 21 px over the remaining 3500 px.

The road frame of the surrogate is ``s`` (m of arc length along the median
centre line, 0 at the first picked point) and ``y`` (m to the left of the
eastbound direction, i.e. up the image); :func:`road_to_image` bends it onto
the image. Everything is computed once per process from the packaged file.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from replication import config, paper

LANES_DIR = Path(__file__).resolve().parent / "citysim_lanes"
LANE_FILE = LANES_DIR / "FreewayBLanes.npy"
SEGMENT_M = paper.DATASET["segment_length_m"]      # 680 m: fixes the scale
CENTRE_BANDWIDTH_PX = 750.0
"""Gaussian sd of the centre line's moving average (px, about 103 m, 1.5 times the spacing of the picks
along one line, as the reconstruction chooses it for these hand-picked points:
lane_reconstruction.BANDWIDTH_PER_SPACING, the widest of lane_reconstruction.choose_bandwidth). Over 8
lines' points it leaves the hand-drawing wobble of the outlines out of the road (a real freeway bends
over hundreds of metres, not over the 70 m between two picks)."""
GRID_PX = 10.0                 # the centre line is tabulated every 10 px (about 1.4 m)


@dataclass(frozen=True)
class Geometry:
    """The real Freeway B road in image pixels.

    Attributes:
        x_px, y_px: the median centre line, tabulated every :data:`GRID_PX` (image px, y down).
        s_px: arc length along it from its first point (px).
        px_per_ft: the scale that makes the centre line :data:`SEGMENT_M` long.
        lane_width_m: measured lane spacing, ``{"wb": top carriageway, "eb": bottom}``.
        median_m: measured distance between the two median edge lines.
        line_offsets_m: the 8 lines' lateral offsets from the centre line (m, up the image
            positive), top of the image first, as measured.
    """

    x_px: np.ndarray
    y_px: np.ndarray
    s_px: np.ndarray
    px_per_ft: float
    lane_width_m: dict
    median_m: float
    line_offsets_m: tuple


def _outlines_px() -> list[np.ndarray]:
    arr = np.load(LANE_FILE, allow_pickle=True)   # the package's own copy (citysim_lanes/README.md)
    return [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in arr]


@functools.lru_cache(maxsize=1)
def _lines_px() -> pd.DataFrame:
    """The 8 marking lines of the real file (``lineId, x, y`` in image px), as convert-lanes picks them."""
    from replication.data.lane_outlines import polygons_to_markings
    m = polygons_to_markings(_outlines_px())              # px in, px out (the units pass through)
    return m.rename(columns={"x_ft": "x", "y_ft": "y"})


def _profiles(lines: pd.DataFrame, grid: np.ndarray) -> np.ndarray:
    """Each line's image y interpolated at ``grid`` (image x), shape (n_lines, len(grid))."""
    out = []
    for _, g in lines.groupby("lineId", sort=True):
        g = g.sort_values("x", kind="stable")
        out.append(np.interp(grid, g["x"].to_numpy(), g["y"].to_numpy()))
    return np.array(out)


@functools.lru_cache(maxsize=1)
def geometry() -> Geometry:
    """Measure the real Freeway B road (cached: the file is the package's own)."""
    from replication.data.line_fit import smooth_line
    lines = _lines_px()
    ids = sorted(lines["lineId"].unique(), key=int)
    if len(ids) != 2 * paper.DATASET["lanes_per_direction"] + 2:
        raise RuntimeError(f"{LANE_FILE} converts to {len(ids)} lines, 8 expected")
    lo = max(g["x"].min() for _, g in lines.groupby("lineId"))
    hi = min(g["x"].max() for _, g in lines.groupby("lineId"))
    common = np.linspace(lo, hi, 200)
    prof = _profiles(lines, common)                         # rows in lineId order 1..8 (top first)
    level = -prof.mean(axis=1)                              # up the image positive (px)
    centre = 0.5 * (level[3] + level[4])
    offsets_px = level - centre
    # move every line's points onto the centre line and smooth them together
    xs, ys = [], []
    for j, line in enumerate(ids):
        g = lines[lines["lineId"] == line]
        xs.append(g["x"].to_numpy())
        ys.append(g["y"].to_numpy() + offsets_px[j])      # y down: up-offset added back
    xs, ys = np.concatenate(xs), np.concatenate(ys)
    order = np.argsort(xs, kind="stable")
    x0, x1 = float(xs.min()), float(xs.max())
    grid = np.arange(x0, x1 + GRID_PX / 2, GRID_PX)
    yc = smooth_line(xs[order], ys[order], grid, CENTRE_BANDWIDTH_PX, degree=2)
    s_px = np.r_[0.0, np.cumsum(np.hypot(np.diff(grid), np.diff(yc)))]
    px_per_ft = float(s_px[-1] / (SEGMENT_M / config.FT_TO_M))
    m_per_px = config.FT_TO_M / px_per_ft
    k = np.arange(4)
    w_wb = float(np.polyfit(k, offsets_px[3::-1][:4] - offsets_px[3], 1)[0]) * m_per_px
    w_eb = float(np.polyfit(k, offsets_px[4] - offsets_px[4:], 1)[0]) * m_per_px
    return Geometry(x_px=grid, y_px=yc, s_px=s_px, px_per_ft=px_per_ft,
                    lane_width_m={"wb": w_wb, "eb": w_eb},
                    median_m=float(offsets_px[3] - offsets_px[4]) * m_per_px,
                    line_offsets_m=tuple(float(v) * m_per_px for v in offsets_px))


def px_per_ft() -> float:
    return geometry().px_per_ft


def _centre(s_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Centre point (image m) and unit tangent at arc length ``s_m``; straight along the end tangents
    beyond the picked points."""
    g = geometry()
    m_per_px = config.FT_TO_M / g.px_per_ft
    s_tab = g.s_px * m_per_px
    x_tab, y_tab = g.x_px * m_per_px, g.y_px * m_per_px
    s = np.asarray(s_m, float)
    tx_tab, ty_tab = np.gradient(x_tab, s_tab), np.gradient(y_tab, s_tab)
    norm = np.hypot(tx_tab, ty_tab)
    tx_tab, ty_tab = tx_tab / norm, ty_tab / norm
    sc = np.clip(s, s_tab[0], s_tab[-1])
    x, y = np.interp(sc, s_tab, x_tab), np.interp(sc, s_tab, y_tab)
    tx, ty = np.interp(sc, s_tab, tx_tab), np.interp(sc, s_tab, ty_tab)
    norm = np.hypot(tx, ty)
    tx, ty = tx / norm, ty / norm
    beyond = s - sc                                          # 0 inside, along the end tangent outside
    return x + beyond * tx, y + beyond * ty, tx, ty


def road_to_image(s: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Road frame (``s`` m along the median centre line, ``y`` m up the image) to image metres
    (X right, Y down): the centre point at ``s`` plus ``y`` along the normal that points up the image."""
    cx, cy, tx, ty = _centre(s)
    nx, ny = ty, -tx                                         # left of the eastbound tangent: up the image
    y = np.asarray(y, float)
    return cx + y * nx, cy + y * ny


def image_to_road(X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`road_to_image` (image metres to ``s, y``), by projection onto the centre line."""
    g = geometry()
    m_per_px = config.FT_TO_M / g.px_per_ft
    X, Y = np.asarray(X, float), np.asarray(Y, float)
    s = np.interp(X, g.x_px * m_per_px, g.s_px * m_per_px, left=np.nan, right=np.nan)
    s = np.where(np.isnan(s), X - g.x_px[0] * m_per_px, s)          # beyond the ends: refined below
    for _ in range(3):
        cx, cy, tx, ty = _centre(s)
        s = s + (X - cx) * tx + (Y - cy) * ty
    cx, cy, tx, ty = _centre(s)
    return s, (X - cx) * ty - (Y - cy) * tx


def course_deg(s: np.ndarray) -> np.ndarray:
    """Image course (degrees from image +x towards image +y, i.e. clockwise on screen) of the road's
    eastbound direction at ``s``."""
    _, _, tx, ty = _centre(s)
    return np.degrees(np.arctan2(ty, tx))


def markings() -> pd.DataFrame:
    """The real picked points (``lineId, x_ft, y_ft``, image feet at :func:`px_per_ft`), top line first."""
    lines = _lines_px()
    scale = px_per_ft()
    return pd.DataFrame({"lineId": lines["lineId"].astype(str),
                         "x_ft": np.round(lines["x"].to_numpy() / scale, 3),
                         "y_ft": np.round(lines["y"].to_numpy() / scale, 3)})


def summary() -> dict:
    """The measured numbers, for ``simulation.json`` and docs/surrogate.md."""
    g = geometry()
    m_per_px = config.FT_TO_M / g.px_per_ft
    rise = lambda a, b: float(np.interp(b, g.x_px, g.y_px) - np.interp(a, g.x_px, g.y_px))  # noqa: E731
    x0 = float(g.x_px[0])
    return {"lane_file": f"citysim_lanes/{LANE_FILE.name}", "px_per_ft": round(g.px_per_ft, 5),
            "centre_line_m": round(float(g.s_px[-1]) * m_per_px, 2),
            "lane_width_m": {k: round(v, 3) for k, v in g.lane_width_m.items()},
            "median_m": round(g.median_m, 3),
            "line_offsets_m": [round(v, 3) for v in g.line_offsets_m],
            "centre_rise_px": {"first_1500_px": round(rise(x0, x0 + 1500), 1),
                               "remaining": round(rise(x0 + 1500, float(g.x_px[-1])), 1)},
            "bend_deg": round(float(math.degrees(math.atan2(
                np.gradient(g.y_px, g.x_px)[0], 1)) - math.degrees(math.atan2(np.gradient(g.y_px, g.x_px)[-1], 1))), 3)}
