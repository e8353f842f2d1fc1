"""Road frame: longitudinal and lateral positions in metres (paper, Data Processing, Fig. 8).

For each 10 Hz step of a car on carriageway ``c`` (see :mod:`.lane_reconstruction`):

* ``s`` (m): position along the driving direction, 0 at the first marking point;
* ``d`` (m): distance to the left of the reconstructed right edge; lane
  ``j = floor(d / w)`` (0 = the rightmost lane in the driving direction);
* ``lat`` (m): ``d - n_lanes * w / 2``, i.e. the lateral origin shifted to the
  middle of the carriageway ("all vehicle trajectory origins are shifted to the
  middle lane"): for 3 lanes, 0 is the centre line of the middle lane.
  **Positive lateral is to the driver's left.**
* ``v_lon, v_lat, a_lon, a_lat``: derivatives of ``s`` and ``lat`` (central
  differences at 10 Hz); ``speed = hypot(v_lon, v_lat)``;
* ``v_img_right``: velocity along the image axis closest to the lateral
  direction, signed positive to the driver's right (the paper's image-frame
  ``v_y``, including the drift of the lines across the image);
* ``d_bb1 ... d_bb4``: ``d`` of the bounding-box corners (1 front-right,
  2 rear-right, 3 rear-left, 4 front-left); ``length``, ``width`` (m) of the box.

:func:`causal_road_frame` gives the same columns for the same steps from the
trailing smoothing (:func:`.smoothing.causal_positions`) with backward
differences, so that a step's values use no frame after it (the causal inputs,
docs/deviations.md).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from replication import config
from replication.processing.lane_reconstruction import Road
from replication.processing.smoothing import (
    POSITION_COLUMNS, _car_codes, backward_derivative, causal_positions, derivative,
)


def assign_carriageways(steps: pd.DataFrame, road: Road) -> np.ndarray:
    """Carriageway name of each row's car ('' when the car is on none).

    A car belongs to the carriageway whose lanes contain its median position
    (within half a lane beyond the edges) and whose direction its heading follows.
    """
    car = _car_codes(steps)
    med = pd.DataFrame({"car": car, "x": steps["x"], "y": steps["y"],
                        "hx": steps["head_x"] - steps["tail_x"], "hy": steps["head_y"] - steps["tail_y"]}
                       ).groupby("car").median()
    names = np.full(len(med), "", dtype=object)
    for name in road.names:
        c = road.carriageways[name]
        d = c.lateral_from_edge(med["x"].to_numpy(), med["y"].to_numpy())
        heading = med["hx"].to_numpy() * c.forward[0] + med["hy"].to_numpy() * c.forward[1]
        hit = (names == "") & (d >= -0.5 * c.lane_width) & \
              (d <= (c.n_lanes + 0.5) * c.lane_width) & (heading > 0)
        names[hit] = name
    return names[car]


def to_road_frame(steps: pd.DataFrame, road: Road) -> pd.DataFrame:
    """Add road-frame columns (module docstring) to smoothed 10 Hz steps.

    Args:
        steps: output of :func:`.smoothing.smooth_and_downsample`.
        road: reconstructed lanes.

    Returns:
        The rows of cars on a carriageway, with ``direction`` (carriageway name),
        ``n_lanes`` and the columns listed in the module docstring.
    """
    steps = steps.copy()
    steps["direction"] = assign_carriageways(steps, road)
    steps = steps[steps["direction"] != ""].reset_index(drop=True)
    n = len(steps)
    cols = {k: np.zeros(n) for k in ("s", "d", "lat", "d_bb1", "d_bb2", "d_bb3", "d_bb4", "v_img_right")}
    n_lanes = np.zeros(n, np.int64)
    lane_width = np.ones(n)
    x, y = steps["x"].to_numpy(float), steps["y"].to_numpy(float)
    car = _car_codes(steps)
    dt = config.DOWNSAMPLE / config.FPS
    for name in road.names:
        c = road.carriageways[name]
        m = (steps["direction"] == name).to_numpy()
        if not m.any():
            continue
        cols["s"][m] = c.longitudinal(x[m], y[m])
        cols["d"][m] = c.lateral_from_edge(x[m], y[m])
        cols["lat"][m] = cols["d"][m] - 0.5 * c.n_lanes * c.lane_width
        for i in range(1, 5):
            cols[f"d_bb{i}"][m] = c.lateral_from_edge(steps[f"bb{i}_x"].to_numpy(float)[m],
                                                     steps[f"bb{i}_y"].to_numpy(float)[m])
        axis = int(np.argmax(np.abs(c.left)))          # image axis closest to lateral
        right_sign = -np.sign(c.left[axis])
        coord = (x if axis == 0 else y)[m]
        cols["v_img_right"][m] = right_sign * derivative(coord, car[m], dt)
        n_lanes[m] = c.n_lanes
        lane_width[m] = c.lane_width
    for k, v in cols.items():
        steps[k] = v
    steps["n_lanes"] = n_lanes
    steps["lane_width"] = lane_width
    steps["lane"] = np.floor(steps["d"].to_numpy() / lane_width).astype(np.int64)
    steps["v_lon"] = derivative(steps["s"].to_numpy(), car, dt)
    steps["v_lat"] = derivative(steps["lat"].to_numpy(), car, dt)
    steps["a_lon"] = derivative(steps["v_lon"].to_numpy(), car, dt)
    steps["a_lat"] = derivative(steps["v_lat"].to_numpy(), car, dt)
    steps["speed"] = np.hypot(steps["v_lon"].to_numpy(), steps["v_lat"].to_numpy())
    steps["length"] = np.hypot(steps["head_x"] - steps["tail_x"], steps["head_y"] - steps["tail_y"])
    steps["width"] = np.hypot(steps["bb1_x"] - steps["bb4_x"], steps["bb1_y"] - steps["bb4_y"])
    return steps


def causal_road_frame(steps: pd.DataFrame, tracks: pd.DataFrame, road: Road) -> pd.DataFrame:
    """The road-frame steps of :func:`to_road_frame` recomputed from the past only.

    Each step at frame ``f`` takes the trailing smoothing (:func:`.smoothing.causal_positions`) at
    frames ``f``, ``f - 3`` and ``f - 6`` (one and two 10 Hz steps back; they exist, since the
    centred smoothing kept ``f`` only with 7 frames of its car before it):
    positions and ``d``/``lane``/box columns at ``f``, velocities ``(s_f - s_{f-3}) / 0.1 s`` and
    accelerations ``(s_f - 2 s_{f-3} + s_{f-6}) / 0.1^2 s^2`` (lat likewise). The carriageway of a
    car, its lanes and their width are the ones :func:`to_road_frame` found.

    Args:
        steps: output of :func:`to_road_frame`.
        tracks: the reader output ``steps`` was smoothed from.
        road: reconstructed lanes.

    Returns:
        A copy of ``steps`` (same rows, same order) whose position, road-frame and kinematic columns
        use no frame after each row's own.
    """
    tracks = tracks.reset_index(drop=True)
    key = ["recording", "car_id", "frame"] if "recording" in tracks.columns else ["car_id", "frame"]
    index = pd.MultiIndex.from_frame(tracks[key])
    rows = index.get_indexer(pd.MultiIndex.from_frame(steps[key]))
    frame = tracks["frame"].to_numpy(np.int64)
    car = _car_codes(tracks)
    back = {k: rows - k * config.DOWNSAMPLE for k in (1, 2)}
    for k, b in back.items():
        if (rows < 0).any() or (b < 0).any() or (car[b] != car[rows]).any() or \
                (frame[b] != frame[rows] - k * config.DOWNSAMPLE).any():
            raise ValueError("a step has no frames of its car 0.1 and 0.2 s before it")
    dt = config.DOWNSAMPLE / config.FPS
    # the trailing smoothing at the three frames each step needs, in one pass
    needed, where = np.unique(np.concatenate([rows, back[1], back[2]]), return_inverse=True)
    past = causal_positions(tracks, at=needed)
    n = len(steps)
    rows, back = where[:n], {1: where[n:2 * n], 2: where[2 * n:]}
    out = steps.copy()
    for col in POSITION_COLUMNS:
        out[col] = past[col].to_numpy()[rows]
    s0, s1, s2, l0, l1, l2 = (np.zeros(n) for _ in range(6))
    cols = {k: np.zeros(n) for k in ("d", "d_bb1", "d_bb2", "d_bb3", "d_bb4", "v_img_right")}
    x, y = past["x"].to_numpy(float), past["y"].to_numpy(float)
    for name in road.names:
        c = road.carriageways[name]
        m = (out["direction"] == name).to_numpy()
        if not m.any():
            continue
        r0, r1, r2 = rows[m], back[1][m], back[2][m]
        half = 0.5 * c.n_lanes * c.lane_width
        s0[m], s1[m], s2[m] = (c.longitudinal(x[r], y[r]) for r in (r0, r1, r2))
        l0[m], l1[m], l2[m] = (c.lateral_from_edge(x[r], y[r]) - half for r in (r0, r1, r2))
        cols["d"][m] = l0[m] + half
        for i in range(1, 5):
            cols[f"d_bb{i}"][m] = c.lateral_from_edge(out[f"bb{i}_x"].to_numpy(float)[m],
                                                     out[f"bb{i}_y"].to_numpy(float)[m])
        axis = int(np.argmax(np.abs(c.left)))
        coord = x if axis == 0 else y
        cols["v_img_right"][m] = -np.sign(c.left[axis]) * backward_derivative(coord[r0], coord[r1], dt)
    for k, v in cols.items():
        out[k] = v
    out["s"], out["lat"] = s0, l0
    out["lane"] = np.floor(out["d"].to_numpy() / out["lane_width"].to_numpy()).astype(np.int64)
    out["v_lon"] = backward_derivative(s0, s1, dt)
    out["v_lat"] = backward_derivative(l0, l1, dt)
    out["a_lon"] = backward_derivative(out["v_lon"].to_numpy(), backward_derivative(s1, s2, dt), dt)
    out["a_lat"] = backward_derivative(out["v_lat"].to_numpy(), backward_derivative(l1, l2, dt), dt)
    out["speed"] = np.hypot(out["v_lon"].to_numpy(), out["v_lat"].to_numpy())
    out["length"] = np.hypot(out["head_x"] - out["tail_x"], out["head_y"] - out["tail_y"])
    out["width"] = np.hypot(out["bb1_x"] - out["bb4_x"], out["bb1_y"] - out["bb4_y"])
    return out
