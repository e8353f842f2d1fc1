"""The datasets the chain reads: one reader module each, registered in :data:`READERS`.

A reader is a module of :mod:`replication.data` with three names (:class:`Reader`):

* ``NAME``: the format's name (``tmmoe data --format NAME``, ``make data SOURCE_FORMAT=NAME``,
  the data directory ``data/NAME/``);
* ``detect(source) -> bool``: whether the folder ``source`` holds this format's files;
* ``read(source, *, implausible, cache_dir, location) -> Source``: the folder in the chain's
  interface (:class:`replication.data.sources.Source`).

:data:`FORMATS` (the command line's choices, the profiles' real sources, the Makefile's rows
through ``profiles.mk``) is derived from :data:`READERS`. How to add a dataset: docs/design.md.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Protocol

from replication.errors import InputError

if TYPE_CHECKING:
    from replication.data.sources import Source

READERS: dict[str, str] = {
    "citysim": "replication.data.citysim",
    "highd": "replication.data.highd",
    "ngsim": "replication.data.ngsim",
}
"""Format name -> its reader module, in the order :func:`detect` asks them (imported when used)."""
FORMATS: tuple[str, ...] = tuple(READERS)
DEFAULT = "citysim"
"""What :func:`detect` answers when no reader claims the folder: the package's own format, whose reader
names what is missing (``lane_markings.csv``)."""


class Reader(Protocol):
    """What a reader module provides (module-level names, not a class to subclass)."""

    NAME: str

    def detect(self, source: Path) -> bool: ...

    def read(self, source: str | Path, *, implausible: str = "error", cache_dir: str | Path | None = None,
             location: str | None = None) -> Source: ...


def reader(fmt: str) -> ModuleType:
    """The reader module of format ``fmt``; :class:`InputError` for an unknown one."""
    if fmt not in READERS:
        raise InputError(f"unknown format '{fmt}'", column="--format", hint=f"use one of auto, {', '.join(FORMATS)}")
    module = importlib.import_module(READERS[fmt])
    assert module.NAME == fmt, f"{READERS[fmt]} registered as {fmt} but named {module.NAME}"
    return module


def detect(source: Path) -> str:
    """The format of the files in ``source``: the first reader of :data:`READERS` that claims them,
    else :data:`DEFAULT`."""
    source = Path(source)
    if not source.is_dir():
        raise InputError("source directory does not exist", path=source,
                         hint="run `tmmoe simulate --out DIR` or pass --source with trajectory files")
    return next((fmt for fmt in FORMATS if reader(fmt).detect(source)), DEFAULT)


def read_source(source: str | Path, fmt: str = "auto", *, cache_dir: str | Path | None = None,
                implausible: str = "error", location: str | None = None) -> Source:
    """Read a dataset folder into the chain's interface.

    Args:
        source: the folder of the dataset's files.
        fmt: one of :data:`FORMATS`, or ``"auto"`` (:func:`detect`).
        cache_dir: the reader's cache (CitySim keeps one; the others none).
        implausible: ``"error"`` or ``"drop"`` for a physically implausible vehicle.
        location: NGSIM only: which location of a file that holds several (``us-101``, ``i-80``, ...).
    """
    source = Path(source)
    module = reader(detect(source) if fmt == "auto" else fmt)
    if implausible not in ("error", "drop"):
        raise InputError(f"--implausible {implausible!r} must be error or drop", column="--implausible")
    return module.read(source, implausible=implausible, cache_dir=cache_dir, location=location)
