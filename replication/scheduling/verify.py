"""Every run file checked before it is used: digests of a run's companions in its result file.

make tracks a run by its result file ``X.json`` alone, so a damaged
``X.predictions.npz``, ``X.history.json`` or ``X.keras`` (a copy cut short, a
disk that filled up) would otherwise be served into a table, a figure or
``tmmoe predict`` as if it were the run's. The result file therefore records
the SHA-256 and size of the companions whose bytes are deterministic (the
predictions and the history; :func:`digests`, written by ``tmmoe run`` and
``tmmoe baselines``), and the model archive, whose bytes carry Keras' save
date, is checked by the CRC of every member of its zip (:func:`check_model`).

:func:`verify_run` checks one run; ``tmmoe verify-runs`` (run by ``make
table1`` before it collects anything) checks every run of a profile and names
each damaged file with the command that rebuilds it.
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path

from replication import io, profiles
from replication.errors import InputError
from replication.scheduling import plan
from replication.scheduling.plan import RunFiles

CHECKED = ("predictions", "history")
"""Companions whose digest the result file records (the model is checked by its zip CRCs)."""


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def digests(result_path: str | Path) -> dict[str, dict]:
    """``{role: {"name", "bytes", "sha256"}}`` of the run's checked companions that exist (written last,
    into the result file)."""
    files = RunFiles.of(result_path)
    out = {}
    for role in CHECKED:
        path = getattr(files, role)
        if path.is_file():
            out[role] = {"name": path.name, "bytes": path.stat().st_size, "sha256": sha256(path)}
    return out


def rebuild_hint(result_path: Path) -> str:
    stem = Path(result_path).with_suffix("")
    return (f"delete the run's files ({stem}.*) and rerun the make goal that made it, with the same PROFILE "
            "(`make table1` trains it again; `make claims` and `make extension` restore a stored run from store/)")


def check_model(result_path: str | Path, model: Path | None = None) -> None:
    """The run's ``.keras`` archive is complete: a zip whose every member passes its CRC, with a config."""
    model = RunFiles.of(result_path).model if model is None else Path(model)
    io.check_keras_archive(model, hint=rebuild_hint(result_path), missing="the run's model file is missing")


def verify_run(result_path: str | Path, result: dict | None = None, model: bool = True) -> dict:
    """Check a finished run's files against its result file; returns the result.

    Raises:
        InputError: naming the first damaged, missing or changed file and the command that rebuilds it.
            A result written before the digests were recorded names itself.
    """
    result_path = Path(result_path)
    if result is None:
        try:
            result = json.loads(result_path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise InputError("run result not found", path=result_path, hint=rebuild_hint(result_path)) from None
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise InputError(f"is not a valid result file, the file is damaged ({exc})", path=result_path,
                             hint=rebuild_hint(result_path)) from None
    recorded = result.get("files") if isinstance(result, dict) else None
    if not isinstance(recorded, dict):
        raise InputError("the result file records no digests of the run's files (written by an earlier "
                         "version)", path=result_path, column="files", hint=rebuild_hint(result_path))
    files = RunFiles.of(result_path)
    for role, want in recorded.items():
        path = getattr(files, role, None)
        if path is None or not isinstance(want, dict):
            raise InputError(f"unknown file role '{role}'", path=result_path, column="files",
                             hint=rebuild_hint(result_path))
        if not path.is_file():
            raise InputError(f"the run's {role} file is missing", path=path, hint=rebuild_hint(result_path))
        size = path.stat().st_size
        if size != want.get("bytes") or sha256(path) != want.get("sha256"):
            what = (f"{size} bytes, the run wrote {want.get('bytes')}" if size != want.get("bytes")
                    else "its content differs from what the run wrote")
            raise InputError(f"is damaged or was changed after the run ({what})", path=path,
                             hint=rebuild_hint(result_path))
    if model and result.get("run", {}).get("kind") == "model":
        check_model(result_path)
    return result


# --- the command ----------------------------------------------------------------------------
def configure_parser(parser: argparse.ArgumentParser) -> None:
    profiles.add_argument(parser)
    parser.add_argument("--results-dir", default=None, help="default: the profile's")
    parser.add_argument("--table", choices=("table1", "table2"), default=None,
                        help="only the runs of this table (default: every run of the profile)")


def command(args: argparse.Namespace) -> int:
    """Check every finished run of the profile; the first damaged file stops with its rebuild command."""
    profile = profiles.get_profile(args.profile)
    results_dir = Path(args.results_dir or profiles.default_dir("results", profile))
    specs = {"table1": plan.table1_runs(profile) + plan.baseline_runs(profile),
             "table2": plan.table2_runs(profile)}
    chosen = specs[args.table] if args.table else list(dict.fromkeys(specs["table1"] + specs["table2"]))
    checked = 0
    for spec in chosen:
        path = spec.path(results_dir)
        if path.is_file():
            verify_run(path)
            checked += 1
    print(f"verify-runs: {checked} finished run(s) of {len(chosen)} checked in {results_dir}, none damaged")
    return 0
