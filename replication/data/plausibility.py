"""The physics and road checks of a trajectory file, beyond its format (``tmmoe data --implausible``).

:func:`check_plausibility` checks every row of a validated CitySim file
against physics and, given the lane markings' extent, the road: points inside
the road (with a margin), head, tail and corners near the centre, no jump
faster than :data:`V_MAX_MS`, a plausible ``speed`` column, and one consistent
scale across the pixel, feet, lat/lon and ``speed`` columns. What fails is an
error naming the row, or (``Plausibility(mode="drop")``) the whole vehicle is
dropped and listed (docs/reliability.md). The readers of the other formats
share its jump check, :func:`too_fast` (:func:`replication.data.sources.implausible_vehicles`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from replication import config
from replication.errors import InputError

PIXEL_COLUMNS = {"carCenterX": "carCenterXft", "carCenterY": "carCenterYft"}
"""Optional pixel columns: when present they are cross-checked against the feet
columns (one scale and offset per file), otherwise ignored."""

V_MAX_MS = 90.0
"""Fastest plausible vehicle (m/s, 324 km/h): bounds the ``speed`` column and
every jump of the centre between two frames of a car (gaps included)."""
SPEED_CHANGE_MAX_MS = 18.0
"""Largest plausible change of the ``speed`` column within one second (m/s):
1.5 g of braking or acceleration plus 3 m/s of measurement noise."""
BOX_MAX_M = 20.0
"""Head, tail and bounding-box corners lie within this distance of the centre."""
EXTENT_MARGIN_M = 100.0
"""Margin around the lane markings' extent (also at least half its size) in
which vehicle points must lie: markings cover the picked segment, vehicles are
also tracked a little before and after it."""
SPEED_RATIO_RANGE = (0.8, 1.25)
"""Accepted median ratio of the ``speed`` column to the speed of the feet positions."""
PIXEL_TOLERANCE = 3.0
"""Pixels a point may deviate from the file's one pixel-per-foot scale (plus 0.5 % of the image range)."""
LATLON_TOLERANCE_DEG = 1e-3
"""Degrees (about 100 m; lat/lon are not used by the processing) a centre may deviate from the file's one
affine feet-to-lat/lon map."""

POINT_PAIRS = [(f"{a}X{'ft'}", f"{a}Y{'ft'}") for a in ("carCenter", "head", "tail")] + \
              [(f"boundingBox{i}Xft", f"boundingBox{i}Yft") for i in range(1, 5)]
_POINT_DST = {"carCenter": ("x", "y"), "head": ("head_x", "head_y"), "tail": ("tail_x", "tail_y"),
              **{f"boundingBox{i}": (f"bb{i}_x", f"bb{i}_y") for i in range(1, 5)}}

IMPLAUSIBLE_HINT = {"error": "fix or delete that vehicle's rows, or rerun with --implausible drop to drop "
                             "such vehicles (they are counted in the data report)",
                    "drop": ""}


@dataclass
class Plausibility:
    """What :func:`read_trajectories` checks beyond the file format.

    Attributes:
        extent: ``(xmin, xmax, ymin, ymax)`` of the lane markings (image
            metres); vehicle points must lie within it plus a margin
            (:data:`EXTENT_MARGIN_M`). ``None``: no extent check.
        mode: ``"error"`` (the first implausible value is an
            :class:`InputError`) or ``"drop"`` (every vehicle with an
            implausible value is removed and listed in ``dropped``).
        dropped: filled in ``"drop"`` mode: ``(recording, car_id, reason)``.
    """

    extent: tuple[float, float, float, float] | None = None
    mode: str = "error"
    dropped: list = field(default_factory=list)


def too_fast(dx: np.ndarray, dy: np.ndarray, dt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The centre's jump (m) between two frames of one car, ``dt`` s apart, and whether it is faster than
    :data:`V_MAX_MS` (a NaN counts as too fast): the one jump check of every reader."""
    jump = np.hypot(dx, dy)
    return jump, ~(jump <= V_MAX_MS * dt)


def markings_extent(markings: pd.DataFrame) -> tuple[float, float, float, float]:
    """``(xmin, xmax, ymin, ymax)`` of lane markings (``x``, ``y`` in metres)."""
    x, y = markings["x"].to_numpy(float), markings["y"].to_numpy(float)
    return float(x.min()), float(x.max()), float(y.min()), float(y.max())


def _problems(data: dict[str, np.ndarray], extent) -> list[tuple[np.ndarray, str, callable]]:
    """Per-row checks, in reporting order: ``(bad mask, column, message(i))``."""
    n = len(data["car_id"])
    car, frame = data["car_id"], data["frame"]
    M_TO_FT = 1.0 / config.FT_TO_M
    out = []
    speed = data["speed"]
    out.append((speed > V_MAX_MS, "speed",
                lambda i: f"speed {speed[i] / config.MPH_TO_MS:.6g} mph is not physically possible "
                          f"(at most {V_MAX_MS / config.MPH_TO_MS:.0f} mph)"))
    if extent is not None:
        xmin, xmax, ymin, ymax = extent
        mx = max(EXTENT_MARGIN_M, 0.5 * (xmax - xmin))
        my = max(EXTENT_MARGIN_M, 0.5 * (ymax - ymin))
        for name, (dx, dy) in _POINT_DST.items():
            for dst, lo, hi, axis in ((dx, xmin - mx, xmax + mx, "X"), (dy, ymin - my, ymax + my, "Y")):
                v = data[dst]
                out.append((~((v >= lo) & (v <= hi)), f"{name}{axis}ft",
                            lambda i, v=v, lo=lo, hi=hi: f"value {v[i] * M_TO_FT:.6g} ft is outside the road "
                            f"({lo * M_TO_FT:.0f} to {hi * M_TO_FT:.0f} ft: the lane markings' extent "
                            f"and a margin)"))
    # head, tail and corners near the centre; when all of them are far, the centre is off
    names = [nm for nm in _POINT_DST if nm != "carCenter"]
    far = np.column_stack([~(np.hypot(data[_POINT_DST[nm][0]] - data["x"], data[_POINT_DST[nm][1]] - data["y"])
                             <= BOX_MAX_M) for nm in names])
    centre_off = far.all(axis=1)

    def axis_of(i, nm):
        dx, dy = _POINT_DST[nm]
        return "X" if abs(data[dx][i] - data["x"][i]) >= abs(data[dy][i] - data["y"][i]) else "Y"

    def box_message(i, nm):
        dx, dy = _POINT_DST[nm]
        d = np.hypot(data[dx][i] - data["x"][i], data[dy][i] - data["y"][i]) * M_TO_FT
        who = f"the centre lies {d:.6g} ft from the head, tail and every corner" if nm == "carCenter" else \
            f"the {nm} point lies {d:.6g} ft from the car's centre"
        return f"{who} (a vehicle is at most {2 * BOX_MAX_M * M_TO_FT:.0f} ft long)"

    out.append((centre_off, lambda i: f"carCenter{axis_of(i, 'head')}ft", lambda i: box_message(i, "carCenter")))
    for k, nm in enumerate(names):
        out.append((far[:, k] & ~centre_off, lambda i, nm=nm: f"{nm}{axis_of(i, nm)}ft",
                    lambda i, nm=nm: box_message(i, nm)))
    # jumps between consecutive frames of a car (file order is frame order within a car)
    order = np.lexsort((frame, car))
    same = car[order][1:] == car[order][:-1]
    a, b = order[:-1][same], order[1:][same]
    dt = (frame[b] - frame[a]) / float(config.FPS)
    jump, bad_pair = too_fast(data["x"][b] - data["x"][a], data["y"][b] - data["y"][a], dt)
    bad = np.zeros(n, bool)
    bad[b[bad_pair]] = True
    prev = np.full(n, -1, np.int64)
    prev[b] = a
    jump_of = np.zeros(n)
    jump_of[b] = jump
    out.append((bad, "carCenterXft",
                lambda i: f"car {car[i]} moves {jump_of[i] * M_TO_FT:.6g} ft between frame {frame[prev[i]]} "
                          f"(row {data['row'][prev[i]]}) and frame {frame[i]}, faster than "
                          f"{V_MAX_MS / config.MPH_TO_MS:.0f} mph (a glitched value, or a carId reused "
                          f"for another vehicle)"))
    # the speed column within one second
    lag = config.FPS
    code = np.unique(car, return_inverse=True)[1].astype(np.int64)   # 0..cars-1: no overflow
    key = code * (int(frame.max()) + lag + 1) + frame
    srt = np.argsort(key, kind="stable")
    pos = np.searchsorted(key[srt], key + lag)
    pos_c = np.minimum(pos, n - 1)
    has = (pos < n) & (key[srt][pos_c] == key + lag)
    later = np.where(has, srt[pos_c], -1)
    change = np.where(has, np.abs(speed[later] - speed), 0.0)
    bad = np.zeros(n, bool)
    bad[later[has & ~(change <= SPEED_CHANGE_MAX_MS)]] = True
    earlier = np.full(n, -1, np.int64)
    earlier[later[has]] = np.flatnonzero(has)
    out.append((bad, "speed",
                lambda i: f"speed jumps from {speed[earlier[i]] / config.MPH_TO_MS:.6g} mph (row "
                          f"{data['row'][earlier[i]]}) to {speed[i] / config.MPH_TO_MS:.6g} mph within one "
                          f"second, more than a vehicle can brake or accelerate"))
    return out


def _robust_affine(design: np.ndarray, target: np.ndarray, use: np.ndarray) -> np.ndarray:
    """Least-squares ``target ~ design @ coef`` on ``use`` rows (at most 20000, evenly
    spread), refitted twice without outliers."""
    rows = np.flatnonzero(use)
    if len(rows) > 20000:
        rows = rows[np.linspace(0, len(rows) - 1, 20000).astype(np.int64)]
    coef = np.zeros(design.shape[1])
    for _ in range(3):
        if len(rows) < design.shape[1]:
            break
        coef = np.linalg.lstsq(design[rows], target[rows], rcond=None)[0]
        res = np.abs(design[rows] @ coef - target[rows])
        cut = 10.0 * np.median(res) + 1e-12
        rows = rows[res <= cut]
    return coef


def _scale_problems(data: dict[str, np.ndarray], ok: np.ndarray) -> list:
    """Per-row consistency of the pixel and lat/lon columns with the feet columns."""
    out = []
    n = len(ok)
    ones = np.ones(n)
    for px_col, ft_col in PIXEL_COLUMNS.items():
        px = data.get(f"px_{px_col}")
        if px is None:
            continue
        ft = data["x" if ft_col == "carCenterXft" else "y"] / config.FT_TO_M
        coef = _robust_affine(np.column_stack([ft, ones]), px, ok)
        res = np.abs(px - (coef[0] * ft + coef[1]))
        tol = PIXEL_TOLERANCE + 0.005 * float(np.ptp(px[ok])) if ok.any() else PIXEL_TOLERANCE
        out.append((~(res <= tol), px_col,
                    lambda i, px=px, ft=ft, c=coef, f=ft_col: f"{px[i]:.6g} px does not match {f} = "
                    f"{ft[i]:.6g} ft at the file's scale ({c[0]:.4g} px/ft, offset {c[1]:.4g} px): one of "
                    f"the two is glitched"))
    design = np.column_stack([data["x"], data["y"], ones])
    for col, name in (("lat", "carCenterLat"), ("lon", "carCenterLon")):
        coef = _robust_affine(design, data[col], ok)
        res = np.abs(data[col] - design @ coef)
        v = data[col]
        out.append((~(res <= LATLON_TOLERANCE_DEG), name,
                    lambda i, v=v, r=res: f"{v[i]:.8g} degrees is {r[i]:.3g} degrees off the position the "
                    f"feet columns give (the file's one feet-to-degrees map)"))
    return out


def _speed_scale(path: Path, data: dict[str, np.ndarray], ok: np.ndarray) -> None:
    """The ``speed`` column and the feet positions must share one scale (mph, ft)."""
    car, frame = data["car_id"], data["frame"]
    n = len(car)
    lag = config.FPS
    code = np.unique(car, return_inverse=True)[1].astype(np.int64)
    key = code * (int(frame.max()) + lag + 1) + frame
    srt = np.argsort(key, kind="stable")
    pos = np.searchsorted(key[srt], key + lag)
    pos_c = np.minimum(pos, n - 1)
    has = (pos < n) & (key[srt][pos_c] == key + lag) & ok
    later = srt[pos_c]
    has &= ok[later]
    moved = np.hypot(data["x"][later] - data["x"], data["y"][later] - data["y"])  # metres in 1 s
    mean_speed = 0.5 * (data["speed"] + data["speed"][later])
    use = has & (moved > 2.0)
    if use.sum() < 30:
        return
    ratio = float(np.median(mean_speed[use] / moved[use]))
    lo, hi = SPEED_RATIO_RANGE
    if not lo <= ratio <= hi:
        guesses = {1.609: "the speed column in km/h", 0.447: "the speed column in m/s",
                   3.281: "the ...ft columns in metres", 0.305: "the speed column in ft/s",
                   0.621: "the speed column in m/s and the ...ft columns in metres"}
        near = min(guesses, key=lambda g: abs(np.log(ratio / g)))
        like = f" (as if {guesses[near]})" if abs(np.log(ratio / near)) < 0.1 else ""
        raise InputError(f"the speed column is {ratio:.3g} times the speed of the carCenter...ft positions "
                         f"(median of {int(use.sum())} rows){like}", path=path, column="speed",
                         hint="CitySim gives speed in mph and points in feet; convert the columns of this "
                         "export to those units")


def check_plausibility(path: Path, data: dict[str, np.ndarray], plaus: Plausibility,
                       recording: str) -> dict[str, np.ndarray]:
    """Raise on (``"error"``) or drop (``"drop"``) vehicles with implausible values.

    Returns ``data`` without the dropped vehicles' rows (file order kept).
    """
    n = len(data["car_id"])
    flagged = np.zeros(n, bool)
    reason = {}
    checks = _problems(data, plaus.extent)

    def consider(mask, column, message):
        idx = np.flatnonzero(mask & ~flagged)
        if not idx.size:
            return
        i = int(idx[0])
        col = column(i) if callable(column) else column
        if plaus.mode == "error":
            raise InputError(message(i), path=path, row=int(data["row"][i]), column=col,
                             hint=IMPLAUSIBLE_HINT["error"])
        for k in idx:
            if int(data["car_id"][k]) not in reason:
                c = column(int(k)) if callable(column) else column
                reason[int(data["car_id"][k])] = f"row {int(data['row'][k])}, {c}: {message(int(k))}"
        flagged[idx] = True

    for mask, column, message in checks:
        consider(mask, column, message)
    for mask, column, message in _scale_problems(data, ~flagged):
        consider(mask, column, message)
    _speed_scale(path, data, ~flagged)
    if not reason:
        return data
    cars = np.array(sorted(reason), dtype=np.int64)
    keep = ~np.isin(data["car_id"], cars)
    for c in cars:
        plaus.dropped.append((recording, int(c), reason[int(c)]))
    return {k: v[keep] for k, v in data.items()}


