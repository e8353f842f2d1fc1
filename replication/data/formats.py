"""Which reader reads a source folder: its format detected, and the folder read into the chain's interface.

The readers (:mod:`.citysim`, :mod:`.highd`, :mod:`.ngsim`) each hand over a
:class:`replication.data.sources.Source`; ``tmmoe data --format
citysim|highd|ngsim`` picks one, ``auto`` (the default) lets :func:`detect`
choose from the files.
"""

from __future__ import annotations

from pathlib import Path

from replication.data.sources import Source
from replication.errors import InputError

FORMATS: tuple[str, ...] = ("citysim", "highd", "ngsim")


def detect(source: Path) -> str:
    """The format of the files in ``source``: ``highd`` (``*_tracks.csv`` with ``*_recordingMeta.csv``),
    ``ngsim`` (a CSV whose header holds ``Vehicle_ID`` and ``Local_Y``), else ``citysim`` (whose reader
    names what is missing, e.g. ``lane_markings.csv``)."""
    source = Path(source)
    if not source.is_dir():
        raise InputError("source directory does not exist", path=source,
                         hint="run `tmmoe simulate --out DIR` or pass --source with trajectory files")
    if any(source.glob("*_tracks.csv")) and any(source.glob("*_recordingMeta.csv")):
        return "highd"
    if (source / "lane_markings.csv").is_file():
        return "citysim"
    for p in sorted(source.glob("*.csv")):
        try:
            with open(p, encoding="utf-8", errors="replace") as f:
                head = f.readline()
        except OSError:
            continue
        if "Vehicle_ID" in head and "Local_Y" in head:
            return "ngsim"
    return "citysim"      # the package's own format: its reader names what is missing


def read_source(source: str | Path, fmt: str = "auto", *, cache_dir: str | Path | None = None,
                implausible: str = "error", location: str | None = None) -> Source:
    """Read a dataset folder into the chain's interface.

    Args:
        source: the folder of the dataset's files.
        fmt: one of :data:`FORMATS`, or ``"auto"`` (:func:`detect`).
        cache_dir: the CitySim reader's cache (the other readers keep none).
        implausible: ``"error"`` or ``"drop"`` for a physically implausible vehicle.
        location: NGSIM only: which location of a file that holds several (``us-101``, ``i-80``, ...).
    """
    source = Path(source)
    fmt = detect(source) if fmt == "auto" else fmt
    if fmt not in FORMATS:
        raise InputError(f"unknown format '{fmt}'", column="--format", hint=f"use one of auto, {', '.join(FORMATS)}")
    if fmt == "citysim":
        from replication.data import citysim, lane_markings

        markings_path = source / "lane_markings.csv"
        if not markings_path.is_file():
            raise InputError("lane_markings.csv is missing", path=source,
                             hint="put the site's lane markings (lineId,x_ft,y_ft) beside the trajectory files")
        paths = citysim.find_trajectory_files(source)
        markings = lane_markings.read_lane_markings(markings_path)
        plaus = citysim.Plausibility(extent=citysim.markings_extent(markings), mode=implausible)
        reading = citysim.read_validated(paths, cache_dir=cache_dir, plausibility=plaus)
        return Source(reading.tracks, markings, str(markings_path), fmt, dropped=plaus.dropped,
                      report={"format": fmt, "files": len(paths)}, save_cache=reading.save_cache)
    if implausible not in ("error", "drop"):
        raise InputError(f"--implausible {implausible!r} must be error or drop", column="--implausible")
    if fmt == "highd":
        from replication.data import highd

        return highd.read(source, implausible=implausible)
    from replication.data import ngsim

    return ngsim.read(source, implausible=implausible, location=location)


# --- helpers the adapters share ----------------------------------------------------------------
