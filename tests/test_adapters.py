"""highD and NGSIM through the chain: the adapters of replication/data/sources.py on scenes of known events.

The scenes are written in each dataset's published format (the columns of highD's
``XX_tracks.csv``/``XX_tracksMeta.csv``/``XX_recordingMeta.csv``, and of NGSIM's
trajectories CSV), with vehicles that keep their lanes and one lane change whose
centre crosses the line at a known time.
"""

from __future__ import annotations


import numpy as np
import pandas as pd
import pytest

from replication import cli, config
from replication.data import formats, highd, ngsim, raw_report, sources
from replication.errors import InputError
from replication.processing import pipeline
from scenes import (HIGHD_CROSSING_S, HIGHD_IMAGE_M, NGSIM_CROSSING_S, write_highd_scene, write_highd_traffic,
                    write_ngsim_scene, write_ngsim_traffic)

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
