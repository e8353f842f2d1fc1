"""lane_markings.csv reader and the opt-in CitySim lane .npy converter."""

from __future__ import annotations


import numpy as np
import pandas as pd
import pytest

from replication import cli
from replication.data import surrogate
from replication.data.lane_markings import read_lane_markings
from replication.data.lane_outlines import convert_lanes
from replication.errors import InputError


def write_markings(path, rows):
    pd.DataFrame(rows, columns=["lineId", "x_ft", "y_ft"]).to_csv(path, index=False)


def grid(n_lines=4, n_points=8):
    return [(f"L{k}", 100.0 * i, 50.0 + 12.3 * k) for k in range(n_lines) for i in range(n_points)]


def test_read_surrogate_markings(tmp_path):
    path = tmp_path / "lane_markings.csv"
    surrogate.lane_markings().to_csv(path, index=False)
    df = read_lane_markings(path)
    assert list(df.columns) == ["line_id", "x", "y"]
    counts = df.groupby("line_id").size()
    assert len(counts) == 8 and (counts >= 6).all()
    # lines of one carriageway are about one lane apart; the real median is narrower than a lane
    mid = df.groupby("line_id")["y"].mean().sort_values().to_numpy()
    np.testing.assert_allclose(np.diff(mid[:4]), 3.5, atol=0.45)
    assert 2.5 < np.diff(mid)[3] < 3.8          # (line means: the bend adds ~0.5 m to the 3.05 m)


def test_units_are_metres(tmp_path):
    path = tmp_path / "m.csv"
    write_markings(path, grid())
    df = read_lane_markings(path)
    np.testing.assert_allclose(df["x"].iloc[1], 100.0 * 0.3048)
    assert df["line_id"].iloc[0] == "L0"


@pytest.mark.parametrize("mutate, row, column, text", [
    (lambda r: r.__setitem__(3, ("L0", "abc", 1.0)), 5, "x_ft", "'abc' is not a finite number"),
    (lambda r: r.__setitem__(6, ("L0", 1.0, "")), 8, "y_ft", "empty"),
    (lambda r: r.__setitem__(2, ("L0", "nan", 1.0)), 4, "x_ft", "not a finite number"),
    (lambda r: r.__setitem__(0, ("", 1.0, 1.0)), 2, "lineId", "line id is empty"),
])
def test_bad_values(tmp_path, mutate, row, column, text):
    rows = grid()
    mutate(rows)
    path = tmp_path / "m.csv"
    write_markings(path, rows)
    with pytest.raises(InputError) as info:
        read_lane_markings(path)
    err = info.value
    assert (err.path, err.row, err.column) == (str(path), row, column), err.format()
    assert text in err.format()


def test_too_few_points_and_lines(tmp_path):
    path = tmp_path / "m.csv"
    rows = grid() + [("short", 0.0, 1.0), ("short", 10.0, 1.0)]
    write_markings(path, rows)
    with pytest.raises(InputError, match="line 'short' has 2 point") as info:
        read_lane_markings(path)
    assert info.value.row == len(grid()) + 2
    write_markings(path, grid(n_lines=3))
    with pytest.raises(InputError, match="3 marking line"):
        read_lane_markings(path)


def test_missing_column_empty_and_non_utf8(tmp_path):
    path = tmp_path / "m.csv"
    path.write_text("lineId,x_ft\nA,1\n")
    with pytest.raises(InputError, match="missing column y_ft") as info:
        read_lane_markings(path)
    assert info.value.row == 1 and info.value.column == "y_ft"
    path.write_text("")
    with pytest.raises(InputError, match="is empty"):
        read_lane_markings(path)
    path.write_bytes(b"lineId,x_ft,y_ft\nA,1,2\nB\xff,1,2\n")
    with pytest.raises(InputError, match="non-UTF-8") as info:
        read_lane_markings(path)
    assert info.value.row == 3
    with pytest.raises(InputError, match="does not exist"):
        read_lane_markings(tmp_path / "none.csv")


# --- converter -----------------------------------------------------------------
def lane_polygons(px_per_ft=2.0):
    """Three lanes of 12.3 ft in pixels, each outlined as a closed ring (a 'CitySim-like' file)."""
    polys = []
    for k in range(3):
        y0, y1 = 100 + 12.3 * k, 100 + 12.3 * (k + 1)
        xs = np.linspace(0, 2000, 6)
        ring = np.r_[np.c_[xs, np.full(6, y0)], np.c_[xs[::-1], np.full(6, y1)]]
        polys.append(ring * px_per_ft)
    arr = np.empty(3, dtype=object)
    arr[:] = polys
    return arr


def test_convert_requires_opt_in(tmp_path, capsys):
    src = tmp_path / "lanes.npy"
    np.save(src, lane_polygons(), allow_pickle=True)
    dst = tmp_path / "lane_markings.csv"
    with pytest.raises(InputError, match="runs code") as info:
        convert_lanes(src, dst, px_per_ft=2.0)
    assert "--allow-pickle" in info.value.format() and not dst.exists()
    rc = cli.main(["convert-lanes", str(src), str(dst), "--px-per-ft", "2"])
    assert rc == 2 and "--allow-pickle" in capsys.readouterr().err


def test_convert_with_opt_in(tmp_path):
    src = tmp_path / "lanes.npy"
    np.save(src, lane_polygons(), allow_pickle=True)
    dst = tmp_path / "lane_markings.csv"
    rc = cli.main(["convert-lanes", str(src), str(dst), "--allow-pickle", "--px-per-ft", "2", "--points", "9"])
    assert rc == 0
    out = pd.read_csv(dst)
    assert list(out.columns) == ["lineId", "x_ft", "y_ft"]
    per_line = out.groupby("lineId")["y_ft"]
    assert len(per_line) == 4 and (per_line.size() == 9).all()       # shared sides merged
    np.testing.assert_allclose(sorted(per_line.mean()), [100, 112.3, 124.6, 136.9], atol=1e-6)
    read_lane_markings(dst)


def test_convert_numeric_array_needs_no_pickle(tmp_path):
    polys = np.stack(list(lane_polygons(px_per_ft=1.0)))        # (3, 12, 2) float
    src = tmp_path / "lanes.npy"
    np.save(src, polys)
    dst = tmp_path / "m.csv"
    convert_lanes(src, dst, units="ft")
    assert pd.read_csv(dst)["lineId"].nunique() == 4


def test_convert_rejects_bad_input(tmp_path):
    src = tmp_path / "lanes.npy"
    np.save(src, lane_polygons(), allow_pickle=True)
    with pytest.raises(InputError, match="--px-per-ft is required"):
        convert_lanes(src, tmp_path / "o.csv", allow_pickle=True)
    with pytest.raises(InputError, match="outside 8..10"):
        convert_lanes(src, tmp_path / "o.csv", allow_pickle=True, px_per_ft=2, points=20)
    bad = tmp_path / "bad.npy"
    bad.write_bytes(b"hello")
    with pytest.raises(InputError, match="not a NumPy"):
        convert_lanes(bad, tmp_path / "o.csv", units="ft")
    one = tmp_path / "one.npy"
    arr = np.empty(1, dtype=object)
    arr[0] = lane_polygons()[0]
    np.save(one, arr, allow_pickle=True)
    with pytest.raises(InputError, match="at least 4"):
        convert_lanes(one, tmp_path / "o.csv", allow_pickle=True, px_per_ft=2)
    assert not (tmp_path / "o.csv").exists()
