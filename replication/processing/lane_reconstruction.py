"""Lane reconstruction from hand-picked marking points (paper, Data Processing, Fig. 6).

The paper: "all the points on the lane markings are projected onto the
outermost lane line by subtracting the corresponding lane width. Following
this, a moving average algorithm is employed to process the projected
coordinate values ... Next, a translation operation is conducted to determine
the coordinates for the remaining lane lines."

Here, nothing is tied to one image:

1. The road axis ``u`` is the principal direction of the marking points,
   each line centred on its own mean (the road is a basic segment, possibly
   tilted in the image; the smoothed lines below follow slow bends).
2. Every marking line gets a lateral offset (mean of its points along the
   normal of ``u``). Between two consecutive lines lies either a lane, whose
   direction is the majority head-minus-tail heading of the vehicles driving
   in it, or an empty space. Carriageways are separated by an empty space that
   is not a whole number of lane widths or that lies between lanes of opposite
   directions (the median), or by a line shared by opposite lanes.
3. Each carriageway takes the direction of its lanes' traffic.
4. Within a carriageway, line ``k`` (``k = 0`` the outermost line, i.e. the
   right edge in the driving direction, ``k`` = lane multiples to its left)
   gets its lane multiple from the paper's nominal lane width (3.75 m: the
   check that the number of lanes is right); the carriageway's lane spacing
   ``w`` is then *measured*: the least-squares slope of the lines' lateral
   offsets (averaged on a common grid along the road) against ``k``. Every
   point of line ``k`` is projected onto line 0 by subtracting ``k * w``; the
   projected points, sorted along the road, are moving-averaged; line ``k`` is
   the smoothed line 0 translated by ``k * w``.
   The moving average is taken in its continuous form: a Gaussian-weighted
   local-quadratic average of the projected points, evaluated every
   :data:`GRID_STEP_M` metres and continued along its end tangents for
   :data:`EXTEND_M`. Its sd is chosen from the picks themselves
   (:func:`choose_bandwidth`): among :data:`BANDWIDTH_LADDER` times the
   spacing of the picked points along one line (the median over the
   carriageway's lines), the widest whose leave-one-line-out error is within
   one standard error of the smallest. Hand-picked lines, whose picking error
   dominates, get the widest, :data:`BANDWIDTH_PER_SPACING` (1.5: a window of
   +-1 sd holds about three picks of a typical line); lines without picking
   error (surveyed or generated markings) get a narrower one that follows a
   bend to its end. The reconstructed edge is a smooth curve (no kinks at the
   picked points, which would inject lateral velocity at fixed places), exact
   for straight lines and parabolic arcs, and follows a real bend such as
   Freeway B's (docs/deviations.md).

Coordinates are image metres (x right, y down, as the reader gives them).
In those axes the driver's left of a driving direction ``f = (fx, fy)`` is
``(fy, -fx)`` (driving towards +x, left is up the image, i.e. -y).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from replication import config
from replication.data.line_fit import smooth_line
from replication.errors import InputError

MULTIPLE_TOLERANCE = 0.35   # |gap / lane_width - k| above this is rejected
SMOOTH_DEGREE = 2           # local-quadratic: follows a bend without the lag of a local-linear window
BANDWIDTH_PER_SPACING = 1.5  # widest Gaussian sd = this x the spacing of the picks along a line (median of the lines)
BANDWIDTH_LADDER = (0.5, 0.75, 1.0, 1.25, BANDWIDTH_PER_SPACING)  # the sds tried, x the pick spacing
CV_TIE_M = 0.001             # mean squared leave-one-line-out errors within (1 mm)^2 are a tie
MIN_BANDWIDTH_M = 20.0       # no candidate sd below this (densely picked lines: noise is averaged over 40 m)
GRID_STEP_M = 1.0           # the smoothed edge is tabulated every metre ...
EXTEND_M = 50.0             # ... from this far before the first to this far beyond the last marking point


@dataclass(frozen=True)
class Carriageway:
    """One driving direction: its frame, reconstructed lines and lanes.

    Attributes:
        name: ``"+x"``, ``"-x"``, ``"+y"`` or ``"-y"``: the image axis the
            traffic mostly drives along.
        forward: unit driving direction, image metres, shape (2,).
        left: unit vector to the driver's left, shape (2,).
        origin: reference point; ``s`` and raw lateral offsets are measured from it.
        s_start: longitudinal position of the first marking point (``s = 0`` there).
        length: longitudinal extent of the markings (m).
        knots_s: longitudinal grid (every :data:`GRID_STEP_M` m, :data:`EXTEND_M` beyond the marking
            points at both ends) of the smoothed outermost line, shape (K,).
        knots_edge: raw lateral offset of the smoothed outermost line on the grid, shape (K,).
        n_lanes: number of lanes.
        lane_width: the lane spacing measured from this carriageway's marking lines (m).
        line_ids: marking ids of this carriageway, from the right edge leftwards.
        line_k: lane multiple of each of ``line_ids`` (0 = the right edge).
        bandwidth: Gaussian sd (m) of the moving average that rebuilt the edge.
        residuals: per line (``line_ids`` order), the distances of its marking points to
            the rebuilt line: ``{"line", "k", "n", "max_m", "rms_m"}``.
    """

    name: str
    forward: np.ndarray
    left: np.ndarray
    origin: np.ndarray
    s_start: float
    length: float
    knots_s: np.ndarray
    knots_edge: np.ndarray
    n_lanes: int
    lane_width: float
    line_ids: tuple[str, ...]
    line_k: tuple[int, ...]
    bandwidth: float = 0.0
    residuals: tuple = ()

    def longitudinal(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Position along the driving direction (m), 0 at the first marking point."""
        return (np.asarray(x) - self.origin[0]) * self.forward[0] + \
               (np.asarray(y) - self.origin[1]) * self.forward[1] - self.s_start

    def edge_offset(self, s: np.ndarray) -> np.ndarray:
        """Raw lateral offset of the reconstructed right edge at ``s`` (linear up to EXTEND_M beyond the
        marking points, flat further out)."""
        return np.interp(np.asarray(s) + self.s_start, self.knots_s, self.knots_edge)

    def lateral_from_edge(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Distance to the left of the reconstructed right edge (m); lane ``j`` spans ``[j w, (j+1) w)``."""
        s = self.longitudinal(x, y)
        raw = (np.asarray(x) - self.origin[0]) * self.left[0] + (np.asarray(y) - self.origin[1]) * self.left[1]
        return raw - self.edge_offset(s)

    def line_points(self, k: int) -> np.ndarray:
        """Image coordinates (K, 2) of reconstructed line ``k`` (0 = right edge)."""
        offset = self.knots_edge + k * self.lane_width
        return self.origin + self.knots_s[:, None] * self.forward + offset[:, None] * self.left


@dataclass(frozen=True)
class Road:
    """All carriageways of the segment, keyed by name."""

    carriageways: dict[str, Carriageway] = field(default_factory=dict)

    @property
    def names(self) -> list[str]:
        return sorted(self.carriageways)

    @property
    def segment_length(self) -> float:
        return float(max(c.length for c in self.carriageways.values()))


def moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average; near the ends the window shrinks to the available points."""
    values = np.asarray(values, dtype=float)
    if window <= 1 or len(values) < 2:
        return values.copy()
    half = window // 2
    csum = np.concatenate([[0.0], np.cumsum(values)])
    idx = np.arange(len(values))
    lo = np.clip(idx - half, 0, len(values))
    hi = np.clip(idx + (window - half), 0, len(values))
    return (csum[hi] - csum[lo]) / (hi - lo)


def line_residuals(c: "Carriageway", markings: pd.DataFrame) -> tuple[dict, ...]:
    """Distances (m) of every marking point of ``c``'s lines to its rebuilt line: n, max, RMS per line."""
    ids = markings["line_id"].astype(str).to_numpy()
    out = []
    for line, k in zip(c.line_ids, c.line_k):
        m = ids == line
        x, y = markings["x"].to_numpy(float)[m], markings["y"].to_numpy(float)[m]
        d = c.lateral_from_edge(x, y) - k * c.lane_width
        out.append({"line": line, "k": int(k), "n": int(m.sum()),
                    "max_m": round(float(np.max(np.abs(d))), 3), "rms_m": round(float(np.sqrt(np.mean(d ** 2))), 3)})
    return tuple(out)


def _common_offsets(s_all: np.ndarray, r_all: np.ndarray, ids: np.ndarray, lines: list[str],
                    fallback: np.ndarray) -> np.ndarray:
    """Mean lateral offset of each line on the stretch all of them cover (a bend does not bias it)."""
    lo = max(float(s_all[ids == i].min()) for i in lines)
    hi = min(float(s_all[ids == i].max()) for i in lines)
    span = max(float(s_all[ids == i].max() - s_all[ids == i].min()) for i in lines)
    if hi - lo < 0.5 * span:
        return fallback
    grid = np.linspace(lo, hi, 101)
    out = []
    for i in lines:
        m = ids == i
        order = np.argsort(s_all[m], kind="stable")
        out.append(float(np.mean(np.interp(grid, s_all[m][order], r_all[m][order]))))
    return np.array(out)


def _road_axis(points: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Principal direction of the marking points, each line centred on its own mean.

    Pooling the within-line scatter makes the axis exact for parallel straight
    lines whatever their extents. Signed so the dominant image component is positive.
    """
    centred = points.copy()
    for line in np.unique(ids):
        m = ids == line
        centred[m] -= points[m].mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    u = vt[0]
    dominant = int(np.argmax(np.abs(u)))
    return u if u[dominant] > 0 else -u


def _axis_name(vector: np.ndarray) -> str:
    dominant = int(np.argmax(np.abs(vector)))
    return ("+" if vector[dominant] > 0 else "-") + "xy"[dominant]


def _split_carriageways(offsets: np.ndarray, car_r: np.ndarray, car_dir: np.ndarray,
                        lane_width: float) -> list[list[int]]:
    """Group sorted lines into carriageways using the traffic between them.

    The space between two consecutive lines is a lane of direction +1/-1 (the
    majority heading of the vehicles whose median position lies in it) or empty
    (0). Carriageways are separated (a) at every empty space that is not a
    whole number of lane widths (a median), (b) at a line between two lanes of
    opposite directions (the line is shared), and (c) in a run of empty,
    whole-width spaces between lanes of opposite directions, at the space
    furthest from a whole number of lanes (the median; an untravelled lane
    beside it stays with its carriageway).

    Returns:
        Lists of line positions (into ``offsets``), one per carriageway.
    """
    n = len(offsets)
    labels = np.zeros(max(n - 1, 0))
    ratio = np.diff(offsets) / lane_width
    deviation = np.abs(ratio - np.rint(ratio))
    whole = (np.rint(ratio) >= 1) & (deviation <= MULTIPLE_TOLERANCE)
    for j in range(n - 1):
        inside = (car_r >= offsets[j]) & (car_r < offsets[j + 1])
        labels[j] = np.sign(car_dir[inside].sum()) if inside.any() else 0.0
    median = (labels == 0) & ~whole                     # rule (a)
    shared = np.zeros(n - 1, bool)                      # split at the line after gap j
    lanes_idx = np.flatnonzero(labels != 0)
    for a, b in zip(lanes_idx[:-1], lanes_idx[1:]):
        if labels[a] == labels[b] or median[a + 1:b].any():
            continue
        if b == a + 1:
            shared[a] = True                            # rule (b)
        else:
            run = np.arange(a + 1, b)                   # rule (c)
            median[run[np.lexsort((-ratio[run], -deviation[run]))[0]]] = True
    groups: list[list[int]] = [[0]]
    for j in range(n - 1):
        if median[j]:
            groups.append([j + 1])
            continue
        groups[-1].append(j + 1)
        if shared[j]:
            groups.append([j + 1])
    return groups


def _sorted_points(lines: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """The points ``(s, r)`` of several lines as one set, sorted along the road (ties keep the line order)."""
    s = np.concatenate([s for s, _ in lines])
    r = np.concatenate([r for _, r in lines])
    ordering = np.argsort(s, kind="stable")
    return s[ordering], r[ordering]


def choose_bandwidth(lines: list[tuple[np.ndarray, np.ndarray]], spacing: float) -> float:
    """The moving average's sd for one carriageway, chosen by leave-one-line-out cross-validation.

    Every candidate sd, :data:`BANDWIDTH_LADDER` times ``spacing`` (at least
    :data:`MIN_BANDWIDTH_M`), rebuilds the edge from all lines but one and is
    scored by the squared lateral errors of the left-out line's points, over
    every line in turn. The choice is the widest candidate whose mean squared
    error is within one standard error of the smallest (the one-standard-error
    rule; mean squared errors within :data:`CV_TIE_M` squared of it are a
    tie): the smoothest edge the picks cannot tell from the best one.
    Hand-picked lines, whose picking error is what a left-out line disagrees
    by, get the widest; lines on the true road (no picking error) get the
    narrowest that still follows its bend.

    Args:
        lines: per marking line, its projected points ``(s, r)`` (m along the
            road, m off the edge after subtracting the line's lane multiples).
        spacing: the spacing of the picks along a line (m; median over the lines).

    Returns:
        The Gaussian sd (m). With fewer than two lines there is nothing to
        leave out, and the widest candidate is returned.
    """
    candidates = sorted({max(MIN_BANDWIDTH_M, m * spacing) for m in BANDWIDTH_LADDER})
    if len(lines) < 2:
        return candidates[-1]
    held_out = []
    for j, (s_out, r_out) in enumerate(lines):
        s_in, r_in = _sorted_points([line for i, line in enumerate(lines) if i != j])
        held_out.append((s_in, r_in, s_out, r_out))
    squared = [np.concatenate([(r_out - smooth_line(s_in, r_in, s_out, sd, degree=SMOOTH_DEGREE)) ** 2
                               for s_in, r_in, s_out, r_out in held_out]) for sd in candidates]
    mse = np.array([float(np.mean(e2)) for e2 in squared])
    best = int(np.argmin(mse))
    n = len(squared[best])
    se = float(np.std(squared[best], ddof=1) / np.sqrt(n)) if n > 1 else 0.0
    allowed = mse[best] + max(se, CV_TIE_M ** 2)
    return max(sd for sd, m in zip(candidates, mse) if m <= allowed)


def reconstruct_lanes(markings: pd.DataFrame, tracks: pd.DataFrame,
                      lane_width: float = config.LANE_WIDTH_M,
                      bandwidth: float | None = None, source: str = "lane_markings.csv") -> Road:
    """Infer carriageways and rebuild their lane lines (paper Fig. 6).

    Args:
        markings: ``line_id`` (str), ``x``, ``y`` (m), as ``read_lane_markings`` returns.
        tracks: the reader's trajectories (``car_id``, ``x``, ``y``, ``head_x``,
            ``head_y``, ``tail_x``, ``tail_y``); only used for driving directions.
        lane_width: the nominal lane width (m; paper: 3.75 m) that decides how
            many lanes lie between two lines. The spacing used for the
            translation is measured per carriageway (``Carriageway.lane_width``).
        bandwidth: Gaussian sd (m) of the moving average; default chosen per
            carriageway by :func:`choose_bandwidth` from the picks.
        source: file name quoted in error messages.

    Returns:
        A :class:`Road` with one :class:`Carriageway` per direction that has traffic.
    """
    for col in ("line_id", "x", "y"):
        if col not in markings.columns:
            raise InputError(f"missing column '{col}'", path=source, column=col,
                             hint="lane markings need columns lineId,x_ft,y_ft")
    points = markings[["x", "y"]].to_numpy(float)
    if len(points) < 4 or not np.isfinite(points).all():
        raise InputError("need at least 4 finite marking points", path=source)
    ids = markings["line_id"].astype(str).to_numpy()
    u = _road_axis(points, ids)
    normal = np.array([u[1], -u[0]])          # left of +u in image axes
    origin = points.mean(axis=0)

    rel = points - origin
    s_all, r_all = rel @ u, rel @ normal
    line_ids = list(dict.fromkeys(ids))
    offsets = np.array([r_all[ids == i].mean() for i in line_ids])
    offsets = _common_offsets(s_all, r_all, ids, line_ids, offsets)
    order = np.argsort(offsets)
    sorted_ids = [line_ids[i] for i in order]
    sorted_off = offsets[order]

    # vehicle direction and position, one row per vehicle
    key = ["recording", "car_id"] if "recording" in tracks.columns else ["car_id"]
    per_car = tracks.assign(
        hx=tracks["head_x"] - tracks["tail_x"], hy=tracks["head_y"] - tracks["tail_y"],
    ).groupby(key, sort=False)[["x", "y", "hx", "hy"]].median()
    car_r = (per_car[["x", "y"]].to_numpy(float) - origin) @ normal
    car_dir = np.sign(per_car[["hx", "hy"]].to_numpy(float) @ u)

    groups = _split_carriageways(sorted_off, car_r, car_dir, lane_width)

    carriageways: dict[str, Carriageway] = {}
    for group in groups:
        g_ids = [sorted_ids[j] for j in group]
        g_off = _common_offsets(s_all, r_all, ids, g_ids, sorted_off[group])
        inside = (car_r >= g_off.min() - 0.5 * lane_width) & (car_r <= g_off.max() + 0.5 * lane_width)
        if not inside.any():
            continue  # no traffic on this carriageway: nothing to process
        sign = 1.0 if np.sum(car_dir[inside]) >= 0 else -1.0
        forward = sign * u
        left = np.array([forward[1], -forward[0]])
        # raw lateral offsets along this carriageway's left; the right edge is the smallest
        g_left = sign * g_off
        edge_pos = int(np.argmin(g_left))
        multiples = (g_left - g_left[edge_pos]) / lane_width
        k = np.rint(multiples).astype(int)
        bad = np.abs(multiples - k) > MULTIPLE_TOLERANCE
        if bad.any():
            j = int(np.argmax(bad))
            raise InputError(f"marking '{g_ids[j]}' lies {abs(g_left[j] - g_left[edge_pos]):.2f} m from "
                             f"the edge '{g_ids[edge_pos]}', not a multiple of the lane width "
                             f"{lane_width} m", path=source, column="lineId",
                             hint="check the points of that line or the lane width")
        if len(set(k.tolist())) != len(k):
            raise InputError(f"two markings of carriageway {_axis_name(forward)} fall on the same lane line "
                             f"({', '.join(g_ids)})", path=source, column="lineId",
                             hint="give each lane line one lineId")
        # the lane spacing of this carriageway, measured: offsets against lane multiples
        if k.max() >= 1 and len(k) >= 2:
            width = float(np.polyfit(k, g_left, 1)[0])
        else:
            width = float(lane_width)
        misfit = g_left - g_left[edge_pos] - k * width
        fit_edge = float(np.mean(misfit))
        bad = np.abs(misfit - fit_edge) > MULTIPLE_TOLERANCE * width
        if bad.any():
            j = int(np.argmax(np.abs(misfit - fit_edge)))
            raise InputError(f"marking '{g_ids[j]}' lies {abs(misfit[j] - fit_edge):.2f} m off the lane "
                             f"spacing {width:.2f} m measured on carriageway {_axis_name(forward)}",
                             path=source, column="lineId", hint="check the points of that line")
        # projection onto the outermost line, moving average, translation (Fig. 6b-c)
        projected, spacing = [], []
        for line, kk in zip(g_ids, k):
            m = ids == line
            projected.append((sign * s_all[m], sign * r_all[m] - kk * width))
            spacing.append(float(np.ptp(s_all[m])) / max(int(m.sum()) - 1, 1))
        s_sorted, r_sorted = _sorted_points(projected)
        lo, hi = float(s_sorted[0]), float(s_sorted[-1])
        sd = bandwidth or choose_bandwidth(projected, float(np.median(spacing)))
        n_in = max(2, int(np.ceil((hi - lo) / GRID_STEP_M)) + 1)
        step = max((hi - lo) / (n_in - 1), 1e-9)
        s_in = lo + step * np.arange(n_in)
        r_in = smooth_line(s_sorted, r_sorted, s_in, sd, degree=SMOOTH_DEGREE)
        # beyond the picked points: along the end tangents for EXTEND_M (then flat, see edge_offset)
        n_out = int(np.ceil(EXTEND_M / step))
        out = step * np.arange(1, n_out + 1)
        slope0, slope1 = (r_in[1] - r_in[0]) / step, (r_in[-1] - r_in[-2]) / step
        s_knots = np.r_[lo - out[::-1], s_in, hi + out]
        r_knots = np.r_[r_in[0] - slope0 * out[::-1], r_in, r_in[-1] + slope1 * out]
        by_k = np.argsort(k)
        if _axis_name(forward) in carriageways:
            raise InputError(f"two separate carriageways both drive {_axis_name(forward)}",
                             path=source, column="lineId",
                             hint="only one carriageway per direction is supported")
        cw = Carriageway(
            name=_axis_name(forward), forward=forward, left=left, origin=origin,
            s_start=lo, length=hi - lo,
            knots_s=s_knots, knots_edge=r_knots, n_lanes=int(k.max()), lane_width=width,
            line_ids=tuple(g_ids[i] for i in by_k), line_k=tuple(int(k[i]) for i in by_k),
            bandwidth=float(sd))
        carriageways[cw.name] = dataclasses.replace(cw, residuals=line_residuals(cw, markings))
    if not carriageways:
        raise InputError("no vehicle drives between the lane markings", path=source,
                         hint="lane_markings.csv and the trajectory files must describe the same site")
    return Road(carriageways)
