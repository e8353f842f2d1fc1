"""The bad-input gallery: CitySim trajectory files and lane markings, through `tmmoe data` and make.

Each case goes through the real ``tmmoe`` CLI (or make) and is checked by
``gallery.assert_clear_error``: exit code 2, one line naming the file, row or
column, what is wrong and what to do, no traceback, nothing written. The
messages are in docs/reliability.md.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from toys import W, citysim_csv, make_markings, markings_csv, vehicle
from gallery import (ROOT, env, field_of, header_of, lines_of, run_data, set_field, tmmoe, valid_tracks)


# --- the gallery: trajectory files ----------------------------------------------------
@pytest.mark.e2e
def test_missing_required_column(source, tmp_path):
    path = source / "rec1.csv"
    df = pd.read_csv(path).drop(columns=["speed"])
    df.to_csv(path, index=False)
    run_data(source, tmp_path / "out", str(path), "row 1", "column 'speed'", "missing column speed",
             "needs frameNum")


@pytest.mark.e2e
def test_column_of_the_wrong_type(source, tmp_path):
    path = source / "rec1.csv"
    set_field(path, 9, "speed", "fast")
    run_data(source, tmp_path / "out", str(path), "row 9", "column 'speed'", "'fast' is not a number",
             "fix or delete that line")


@pytest.mark.parametrize("value, what", [("nan", "is missing (empty or NaN)"), ("", "is missing"),
                                         ("inf", "is not finite (inf)"), ("-inf", "is not finite (-inf)")])
@pytest.mark.e2e
def test_nan_or_infinite_coordinate(source, tmp_path, value, what):
    path = source / "rec1.csv"
    set_field(path, 40, "carCenterYft", value)
    run_data(source, tmp_path / "out", str(path), "row 40", "column 'carCenterYft'", what,
             "must be a finite number")


@pytest.mark.e2e
def test_duplicated_car_and_frame(source, tmp_path):
    path = source / "rec1.csv"
    lines = lines_of(path)
    lines.insert(21, lines[20])                 # line 21 appears again as line 22
    path.write_text("".join(lines))
    car, frame = field_of(path, 21, "carId"), field_of(path, 21, "frameNum")
    run_data(source, tmp_path / "out", str(path), "row 22", "column 'frameNum'",
             f"car {car} has frame {frame} twice (also on line 21)", "delete the duplicated line")


@pytest.mark.e2e
def test_frames_out_of_order_within_a_car(source, tmp_path):
    path = source / "rec1.csv"
    lines = lines_of(path)
    lines[30], lines[31] = lines[31], lines[30]   # lines 31 and 32 swapped
    path.write_text("".join(lines))
    run_data(source, tmp_path / "out", str(path), "row 32", "column 'frameNum'",
             "frames of a car must increase down the file", "sort the file by frameNum")


@pytest.mark.e2e
def test_empty_file(source, tmp_path):
    path = source / "rec1.csv"
    path.write_bytes(b"")
    run_data(source, tmp_path / "out", str(path), "row 1", "is empty", "copy it again")


@pytest.mark.e2e
def test_header_only_file(source, tmp_path):
    path = source / "rec1.csv"
    path.write_text(lines_of(path)[0])
    run_data(source, tmp_path / "out", str(path), "row 2", "has a header but no data rows",
             "at least one vehicle with two frames")


@pytest.mark.e2e
def test_truncated_last_line(source, tmp_path):
    path = source / "rec1.csv"
    raw = path.read_bytes()
    path.write_bytes(raw[:-40])                  # the copy stopped inside the last line
    n = raw.count(b"\n")
    run_data(source, tmp_path / "out", str(path), f"row {n}", "the last line is truncated",
             "copy it again, or delete the incomplete last line")


@pytest.mark.e2e
def test_non_utf8_bytes(source, tmp_path):
    path = source / "rec1.csv"
    lines = path.read_bytes().split(b"\n")
    lines[11] = lines[11].replace(b",", b",\xff", 1)
    path.write_bytes(b"\n".join(lines))
    run_data(source, tmp_path / "out", str(path), "row 12", "non-UTF-8 byte 0xff", "re-export it as UTF-8")


@pytest.mark.e2e
def test_a_bad_second_file_leaves_no_cache_of_the_first(source, tmp_path):
    """Every file is validated before the reader cache gets any of them."""
    shutil.copy(source / "rec1.csv", source / "rec2.csv")
    set_field(source / "rec2.csv", 5, "carCenterXft", "x")
    run_data(source, tmp_path / "out", str(source / "rec2.csv"), "row 5", "column 'carCenterXft'")


@pytest.mark.e2e
def test_source_without_trajectory_files(source, tmp_path):
    (source / "rec1.csv").unlink()
    run_data(source, tmp_path / "out", str(source), "holds no trajectory CSV", "tmmoe simulate --out DIR")


@pytest.mark.e2e
def test_source_without_lane_markings(source, tmp_path):
    (source / "lane_markings.csv").unlink()
    run_data(source, tmp_path / "out", str(source), "lane_markings.csv is missing", "lineId,x_ft,y_ft")


# --- the gallery: lane markings ----------------------------------------------------------
@pytest.mark.e2e
def test_lane_marking_line_with_too_few_points(source, tmp_path):
    m = make_markings(noise=0.1)
    few = pd.concat([m[m.line_id != "E2"], m[m.line_id == "E2"].head(2)], ignore_index=True)
    markings_csv(few).to_csv(source / "lane_markings.csv", index=False)
    row = int(np.flatnonzero(few.line_id.to_numpy() == "E2")[0]) + 2
    run_data(source, tmp_path / "out", str(source / "lane_markings.csv"), f"row {row}", "column 'lineId'",
             "line 'E2' has 2 point(s), at least 3 are needed", "pick 8 to 10 points along every marking")


@pytest.mark.e2e
def test_lane_markings_with_too_few_lines(source, tmp_path):
    m = make_markings(noise=0.1)
    markings_csv(m[m.line_id.isin(["E0", "E1", "E2"])]).to_csv(source / "lane_markings.csv", index=False)
    run_data(source, tmp_path / "out", str(source / "lane_markings.csv"), "column 'lineId'",
             "has 3 marking line(s), at least 4 are needed", "add every road edge and lane divider")


@pytest.mark.e2e
def test_a_line_of_spaces_in_a_trajectory_file(source, tmp_path):
    path = source / "rec1.csv"
    lines = path.read_text().splitlines(keepends=True)
    lines.insert(10, "   \n")
    path.write_text("".join(lines))
    run_data(source, tmp_path / "out", str(path), "row 11", "holds only spaces")


# --- through make ---------------------------------------------------------------------------
@pytest.mark.e2e
@pytest.mark.slow
def test_make_data_on_a_bad_source_exits_2_with_the_same_message(source, tmp_path):
    path = source / "rec1.csv"
    set_field(path, 9, "speed", "fast")
    direct = run_data(source, tmp_path / "direct", str(path))
    out = tmp_path / "out"
    r = subprocess.run(["make", "--no-print-directory", "data", f"CITYSIM_DIR={source}", f"DATA_DIR={out}"],
                       cwd=ROOT, capture_output=True, text=True, env=env(), timeout=120)
    assert r.returncode == 2, (r.stdout[-2000:], r.stderr[-2000:])
    assert "Traceback" not in r.stderr
    assert direct in r.stderr.splitlines(), r.stderr
    assert not out.exists(), sorted(p.name for p in out.rglob("*"))


# --- valid but unusable tracks: skipped and counted, not fatal ---------------------------------
@pytest.mark.e2e
def test_unusable_tracks_are_skipped_and_counted(source, tmp_path):
    """A car seen for 0.3 s, one crossing out of the lanes and one too short for a 6 s window."""
    t_short = np.arange(0, 0.3, 1 / 30)           # 9 frames: less than one 15-frame smoothing window
    t_leave = np.arange(0, 12, 1 / 30)            # drifts off the carriageway to its right
    t_brief = np.arange(0, 5, 1 / 30)             # 5 s on the segment: no 6 s window + 3 s horizon
    extra = pd.concat([
        vehicle(11, t_short, 100 + 25 * t_short, np.full_like(t_short, 1.5 * W)),
        vehicle(12, t_leave, 30 + 25 * t_leave, 0.5 * W - 0.6 * t_leave),
        vehicle(13, t_brief, 300 + 25 * t_brief, np.full_like(t_brief, 0.5 * W)),
    ], ignore_index=True)
    citysim_csv(pd.concat([valid_tracks(), extra], ignore_index=True)).to_csv(source / "rec1.csv", index=False)
    out = tmp_path / "out"
    r = tmmoe("data", "--source", source, "--data-dir", out, "--durations", "6", "--lane-keepers", "10")
    assert r.returncode == 0, r.stderr[-3000:]
    assert "Traceback" not in r.stderr
    report = json.loads((out / "data_report.json").read_text())["processing"]["vehicles"]
    assert report["in_files"] == 7
    assert report["skipped"]["too_short_to_smooth"] == 1
    assert report["skipped"]["leaves_carriageway"] == 1
    assert report["skipped"]["no_window"] == {"6": 1}
    events = pd.read_csv(out / "events.csv")
    assert 13 in set(events.carId) and not {11, 12} & set(events.carId)
    with np.load(out / "samples_6s.npz", allow_pickle=False) as z:
        assert set(z["car_id"].tolist()) == {1, 2, 3, 4}
    text = (out / "data_report.md").read_text()
    assert "skipped: shorter than the 15-frame smoothing window | 1" in text
    assert "skipped at D = 6 s: selected but too short for any window | 1" in text


# === round two: implausible values ==========================================================
# rows 2 .. 811 of rec1.csv are car 1 (27 s at 30 Hz), frame order; row 40 is car 1, frame 38
def _value(path: Path, line: int, column: str) -> float:
    return float(field_of(path, line, column))


@pytest.mark.e2e
@pytest.mark.parametrize("value", ["1e300", "3.4028235e38", "1e13"])
def test_glitched_coordinate_is_rejected(source, tmp_path, value):
    """One finite but impossible carCenterXft (the probe's 1e300, float32 max, 1e13): not exit 0 over
    corrupted samples, but one line naming the row."""
    path = source / "rec1.csv"
    set_field(path, 40, "carCenterXft", value)
    run_data(source, tmp_path / "out", str(path), "row 40", "column 'carCenterXft'", "is outside the road",
             "--implausible drop")


@pytest.mark.e2e
def test_jump_faster_than_any_vehicle(source, tmp_path):
    path = source / "rec1.csv"
    set_field(path, 40, "carCenterXft", str(_value(path, 40, "carCenterXft") + 30.0))   # 9 m in 1/30 s
    run_data(source, tmp_path / "out", str(path), "row 40", "column 'carCenterXft'",
             "car 1 moves", "between frame 37 (row 39) and frame 38", "faster than 201 mph")


GLITCHED_FIELDS = [  # (row, column, the glitched value from the true one, message parts)
    pytest.param(40, "tailYft", lambda v: v + 150.0, ("the tail point lies", "ft from the car's centre"),
                 id="box_point_far_from_the_centre"),
    pytest.param(100, "speed", lambda v: 150, ("speed jumps from", "to 150 mph within one second"),
                 id="speed_glitch"),
    pytest.param(40, "carCenterX", lambda v: v + 400, ("px does not match carCenterXft", "10 px/ft"),
                 id="pixel_and_feet_columns_disagree"),
    pytest.param(40, "carCenterLat", lambda v: 27.5, ("degrees off the position the feet columns give",),
                 id="lat_lon_off_the_feet_position"),
]


@pytest.mark.e2e
@pytest.mark.parametrize("row, column, glitch, parts", GLITCHED_FIELDS)
def test_one_glitched_field(source, tmp_path, row, column, glitch, parts):
    path = source / "rec1.csv"
    set_field(path, row, column, str(glitch(_value(path, row, column))))
    run_data(source, tmp_path / "out", str(path), f"row {row}", f"column '{column}'", *parts)


@pytest.mark.e2e
def test_speed_in_the_wrong_unit(source, tmp_path):
    path = source / "rec1.csv"
    df = pd.read_csv(path)
    df["speed"] = df["speed"] * 1.609344          # km/h labelled mph
    df.to_csv(path, index=False)
    run_data(source, tmp_path / "out", str(path), "column 'speed'", "the speed column is 1.61 times",
             "as if the speed column in km/h", "convert the columns")


@pytest.mark.e2e
def test_reused_car_id_teleports(source, tmp_path):
    """Car 4 reappears after a gap at the far end of the road: a reused carId, not a vehicle."""
    path = source / "rec1.csv"
    t = np.arange(30, 40, 1 / 30)
    later = vehicle(4, t, 20 + 25 * (t - 30), np.full_like(t, 0.5 * W))
    df = pd.concat([valid_tracks(), later], ignore_index=True).sort_values(["frame", "car_id"], kind="stable")
    citysim_csv(df).to_csv(path, index=False)
    run_data(source, tmp_path / "out", str(path), "car 4 moves", "carId reused for another vehicle")


def _drop_run(source: Path, out: Path) -> dict:
    r = tmmoe("data", "--source", source, "--data-dir", out, "--durations", "3", "--implausible", "drop")
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads((out / "data_report.json").read_text())["processing"]


@pytest.mark.e2e
def test_drop_mode_removes_the_vehicle_everywhere(source, tmp_path):
    """--implausible drop: the glitched car is counted, listed, and no one's neighbour: the samples
    are exactly those of the file without that car."""
    glitched = tmp_path / "glitched"
    shutil.copytree(source, glitched)
    k = header_of(glitched / "rec1.csv").index("carId")
    row = next(i for i, ln in enumerate(lines_of(glitched / "rec1.csv"), 1) if i > 1 and ln.split(",")[k] == "3")
    set_field(glitched / "rec1.csv", row + 5, "carCenterXft", "1e13")
    report = _drop_run(glitched, tmp_path / "out")
    assert report["vehicles"]["skipped"]["implausible"] == 1
    (entry,) = report["vehicles"]["implausible"]
    assert entry["car_id"] == 3 and f"row {row + 5}, carCenterXft" in entry["reason"]
    assert report["vehicles"]["in_files"] == 4
    without = tmp_path / "without"
    shutil.copytree(source, without)
    df = pd.read_csv(without / "rec1.csv")
    df[df.carId != 3].to_csv(without / "rec1.csv", index=False)
    _drop_run(without, tmp_path / "ref")
    with np.load(tmp_path / "out" / "samples_3s.npz") as a, np.load(tmp_path / "ref" / "samples_3s.npz") as b:
        assert 3 not in set(a["car_id"].tolist())
        for key in ("X", "y_lon", "y_lat", "car_id", "t_end"):
            np.testing.assert_array_equal(a[key], b[key])
    assert "dropped: implausible values (--implausible drop) | 1" in (tmp_path / "out" / "data_report.md").read_text()


@pytest.mark.e2e
def test_one_and_two_frame_cars_are_both_skipped_and_counted(source, tmp_path):
    path = source / "rec1.csv"
    lines = lines_of(path)
    k = header_of(path).index("carId")
    one, two = lines[1].rstrip("\n").split(","), lines[2].rstrip("\n").split(",")
    for fields, car in ((one, "98"), (two, "99")):
        fields[k] = car
    first = lines[1].rstrip("\n").split(",")
    first[k] = "99"
    lines += [",".join(one) + "\n", ",".join(first) + "\n", ",".join(two) + "\n"]
    path.write_text("".join(lines))
    out = tmp_path / "out"
    r = tmmoe("data", "--source", source, "--data-dir", out, "--durations", "3")
    assert r.returncode == 0, r.stderr[-3000:]
    report = json.loads((out / "data_report.json").read_text())["processing"]["vehicles"]
    assert report["in_files"] == 6 and report["skipped"]["too_short_to_smooth"] == 2


@pytest.mark.e2e
def test_gapped_car_keeps_its_longest_piece_and_counts_the_rest(source, tmp_path):
    path = source / "rec1.csv"
    df = pd.read_csv(path)
    gap = (df.carId == 3) & (df.frameNum >= 300) & (df.frameNum < 330)   # 1 s missing
    df[~gap].to_csv(path, index=False)
    out = tmp_path / "out"
    r = tmmoe("data", "--source", source, "--data-dir", out, "--durations", "3")
    assert r.returncode == 0, r.stderr[-3000:]
    report = json.loads((out / "data_report.json").read_text())["processing"]["vehicles"]
    assert report["skipped"]["gap_pieces_dropped"] == 1
    assert "pieces dropped at gaps in a car's frames (longest kept) | 1" in (out / "data_report.md").read_text()


@pytest.mark.e2e
def test_dangling_symlink_is_an_error(source, tmp_path):
    link = source / "rec2.csv"
    link.symlink_to(tmp_path / "gone.csv")
    run_data(source, tmp_path / "out", str(link), "is a symbolic link to", "which does not exist",
             "restore the file it points to")


# === round two: lane markings ================================================================
@pytest.mark.e2e
def test_lane_marking_point_at_1e300(source, tmp_path):
    m = markings_csv(make_markings(noise=0.1))
    m.loc[5, "x_ft"] = 1e300
    m.to_csv(source / "lane_markings.csv", index=False)
    run_data(source, tmp_path / "out", str(source / "lane_markings.csv"), "row 7", "column 'x_ft'",
             "value 1e+300 ft is outside any plausible image", "fix that point")


@pytest.mark.e2e
def test_lane_marking_line_of_one_repeated_point(source, tmp_path):
    m = markings_csv(make_markings(noise=0.1))
    rows = np.flatnonzero(m.lineId.to_numpy() == "E2")
    m.loc[rows, ["x_ft", "y_ft"]] = m.loc[rows[0], ["x_ft", "y_ft"]].to_numpy()
    m.to_csv(source / "lane_markings.csv", index=False)
    run_data(source, tmp_path / "out", str(source / "lane_markings.csv"), f"row {rows[0] + 2}",
             "line 'E2' has 9 points but only 1 distinct position(s)", "pick at least 3 different points")


@pytest.mark.e2e
def test_crossing_lane_lines(source, tmp_path):
    m = make_markings(noise=0.1)
    e1 = np.flatnonzero(m.line_id.to_numpy() == "E1")
    m.loc[e1[5:], "y"] -= 2.5 * W                  # E1 swings over E2 and E3 halfway along
    markings_csv(m).to_csv(source / "lane_markings.csv", index=False)
    run_data(source, tmp_path / "out", str(source / "lane_markings.csv"), "lines 'E1' and 'E2' cross near",
             "a wrong lineId")


@pytest.mark.e2e
def test_lane_reconstruction_error_comes_before_any_write(source, tmp_path):
    """An error of the lane reconstruction (it needs the traffic) leaves no reader cache, and is the
    only line on stderr (no progress bar before it)."""
    m = make_markings(noise=0.1)
    m.loc[m.line_id == "E3", "y"] -= 1.8             # not a whole lane width from the edge
    markings_csv(m).to_csv(source / "lane_markings.csv", index=False)
    run_data(source, tmp_path / "out", "not a multiple of the lane width")


# === round two: damaged intermediate files ================================================
@pytest.mark.e2e
def test_truncated_reader_cache_is_rebuilt_with_a_notice(source, tmp_path):
    out = tmp_path / "out"
    first = tmmoe("data", "--source", source, "--data-dir", out, "--durations", "3")
    assert first.returncode == 0, first.stderr[-2000:]
    (cache,) = (out / ".cache").glob("*.npz")
    cache.write_bytes(cache.read_bytes()[: cache.stat().st_size // 2])
    again = tmmoe("data", "--source", source, "--data-dir", out, "--durations", "3")
    assert again.returncode == 0, again.stderr[-2000:]
    notices = [ln for ln in again.stderr.splitlines() if ln.startswith("notice:")]
    assert len(notices) == 1 and f"reader cache {cache} does not load" in notices[0], again.stderr
    assert "rebuilding it from the CSV" in notices[0]
    with np.load(cache) as z:                         # rebuilt: loads again
        assert "key" in z.files
    third = tmmoe("data", "--source", source, "--data-dir", out, "--durations", "3")
    assert "notice:" not in third.stderr
