"""SUMO FreewayB surrogate: schema, geometry, determinism, a small simulation; raw realism stats."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from replication import cli, config
from replication.data import raw_report, surrogate
from replication.data.citysim import find_trajectory_files, read_trajectories
from replication.data.lane_markings import read_lane_markings
from replication.errors import InputError


# --- pure parts (no SUMO) -----------------------------------------------------
def test_schema_is_citysim():
    cols = surrogate.CITYSIM_COLUMNS
    assert len(cols) == 48 and len(set(cols)) == 48
    assert cols[:4] == ("frameNum", "carId", "carCenterX", "carCenterY")
    assert cols[16:18] == ("carCenterXft", "carCenterYft")
    assert cols[30:32] == ("carCenterLat", "carCenterLon")
    assert "boundingBox4Lon" in cols and cols[-4:] == ("speed", "heading", "course", "laneId")


def test_fixed_point_writer_matches_rounding(tmp_path):
    rng = np.random.default_rng(1)
    vals = np.r_[rng.normal(0, 3000, 5000), 0.0, -0.0004, 1e-9, -12.5, 999.9995, 123456789.123]
    ints = rng.integers(-10**6, 10**6, len(vals))
    path = tmp_path / "x.csv"
    surrogate.write_citysim_csv(path, {"frameNum": ints, "carCenterX": vals, "carCenterLat": vals / 100})
    back = pd.read_csv(path)
    assert list(back.columns) == ["frameNum", "carCenterX", "carCenterLat"]
    np.testing.assert_array_equal(back["frameNum"], ints)
    np.testing.assert_allclose(back["carCenterX"], vals, atol=5.0001e-4, rtol=0)
    np.testing.assert_allclose(back["carCenterLat"], vals / 100, atol=5.0001e-9, rtol=0)
    text = path.read_text().splitlines()
    assert text[1].split(",")[1] == f"{vals[0]:.3f}"
    assert all(len(line.split(",")) == 3 for line in text)


def test_camera_lays_the_road_on_the_real_freeway_b_lines():
    from replication.data import freeway_b
    geo = freeway_b.summary()
    assert geo["centre_line_m"] == pytest.approx(surrogate.SEGMENT_M, abs=0.01)   # the scale's definition
    # the measured road: lanes narrower than the nominal 3.75 m, a median narrower than a lane
    assert 3.3 < surrogate.LANE_W["wb"] < 3.7 and 3.3 < surrogate.LANE_W["eb"] < 3.7
    assert 2.5 < surrogate.MEDIAN_M < min(surrogate.LANE_W.values())
    # the bend of the real outlines: the centre falls ~31 px over the first 1500 px, ~19 px after
    assert 25 < geo["centre_rise_px"]["first_1500_px"] < 40 and 12 < geo["centre_rise_px"]["remaining"] < 26
    # the paper (Fig. 6c): "the lane line exhibits an approximate lateral deviation of 8m"
    _, Y = surrogate.road_to_image(np.array([0.0, surrogate.SEGMENT_M]), np.zeros(2))
    assert 5.0 < Y[1] - Y[0] < 10.0
    # the real picks lie on the surrogate's lines up to the hand-picking error
    m = surrogate.lane_markings()
    for line_id, y in surrogate.line_offsets().items():
        p = m[m["lineId"] == line_id]
        _, lat = freeway_b.image_to_road(p["x_ft"].to_numpy() * config.FT_TO_M, p["y_ft"].to_numpy() * config.FT_TO_M)
        # (hand-drawn: one eastbound lane is drawn 3.9 m wide, its neighbours 3.45 m)
        assert np.sqrt(np.mean((lat - y) ** 2)) < 0.45 and np.abs(lat - y).max() < 0.8, line_id
    # round trip of the camera
    s = np.linspace(-20, 700, 37)
    X, Y = surrogate.road_to_image(s, np.full(37, 4.2))
    s2, y2 = freeway_b.image_to_road(X, Y)
    np.testing.assert_allclose(s2, s, atol=1e-3)
    np.testing.assert_allclose(y2, 4.2, atol=1e-3)
    X, Y = surrogate.road_to_image(np.array([surrogate.SEGMENT_M / 2]), np.array([0.0]))
    lat, lon = surrogate.image_to_latlon(np.array([surrogate.image_size_m()[0] / 2]),
                                         np.array([surrogate.image_size_m()[1] / 2]))
    assert (lat[0], lon[0]) == pytest.approx(surrogate.REFERENCE_LATLON)
    # 1 km east is ~0.0102 deg of longitude at 28.4 N
    _, lon2 = surrogate.image_to_latlon(np.array([surrogate.image_size_m()[0] / 2 + 1000.0]),
                                        np.array([surrogate.image_size_m()[1] / 2]))
    assert lon2[0] - lon[0] == pytest.approx(1000 / (6371008.8 * math.cos(math.radians(28.4419))) * 180 / math.pi)


def test_lane_markings_are_the_real_freeway_b_picks(tmp_path):
    from replication.data.freeway_b import LANE_FILE
    from replication.data.lane_outlines import convert_lanes
    a = surrogate.lane_markings()
    pd.testing.assert_frame_equal(a, surrogate.lane_markings())
    assert a["lineId"].nunique() == 8
    out = convert_lanes(LANE_FILE, tmp_path / "m.csv", allow_pickle=True, px_per_ft=surrogate.PX_PER_FT)
    np.testing.assert_allclose(a[["x_ft", "y_ft"]].to_numpy(), out[["x_ft", "y_ft"]].to_numpy(), atol=2e-3)
    assert (a["lineId"].to_numpy() == out["lineId"].to_numpy()).all()


def test_lateral_profile_has_gradual_onset_and_steady_crossing():
    u = np.linspace(0, 1, 2001)
    f = surrogate.lateral_profile(u)
    assert f[0] == 0.0 and f[-1] == pytest.approx(1.0) and np.all(np.diff(f) >= -1e-12)
    v = surrogate.lateral_speed_share(u)
    np.testing.assert_allclose(np.gradient(f, u)[5:-5], v[5:-5], atol=2e-3)   # v is f's derivative
    r = surrogate.LC_RAMP
    assert v[0] == 0.0 and v[-1] == pytest.approx(0.0, abs=1e-12)            # no jump at onset or end
    assert np.abs(np.diff(v)).max() < 0.01                                    # continuous
    plateau = (u > r) & (u < 1 - r)
    np.testing.assert_allclose(v[plateau], 1 / (1 - r))
    np.testing.assert_allclose(surrogate.lateral_profile(u, ramp=0.0), u)     # SUMO's constant speed


def test_lane_changes_are_retimed_around_the_centre_with_the_drivers_pace():
    dt = 0.033
    t = np.arange(0, 30, dt)
    ramp = np.clip((t - 12) / 5.5, 0, 1) * 3.75           # SUMO: constant lateral speed for 5.5 s
    cut = np.clip((t + 1) / 5.5, 0, 1) * 3.75             # under way when the data starts
    vid = np.r_[np.zeros(len(t), int), np.ones(len(t), int), np.full(len(t), 2), np.full(len(t), 3)]
    tt = np.r_[t, t, t, t]
    y = np.r_[ramp, np.full(len(t), 1.5), cut, -ramp]
    factor = np.array([1.0, 1.0, 1.0, 1.6])
    y2, done = surrogate.shape_lane_changes(vid, tt, y, factor)
    n = len(t)
    np.testing.assert_array_equal(y2[n:3 * n], y[n:3 * n])     # keeper and cut manoeuvre untouched
    assert [m["vid"] for m in done] == [0, 3]
    for k, (m, f) in enumerate(zip(done, (1.0, 1.6))):
        T = surrogate.LC_DURATION_SCALE * 5.5 * f
        assert m["duration"] == pytest.approx(T, rel=0.02) and m["t_centre"] == pytest.approx(14.75, abs=dt)
        T = m["duration"]
        yk = y2[(0 if k == 0 else 3) * n:(1 if k == 0 else 4) * n] * (1 if k == 0 else -1)
        moving = np.abs(np.diff(yk)) > 1e-9
        span = t[1:][moving].max() - t[:-1][moving].min()
        assert span == pytest.approx(T, abs=2 * dt)
        assert np.interp(14.75, t, yk) == pytest.approx(3.75 / 2, abs=0.02)   # half-way at SUMO's centre
        assert yk[0] == 0.0 and yk[-1] == pytest.approx(3.75)
        v = np.diff(yk) / dt
        assert v[:5].max() < 0.05 and v.max() == pytest.approx(3.75 / T / (1 - surrogate.LC_RAMP), rel=0.02)
        first = np.flatnonzero(moving)[0]
        assert v[first:first + 3].max() < 0.01                 # the onset builds up gradually


def test_wander_matches_its_target_statistics():
    gen = np.random.default_rng(5)
    n = np.full(200, 3000)                               # 200 drivers, 99 s each at SUMO's step
    x = surrogate.lateral_wander(n, surrogate.STEP_S, np.ones(200), gen).reshape(200, 3000)
    within = x.std(axis=1)
    bias = x.mean(axis=1)
    v = np.diff(x, axis=1) / surrogate.STEP_S
    # stationary from the start, spread as designed, the same for every driver up to sampling
    assert abs(x[:, :300].std() - x[:, -300:].std()) < 0.05
    assert np.median(within) == pytest.approx(surrogate.WANDER_SD_M, rel=0.25)
    assert bias.std() == pytest.approx(np.hypot(surrogate.LATERAL_BIAS_SD_M, 0.07), rel=0.35)
    assert v.std() == pytest.approx(surrogate.WANDER_VEL_SD, rel=0.2)
    assert np.percentile(np.abs(x), 99.9) < min(surrogate.LANE_W.values()) / 2 - 0.8     # a car's centre stays far inside


def test_aborted_attempts_go_towards_a_lane_line_and_back():
    dt = 0.1
    t = np.arange(0, 40, dt)
    n_veh = 3000
    vid = np.repeat(np.arange(n_veh), len(t))
    tt = np.tile(t, n_veh)
    lane = np.repeat(np.arange(n_veh) % 3, len(t))
    direction = np.repeat(np.arange(n_veh) % 2, len(t))
    add, done = surrogate.aborted_changes(vid, tt, lane, direction, changers={0}, n_changes=1000,
                                          duration0=np.full(n_veh, 5.5), factor=np.ones(n_veh),
                                          gen=np.random.default_rng(3))
    expected = surrogate.ABORT_SHARE * 1000              # 50 aborted attempts per 1000 completed changes
    assert 0.65 * expected < len(done) < 1.35 * expected
    assert 0 not in {d["vid"] for d in done}              # a lane changer never aborts as well
    lo, hi = surrogate.ABORT_AMPLITUDE_M
    for d in done:
        x = add[vid == d["vid"]]
        k = d["vid"]
        sign = (1 if d["side"] == "left" else -1) * (1 if k % 2 == 1 else -1)
        assert lo <= np.abs(x).max() <= hi and np.all(sign * x >= -1e-12)
        assert x[0] == 0.0 and x[-1] == 0.0                  # starts and ends in the lane centre
        assert not (k % 3 == 0 and d["side"] == "right") and not (k % 3 == 2 and d["side"] == "left")
    others = np.setdiff1d(np.arange(n_veh), [d["vid"] for d in done])
    assert np.all(add[np.isin(vid, others)] == 0.0)


def test_lane_id_convention():
    assert list(surrogate.lane_id(np.array([0, 0, 0, 1, 1, 1]), np.array([0, 1, 2, 2, 1, 0]))) == [1, 2, 3, 4, 5, 6]


def test_minutes_must_be_positive(tmp_path):
    with pytest.raises(InputError, match="positive"):
        surrogate.simulate(tmp_path, minutes=0)


# --- a small SUMO run -----------------------------------------------------------
@pytest.fixture(scope="module")
def sim2(tmp_path_factory):
    root = tmp_path_factory.mktemp("sim")
    dirs = []
    for name in ("a", "b"):
        rc = cli.main(["simulate", "--out", str(root / name), "--minutes", "2", "--seed", "7"])
        assert rc == 0
        dirs.append(root / name)
    return dirs


@pytest.mark.e2e
@pytest.mark.slow
def test_same_seed_same_bytes(sim2):
    a, b = sim2
    for name in (surrogate.TRAJECTORY_FILE, surrogate.LANE_FILE, surrogate.SETTINGS_FILE):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    assert sorted(p.name for p in a.iterdir()) == sorted(
        [surrogate.TRAJECTORY_FILE, surrogate.LANE_FILE, surrogate.SETTINGS_FILE])


@pytest.mark.e2e
@pytest.mark.slow
def test_other_seed_other_traffic(sim2, tmp_path):
    surrogate.simulate(tmp_path, minutes=0.5, seed=8, log=lambda *_: None)
    other = pd.read_csv(tmp_path / surrogate.TRAJECTORY_FILE, nrows=2000)
    same = pd.read_csv(sim2[0] / surrogate.TRAJECTORY_FILE, nrows=2000)
    assert not np.array_equal(other["carCenterXft"].to_numpy()[:500], same["carCenterXft"].to_numpy()[:500])


@pytest.mark.e2e
@pytest.mark.slow
def test_small_run_schema_and_realism(sim2):
    d = sim2[0]
    header = (d / surrogate.TRAJECTORY_FILE).open().readline().strip().split(",")
    assert tuple(header) == surrogate.CITYSIM_COLUMNS
    meta = json.loads((d / surrogate.SETTINGS_FILE).read_text())
    assert meta["seed"] == 7 and meta["minutes"] == 2 and meta["sumo_seed"] == config.derive_seed(
        "surrogate", "sumo", base=7)
    files = find_trajectory_files(d)
    tracks = read_trajectories(files)
    markings = read_lane_markings(d / surrogate.LANE_FILE)
    assert markings["line_id"].nunique() == 8
    assert tracks["frame"].min() == 0 and tracks["frame"].max() == 2 * 60 * 30 - 1
    # pixels are a fixed multiple of feet
    raw = pd.read_csv(files[0], nrows=5000)
    ratio = raw["carCenterX"] / raw["carCenterXft"]
    np.testing.assert_allclose(ratio, surrogate.PX_PER_FT, rtol=1e-5)
    # every vehicle stays within the image and on the segment's lanes
    wx, wy = surrogate.image_size_m()
    assert tracks["x"].between(0, wx).all() and tracks["y"].between(0, wy).all()
    assert set(tracks["lane_id"].unique()) <= set(range(1, 7))
    stats = raw_report.raw_stats(tracks, surrogate.SEGMENT_M)
    assert 3000 < stats["vehicles_per_hour"] < 9000
    assert 18 < stats["mean_travel_time_s"] < 40
    assert stats["one_lane_change"] > 0
    # lane changes are continuous: no frame moves a vehicle sideways by more than noise + 0.1 m
    changers = tracks.groupby("car_id")["lane_id"].nunique()
    from replication.data.freeway_b import image_to_road
    steps, spans = [], []
    for car in changers[changers > 1].index:
        g = tracks[tracks["car_id"] == car]
        lateral = image_to_road(g["x"].to_numpy(), g["y"].to_numpy())[1]
        steps.append(np.abs(np.diff(lateral)).max())
        spans.append(np.ptp(lateral))
    assert max(steps) < 0.3
    assert max(spans) > 3.0                          # ... yet a changer moves a whole lane over
    text = raw_report.format_raw_report(stats)
    assert "5,623" in text and "| vehicles |" in text


@pytest.mark.e2e
def test_small_run_has_wander_varied_lane_changes_and_no_fixed_position_artefact(sim2):
    from replication.processing import pipeline
    from replication.processing import realism as proc_report

    d = sim2[0]
    meta = json.loads((d / surrogate.SETTINGS_FILE).read_text())
    done = meta["realised"]["lane_change_duration_s"]
    lo, hi = surrogate.LC_DURATION_RANGE_S
    assert done["n"] >= 5 and lo <= done["min"] < done["max"] <= hi
    assert 0.15 < done["sd"] / done["mean"] < 0.8                 # drivers differ in pace
    assert len(meta["driver_classes"]) == len(surrogate.VEHICLE_TYPES) * surrogate.DRIVER_VARIANTS
    assert len({c["tau"] for c in meta["driver_classes"]}) > 10   # heterogeneous headways
    tracks = read_trajectories(find_trajectory_files(d))
    chain = pipeline.run_chain(tracks, read_lane_markings(d / surrogate.LANE_FILE), durations=(3,),
                               lane_keepers=50)
    r = proc_report.realism_stats(chain)
    lk = r["lane_keepers"]
    assert 0.1 < lk["offset_sd_m"] < 0.35 and 0.08 < lk["offset_within_vehicle_sd_m"] < 0.3
    assert 0.03 < lk["vlat_sd_ms"] < 0.12
    assert lk["by_position_max_over_median"] < 2.0               # no lane-line artefact at fixed places
    assert r["longitudinal"]["speed_sd_6s_mean"] > 0.2
    assert r["constant_velocity_3s"]["all"]["rmse_lon_m"] > 0.8
    assert r["lane_change_duration_s"]["n"] >= 3
    text = "\n".join(proc_report.format_realism(r))
    assert "### Realism" in text and "| 0-50 |" in text


# --- raw realism statistics on hand-made tracks -----------------------------------
def _track(car, x0, vx, y_of_t, n=300, lanes=None, recording="r"):
    t = np.arange(n) / 30.0
    x = x0 + vx * t
    y = y_of_t(t)
    f = np.sign(vx)
    return pd.DataFrame({
        "recording": recording, "car_id": car, "frame": np.arange(n), "t": t, "x": x, "y": y,
        "head_x": x + 2 * f, "head_y": y, "tail_x": x - 2 * f, "tail_y": y,
        "speed": abs(vx), "lane_id": lanes if lanes is not None else np.full(n, 2)})


def test_raw_stats_counts_sides_and_travel_time():
    n = 300
    step = np.r_[np.full(150, 2), np.full(150, 1)]
    flicker = np.full(n, 2)
    flicker[100:103] = 3                       # 0.1 s: tracker flicker, not a lane change
    tracks = pd.concat([
        # +x driver moving up the image (y down): to the driver's left
        _track(1, 0.0, 25.0, lambda t: 10 - 3.75 * np.clip((t - 4) / 4, 0, 1), lanes=step),
        # -x driver moving up the image: to the driver's right
        _track(2, 700.0, -25.0, lambda t: 10 - 3.75 * np.clip((t - 4) / 4, 0, 1), lanes=step),
        _track(3, 0.0, 20.0, lambda t: np.full_like(t, 5.0), lanes=flicker),
        _track(4, 0.0, 20.0, lambda t: np.full_like(t, 5.0),
               lanes=np.r_[np.full(100, 1), np.full(100, 2), np.full(100, 3)]),
    ], ignore_index=True)
    s = raw_report.raw_stats(tracks, segment_length_m=200.0)
    assert s["vehicles"] == 4
    assert s["one_lane_change"] == 2 and s["multi_lane_change"] == 1
    assert (s["lcl"], s["lcr"]) == (1, 1)
    assert s["minutes"] == pytest.approx(300 / 30 / 60)
    # vehicles 1 and 2 cover 249 m in 299 frames (>= 90% of 200 m): travel time = 200 / 25
    assert s["complete_vehicles"] == 4
    tt = [200 / 25.0, 200 / 25.0, 200 / 20.0, 200 / 20.0]
    assert s["mean_travel_time_s"] == pytest.approx(np.mean(tt), rel=0.01)
    assert s["speed_percentiles_ms"]["50"] == pytest.approx(22.5)
