"""Realism statistics of raw trajectories, beside the paper's FreewayB numbers.

The paper (DATASET, Data Processing, Driving Intention Labeling) gives, for
FreewayB: "A total of 5623 vehicle trajectories were extracted from 60 minutes
of drone videos"; "647 lane change (LC) vehicle trajectories, comprising 272
left lane change (LCL) trajectories and 375 right lane change (RCL)
trajectories"; "vehicles travel for an average duration of approximately 26
seconds on this road segment" (680 m). :func:`raw_stats` measures the same
quantities on any reader output (real CitySim or the surrogate), and
:func:`format_raw_report` prints them beside ``paper.DATASET``. Lane-change
decision and execution durations need the reconstructed lanes and are
measured by the processing chain, not here.

Definitions used here (all from the reader columns of docs/design.md):

* a *lane change* is a change of ``lane_id`` between two runs of at least
  ``MIN_RUN_S`` (0.5 s, the paper's smoothing window) each, so that a
  tracker's one-frame lane flicker is not counted;
* its *side* (left/right) is the sign of the centre's lateral displacement
  from ``SIDE_WINDOW_S`` before to after the change, with respect to the
  vehicle's driving direction (mean tail-to-head vector); image axes have y
  down, so the driver's left of ``f = (fx, fy)`` is ``(fy, -fx)``;
* the *travel time* of a vehicle seen over at least ``COMPLETE_SHARE`` of
  the segment is its observed duration scaled to the full segment length.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from replication import config, paper

MIN_RUN_S = 0.5
SIDE_WINDOW_S = 1.0
COMPLETE_SHARE = 0.9
SPEED_PERCENTILES = (5, 15, 50, 85, 95)


def _lane_changes(lane: np.ndarray, x: np.ndarray, y: np.ndarray, fwd: np.ndarray) -> list[str]:
    """Sides ('left'/'right') of the lane changes of one vehicle, in time order."""
    min_run = int(round(MIN_RUN_S * config.FPS))
    change = np.flatnonzero(lane[1:] != lane[:-1]) + 1
    bounds = np.r_[0, change, len(lane)]
    runs = [(bounds[i], bounds[i + 1], lane[bounds[i]]) for i in range(len(bounds) - 1)]
    runs = [r for r in runs if r[1] - r[0] >= min_run]
    # merge consecutive long runs of the same lane (a flicker removed between them)
    merged: list[list] = []
    for a, b, ln in runs:
        if merged and merged[-1][2] == ln:
            merged[-1][1] = b
        else:
            merged.append([a, b, ln])
    left_vec = np.array([fwd[1], -fwd[0]])
    w = int(round(SIDE_WINDOW_S * config.FPS))
    sides = []
    for (a0, b0, _), (a1, b1, _) in zip(merged[:-1], merged[1:]):
        i0, i1 = max(a0, b0 - w), min(b1 - 1, a1 + w)
        d = np.array([x[i1] - x[i0], y[i1] - y[i0]])
        sides.append("left" if float(d @ left_vec) > 0 else "right")
    return sides


def raw_stats(tracks: pd.DataFrame, segment_length_m: float) -> dict:
    """Realism figures of raw tracks.

    Args:
        tracks: reader output (``replication.data.citysim.read_trajectories``),
            sorted by ``recording, car_id, frame``; uses ``recording, car_id,
            frame, t, x, y, head_x, head_y, tail_x, tail_y, speed, lane_id``.
        segment_length_m: observed segment length (paper: 680 m).

    Returns:
        dict with ``vehicles``, ``minutes``, ``vehicles_per_hour``,
        ``complete_vehicles``, ``mean_travel_time_s``, ``mean_speed_ms``
        (space-mean over complete vehicles), ``speed_percentiles_ms``
        (per-vehicle mean speeds), ``one_lane_change``, ``multi_lane_change``,
        their shares of all vehicles, ``lcl``, ``lcr`` (sides of the single
        changes) and ``right_share``.
    """
    if tracks.empty:
        raise ValueError("no tracks")
    minutes = float(sum(
        (g["frame"].max() - g["frame"].min() + 1) / config.FPS / 60.0
        for _, g in tracks.groupby("recording", sort=False)))
    keys = tracks["recording"].astype(str) + "\x00" + tracks["car_id"].astype(str)
    code = pd.factorize(keys, sort=False)[0]
    starts = np.flatnonzero(np.r_[True, code[1:] != code[:-1]])
    ends = np.r_[starts[1:], len(code)]
    x, y = tracks["x"].to_numpy(float), tracks["y"].to_numpy(float)
    hx, hy = tracks["head_x"].to_numpy(float) - tracks["tail_x"].to_numpy(float), \
        tracks["head_y"].to_numpy(float) - tracks["tail_y"].to_numpy(float)
    t, speed, lane = tracks["t"].to_numpy(float), tracks["speed"].to_numpy(float), tracks["lane_id"].to_numpy()

    travel, space_speed, mean_speeds = [], [], []
    n_changes = np.zeros(len(starts), dtype=np.int64)
    single_sides = []
    for k, (a, b) in enumerate(zip(starts, ends)):
        mean_speeds.append(float(speed[a:b].mean()))
        extent = float(np.hypot(x[b - 1] - x[a], y[b - 1] - y[a]))
        duration = float(t[b - 1] - t[a])
        if extent >= COMPLETE_SHARE * segment_length_m and duration > 0:
            travel.append(duration * segment_length_m / extent)
            space_speed.append(extent / duration)
        f = np.array([hx[a:b].mean(), hy[a:b].mean()])
        norm = float(np.hypot(*f))
        f = f / norm if norm > 0 else np.array([1.0, 0.0])
        sides = _lane_changes(lane[a:b], x[a:b], y[a:b], f)
        n_changes[k] = len(sides)
        if len(sides) == 1:
            single_sides.append(sides[0])
    n = len(starts)
    one = int((n_changes == 1).sum())
    lcl = single_sides.count("left")
    lcr = single_sides.count("right")
    return {
        "vehicles": n,
        "minutes": minutes,
        "vehicles_per_hour": n / (minutes / 60.0) if minutes > 0 else float("nan"),
        "complete_vehicles": len(travel),
        "mean_travel_time_s": float(np.mean(travel)) if travel else float("nan"),
        "mean_speed_ms": float(np.mean(space_speed)) if space_speed else float("nan"),
        "speed_percentiles_ms": {str(p): float(v) for p, v in
                                 zip(SPEED_PERCENTILES, np.percentile(mean_speeds, SPEED_PERCENTILES))},
        "one_lane_change": one,
        "multi_lane_change": int((n_changes > 1).sum()),
        "one_lane_change_share": one / n,
        "multi_lane_change_share": float((n_changes > 1).sum()) / n,
        "lcl": lcl,
        "lcr": lcr,
        "right_share": lcr / (lcl + lcr) if (lcl + lcr) else float("nan"),
    }


def _fmt(v, digits=2) -> str:
    if isinstance(v, (int, np.integer)):
        return f"{int(v):,}"
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "-"
    return f"{v:,.{digits}f}"


def format_raw_report(stats: dict) -> str:
    """Markdown table of :func:`raw_stats` beside the paper's numbers."""
    P = paper.DATASET
    scale = stats["minutes"] / 60.0
    paper_one_share = P["lane_changers"] / P["vehicles_60min"]
    rows = [
        ("recorded minutes", _fmt(stats["minutes"], 1), "60"),
        ("vehicles", _fmt(stats["vehicles"]), f"{P['vehicles_60min']:,} in 60 min"
         + (f" ({P['vehicles_60min'] * scale:,.0f} pro rata)" if abs(scale - 1) > 1e-6 else "")),
        ("vehicles per hour", _fmt(stats["vehicles_per_hour"], 0), f"{P['vehicles_60min']:,}"),
        ("mean travel time over the segment (s)", _fmt(stats["mean_travel_time_s"], 1),
         f"~{P['mean_travel_time_s']:.0f}"),
        ("space-mean speed (m/s)", _fmt(stats["mean_speed_ms"], 1),
         f"~{P['segment_length_m'] / P['mean_travel_time_s']:.1f} (680 m / 26 s)"),
        ("vehicles with exactly one lane change", f"{_fmt(stats['one_lane_change'])} "
         f"({100 * stats['one_lane_change_share']:.1f}%)",
         f"{P['lane_changers']} ({100 * paper_one_share:.1f}%)"),
        ("vehicles with more than one lane change", f"{_fmt(stats['multi_lane_change'])} "
         f"({100 * stats['multi_lane_change_share']:.1f}%)", "not reported"),
        ("single changes to the left / right", f"{stats['lcl']} / {stats['lcr']}",
         f"{P['lcl']} / {P['lcr']}"),
        ("share of single changes to the right", f"{100 * stats['right_share']:.1f}%"
         if np.isfinite(stats["right_share"]) else "-", f"{100 * P['lcr'] / P['lane_changers']:.1f}%"),
    ]
    pct = stats["speed_percentiles_ms"]
    rows.append(("vehicle mean speed p5/p15/p50/p85/p95 (m/s)",
                 " / ".join(f"{pct[str(p)]:.1f}" for p in SPEED_PERCENTILES), "not reported"))
    lines = ["| raw data | this source | paper (FreewayB) |", "|---|---|---|"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return "\n".join(lines) + "\n"
