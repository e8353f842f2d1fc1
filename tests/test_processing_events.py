"""Lane-change events (paper Fig. 9) on hand-built lane changes with known timing."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from replication import config
from replication.processing import events, lane_reconstruction, roadframe, smoothing
from toys import EDGE_Y0, LEFT, W, event_times_by_hand, lane_change_profile, make_markings, vehicle

STEP = 0.1 + 1e-9


def _process(cars, rule="literature"):
    t = np.arange(0, 27, 1 / 30)
    opposite = vehicle(500, t, 25 * t, np.full_like(t, 1.5 * W), direction="-x")  # traffic on both sides
    tracks = pd.concat(cars + [opposite], ignore_index=True).sort_values(["recording", "car_id", "frame"])
    tracks = tracks.reset_index(drop=True)
    road = lane_reconstruction.reconstruct_lanes(make_markings(), tracks)
    steps = roadframe.to_road_frame(smoothing.smooth_and_downsample(tracks), road)
    return events.detect_lane_changes(steps, rule).set_index("car_id"), steps


def _hand_times(t0, duration, d_from, side, v_lon=25.0):
    """LCD / LCE start / LCE end by hand, from the analytic motion on a 1 ms grid."""
    t = np.arange(0, 27, 0.001)
    d = lane_change_profile(t, t0, duration, d_from, side)
    v = vehicle(99, t, 10 + v_lon * t, d)      # exact box corners (frame column unused)
    lat = {i: (v[[f"bb{i}_x", f"bb{i}_y"]].to_numpy() - [0.0, EDGE_Y0]) @ LEFT for i in range(1, 5)}
    return event_times_by_hand(t, lat, t0, duration, d_from, side, W)


@pytest.mark.parametrize("side,d_from,t0,duration", [(+1, 0.5 * W, 12.0, 5.0), (-1, 1.5 * W, 10.03, 4.5)])
def test_lane_change_timing_within_one_step(side, d_from, t0, duration):
    t = np.arange(0, 27, 1 / 30)
    car = vehicle(7, t, 10 + 25 * t, lane_change_profile(t, t0, duration, d_from, side))
    keep = vehicle(8, t, 5 + 25 * t, np.full_like(t, 2.5 * W))
    got, _ = _process([car, keep])
    lcd, lce, end = _hand_times(t0, duration, d_from, side)
    row = got.loc[7]
    assert row["kind"] == ("LCL" if side > 0 else "LCR")
    assert (row["from_lane"], row["to_lane"]) == ((0, 1) if side > 0 else (1, 0))
    assert abs(row["lcd_start_s"] - lcd) <= STEP
    assert abs(row["lce_start_s"] - lce) <= STEP
    assert abs(row["lce_end_s"] - end) <= STEP
    assert got.loc[8, "kind"] == "LK"


def test_paper_rule_uses_image_frame_velocity():
    t = np.arange(0, 27, 1 / 30)
    car = vehicle(7, t, 10 + 25 * t, lane_change_profile(t, 12.0, 5.0, 1.5 * W, -1))
    got, steps = _process([car], rule="paper")
    row = got.loc[7]
    # right change: LCD starts at the last rise of v_y (image, + right) above 0.3 m/s before the LCE
    s = steps[steps.car_id == 7]
    v = s["v_img_right"].to_numpy()
    i_lce = int(np.flatnonzero(np.isclose(s["t"], row["lce_start_s"]))[0])
    above = v[:i_lce] > 0.3
    i = i_lce - 1
    while i > 0 and above[i - 1]:
        i -= 1
    assert above[i] and row["lcd_start_s"] == pytest.approx(s["t"].iloc[i])
    # the +x road drifts 8 m downwards over 680 m: the image-frame velocity of a lane keeper is about +0.29 m/s
    keeper, steps_k = _process([vehicle(3, t, 10 + 25 * t, np.full_like(t, 1.5 * W))], rule="paper")
    assert steps_k.loc[steps_k.car_id == 3, "v_img_right"].mean() == pytest.approx(25 * 8 / 680, abs=0.01)


def test_multiple_and_censored_changes_are_not_selected_unfinished_ones_are():
    t = np.arange(0, 27, 1 / 30)
    twice = lane_change_profile(t, 5.0, 4.0, 0.5 * W, +1) + lane_change_profile(t, 15.0, 4.0, 0.0, +1)
    early = lane_change_profile(t, -1.0, 3.0, 0.5 * W, +1)       # already changing when it appears
    late = lane_change_profile(t, 24.0, 4.0, 0.5 * W, +1)        # leaves the image during its LCE
    got, _ = _process([vehicle(1, t, 10 + 25 * t, twice), vehicle(2, t, 10 + 25 * t, early),
                       vehicle(3, t, 10 + 25 * t, np.full_like(t, 0.5 * W)), vehicle(4, t, 10 + 25 * t, late)])
    assert got.loc[1, "kind"] == "multiple"
    assert got.loc[2, "kind"] == "censored"
    assert got.loc[3, "kind"] == "LK"
    assert got.loc[4, "kind"] == "LCL" and np.isnan(got.loc[4, "lce_end_s"])
    assert got.loc[4, "lcd_start_s"] < got.loc[4, "lce_start_s"] < 27


def test_lcd_starts_at_last_crossing_before_lce():
    cond = np.array([0, 1, 1, 0, 0, 1, 1, 1, 1, 0], bool)
    assert events._last_rising_run_start(cond, 8) == 5
    assert events._last_rising_run_start(cond, 4) == 1
    assert events._last_rising_run_start(np.zeros(5, bool), 4) == 4


def _candidates(n_keepers):
    rows = [{"recording": "r", "car_id": i, "direction": "+x", "kind": "LK", "from_lane": 1, "to_lane": 1}
            for i in range(n_keepers)]
    rows += [{"recording": "r", "car_id": 1000, "direction": "+x", "kind": "LCR", "from_lane": 1,
              "to_lane": 0, "lcd_start_s": 1.0, "lce_start_s": 2.0, "lce_end_s": 4.5}]
    out = pd.DataFrame(rows)
    for c in ("lcd_start_s", "lce_start_s", "lce_end_s"):
        out[c] = out[c].astype(float)
    return out


def test_selection_keeps_all_changers_and_draws_keepers_by_seed():
    cand = _candidates(50)
    a, b = events.select_vehicles(cand, 10), events.select_vehicles(cand, 10)
    assert list(a.columns) == list(events.EVENT_COLUMNS)
    assert a.equals(b)
    assert (a["intention"] == "LK").sum() == 10 and (a["intention"] == "LCR").sum() == 1
    lcr = a[a["intention"] == "LCR"].iloc[0]
    assert (lcr["from_lane"], lcr["to_lane"]) == (2, 1)          # 1-based from the right edge
    assert a.loc[a["intention"] == "LK", "lce_start_s"].isna().all()
    assert len(events.select_vehicles(_candidates(5), 400)) == 6   # fewer keepers than asked: all


def test_selection_depends_on_seed(monkeypatch):
    cand = _candidates(50)
    first = events.select_vehicles(cand, 10)
    monkeypatch.setattr(config, "SEED", config.SEED + 1)
    second = events.select_vehicles(cand, 10)
    assert set(first["carId"]) != set(second["carId"])


# --- the surrogate's lane-change shape, lateral wander and aborted attempts ---------------
def _surrogate_change(t, t0, duration, d_from, side):
    """The surrogate's lane-change profile (gradual onset, steady crossing, gradual end)."""
    from replication.data import surrogate
    return d_from + side * W * surrogate.lateral_profile((t - t0) / duration)


def _hand_times_profile(t0, duration, d_from, side, v_lon=25.0):
    from replication.data import surrogate
    t = np.arange(0, 27, 0.001)
    d = _surrogate_change(t, t0, duration, d_from, side)
    v = vehicle(99, t, 10 + v_lon * t, d)
    lat = {i: (v[[f"bb{i}_x", f"bb{i}_y"]].to_numpy() - [0.0, EDGE_Y0]) @ LEFT for i in range(1, 5)}
    boundary = (int(d_from // W) + (1 if side > 0 else 0)) * W
    beyond = {i: side * (lat[i] - boundary) >= 0 for i in lat}
    vlat = W / duration * surrogate.lateral_speed_share((t - t0) / duration)
    return t[np.argmax(vlat > 0.1)], t[np.argmax(beyond[1] | beyond[4])], t[np.argmax(beyond[2] & beyond[3])]


@pytest.mark.parametrize("side,d_from,t0,duration", [(+1, 0.5 * W, 9.0, 8.0), (-1, 2.5 * W, 11.0, 5.5),
                                                     (+1, 1.5 * W, 12.0, 11.0)])
def test_gradual_onset_changes_are_timed_like_the_hand_computation(side, d_from, t0, duration):
    t = np.arange(0, 27, 1 / 30)
    car = vehicle(7, t, 10 + 25 * t, _surrogate_change(t, t0, duration, d_from, side))
    got, _ = _process([car])
    lcd, lce, end = _hand_times_profile(t0, duration, d_from, side)
    row = got.loc[7]
    assert row["kind"] == ("LCL" if side > 0 else "LCR") and not row["aborted"]
    assert abs(row["lcd_start_s"] - lcd) <= 2 * STEP      # the 15-frame average delays the slow onset a little
    assert abs(row["lce_start_s"] - lce) <= STEP
    assert abs(row["lce_end_s"] - end) <= STEP


def test_wander_does_not_change_labels_and_aborted_attempts_stay_lane_keepers():
    gen = np.random.default_rng(11)
    t = np.arange(0, 27, 1 / 30)
    # smooth in-lane wander (sd ~0.2 m, period ~25 s) on every car
    def wander(seed_phase):
        return 0.2 * np.sqrt(2) * np.sin(2 * np.pi * t / 25.0 + seed_phase)
    keep = vehicle(1, t, 10 + 25 * t, 1.5 * W + wander(gen.uniform(0, 6)))
    attempt = 1.1 * (1 - np.cos(2 * np.pi * np.clip((t - 8) / 6.0, 0, 1))) / 2   # towards the left line and back
    aborted = vehicle(2, t, 30 + 25 * t, 0.5 * W + attempt + wander(gen.uniform(0, 6)))
    right = vehicle(3, t, 50 + 24 * t, 2.5 * W - attempt)                       # towards the right line
    change = vehicle(4, t, 70 + 25 * t, _surrogate_change(t, 10.0, 7.0, 0.5 * W, +1) + wander(1.0))
    got, _ = _process([keep, aborted, right, change])
    assert got.loc[1, "kind"] == "LK" and not got.loc[1, "aborted"]
    assert got.loc[2, "kind"] == "LK" and got.loc[2, "aborted"]
    assert got.loc[3, "kind"] == "LK" and got.loc[3, "aborted"]
    assert got.loc[4, "kind"] == "LCL" and not got.loc[4, "aborted"]
    ev = events.select_vehicles(got.reset_index(), 10)
    assert set(ev.loc[ev["intention"] == "LK", "carId"]) >= {2, 3}      # aborted attempts are drawn as LK
    assert events.aborted_attempt(np.full(20, 1.5 * W), np.ones(20, int), W) == (False, 0)
    up = 0.5 * W + np.r_[np.zeros(5), np.linspace(0, 1.0, 5), np.linspace(1.0, 0, 5), np.zeros(5)]
    assert events.aborted_attempt(up, np.zeros(20, int), W) == (True, 1)
    assert events.aborted_attempt(up[:10], np.zeros(10, int), W) == (False, 0)   # no return: not aborted
