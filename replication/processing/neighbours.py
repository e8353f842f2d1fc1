"""Surrounding vehicles (paper, Input Variables).

"The vehicle trajectory information comprises trajectories of the target
vehicle and surrounding vehicles, including the nearest preceding and
following vehicles in adjacent and current lanes." At every 10 Hz step, for a
target on lane ``j`` of its carriageway, the six slots are the nearest vehicle
ahead (larger ``s``) and behind (smaller ``s``) on lanes ``j`` (own), ``j + 1``
(left) and ``j - 1`` (right), among *all* vehicles of the recording on the same
carriageway at the same frame, not only the selected ones.

The search is vectorised: all rows are sorted once by
``(recording, frame, direction, lane)`` group and ``s``; each query is one
``searchsorted`` in that order.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

SLOTS: tuple[str, ...] = ("own_front", "own_rear", "left_front", "left_rear", "right_front", "right_rear")
SLOT_LANE_OFFSET = {"own": 0, "left": 1, "right": -1}


def find_neighbours(steps: pd.DataFrame, targets: np.ndarray) -> np.ndarray:
    """Row indices of the six neighbours of each target row.

    Args:
        steps: road-frame steps of all vehicles (``recording, frame, direction, lane, s``).
        targets: (M,) row positions in ``steps`` of the target rows.

    Returns:
        (M, 6) int64 row positions into ``steps`` in :data:`SLOTS` order, -1 where absent.
    """
    rec = pd.factorize(steps["recording"])[0].astype(np.int64)
    dirc = pd.factorize(steps["direction"])[0].astype(np.int64)
    frame = steps["frame"].to_numpy(np.int64)
    lane = steps["lane"].to_numpy(np.int64)
    s = steps["s"].to_numpy(float)
    lane_span = int(lane.max() - lane.min()) + 3
    lane0 = lane - lane.min() + 1
    n_dir = int(dirc.max()) + 1
    n_frame = int(frame.max()) + 1

    def group_of(lanes: np.ndarray, rows: np.ndarray) -> np.ndarray:
        return ((rec[rows] * n_frame + frame[rows]) * n_dir + dirc[rows]) * lane_span + lanes

    all_rows = np.arange(len(steps))
    g = group_of(lane0, all_rows)
    uniq, g_rank = np.unique(g, return_inverse=True)
    s_min = s.min()
    span = float(s.max() - s_min) + 10.0
    key = g_rank * span + (s - s_min)
    order = np.argsort(key, kind="stable")
    key_sorted, rank_sorted = key[order], g_rank[order]

    targets = np.asarray(targets, np.int64)
    out = np.full((len(targets), len(SLOTS)), -1, np.int64)
    for lane_name, offset in SLOT_LANE_OFFSET.items():
        q_group = group_of(lane0[targets] + offset, targets)
        pos = np.searchsorted(uniq, q_group)
        exists = (pos < len(uniq)) & (uniq[np.minimum(pos, len(uniq) - 1)] == q_group)
        q_key = np.minimum(pos, len(uniq) - 1) * span + (s[targets] - s_min)
        ahead = np.searchsorted(key_sorted, q_key, side="right")      # first strictly larger s
        behind = np.searchsorted(key_sorted, q_key, side="left") - 1  # last strictly smaller s
        q_rank = np.minimum(pos, len(uniq) - 1)
        for col, p in ((f"{lane_name}_front", ahead), (f"{lane_name}_rear", behind)):
            valid = exists & (p >= 0) & (p < len(order))
            pc = np.clip(p, 0, len(order) - 1)
            valid &= rank_sorted[pc] == q_rank
            found = np.where(valid, order[pc], -1)
            out[:, SLOTS.index(col)] = found
    # never the target itself (same s in the own lane cannot be found strictly ahead/behind)
    out[out == targets[:, None]] = -1
    return out
