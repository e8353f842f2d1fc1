"""Hand-built roads and vehicles with known geometry for the processing tests (a helper module, no tests).

A straight 3 + 3 lane road tilted by ``TILT`` in image metres (x right, y
down): traffic towards +x drives below the median (its right edge at the
largest y), traffic towards -x above it. Vehicles follow analytic lateral
profiles, so lane-change times can be computed by hand.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from replication import config

W = config.LANE_WIDTH_M
TILT = np.arctan2(8.0, 680.0)        # the lines drift 8 m across the image
EDGE_Y0 = 40.0                       # right edge of the +x carriageway at x = 0
MEDIAN = 4.0
LENGTH, WIDTH = 4.5, 1.8
F = np.array([np.cos(TILT), np.sin(TILT)])   # +x driving direction
LEFT = np.array([F[1], -F[0]])                # driver's left of +x


def line_offsets():
    """Lateral offset along LEFT (m, from the +x right edge) of all 8 lines, by line id."""
    plus = {f"E{k}": k * W for k in range(4)}
    minus = {f"W{k}": 3 * W + MEDIAN + (3 - k) * W for k in range(4)}   # W0 = right edge of -x
    return {**plus, **minus}


def make_markings(points_per_line=9, noise=0.0, seed=0) -> pd.DataFrame:
    """Lane markings (line_id, x, y in m) of the tilted road, with optional picking noise (m)."""
    gen = np.random.default_rng(seed)
    rows = []
    origin = np.array([0.0, EDGE_Y0])
    for line, off in line_offsets().items():
        s = np.linspace(0.0, 680.0, points_per_line) + gen.uniform(-5, 5, points_per_line)
        p = origin + s[:, None] * F + off * LEFT + gen.normal(0.0, noise, (points_per_line, 2))
        rows += [{"line_id": line, "x": a, "y": b} for a, b in p]
    return pd.DataFrame(rows)


def road_point(s, d, direction="+x"):
    """Image point at longitudinal s and lateral d (left of the right edge) of a carriageway."""
    s, d = np.asarray(s, float), np.asarray(d, float)
    origin = np.array([0.0, EDGE_Y0])
    if direction == "+x":
        return origin + s[..., None] * F + d[..., None] * LEFT
    # -x: right edge is line W0, s runs from x = 680 backwards
    edge = line_offsets()["W0"]
    return origin + (680.0 - s)[..., None] * F + (edge - d)[..., None] * LEFT


def vehicle(car_id, t, s, d, direction="+x", recording="rec"):
    """Reader-contract rows of one vehicle with centre at (s(t), d(t)) and box from its motion."""
    t = np.asarray(t, float)
    frame = np.rint(t * config.FPS).astype(np.int64)
    c = road_point(s, d, direction)
    fwd = F if direction == "+x" else -F
    left = np.array([fwd[1], -fwd[0]])
    ds, dd = np.gradient(s, t), np.gradient(d, t)
    psi = np.arctan2(dd, ds)                      # heading relative to the road, + left
    h = np.cos(psi)[:, None] * fwd + np.sin(psi)[:, None] * left
    r = np.column_stack([-h[:, 1], h[:, 0]])    # right of h in image axes
    head, tail = c + 0.5 * LENGTH * h, c - 0.5 * LENGTH * h
    bb1, bb2 = head + 0.5 * WIDTH * r, tail + 0.5 * WIDTH * r
    bb3, bb4 = tail - 0.5 * WIDTH * r, head - 0.5 * WIDTH * r
    out = pd.DataFrame({"recording": recording, "car_id": np.int64(car_id), "frame": frame,
                        "t": frame / config.FPS, "x": c[:, 0], "y": c[:, 1]})
    for name, p in (("head", head), ("tail", tail), ("bb1", bb1), ("bb2", bb2), ("bb3", bb3), ("bb4", bb4)):
        out[f"{name}_x"], out[f"{name}_y"] = p[:, 0], p[:, 1]
    out["speed"] = np.hypot(ds, dd)
    out["heading"] = 90.0
    out["course"] = np.degrees(np.arctan2(h[:, 1], h[:, 0]))
    out["lane_id"] = 1
    out["lat"], out["lon"] = 28.0, -81.0
    return out


def lane_change_profile(t, t0, duration, d_from, side):
    """Cosine lateral profile: d_from until t0, then +-W over ``duration`` seconds."""
    u = np.clip((t - t0) / duration, 0.0, 1.0)
    return d_from + side * W * 0.5 * (1.0 - np.cos(np.pi * u))


def toy_traffic(westbound: bool = True) -> pd.DataFrame:
    """27 s of toy traffic: a right and a left lane change and lane keepers.

    Cars 1 and 2 change lane (right at 14 s over 3 s, left at 16 s over
    2.5 s), cars 3 and 4 keep their lanes, all towards +x; with ``westbound``
    car 5 keeps its lane towards -x.
    """
    t = np.arange(0, 27, 1 / 30)
    cars = [vehicle(1, t, 10 + 25 * t, lane_change_profile(t, 14.0, 3.0, 0.5 * W, +1)),
            vehicle(2, t, 40 + 24 * t, lane_change_profile(t, 16.0, 2.5, 1.5 * W, -1)),
            vehicle(3, t, 25 * t, np.full_like(t, 1.5 * W)),
            vehicle(4, t, 60 + 23 * t, np.full_like(t, 2.5 * W))]
    if westbound:
        cars.append(vehicle(5, t, 20 + 26 * t, np.full_like(t, 0.5 * W), direction="-x"))
    return pd.concat(cars, ignore_index=True)


M_TO_FT = 1.0 / config.FT_TO_M


def citysim_csv(tracks: pd.DataFrame) -> pd.DataFrame:
    """The reader contract turned back into CitySim columns (feet, mph)."""
    out = pd.DataFrame({"frameNum": tracks["frame"], "carId": tracks["car_id"]})
    pairs = {"carCenter": ("x", "y"), "head": ("head_x", "head_y"), "tail": ("tail_x", "tail_y"),
             **{f"boundingBox{i}": (f"bb{i}_x", f"bb{i}_y") for i in range(1, 5)}}
    for name, (cx, cy) in pairs.items():
        out[f"{name}X"] = (tracks[cx] * M_TO_FT * 10).round(0)      # pixels at 10 px/ft
        out[f"{name}Y"] = (tracks[cy] * M_TO_FT * 10).round(0)
        out[f"{name}Xft"] = tracks[cx] * M_TO_FT
        out[f"{name}Yft"] = tracks[cy] * M_TO_FT
    out["carCenterLat"], out["carCenterLon"] = tracks["lat"], tracks["lon"]
    out["speed"] = tracks["speed"] / config.MPH_TO_MS
    out["heading"], out["course"], out["laneId"] = tracks["heading"], tracks["course"], tracks["lane_id"]
    return out


def markings_csv(markings: pd.DataFrame) -> pd.DataFrame:
    """``make_markings`` output as the ``lane_markings.csv`` columns (feet)."""
    return pd.DataFrame({"lineId": markings["line_id"], "x_ft": markings["x"] * M_TO_FT,
                         "y_ft": markings["y"] * M_TO_FT})


def event_times_by_hand(t, lat, t0, duration, d_from, side, width):
    """LCD start, LCE start and LCE end of a half-cosine lane change, from the corners' exact lateral
    positions ``lat`` (corner 1..4 -> metres from the carriageway's edge) on the fine time grid ``t``.

    The LCE starts when a front corner crosses the lane line, ends when both rear corners have; the
    lateral speed ``side * width/2 * pi/T * sin(pi (t - t0) / T)`` first exceeds 0.1 m/s at the LCD start.
    """
    boundary = (int(d_from // width) + (1 if side > 0 else 0)) * width
    beyond = {i: side * (lat[i] - boundary) >= 0 for i in lat}
    lce_start = t[np.argmax(beyond[1] | beyond[4])]
    lce_end = t[np.argmax(beyond[2] & beyond[3])]
    lcd_start = t0 + duration / np.pi * np.arcsin(0.1 * 2 * duration / (width * np.pi))
    return lcd_start, lce_start, lce_end
