"""Atomic file output: every file is written to a temporary name and renamed.

An interrupted command therefore leaves either the old file or the new one,
never half of one. Use :func:`atomic_path` for writers that want a path
(``np.savez``, ``model.save``, ``fig.savefig``) and the small helpers for text,
JSON, CSV and NPZ.
"""

from __future__ import annotations

import contextlib
import errno
import glob
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from replication.errors import InputError


_FS_ERRORS = {
    errno.EROFS: ("the file system is read-only", "choose a writable output directory"),
    errno.EACCES: ("permission denied", "make the directory writable or choose another output directory"),
    errno.EPERM: ("operation not permitted", "make the directory writable or choose another output directory"),
    errno.ENOSPC: ("no space left on the device", "free some space or choose an output directory on another disk"),
    errno.EDQUOT: ("disk quota exceeded", "free some space or choose an output directory on another disk"),
    errno.EISDIR: ("is a directory, not a file", "remove or rename that directory, or choose another output path"),
    errno.ENOTDIR: ("a part of the path is a file, not a directory",
                    "remove or rename that file, or choose another output directory"),
    errno.EEXIST: ("exists and is not a directory", "remove or rename it, or choose another output directory"),
    errno.ENAMETOOLONG: ("the path is too long", "choose a shorter output path"),
    errno.EFBIG: ("the file exceeds the allowed file size", "raise the file-size limit (ulimit -f) or free space"),
    errno.EIO: ("an input/output error of the device", "check the disk, or choose another output directory"),
}


def fs_error(exc: OSError, path: str | Path, doing: str) -> InputError:
    """An :class:`InputError` for a failed file-system operation on ``path``."""
    what, hint = _FS_ERRORS.get(exc.errno, (exc.strerror or str(exc), "check the path and the disk"))
    return InputError(f"could not {doing}: {what}", path=path, hint=hint)


def check_output_dir(directory: str | Path, flag: str | None = None) -> None:
    """Fail early (before any work) when ``directory`` cannot hold output files.

    The directory need not exist yet; its nearest existing ancestor must then be
    a writable directory. Nothing is created.
    """
    d = Path(directory)
    probe = d
    while not probe.exists() and not probe.is_symlink():
        if probe.parent == probe:
            break
        probe = probe.parent
    where = f" (give another {flag})" if flag else ""
    if probe.is_symlink() and not probe.exists():
        raise InputError("is a symbolic link to a missing directory", path=probe,
                         hint=f"restore its target or remove the link{where}")
    if not probe.is_dir():
        raise InputError("is a file, not a directory" if probe == d else
                         f"cannot be created: {probe} is a file, not a directory", path=d,
                         hint=f"remove or rename that file{where}")
    if not os.access(probe, os.W_OK | os.X_OK):
        ro = False
        try:
            ro = bool(os.statvfs(probe).f_flag & os.ST_RDONLY)
        except OSError:
            pass
        what = "is on a read-only file system" if ro else "is not writable (permission denied)"
        raise InputError(what if probe == d else f"cannot be created: {probe} {what}", path=d,
                         hint=f"choose a writable output directory{where}")


def check_output_files(paths) -> None:
    """Fail early when an output path is taken by a directory (nothing is created)."""
    for p in map(Path, paths):
        if p.is_dir():
            raise InputError("is a directory, where this command writes a file of that name",
                             path=p, hint="remove or rename that directory, or choose another output directory")


_TMP_MARK = ".tmp"


def _remove_stale_temps(path: Path) -> None:
    """Delete temporary files of ``path`` left by killed processes (their pid is gone)."""
    try:
        candidates = list(path.parent.glob(f".{glob.escape(path.stem)}.*{_TMP_MARK}*"))
    except OSError:
        return
    for tmp in candidates:
        parts = tmp.name[len(path.stem) + 2:].split(".")
        if not parts or not parts[0].isdigit():
            continue
        pid = int(parts[0])
        if pid == os.getpid():
            continue
        try:
            os.kill(pid, 0)
            continue                     # the writer is alive
        except (ProcessLookupError, OverflowError):
            pass                         # no such process (a pid beyond any pid is none either)
        except PermissionError:
            continue                     # alive, another user's
        try:
            if tmp.is_dir():
                import shutil
                shutil.rmtree(tmp)
            else:
                tmp.unlink()
        except OSError:
            pass


@contextlib.contextmanager
def atomic_path(path: str | Path, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    The temporary file keeps ``path``'s suffix (or ``suffix``) so that writers
    that dispatch on the extension (Keras, matplotlib) behave. On an exception
    the temporary file is removed and ``path`` is untouched. Its name
    ``.<stem>.<pid>.<random>.tmp<suffix>`` carries the writer's process id, so
    a later write of the same file removes what a killed writer left behind.

    A failing file-system operation (read-only or full disk, ``path`` a
    directory, a parent a file) raises :class:`InputError` naming ``path``.
    """
    path = Path(path)
    suffix = path.suffix if suffix is None else suffix
    created = [p for p in (path.parent, *path.parent.parents) if not p.exists()][::-1]
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        remove_created_dirs(created)
        raise fs_error(exc, path.parent, "create the directory") from None
    if path.is_dir():
        raise InputError("could not write the file: it is a directory", path=path,
                         hint="remove or rename that directory, or choose another output path")
    _remove_stale_temps(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.{os.getpid()}.", suffix=f"{_TMP_MARK}{suffix}",
                                   dir=path.parent)
    except OSError as exc:
        remove_created_dirs(created)
        raise fs_error(exc, path, "create a file beside") from None
    os.close(fd)
    tmp_path = Path(tmp)
    done = False
    try:
        try:
            yield tmp_path
        except OSError as exc:
            if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EIO, errno.EFBIG):
                raise fs_error(exc, path, "write the file") from None
            raise
        try:
            if tmp_path.exists():
                # mkstemp creates 0600; give the final file the usual umask-based mode.
                umask = os.umask(0)
                os.umask(umask)
                os.chmod(tmp_path, 0o666 & ~umask)
            os.replace(tmp_path, path)
            done = True
        except OSError as exc:
            raise fs_error(exc, path, "write the file") from None
    finally:
        try:
            if tmp_path.is_dir():
                import shutil
                shutil.rmtree(tmp_path, ignore_errors=True)
            elif tmp_path.exists():
                tmp_path.unlink()
        except OSError:
            pass
        if not done:
            remove_created_dirs(created)      # a failed first write leaves no empty directories behind


def remove_created_dirs(created: list[Path]) -> None:
    """Remove the directories of ``created`` (outermost first) again, if still empty."""
    for d in reversed(created):
        try:
            d.rmdir()
        except OSError:
            break


def write_text(path: str | Path, text: str) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def json_text(obj: Any) -> str:
    """``obj`` as the JSON text :func:`write_json` writes (indented, sorted keys, NumPy values as numbers)."""
    return json.dumps(obj, indent=2, sort_keys=True, default=_json_default) + "\n"


def write_json(path: str | Path, obj: Any) -> Path:
    return write_text(path, json_text(obj))


def write_csv(path: str | Path, frame, **kwargs) -> Path:
    """Write a pandas DataFrame as CSV atomically (``index=False`` by default)."""
    kwargs.setdefault("index", False)
    with atomic_path(path) as tmp:
        frame.to_csv(tmp, **kwargs)
    return Path(path)


def write_npz(path: str | Path, **arrays: np.ndarray) -> Path:
    """``np.savez_compressed`` atomically; arrays must not need pickle to load."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)
    return Path(path)


def _json_default(obj: Any):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


# --- loading intermediate files safely ------------------------------------------------
def load_npz(path: str | Path, rebuild: str, keys: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
    """All arrays of an ``.npz`` (or ``keys``), or :class:`InputError` naming the
    file and ``rebuild`` (the command that writes it again) when it does not load.

    Catches every way a damaged file fails: not a zip, a truncated member
    (zlib, EOF), a bad ``.npy`` header, an array that needs pickle.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("not found", path=path, hint=f"write it with {rebuild}")
    try:
        with np.load(path, allow_pickle=False) as z:
            names = z.files if keys is None else [k for k in keys if k in z.files]
            missing = [] if keys is None else [k for k in keys if k not in z.files]
            if missing:
                raise InputError(f"missing arrays {', '.join(missing)} (the file is incomplete or from "
                                 f"another version)", path=path, hint=f"rebuild it with {rebuild}")
            return {k: z[k] for k in names}
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001 - zipfile.BadZipFile, zlib.error, EOFError, ValueError, ...
        reason = (str(exc).splitlines() or [type(exc).__name__])[0]
        raise InputError(f"does not load, the file is damaged or incomplete ({reason})", path=path,
                         hint=f"delete it and rebuild it with {rebuild}") from None


def read_json(path: str | Path, rebuild: str) -> Any:
    """A JSON file, or :class:`InputError` naming it and ``rebuild`` when it does not parse."""
    path = Path(path)
    if not path.is_file():
        raise InputError("not found", path=path, hint=f"write it with {rebuild}")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise InputError(f"is not valid JSON ({exc.msg}), the file is damaged or incomplete", path=path,
                         row=exc.lineno, hint=f"delete it and rebuild it with {rebuild}") from None
    except UnicodeDecodeError:
        raise InputError("is not UTF-8 text, the file is damaged", path=path,
                         hint=f"delete it and rebuild it with {rebuild}") from None


def check_keras_archive(path: str | Path, hint: str, missing: str = "saved model not found") -> None:
    """``path`` is a complete ``.keras`` archive (a zip whose every member passes its CRC, with a
    ``config.json``), else :class:`InputError` naming it, with ``hint``.

    Keras reports a damaged archive as "File not found"; this says what is wrong.
    """
    import zipfile

    path = Path(path)
    if not path.is_file():
        raise InputError(missing, path=path, hint=hint)
    try:
        with zipfile.ZipFile(path) as zf:
            bad = zf.testzip()
            names = set(zf.namelist())
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        raise InputError(f"is not a readable Keras model archive, the file is damaged or cut short ({exc})",
                         path=path, hint=hint) from None
    if bad is not None or "config.json" not in names:
        what = f"member {bad} fails its checksum" if bad is not None else "it has no config.json"
        raise InputError(f"is not a complete Keras model archive ({what})", path=path, hint=hint)


def load_keras(path: str | Path, rebuild: str):
    """A saved Keras model (:func:`check_keras_archive` first), or :class:`InputError` naming the file and
    ``rebuild``. A model that Keras' safe mode refuses (a Python lambda inside, which could run code) is
    refused as such."""
    path = Path(path)
    check_keras_archive(path, hint=f"delete it and rebuild it with {rebuild}",
                        missing="saved model not found")
    import keras

    import replication.models  # noqa: F401  (registers the custom layers)
    try:
        return keras.saving.load_model(path)
    except Exception as exc:  # noqa: BLE001 - Keras raises many types for a bad file
        if "safe_mode" in str(exc):
            raise InputError("holds a Python lambda, which could run any code when loaded; Keras' safe mode "
                             "refused to load it", path=path,
                             hint=f"the package's runs never save one: rebuild it with {rebuild}; load it "
                                  "yourself with keras.saving.load_model(path, safe_mode=False) only if you "
                                  "trust whoever wrote it") from None
        reason = (str(exc).splitlines() or [type(exc).__name__])[0][:200]
        raise InputError(f"does not load as a Keras model ({type(exc).__name__}: {reason})", path=path,
                         hint=f"delete it and rebuild it with {rebuild}") from None
