"""Lane-change events and the selection of vehicles (paper, Driving Intention Labeling, Fig. 9).

For each car (10 Hz road-frame steps, lanes counted from the right edge):

* **Lane changes** are changes of the lane that contains the car's centre.
  A car whose centre stays in one lane is a lane keeper (LK); a car with
  exactly one change, to an adjacent lane, is a lane changer: LCL when the new
  lane is to the left (lane index + 1), LCR when to the right. Cars with more
  changes, or whose centre leaves the carriageway, are not selected.
* **LCE** (execution) "is defined as the period when the vehicle's front
  bounding box points touch the target lane boundary until the vehicle's rear
  bounding box points enter the target lane": it starts at the first step of
  the uninterrupted run, ending at the centre's crossing, during which a front
  corner (1 front-right or 4 front-left) is on or beyond the boundary, and it
  ends at the first step from the crossing on at which both rear corners
  (2, 3) are beyond it. A change whose run begins at the car's first step (it
  entered the image mid-change) is censored and not selected; a change whose
  end is not observed (the car leaves the image during its LCE) is kept, with
  an empty LCE end.
* **LCD** (decision) starts at the *last* rising crossing, before the LCE
  start, of a lateral-velocity threshold towards the target side, and ends at
  the LCE start. ``lcd_rule="literature"`` (default; paper refs 48, 49): lateral
  velocity in the lane frame beyond 0.1 m/s towards the target
  (``v_lat > 0.1`` for left, ``v_lat < -0.1`` for right). ``lcd_rule="paper"``:
  the paper's image-frame rule, ``v_y > 0.3 m/s`` for a right change and
  ``v_y < 0`` for a left one, with ``v_y`` the velocity along the image axis
  closest to lateral, positive to the driver's right. Without any crossing
  before the LCE, the LCD lasts 0 s.

* **Aborted lane changes** (a start towards an adjacent lane and a return,
  the centre never leaving its lane) are no lane change for the labeller: the
  car stays LK. :func:`aborted_attempt` flags them (``aborted`` column) so the
  data report can count them: the lateral offset from the car's own median
  position in its lane reaches :data:`ABORT_OFFSET_M` towards a lane line and
  falls back below half of it both before and after the peak.

All times are seconds on the recording's clock (``frameNum / 30``) of the 10 Hz step.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from replication import config, paper
from replication.datafiles import EVENT_COLUMNS  # noqa: F401  (the events.csv contract, named here too)
from replication.errors import InputError

LCD_RULES = ("literature", "paper")
ABORT_OFFSET_M = 0.75                         # peak excursion of an aborted attempt (about 3.5 wander sd)
LITERATURE_THRESHOLD = 0.1                    # m/s, refs 48, 49
PAPER_RIGHT_THRESHOLD, PAPER_LEFT_THRESHOLD = 0.3, 0.0   # m/s, image-frame v_y



def _last_rising_run_start(cond: np.ndarray, end: int) -> int:
    """Index of the last ``i < end`` with ``cond[i]`` and not ``cond[i-1]``; ``end`` if none."""
    c = cond[:end]
    if not c.any():
        return end
    rising = c.copy()
    rising[1:] &= ~c[:-1]
    return int(np.flatnonzero(rising)[-1])


def lane_change_times(t: np.ndarray, lane: np.ndarray, d_bb: np.ndarray, lane_width: float,
                      v_lat: np.ndarray, v_img_right: np.ndarray,
                      lcd_rule: str = "literature") -> dict:
    """Classify one car and time its lane change.

    Args:
        t: (T,) step times (s). lane: (T,) centre lane index (0 = rightmost).
        d_bb: (T, 4) lateral positions (from the right edge) of corners 1..4.
        lane_width: m. v_lat: (T,) lane-frame lateral velocity (+ left).
        v_img_right: (T,) image-frame lateral velocity (+ right).
        lcd_rule: ``"literature"`` or ``"paper"``.

    Returns:
        dict with ``kind`` in {"LK", "LCL", "LCR", "multiple", "censored"},
        ``from_lane``, ``to_lane`` (0-based) and, for LCL/LCR, the indices
        ``i_lcd, i_lce, i_end`` and times ``lcd_start_s, lce_start_s, lce_end_s``
        (``i_end`` None and ``lce_end_s`` NaN when the car leaves before the LCE ends).
    """
    change = np.flatnonzero(lane[1:] != lane[:-1]) + 1
    out = {"kind": "LK", "from_lane": int(lane[0]), "to_lane": int(lane[-1])}
    if len(change) == 0:
        return out
    if len(change) > 1 or abs(int(lane[-1]) - int(lane[0])) != 1:
        out["kind"] = "multiple"
        return out
    i_cross = int(change[0])
    side = 1.0 if lane[-1] > lane[0] else -1.0           # +1 left, -1 right
    boundary = max(int(lane[0]), int(lane[-1])) * lane_width
    beyond = side * (d_bb - boundary)                      # >= 0: corner on the target side
    front_in = np.maximum(beyond[:, 0], beyond[:, 3]) >= 0
    rear_in = np.minimum(beyond[:, 1], beyond[:, 2]) >= 0
    i_lce = i_cross
    while i_lce > 0 and front_in[i_lce - 1]:
        i_lce -= 1
    if i_lce == 0 or not front_in[i_cross]:
        out["kind"] = "censored"
        return out
    after = np.flatnonzero(rear_in[i_cross:])
    i_end = i_cross + int(after[0]) if len(after) else None
    if lcd_rule == "literature":
        cond = side * v_lat > LITERATURE_THRESHOLD
    elif lcd_rule == "paper":
        cond = v_img_right > PAPER_RIGHT_THRESHOLD if side < 0 else v_img_right < PAPER_LEFT_THRESHOLD
    else:
        raise InputError(f"unknown LCD rule '{lcd_rule}'", column="--lcd-rule",
                         hint=f"use one of {', '.join(LCD_RULES)}")
    i_lcd = _last_rising_run_start(cond, i_lce)
    out.update(kind="LCL" if side > 0 else "LCR", i_lcd=i_lcd, i_lce=i_lce, i_end=i_end,
               lcd_start_s=float(t[i_lcd]), lce_start_s=float(t[i_lce]),
               lce_end_s=float(t[i_end]) if i_end is not None else float("nan"))
    return out


def aborted_attempt(d: np.ndarray, lane: np.ndarray, lane_width: float) -> tuple[bool, int]:
    """Whether a lane keeper's lateral track holds an aborted lane change, and its side (+1 left, -1 right, 0).

    ``d``: (T,) distance from the right edge; ``lane``: (T,) its lane (constant for a keeper).
    """
    if len(d) < 3:
        return False, 0
    offset = d - (lane + 0.5) * lane_width
    rel = offset - np.median(offset)
    k = int(np.argmax(np.abs(rel)))
    peak = float(rel[k])
    if abs(peak) < ABORT_OFFSET_M:
        return False, 0
    half = 0.5 * abs(peak)
    before = (np.abs(rel[:k]) < half).any()
    after = (np.abs(rel[k + 1:]) < half).any()
    return bool(before and after), (1 if peak > 0 else -1) if before and after else 0


def detect_lane_changes(steps: pd.DataFrame, lcd_rule: str = "literature") -> pd.DataFrame:
    """One row per car: its kind, lanes and event times (see :func:`lane_change_times`).

    Args:
        steps: road-frame steps (:func:`.roadframe.to_road_frame`), sorted by car and frame.

    Returns:
        DataFrame ``recording, car_id, direction, kind, from_lane, to_lane,
        lcd_start_s, lce_start_s, lce_end_s, t_first, t_last, off_road, aborted``
        (``aborted``: an LK car with an aborted attempt, :func:`aborted_attempt`).
    """
    if lcd_rule not in LCD_RULES:
        raise InputError(f"unknown LCD rule '{lcd_rule}'", column="--lcd-rule",
                         hint=f"use one of {', '.join(LCD_RULES)}")
    rows = []
    d_bb_all = steps[["d_bb1", "d_bb2", "d_bb3", "d_bb4"]].to_numpy(float)
    t_all = steps["t"].to_numpy(float)
    lane_all = steps["lane"].to_numpy(np.int64)
    n_lanes_all = steps["n_lanes"].to_numpy(np.int64)
    vlat_all = steps["v_lat"].to_numpy(float)
    vimg_all = steps["v_img_right"].to_numpy(float)
    d_all = steps["d"].to_numpy(float) if "d" in steps else None
    width = float(steps["lane_width"].iloc[0]) if "lane_width" in steps else config.LANE_WIDTH_M
    groups = steps.groupby(["recording", "car_id"], sort=False).indices
    for (rec, car_id), idx in groups.items():
        lo, hi = int(idx[0]), int(idx[-1]) + 1
        lane = lane_all[lo:hi]
        off_road = bool((lane < 0).any() or (lane >= n_lanes_all[lo]).any())
        row = {"recording": rec, "car_id": int(car_id), "direction": steps["direction"].iat[lo],
               "t_first": t_all[lo], "t_last": t_all[hi - 1], "off_road": off_road}
        if off_road:
            row.update(kind="off_road", from_lane=int(lane[0]), to_lane=int(lane[-1]))
        else:
            res = lane_change_times(t_all[lo:hi], lane, d_bb_all[lo:hi], width,
                                    vlat_all[lo:hi], vimg_all[lo:hi], lcd_rule)
            row.update({k: v for k, v in res.items() if not k.startswith("i_")})
        row["aborted"] = bool(row["kind"] == "LK" and d_all is not None
                              and aborted_attempt(d_all[lo:hi], lane, width)[0])
        rows.append(row)
    out = pd.DataFrame(rows)
    for col in ("lcd_start_s", "lce_start_s", "lce_end_s"):
        if col not in out:
            out[col] = np.nan
    return out


def select_vehicles(candidates: pd.DataFrame, n_lane_keepers: int = paper.DATASET["lane_keepers_sampled"]
                    ) -> pd.DataFrame:
    """All lane changers plus ``n_lane_keepers`` lane keepers drawn at random (seeded).

    The draw uses ``config.rng("processing", "lane_keepers")`` over the lane
    keepers sorted by ``recording, car_id``, so it depends only on the seed and
    the data. With fewer keepers than asked for, all are taken.

    Returns:
        ``events.csv`` rows (:data:`EVENT_COLUMNS`): lanes are 1-based from the
        right edge in the driving direction; times are empty for LK, and
        ``lce_end_s`` is empty for a change still under way when the car leaves.
    """
    changers = candidates[candidates["kind"].isin(["LCL", "LCR"])]
    keepers = candidates[candidates["kind"] == "LK"].sort_values(["recording", "car_id"])
    take = min(int(n_lane_keepers), len(keepers))
    drawn = config.rng("processing", "lane_keepers").choice(len(keepers), size=take, replace=False)
    chosen = pd.concat([changers, keepers.iloc[np.sort(drawn)]])
    chosen = chosen.sort_values(["recording", "car_id"]).reset_index(drop=True)
    events = pd.DataFrame({
        "recording": chosen["recording"].astype(str),
        "carId": chosen["car_id"].astype(np.int64),
        "direction": chosen["direction"].astype(str),
        "intention": chosen["kind"].astype(str),
        "from_lane": chosen["from_lane"].astype(np.int64) + 1,
        "to_lane": chosen["to_lane"].astype(np.int64) + 1,
    })
    for col in ("lcd_start_s", "lce_start_s", "lce_end_s"):
        events[col] = chosen[col].astype(float).round(4).to_numpy()
    return events
