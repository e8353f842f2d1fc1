"""highD and NGSIM through the chain: the adapters of replication/data/sources.py on scenes of known events.

The scenes are written in each dataset's published format (the columns of highD's
``XX_tracks.csv``/``XX_tracksMeta.csv``/``XX_recordingMeta.csv``, and of NGSIM's
trajectories CSV), with vehicles that keep their lanes and one lane change whose
centre crosses the line at a known time.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from replication import cli, config
from replication.data import formats, highd, ngsim, raw_report, sources
from replication.errors import InputError
from replication.processing import pipeline

HIGHD_UPPER = [8.51, 12.31, 16.11, 19.91]     # the y (m) of the upper carriageway's lines: 3 lanes towards -x
HIGHD_LOWER = [22.91, 26.71, 30.51, 34.31]    # the lower carriageway: 3 lanes towards +x
HIGHD_IMAGE_M = 420.0
NGSIM_LANE_FT = 12.0


def lateral(t, t0, duration, d0, dd):
    """A cosine lane change: ``d0`` until ``t0``, then ``d0 + dd`` after ``duration`` s."""
    u = np.clip((t - t0) / duration, 0, 1)
    return d0 + dd * 0.5 * (1 - np.cos(np.pi * u))


def lane_centre(lines, k):
    return 0.5 * (lines[k] + lines[k + 1])


def highd_vehicle(vid, t, frames, s0, v, y_centre, direction, length=4.6, width=1.9):
    """highD rows (tracks, tracksMeta) of one vehicle at speed ``v`` with centre ``y_centre(t)``."""
    x_c = s0 + v * t if direction == 2 else HIGHD_IMAGE_M - (s0 + v * t)
    y_c = y_centre(t)
    seen = (x_c > 0) & (x_c < HIGHD_IMAGE_M)
    vy = np.gradient(y_c, t)
    zeros = dict.fromkeys(("xAcceleration", "yAcceleration", "dhw", "thw", "ttc", "precedingXVelocity"), 0.0)
    ids = dict.fromkeys(("precedingId", "followingId", "leftPrecedingId", "leftAlongsideId", "leftFollowingId",
                         "rightPrecedingId", "rightAlongsideId", "rightFollowingId"), 0)
    # highD's laneId counts the strips between the sorted markings from the top, 1 above the first line
    # (3 + 3 lanes: 2-4 the upper carriageway, 5 the median, 6-8 the lower)
    lane_id = 1 + np.searchsorted(np.sort(HIGHD_UPPER + HIGHD_LOWER), y_c)
    tracks = [{"frame": int(frames[k]), "id": vid, "x": round(x_c[k] - length / 2, 2),
               "y": round(y_c[k] - width / 2, 2), "width": length, "height": width,
               "xVelocity": v if direction == 2 else -v, "yVelocity": round(vy[k], 3), **zeros,
               "frontSightDistance": 100.0, "backSightDistance": 100.0, **ids, "laneId": int(lane_id[k])}
              for k in np.flatnonzero(seen)]
    meta = {"id": vid, "width": length, "height": width, "initialFrame": int(frames[seen][0]),
            "finalFrame": int(frames[seen][-1]), "numFrames": int(seen.sum()), "class": "Car",
            "drivingDirection": direction, "traveledDistance": 0.0, "minXVelocity": v, "maxXVelocity": v,
            "meanXVelocity": v, "minDHW": -1, "minTHW": -1, "minTTC": -1,
            "numLaneChanges": int(np.count_nonzero(np.diff(lane_id[seen])))}
    return tracks, meta


def write_highd_recording(out: Path, rid: str, rate: float, seconds: float, n_vehicles: int) -> None:
    """``{rid}_recordingMeta.csv``: the recording's rate and duration and the lines of both carriageways."""
    recording = {"id": int(rid), "frameRate": int(rate), "locationId": 2, "speedLimit": -1, "month": "09.2017",
                 "weekDay": "Tue", "startTime": "08:38", "duration": seconds, "totalDrivenDistance": 0.0,
                 "totalDrivenTime": 0.0, "numVehicles": n_vehicles, "numCars": n_vehicles, "numTrucks": 0,
                 "upperLaneMarkings": ";".join(map(str, HIGHD_UPPER)),
                 "lowerLaneMarkings": ";".join(map(str, HIGHD_LOWER))}
    pd.DataFrame([recording]).to_csv(out / f"{rid}_recordingMeta.csv", index=False)


def write_highd_scene(out: Path, rid="01", rate=25.0, seconds=30.0):
    """Recording ``rid``: three lane keepers per lane on both carriageways, and one vehicle of the lower
    carriageway that changes from its middle lane to the lane above it (the driver's left) from 10 s
    over 4 s: its centre crosses the line at 12 s."""
    out.mkdir(parents=True, exist_ok=True)
    frames = np.arange(1, int(seconds * rate) + 1)
    t = frames / rate
    cars = []
    for k in range(3):
        for s0 in (0.0, 60.0, 120.0):
            for lines, direction, offset, v in ((HIGHD_LOWER, 2, 40, 24.0), (HIGHD_UPPER, 1, 30, 25.0)):
                y = lane_centre(lines, k)
                cars.append((s0 - offset * k, v + k, lambda tt, y=y: np.full_like(tt, y), direction))
    d0 = lane_centre(HIGHD_LOWER, 1)
    cars.append((-20.0, 25.0, lambda tt: lateral(tt, 10.0, 4.0, d0, lane_centre(HIGHD_LOWER, 0) - d0), 2))
    rows, meta = [], []
    for vid, (s0, v, y_centre, direction) in enumerate(cars, start=1):
        tracks, info = highd_vehicle(vid, t, frames, s0, v, y_centre, direction)
        rows += tracks
        meta.append(info)
    pd.DataFrame(rows).to_csv(out / f"{rid}_tracks.csv", index=False)
    pd.DataFrame(meta).to_csv(out / f"{rid}_tracksMeta.csv", index=False)
    write_highd_recording(out, rid, rate, seconds, len(cars))


def ngsim_lane(local_x_ft):
    return min(5, max(1, int(local_x_ft // NGSIM_LANE_FT) + 1))


def ngsim_rows(vid, frame, local_x, local_y, v, location) -> list[dict]:
    """The NGSIM rows of one vehicle (``Local_X``/``Local_Y`` in ft, ``v`` in ft/s) while it is on the
    2,100 ft segment."""
    seen = (local_y > 0) & (local_y < 2100)
    return [{"Vehicle_ID": vid, "Frame_ID": int(frame[k]), "Total_Frames": int(seen.sum()),
             "Global_Time": 1118846980200 + int(frame[k]) * 100, "Local_X": round(local_x[k], 3),
             "Local_Y": round(local_y[k], 3), "Global_X": 6451000.0, "Global_Y": 1873000.0, "v_length": 15.0,
             "v_Width": 6.0, "v_Class": 2, "v_Vel": v, "v_Acc": 0.0, "Lane_ID": ngsim_lane(local_x[k]),
             "O_Zone": 0, "D_Zone": 0, "Int_ID": 0, "Section_ID": 0, "Direction": 2, "Movement": 1,
             "Preceding": 0, "Following": 0, "Space_Headway": 0.0, "Time_Headway": 0.0, "Location": location}
            for k in np.flatnonzero(seen)]


def write_ngsim_scene(out: Path, seconds=40.0, location="us-101"):
    """US-101-like: five 12 ft lanes (lane 1 leftmost), three lane keepers per lane, and one vehicle that
    changes from lane 3 to lane 4 (the driver's right) from 12 s after the first frame (1000, i.e. 100 s)
    over 4 s: its centre crosses the line at 114 s."""
    out.mkdir(parents=True, exist_ok=True)
    frame = np.arange(1000, 1000 + int(seconds * 10))
    t = (frame - frame[0]) / 10.0
    cars = [(y0 - 30 * k, 70.0 + 2 * k, np.full_like(t, (k - 0.5) * NGSIM_LANE_FT))
            for k in range(1, 6) for y0 in (0.0, 200.0, 400.0)]
    cars.append((100.0, 75.0, lateral(t, 12.0, 4.0, 2.5 * NGSIM_LANE_FT, NGSIM_LANE_FT)))
    rows = []
    for vid, (y0, v, local_x) in enumerate(cars, start=1):
        rows += ngsim_rows(vid, frame, local_x, y0 + v * t, v, location)    # Local_Y: the front centre, ft
    pd.DataFrame(rows).to_csv(out / "trajectories-0750am-0805am.csv", index=False)


def write_highd_traffic(out: Path, seconds=90.0, headway_s=3.0, seed=0, rate=25.0):
    """A busier highD recording for ``make table1``: on both carriageways a car enters each lane every
    ``headway_s`` (each lane at its own speed), and every third car changes to a neighbouring lane (left
    or right, as the lanes allow) over 4 s, 6-8 s after it enters."""
    out.mkdir(parents=True, exist_ok=True)
    gen = np.random.default_rng(seed)
    frames = np.arange(1, int(seconds * rate) + 1)
    t = frames / rate
    rows, meta, vid = [], [], 0
    for lines, direction in ((HIGHD_LOWER, 2), (HIGHD_UPPER, 1)):
        for lane in range(3):
            v = 23.0 + 2.0 * lane
            for t_in in np.arange(0.0, seconds - 18.0, headway_s) + gen.uniform(0, 1, 1):
                vid += 1
                y0 = lane_centre(lines, lane)
                dy, t0 = 0.0, 0.0
                if vid % 3 == 0:
                    to = lane + (1 if lane == 0 else -1 if lane == 2 else int(gen.choice([-1, 1])))
                    dy, t0 = lane_centre(lines, to) - y0, t_in + gen.uniform(6.0, 8.0)

                def y_centre(tt, t0=t0, y0=y0, dy=dy):
                    return lateral(tt, t0, 4.0, y0, dy)
                tracks, info = highd_vehicle(vid, t, frames, -v * t_in, v, y_centre, direction)
                rows += tracks
                meta.append(info)
    pd.DataFrame(rows).to_csv(out / "01_tracks.csv", index=False)
    pd.DataFrame(meta).to_csv(out / "01_tracksMeta.csv", index=False)
    write_highd_recording(out, "01", rate, seconds, vid)


def write_ngsim_traffic(out: Path, seconds=90.0, headway_s=3.0, seed=0, location="us-101"):
    """A busier NGSIM file for ``make table1``: a car enters each of the five lanes every ``headway_s``
    (each lane at its own speed), and every third car changes to a neighbouring lane over 4 s, 3-6 s after
    it enters."""
    out.mkdir(parents=True, exist_ok=True)
    gen = np.random.default_rng(seed)
    frame = np.arange(1000, 1000 + int(seconds * 10))
    t = (frame - frame[0]) / 10.0
    rows, vid = [], 0
    for lane in range(1, 6):
        v = 62.0 + 4.0 * lane                                   # ft/s
        for t_in in np.arange(0.0, seconds - 25.0, headway_s) + gen.uniform(0, 1, 1):
            vid += 1
            x0 = (lane - 0.5) * NGSIM_LANE_FT
            if vid % 3 == 0:
                to = lane + (1 if lane == 1 else -1 if lane == 5 else int(gen.choice([-1, 1])))
                local_x = lateral(t, t_in + gen.uniform(3.0, 6.0), 4.0, x0, (to - lane) * NGSIM_LANE_FT)
            else:
                local_x = np.full_like(t, x0)
            rows += ngsim_rows(vid, frame, local_x, v * (t - t_in), v, location)
    pd.DataFrame(rows).to_csv(out / "trajectories-0750am-0805am.csv", index=False)


HIGHD_CROSSING_S = 12.0      # the highD lane changer's centre crosses the line (cosine from 10 s over 4 s)
NGSIM_CROSSING_S = 114.0     # the NGSIM one: frames from 1000 (100 s), cosine from 112 s over 4 s


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    base = tmp_path_factory.mktemp("adapters")
    write_highd_scene(base / "highd")
    write_ngsim_scene(base / "ngsim")
    return base


@pytest.mark.unit
def test_resample_puts_a_25_hz_line_onto_the_30_hz_frames_exactly():
    t = np.arange(1, 51) / 25.0
    frames, v = sources.resample(t, {"x": 3.0 + 20.0 * t}, step_ok=1.5 / 25)
    assert frames[0] == 2 and frames[-1] == 60 and np.all(np.diff(frames) == 1)   # 0.04 s -> frame 2 (0.0667 s)
    assert np.allclose(v["x"], 3.0 + 20.0 * frames / config.FPS)
    # a gap of more than 1.5 samples stays a gap
    frames, _ = sources.resample(np.r_[t[:10], t[20:]], {"x": t[np.r_[0:10, 20:50]]}, step_ok=1.5 / 25)
    assert not np.any((frames > 10 * 30 / 25) & (frames < 21 * 30 / 25 - 1))


@pytest.mark.unit
def test_boxes_put_the_front_right_corner_right_of_the_driver():
    rows = sources.boxes("r", 1, np.arange(3), np.zeros(3), np.zeros(3), np.array([1.0, 0.0]), 4.0, 2.0,
                         np.ones(3), np.ones(3))
    assert rows["head_x"].iloc[0] == 2.0 and rows["tail_x"].iloc[0] == -2.0
    assert rows["bb1_y"].iloc[0] == 1.0 and rows["bb4_y"].iloc[0] == -1.0     # +x traffic: right is +y (down)
    left = sources.boxes("r", 2, np.arange(3), np.zeros(3), np.zeros(3), np.array([-1.0, 0.0]), 4.0, 2.0,
                         np.ones(3), np.ones(3))
    assert left["bb1_y"].iloc[0] == -1.0 and left["head_x"].iloc[0] == -2.0
    assert list(rows.columns) == list(sources.TRACK_COLUMNS)


@pytest.mark.unit
def test_the_format_is_detected_from_the_files(scenes, tmp_path):
    assert formats.detect(scenes / "highd") == "highd"
    assert formats.detect(scenes / "ngsim") == "ngsim"
    (tmp_path / "lane_markings.csv").write_text("lineId,x_ft,y_ft\n")
    assert formats.detect(tmp_path) == "citysim"


def _events(result) -> pd.DataFrame:
    return result.events[result.events["intention"] != "LK"]


@pytest.mark.unit
def test_highd_through_the_chain_finds_the_lane_change_where_it_is(scenes):
    src = highd.read(scenes / "highd")
    assert src.report["recordings"][0]["frame_rate_hz"] == 25.0
    assert set(src.markings["line_id"]) == {f"U{k}" for k in range(4)} | {f"L{k}" for k in range(4)}
    raw = raw_report.raw_stats(src.tracks, HIGHD_IMAGE_M)      # the reader keeps highD's laneId
    assert raw["one_lane_change"] == 1 and raw["multi_lane_change"] == 0
    result = pipeline.run_chain(src.tracks, src.markings, durations=(3,), lane_keepers=40)
    for name in ("+x", "-x"):
        c = result.road.carriageways[name]
        assert c.n_lanes == 3 and c.lane_width == pytest.approx(3.8, abs=0.01)
    lc = _events(result)
    assert len(lc) == 1 and lc["intention"].iloc[0] == "LCL" and lc["direction"].iloc[0] == "+x"
    assert 10.0 < lc["lcd_start_s"].iloc[0] < 10.5                    # the lateral motion starts at 10 s
    middle = 0.5 * (lc["lce_start_s"].iloc[0] + lc["lce_end_s"].iloc[0])
    assert middle == pytest.approx(HIGHD_CROSSING_S, abs=0.15)          # the box straddles the line around 12 s
    assert (result.samples[3]["y_intent"] == config.INTENT_INDEX["LCL"]).sum() > 0


@pytest.mark.unit
def test_ngsim_through_the_chain_on_one_carriageway(scenes):
    src = ngsim.read(scenes / "ngsim")
    assert src.report["mainline_lanes"] == 5
    assert src.report["lane_spacing_m"] == pytest.approx([12 * config.FT_TO_M] * 4, abs=0.01)
    result = pipeline.run_chain(src.tracks, src.markings, durations=(3,), lane_keepers=40)
    assert list(result.road.carriageways) == ["+x"] and result.road.carriageways["+x"].n_lanes == 5
    lc = _events(result)
    assert len(lc) == 1 and lc["intention"].iloc[0] == "LCR"          # Local_X grows: to the driver's right
    middle = 0.5 * (lc["lce_start_s"].iloc[0] + lc["lce_end_s"].iloc[0])
    assert middle == pytest.approx(NGSIM_CROSSING_S, abs=0.15)
    # the centre is the front centre moved back half the 15 ft length
    first = src.tracks.iloc[0]
    assert first["head_x"] - first["x"] == pytest.approx(7.5 * config.FT_TO_M)


@pytest.mark.unit
def test_an_ngsim_file_of_several_locations_needs_one_chosen(scenes, tmp_path):
    frame = pd.read_csv(next((scenes / "ngsim").glob("*.csv")))
    both = pd.concat([frame, frame.assign(Location="i-80")])
    both.to_csv(tmp_path / "all.csv", index=False)
    with pytest.raises(InputError, match="2 locations .i-80, us-101.") as err:
        ngsim.read(tmp_path)
    assert "--location" in str(err.value)
    assert ngsim.read(tmp_path, location="US-101").report["files"][0]["location"] == "us-101"


def _set_field(text: str, line: int, field: int, value: str) -> str:
    """``text`` with field ``field`` (0-based) of its 1-based ``line`` set to ``value``."""
    lines = text.splitlines()
    cells = lines[line - 1].split(",")
    cells[field] = value
    lines[line - 1] = ",".join(cells)
    return "\n".join(lines) + "\n"


def _broken(scenes, tmp_path, name, edit):
    d = tmp_path / "broken"
    d.mkdir()
    for p in (scenes / "highd").glob("*.csv"):
        (d / p.name).write_text(p.read_text())
    path = d / name
    path.write_text(edit(path.read_text()))
    return d, path


@pytest.mark.unit
@pytest.mark.parametrize("name,edit,where,what", [
    ("01_tracks.csv", lambda s: s.replace("xVelocity", "xSpeed", 1), "row 1, column 'xVelocity'", "missing column"),
    ("01_tracks.csv", lambda s: _set_field(s, line=6, field=2, value="fast"),
     "row 6, column 'x'", "value 'fast' is not a finite number"),
    ("01_tracksMeta.csv", lambda s: s.replace(",Car,2,", ",Car,3,", 1), "column 'drivingDirection'", "neither 1"),
    ("01_recordingMeta.csv", lambda s: s.replace("22.91;", "22.91;x;", 1), "column 'lowerLaneMarkings'",
     "is not a ';'-separated list"),
])
def test_bad_highd_files_are_named_with_their_row_and_column(scenes, tmp_path, name, edit, where, what):
    d, path = _broken(scenes, tmp_path, name, edit)
    with pytest.raises(InputError) as err:
        highd.read(d)
    text = str(err.value)
    assert text.startswith(str(path)) and where in text and what in text, text


@pytest.mark.unit
def test_two_highd_recordings_of_different_roads_are_refused(scenes, tmp_path):
    d, _ = _broken(scenes, tmp_path, "01_recordingMeta.csv", lambda s: s)
    for suffix in ("tracks", "tracksMeta"):
        (d / f"02_{suffix}.csv").write_text((d / f"01_{suffix}.csv").read_text())
    (d / "02_recordingMeta.csv").write_text((d / "01_recordingMeta.csv").read_text().replace("8.51;", "9.51;"))
    with pytest.raises(InputError, match="differ from those of 01_recordingMeta.csv"):
        highd.read(d)


@pytest.mark.e2e
@pytest.mark.parametrize("fmt", ["highd", "ngsim"])
def test_tmmoe_data_on_each_format_writes_samples_and_names_the_source(scenes, tmp_path, fmt, capsys):
    out = tmp_path / "data"
    assert cli.main(["data", "--source", str(scenes / fmt), "--data-dir", str(out), "--lane-keepers", "40",
                     "--durations", "3"]) == 0
    report = (out / "data_report.md").read_text()
    assert f"format={fmt}" in report
    with np.load(out / "samples_3s.npz") as z, np.load(out / "samples_3s_causal.npz") as c:
        assert z["X"].shape == c["X"].shape and len(z["y_intent"]) > 0
    capsys.readouterr()
    # a broken file: one line, exit 2, nothing written
    bad = tmp_path / "bad"
    bad.mkdir()
    for p in (scenes / fmt).glob("*.csv"):
        text = p.read_text()
        if p.name.endswith("_tracks.csv") or fmt == "ngsim":
            text = _set_field(text, line=4, field=2 if fmt == "highd" else 4, value="")   # x, Local_X
        (bad / p.name).write_text(text)
    assert cli.main(["data", "--source", str(bad), "--data-dir", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "row 4" in err[0] and "the value is missing" in err[0], err
    assert not (tmp_path / "o").exists()


@pytest.mark.e2e
@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["highd", "ngsim"])
def test_make_table1_runs_end_to_end_on_each_format(tmp_path, fmt):
    """``make table1 PROFILE=smoke SOURCE_FORMAT=fmt SOURCE_DIR=...`` on a busier scene of the format: the
    data step reads it through its adapter, and every run, baseline and table of the smoke profile follows."""
    import os
    import subprocess

    src = tmp_path / fmt
    (write_highd_traffic if fmt == "highd" else write_ngsim_traffic)(src)
    data, results = tmp_path / "data", tmp_path / "results"
    proc = subprocess.run(["make", "--no-print-directory", "-j", "2", "table1", "PROFILE=smoke", f"SOURCE_FORMAT={fmt}",
                           f"SOURCE_DIR={src}", f"DATA_DIR={data}", f"RESULTS_DIR={results}"],
                          cwd=config.ROOT, capture_output=True, text=True,
                          env={**os.environ, "TF_CPP_MIN_LOG_LEVEL": "3"})
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-3000:]
    assert f"format={fmt}" in (data / "data_report.md").read_text()
    events = pd.read_csv(data / "events.csv")
    assert {"LK", "LCL", "LCR"} <= set(events["intention"])
    table = (results / "table1.md").read_text()
    assert "# Table 1: model performance comparison (profile `smoke`)" in table and "| IDM car following |" in table
    for name in ("table1.csv", "horizons.md", "anticipation.md"):
        assert (results / name).is_file()
    assert len(list((results / "runs").glob("*_f[01].json"))) == 12      # 8 model runs, 4 baselines runs
