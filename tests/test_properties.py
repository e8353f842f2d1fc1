"""Property-based tests (hypothesis) of the CitySim reader and of the conflict and coupling features.

Reader: random valid tracks survive a write/read round trip unchanged (up to
the unit conversion), and random corruption of a valid file gives either a
valid read or an :class:`InputError`, never another exception.

Features (paper, eqs. 17 and 18; replication/processing/features.py): TTC,
MTTC and DRAC never raise on finite input and stay in their documented
ranges (TTC, MTTC >= 0 or inf where nothing closes; DRAC >= 0), and the
coupling degree C_t lies in (0, 1] for moving vehicles, is symmetric in the
vehicles and invariant under scaling all speeds.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from replication import config
from replication.data.citysim import FEET_COLUMNS, REQUIRED_COLUMNS, read_trajectories
from replication.errors import InputError
from replication.processing import features as ft

# derandomize: the same examples on every run (same seed, same result); no example database on disk
SETTINGS = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow])


# --- reader --------------------------------------------------------------------------------
finite = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False, width=64)


@st.composite
def valid_tracks(draw) -> pd.DataFrame:
    """CitySim rows (the reader's required columns) of 1 to 4 cars, in frame order like CitySim files."""
    n_cars = draw(st.integers(1, 4))
    car_ids = draw(st.lists(st.integers(0, 10**6), min_size=n_cars, max_size=n_cars, unique=True))
    rows = []
    for car in car_ids:
        start = draw(st.integers(0, 5000))
        steps = draw(st.lists(st.integers(1, 3), min_size=1, max_size=12))   # frame gaps are allowed
        frames = start + np.concatenate([[0], np.cumsum(steps)])
        for f in frames:
            row = {"frameNum": int(f), "carId": car, "laneId": draw(st.integers(-3, 9))}
            row.update({c: draw(finite) for c in FEET_COLUMNS})
            row.update(speed=draw(st.floats(0, 200)), heading=draw(st.floats(0, 360)),
                       course=draw(st.floats(-180, 180)), carCenterLat=draw(st.floats(-90, 90)),
                       carCenterLon=draw(st.floats(-180, 180)))
            rows.append(row)
    df = pd.DataFrame(rows)[list(REQUIRED_COLUMNS)]
    return df.sort_values("frameNum", kind="stable").reset_index(drop=True)


@SETTINGS
@given(valid_tracks())
def test_reader_round_trip_of_random_valid_tracks(df):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "rec.csv"
        df.to_csv(path, index=False)
        out = read_trajectories(path)
    want = df.sort_values(["carId", "frameNum"]).reset_index(drop=True)
    assert len(out) == len(df) and (out["recording"] == "rec").all()
    np.testing.assert_array_equal(out["car_id"], want["carId"])
    np.testing.assert_array_equal(out["frame"], want["frameNum"])
    np.testing.assert_array_equal(out["lane_id"], want["laneId"])
    np.testing.assert_allclose(out["t"], want["frameNum"] / config.FPS)
    for src, dst in FEET_COLUMNS.items():
        np.testing.assert_allclose(out[dst], want[src] * config.FT_TO_M, rtol=1e-15, atol=0)
    np.testing.assert_allclose(out["speed"], want["speed"] * config.MPH_TO_MS, rtol=1e-15, atol=0)
    for src, dst in (("heading", "heading"), ("course", "course"), ("carCenterLat", "lat"),
                     ("carCenterLon", "lon")):
        np.testing.assert_array_equal(out[dst], want[src])


corruption = st.one_of(
    st.tuples(st.just("truncate"), st.floats(0, 1)),
    st.tuples(st.just("delete"), st.floats(0, 1), st.integers(1, 40)),
    st.tuples(st.just("insert"), st.floats(0, 1), st.binary(min_size=1, max_size=8)),
    st.tuples(st.just("insert"), st.floats(0, 1), st.sampled_from(
        [b",", b"\n", b"\r", b'"', b"\r\n", b",,", b"nan", b"-", b"e", b"\x00", b"\xef\xbb\xbf", b"1e999"])),
    st.tuples(st.just("replace"), st.floats(0, 1), st.binary(min_size=1, max_size=1)),
    st.tuples(st.just("swap_lines"), st.floats(0, 1), st.floats(0, 1)),
    st.tuples(st.just("duplicate_line"), st.floats(0, 1)),
)


def _corrupt(raw: bytes, how: tuple) -> bytes:
    kind, u = how[0], how[1]
    at = int(u * len(raw))
    if kind == "truncate":
        return raw[:at]
    if kind == "delete":
        return raw[:at] + raw[at + how[2]:]
    if kind == "insert":
        return raw[:at] + how[2] + raw[at:]
    if kind == "replace":
        return raw[:at] + how[2] + raw[at + 1:]
    lines = raw.split(b"\n")
    i = int(u * (len(lines) - 1))
    if kind == "swap_lines":
        j = int(how[2] * (len(lines) - 1))
        lines[i], lines[j] = lines[j], lines[i]
    else:
        lines.insert(i, lines[i])
    return b"\n".join(lines)


@SETTINGS
@given(valid_tracks(), st.lists(corruption, min_size=1, max_size=3))
def test_random_corruption_gives_an_input_error_or_a_valid_read(df, hows):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "rec.csv"
        raw = df.to_csv(index=False).encode()
        for how in hows:
            raw = _corrupt(raw, how)
        path.write_bytes(raw)
        try:
            out = read_trajectories(path)
        except InputError as exc:
            text = exc.format()
            assert exc.path == str(path) and "Traceback" not in text
            return
    # accepted: then it is a valid reader output
    assert list(out.columns)[:3] == ["recording", "car_id", "frame"]
    assert out.groupby("car_id").size().min() >= 2
    key = out["car_id"].to_numpy() * 10**7 + out["frame"].to_numpy()
    assert (np.diff(key) > 0).all()
    assert np.isfinite(out.drop(columns=["recording"]).to_numpy(float)).all()


# --- conflict indicators ----------------------------------------------------------------------
def arrays(lo, hi, shape=st.integers(1, 40)):
    return hnp.arrays(np.float64, shape, elements=st.floats(lo, hi, allow_nan=False, allow_infinity=False))


@st.composite
def gap_dv_da(draw, lo=-1e6, hi=1e6):
    """Any finite gaps (m), speed and acceleration differences."""
    n = draw(st.integers(1, 40))
    return tuple(draw(arrays(lo, hi, st.just(n))) for _ in range(3))


@st.composite
def road_gap_dv_da(draw):
    """Road-like values on a 1 mm (m/s, m/s^2) grid: gaps -100..500 m, dv +-60 m/s, da +-10 m/s^2."""
    n = draw(st.integers(1, 40))
    def grid(lo, hi):
        return hnp.arrays(np.float64, n, elements=st.integers(lo, hi).map(lambda i: i / 1000))
    return draw(grid(-100_000, 500_000)), draw(grid(-60_000, 60_000)), draw(grid(-10_000, 10_000))


@SETTINGS
@given(gap_dv_da())
def test_ttc_mttc_drac_never_raise_and_stay_in_range(args):
    gap, dv, da = args
    # over- and underflow (e.g. gap / 1e-300) give the limiting values inf and 0, never NaN
    with np.errstate(over="ignore", under="ignore"):
        ttc = ft.time_to_collision(gap, dv)
        mttc = ft.modified_time_to_collision(gap, dv, da)
        drac = ft.deceleration_rate_to_avoid_crash(gap, dv)
        flag = ft.conflict_indicator(gap, dv, da)
    for v in (ttc, mttc, drac):
        assert v.shape == gap.shape and not np.isnan(v).any()
        assert (v >= 0).all()
    assert set(np.unique(flag)) <= {0.0, 1.0}
    apart = gap > 0
    # no closing speed: no collision course for TTC, no deceleration needed
    assert np.isinf(ttc[apart & (dv <= 0)]).all()
    assert (drac[apart & (dv <= 0)] == 0).all()
    # overlapping boxes are a conflict
    assert (ttc[~apart] == 0).all() and (mttc[~apart] == 0).all() and np.isinf(drac[~apart]).all()
    assert (flag[~apart] == 1).all()


@SETTINGS
@given(road_gap_dv_da())
def test_ttc_and_mttc_agree_with_their_definitions(args):
    gap, dv, da = args
    ttc = ft.time_to_collision(gap, dv)
    mttc = ft.modified_time_to_collision(gap, dv, da)
    closing = (gap > 0) & (dv > 0)
    np.testing.assert_allclose(ttc[closing] * dv[closing], gap[closing], rtol=1e-12)
    # relative acceleration towards the leader only brings the collision earlier
    sooner = closing & (da >= 0)
    assert (mttc[sooner] <= ttc[sooner] * (1 + 1e-9)).all()
    # a follower that is not closing and not accelerating towards the leader never collides
    never = (gap > 0) & (dv <= 0) & (da <= 0)
    assert np.isinf(mttc[never]).all()
    # a finite MTTC solves gap = dv t + da t^2 / 2
    hit = (gap > 0) & np.isfinite(mttc)
    t = mttc[hit]
    travelled = dv[hit] * t + 0.5 * da[hit] * t ** 2
    scale = gap[hit] + np.abs(dv[hit] * t) + np.abs(0.5 * da[hit] * t ** 2)
    assert (np.abs(travelled - gap[hit]) <= 1e-6 * scale + 1e-9).all()


# --- coupling degree C_t (eq. 17) -------------------------------------------------------------------
@st.composite
def speeds_present(draw, positive=True):
    m = draw(st.integers(1, 20))
    lo = 0.01 if positive else 0.0
    v = draw(hnp.arrays(np.float64, (m, 7), elements=st.floats(lo, 80, allow_nan=False)))
    present = draw(hnp.arrays(np.bool_, (m, 7)))
    present[:, 0] = True                      # the target is always there
    return v, present


@SETTINGS
@given(speeds_present())
def test_coupling_degree_is_in_0_1_for_moving_vehicles(args):
    v, present = args
    c = ft.coupling_coordination_degree(v, present)
    assert c.shape == (len(v),)
    assert ((c > 0) & (c <= 1 + 1e-12)).all(), c
    alone = present.sum(axis=1) == 1
    np.testing.assert_allclose(c[alone], 1.0, rtol=1e-12)
    # the speeds of absent vehicles do not matter
    other = np.where(present, v, 55.5)
    np.testing.assert_array_equal(ft.coupling_coordination_degree(other, present), c)


@SETTINGS
@given(speeds_present(positive=False))
def test_coupling_degree_never_raises_and_a_standing_vehicle_gives_0(args):
    v, present = args
    with np.errstate(under="ignore"):       # e.g. speeds of 1e-320 m/s
        c = ft.coupling_coordination_degree(v, present)
    assert ((c >= 0) & (c <= 1 + 1e-12)).all()
    standing = (present & (v == 0)).any(axis=1)
    assert (c[standing] == 0).all()


@SETTINGS
@given(speeds_present(), st.randoms(use_true_random=False))
def test_coupling_degree_is_symmetric_in_the_vehicles(args, random):
    v, present = args
    perm = list(range(7))
    random.shuffle(perm)
    np.testing.assert_allclose(ft.coupling_coordination_degree(v[:, perm], present[:, perm]),
                               ft.coupling_coordination_degree(v, present), rtol=1e-12)


@SETTINGS
@given(speeds_present(), st.floats(1e-3, 1e3))
def test_coupling_degree_is_invariant_under_scaling_all_speeds(args, k):
    v, present = args
    np.testing.assert_allclose(ft.coupling_coordination_degree(k * v, present),
                               ft.coupling_coordination_degree(v, present), rtol=1e-10)


@SETTINGS
@given(st.floats(0.01, 80), st.integers(1, 7))
def test_coupling_degree_is_1_for_equal_speeds(speed, n):
    v = np.full((1, 7), speed)
    present = np.arange(7)[None, :] < n
    np.testing.assert_allclose(ft.coupling_coordination_degree(v, present), 1.0, rtol=1e-12)
