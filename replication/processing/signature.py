"""What a data directory was made from: the record behind ``DATA_DIR/.source`` (the Makefile's data rule).

make remakes ``DATA_DIR/.done`` when this text changes, so the data are
remade when the source folder, the processing settings or a source file
change (make's timestamps alone miss a source folder swapped for another
with older files), and when an output of ``tmmoe data`` has gone missing::

    source /abs/path/of/the/source            (or: the path as given, then " (absent)")
    settings --format auto --lane-keepers 400 (the arguments of `tmmoe data`)
    file lane_markings.csv 1920 1797521621.6409655950
    missing samples_9s_causal.npz

One ``file`` line per ``*.csv`` directly in the source folder (links
followed): its name, size in bytes and modification time in seconds with ten
decimals, the lines sorted bytewise; one ``missing`` line per absent output.
The text is the one ``find -L . -maxdepth 1 -name '*.csv' -printf 'file %P
%s %T@'`` and ``LC_ALL=C sort`` wrote before, byte for byte, so a data
directory made then is not remade for this change.

    python -m replication.processing.signature --source data/surrogate --data-dir data --settings "--format auto"
"""

from __future__ import annotations

import argparse
import fnmatch
import os
import sys
from pathlib import Path

from replication.config import INPUT_LENGTHS_S

OUTPUTS = tuple(f"samples_{d}s{kind}.npz" for kind in ("", "_causal") for d in INPUT_LENGTHS_S) + \
    ("events.csv", "data_report.json")
"""The files ``tmmoe data`` writes, each checked for presence (the samples of both processings first)."""


def _mtime(ns: int) -> str:
    """A modification time as GNU find's ``%T@`` prints it: seconds, ".", ten decimals."""
    return f"{ns // 10**9}.{ns % 10**9:09d}0"


def signature(source: str | Path, data_dir: str | Path, settings: str) -> str:
    """The record of ``source``, ``settings`` and ``data_dir``'s outputs (module docstring), without a final
    newline."""
    source = str(source)
    try:
        where = os.path.realpath(source, strict=True) if os.path.isdir(source) else None
    except OSError:
        where = None
    lines = [f"source {where if where else source + ' (absent)'}", f"settings {settings}"]
    if where:
        files = []
        for entry in os.scandir(where):
            if fnmatch.fnmatchcase(entry.name, "*.csv"):
                try:
                    st = os.stat(entry.path)            # -L: the link's target
                except OSError:
                    continue
                files.append(f"file {entry.name} {st.st_size} {_mtime(st.st_mtime_ns)}")
        lines += sorted(files, key=lambda s: s.encode("utf-8", "surrogateescape"))
    lines += [f"missing {name}" for name in OUTPUTS if not (Path(data_dir) / name).is_file()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m replication.processing.signature", description=__doc__.split("\n")[0])
    parser.add_argument("--source", required=True, help="the source folder of `tmmoe data`")
    parser.add_argument("--data-dir", required=True, help="the data directory it writes")
    parser.add_argument("--settings", default="", help="the arguments of `tmmoe data` (one string)")
    args = parser.parse_args(argv)
    sys.stdout.write(signature(args.source, args.data_dir, args.settings) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
