"""The bad-input gallery: each bad file through the real ``tmmoe`` CLI (and make).

Every case runs ``tmmoe data --source DIR --data-dir OUT`` (or ``tmmoe
convert-lanes``) in a subprocess and checks the contract of
replication/errors.py: exit code 2, one line on stderr naming the file, the
row and/or column, what is wrong and what to do, no traceback, and nothing
written (no cache, no output directory). The reader's error paths are
covered function by function in test_citysim.py; here they are end to end.
Valid tracks that cannot be used are skipped and counted, not fatal.

Beyond malformed files: physically implausible values (glitched
coordinates, jumps, scales), damaged intermediate files, file-system failures
(of `tmmoe simulate` too), the order of validation and make's stamps. The exact message each case prints is in
docs/reliability.md.
"""

from __future__ import annotations

import errno
import json
import os
import pickle
import resource
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from test_processing_toys import W, citysim_csv, make_markings, markings_csv, toy_traffic, vehicle

ROOT = Path(__file__).resolve().parent.parent
TMMOE = ROOT / ".venv" / "bin" / "tmmoe"


# --- a valid source directory and ways to break it ---------------------------------
def _valid_tracks() -> pd.DataFrame:
    return toy_traffic(westbound=False)


@pytest.fixture(scope="module")
def valid(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("valid")
    citysim_csv(_valid_tracks()).to_csv(d / "rec1.csv", index=False)
    markings_csv(make_markings(noise=0.1)).to_csv(d / "lane_markings.csv", index=False)
    return d


@pytest.fixture
def source(valid, tmp_path) -> Path:
    """A fresh copy of the valid source directory, to be broken by a test."""
    d = tmp_path / "citysim"
    shutil.copytree(valid, d)
    return d


def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines(keepends=True)


def _header(path: Path) -> list[str]:
    return _lines(path)[0].rstrip("\n").split(",")


def _set_field(path: Path, line: int, column: str, value: str) -> None:
    """Replace one field of 1-based ``line`` (the header is line 1)."""
    lines = _lines(path)
    k = _header(path).index(column)
    fields = lines[line - 1].rstrip("\n").split(",")
    fields[k] = value
    lines[line - 1] = ",".join(fields) + "\n"
    path.write_text("".join(lines))


def _field(path: Path, line: int, column: str) -> str:
    return _lines(path)[line - 1].rstrip("\n").split(",")[_header(path).index(column)]


# --- running the CLI and checking the answer ----------------------------------------
def _env() -> dict:
    return {**os.environ, "TF_CPP_MIN_LOG_LEVEL": "2", "PYTHONHASHSEED": "0"}


def tmmoe(*args) -> subprocess.CompletedProcess:
    return subprocess.run([str(TMMOE), *map(str, args)], cwd=ROOT, capture_output=True, text=True,
                          env=_env(), timeout=120)


def assert_clear_error(r: subprocess.CompletedProcess, *needles: str, after_progress: bool = False) -> str:
    """Exit 2, no traceback, one ``error:`` line on stderr containing every needle; returns it.

    With ``after_progress`` (a failure found while writing, after processing)
    the progress bar's lines may come first; the error still has a line of its own.
    """
    assert r.returncode == 2, (r.returncode, r.stdout[-2000:], r.stderr[-2000:])
    assert "Traceback" not in r.stderr and "Traceback" not in r.stdout, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    if after_progress:
        lines = [ln for ln in lines if not ln.startswith("processing:")]
    assert len(lines) == 1, r.stderr
    message = lines[0]
    assert message.startswith("error: "), message
    for needle in needles:
        assert needle in message, (needle, message)
    # every message ends with what to do about it (the hint after the last ". ")
    assert message.count(". ") >= 1, message
    _gallery(message)
    return message


def _gallery(message: str) -> None:
    """Collect ``message`` for docs/reliability.md (with TMMOE_GALLERY set)."""
    if os.environ.get("TMMOE_GALLERY"):
        with open(os.environ["TMMOE_GALLERY"], "a", encoding="utf-8") as fh:
            fh.write(f"{os.environ.get('PYTEST_CURRENT_TEST', '?').split(' ')[0]}\t{message}\n")


def run_data(source: Path, out: Path, *needles: str) -> str:
    """``tmmoe data`` on ``source``: a clear error, and nothing written to ``out``."""
    message = assert_clear_error(tmmoe("data", "--source", source, "--data-dir", out), *needles)
    assert not out.exists(), sorted(p.name for p in out.rglob("*"))
    return message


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
    _set_field(path, 9, "speed", "fast")
    run_data(source, tmp_path / "out", str(path), "row 9", "column 'speed'", "'fast' is not a number",
             "fix or delete that line")


@pytest.mark.parametrize("value, what", [("nan", "is missing (empty or NaN)"), ("", "is missing"),
                                         ("inf", "is not finite (inf)"), ("-inf", "is not finite (-inf)")])
@pytest.mark.e2e
def test_nan_or_infinite_coordinate(source, tmp_path, value, what):
    path = source / "rec1.csv"
    _set_field(path, 40, "carCenterYft", value)
    run_data(source, tmp_path / "out", str(path), "row 40", "column 'carCenterYft'", what,
             "must be a finite number")


@pytest.mark.e2e
def test_duplicated_car_and_frame(source, tmp_path):
    path = source / "rec1.csv"
    lines = _lines(path)
    lines.insert(21, lines[20])                 # line 21 appears again as line 22
    path.write_text("".join(lines))
    car, frame = _field(path, 21, "carId"), _field(path, 21, "frameNum")
    run_data(source, tmp_path / "out", str(path), "row 22", "column 'frameNum'",
             f"car {car} has frame {frame} twice (also on line 21)", "delete the duplicated line")


@pytest.mark.e2e
def test_frames_out_of_order_within_a_car(source, tmp_path):
    path = source / "rec1.csv"
    lines = _lines(path)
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
    path.write_text(_lines(path)[0])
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
    _set_field(source / "rec2.csv", 5, "carCenterXft", "x")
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


def _pickled_lanes(path: Path) -> Path:
    """A CitySim-like lane file: a pickled object array of lane outlines (pixels)."""
    lanes = np.empty(3, dtype=object)
    for k in range(3):
        y0 = 100.0 + 37.5 * k
        lanes[k] = np.array([[0, y0], [2000, y0], [2000, y0 + 37.5], [0, y0 + 37.5]], float)
    with open(path, "wb") as fh:
        np.save(fh, lanes, allow_pickle=True)
    return path


@pytest.mark.e2e
def test_citysim_npy_without_the_opt_in_flag(tmp_path):
    src = _pickled_lanes(tmp_path / "lanes.npy")
    dst = tmp_path / "out" / "lane_markings.csv"
    r = tmmoe("convert-lanes", src, dst, "--px-per-ft", "10")
    assert_clear_error(r, str(src), "holds a pickled object array", "rerun with --allow-pickle")
    assert not dst.parent.exists()
    # with the flag the same file converts (its rectangles have two vertices per side: the lines are
    # resampled), and the result is a valid markings file
    ok = tmmoe("convert-lanes", src, dst, "--px-per-ft", "10", "--allow-pickle", "--points", "10")
    assert ok.returncode == 0, ok.stderr
    assert pd.read_csv(dst)["lineId"].nunique() == 4
    assert [p.name for p in dst.parent.iterdir()] == ["lane_markings.csv"]


@pytest.mark.e2e
def test_citysim_lane_outline_without_two_long_sides(tmp_path):
    """A real Freeway B file with one vertex dragged across the road: the outline is named."""
    from replication.data.freeway_b import LANE_FILE

    lanes = np.load(LANE_FILE, allow_pickle=True)
    arr = np.empty(len(lanes), dtype=object)
    arr[:] = [np.asarray(p, float).reshape(-1, 2) for p in lanes]
    arr[2][len(arr[2]) // 4] += [0.0, 2000.0]
    src = tmp_path / "lanes.npy"
    np.save(src, arr, allow_pickle=True)
    dst = tmp_path / "out" / "lane_markings.csv"
    assert_clear_error(tmmoe("convert-lanes", src, dst, "--px-per-ft", "2.2", "--allow-pickle"), str(src),
                       "lane outline 2 has", "outline 2")
    assert not dst.parent.exists()


@pytest.mark.e2e
def test_a_line_of_spaces_in_a_trajectory_file(source, tmp_path):
    path = source / "rec1.csv"
    lines = path.read_text().splitlines(keepends=True)
    lines.insert(10, "   \n")
    path.write_text("".join(lines))
    run_data(source, tmp_path / "out", str(path), "row 11", "holds only spaces")


@pytest.mark.e2e
def test_a_damaged_run_file_is_named_by_verify_runs(tmp_path):
    from replication import io
    from replication import profiles
    from replication.scheduling import plan, verify

    spec = plan.table1_runs(profiles.get_profile("smoke"))[0]
    files = spec.files(tmp_path / "results")
    files.result.parent.mkdir(parents=True)
    io.write_npz(files.predictions, lon_pred=np.arange(500.0))
    io.write_json(files.history, {"epoch": [1]})
    io.write_json(files.result, {"run": {"kind": "baselines"}, "files": verify.digests(files.result)})
    files.predictions.write_bytes(files.predictions.read_bytes()[:-50])
    assert_clear_error(tmmoe("verify-runs", "--profile", "smoke", "--results-dir", tmp_path / "results"),
                       files.predictions.name, "is damaged or was changed after the run", "rerun `make table1`")


@pytest.mark.e2e
def test_npy_that_is_not_numpy(tmp_path):
    src = tmp_path / "lanes.npy"
    src.write_text("lineId,x_ft,y_ft\n")
    dst = tmp_path / "out" / "lane_markings.csv"
    assert_clear_error(tmmoe("convert-lanes", src, dst, "--px-per-ft", "10"), str(src),
                       "is not a NumPy .npy file (no .npy or pickle header)", "give the lane file")
    assert not dst.parent.exists()


@pytest.mark.e2e
def test_broken_pickle_with_the_opt_in_flag(tmp_path):
    src = tmp_path / "lanes.npy"
    src.write_bytes(pickle.dumps({"lanes": [1, 2, 3]}, protocol=2)[:-5])   # a cut-short pickle
    dst = tmp_path / "out" / "lane_markings.csv"
    assert_clear_error(tmmoe("convert-lanes", src, dst, "--px-per-ft", "10", "--allow-pickle"), str(src),
                       "could not be unpickled")
    assert not dst.parent.exists()


# --- through make ---------------------------------------------------------------------------
@pytest.mark.e2e
@pytest.mark.slow
def test_make_data_on_a_bad_source_exits_2_with_the_same_message(source, tmp_path):
    path = source / "rec1.csv"
    _set_field(path, 9, "speed", "fast")
    direct = run_data(source, tmp_path / "direct", str(path))
    out = tmp_path / "out"
    r = subprocess.run(["make", "--no-print-directory", "data", f"CITYSIM_DIR={source}", f"DATA_DIR={out}"],
                       cwd=ROOT, capture_output=True, text=True, env=_env(), timeout=120)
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
    citysim_csv(pd.concat([_valid_tracks(), extra], ignore_index=True)).to_csv(source / "rec1.csv", index=False)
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
    return float(_field(path, line, column))


@pytest.mark.e2e
@pytest.mark.parametrize("value", ["1e300", "3.4028235e38", "1e13"])
def test_glitched_coordinate_is_rejected(source, tmp_path, value):
    """One finite but impossible carCenterXft (the probe's 1e300, float32 max, 1e13): not exit 0 over
    corrupted samples, but one line naming the row."""
    path = source / "rec1.csv"
    _set_field(path, 40, "carCenterXft", value)
    run_data(source, tmp_path / "out", str(path), "row 40", "column 'carCenterXft'", "is outside the road",
             "--implausible drop")


@pytest.mark.e2e
def test_jump_faster_than_any_vehicle(source, tmp_path):
    path = source / "rec1.csv"
    _set_field(path, 40, "carCenterXft", str(_value(path, 40, "carCenterXft") + 30.0))   # 9 m in 1/30 s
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
    _set_field(path, row, column, str(glitch(_value(path, row, column))))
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
    df = pd.concat([_valid_tracks(), later], ignore_index=True).sort_values(["frame", "car_id"], kind="stable")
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
    k = _header(glitched / "rec1.csv").index("carId")
    row = next(i for i, ln in enumerate(_lines(glitched / "rec1.csv"), 1) if i > 1 and ln.split(",")[k] == "3")
    _set_field(glitched / "rec1.csv", row + 5, "carCenterXft", "1e13")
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
    lines = _lines(path)
    k = _header(path).index("carId")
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


def test_the_samples_writer_refuses_non_finite_values(tmp_path):
    from replication.errors import InputError
    from replication.processing import samples
    arrays = {"X": np.zeros((2, 30, 3), np.float32), "y_intent": np.zeros(2, np.int64),
              "y_lon": np.zeros((2, 30), np.float32), "y_lat": np.zeros((2, 30), np.float32),
              "recording": np.array(["r", "r"]), "car_id": np.array([7, 8]), "t_end": np.zeros(2)}
    arrays["X"][1, 4, 2] = np.inf
    path = tmp_path / "samples_3s.npz"
    with pytest.raises(InputError) as info:
        samples.write_samples(path, arrays, ["a", "b", "c"], ["g", "g", "g"])
    assert "refusing to write 1 sample(s) with NaN or infinite values in X (first: sample 1, step 4, " \
           "feature 'c', car 8 of 'r')" in info.value.format()
    assert not path.exists() and not list(tmp_path.iterdir())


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


@pytest.mark.e2e
def test_truncated_samples_file_names_the_file_and_the_command(tmp_path):
    from protocol_fixtures import make_samples
    path = make_samples(tmp_path / "samples_3s.npz", 3, n_vehicles=10, windows=3)
    path.write_bytes(path.read_bytes()[:300])
    r = tmmoe("baselines", "--profile", "smoke", "--duration", "3", "--split", "random", "--fold", "0",
              "--data-dir", tmp_path, "--out", tmp_path / "runs" / "b.json")
    assert_clear_error(r, str(path), "does not load, the file is damaged or incomplete",
                       "delete it and rebuild it with `make data`")
    assert not (tmp_path / "runs").exists()


def test_truncated_keras_file_names_the_file_and_the_command(tmp_path):
    import keras

    from replication import io
    from replication.errors import InputError
    model = keras.Sequential([keras.Input((3,)), keras.layers.Dense(2)])
    path = tmp_path / "m.keras"
    model.save(path)
    path.write_bytes(path.read_bytes()[:-200])
    with pytest.raises(InputError) as info:
        io.load_keras(path, rebuild="`make table1`")
    text = info.value.format()
    assert text.startswith(f"{path}: is not a readable Keras model archive") or \
        text.startswith(f"{path}: is not a complete Keras model archive"), text
    assert "delete it and rebuild it with `make table1`" in text and "File not found" not in text


@pytest.mark.e2e
def test_convert_lanes_pickle_that_is_not_an_array(tmp_path):
    src = tmp_path / "lanes.npy"
    src.write_bytes(pickle.dumps(42, protocol=2))
    dst = tmp_path / "out" / "lane_markings.csv"
    assert_clear_error(tmmoe("convert-lanes", src, dst, "--px-per-ft", "10", "--allow-pickle"), str(src),
                       "holds a Python int, not an array of lane polygons")
    assert not dst.parent.exists()


@pytest.mark.e2e
def test_convert_lanes_npy_header_claiming_a_huge_shape(tmp_path):
    src = tmp_path / "lanes.npy"
    with open(src, "wb") as fh:
        np.lib.format.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False,
                                                  "shape": (10 ** 12, 4, 2)})
        fh.write(b"\0" * 64)
    dst = tmp_path / "out" / "lane_markings.csv"
    assert_clear_error(tmmoe("convert-lanes", src, dst, "--units", "ft"), str(src),
                       "announces a float64 array of shape (1000000000000, 4, 2)", "holds 64 bytes of data")
    assert not dst.parent.exists()


# === round two: file-system failures ========================================================
def _read_only_dir(tmp_path: Path):
    """A directory this process cannot write: chmod for a normal user, a read-only tmpfs for root."""
    d = tmp_path / "ro"
    d.mkdir()
    if os.geteuid() != 0:
        d.chmod(0o555)
        return d, lambda: d.chmod(0o755)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(d)], capture_output=True)
    if r.returncode != 0:
        pytest.skip("running as root and cannot mount a read-only file system")
    return d, lambda: subprocess.run(["umount", str(d)], check=False)


@pytest.fixture
def read_only(tmp_path):
    d, undo = _read_only_dir(tmp_path)
    yield d
    undo()


@pytest.mark.e2e
def test_read_only_output_directory(source, read_only, tmp_path):
    out = read_only / "out"
    r = tmmoe("data", "--source", source, "--data-dir", out)
    msg = assert_clear_error(r, str(out), f"cannot be created: {read_only}", "choose a writable output "
                             "directory (give another --data-dir)")
    assert "read-only file system" in msg or "not writable (permission denied)" in msg
    src = _pickled_lanes(tmp_path / "lanes.npy")
    r = tmmoe("convert-lanes", src, read_only / "lane_markings.csv", "--px-per-ft", "10", "--allow-pickle")
    assert_clear_error(r, str(read_only), "choose a writable output directory")
    assert not list(read_only.iterdir())


def _small_fs(tmp_path: Path, size: str):
    """A tmpfs of ``size`` at TMP/full (skips unless root can mount one); returns it and its unmount."""
    if os.geteuid() != 0:
        pytest.skip("mounting a small file system needs root")
    d = tmp_path / "full"
    d.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(d)], capture_output=True)
    if r.returncode != 0:
        pytest.skip("cannot mount a small tmpfs here")
    return d, lambda: subprocess.run(["umount", str(d)], check=False)


@pytest.fixture
def full_fs(tmp_path):
    d, undo = _small_fs(tmp_path, "64k")
    yield d
    undo()


@pytest.mark.e2e
def test_full_file_system(source, full_fs):
    out = full_fs / "out"
    r = tmmoe("data", "--source", source, "--data-dir", out)
    assert_clear_error(r, str(out), "could not write the file: no space left on the device",
                       "free some space or choose an output directory on another disk", after_progress=True)
    assert not out.exists()
    assert not list(full_fs.iterdir())


@pytest.mark.e2e
def test_file_size_limit(source, tmp_path):
    """A write that fails half way (here: a 64 kB file-size limit) leaves no file and no directory."""
    out = tmp_path / "out"

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (64 * 1024, 64 * 1024))

    r = subprocess.run([str(TMMOE), "data", "--source", str(source), "--data-dir", str(out)], cwd=ROOT,
                       capture_output=True, text=True, env=_env(), timeout=120, preexec_fn=limit)
    assert_clear_error(r, str(out), "could not write the file: the file exceeds the allowed file size",
                       after_progress=True)
    assert not out.exists()


# --- tmmoe simulate on a failing disk: SUMO exits 0 when it cannot write its output ------------
SIM = ("--minutes", "0.2")


@pytest.mark.e2e
def test_simulate_on_a_full_file_system(full_fs):
    """SUMO's cut-off output is recognised (not read as "no vehicle"); --out is removed again."""
    out = full_fs / "out"
    r = tmmoe("simulate", "--out", out, *SIM)
    assert_clear_error(r, f"{out}: could not write SUMO's output (fcd.csv): no space left on the device",
                       "free some space or choose an output directory on another disk")
    assert not list(full_fs.iterdir())


@pytest.mark.e2e
def test_simulate_fills_the_disk_with_its_output_files(tmp_path):
    """Room for SUMO's output but not for the surrogate's files: no partial file, no --out."""
    d, undo = _small_fs(tmp_path, "3m")
    try:
        out = d / "out"
        r = tmmoe("simulate", "--out", out, *SIM)
        assert_clear_error(r, f"{out / 'freewayb_surrogate.csv'}: could not write the file: no space left on "
                           "the device", "free some space or choose an output directory on another disk")
        assert not list(d.iterdir())
    finally:
        undo()


@pytest.mark.e2e
def test_simulate_under_a_file_size_limit(tmp_path):
    """SUMO under a 64 kB file-size limit: named as such; the directories it made are removed."""
    out = tmp_path / "new" / "out"

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (64 * 1024, 64 * 1024))

    r = subprocess.run([str(TMMOE), "simulate", "--out", str(out), *SIM], cwd=ROOT, capture_output=True,
                       text=True, env=_env(), timeout=120, preexec_fn=limit)
    assert_clear_error(r, f"{out}: could not write SUMO's output (fcd.csv): the file exceeds the allowed "
                       "file size", "raise the file-size limit (ulimit -f)")
    assert not (tmp_path / "new").exists()


def _cli(capsys, *args) -> subprocess.CompletedProcess:
    """``tmmoe ARGS`` in this process (so that a test can make a write fail), as a CompletedProcess."""
    from replication import cli
    rc = cli.main([str(a) for a in args])
    captured = capsys.readouterr()
    return subprocess.CompletedProcess(args, rc, captured.out, captured.err)


@pytest.mark.e2e
def test_simulate_with_sumo_output_cut_short(tmp_path, monkeypatch, capsys):
    """Without root: SUMO's output cut short (as a full disk or a quota leaves it) is named, not read."""
    real_run = subprocess.run

    def run(cmd, **kwargs):
        proc = real_run(cmd, **kwargs)
        if Path(cmd[0]).name.startswith("sumo"):
            fcd = Path(kwargs["cwd"]) / "fcd.csv"
            data = fcd.read_bytes()
            keep = len(data) // 2
            fcd.write_bytes(data[:keep - (data[keep - 1:keep] == b"\n")])
        return proc

    monkeypatch.setattr(subprocess, "run", run)
    out = tmp_path / "out"
    assert_clear_error(_cli(capsys, "simulate", "--out", out, *SIM),
                       f"{out}: could not write SUMO's output (fcd.csv): the file is incomplete (its last line "
                       "is cut off)", "check the disk (free space, quota)")
    assert not out.exists()


def test_simulate_when_a_sumo_tool_fails(tmp_path, monkeypatch, capsys):
    """A SUMO tool that exits non-zero for another reason: its last message in one line, nothing left."""
    real_run = subprocess.run

    def run(cmd, **kwargs):
        if Path(cmd[0]).name.startswith("netconvert"):
            return subprocess.CompletedProcess(cmd, 3, "", "Warning: x\nError: could not load road.edg.xml\n\n")
        return real_run(cmd, **kwargs)

    monkeypatch.setattr(subprocess, "run", run)
    out = tmp_path / "out"
    assert_clear_error(_cli(capsys, "simulate", "--out", out, *SIM),
                       f"{out}: netconvert failed with exit code 3 (Error: could not load road.edg.xml)",
                       "check the SUMO installation")
    assert not out.exists()


@pytest.mark.e2e
def test_simulate_failing_to_write_keeps_an_older_surrogate_whole(tmp_path, monkeypatch, capsys):
    """The three files are renamed only when all are written: a failure changes none of the old ones."""
    from replication.data import surrogate
    out = tmp_path / "out"
    out.mkdir()
    names = (surrogate.TRAJECTORY_FILE, surrogate.LANE_FILE, surrogate.SETTINGS_FILE)
    for name in names:
        (out / name).write_text(f"old {name}\n")

    def full(self, path, *args, **kwargs):
        Path(path).write_text("part")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(pd.DataFrame, "to_csv", full)          # the lane markings, the second file
    assert_clear_error(_cli(capsys, "simulate", "--out", out, *SIM),
                       f"{out / surrogate.LANE_FILE}: could not write the file: no space left on the device",
                       "free some space or choose an output directory on another disk")
    assert sorted(p.name for p in out.iterdir()) == sorted(names)
    assert all((out / name).read_text() == f"old {name}\n" for name in names)


@pytest.mark.e2e
def test_output_paths_taken_by_a_file_or_a_directory(source, tmp_path):
    taken = tmp_path / "afile"
    taken.write_text("")
    assert_clear_error(tmmoe("data", "--source", source, "--data-dir", taken), str(taken),
                       "is a file, not a directory", "give another --data-dir")
    assert_clear_error(tmmoe("data", "--source", source, "--data-dir", taken / "sub"), str(taken / "sub"),
                       f"cannot be created: {taken} is a file, not a directory")
    out = tmp_path / "out"
    (out / "samples_6s.npz").mkdir(parents=True)
    assert_clear_error(tmmoe("data", "--source", source, "--data-dir", out), str(out / "samples_6s.npz"),
                       "is a directory, where this command writes a file of that name")
    assert sorted(p.name for p in out.iterdir()) == ["samples_6s.npz"]
    assert_clear_error(tmmoe("convert-lanes", _pickled_lanes(tmp_path / "l.npy"), out, "--px-per-ft", "10",
                             "--allow-pickle"), str(out), "is a directory, not a file")


@pytest.mark.e2e
def test_stale_temporary_files_of_killed_writers_are_removed(source, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    dead = out / ".events.4194305.abcd.tmp.csv"             # above any pid_max: a killed writer's
    alive = out / f".events.{os.getpid()}.efgh.tmp.csv"     # a running writer's: kept
    foreign = out / ".events.notes.tmp.csv"                 # not ours
    for p in (dead, alive, foreign):
        p.write_text("partial")
    r = tmmoe("data", "--source", source, "--data-dir", out, "--durations", "3")
    assert r.returncode == 0, r.stderr[-2000:]
    assert not dead.exists() and alive.exists() and foreign.exists()


# === round two: make's stamps ===============================================================
def _make(*args, **env) -> subprocess.CompletedProcess:
    return subprocess.run(["make", "--no-print-directory", *args], cwd=ROOT, capture_output=True, text=True,
                          env={**_env(), **env}, timeout=300)


@pytest.mark.e2e
def test_make_data_stamp_knows_its_source(valid, tmp_path):
    src = tmp_path / "city sim"                       # a space in CITYSIM_DIR
    shutil.copytree(valid, src)
    out = tmp_path / "out"
    args = ("data", f"CITYSIM_DIR={src}", f"DATA_DIR={out}", "DATA_ARGS=--durations 3 6 9")

    def ran(r):
        assert r.returncode == 0, (r.stdout[-2000:], r.stderr[-2000:])
        return "tmmoe data" in r.stdout

    assert ran(_make(*args))
    assert f"source {src}" in (out / ".source").read_text()
    assert not ran(_make(*args))                      # up to date
    (out / ".source").unlink()                        # a .done from before the record: trusted once
    assert not ran(_make(*args)) and (out / ".source").is_file()
    (out / "samples_6s.npz").unlink()
    assert ran(_make(*args)) and (out / "samples_6s.npz").is_file()   # a deleted samples file is rebuilt
    assert not ran(_make(*args))
    df = pd.read_csv(src / "rec1.csv")
    df[df.carId != 4].to_csv(src / "rec1.csv", index=False)           # the source changes
    assert ran(_make(*args))
    assert not ran(_make(*args))
    assert ran(_make(*args[:-1], "DATA_ARGS=--durations 3 6 9 --stride 4"))   # the settings change
    other = tmp_path / "other"
    shutil.copytree(valid, other)
    assert ran(_make("data", f"CITYSIM_DIR={other}", f"DATA_DIR={out}"))      # another source, same files


@pytest.mark.e2e
def test_make_citysim_outputs_default_to_their_own_directories(tmp_path):
    r = _make("-n", "data", f"CITYSIM_DIR={tmp_path / 'a b'}")
    assert f"--source '{tmp_path / 'a b'}' --data-dir 'data/citysim'" in r.stdout, r.stdout + r.stderr
    r = _make("-n", "status", f"CITYSIM_DIR={tmp_path}")
    assert "--results-dir results/citysim" in r.stdout, r.stdout + r.stderr
    r = _make("-n", "status", f"CITYSIM_DIR={tmp_path}", "PROFILE=smoke")
    assert "--results-dir results/citysim/smoke" in r.stdout, r.stdout + r.stderr
    r = _make("-n", "data")
    assert "--source 'data/surrogate' --data-dir 'data'" in r.stdout, r.stdout + r.stderr


@pytest.mark.parametrize("variable, goal, flag", [("DATA_DIR", "data", "--data-dir"),
                                                  ("RESULTS_DIR", "table1", "--results-dir"),
                                                  ("FIGURES_DIR", "figures", "--figures-dir")])
@pytest.mark.e2e
def test_make_refuses_a_directory_with_a_space(tmp_path, variable, goal, flag):
    """make cannot name targets under a path with a space: one line before anything runs, exit 2."""
    spaced = tmp_path / "my dir"
    others = {"DATA_DIR": tmp_path / "data", "RESULTS_DIR": tmp_path / "results"}
    others[variable] = spaced
    r = _make(goal, *(f"{k}={v}" for k, v in others.items()), f"{variable}={spaced}")
    assert r.returncode == 2, (r.stdout[-2000:], r.stderr[-2000:])
    assert not r.stdout.strip(), r.stdout
    (line,) = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert f"*** {variable}='{spaced}' contains a space" in line, line
    assert "give a path without spaces (a symlink to that directory will do)" in line, line
    assert f"call the tmmoe commands directly: their {flag} takes any path" in line, line
    _gallery(line)
    assert not list(tmp_path.iterdir())


@pytest.mark.e2e
def test_tmmoe_data_takes_paths_with_spaces(valid, tmp_path):
    """What make refuses, the command itself accepts: source and data directory with spaces."""
    src = tmp_path / "city sim"
    shutil.copytree(valid, src)
    out = tmp_path / "my data" / "out put"
    r = tmmoe("data", "--source", src, "--data-dir", out, "--durations", "3")
    assert r.returncode == 0, r.stderr[-2000:]
    assert (out / "samples_3s.npz").is_file() and (out / "events.csv").is_file()
    assert str(src) in (out / "data_report.json").read_text()


@pytest.mark.e2e
def test_other_commands_on_a_read_only_directory(read_only, tmp_path):
    """`baselines` and `run` fail at once, when they take the run's lock in the output directory."""
    from protocol_fixtures import make_samples
    make_samples(tmp_path / "samples_3s.npz", 3, n_vehicles=10, windows=3)
    out = read_only / "runs"
    r = tmmoe("baselines", "--profile", "smoke", "--duration", "3", "--split", "random", "--fold", "0",
              "--data-dir", tmp_path, "--out", out / "b.json")
    assert_clear_error(r, str(out), "could not create the directory", "choose a writable output directory")
    r = tmmoe("run", "--profile", "smoke", "--model", "lstm", "--duration", "3", "--split", "random",
              "--fold", "0", "--data-dir", tmp_path, "--out", out / "x.json")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-2000:]
    (line,) = [ln for ln in r.stderr.splitlines() if ln.startswith("error: ")]
    assert str(out) in line and "could not create the directory" in line and line.endswith("output directory"), line
    assert not list(tmp_path.glob("**/*.lock"))


# --- the gallery: the highD and NGSIM readers (replication/data/highd.py, ngsim.py) ----------------
def _scene(fmt: str, base: Path) -> Path:
    from test_adapters import write_highd_scene, write_ngsim_scene

    d = base / fmt
    (write_highd_scene if fmt == "highd" else write_ngsim_scene)(d)
    return d


@pytest.mark.e2e
@pytest.mark.parametrize("file,column,value,needles", [
    ("01_tracks.csv", "x", "fast", ("01_tracks.csv: row 6, column 'x'", "'fast' is not a finite number")),
    ("01_tracks.csv", "y", "", ("01_tracks.csv: row 6, column 'y'", "the value is missing")),
    ("01_tracksMeta.csv", "drivingDirection", "3", ("01_tracksMeta.csv", "column 'drivingDirection'", "neither 1")),
    ("01_recordingMeta.csv", "lowerLaneMarkings", "22.91;x;26.71",
     ("01_recordingMeta.csv", "column 'lowerLaneMarkings'", "is not a ';'-separated list")),
])
def test_a_bad_highd_file(tmp_path, file, column, value, needles):
    src = _scene("highd", tmp_path)
    _set_field(src / file, 6 if file == "01_tracks.csv" else 2, column, value)
    run_data(src, tmp_path / "out", str(src / file), *needles)


@pytest.mark.e2e
def test_a_highd_file_without_a_column(tmp_path):
    src = _scene("highd", tmp_path)
    path = src / "01_tracks.csv"
    path.write_text(path.read_text().replace("xVelocity", "xSpeed", 1))
    run_data(src, tmp_path / "out", str(path), "row 1, column 'xVelocity'", "missing column")


@pytest.mark.e2e
@pytest.mark.parametrize("column,value,needles", [
    ("Local_Y", "north", ("row 6, column 'Local_Y'", "'north' is not a finite number")),
    ("Local_X", "", ("row 6, column 'Local_X'", "the value is missing")),
])
def test_a_bad_ngsim_file(tmp_path, column, value, needles):
    src = _scene("ngsim", tmp_path)
    path = next(src.glob("*.csv"))
    _set_field(path, 6, column, value)
    run_data(src, tmp_path / "out", str(path), *needles)


@pytest.mark.e2e
def test_an_ngsim_file_of_two_locations_without_one_chosen(tmp_path):
    src = _scene("ngsim", tmp_path)
    path = next(src.glob("*.csv"))
    frame = pd.read_csv(path)
    pd.concat([frame, frame.assign(Location="i-80")]).to_csv(path, index=False)
    run_data(src, tmp_path / "out", str(path), "2 locations (i-80, us-101)", "--location")
