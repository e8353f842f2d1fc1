"""Windows, labels and targets (paper, Driving Intention Labeling): traceable and leak-free."""

from __future__ import annotations

import numpy as np
import pytest

from replication import config
from replication.processing import pipeline, samples
from toys import make_markings, toy_traffic


def test_window_ends_stop_before_lce_and_leave_the_horizon():
    t = np.round(np.arange(100) * 0.1, 4)
    ends = samples.window_ends(t, 30, 5, None)
    assert ends[-1] == 99 - config.HORIZON_STEPS and ends[0] >= 29 and np.all(np.diff(ends) == 5)
    ends = samples.window_ends(t, 30, 5, lce_start=5.0)
    assert ends[-1] == 49 and ends[0] == 29
    assert len(samples.window_ends(t, 90, 1, lce_start=5.0)) == 0


def _tracks():
    return toy_traffic().sort_values(["recording", "car_id", "frame"]).reset_index(drop=True)


@pytest.fixture(scope="module")
def chain():
    return pipeline.run_chain(_tracks(), make_markings(), durations=(3, 6, 9), stride=3)


def test_labels_and_lce_boundary(chain):
    ev = chain.events.set_index("carId")
    assert ev.loc[1, "intention"] == "LCL" and ev.loc[2, "intention"] == "LCR"
    for d, a in chain.samples.items():
        assert a["X"].shape[1:] == (10 * d, len(chain.feature_names))
        assert a["y_lon"].shape == a["y_lat"].shape == (len(a["X"]), 30)
        for car, t_end, y in zip(a["car_id"], a["t_end"], a["y_intent"]):
            e = ev.loc[car]
            if e["intention"] == "LK":
                assert y == 0
                continue
            assert t_end < e["lce_start_s"]                       # no window crosses the LCE start
            in_lcd = e["lcd_start_s"] - 1e-6 <= t_end < e["lce_start_s"]
            assert y == (config.INTENT_INDEX[e["intention"]] if in_lcd else 0)
    a = chain.samples[3]
    assert {0, 1, 2} <= set(a["y_intent"].tolist())


def test_every_sample_traces_back_and_targets_are_not_in_x(chain):
    rows = chain.rows.set_index(["recording", "car_id", "t"]).sort_index()
    names = chain.feature_names
    lon_i, lat_i = names.index("lon"), names.index("lat")
    for d, a in chain.samples.items():
        for i in range(len(a["X"])):
            key = (a["recording"][i], a["car_id"][i])
            times = np.round(a["t_end"][i] + 0.1 * np.arange(-10 * d + 1, 31), 4)
            track = rows.loc[key]
            seq = track.iloc[np.searchsorted(np.round(track.index.to_numpy(), 4), times - 1e-6)]
            assert np.allclose(np.round(seq.index.to_numpy(), 4), times)     # contiguous, traced by time
            past, future = seq.iloc[:10 * d], seq.iloc[10 * d:]
            assert np.allclose(a["X"][i][:, lon_i], past["s"], atol=1e-3)
            assert np.allclose(a["X"][i][:, lat_i], past["lat"], atol=1e-4)
            assert np.allclose(a["y_lon"][i], future["s"] - past["s"].iloc[-1], atol=1e-3)
            assert np.allclose(a["y_lat"][i], future["lat"] - past["lat"].iloc[-1], atol=1e-4)
            # the future positions never appear in the input window
            assert a["X"][i][:, lon_i].max() < future["s"].min() - 1.0


def test_samples_file_roundtrip_without_pickle(chain, tmp_path):
    a = chain.samples[6]
    path = samples.write_samples(tmp_path / "samples_6s.npz", a, chain.feature_names, chain.feature_groups)
    with np.load(path, allow_pickle=False) as z:
        assert set(z.files) == {"X", "y_intent", "y_lon", "y_lat", "recording", "car_id", "t_end",
                                "feature_names", "feature_groups"}
        assert z["X"].dtype == np.float32 and z["y_intent"].dtype == np.int64 and z["car_id"].dtype == np.int64
        assert z["recording"].dtype.kind == "U" and z["feature_groups"].dtype.kind == "U"
        assert np.array_equal(z["X"], a["X"]) and list(z["feature_names"]) == chain.feature_names


def test_chain_is_deterministic(chain):
    again = pipeline.run_chain(_tracks(), make_markings(), durations=(3, 6, 9), stride=3)
    assert again.events.equals(chain.events)
    for d in (3, 6, 9):
        assert np.array_equal(again.samples[d]["X"], chain.samples[d]["X"])
