"""Neighbours, coupling coordination degree (eq. 17) and conflict indicators (eq. 18) by hand."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from replication.processing import features, neighbours


def test_ttc_by_hand():
    got = features.time_to_collision(np.array([20.0, 20.0, -1.0, 10.0]), np.array([5.0, -1.0, 3.0, 0.0]))
    assert got[0] == pytest.approx(4.0)
    assert np.isinf(got[1]) and got[2] == 0.0 and np.isinf(got[3])


def test_mttc_by_hand():
    gap = np.array([20.0, 20.0, 10.0, 20.0, 20.0])
    dv = np.array([5.0, 5.0, -2.0, 5.0, -1.0])
    da = np.array([2.0, -2.0, 2.0, 0.0, 0.0])
    got = features.modified_time_to_collision(gap, dv, da)
    assert got[0] == pytest.approx((-5 + np.sqrt(25 + 80)) / 2)      # t^2 + 5t - 20 = 0
    assert np.isinf(got[1])                                          # -t^2 + 5t - 20 = 0: no real root
    assert got[2] == pytest.approx(1 + np.sqrt(11))                  # t^2 - 2t - 10 = 0
    assert got[3] == pytest.approx(4.0) and np.isinf(got[4])         # constant speeds


def test_drac_by_hand():
    got = features.deceleration_rate_to_avoid_crash(np.array([20.0, 10.0, 10.0]), np.array([5.0, 10.0, -3.0]))
    assert np.allclose(got, [25 / 40, 100 / 20, 0.0])


def test_conflict_indicator_eq18():
    gap = np.array([20.0, 20.0, 5.0, 10.0, 30.0])
    dv = np.array([5.0, 5.0, 1.0, 6.5, 1.0])
    da = np.array([2.0, 4.0, 0.0, 0.0, 0.0])
    # 0: TTC 4, MTTC 2.62, DRAC 0.63 -> 0; 1: MTTC 2.15 -> 1; 2: TTC 5, DRAC 0.1 -> 0;
    # 3: TTC 1.54 -> 1 (DRAC 2.11); 4: TTC 30 -> 0
    assert features.conflict_indicator(gap, dv, da).tolist() == [0.0, 1.0, 0.0, 1.0, 0.0]
    assert features.conflict_indicator(np.array([50.0]), np.array([19.0]), np.array([0.0]))[0] == 1.0  # DRAC 3.61


def test_coupling_coordination_degree_eq17():
    speeds = np.array([[20.0, 25.0, 30.0], [20.0, 99.0, 30.0], [20.0, 0.0, 0.0], [0.0, 10.0, 10.0]])
    present = np.array([[1, 1, 1], [1, 0, 1], [1, 0, 0], [1, 1, 1]], bool)
    got = features.coupling_coordination_degree(speeds, present)
    assert got[0] == pytest.approx(3 * (20 * 25 * 30) ** (1 / 3) / 75)
    assert got[1] == pytest.approx(2 * np.sqrt(600) / 50)             # absent vehicle not counted
    assert got[2] == pytest.approx(1.0) and got[3] == 0.0


def _scene():
    rows = [  # name, frame, direction, lane, s
        ("T", 0, "+x", 1, 100.0), ("A", 0, "+x", 1, 130.0), ("B", 0, "+x", 1, 80.0),
        ("C", 0, "+x", 1, 160.0), ("D", 0, "+x", 2, 98.0), ("E", 0, "+x", 2, 140.0),
        ("F", 0, "+x", 0, 50.0), ("G", 0, "-x", 1, 105.0), ("H", 3, "+x", 1, 101.0),
        ("I", 0, "+x", 2, 200.0),
    ]
    df = pd.DataFrame(rows, columns=["name", "frame", "direction", "lane", "s"])
    df["recording"] = "r"
    return df


def test_neighbours_nearest_ahead_and_behind_per_lane():
    df = _scene()
    nb = neighbours.find_neighbours(df, np.array([0]))[0]
    names = [df["name"].iloc[i] if i >= 0 else None for i in nb]
    assert dict(zip(neighbours.SLOTS, names)) == {
        "own_front": "A", "own_rear": "B", "left_front": "E", "left_rear": "D",
        "right_front": None, "right_rear": "F"}
    # vectorised over many targets at once: D's neighbours
    nb_d = neighbours.find_neighbours(df, np.array([4, 0]))
    assert df["name"].iloc[nb_d[0, 0]] == "E" and nb_d[0, 1] == -1
    assert df["name"].iloc[nb_d[0, 4]] == "T" and df["name"].iloc[nb_d[0, 5]] == "B"
    assert nb_d[0, 2] == nb_d[0, 3] == -1                 # no lane 3
    assert (nb_d[1] == nb).all()


def test_build_features_relative_values_and_groups():
    df = _scene()
    df["lat"] = df["lane"] * 3.75 - 3.75
    df["v_lon"], df["v_lat"], df["a_lon"], df["a_lat"] = 25.0, 0.0, 0.0, 0.0
    df.loc[df.name == "B", "v_lon"] = 33.0              # B closes in from behind at 8 m/s
    df["speed"] = df["v_lon"].abs()
    df["length"] = 4.0
    nb = neighbours.find_neighbours(df, np.array([0]))
    x = features.build_features(df, np.array([0]), nb)[0]
    names, groups = features.feature_names()
    v = dict(zip(names, x))
    assert len(names) == x.shape[0] == 43
    assert v["own_front_present"] == 1 and v["own_front_dlon"] == 30 and v["own_front_dlat"] == 0
    assert v["left_rear_dlon"] == -2 and v["left_rear_dlat"] == pytest.approx(3.75)
    assert v["right_front_present"] == 0 and v["right_front_dlon"] == 0
    assert v["own_rear_dv_lon"] == 8
    # B: gap 20 - 4 = 16 m, closing 8 m/s -> TTC 2 s < 2.5: conflict; D overlaps longitudinally: conflict
    assert v["conflict_own_rear"] == 1 and v["conflict_left_rear"] == 1 and v["conflict_own_front"] == 0
    speeds = [25.0, 25.0, 33.0, 25.0, 25.0, 25.0]     # T, A, B, E, D, F (right_front absent)
    assert v["coupling_ct"] == pytest.approx(6 * np.prod(speeds) ** (1 / 6) / sum(speeds), rel=1e-6)
    assert set(groups) == {"target", "neighbour", "coupling", "conflict"}
    assert [n for n, g in zip(names, groups) if g == "coupling"] == ["coupling_ct"]
    assert all(n.startswith("conflict_") for n, g in zip(names, groups) if g == "conflict")
