"""Lane reconstruction (paper Fig. 6) recovers known lines from noisy picked points."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from replication.data import line_fit
from replication.errors import InputError
from replication.processing import lane_reconstruction
from toys import LEFT, W, make_markings, line_offsets, vehicle, EDGE_Y0


def _traffic():
    t = np.arange(0, 5, 1 / 30)
    cars = [vehicle(i + 1, t, 20 + 25 * t, np.full_like(t, (i % 3 + 0.5) * W)) for i in range(3)]
    cars += [vehicle(i + 10, t, 20 + 25 * t, np.full_like(t, (i % 3 + 0.5) * W), direction="-x")
             for i in range(3)]
    return pd.concat(cars, ignore_index=True)


def _true_offset(point):
    """Lateral offset along LEFT of the +x carriageway from its true right edge."""
    return (point - np.array([0.0, EDGE_Y0])) @ LEFT


def test_recovers_lines_and_directions_from_noisy_points():
    road = lane_reconstruction.reconstruct_lanes(make_markings(noise=0.15, seed=3), _traffic())
    assert road.names == ["+x", "-x"]
    plus, minus = road.carriageways["+x"], road.carriageways["-x"]
    assert plus.n_lanes == minus.n_lanes == 3
    assert plus.line_ids == ("E0", "E1", "E2", "E3") and minus.line_ids == ("W0", "W1", "W2", "W3")
    assert plus.forward[0] > 0 > minus.forward[0]
    true = line_offsets()
    errors = []
    for c, prefix, sign in ((plus, "E", 1.0), (minus, "W", -1.0)):
        for k in range(4):
            pts = c.line_points(k)
            got = np.array([_true_offset(p) for p in pts])
            errors.append(np.abs(got - true[f"{prefix}{k}"]).max())
    # raw picking noise is 0.15 m per point; the reconstruction is far better than a single point
    assert max(errors) < 0.25     # the local-quadratic window follows bends; on a straight road it pays a little noise
    # lateral positions: a vehicle on the +x middle lane centre is 1.5 w from the right edge
    mid = np.array([0.0, EDGE_Y0]) + 300 * np.array([np.cos(np.arctan2(8, 680)), np.sin(np.arctan2(8, 680))]) \
        + 1.5 * W * LEFT
    assert plus.lateral_from_edge(mid[0], mid[1]) == pytest.approx(1.5 * W, abs=0.1)


def test_reconstruction_is_exact_without_noise_and_orientation_free():
    markings = make_markings(noise=0.0)
    traffic = _traffic()
    road = lane_reconstruction.reconstruct_lanes(markings, traffic)
    c = road.carriageways["+x"]
    for k in range(4):
        got = np.array([_true_offset(p) for p in c.line_points(k)])
        assert np.allclose(got, k * W, atol=1e-9)
    # the same site rotated by 90 degrees (road along the image y axis)
    rot = lambda x, y: (-y + 100.0, x)  # noqa: E731
    m2 = markings.copy()
    m2["x"], m2["y"] = rot(markings["x"], markings["y"])
    t2 = traffic.copy()
    for a in ("", "head_", "tail_"):
        xs, ys = (f"{a}x", f"{a}y") if a else ("x", "y")
        t2[xs], t2[ys] = rot(traffic[xs], traffic[ys])
    road2 = lane_reconstruction.reconstruct_lanes(m2, t2)
    assert road2.names == ["+y", "-y"]
    assert road2.carriageways["+y"].line_ids == ("E0", "E1", "E2", "E3")


def test_one_direction_only_and_line_spacing_errors():
    markings = make_markings().query("line_id.str.startswith('E')")
    plus_only = _traffic().query("car_id < 10")
    road = lane_reconstruction.reconstruct_lanes(markings, plus_only)
    assert road.names == ["+x"] and road.carriageways["+x"].n_lanes == 3
    broken = markings.copy()
    broken.loc[broken.line_id == "E2", "y"] -= 1.6   # E2 now 1.6 m off its lane line
    with pytest.raises(InputError, match="E2.*not a multiple of the lane width"):
        lane_reconstruction.reconstruct_lanes(broken, plus_only)
    with pytest.raises(InputError, match="missing column 'x'"):
        lane_reconstruction.reconstruct_lanes(markings.drop(columns="x"), plus_only)


def test_missing_divider_keeps_lane_multiples():
    markings = make_markings().query("line_id != 'E1'")
    road = lane_reconstruction.reconstruct_lanes(markings, _traffic())
    c = road.carriageways["+x"]
    assert c.line_ids == ("E0", "E2", "E3") and c.line_k == (0, 2, 3) and c.n_lanes == 3


def test_moving_average_shrinks_at_ends():
    assert np.allclose(lane_reconstruction.moving_average(np.array([0.0, 3.0, 6.0, 9.0]), 3), [1.5, 3.0, 6.0, 7.5])


def test_reconstructed_edge_is_smooth_so_straight_driving_has_no_lateral_velocity_at_fixed_places():
    from replication.processing import roadframe, smoothing

    for seed in range(3):
        road = lane_reconstruction.reconstruct_lanes(make_markings(noise=0.15, seed=seed), _traffic())
        c = road.carriageways["+x"]
        grid_step = np.diff(c.knots_s)
        assert np.allclose(grid_step, grid_step[0]) and grid_step[0] <= lane_reconstruction.GRID_STEP_M + 1e-9
        slope = np.diff(c.knots_edge) / grid_step
        # the slope of a smooth curve changes little per metre; a knot-wise linear line jumps at every knot
        assert np.abs(np.diff(slope)).max() < 5e-5        # curvature below 1 / (20 km)
        # a car driving exactly parallel to the true lines: lateral velocity ~0 everywhere
        t = np.arange(0, 26, 1 / 30)
        car = vehicle(1, t, 10 + 25 * t, np.full_like(t, 1.5 * W))
        steps = roadframe.to_road_frame(smoothing.smooth_and_downsample(car), road)
        assert np.abs(steps["v_lat"]).max() < 0.08      # below the 0.1 m/s that starts an LCD


def test_smooth_line_is_exact_for_straight_points_and_handles_one_point():
    s = np.array([0.0, 100.0, 250.0, 600.0])
    grid = np.linspace(-10, 700, 50)
    np.testing.assert_allclose(line_fit.smooth_line(s, 2.0 + 0.01 * s, grid, 80.0), 2.0 + 0.01 * grid, atol=1e-9)
    np.testing.assert_allclose(line_fit.smooth_line(s[:1], np.array([3.0]), grid, 80.0), 3.0)


def test_edge_extends_linearly_beyond_the_marking_points():
    road = lane_reconstruction.reconstruct_lanes(make_markings(noise=0.0), _traffic())
    c = road.carriageways["+x"]
    for s in (-30.0, c.length + 30.0):       # beyond the first and the last picked point
        p = np.array([0.0, EDGE_Y0]) + (s + 0.0) * np.array([np.cos(np.arctan2(8, 680)), np.sin(np.arctan2(8, 680))])
        p = p + 1.5 * W * LEFT
        assert c.lateral_from_edge(p[0], p[1]) == pytest.approx(1.5 * W, abs=0.05)


def _widest(markings, line_ids):
    """The widest candidate sd: 1.5 times the median spacing of the picks along a line of the carriageway."""
    spacing = [np.ptp(g["x"].to_numpy()) / (len(g) - 1) * np.hypot(680, 8) / 680
               for line, g in markings.groupby("line_id") if line in line_ids]
    return max(lane_reconstruction.MIN_BANDWIDTH_M, lane_reconstruction.BANDWIDTH_PER_SPACING * np.median(spacing))


def test_noisy_and_straight_picks_get_the_widest_moving_average():
    # picking error: a left-out line disagrees by its own noise, which a narrower window only follows
    for noise, seed in ((0.15, 0), (0.15, 1), (0.15, 2), (0.0, 0)):   # exact straight lines: a tie, the widest
        markings = make_markings(noise=noise, seed=seed)
        road = lane_reconstruction.reconstruct_lanes(markings, _traffic())
        for c in road.carriageways.values():
            assert c.bandwidth == pytest.approx(_widest(markings, c.line_ids), rel=1e-4), (noise, seed)


def test_choose_bandwidth_follows_a_bend_without_picking_error_and_keeps_one_line_at_the_widest():
    s = np.linspace(0.0, 600.0, 9)
    bend = lambda x: 4.0 * np.tanh((x - 150.0) / 60.0)           # noqa: E731  a bend near one end
    lines = [(s + off, bend(s + off)) for off in (0.0, 17.0, 34.0, 51.0)]
    spacing = 75.0
    chosen = lane_reconstruction.choose_bandwidth(lines, spacing)
    assert chosen == pytest.approx(0.5 * spacing)                # the narrowest candidate follows the bend best
    rng = np.random.default_rng(0)
    noisy = [(x, y + rng.normal(0.0, 0.3, len(y))) for x, y in lines]
    assert lane_reconstruction.choose_bandwidth(noisy, spacing) > chosen
    assert lane_reconstruction.choose_bandwidth(lines[:1], spacing) == pytest.approx(1.5 * spacing)
    assert lane_reconstruction.choose_bandwidth(lines[:1], 5.0) == lane_reconstruction.MIN_BANDWIDTH_M
