"""CitySim's real lane files, and scenes driven along the real (curved) Freeway B road.

The files in ``replication/data/citysim_lanes/`` are the real outlines
published by CitySim (README there). The curved scenes use the surrogate's
camera (:mod:`replication.data.freeway_b`): the truth is the smooth Freeway B
road with the measured lane spacing, the picks are either the real hand-picked
points or points on the true lines at the real picks' positions.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from replication import config
from replication.data import freeway_b, surrogate
from replication.data.lane_markings import read_lane_markings
from replication.data.lane_outlines import convert_lanes, outline_sides
from replication.errors import InputError
from replication.processing import events, lane_reconstruction, roadframe, smoothing
from toys import event_times_by_hand

pytestmark = pytest.mark.unit

LANES = freeway_b.LANES_DIR
STEP = 0.1 + 1e-9
OFF = surrogate.line_offsets()          # the true lines (road frame, y up), "1" top .. "8" bottom
LENGTH, WIDTH = 4.5, 1.8


def _edge_and_width(direction):
    return (OFF["8"], surrogate.LANE_W["eb"], 1.0) if direction == "+x" else (OFF["1"], surrogate.LANE_W["wb"], -1.0)


def curved_vehicle(car_id, t, s, d, direction="+x"):
    """Reader rows of a vehicle at ``s`` along its driving direction and ``d`` left of its right edge."""
    edge, _, sign = _edge_and_width(direction)
    road_s = s if direction == "+x" else surrogate.SEGMENT_M - s
    y = edge + sign * d
    ds, dd = np.gradient(s, t), np.gradient(d, t)
    cx, cy = freeway_b.road_to_image(road_s, y)
    # heading: the road's own direction at s, turned by the lateral motion
    course = np.radians(freeway_b.course_deg(road_s)) + (0.0 if direction == "+x" else np.pi)
    psi = np.arctan2(dd, ds)
    h_ang = course - psi                      # image course: left turns are counter-clockwise on screen (y down)
    h = np.column_stack([np.cos(h_ang), np.sin(h_ang)])
    r = np.column_stack([-h[:, 1], h[:, 0]])
    c = np.column_stack([cx, cy])
    head, tail = c + 0.5 * LENGTH * h, c - 0.5 * LENGTH * h
    out = pd.DataFrame({"recording": "rec", "car_id": np.int64(car_id), "frame": np.rint(t * config.FPS).astype(np.int64),
                        "t": np.rint(t * config.FPS) / config.FPS, "x": cx, "y": cy})
    for name, p in (("head", head), ("tail", tail), ("bb1", head + 0.5 * WIDTH * r), ("bb2", tail + 0.5 * WIDTH * r),
                    ("bb3", tail - 0.5 * WIDTH * r), ("bb4", head - 0.5 * WIDTH * r)):
        out[f"{name}_x"], out[f"{name}_y"] = p[:, 0], p[:, 1]
    out["speed"] = np.hypot(ds, dd)
    out["heading"], out["course"], out["lane_id"] = 90.0, np.degrees(h_ang), 1
    out["lat"], out["lon"] = 28.0, -81.0
    return out


def real_picks() -> pd.DataFrame:
    m = freeway_b.markings()
    return pd.DataFrame({"line_id": m["lineId"].astype(str), "x": m["x_ft"] * config.FT_TO_M,
                         "y": m["y_ft"] * config.FT_TO_M})


def exact_picks() -> pd.DataFrame:
    """Points on the true lines at the real picks' positions along the road (no picking error)."""
    m = real_picks()
    s, _ = freeway_b.image_to_road(m["x"].to_numpy(), m["y"].to_numpy())
    x, y = freeway_b.road_to_image(s, m["line_id"].map(OFF).to_numpy(float))
    return m.assign(x=x, y=y)


def _traffic(extra=()):
    t = np.arange(0, 27, 1 / 30)
    cars = [curved_vehicle(900, t, 10 + 25 * t, np.full_like(t, 1.5 * surrogate.LANE_W["eb"])),
            curved_vehicle(901, t, 10 + 25 * t, np.full_like(t, 1.5 * surrogate.LANE_W["wb"]), "-x")]
    return pd.concat(list(extra) + cars, ignore_index=True).sort_values(["recording", "car_id", "frame"]) \
        .reset_index(drop=True)


# --- the converter on the real files ------------------------------------------------------------
def test_freeway_b_converts_to_its_eight_lines(tmp_path, capsys):
    from replication import cli
    dst = tmp_path / "m.csv"
    rc = cli.main(["convert-lanes", str(LANES / "FreewayBLanes.npy"), str(dst), "--allow-pickle",
                   "--px-per-ft", "2.2"])
    assert rc == 0 and "8 marking lines" in capsys.readouterr().out
    m = read_lane_markings(dst)
    assert m["line_id"].nunique() == 8
    # no line ends on the opposite corner of its lane: every line is straight to within a lane's width
    for _, g in m.groupby("line_id"):
        pts = g[["x", "y"]].to_numpy()
        u = pts[-1] - pts[0]
        u /= np.linalg.norm(u)
        off = (pts - pts[0]) @ np.array([-u[1], u[0]])
        assert np.abs(off).max() < 3.0
    # the real spacings (on a common stretch, so the bend does not bias them): lanes of 3.2-4.0 m, a
    # median narrower than a lane
    grid = np.linspace(100.0, 700.0, 50)
    level = sorted(np.interp(grid, g.sort_values("x")["x"], g.sort_values("x")["y"]).mean()
                   for _, g in m.groupby("line_id"))
    gaps = np.diff(level)
    lanes = gaps[[0, 1, 2, 4, 5, 6]]
    assert ((lanes > 3.2) & (lanes < 4.0)).all() and 2.5 < gaps[3] < lanes.mean()


@pytest.mark.parametrize("name,left_out", [("FreewayC", 2), ("ExpresswayA", 6)])
def test_other_sites_convert_their_through_lanes_and_name_the_partial_ones(tmp_path, name, left_out):
    notes: list[str] = []
    m = convert_lanes(LANES / f"{name}Lanes.npy", tmp_path / "m.csv", allow_pickle=True, px_per_ft=2.2,
                      notes=notes)
    assert m["lineId"].nunique() == 8                 # 6 through lanes: 2 x (3 lanes + 1) lines
    assert len(notes) == left_out and all("partial lane" in n and n.startswith("outline ") for n in notes)
    read_lane_markings(tmp_path / "m.csv")


def test_an_outline_without_two_long_sides_is_refused_by_name(tmp_path):
    lanes = np.load(LANES / "FreewayBLanes.npy", allow_pickle=True)
    bent = np.asarray(lanes[2], float).reshape(-1, 2).copy()
    k = len(bent) // 4
    bent[k] += [0.0, 2000.0]                           # one vertex dragged far across the road
    arr = np.empty(len(lanes), dtype=object)
    arr[:] = [np.asarray(p, float).reshape(-1, 2) for p in lanes]
    arr[2] = bent
    src = tmp_path / "lanes.npy"
    np.save(src, arr, allow_pickle=True)
    with pytest.raises(InputError, match="lane outline 2 has") as info:
        convert_lanes(src, tmp_path / "m.csv", allow_pickle=True, px_per_ft=2.2)
    assert str(src) in info.value.format() and not (tmp_path / "m.csv").exists()
    assert isinstance(outline_sides(bent, np.array([1.0, 0.0])), str)


# --- the reconstruction on the real road --------------------------------------------------------
def _rebuilt_error(road):
    """Largest distance (m) between a rebuilt line and the true line, over the segment."""
    worst = 0.0
    for name, c in road.carriageways.items():
        edge, width, sign = _edge_and_width(name)
        for k in range(c.n_lanes + 1):
            s = np.linspace(0.0, surrogate.SEGMENT_M, 681)
            x, y = freeway_b.road_to_image(s, np.full_like(s, edge + sign * k * width))
            worst = max(worst, float(np.abs(c.lateral_from_edge(x, y) - k * c.lane_width).max()))
    return worst


def test_real_picks_rebuild_the_curved_road_and_lane_keepers_show_no_lateral_velocity():
    tracks = _traffic(
        curved_vehicle(10 + 3 * j + lane, np.arange(0, 28, 1 / 30), 1 + 24.5 * np.arange(0, 28, 1 / 30),
                       np.full(28 * 30, (lane + 0.5) * _edge_and_width(d)[1]), d)
        for j, d in enumerate(("+x", "-x")) for lane in range(3))
    road = lane_reconstruction.reconstruct_lanes(real_picks(), tracks)
    assert sorted(road.names) == ["+x", "-x"]
    assert all(c.n_lanes == 3 for c in road.carriageways.values())
    for name, c in road.carriageways.items():          # the spacing is measured, not the nominal 3.75 m
        assert c.lane_width == pytest.approx(_edge_and_width(name)[1], abs=0.05)
        assert max(r["rms_m"] for r in c.residuals) < 0.4
    assert _rebuilt_error(road) < 0.35
    steps = roadframe.to_road_frame(smoothing.smooth_and_downsample(tracks), road)
    keepers = steps[steps["car_id"] < 900]
    share = float(np.mean(np.abs(keepers["v_lat"].to_numpy()) > 0.1))
    assert share <= 0.03, share
    assert (events.detect_lane_changes(steps, "literature").set_index("car_id").loc[list(range(10, 16)), "kind"]
            == "LK").all()


def test_the_moving_average_is_widest_for_the_real_picks_and_narrower_without_picking_error(monkeypatch):
    chosen = {name: c.bandwidth for name, c in lane_reconstruction.reconstruct_lanes(real_picks(), _traffic())
              .carriageways.items()}
    exact = lane_reconstruction.reconstruct_lanes(exact_picks(), _traffic())
    monkeypatch.setattr(lane_reconstruction, "BANDWIDTH_LADDER", (lane_reconstruction.BANDWIDTH_PER_SPACING,))
    widest = {name: c.bandwidth for name, c in lane_reconstruction.reconstruct_lanes(real_picks(), _traffic())
              .carriageways.items()}
    assert chosen == widest                   # hand-picked: the widest (about 103 and 81 m), the surrogate's data
    assert all(exact.carriageways[n].bandwidth < 0.5 * widest[n] for n in widest)
    # without picking error the narrower average follows the bend to the image's ends
    assert _rebuilt_error(exact) < 0.03
    assert _rebuilt_error(lane_reconstruction.reconstruct_lanes(exact_picks(), _traffic())) > 0.06   # the widest


def _hand_times(t0, duration, d_from, side, width, direction):
    t = np.arange(0, 27, 0.001)
    d = d_from + side * width * 0.5 * (1.0 - np.cos(np.pi * np.clip((t - t0) / duration, 0.0, 1.0)))
    v = curved_vehicle(99, t, 10 + 25.0 * t, d, direction)
    edge, _, sign = _edge_and_width(direction)
    lat = {i: sign * (freeway_b.image_to_road(v[f"bb{i}_x"].to_numpy(), v[f"bb{i}_y"].to_numpy())[1] - edge)
           for i in range(1, 5)}
    return event_times_by_hand(t, lat, t0, duration, d_from, side, width)


@pytest.mark.parametrize("direction,side,lane,t0,duration", [
    ("+x", +1, 0, 1.0, 5.0), ("+x", -1, 1, 10.03, 4.5), ("+x", +1, 1, 18.0, 4.0),
    ("-x", +1, 1, 12.0, 5.0), ("-x", -1, 2, 2.5, 4.0)])
def test_lane_change_times_on_the_curved_road_within_one_step(direction, side, lane, t0, duration):
    width = _edge_and_width(direction)[1]
    t = np.arange(0, 27, 1 / 30)
    d_from = (lane + 0.5) * width
    d = d_from + side * width * 0.5 * (1.0 - np.cos(np.pi * np.clip((t - t0) / duration, 0.0, 1.0)))
    car = curved_vehicle(7, t, 10 + 25 * t, d, direction)
    tracks = _traffic([car])
    road = lane_reconstruction.reconstruct_lanes(exact_picks(), tracks)
    steps = roadframe.to_road_frame(smoothing.smooth_and_downsample(tracks), road)
    got = events.detect_lane_changes(steps, "literature").set_index("car_id")
    lcd, lce, end = _hand_times(t0, duration, d_from, side, width, direction)
    row = got.loc[7]
    assert row["kind"] == ("LCL" if side > 0 else "LCR")
    assert abs(row["lcd_start_s"] - lcd) <= STEP
    assert abs(row["lce_start_s"] - lce) <= STEP
    assert abs(row["lce_end_s"] - end) <= STEP
    assert (got.loc[[900, 901], "kind"] == "LK").all()


# --- the whole chain: convert-lanes output and a scene on the real road ----------------------------
@pytest.mark.e2e
def test_tmmoe_data_accepts_the_converted_freeway_b_lines_with_a_scene_on_that_road(tmp_path, capsys):
    import json

    from replication import cli
    from toys import citysim_csv

    src = tmp_path / "freeway_b"
    src.mkdir()
    assert cli.main(["convert-lanes", str(LANES / "FreewayBLanes.npy"), str(src / "lane_markings.csv"),
                     "--allow-pickle", "--px-per-ft", f"{surrogate.PX_PER_FT:.6f}"]) == 0
    t = np.arange(0, 27, 1 / 30)
    cars = []
    for j, direction in enumerate(("+x", "-x")):
        width = _edge_and_width(direction)[1]
        for lane in range(3):                        # lane keepers on every lane
            cars.append(curved_vehicle(1 + 10 * j + lane, t, 5 + 24.0 * t, np.full_like(t, (lane + 0.5) * width),
                                       direction))
        for k, (side, lane, t0) in enumerate(((+1, 0, 9.0), (-1, 2, 14.0))):   # a left and a right change
            d = (lane + 0.5) * width + side * width * 0.5 * (1 - np.cos(np.pi * np.clip((t - t0) / 5.0, 0, 1)))
            cars.append(curved_vehicle(5 + 10 * j + k, t, 15 + 25.0 * t, d, direction))
    tracks = pd.concat(cars, ignore_index=True).sort_values(["frame", "car_id"], kind="stable")
    citysim_csv(tracks).to_csv(src / "scene.csv", index=False)
    out = tmp_path / "data"
    assert cli.main(["data", "--source", str(src), "--data-dir", str(out), "--durations", "3"]) == 0
    capsys.readouterr()
    events_csv = pd.read_csv(out / "events.csv")
    kinds = dict(zip(events_csv["carId"], events_csv["intention"]))
    assert {kinds[c] for c in (5, 15)} == {"LCL"} and {kinds[c] for c in (6, 16)} == {"LCR"}
    assert all(kinds.get(c, "LK") == "LK" for c in (1, 2, 3, 11, 12, 13))
    report = json.loads((out / "data_report.json").read_text())
    cw = report["processing"]["carriageways"]
    assert sorted(cw) == ["+x", "-x"] and all(c["lanes"] == 3 for c in cw.values())
    assert all(len(c["residuals"]) == 4 and max(r["rms_m"] for r in c["residuals"]) < 0.4 for c in cw.values())
