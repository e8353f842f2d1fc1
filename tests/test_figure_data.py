"""What `tmmoe data` saves for the data figures, and Figs. 6 to 9 drawn from it alone."""

from __future__ import annotations

import shutil

import numpy as np
import pandas as pd
import pytest

from replication import cli
from replication.data import citysim, lane_markings
from replication.errors import InputError
from replication.plots import data_figures, inputs, style
from replication.processing import figure_data, lane_reconstruction, roadframe, smoothing
from toys import citysim_csv, make_markings, markings_csv, toy_traffic

pytestmark = pytest.mark.e2e   # each test reads what `tmmoe data` wrote


@pytest.fixture(scope="module")
def processed(tmp_path_factory):
    """`tmmoe data` on a hand-built CitySim source; returns (source, data_dir)."""
    base = tmp_path_factory.mktemp("figure-data")
    source, data = base / "source", base / "data"
    source.mkdir()
    citysim_csv(toy_traffic()).to_csv(source / "rec1.csv", index=False)
    markings_csv(make_markings(noise=0.1)).to_csv(source / "lane_markings.csv", index=False)
    assert cli.main(["data", "--source", str(source), "--data-dir", str(data), "--lane-keepers", "2",
                     "--durations", "3", "--stride", "4"]) == 0
    return source, data


def test_road_file_rebuilds_the_reconstructed_road(processed):
    source, data = processed
    markings = lane_markings.read_lane_markings(source / "lane_markings.csv")
    tracks = citysim.read_trajectories(citysim.find_trajectory_files(source))
    road = lane_reconstruction.reconstruct_lanes(markings, tracks)
    saved, saved_markings = figure_data.read_road(data)
    assert saved.names == road.names and saved.segment_length == road.segment_length
    for name in road.names:
        a, b = road.carriageways[name], saved.carriageways[name]
        assert (a.n_lanes, a.lane_width, a.line_ids, a.line_k) == (b.n_lanes, b.lane_width, b.line_ids, b.line_k)
        for k in range(a.n_lanes + 1):
            np.testing.assert_array_equal(a.line_points(k), b.line_points(k))
    pd.testing.assert_frame_equal(saved_markings, markings[["line_id", "x", "y"]].reset_index(drop=True),
                                  check_dtype=False)


def test_example_vehicles_are_saved_raw_and_smoothed(processed):
    source, data = processed
    view = inputs.load_data(data)
    event = view.example_lane_change()
    assert event["intention"] in ("LCL", "LCR") and np.isfinite(event["lce_end_s"])
    raw = view.raw_of(event["recording"], event["carId"])
    tracks = citysim.read_trajectories(citysim.find_trajectory_files(source))
    same = tracks[(tracks["recording"] == event["recording"]) & (tracks["car_id"] == event["carId"])]
    np.testing.assert_array_equal(raw["x"].to_numpy(), same["x"].to_numpy())
    steps = view.steps_of([(event["recording"], event["carId"])])
    assert len(steps) == pytest.approx(len(raw) / 3, abs=6)   # 30 Hz -> 10 Hz, minus the smoothing ends
    keys = list(zip(view.example_vehicles()["recording"], view.example_vehicles()["carId"]))
    assert keys == view.trajectory_keys and len(view.steps_of(keys)) > 0
    assert len(view.cloud[0]) == min(figure_data.MAX_CLOUD_POINTS, len(tracks))
    with pytest.raises(InputError, match="not all in figure_vehicles.npz"):
        view.steps_of([(event["recording"], 10**6)])


def test_data_figures_draw_without_the_trajectory_files(processed, tmp_path):
    _, data = processed
    copy = tmp_path / "data"
    shutil.copytree(data, copy, ignore=shutil.ignore_patterns(".cache"))
    view = inputs.load_data(copy)
    plt = style.pyplot()
    for name in ("fig06_lane_reconstruction", "fig07_smoothing", "fig08_trajectories", "fig09_lane_change"):
        fig = getattr(data_figures, name)(view)
        assert fig.axes, name
        plt.close(fig)


def test_missing_or_foreign_figure_data_are_input_errors(processed, tmp_path):
    _, data = processed
    with pytest.raises(InputError, match="road.json not found.*tmmoe data"):
        inputs.load_data(tmp_path)
    shutil.copy(data / figure_data.ROAD_FILE, tmp_path)
    (tmp_path / figure_data.VEHICLES_FILE).write_bytes(b"not an npz")
    with pytest.raises(InputError, match="not a figure-vehicles file"):
        inputs.load_data(tmp_path)


def test_no_lane_change_is_saved_as_none_and_said_when_drawn(processed, tmp_path):
    source, data = processed
    markings = lane_markings.read_lane_markings(source / "lane_markings.csv")
    tracks = citysim.read_trajectories(citysim.find_trajectory_files(source))
    road, _ = figure_data.read_road(data)
    events = pd.read_csv(data / "events.csv", dtype={"recording": str})
    keepers = events[events["intention"] == "LK"].reset_index(drop=True)
    steps = roadframe.to_road_frame(smoothing.smooth_and_downsample(tracks), road)
    figure_data.write_figure_data(tmp_path, tracks, markings, road, keepers, steps)
    shutil.copy(data / "events.csv", tmp_path)
    view = inputs.load_data(tmp_path)
    assert view.lane_change_keys == [] and 0 < len(view.example_vehicles()) <= 3
    with pytest.raises(InputError, match="no lane change"):
        view.example_lane_change()
