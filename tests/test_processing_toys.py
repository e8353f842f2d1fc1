"""The hand-built vehicles of :mod:`toys` have the geometry they claim."""

from __future__ import annotations

import numpy as np

from toys import LENGTH, WIDTH, W, vehicle


def test_vehicle_box_is_consistent():
    t = np.arange(0, 3, 1 / 30)
    v = vehicle(1, t, 10 + 25 * t, np.full_like(t, 1.5 * W))
    assert np.allclose(np.hypot(v.head_x - v.tail_x, v.head_y - v.tail_y), LENGTH)
    assert np.allclose(np.hypot(v.bb1_x - v.bb4_x, v.bb1_y - v.bb4_y), WIDTH)
    # front-right corner of +x traffic lies below (larger y than) the front-left one
    assert (v.bb1_y > v.bb4_y).all()
