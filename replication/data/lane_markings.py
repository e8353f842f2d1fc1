"""Lane-marking input: the ``lane_markings.csv`` reader and validator.

The paper (Data Processing): "the position of each lane marking was
represented by extracting 8 to 10 points, manually selected from the
provided images. It is important to acknowledge that there may be inherent
errors or uncertainties in the accuracy of these points." This package keeps
those points in a plain CSV, ``lineId,x_ft,y_ft`` (image feet, origin top
left, y down, like CitySim's ``...ft`` columns), one row per picked point.
:func:`read_lane_markings` validates it and returns metres.
:mod:`.lane_outlines` writes this file from CitySim's own lane outlines
(``tmmoe convert-lanes``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from replication import config
from replication.errors import InputError

COLUMNS = ("lineId", "x_ft", "y_ft")
MIN_POINTS_PER_LINE = 3
"""A line through 2 points is fully defined by them, so one mis-picked point
would bend the whole marking; 3 is the least that lets the paper's moving
average over the projected points (Fig. 6b-c) reduce a picking error."""
MIN_LINES = 4
"""The edges of one carriageway plus its dividers: 4 lines for the paper's 3
lanes per direction. The reconstruction projects every line onto the
outermost one by multiples of the lane width, so it needs one complete
carriageway at least."""
MAX_COORDINATE_FT = 1e5
"""Largest plausible image coordinate (ft): about 30 km, far beyond any drone image."""
CROSSING_TOL_M = 0.25
"""Two lines cross when each lies more than this to the side of the other somewhere."""


def read_lane_markings(path: str | Path) -> pd.DataFrame:
    """Read and validate ``lane_markings.csv``.

    Args:
        path: CSV with columns ``lineId,x_ft,y_ft`` (extra columns are ignored).

    Returns:
        DataFrame ``line_id`` (str), ``x``, ``y`` (image metres, y down), in
        file order.

    Raises:
        InputError: naming file, line (the header is line 1) and column.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("does not exist", path=path,
                         hint="put lane_markings.csv (lineId,x_ft,y_ft) beside the trajectory CSVs")
    raw = path.read_bytes()
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise InputError(f"non-UTF-8 byte 0x{raw[exc.start]:02x}", path=path, row=line,
                         hint="save the file as UTF-8 text") from None
    if not raw.strip():
        raise InputError("is empty", path=path, row=1, hint="write the header lineId,x_ft,y_ft and one row per point")
    try:
        df = pd.read_csv(path, dtype=str, keep_default_na=False, skip_blank_lines=False, encoding="utf-8-sig")
    except pd.errors.ParserError as exc:
        raise InputError(f"is not a valid CSV ({str(exc).splitlines()[-1]})", path=path,
                         hint="one row per point: lineId,x_ft,y_ft") from None
    df.columns = [str(c).strip() for c in df.columns]
    missing = [c for c in COLUMNS if c not in df.columns]
    if missing:
        raise InputError(f"missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)}", path=path,
                         row=1, column=missing[0], hint="the header must be lineId,x_ft,y_ft")
    ids = df["lineId"].str.strip()
    i = np.flatnonzero((ids == "").to_numpy())
    if i.size:
        raise InputError("the line id is empty", path=path, row=int(i[0]) + 2, column="lineId",
                         hint="every point names the marking it belongs to")
    xy = {}
    for c in ("x_ft", "y_ft"):
        text = df[c].str.strip()
        num = pd.to_numeric(text, errors="coerce").to_numpy(np.float64)
        bad = np.flatnonzero(~np.isfinite(num))
        if bad.size:
            k = int(bad[0])
            what = "is empty" if text.iloc[k] == "" else f"{text.iloc[k]!r} is not a finite number"
            raise InputError(f"the value {what}", path=path, row=k + 2, column=c,
                             hint="coordinates are image feet, like CitySim's ...ft columns")
        xy[c] = num
    for c in ("x_ft", "y_ft"):
        bad = np.flatnonzero(np.abs(xy[c]) > MAX_COORDINATE_FT)
        if bad.size:
            k = int(bad[0])
            raise InputError(f"value {xy[c][k]:.6g} ft is outside any plausible image "
                             f"(|value| <= {MAX_COORDINATE_FT:.0f} ft)", path=path, row=k + 2, column=c,
                             hint="a glitched or mis-typed coordinate; fix that point")
    counts = ids.value_counts(sort=False)
    few = counts[counts < MIN_POINTS_PER_LINE]
    if len(few):
        name = str(few.index[0])
        row = int(np.flatnonzero((ids == name).to_numpy())[0]) + 2
        raise InputError(f"line '{name}' has {int(few.iloc[0])} point(s), at least {MIN_POINTS_PER_LINE} "
                         f"are needed (one mis-picked point would otherwise define the line)",
                         path=path, row=row, column="lineId", hint="pick 8 to 10 points along every marking")
    if len(counts) < MIN_LINES:
        raise InputError(f"has {len(counts)} marking line(s), at least {MIN_LINES} are needed (both edges "
                         f"and the dividers of one carriageway)", path=path, column="lineId",
                         hint="add every road edge and lane divider")
    out = pd.DataFrame({"line_id": ids.to_numpy(dtype=str),
                        "x": xy["x_ft"] * config.FT_TO_M, "y": xy["y_ft"] * config.FT_TO_M})
    _check_geometry(path, out)
    return out


def _check_geometry(path: Path, markings: pd.DataFrame) -> None:
    """Every line has enough distinct points, and no two lines cross."""
    ids = markings["line_id"].to_numpy(str)
    pts = markings[["x", "y"]].to_numpy(float)
    lines = list(dict.fromkeys(ids.tolist()))
    for line in lines:
        m = ids == line
        distinct = len(np.unique(np.round(pts[m], 6), axis=0))
        if distinct < MIN_POINTS_PER_LINE:
            row = int(np.flatnonzero(m)[0]) + 2
            raise InputError(f"line '{line}' has {int(m.sum())} points but only {distinct} distinct "
                             f"position(s) (the same point repeated)", path=path, row=row, column="lineId",
                             hint=f"pick at least {MIN_POINTS_PER_LINE} different points along the marking")
    # road axis: principal direction of the points, each line centred on its own mean
    centred = pts.copy()
    for line in lines:
        m = ids == line
        centred[m] -= pts[m].mean(axis=0)
    u = np.linalg.svd(centred, full_matrices=False)[2][0]
    normal = np.array([-u[1], u[0]])
    prof = {}
    for line in lines:
        m = ids == line
        s_, r_ = pts[m] @ u, pts[m] @ normal
        order = np.argsort(s_)
        prof[line] = (s_[order], r_[order])
    for i, a in enumerate(lines):
        for b in lines[i + 1:]:
            (sa, ra), (sb, rb) = prof[a], prof[b]
            lo, hi = max(sa[0], sb[0]), min(sa[-1], sb[-1])
            if hi <= lo:
                continue
            grid = np.linspace(lo, hi, 50)
            diff = np.interp(grid, sa, ra) - np.interp(grid, sb, rb)
            if diff.max() > CROSSING_TOL_M and diff.min() < -CROSSING_TOL_M:
                k = int(np.argmin(np.abs(diff)))
                where = grid[k] * u + 0.5 * (np.interp(grid[k], sa, ra) + np.interp(grid[k], sb, rb)) * normal
                row = int(np.flatnonzero(ids == b)[0]) + 2
                raise InputError(f"lines '{a}' and '{b}' cross near x = {where[0] / config.FT_TO_M:.0f} ft, "
                                 f"y = {where[1] / config.FT_TO_M:.0f} ft (lane lines run side by side)",
                                 path=path, row=row, column="lineId",
                                 hint="check the points of these two lines for a mis-typed coordinate or "
                                 "a wrong lineId")
