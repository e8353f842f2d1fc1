"""Causal inputs: every input of a window uses only frames up to its last step; targets stay the paper's."""

from __future__ import annotations

import numpy as np
import pytest

from replication.processing import pipeline, smoothing
from toys import W, make_markings, toy_traffic, vehicle

pytestmark = pytest.mark.unit


@pytest.mark.parametrize("n", [1, 2, 5, 15])
def test_end_point_weights_reproduce_any_line_at_its_last_sample(n):
    w = smoothing.end_point_weights(n)
    k = np.arange(n)
    assert w.sum() == pytest.approx(1.0)
    assert w @ (3.0 - 0.7 * k) == pytest.approx(3.0 - 0.7 * (n - 1))


def test_causal_positions_have_no_lag_on_a_constant_speed_track_and_ignore_the_future():
    t = np.arange(0, 4, 1 / 30)
    track = vehicle(1, t, 10 + 25 * t, np.full_like(t, 1.5 * W))
    past = smoothing.causal_positions(track)
    assert np.allclose(past["x"], track["x"]) and np.allclose(past["bb3_y"], track["bb3_y"])
    # noise after frame 60 changes nothing at or before it (the centred mean moves 7 frames earlier)
    noisy = track.copy()
    later = noisy["frame"] > 60
    noisy.loc[later, "x"] += np.random.default_rng(0).normal(0, 0.5, later.sum())
    again = smoothing.causal_positions(noisy)
    upto = (track["frame"] <= 60).to_numpy()
    assert np.array_equal(again["x"].to_numpy()[upto], past["x"].to_numpy()[upto])
    assert not np.allclose(again["x"].to_numpy()[~upto], past["x"].to_numpy()[~upto])
    centred = smoothing.smooth_and_downsample(noisy)
    assert not np.allclose(centred.loc[centred["frame"] == 54, "x"], track.loc[track["frame"] == 54, "x"])


def test_causal_positions_start_again_after_a_gap():
    t = np.arange(0, 2, 1 / 30)
    track = vehicle(1, t, 10 + 25 * t, np.full_like(t, 1.5 * W))
    track = track[(track["frame"] < 20) | (track["frame"] >= 30)].reset_index(drop=True)
    track.loc[track["frame"] < 20, "y"] += 5.0          # a different offset before the gap
    past = smoothing.causal_positions(track)
    first_after = track.index[track["frame"] == 30][0]
    assert past.loc[first_after, "y"] == pytest.approx(track.loc[first_after, "y"])


@pytest.fixture(scope="module")
def chains():
    """The toy traffic through the chain, and again with car 3's frames after 15 s perturbed."""
    tracks = toy_traffic()
    markings = make_markings()
    base = pipeline.run_chain(tracks, markings, durations=(3,), lane_keepers=10)
    changed = tracks.copy()
    later = (changed["car_id"] == 3) & (changed["t"] > 15.0)
    gen = np.random.default_rng(1)
    for col in smoothing.POSITION_COLUMNS:
        changed.loc[later, col] += gen.normal(0, 0.3, later.sum())
    return base, pipeline.run_chain(changed, markings, durations=(3,), lane_keepers=10)


def test_causal_samples_have_the_paper_windows_labels_and_targets(chains):
    base, _ = chains
    paper, causal = base.samples[3], base.causal_samples[3]
    for key in ("y_intent", "y_lon", "y_lat", "recording", "car_id", "t_end"):
        assert np.array_equal(paper[key], causal[key]), key
    assert paper["X"].shape == causal["X"].shape
    assert not np.allclose(paper["X"], causal["X"])
    # on the straight toy road the two processings agree to centimetres on position
    lon = base.feature_names.index("lon")
    assert np.max(np.abs(paper["X"][..., lon] - causal["X"][..., lon])) < 0.05


def test_no_causal_input_sees_a_frame_after_its_window_end(chains):
    base, changed = chains
    names = base.feature_names
    for arrays_of in (lambda r: r.causal_samples[3], lambda r: r.samples[3]):
        a, b = arrays_of(base), arrays_of(changed)
        assert np.array_equal(a["t_end"], b["t_end"]) and np.array_equal(a["car_id"], b["car_id"])
    a, b = base.causal_samples[3], changed.causal_samples[3]
    # every window ending at or before 15 s is the same, whoever's inputs it holds (car 3 is a neighbour too)
    early = a["t_end"] <= 15.0 + 1e-9
    assert early.any() and np.array_equal(a["X"][early], b["X"][early])
    # the paper's centred inputs of car 3 see 0.23-0.43 s past the window end: windows ending just before 15 s move
    p, q = base.samples[3], changed.samples[3]
    near = (p["car_id"] == 3) & (p["t_end"] > 14.6) & (p["t_end"] <= 15.0 + 1e-9)
    assert near.any()
    v_lat = names.index("v_lat")
    assert not np.array_equal(p["X"][near][..., v_lat], q["X"][near][..., v_lat])
    # the targets are the paper's own in both processings: they do move with the future
    assert not np.array_equal(a["y_lat"][a["car_id"] == 3], b["y_lat"][b["car_id"] == 3])


def test_causal_velocity_follows_a_lane_change_without_the_future():
    tracks = toy_traffic(westbound=False)
    result = pipeline.run_chain(tracks, make_markings(), durations=(3,), lane_keepers=10)
    causal = result.causal_samples[3]
    v_lat = result.feature_names.index("v_lat")
    car1 = causal["car_id"] == 1          # its lane change starts at 14 s (3 s long)
    last = causal["X"][car1][:, -1, v_lat]
    t_end = causal["t_end"][car1]
    before = t_end <= 14.0 + 1e-9
    assert before.any() and np.all(np.abs(last[before]) < 0.02)
    assert (np.abs(last[t_end >= 14.6]) > 0.1).all()
