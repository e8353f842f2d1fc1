"""CitySim's lane outlines converted to picked marking lines (``tmmoe convert-lanes IN.npy OUT.csv``).

CitySim itself ships lane geometry per site as a pickled NumPy object array
(copies of three real files, with provenance: ``replication/data/citysim_lanes/``).
Unpickling runs code stored in the file, so ``tmmoe convert-lanes IN.npy
OUT.csv`` refuses to do it unless ``--allow-pickle`` is given. Structure: a
sequence (object array, list or dict values) of lane outlines, each an OpenCV
contour ``(N, 1, 2)`` (or ``(N, 2)``) of image points drawn by hand around
one lane; pixels by default (``--px-per-ft`` converts), feet with ``--units
ft``. A plain numeric ``(K, N, 2)`` array loads without pickle and is
accepted without the flag. Each outline's two long sides become marking lines
(:func:`outline_sides`: the end caps across the road are dropped); sides of
adjacent outlines that run within :data:`MERGE_TOL_M` of each other along the road
are one line; outlines spanning less than ``THROUGH_SHARE`` of the road
(ramps, tapers) are left out with a note. Every line keeps the picked
vertices of its sides, or is resampled to ``--points`` points (8 to 10, as
in the paper). Freeway B gives its 8 lines.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from replication import config
from replication.data.lane_markings import COLUMNS, MIN_LINES, read_lane_markings
from replication.errors import InputError
from replication.io import atomic_path

MERGE_TOL_M = 0.75
"""Two sides are one line when their median distance along the road is below this (Freeway B: 0.2 m)."""


def _load_polygons(path: Path, allow_pickle: bool) -> list[np.ndarray]:
    if not path.is_file():
        raise InputError("does not exist", path=path, hint="give the CitySim lane .npy file")
    with open(path, "rb") as fh:
        magic = fh.read(6)
    if magic != b"\x93NUMPY" and not magic.startswith(b"\x80"):
        raise InputError("is not a NumPy .npy file (no .npy or pickle header)", path=path,
                         hint="give the lane file from the CitySim download")
    if magic == b"\x93NUMPY":
        _check_npy_header(path)
    try:
        arr = np.load(path, allow_pickle=False)
    except ValueError as exc:
        if "pickle" not in str(exc).lower():
            raise InputError(f"is not a NumPy .npy file ({exc})", path=path,
                             hint="give the lane file from the CitySim download") from None
        if not allow_pickle:
            raise InputError("holds a pickled object array; loading a pickle runs code stored in the file",
                             path=path, hint="rerun with --allow-pickle if you trust where the file comes "
                             "from (e.g. the CitySim download)") from None
        try:
            arr = np.load(path, allow_pickle=True)
        except Exception as exc:  # unpickling can fail in any way the file dictates
            raise InputError(f"could not be unpickled ({type(exc).__name__})", path=path,
                             hint="the file is damaged or not a CitySim lane file; download it again") from None
    except (OSError, EOFError) as exc:
        raise InputError(f"is not a NumPy .npy file ({exc})", path=path,
                         hint="the file is damaged or cut short; download it again") from None
    if isinstance(arr, np.ndarray) and arr.dtype == object and arr.ndim == 0:
        arr = arr.item()
    if isinstance(arr, dict):
        items = list(arr.values())
    elif isinstance(arr, (list, tuple)) or (isinstance(arr, np.ndarray) and arr.ndim >= 1):
        items = list(arr)
    else:
        what = f"a 0-d {arr.dtype} array" if isinstance(arr, np.ndarray) else f"a Python {type(arr).__name__}"
        raise InputError(f"holds {what}, not an array of lane polygons", path=path,
                         hint="expected a sequence of lane polygons, each (N, 2) image points "
                         "(the lane file from the CitySim download)")
    polygons = []
    for k, item in enumerate(items):
        try:
            poly = np.asarray(item, dtype=np.float64).reshape(-1, 2)
        except (TypeError, ValueError):
            raise InputError(f"lane {k} is not an (N, 2) array of points", path=path,
                             hint="expected a sequence of lane polygons, each (N, 2) image points") from None
        if len(poly) < 4 or not np.isfinite(poly).all():
            raise InputError(f"lane {k} has {len(poly)} points or non-finite values; a lane outline needs "
                             "at least 4 finite points", path=path,
                             hint="check that the file holds CitySim lane outlines")
        polygons.append(poly)
    if not polygons:
        raise InputError("holds no lane polygon", path=path,
                         hint="give the lane file from the CitySim download")
    return polygons


def _check_npy_header(path: Path) -> None:
    """The array a ``.npy`` header announces must fit in the file (no huge allocation)."""
    fmt = np.lib.format
    try:
        with open(path, "rb") as fh:
            version = fmt.read_magic(fh)
            if version == (1, 0):
                shape, _, dtype = fmt.read_array_header_1_0(fh, max_header_size=100_000)
            else:
                shape, _, dtype = fmt.read_array_header_2_0(fh, max_header_size=100_000)
            offset = fh.tell()
    except (ValueError, OSError, EOFError, SyntaxError) as exc:
        raise InputError(f"has a damaged .npy header ({str(exc).splitlines()[0] if str(exc) else exc!r})",
                         path=path, hint="the file is damaged or not a CitySim lane file; download it again") \
            from None
    if dtype.hasobject:
        return                           # pickled objects: unpickled only with --allow-pickle
    need = int(np.prod(shape, dtype=object)) * dtype.itemsize
    have = path.stat().st_size - offset
    if need != have:
        raise InputError(f"the .npy header announces a {dtype} array of shape {tuple(shape)} ({need} bytes) "
                         f"but the file holds {have} bytes of data", path=path,
                         hint="the file is damaged or cut short; download it again")


SIDE_ANGLE_DEG = 45.0
"""An outline edge more than this from the road axis belongs to an end cap, not to a long side."""
THROUGH_SHARE = 0.8
"""An outline spanning less than this share of the longest one is a partial lane (ramp, taper, weaving
piece): the package's scope is a basic segment, as the paper's, so it is left out with a note."""
MERGE_OVERLAP = 0.5
"""Two sides are compared where both exist; they must share at least this share of the shorter one."""


def _road_frame(polygons: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre, axis (dominant image component positive) and normal (offsets growing down the image)."""
    allp = np.concatenate(polygons)
    centre = allp.mean(axis=0)
    _, _, vt = np.linalg.svd(allp - centre, full_matrices=False)
    axis = vt[0]
    if axis[int(np.argmax(np.abs(axis)))] < 0:
        axis = -axis
    normal = np.array([-axis[1], axis[0]])
    if normal[1] < 0 or (normal[1] == 0 and normal[0] < 0):
        normal = -normal
    return centre, axis, normal


def outline_sides(poly: np.ndarray, axis: np.ndarray) -> list[np.ndarray] | str:
    """The two long sides of a lane outline, without its end caps.

    Every edge of the closed outline is classified by its direction: within
    :data:`SIDE_ANGLE_DEG` of the road axis it runs along the lane, otherwise
    it is part of an end cap. A lane outline has exactly two runs of each;
    the two along-runs (corner vertices included) are the sides.

    Returns:
        The two sides (vertices in outline order), or a sentence saying why
        the outline has no such two sides.
    """
    ring = poly[np.r_[np.flatnonzero(np.any(np.diff(np.r_[poly, poly[:1]], axis=0) != 0, axis=1))]]
    n = len(ring)
    if n < 4:
        return f"has {n} distinct vertices, a lane outline needs 4 at least"
    edges = np.roll(ring, -1, axis=0) - ring
    cos = np.abs(edges @ axis) / np.linalg.norm(edges, axis=1)
    along = cos >= math.cos(math.radians(SIDE_ANGLE_DEG))
    if along.all() or not along.any():
        return "has no end caps across the road" if along.all() else "has no side along the road"
    start = int(np.flatnonzero(~along & np.roll(along, -1))[0]) + 1   # first along edge after a cap
    runs, k = [], 0
    while k < n:
        j = (start + k) % n
        if along[j]:
            m = k
            while m < n and along[(start + m) % n]:
                m += 1
            runs.append([(start + i) % n for i in range(k, m + 1)])     # its vertices: edges k..m-1
            k = m
        else:
            k += 1
    if len(runs) != 2:
        return (f"has {len(runs)} runs of edges along the road between its end caps, a lane outline has 2 "
                "(a lane that bends away from the road, e.g. a ramp)")
    return [ring[r] for r in runs]


def polygons_to_markings(polygons: list[np.ndarray], points: int | None = None,
                         notes: list[str] | None = None) -> pd.DataFrame:
    """Marking lines (``lineId,x_ft,y_ft``) from lane outlines given in image feet.

    Each outline's two long sides (end caps dropped: :func:`outline_sides`)
    are candidate lines; sides of adjacent outlines that run within
    :data:`MERGE_TOL_M` of each other (median distance on a common grid along
    the road, where both exist) are one shared line. Outlines spanning less
    than :data:`THROUGH_SHARE` of the road are partial lanes and left out
    (listed in ``notes``). A line keeps the picked vertices of all its sides
    (the hand-picked points of the paper), or, with ``points``, that many
    points resampled evenly along it. Lines are numbered from 1 in order of
    their lateral position (image top first for a roughly horizontal road).

    Raises:
        InputError: an outline has not two long sides (names it and why).
    """
    centre, axis, normal = _road_frame(polygons)
    spans = [float(np.ptp((p - centre) @ axis)) for p in polygons]
    longest = max(spans)
    sides = []
    for k, poly in enumerate(polygons):
        if spans[k] < THROUGH_SHARE * longest:
            if notes is not None:
                notes.append(f"outline {k} spans {spans[k] / longest:.0%} of the road: a partial lane "
                             "(ramp, taper or weaving piece), left out (the package handles a basic segment)")
            continue
        got = outline_sides(poly, axis)
        if isinstance(got, str):
            raise InputError(f"lane outline {k} {got}", column=f"outline {k}",
                             hint="the package handles the through lanes of a basic segment; remove that "
                             "outline from the file or fix its vertices")
        for side in got:
            s = (side - centre) @ axis
            d = (side - centre) @ normal
            order = np.argsort(s, kind="stable")
            sides.append((s[order], d[order]))
    tol_ft = MERGE_TOL_M / config.FT_TO_M
    sides.sort(key=lambda sd: float(np.median(sd[1])))

    def distance(a, b) -> float | None:
        lo, hi = max(a[0][0], b[0][0]), min(a[0][-1], b[0][-1])
        if hi - lo < MERGE_OVERLAP * min(np.ptp(a[0]), np.ptp(b[0])):
            return None
        grid = np.linspace(lo, hi, 64)
        return float(np.median(np.abs(np.interp(grid, *a) - np.interp(grid, *b))))

    groups: list[list] = []
    for side in sides:
        near = [distance(side, g) for g in groups[-1]] if groups else []
        if near and all(d is not None and d < tol_ft for d in near):
            groups[-1].append(side)
        else:
            groups.append([side])
    groups.sort(key=lambda g: float(np.median(np.concatenate([sd[1] for sd in g]))))
    rows = []
    for k, group in enumerate(groups, start=1):
        if points:
            lo = min(float(g[0][0]) for g in group)
            hi = max(float(g[0][-1]) for g in group)
            ss = np.linspace(lo, hi, points)
            inside = np.array([(ss >= g[0][0] - 1e-9) & (ss <= g[0][-1] + 1e-9) for g in group])
            vals = np.array([np.interp(ss, g[0], g[1]) for g in group])
            dd = np.sum(vals * inside, axis=0) / np.maximum(inside.sum(axis=0), 1)   # sides overlap
        else:
            ss = np.concatenate([g[0] for g in group])
            dd = np.concatenate([g[1] for g in group])
            order = np.argsort(ss, kind="stable")
            ss, dd = ss[order], dd[order]
        xy = centre + np.outer(ss, axis) + np.outer(dd, normal)
        rows += [(str(k), round(float(x), 3), round(float(y), 3)) for x, y in xy]
    return pd.DataFrame(rows, columns=list(COLUMNS))


def convert_lanes(src: str | Path, dst: str | Path, allow_pickle: bool = False, units: str = "px",
                  px_per_ft: float | None = None, points: int | None = None,
                  notes: list[str] | None = None) -> pd.DataFrame:
    """CitySim lane ``.npy`` -> ``lane_markings.csv`` (written atomically, then validated).

    Args:
        points: resample every line to this many points (8..10); default: keep
            the outlines' own vertices (the points picked on the image).
        notes: collects one sentence per outline left out (a partial lane).
    """
    src, dst = Path(src), Path(dst)
    if points is not None and not 8 <= points <= 10:
        raise InputError(f"--points {points} is outside 8..10", column="--points",
                         hint="the paper's markings have 8 to 10 points each; leave it out to keep the "
                         "picked vertices")
    if units not in ("px", "ft"):
        raise InputError(f"--units {units!r} must be px or ft", column="--units")
    if units == "px" and not (px_per_ft and px_per_ft > 0):
        raise InputError("--px-per-ft is required for pixel polygons", column="--px-per-ft",
                         hint="give the site's scale (CitySim: carCenterX / carCenterXft of any row), "
                         "or --units ft")
    from replication import io
    io.check_output_dir(dst.parent)
    if dst.is_dir():
        raise InputError("is a directory, not a file", path=dst, hint="give the path of the CSV to write")
    polygons = _load_polygons(src, allow_pickle)
    if units == "px":
        polygons = [p / px_per_ft for p in polygons]
    try:
        markings = polygons_to_markings(polygons, points=points, notes=notes)
    except InputError as exc:
        raise InputError(exc.message, path=src, column=exc.column, hint=exc.hint) from None
    if markings["lineId"].nunique() < MIN_LINES:
        raise InputError(f"gives {markings['lineId'].nunique()} marking line(s), at least {MIN_LINES} are "
                         "needed", path=src, hint="check that the file holds every lane of the site")
    # validate the written file before it takes dst's name: a failure leaves dst as it was
    with atomic_path(dst) as tmp:
        markings.to_csv(tmp, index=False)
        try:
            read_lane_markings(tmp)
        except InputError as exc:
            raise InputError(f"converts to invalid lane markings ({exc.message})", path=src,
                             hint="check that the file holds every lane of the site") from None
    return markings


def configure_parser(parser) -> None:
    parser.add_argument("src", metavar="IN.npy", help="CitySim lane file (pickled object array of lane polygons)")
    parser.add_argument("dst", metavar="OUT.csv", help="lane_markings.csv to write")
    parser.add_argument("--allow-pickle", action="store_true",
                        help="allow unpickling IN.npy (runs code from the file: only for trusted files)")
    parser.add_argument("--units", choices=("px", "ft"), default="px", help="units of the polygons (default px)")
    parser.add_argument("--px-per-ft", type=float, default=None,
                        help="pixels per foot of the site, for --units px")
    parser.add_argument("--points", type=int, default=None,
                        help="resample each line to this many points, 8..10 (default: the outlines' own "
                        "vertices, i.e. the points picked on the image)")


def command(args) -> int:
    notes: list[str] = []
    markings = convert_lanes(args.src, args.dst, allow_pickle=args.allow_pickle, units=args.units,
                             px_per_ft=args.px_per_ft, points=args.points, notes=notes)
    for note in notes:
        print(f"convert-lanes: {note}")
    print(f"convert-lanes: {markings['lineId'].nunique()} marking lines -> {args.dst}")
    return 0
