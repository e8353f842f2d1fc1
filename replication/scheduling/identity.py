"""Which data a run was made from: the SHA-256 of a samples file's content.

A stored run (:mod:`.store`) leaves the machine that trained it; the baselines and the tables it is
later paired with are made from the samples file of the checkout it lands in. Both sides therefore
name their data by :func:`samples_sha256`, and a stored run whose digest differs from the local
samples file is refused by name (:func:`check`) instead of being paired window by window with other
data (another SUMO build or platform, other settings, a processing change).

The digest is of the file's content, not of its bytes: an ``.npz`` is a zip whose headers hold the
time it was written, so the same arrays written twice differ in bytes. :func:`samples_sha256` hashes
every array in name order, each as its name, dtype, shape and C-order bytes, so that the same
processing on the same source gives the same digest on every machine and every day.

    python -m replication.scheduling.identity data/samples_6s.npz     # prints the digest
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import numpy as np

from replication.errors import InputError

RETRAIN_HINT = ("make the data that the stored runs name (the same SUMO build and settings: docs/reproducibility.md), "
                "or retrain every stored run on this checkout's data with `make table1 RETRAIN=1` "
                "(docs/record.md says how long it takes)")
"""What to do when a stored run was made from other data than the local samples file."""

_CACHE: dict[tuple[str, int, int], str] = {}


def samples_sha256(path: str | Path) -> str:
    """SHA-256 of the arrays of the ``.npz`` at ``path`` (names, dtypes, shapes and bytes, in name order).

    Cached per path, size and modification time within the process. Raises :class:`InputError` naming
    the file when it is missing or does not load.
    """
    path = Path(path)
    try:
        st = path.stat()
    except OSError:
        raise InputError("samples file not found", path=path, hint="run `make data` first") from None
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    if key in _CACHE:
        return _CACHE[key]
    h = hashlib.sha256()
    try:
        with np.load(path, allow_pickle=False) as z:
            for name in sorted(z.files):
                a = np.ascontiguousarray(z[name])
                h.update(f"{name}\0{a.dtype.str}\0{a.shape}\0".encode())
                h.update(a.tobytes())
    except Exception as exc:  # noqa: BLE001 - zipfile.BadZipFile, zlib.error, EOFError, ValueError, ...
        reason = (str(exc).splitlines() or [type(exc).__name__])[0]
        raise InputError(f"does not load ({reason})", path=path, hint="rebuild it with `make data`") from None
    _CACHE[key] = h.hexdigest()
    return _CACHE[key]


def check(name: str, recorded: dict | None, data_dir: str | Path, where: Path) -> None:
    """Refuse stored run ``name`` unless its recorded samples digest equals the local samples file's.

    Args:
        name: the run's name. recorded: its record's ``samples`` entry (``file``, ``sha256``), or ``None``
            for a run stored before runs carried one. data_dir: the local data folder. where: the stored
            file that carries the record (named in the message).
    """
    if not recorded:
        raise InputError(f"stored run {name} is refused: its record names no samples digest, so nothing shows "
                         "which data it was made from", path=where,
                         hint="check its stored test targets against the local samples and record the digest "
                              "with `tmmoe store attest`, or retrain it")
    local = Path(data_dir) / recorded["file"]
    digest = samples_sha256(local)
    if digest != recorded["sha256"]:
        raise InputError(f"stored run {name} is refused: it was made from {recorded['file']} with SHA-256 "
                         f"{recorded['sha256'][:12]}..., the local {local} has {digest[:12]}... (other data)",
                         path=where, hint=RETRAIN_HINT)


if __name__ == "__main__":
    for arg in sys.argv[1:]:
        print(f"{samples_sha256(arg)}  {arg}")
