"""The bad-input gallery: CitySim's lane outline files (`.npy` pickles) through `tmmoe convert-lanes`.

Each case goes through the real ``tmmoe`` CLI (or make) and is checked by
``gallery.assert_clear_error``: exit code 2, one line naming the file, row or
column, what is wrong and what to do, no traceback, nothing written. The
messages are in docs/reliability.md.
"""

from __future__ import annotations

import pickle

import numpy as np
import pandas as pd
import pytest

from gallery import (assert_clear_error, pickled_lanes,
                     tmmoe)


@pytest.mark.e2e
def test_citysim_npy_without_the_opt_in_flag(tmp_path):
    src = pickled_lanes(tmp_path / "lanes.npy")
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
def test_npy_that_is_not_numpy(tmp_path):
    src = tmp_path / "lanes.npy"
    src.write_text("lineId,x_ft,y_ft\n")
    dst = tmp_path / "out" / "lane_markings.csv"
    assert_clear_error(tmmoe("convert-lanes", src, dst, "--px-per-ft", "10"), str(src),
                       "is not a NumPy .npy file (no .npy or pickle header)", "give the lane file")
    assert not dst.parent.exists()


@pytest.mark.e2e
@pytest.mark.parametrize("payload, message", [
    (pickle.dumps({"lanes": [1, 2, 3]}, protocol=2)[:-5], "could not be unpickled"),     # a cut-short pickle
    (pickle.dumps(42, protocol=2), "holds a Python int, not an array of lane polygons"),
], ids=["broken pickle", "pickle that is not an array"])
def test_convert_lanes_pickle_with_the_opt_in_flag(tmp_path, payload, message):
    src = tmp_path / "lanes.npy"
    src.write_bytes(payload)
    dst = tmp_path / "out" / "lane_markings.csv"
    assert_clear_error(tmmoe("convert-lanes", src, dst, "--px-per-ft", "10", "--allow-pickle"), str(src), message)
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
