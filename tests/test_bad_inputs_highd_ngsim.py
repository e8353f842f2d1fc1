"""The bad-input gallery: the highD and NGSIM readers (replication/data/highd.py, ngsim.py).

Each case goes through the real ``tmmoe`` CLI (or make) and is checked by
``gallery.assert_clear_error``: exit code 2, one line naming the file, row or
column, what is wrong and what to do, no traceback, nothing written. The
messages are in docs/reliability.md.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from gallery import (run_data, set_field)


# --- the gallery: the highD and NGSIM readers (replication/data/highd.py, ngsim.py) ----------------
def _scene(fmt: str, base: Path) -> Path:
    from scenes import write_highd_scene, write_ngsim_scene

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
    set_field(src / file, 6 if file == "01_tracks.csv" else 2, column, value)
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
    set_field(path, 6, column, value)
    run_data(src, tmp_path / "out", str(path), *needles)


@pytest.mark.e2e
def test_an_ngsim_file_of_two_locations_without_one_chosen(tmp_path):
    src = _scene("ngsim", tmp_path)
    path = next(src.glob("*.csv"))
    frame = pd.read_csv(path)
    pd.concat([frame, frame.assign(Location="i-80")]).to_csv(path, index=False)
    run_data(src, tmp_path / "out", str(path), "2 locations (i-80, us-101)", "--location")
