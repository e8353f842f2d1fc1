"""15-frame moving average, 10 Hz down-sampling and derivatives (paper Fig. 7)."""

from __future__ import annotations

import numpy as np

from replication.processing import smoothing
from toys import W, vehicle


def test_moving_average_keeps_lines_and_removes_noise():
    t = np.arange(0, 10, 1 / 30)
    clean = vehicle(1, t, 25 * t, np.full_like(t, 1.5 * W))
    noisy = clean.copy()
    gen = np.random.default_rng(0)
    for col in smoothing.POSITION_COLUMNS:
        noisy[col] = clean[col] + gen.normal(0, 0.1, len(t))
    s_clean = smoothing.smooth_and_downsample(clean)
    s_noisy = smoothing.smooth_and_downsample(noisy)
    # straight uniform motion is unchanged by a centred average
    ref = clean.set_index("frame").loc[s_clean["frame"]]
    assert np.allclose(s_clean["x"], ref["x"]) and np.allclose(s_clean["y"], ref["y"])
    # noise sd drops by about sqrt(15)
    resid = (s_noisy["y"].to_numpy() - ref["y"].to_numpy()).std()
    assert resid < 0.1 / np.sqrt(15) * 1.5
    # 10 Hz on the recording clock, 7 frames dropped at each end
    assert (s_clean["frame"] % 3 == 0).all()
    assert np.allclose(np.diff(s_clean["t"]), 0.1)
    assert s_clean["frame"].min() >= 7 and s_clean["frame"].max() <= len(t) - 1 - 7


def test_gap_keeps_longest_contiguous_piece():
    t = np.arange(0, 10, 1 / 30)
    v = vehicle(5, t, 25 * t, np.full_like(t, 1.5 * W))
    v = v[(v["t"] < 2.0) | (v["t"] > 2.5)]     # a 0.5 s tracking gap
    out = smoothing.smooth_and_downsample(v)
    assert out["t"].min() > 2.5 and np.allclose(np.diff(out["frame"]), 3)


def test_derivative_central_and_one_sided():
    car = np.array([0, 0, 0, 0, 1, 1])
    val = np.array([0.0, 1.0, 4.0, 9.0, 5.0, 7.0])
    got = smoothing.derivative(val, car, 0.5)
    assert np.allclose(got, [2.0, 4.0, 8.0, 10.0, 4.0, 4.0])
