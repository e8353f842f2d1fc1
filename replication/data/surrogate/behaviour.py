"""Lateral behaviour and sampling: from SUMO's output to 30 Hz frames (steps 3 and 4).

Every SUMO manoeuvre is re-drawn around its centre time with the driver's own duration and a
gradual onset (:func:`shape_lane_changes`); every vehicle wanders inside its lane
(:func:`lateral_wander`); a few lane keepers abort an attempt (:func:`aborted_changes`);
:func:`fcd_to_frames` interpolates each vehicle onto the CitySim clock ``frameNum / 30``
(docs/surrogate.md, "Lateral behaviour").
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from replication import config
from replication.data.surrogate.scenario import LANE_W, LANES, SEGMENT_M, STEP_S, VEHICLE_TYPES, WARMUP_S

# --- lateral behaviour (docs/surrogate.md, "Lateral behaviour") ---------------
WANDER_SD_M = 0.20               # in-lane lateral wander (within-drive sd of the lateral position)
WANDER_VEL_SD = 0.05             # its lateral-velocity sd (m/s): natural frequency 0.25 rad/s
WANDER_DAMPING = 0.7             # damping ratio of the second-order wander process
LATERAL_BIAS_SD_M = 0.10         # per-driver mean offset from the lane centre
LC_RAMP = 0.50                   # lateral speed builds up (and dies down) over this share of a change
# lane-change duration = scale x SUMO's W / maxSpeedLat x driver factor (1.38 x 3.75 / 3.54: the narrower real lanes)
LC_DURATION_SCALE = 1.46
LC_DURATION_CV = 0.40            # per-driver lognormal factor, mean 1
LC_DURATION_RANGE_S = (1.5, 13.0)
ABORT_SHARE = 0.05               # aborted attempts per completed lane change
ABORT_AMPLITUDE_M = (0.9, 1.3)   # how far an aborted attempt goes towards the line (centre offset)


# --- from SUMO output to CitySim frames ---------------------------------------
def lateral_profile(u: np.ndarray, ramp: float = LC_RAMP) -> np.ndarray:
    """Share of the lateral move done at time share ``u`` of a lane change.

    The lateral speed builds up from 0 along a half cosine over the first
    ``ramp`` share of the manoeuvre, stays constant, and dies down the same
    way over the last ``ramp`` share (:func:`lateral_speed_share`), so the
    onset is gradual (no jump of lateral speed) while the line is crossed at
    a steady speed. ``f(0) = 0``, ``f(1) = 1``, monotone; ``ramp = 0`` is
    SUMO's constant lateral speed.
    """
    u = np.clip(np.asarray(u, float), 0.0, 1.0)
    r = float(ramp)
    if r <= 0:
        return u

    def g(x):          # integral of the unnormalised speed from 0 to x <= 0.5
        return np.where(x < r, x / 2 - r / (2 * np.pi) * np.sin(np.pi * np.minimum(x, r) / r), r / 2 + (x - r))

    total = 1.0 - r
    return np.where(u <= 0.5, g(np.minimum(u, 0.5)), total - g(np.minimum(1.0 - u, 0.5))) / total


def lateral_speed_share(u: np.ndarray, ramp: float = LC_RAMP) -> np.ndarray:
    """Lateral speed at time share ``u`` over the mean lateral speed (derivative of :func:`lateral_profile`)."""
    u = np.clip(np.asarray(u, float), 0.0, 1.0)
    if ramp <= 0:
        return np.ones_like(u)
    x = np.minimum(u, 1.0 - u)
    shape = np.where(x < ramp, (1 - np.cos(np.pi * np.minimum(x, ramp) / ramp)) / 2, 1.0)
    return shape / (1.0 - ramp)


def _vehicle_bounds(vid: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First index, end index and owner (vehicle number) of every sample, for ``vid``-sorted rows."""
    new = np.r_[True, vid[1:] != vid[:-1]]
    starts = np.flatnonzero(new)
    ends = np.r_[starts[1:], len(vid)]
    owner = np.cumsum(new) - 1
    return starts, ends, owner


def shape_lane_changes(vid: np.ndarray, t: np.ndarray, y: np.ndarray,
                       factor: np.ndarray | None = None) -> tuple[np.ndarray, list[dict]]:
    """Replace SUMO's linear lateral ramps by :func:`lateral_profile` of a per-driver duration.

    SUMO's continuous lane change moves ``y`` (road frame; the road runs along
    x) linearly between two lane centres in ``T0 = 3.75 m / maxSpeedLat``;
    lane keepers keep ``y`` exactly. Every run of samples of one vehicle in
    which ``y`` changes is one manoeuvre. It is re-timed around the same
    centre time (the moment SUMO's vehicle is half-way) with duration
    ``T = LC_DURATION_SCALE * T0 * factor[vid]`` (clipped to
    :data:`LC_DURATION_RANGE_S`), the driver's own pace. Runs cut by the first
    or last sample of a vehicle (a change under way where the FCD starts or
    stops) keep SUMO's ramp.

    Inputs sorted by ``vid`` then ``t``; ``factor`` is indexed by ``vid``
    (default 1). Returns the new ``y`` and one dict per re-timed manoeuvre
    (``vid, t_centre, duration, dy``).
    """
    y = np.asarray(y, float).copy()
    same = vid[1:] == vid[:-1]
    moving = same & (np.abs(np.diff(y)) > 1e-6)
    edges = np.diff(np.r_[0, moving.astype(np.int8), 0])
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)   # samples starts..stops
    first = np.r_[True, ~same]
    last = np.r_[~same, True]
    v_start, v_end, owner = _vehicle_bounds(vid)
    corr = np.zeros_like(y)
    done = []
    for j0, j1 in zip(starts, stops):
        if first[j0] or last[j1]:
            continue                                 # cut by the start/end of the FCD
        T0 = t[j1] - t[j0]
        if T0 <= 0:
            continue
        f = 1.0 if factor is None else float(factor[vid[j0]])
        T = float(np.clip(LC_DURATION_SCALE * T0 * f, *LC_DURATION_RANGE_S))
        dy = y[j1] - y[j0]
        tc = 0.5 * (t[j0] + t[j1])
        idx = np.arange(j0, j1 + 1)
        y[idx] = np.where(t[idx] < tc, y[j0], y[j1])          # a step at the centre time ...
        lo, hi = v_start[owner[j0]], v_end[owner[j0]]
        a = lo + int(np.searchsorted(t[lo:hi], tc - T / 2, side="left"))
        b = lo + int(np.searchsorted(t[lo:hi], tc + T / 2, side="right"))
        ii = np.arange(a, b)
        u = (t[ii] - (tc - T / 2)) / T
        corr[ii] += dy * (lateral_profile(u) - (t[ii] >= tc))   # ... smoothed over T
        done.append({"vid": int(vid[j0]), "t_centre": float(tc), "duration": T, "dy": float(dy)})
    return y + corr, done


def ar2_coefficients(dt: float, sd_pos: float = WANDER_SD_M, sd_vel: float = WANDER_VEL_SD,
                     damping: float = WANDER_DAMPING) -> tuple[float, float, float]:
    """AR(2) ``x_k = a1 x_(k-1) + a2 x_(k-2) + e_k`` of a damped oscillator sampled every ``dt``.

    The continuous process ``x'' + 2 z w x' + w^2 x = noise`` with
    ``w = sd_vel / sd_pos`` has stationary sd ``sd_pos`` of the position and
    ``sd_vel`` of its rate. Returns ``(a1, a2, sd_e)``: ``sd_e`` gives the
    stationary position sd ``sd_pos``.
    """
    w = sd_vel / sd_pos
    z = damping
    r = math.exp(-z * w * dt)
    theta = w * math.sqrt(max(1.0 - z * z, 1e-12)) * dt
    a1, a2 = 2.0 * r * math.cos(theta), -r * r
    var_unit = (1.0 - a2) / ((1.0 + a2) * ((1.0 - a2) ** 2 - a1 ** 2))
    return a1, a2, sd_pos / math.sqrt(var_unit)


def lateral_wander(n: np.ndarray, dt: float, scale: np.ndarray, gen: np.random.Generator) -> np.ndarray:
    """Concatenated stationary in-lane wander of vehicles with ``n[i]`` samples each (m).

    Each vehicle: a per-driver mean offset ``N(0, LATERAL_BIAS_SD_M)`` plus
    the AR(2) wander of :func:`ar2_coefficients`, both times ``scale[i]``
    (narrower margins for wide vehicles). The AR(2) starts from its
    stationary state (a burn-in of three time constants is discarded).
    """
    from scipy.signal import lfilter

    a1, a2, sd_e = ar2_coefficients(dt)
    w = WANDER_VEL_SD / WANDER_SD_M
    burn = int(math.ceil(3.0 / (WANDER_DAMPING * w) / dt))
    out = []
    for k, m in enumerate(np.asarray(n, int)):
        e = gen.normal(0.0, sd_e, m + burn)
        x = lfilter([1.0], [1.0, -a1, -a2], e)[burn:]
        out.append(scale[k] * (x + gen.normal(0.0, LATERAL_BIAS_SD_M)))
    return np.concatenate(out) if out else np.zeros(0)


def aborted_changes(vid: np.ndarray, t: np.ndarray, lane: np.ndarray, direction: np.ndarray,
                    changers: set, n_changes: int, duration0: np.ndarray, factor: np.ndarray,
                    gen: np.random.Generator) -> tuple[np.ndarray, list[dict]]:
    """Lateral excursions of aborted lane changes: towards a lane line and back (m, to add to ``y``).

    Vehicles without a manoeuvre are eligible if they are recorded for the
    attempt plus 2 s; each is chosen with probability ``ABORT_SHARE *
    n_changes / eligible`` (so there are about ``ABORT_SHARE`` aborted per
    completed change). An attempt goes towards an adjacent lane (either if
    both exist) by ``A ~ uniform(ABORT_AMPLITUDE_M)`` with the lateral speed
    profile ``A (1 - cos 2 pi u) / 2`` over the driver's lane-change
    duration, starting at a uniform time. The centre stays in its lane.
    """
    v_start, v_end, _ = _vehicle_bounds(vid)
    add = np.zeros(len(vid))
    n_veh = len(v_start)
    draws = gen.uniform(size=(n_veh, 4))            # select, side, amplitude, start: same draws whatever happens
    T = np.clip(LC_DURATION_SCALE * duration0 * factor[vid[v_start]], *LC_DURATION_RANGE_S)
    span = t[v_end - 1] - t[v_start]
    eligible = np.array([int(vid[a]) not in changers for a in v_start]) & (span > T + 2.0)
    p = min(1.0, ABORT_SHARE * n_changes / max(int(eligible.sum()), 1))
    done = []
    for k in np.flatnonzero(eligible & (draws[:, 0] < p)):
        a, b = v_start[k], v_end[k]
        ln = int(lane[a])
        left = ln < LANES - 1
        right = ln > 0
        side = 1.0 if (left and (not right or draws[k, 1] < 0.5)) else -1.0
        sign = side * (1.0 if direction[a] == 1 else -1.0)     # the driver's left is +y eastbound
        amp = ABORT_AMPLITUDE_M[0] + draws[k, 2] * (ABORT_AMPLITUDE_M[1] - ABORT_AMPLITUDE_M[0])
        t0 = t[a] + 1.0 + draws[k, 3] * (span[k] - T[k] - 2.0)
        u = np.clip((t[a:b] - t0) / T[k], 0.0, 1.0)
        add[a:b] = sign * amp * (1 - np.cos(2 * np.pi * u)) / 2
        done.append({"vid": int(vid[a]), "t_start": float(t0), "duration": float(T[k]), "amplitude": float(amp),
                     "side": "left" if side > 0 else "right"})
    return add, done


def course_angle(vid: np.ndarray, t: np.ndarray, y: np.ndarray, speed: np.ndarray,
                 direction: np.ndarray) -> np.ndarray:
    """SUMO angle (degrees clockwise from road +y) from the lateral rate of ``y`` and the speed."""
    same = vid[1:] == vid[:-1]
    rate = np.where(same, np.diff(y) / np.maximum(np.diff(t), 1e-9), 0.0)
    back = np.r_[0.0, rate]             # rate over the interval before each sample
    fwd = np.r_[rate, 0.0]              # ... and after it
    has_back = np.r_[False, same]
    has_fwd = np.r_[same, False]
    v_lat = np.where(has_back & has_fwd, 0.5 * (back + fwd), np.where(has_back, back, fwd))
    v_lon = np.where(direction == 1, 1.0, -1.0) * np.maximum(speed, 1e-3)
    return np.degrees(np.arctan2(v_lon, v_lat)) % 360.0


def _base_type(name: str) -> str:
    return name.split(".", 1)[0]


def fcd_to_frames(fcd_csv: Path, minutes: float, seed: int = config.SEED) -> pd.DataFrame:
    """Per-vehicle interpolation of the SUMO FCD onto the 30 Hz CitySim clock.

    Returns one row per (vehicle, frame) with the vehicle centre in the road
    frame (``s`` m along +x, ``y`` m up), course angle in the road frame
    (``angle``, SUMO convention: degrees clockwise from +y), ``speed`` (m/s),
    ``direction`` (0 westbound, 1 eastbound), ``sumo_lane``, ``type``,
    ``frame`` and ``vid`` (order of first appearance), restricted to frames
    whose centre lies on the observed 680 m.
    """
    cat = {"vehicle_id": "category", "vehicle_lane": "category", "vehicle_type": "category"}
    raw = pd.read_csv(fcd_csv, sep=";", dtype=cat)
    raw = raw.dropna(subset=["vehicle_id"])
    raw.columns = [c.split("_", 1)[1] if "_" in c else c for c in raw.columns]
    lane_cats = list(raw["lane"].cat.categories)            # e.g. "eb_obs_2"
    codes = raw["lane"].cat.codes.to_numpy()
    raw["lane_idx"] = np.array([int(c.rsplit("_", 1)[1]) for c in lane_cats], dtype=np.int64)[codes]
    raw["dir"] = np.array([c.startswith("eb") for c in lane_cats], dtype=np.int64)[codes]
    raw["t_ms"] = np.rint(raw["time"].to_numpy() * 1000).astype(np.int64)
    raw["id"] = raw["id"].cat.codes.to_numpy()
    raw = raw.sort_values(["id", "t_ms"], kind="stable").reset_index(drop=True)
    type_cats = list(raw["type"].cat.categories)
    base = np.array([_base_type(k) for k in type_cats], dtype=object)[raw["type"].cat.codes.to_numpy()]
    raw["type"] = base
    vid = raw["id"].to_numpy()
    t_s = raw["t_ms"].to_numpy() / 1000.0
    n_ids = int(vid.max()) + 1 if len(vid) else 0
    gen = config.rng("surrogate", "lateral", base=seed)
    # per-driver lane-change pace: lognormal factor of mean 1 and cv LC_DURATION_CV
    sig = math.sqrt(math.log(1.0 + LC_DURATION_CV ** 2))
    factor = np.exp(gen.normal(-0.5 * sig * sig, sig, n_ids))
    y, manoeuvres = shape_lane_changes(vid, t_s, raw["y"].to_numpy(), factor)
    v_start, v_end, _ = _vehicle_bounds(vid)
    dims = {v["id"]: v for v in VEHICLE_TYPES}
    vtype = raw["type"].to_numpy()[v_start]
    width = np.array([dims[k]["width"] for k in vtype])
    lane_w = np.where(raw["dir"].to_numpy()[v_start] == 1, LANE_W["eb"], LANE_W["wb"])
    scale = np.minimum(1.0, (lane_w - width) / (lane_w - dims["car"]["width"]))
    y = y + lateral_wander(v_end - v_start, STEP_S, scale, gen)
    duration0 = np.array([w / dims[k]["maxSpeedLat"] for w, k in zip(lane_w, vtype)])
    changers = {m["vid"] for m in manoeuvres}
    moved = np.flatnonzero(np.r_[False, (vid[1:] == vid[:-1]) & (np.abs(np.diff(raw["y"].to_numpy())) > 1e-6)])
    changers |= set(vid[moved].tolist())
    excursion, aborted = aborted_changes(vid, t_s, raw["lane_idx"].to_numpy(), raw["dir"].to_numpy(), changers,
                                         len(manoeuvres), duration0, factor, gen)
    y = y + excursion
    angle = course_angle(vid, t_s, y, raw["speed"].to_numpy(), raw["dir"].to_numpy())
    raw["angle"] = angle
    lengths = {v["id"]: v["length"] for v in VEHICLE_TYPES}
    length = np.array([lengths[k] for k in raw["type"].to_numpy()])
    ang = np.radians(angle)
    # FCD positions are the front bumper; the tracked point is the box centre.
    raw["cx"] = raw["x"].to_numpy() - 0.5 * length * np.sin(ang)
    raw["cy"] = y - 0.5 * length * np.cos(ang)

    n_frames = int(round(minutes * 60 * config.FPS))
    out = []
    ids = raw["id"].to_numpy()
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
    ends = np.r_[starts[1:], len(ids)]
    t_all = (raw["t_ms"].to_numpy() / 1000.0) - WARMUP_S
    cols = {k: raw[k].to_numpy() for k in ("cx", "cy", "angle", "speed", "lane_idx", "dir")}
    types = raw["type"].astype(str).to_numpy()
    first_t = []
    for i0, i1 in zip(starts, ends):
        t = t_all[i0:i1]
        if i1 - i0 < 2:
            continue
        f0 = max(0, math.ceil(t[0] * config.FPS - 1e-9))
        f1 = min(n_frames - 1, math.floor(t[-1] * config.FPS + 1e-9))
        if f1 <= f0:
            continue
        frames = np.arange(f0, f1 + 1)
        tf = frames / config.FPS
        cx = np.interp(tf, t, cols["cx"][i0:i1])
        cy = np.interp(tf, t, cols["cy"][i0:i1])
        angle = np.interp(tf, t, np.degrees(np.unwrap(np.radians(cols["angle"][i0:i1])))) % 360.0
        speed = np.interp(tf, t, cols["speed"][i0:i1])
        j = np.clip(np.searchsorted(t, tf, side="right") - 1, 0, i1 - i0 - 1)   # lane of the last sample
        lane = cols["lane_idx"][i0:i1][j]
        keep = (cx >= 0.0) & (cx <= SEGMENT_M)
        if keep.sum() < 2:
            continue
        out.append(pd.DataFrame({
            "frame": frames[keep], "s": cx[keep], "y": cy[keep], "angle": angle[keep], "speed": speed[keep],
            "sumo_lane": lane[keep], "direction": cols["dir"][i0], "type": types[i0]}))
        first_t.append(frames[keep][0])
    if not out:
        return pd.DataFrame(columns=["frame", "s", "y", "angle", "speed", "sumo_lane", "direction", "type", "vid"])
    # carId in order of first appearance in the image (then by SUMO order for ties)
    order = np.argsort(np.asarray(first_t), kind="stable")
    for vid, k in enumerate(order, start=1):
        out[k]["vid"] = vid
    result = pd.concat([out[k] for k in order], ignore_index=True)
    durations = np.array([m["duration"] for m in manoeuvres])
    result.attrs["lateral"] = {
        "lane_changes_retimed": len(manoeuvres),
        "lane_change_duration_s": _summary(durations),
        "aborted_lane_changes": len(aborted),
        "aborted_duration_s": _summary(np.array([a["duration"] for a in aborted])),
        "aborted_amplitude_m": _summary(np.array([a["amplitude"] for a in aborted])),
    }
    return result


def _summary(x: np.ndarray) -> dict:
    if len(x) == 0:
        return {"n": 0}
    return {"n": int(len(x)), "mean": round(float(x.mean()), 3), "sd": round(float(x.std(ddof=1)) if len(x) > 1 else 0.0, 3),
            "min": round(float(x.min()), 3), "max": round(float(x.max()), 3)}
