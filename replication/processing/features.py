"""Input variables at each 10 Hz step (paper, Input Variables, eqs. 17 and 18).

Feature groups (``feature_groups`` in the sample files; Table 2 drops
``coupling`` or ``conflict`` by name):

* ``target`` (6): ``lon, lat, v_lon, v_lat, a_lon, a_lat`` of the target in
  the road frame (:mod:`.roadframe`; ``lat`` positive to the left, 0 at the
  middle lane).
* ``neighbour`` (6 slots x 5): for each slot of :data:`.neighbours.SLOTS`,
  ``{slot}_present`` (1/0), ``{slot}_dlon``, ``{slot}_dlat`` (neighbour minus
  target position, m), ``{slot}_dv_lon``, ``{slot}_dv_lat`` (neighbour minus
  target velocity, m/s); all 0 when absent.
* ``coupling`` (1): ``coupling_ct``, eq. 17 over the target and the present
  neighbours.
* ``conflict`` (6): ``conflict_{slot}``, eq. 18 for each slot (0 when absent).

Conflict quantities, for a leader L and a follower F on the longitudinal axis
(the target is the follower of a ``*_front`` neighbour and the leader of a
``*_rear`` one), with bumper-to-bumper gap
``D = s_L - s_F - (len_L + len_F) / 2``, ``dv = v_F - v_L``, ``da = a_F - a_L``:

* TTC (Hayward 1972): ``D / dv`` if ``dv > 0``, else infinite.
* MTTC (Ozbay et al. 2008): the smallest positive root ``t`` of
  ``D = dv t + da t^2 / 2``, i.e. ``(-dv +- sqrt(dv^2 + 2 da D)) / da``
  (``D / dv`` when ``da = 0``); infinite without a positive real root.
* DRAC (Cooper & Ferguson 1976; Almqvist et al. 1991): ``dv^2 / (2 D)`` if
  ``dv > 0``, else 0.

With ``D <= 0`` (the boxes overlap longitudinally, e.g. side by side in an
adjacent lane) TTC and MTTC are 0 and DRAC infinite: a conflict. Eq. 18: the
indicator is 1 when ``TTC < 2.5 s`` or ``MTTC < 2.5 s`` or
``DRAC > 3.35 m/s^2``, else 0.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from replication.processing.neighbours import SLOTS

TTC_THRESHOLD_S = 2.5
MTTC_THRESHOLD_S = 2.5
DRAC_THRESHOLD = 3.35   # m/s^2

TARGET_FEATURES = ("lon", "lat", "v_lon", "v_lat", "a_lon", "a_lat")
NEIGHBOUR_FIELDS = ("present", "dlon", "dlat", "dv_lon", "dv_lat")


def feature_names() -> tuple[list[str], list[str]]:
    """Feature names and their groups, in the column order of :func:`build_features`."""
    names = list(TARGET_FEATURES)
    groups = ["target"] * len(TARGET_FEATURES)
    for slot in SLOTS:
        names += [f"{slot}_{f}" for f in NEIGHBOUR_FIELDS]
        groups += ["neighbour"] * len(NEIGHBOUR_FIELDS)
    names.append("coupling_ct")
    groups.append("coupling")
    names += [f"conflict_{slot}" for slot in SLOTS]
    groups += ["conflict"] * len(SLOTS)
    return names, groups


def time_to_collision(gap: np.ndarray, dv: np.ndarray) -> np.ndarray:
    """TTC (Hayward 1972): ``gap / dv`` for a closing follower (``dv > 0``), else inf; 0 if ``gap <= 0``."""
    gap, dv = np.broadcast_arrays(np.asarray(gap, float), np.asarray(dv, float))
    out = np.full(gap.shape, np.inf)
    closing = dv > 0
    np.divide(gap, dv, out=out, where=closing)
    out[gap <= 0] = 0.0
    return out


def modified_time_to_collision(gap: np.ndarray, dv: np.ndarray, da: np.ndarray) -> np.ndarray:
    """MTTC (Ozbay et al. 2008): first ``t > 0`` with ``gap = dv t + da t^2 / 2``; inf if none; 0 if ``gap <= 0``."""
    gap, dv, da = np.broadcast_arrays(*(np.asarray(a, float) for a in (gap, dv, da)))
    out = np.full(gap.shape, np.inf)
    small = np.abs(da) < 1e-9
    lin = small & (dv > 0)
    out[lin] = gap[lin] / dv[lin]
    quad = ~small
    disc = dv ** 2 + 2.0 * da * gap
    real = quad & (disc >= 0)
    root = np.sqrt(np.where(real, disc, 0.0))
    safe_da = np.where(quad, da, 1.0)
    t1 = (-dv - root) / safe_da
    t2 = (-dv + root) / safe_da
    t1 = np.where(real & (t1 > 0), t1, np.inf)
    t2 = np.where(real & (t2 > 0), t2, np.inf)
    out[quad] = np.minimum(t1, t2)[quad]
    out[gap <= 0] = 0.0
    return out


def deceleration_rate_to_avoid_crash(gap: np.ndarray, dv: np.ndarray) -> np.ndarray:
    """DRAC (Cooper & Ferguson 1976; Almqvist et al. 1991): ``dv^2 / (2 gap)`` if ``dv > 0``, else 0; inf if ``gap <= 0``."""
    gap, dv = np.broadcast_arrays(np.asarray(gap, float), np.asarray(dv, float))
    out = np.zeros(gap.shape)
    closing = (dv > 0) & (gap > 0)
    np.divide(dv ** 2, 2.0 * gap, out=out, where=closing)
    out[gap <= 0] = np.inf
    return out


def conflict_indicator(gap: np.ndarray, dv: np.ndarray, da: np.ndarray) -> np.ndarray:
    """Eq. 18: 1 if TTC < 2.5 s or MTTC < 2.5 s or DRAC > 3.35 m/s^2, else 0 (float)."""
    ttc = time_to_collision(gap, dv) < TTC_THRESHOLD_S
    mttc = modified_time_to_collision(gap, dv, da) < MTTC_THRESHOLD_S
    drac = deceleration_rate_to_avoid_crash(gap, dv) > DRAC_THRESHOLD
    return (ttc | mttc | drac).astype(float)


def coupling_coordination_degree(speeds: np.ndarray, present: np.ndarray) -> np.ndarray:
    """Eq. 17: ``C_t = n (prod v_i)^(1/n) / sum v_i`` over the present vehicles (n <= 7).

    The ratio of the geometric to the arithmetic mean of the speeds: 1 when all
    speeds are equal, lower for larger speed differences; 0 when a present
    vehicle stands still; 1 for a target alone (n = 1) unless it stands still.

    Args:
        speeds: (M, n_max) speeds (m/s), column 0 the target.
        present: (M, n_max) bool, which vehicles exist.
    """
    v = np.where(present, np.maximum(np.asarray(speeds, float), 0.0), 0.0)
    n = present.sum(axis=1)
    has_zero = (present & (v <= 0)).any(axis=1)
    log_v = np.where(present & (v > 0), np.log(np.where(v > 0, v, 1.0)), 0.0)
    geo = np.exp(log_v.sum(axis=1) / np.maximum(n, 1))
    arith = v.sum(axis=1) / np.maximum(n, 1)
    out = np.divide(geo, arith, out=np.zeros(len(v)), where=arith > 0)
    out[has_zero] = 0.0
    return out


def build_features(steps: pd.DataFrame, targets: np.ndarray, neighbours: np.ndarray) -> np.ndarray:
    """Feature matrix (M, F) float32 for the target rows, columns as :func:`feature_names`.

    Args:
        steps: road-frame steps of all vehicles.
        targets: (M,) row positions of the targets in ``steps``.
        neighbours: (M, 6) from :func:`.neighbours.find_neighbours`.
    """
    col = {k: steps[k].to_numpy(float) for k in ("s", "lat", "v_lon", "v_lat", "a_lon", "a_lat", "speed", "length")}
    tgt = {k: v[targets] for k, v in col.items()}
    blocks = [tgt["s"], tgt["lat"], tgt["v_lon"], tgt["v_lat"], tgt["a_lon"], tgt["a_lat"]]
    present = neighbours >= 0
    nb = np.where(present, neighbours, 0)
    conflicts = []
    for j, slot in enumerate(SLOTS):
        p = present[:, j]
        other = {k: v[nb[:, j]] for k, v in col.items()}
        dlon = other["s"] - tgt["s"]
        blocks += [p.astype(float)] + [np.where(p, x, 0.0) for x in (
            dlon, other["lat"] - tgt["lat"], other["v_lon"] - tgt["v_lon"], other["v_lat"] - tgt["v_lat"])]
        half_lengths = 0.5 * (other["length"] + tgt["length"])
        if slot.endswith("_front"):    # target follows the neighbour
            gap = dlon - half_lengths
            dv, da = tgt["v_lon"] - other["v_lon"], tgt["a_lon"] - other["a_lon"]
        else:                          # neighbour follows the target
            gap = -dlon - half_lengths
            dv, da = other["v_lon"] - tgt["v_lon"], other["a_lon"] - tgt["a_lon"]
        conflicts.append(np.where(p, conflict_indicator(gap, dv, da), 0.0))
    speeds = np.column_stack([tgt["speed"]] + [col["speed"][nb[:, j]] for j in range(len(SLOTS))])
    mask = np.column_stack([np.ones(len(targets), bool), present])
    blocks.append(coupling_coordination_degree(speeds, mask))
    blocks += conflicts
    return np.column_stack(blocks).astype(np.float32)
