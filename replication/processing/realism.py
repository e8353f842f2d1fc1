"""Realism statistics of the processed data: the distributions that make prediction hard, beside real data.

The data report's "Realism" section (:mod:`.data_report`): the lane keepers'
lateral position and velocity per 50 m of the segment, lane-change durations,
longitudinal speeds, gaps and accelerations, the error of constant velocity
over 3 s, and conflicts with the adjacent lanes, each beside the published
real-freeway figure it is compared with (:data:`REFERENCES`; sources:
docs/surrogate.md).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

ABORT_NOTE = ("labelled LK: the paper's classes are lane changes of the vehicle (its centre changes lane); "
              "an attempt that returns is no lane change, so these vehicles stay in the lane-keeper pool")
BIN_M = 50.0            # longitudinal bins of the lane-keeper lateral-velocity table
VLAT_THRESHOLD = 0.1    # m/s, the literature LCD threshold (paper refs 48, 49)
WINDOW_STEPS = 60       # 6 s at 10 Hz
HORIZON_STEPS = 30      # 3 s at 10 Hz
ORIGIN_STRIDE = 5       # constant-velocity origins every 0.5 s

# Published real-data figures shown beside the surrogate's (docs/surrogate.md cites them).
REFERENCES = {
    "lc_duration": "NGSIM (Toledo & Zohar 2007, from a secondary summary): mean 4.6 s, sd 2.3 s, range about 1-13 s; "
                   "VTTI/NHTSA naturalistic study of 16 commuters (7,192 single changes): mean 6.28 s, sd 2.0 s; "
                   "UMTRI IVBSS field test (6,113 changes of 2-10 s): 5.6 s left, 6.1 s right",
    "headway_median": "p5 / p15 n/r; median 1.74 s on 4-5 lane urban freeways in Los Angeles County, traffic video, "
                      "headways below 5 s only (King, Gold, Phillips & Krauss 2022)",
    "headway_below_2s": "below 1 s n/r; below 2 s: 58.3 % of the headways below 5 s, same urban freeways "
                        "(King, Gold, Phillips & Krauss 2022)",
}


STEADY_SPAN_M = 0.75     # m: the aborted-attempt excursion (events.aborted_attempt) and more
STEADY_MIN_SPEED = 20.0  # m/s
STEADY_TRIM_S = 1.5      # s: well beyond half the 15-frame (0.5 s) moving average


def _lk_mask(steps: pd.DataFrame, candidates: pd.DataFrame, kinds=("LK",)) -> np.ndarray:
    keys = candidates.loc[candidates["kind"].isin(kinds), ["recording", "car_id"]]
    chosen = pd.MultiIndex.from_frame(keys)
    return pd.MultiIndex.from_frame(steps[["recording", "car_id"]]).isin(chosen)


def _pct(x, qs=(5, 15, 50, 85, 95)) -> dict:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if not len(x):
        return {}
    return {str(q): float(np.percentile(x, q)) for q in qs}


def lane_keeper_lateral(steps: pd.DataFrame, lk: np.ndarray) -> dict:
    """In-lane offset and lateral velocity of lane keepers; the per-50 m |v_lat| > 0.1 m/s table."""
    g = steps[lk]
    w = g["lane_width"].to_numpy(float)
    offset = g["d"].to_numpy(float) - (g["lane"].to_numpy(float) + 0.5) * w
    car = pd.factorize(pd.MultiIndex.from_frame(g[["recording", "car_id"]]))[0]
    per_car = pd.DataFrame({"car": car, "o": offset}).groupby("car")["o"]
    within = per_car.std(ddof=1).dropna()
    vlat = g["v_lat"].to_numpy(float)
    s = g["s"].to_numpy(float)
    fast = np.abs(vlat) > VLAT_THRESHOLD
    steady = _steady_steps(g, offset, car)
    bins = np.floor(np.clip(s, 0, None) / BIN_M).astype(int)
    table = []
    for b in range(int(bins.max()) + 1 if len(bins) else 0):
        m = bins == b
        if m.sum() == 0:
            continue
        ms = m & steady
        table.append({"from_m": b * BIN_M, "to_m": (b + 1) * BIN_M, "steps": int(m.sum()),
                      "share_fast": float(fast[m].mean()), "steady_steps": int(ms.sum()),
                      "steady_share_fast": float(fast[ms].mean()) if ms.any() else None})
    shares = np.array([r["share_fast"] for r in table if r["steps"] >= 200])
    steady_shares = np.array([r["steady_share_fast"] for r in table if r["steady_steps"] >= 200])
    return {
        "vehicles": int(car.max() + 1) if len(car) else 0,
        "offset_sd_m": float(np.std(offset, ddof=1)) if len(offset) > 1 else None,
        "offset_within_vehicle_sd_m": float(within.mean()) if len(within) else None,
        "offset_abs_p95_m": float(np.percentile(np.abs(offset), 95)) if len(offset) else None,
        "vlat_sd_ms": float(np.std(vlat, ddof=1)) if len(vlat) > 1 else None,
        "share_vlat_above_0_1": float(fast.mean()) if len(fast) else None,
        "by_position": table,
        "by_position_max_over_median": float(shares.max() / max(np.median(shares), 1e-9)) if len(shares) else None,
        "steady_max_over_median": (float(steady_shares.max() / max(np.median(steady_shares), 1e-9))
                                   if len(steady_shares) else None),
    }


def _steady_steps(g: pd.DataFrame, offset: np.ndarray, car: np.ndarray) -> np.ndarray:
    """Lane keepers' steps away from the three things that raise lateral speed near the image
    edges: vehicles whose in-lane offset spans more than ``STEADY_SPAN_M`` (a lane change that
    starts or ends outside the image), speeds below ``STEADY_MIN_SPEED`` (the queue of the
    downstream bottleneck) and the first and last ``STEADY_TRIM_S`` of a track (the moving
    average's ends)."""
    t = g["t"].to_numpy(float)
    by_car = pd.DataFrame({"o": offset, "t": t}).groupby(car)
    low, high = by_car.transform("min"), by_car.transform("max")
    span = (high["o"] - low["o"]).to_numpy()
    since, until = t - low["t"].to_numpy(), high["t"].to_numpy() - t
    return ((span <= STEADY_SPAN_M) & (g["v_lon"].to_numpy(float) >= STEADY_MIN_SPEED)
            & (since >= STEADY_TRIM_S) & (until >= STEADY_TRIM_S))


def lane_change_durations(steps: pd.DataFrame, candidates: pd.DataFrame) -> dict:
    """Whole lateral manoeuvre: LCD start (|v_lat| > 0.1 m/s towards the target) to the first step
    after the LCE end at which the lateral velocity towards the target falls back below 0.1 m/s."""
    lc = candidates[candidates["kind"].isin(["LCL", "LCR"]) & candidates["lce_end_s"].notna()]
    if lc.empty:
        return {"n": 0}
    groups = steps.groupby(["recording", "car_id"], sort=False).indices
    t_all, v_all = steps["t"].to_numpy(float), steps["v_lat"].to_numpy(float)
    out = []
    for row in lc.itertuples(index=False):
        idx = groups.get((row.recording, row.car_id))
        if idx is None:
            continue
        t, v = t_all[idx], v_all[idx]
        side = 1.0 if row.kind == "LCL" else -1.0
        after = np.flatnonzero((t >= row.lce_end_s) & (side * v < VLAT_THRESHOLD))
        if len(after):
            out.append(t[after[0]] - row.lcd_start_s)
    x = np.asarray(out)
    if not len(x):
        return {"n": 0}
    return {"n": int(len(x)), "mean": float(x.mean()), "sd": float(x.std(ddof=1)) if len(x) > 1 else 0.0,
            "min": float(x.min()), "max": float(x.max()), "percentiles": _pct(x)}


def _same_lane_pairs(steps: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """(follower, leader) row positions of consecutive vehicles on one lane at one frame."""
    rec = pd.factorize(steps["recording"])[0]
    dirc = pd.factorize(steps["direction"])[0]
    order = np.lexsort((steps["s"].to_numpy(float), steps["lane"].to_numpy(), dirc,
                        steps["frame"].to_numpy(), rec))
    key = np.stack([rec[order], steps["frame"].to_numpy()[order], dirc[order],
                    steps["lane"].to_numpy()[order]], axis=1)
    same = (key[1:] == key[:-1]).all(axis=1)
    return order[:-1][same], order[1:][same]


def longitudinal(steps: pd.DataFrame) -> dict:
    """Acceleration, speed variation in 6 s windows, time headways and own-lane conflicts."""
    from replication.processing import features as ft

    a = steps["a_lon"].to_numpy(float)
    v = steps["v_lon"].to_numpy(float)
    car = pd.factorize(pd.MultiIndex.from_frame(steps[["recording", "car_id"]]))[0]
    pos = np.arange(len(steps)) - np.r_[0, np.flatnonzero(np.diff(car)) + 1].repeat(
        np.diff(np.r_[0, np.flatnonzero(np.diff(car)) + 1, len(car)]))
    win = pd.DataFrame({"car": car, "w": pos // WINDOW_STEPS, "v": v})
    sizes = win.groupby(["car", "w"])["v"].transform("size")
    sd6 = win[sizes == WINDOW_STEPS].groupby(["car", "w"])["v"].std(ddof=1)
    f, lead = _same_lane_pairs(steps)
    s, length = steps["s"].to_numpy(float), steps["length"].to_numpy(float)
    gap = s[lead] - s[f] - 0.5 * (length[lead] + length[f])
    dv = v[f] - v[lead]
    da = a[f] - a[lead]
    vf = np.maximum(v[f], 0.1)
    headway = (s[lead] - s[f]) / vf
    near = gap < 150.0
    ttc = ft.time_to_collision(gap, dv)
    mttc = ft.modified_time_to_collision(gap, dv, da)
    drac = ft.deceleration_rate_to_avoid_crash(gap, dv)
    follower_steps = len(steps)
    return {
        "a_lon_sd": float(np.std(a, ddof=1)),
        "a_lon_percentiles": _pct(a, (1, 5, 50, 95, 99)),
        "speed_sd_6s_mean": float(sd6.mean()) if len(sd6) else None,
        "speed_sd_6s_percentiles": _pct(sd6.to_numpy(), (50, 90, 99)),
        "headway_percentiles_s": _pct(headway[near], (5, 15, 50, 85)),
        "headway_share_below_1s": float((headway[near] < 1.0).mean()) if near.any() else None,
        "headway_share_below_2s": float((headway[near] < 2.0).mean()) if near.any() else None,
        "headway_below_3s_mean_sd": [float(headway[headway < 3.0].mean()), float(headway[headway < 3.0].std(ddof=1))]
        if (headway < 3.0).sum() > 1 else None,
        "own_lane_ttc_share": float((ttc < ft.TTC_THRESHOLD_S).sum() / follower_steps),
        "own_lane_mttc_share": float((mttc < ft.MTTC_THRESHOLD_S).sum() / follower_steps),
        "own_lane_drac_share": float((drac > ft.DRAC_THRESHOLD).sum() / follower_steps),
        "own_lane_conflict_share": float(ft.conflict_indicator(gap, dv, da).sum() / follower_steps),
        "own_lane_conflict_vehicles": int(len(np.unique(car[f][ft.conflict_indicator(gap, dv, da) > 0]))),
    }


def constant_velocity(steps: pd.DataFrame, lane_changers: np.ndarray) -> dict:
    """RMSE of constant-velocity prediction 3 s ahead (origins every 0.5 s), longitudinal and lateral."""
    car = pd.factorize(pd.MultiIndex.from_frame(steps[["recording", "car_id"]]))[0]
    n = len(steps)
    j = np.arange(n - HORIZON_STEPS)
    ok = car[j] == car[j + HORIZON_STEPS]
    start = np.r_[0, np.flatnonzero(np.diff(car)) + 1]
    pos = np.arange(n) - np.repeat(start, np.diff(np.r_[start, n]))
    ok &= pos[j] % ORIGIN_STRIDE == 0
    j = j[ok]
    h = HORIZON_STEPS / 10.0
    out = {}
    for name, m in (("all", np.ones(len(j), bool)), ("lane_changers", lane_changers[j])):
        jj = j[m]
        if not len(jj):
            continue
        e_lon = steps["s"].to_numpy()[jj + HORIZON_STEPS] - (steps["s"].to_numpy()[jj] + h * steps["v_lon"].to_numpy()[jj])
        e_lat = steps["lat"].to_numpy()[jj + HORIZON_STEPS] - (steps["lat"].to_numpy()[jj] + h * steps["v_lat"].to_numpy()[jj])
        out[name] = {"origins": int(len(jj)), "rmse_lon_m": float(np.sqrt(np.mean(e_lon ** 2))),
                     "rmse_lat_m": float(np.sqrt(np.mean(e_lat ** 2))),
                     "rmse_m": float(np.sqrt(np.mean(e_lon ** 2 + e_lat ** 2)))}
    return out


def adjacent_conflicts(chain) -> dict:
    """Share of the selected vehicles' steps with the eq. 18 indicator on, per neighbour slot."""
    if chain is None or getattr(chain, "features", None) is None:
        return {}
    names = list(chain.feature_names)
    out = {}
    for slot in ("own_front", "own_rear", "left_front", "left_rear", "right_front", "right_rear"):
        col = f"conflict_{slot}"
        if col in names:
            out[slot] = float(np.mean(chain.features[:, names.index(col)] > 0))
    return out


def realism_stats(chain) -> dict:
    """All realism figures of one processed chain (``pipeline.ChainResult``)."""
    steps, cand = chain.steps, chain.candidates
    lk = _lk_mask(steps, cand)
    lc = _lk_mask(steps, cand, ("LCL", "LCR"))
    n_lc = int(cand["kind"].isin(["LCL", "LCR"]).sum())
    aborted = cand["aborted"].fillna(False).astype(bool) if "aborted" in cand else pd.Series(False, index=cand.index)
    drawn = chain.events[chain.events["intention"] == "LK"]
    drawn_keys = set(zip(drawn["recording"].astype(str), drawn["carId"].astype(int)))
    ab = cand[aborted]
    in_drawn = sum((str(r), int(c)) in drawn_keys for r, c in zip(ab["recording"], ab["car_id"]))
    return {
        "lane_keepers": lane_keeper_lateral(steps, lk),
        "lane_change_duration_s": lane_change_durations(steps, cand),
        "aborted": {"n": int(aborted.sum()), "share_of_attempts": float(aborted.sum() / max(aborted.sum() + n_lc, 1)),
                    "among_drawn_lane_keepers": int(in_drawn), "treatment": ABORT_NOTE},
        "longitudinal": longitudinal(steps),
        "adjacent_conflicts": adjacent_conflicts(chain),
        "constant_velocity_3s": constant_velocity(steps, lc),
    }


def _f(x, digits=2, pct=False) -> str:
    if x is None:
        return "n/a"
    return f"{100 * x:.{digits}f} %" if pct else f"{x:.{digits}f}"


def format_realism(r: dict) -> list[str]:
    """Markdown of the realism section: the surrogate's (or real data's) figure beside published ones."""
    lk, lcd, ab, lo, cv = (r["lane_keepers"], r["lane_change_duration_s"], r["aborted"], r["longitudinal"],
                          r["constant_velocity_3s"])
    adj = r.get("adjacent_conflicts") or {}
    hw = lo.get("headway_percentiles_s") or {}
    cva, cvl = cv.get("all", {}), cv.get("lane_changers", {})
    lines = ["### Realism", "",
             "Figures of this data (10 Hz, after the paper's smoothing) beside published real-freeway figures "
             "(sources: docs/surrogate.md). \"n/r\": no published figure was found for it.", "",
             "| quantity | this data | real data (source) |", "|---|---|---|",
             f"| lane keepers: in-lane lateral offset sd, pooled / within vehicle (m) | {_f(lk['offset_sd_m'])} / "
             f"{_f(lk['offset_within_vehicle_sd_m'])} | n/r for drone data; on-road SDLP tests measure the "
             "within-drive sd (Verster & Roth 2011) |",
             f"| lane keepers: lateral velocity sd (m/s) | {_f(lk['vlat_sd_ms'], 3)} | n/r |",
             f"| lane keepers: share of steps with abs(v_lat) > 0.1 m/s | {_f(lk['share_vlat_above_0_1'], 1, True)} | "
             "n/r (0.1 m/s is the literature LCD onset, paper refs 48, 49) |",
             "| lane-change duration, LCD start to end of lateral motion: mean / sd / min-max (s), n | "
             + (f"{_f(lcd['mean'])} / {_f(lcd['sd'])} / {_f(lcd['min'], 1)}-{_f(lcd['max'], 1)}, {lcd['n']}"
                if lcd.get("n") else "n/a") + " | " + REFERENCES["lc_duration"] + " |",
             f"| aborted lane changes: n, share of attempts | {ab['n']}, {_f(ab['share_of_attempts'], 1, True)} | "
             "n/r as a share; the VTTI/NHTSA study's 8,667 lane changes include unsuccessful ones |",
             f"| longitudinal acceleration sd (m/s^2) | {_f(lo['a_lon_sd'])} | n/r |",
             f"| speed sd within a 6 s window: mean / p90 (m/s) | {_f(lo['speed_sd_6s_mean'])} / "
             f"{_f((lo.get('speed_sd_6s_percentiles') or {}).get('90'))} | n/r |",
             f"| time headway (same lane, gap < 150 m) p5 / p15 / p50 (s) | {_f(hw.get('5'))} / {_f(hw.get('15'))} / "
             f"{_f(hw.get('50'))} | " + REFERENCES["headway_median"] + " |",
             "| time headway of pairs within 3 s (followers, roughly): mean / sd (s) | "
             + (f"{_f(lo['headway_below_3s_mean_sd'][0])} / {_f(lo['headway_below_3s_mean_sd'][1])}"
                if lo.get("headway_below_3s_mean_sd") else "n/a")
             + " | followers on an urban freeway, 42,000 headways at 900-2,000 veh/h/lane: mean 1.32 s, sd 0.52 s "
               "(semi-Poisson model) |",
             f"| time headway below 1 s / 2 s | {_f(lo['headway_share_below_1s'], 1, True)} / "
             f"{_f(lo['headway_share_below_2s'], 1, True)} | " + REFERENCES["headway_below_2s"] + " |",
             f"| own-lane conflicts (eq. 18, any vehicle as follower): share of steps; TTC / MTTC / DRAC | "
             f"{_f(lo['own_lane_conflict_share'], 2, True)}; {_f(lo['own_lane_ttc_share'], 2, True)} / "
             f"{_f(lo['own_lane_mttc_share'], 2, True)} / {_f(lo['own_lane_drac_share'], 2, True)} "
             f"({lo['own_lane_conflict_vehicles']} vehicles) | n/r |",
             "| conflict indicator of the selected vehicles' steps, by slot | "
             + ", ".join(f"{k} {_f(v, 1, True)}" for k, v in adj.items()) + " | n/r |",
             f"| constant velocity 3 s ahead, RMSE lon / lat (m), all vehicles | {_f(cva.get('rmse_lon_m'))} / "
             f"{_f(cva.get('rmse_lat_m'))} | NGSIM: Mercat et al. 2019 (arXiv 1908.11472) give reproducible "
             "constant-velocity RMSEs; their values could not be retrieved here |",
             f"| the same, lane changers only | {_f(cvl.get('rmse_lon_m'))} / {_f(cvl.get('rmse_lat_m'))} | |",
             "",
             f"Aborted lane changes: {ab['n']} detected ({ab['among_drawn_lane_keepers']} among the drawn lane keepers); "
             f"{ab['treatment']}.",
             "",
             "Lane keepers: share of 10 Hz steps with abs(v_lat) > 0.1 m/s by longitudinal position "
             "(a fixed-position artefact of the lane lines would show as a peak). *Steady*: the same without "
             f"vehicles whose in-lane offset spans more than {STEADY_SPAN_M} m (a lane change begun or ended "
             f"outside the image), steps below {STEADY_MIN_SPEED:.0f} m/s (the downstream queue) and the first "
             f"and last {STEADY_TRIM_S} s of each track (the moving average's ends):", "",
             "| s (m) | steps | share | steady steps | steady share |", "|---|---|---|---|---|"]
    for row in lk["by_position"]:
        lines.append(f"| {row['from_m']:.0f}-{row['to_m']:.0f} | {row['steps']} | {_f(row['share_fast'], 1, True)} "
                     f"| {row.get('steady_steps', 0)} | {_f(row.get('steady_share_fast'), 1, True)} |")
    lines.append("")
    lines.append(f"Largest bin share over the median bin share (bins with >= 200 steps): "
                 f"{_f(lk['by_position_max_over_median'])} (steady: {_f(lk.get('steady_max_over_median'))}).")
    return lines
