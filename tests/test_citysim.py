"""CitySim reader: round trip on generated files, every validation error path, the cache."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from replication import config
from replication.data import citysim, surrogate
from replication.data.citysim import find_trajectory_files, read_trajectories
from replication.errors import InputError


def toy_frames() -> pd.DataFrame:
    """Two vehicles on the surrogate road: an eastbound car and a westbound semi, frame order."""
    a = pd.DataFrame({"frame": np.arange(0, 10), "s": 100.0 + 30.0 * np.arange(10) / 30, "y": -7.75,
                      "angle": 90.0, "speed": 30.0, "sumo_lane": 1, "direction": 1, "type": "car", "vid": 1})
    b = pd.DataFrame({"frame": np.arange(3, 13), "s": 500.0 - 25.0 * np.arange(10) / 30, "y": 7.75,
                      "angle": 270.0, "speed": 25.0, "sumo_lane": 1, "direction": 0, "type": "semi", "vid": 2})
    return pd.concat([a, b]).sort_values(["frame", "vid"], kind="stable").reset_index(drop=True)


def write_toy(path, noise=True):
    frames = toy_frames()
    cols = surrogate.frames_to_citysim(frames, np.random.default_rng(0) if noise else _ZeroRng())
    surrogate.write_citysim_csv(path, cols)
    return frames, cols


class _ZeroRng:
    def normal(self, loc, scale, size):
        return np.zeros(size)


@pytest.fixture
def toy(tmp_path):
    path = tmp_path / "rec.csv"
    write_toy(path)
    return path


def lines(path):
    return path.read_text().splitlines(keepends=True)


def expect_error(path, row=None, column=None, text=None):
    with pytest.raises(InputError) as info:
        read_trajectories(path)
    err = info.value
    assert err.path == str(path)
    if row is not None:
        assert err.row == row, err.format()
    if column is not None:
        assert err.column == column, err.format()
    if text is not None:
        assert text in err.format(), err.format()
    return err


# --- round trip --------------------------------------------------------------
def test_round_trip_si_and_order(tmp_path):
    path = tmp_path / "rec.csv"
    frames, cols = write_toy(path, noise=False)
    df = read_trajectories(path)
    assert list(df.columns) == list(citysim.OUTPUT_COLUMNS)
    assert (df["recording"] == "rec").all()
    assert df["car_id"].is_monotonic_increasing
    for _, g in df.groupby("car_id"):
        assert g["frame"].is_monotonic_increasing
    car1 = df[df["car_id"] == 1]
    X, Y = surrogate.road_to_image(frames.loc[frames.vid == 1, "s"].to_numpy(), np.full(10, -7.75))
    np.testing.assert_allclose(car1["x"], X, atol=0.001 * config.FT_TO_M)
    np.testing.assert_allclose(car1["y"], Y, atol=0.001 * config.FT_TO_M)
    np.testing.assert_allclose(car1["speed"], 30.0, atol=1e-3 * config.MPH_TO_MS)
    np.testing.assert_allclose(df["t"], df["frame"] / 30.0)
    # the box: head - tail is the vehicle length, bb1/bb4 front corners 1.85 m apart (car)
    length = np.hypot(car1["head_x"] - car1["tail_x"], car1["head_y"] - car1["tail_y"])
    np.testing.assert_allclose(length, 4.7, atol=0.002)
    width = np.hypot(car1["bb1_x"] - car1["bb4_x"], car1["bb1_y"] - car1["bb4_y"])
    np.testing.assert_allclose(width, 1.85, atol=0.002)
    # eastbound: driving +x, vehicle's right side (bb1, bb2) is below (larger y) in the image
    assert (car1["bb1_y"] > car1["bb4_y"]).all() and (car1["head_x"] > car1["tail_x"]).all()
    assert df["lane_id"].dtype == np.int64 and df["car_id"].dtype == np.int64
    assert np.isfinite(df[["lat", "lon"]].to_numpy()).all()


def test_several_files_are_sorted_by_recording(tmp_path):
    write_toy(tmp_path / "b.csv")
    write_toy(tmp_path / "a.csv")
    files = find_trajectory_files(tmp_path)
    assert [p.name for p in files] == ["a.csv", "b.csv"]
    df = read_trajectories(files)
    assert list(pd.unique(df["recording"])) == ["a", "b"]
    assert len(df) == 2 * len(toy_frames())


def test_find_files_skips_lane_markings_and_rejects_empty(tmp_path):
    (tmp_path / "lane_markings.csv").write_text("lineId,x_ft,y_ft\n")
    with pytest.raises(InputError, match="no trajectory CSV"):
        find_trajectory_files(tmp_path)
    with pytest.raises(InputError, match="not a directory"):
        find_trajectory_files(tmp_path / "nope")


# --- validation errors: file, row, column ---------------------------------------
def test_missing_column(toy):
    text = lines(toy)
    header = text[0].rstrip("\n").split(",")
    k = header.index("laneId")
    out = [",".join(v for j, v in enumerate(t.rstrip("\n").split(",")) if j != k) + "\n" for t in text]
    toy.write_text("".join(out))
    expect_error(toy, row=1, column="laneId", text="missing column laneId")


def _set_value(path, line, column, value):
    text = lines(path)
    header = text[0].rstrip("\n").split(",")
    fields = text[line - 1].rstrip("\n").split(",")
    fields[header.index(column)] = value
    text[line - 1] = ",".join(fields) + "\n"
    path.write_text("".join(text))


def test_not_a_number(toy):
    _set_value(toy, 5, "speedx" if False else "speed", "fast")
    expect_error(toy, row=5, column="speed", text="'fast' is not a number")


def test_empty_value(toy):
    _set_value(toy, 7, "carCenterYft", "")
    expect_error(toy, row=7, column="carCenterYft", text="empty")


def test_not_finite(toy):
    _set_value(toy, 4, "headXft", "inf")
    expect_error(toy, row=4, column="headXft", text="not finite")


def test_non_integer_frame(toy):
    _set_value(toy, 3, "frameNum", "1.5")
    expect_error(toy, row=3, column="frameNum", text="not an integer")


def test_duplicated_car_frame(toy):
    text = lines(toy)
    text.insert(4, text[3])           # line 4 repeated as line 5
    toy.write_text("".join(text))
    expect_error(toy, row=5, column="frameNum", text="twice")


def test_frames_out_of_order(toy):
    text = lines(toy)
    text[1], text[2] = text[2], text[1]   # car 1's frames 1 and 0 swapped (lines 2 and 3)
    toy.write_text("".join(text))
    err = expect_error(toy, column="frameNum", text="comes after")
    assert err.row == 3


def test_single_frame_car(toy):
    text = lines(toy)
    fields = text[-1].rstrip("\n").split(",")
    fields[1] = "99"
    text.append(",".join(fields) + "\n")
    toy.write_text("".join(text))
    # valid input: read like a 2-frame car; `tmmoe data` skips and counts both (test_bad_inputs_citysim.py)
    df = read_trajectories(toy)
    assert (df["car_id"] == 99).sum() == 1


def test_empty_file(tmp_path):
    path = tmp_path / "empty.csv"
    path.write_bytes(b"")
    expect_error(path, row=1, text="is empty")


def test_header_only(toy):
    toy.write_text(lines(toy)[0])
    expect_error(toy, row=2, text="no data rows")


def test_truncated_last_line(toy):
    text = "".join(lines(toy))
    toy.write_text(text[:-40])        # cut in the middle of the last line, no line end
    n = len(lines(toy))
    expect_error(toy, row=n, text="truncated")


def test_non_utf8_bytes(toy):
    text = lines(toy)
    raw = "".join(text[:5]).encode() + text[5].replace("4", "\xff", 1).encode("latin-1") + "".join(text[6:]).encode()
    toy.write_bytes(raw)
    expect_error(toy, row=6, text="non-UTF-8")


def test_extra_field(toy):
    text = lines(toy)
    text[8] = text[8].rstrip("\n") + ",1\n"
    toy.write_text("".join(text))
    expect_error(toy, row=9, text="fields")


def test_bom_and_crlf_are_accepted(toy):
    before = read_trajectories(toy)
    toy.write_bytes(b"\xef\xbb\xbf" + toy.read_bytes().replace(b"\n", b"\r\n"))
    pd.testing.assert_frame_equal(read_trajectories(toy), before)


def test_blank_lines_are_skipped_and_rows_keep_their_file_line_numbers(toy):
    before = read_trajectories(toy)
    text = lines(toy)
    toy.write_text("".join(text[:6]) + "\n" + "".join(text[6:]) + "\n\n")   # one inside, two at the end
    after = read_trajectories(toy)
    pd.testing.assert_frame_equal(after, before)
    # errors after a skipped line name the line of the file, not of the data
    _set_value(toy, 9, "speed", "fast")                     # file line 9 = data line 8 of the original
    expect_error(toy, row=9, column="speed", text="'fast' is not a number")
    _set_value(toy, 9, "speed", "-3")
    expect_error(toy, row=9, column="speed", text="negative")
    # CRLF exports with a trailing empty line too
    toy.write_bytes(("".join(text) + "\n").replace("\n", "\r\n").encode())
    pd.testing.assert_frame_equal(read_trajectories(toy), before)


def test_a_line_of_spaces_is_named(toy):
    text = lines(toy)
    text.insert(3, "   \n")
    toy.write_text("".join(text))
    expect_error(toy, row=4, text="holds only spaces")


def test_missing_file(tmp_path):
    expect_error(tmp_path / "nope.csv", text="does not exist")


def test_cli_prints_one_line_and_exits_2(tmp_path, capsys):
    from replication import cli
    path = tmp_path / "x.csv"
    path.write_bytes(b"")
    with pytest.raises(InputError):
        read_trajectories(path)
    rc = cli.main(["convert-lanes", str(tmp_path / "none.npy"), str(tmp_path / "o.csv")])
    assert rc == 2
    assert capsys.readouterr().err.startswith("error: ")


# --- cache -------------------------------------------------------------------
def test_cache_is_reused_and_invalidated(toy, tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    first = read_trajectories(toy, cache_dir=cache)
    files = list(cache.glob("*.npz"))
    assert len(files) == 1 and not list(cache.glob(".*tmp*"))

    calls = []
    real = citysim._read_one
    monkeypatch.setattr(citysim, "_read_one", lambda p: calls.append(p) or real(p))
    again = read_trajectories(toy, cache_dir=cache)
    assert calls == []
    pd.testing.assert_frame_equal(first, again)

    # a changed file (size/mtime) is re-read and re-validated
    _set_value(toy, 5, "speed", "bad")
    with pytest.raises(InputError, match="not a number"):
        read_trajectories(toy, cache_dir=cache)
    assert len(calls) == 1


def test_damaged_cache_is_rebuilt(toy, tmp_path):
    cache = tmp_path / "cache"
    first = read_trajectories(toy, cache_dir=cache)
    (file,) = cache.glob("*.npz")
    file.write_bytes(b"not a zip")
    again = read_trajectories(toy, cache_dir=cache)
    pd.testing.assert_frame_equal(first, again)


def test_failed_read_leaves_no_cache(toy, tmp_path):
    _set_value(toy, 5, "speed", "bad")
    cache = tmp_path / "cache"
    with pytest.raises(InputError):
        read_trajectories(toy, cache_dir=cache)
    assert not cache.exists() or not any(cache.iterdir())


# --- plausibility ----------------------------------------------------------------
def test_plausibility_on_cached_data_names_the_same_row(toy, tmp_path):
    """The cache keeps each row's line number, so a check on cached data points at the file's line."""
    cache = tmp_path / "cache"
    df = read_trajectories(toy, cache_dir=cache)
    x_ft = df["x"].to_numpy() / config.FT_TO_M
    # an extent (with its 100 m margin) that the eastbound car's first rows leave on the left
    cut = float(np.sort(x_ft)[len(x_ft) // 2]) * config.FT_TO_M
    plaus = citysim.Plausibility(extent=(cut + 100.5, cut + 300.0, -1e4, 1e4))
    errors = []
    for _ in range(2):                                   # from the CSV (first) and from the cache
        with pytest.raises(InputError) as info:
            read_trajectories(toy, cache_dir=cache, plausibility=plaus)
        errors.append(info.value)
    assert errors[0].format() == errors[1].format()
    raw = pd.read_csv(toy)
    line = int(errors[0].row)
    value = raw.iloc[line - 2][errors[0].column]
    assert f"value {value:.6g} ft is outside the road" in errors[0].format()


def test_drop_mode_lists_the_dropped_car(toy):
    text = lines(toy)
    header = text[0].rstrip("\n").split(",")
    k = header.index("carCenterXft")
    fields = text[3].rstrip("\n").split(",")
    car = int(float(fields[header.index("carId")]))
    fields[k] = "1e13"
    text[3] = ",".join(fields) + "\n"
    toy.write_text("".join(text))
    with pytest.raises(InputError, match="row 4, column 'carCenterXft'"):
        read_trajectories(toy, plausibility=citysim.Plausibility(extent=(0.0, 1000.0, -1e3, 1e3)))
    plaus = citysim.Plausibility(extent=(0.0, 1000.0, -1e3, 1e3), mode="drop")
    df = read_trajectories(toy, plausibility=plaus)
    assert car not in set(df["car_id"]) and len(df["car_id"].unique()) == 1
    ((rec, dropped, reason),) = plaus.dropped
    assert (rec, dropped) == ("rec", car) and reason.startswith("row 4, carCenterXft: value 1e+13 ft")


def test_damaged_cache_prints_one_notice(toy, tmp_path, capsys):
    cache = tmp_path / "cache"
    read_trajectories(toy, cache_dir=cache)
    (file,) = cache.glob("*.npz")
    file.write_bytes(file.read_bytes()[:100])
    capsys.readouterr()
    read_trajectories(toy, cache_dir=cache)
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(f"notice: reader cache {file} does not load (")
    read_trajectories(toy, cache_dir=cache)
    assert capsys.readouterr().err == ""
