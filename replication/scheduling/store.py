"""Finished runs kept in the repository (``store/<profile>/``), so that they outlive the machine.

A run under ``RESULTS_DIR/runs/`` lives as long as the checkout it was made in.
``tmmoe store put`` packs a finished, verified run into ``store/<profile>/``:

* ``<name>.json``: the run's result file, byte for byte (it records the digests
  of its predictions and history, :mod:`.verify`);
* ``<name>.tar.xz``: its history, timing, predictions and, below
  :data:`MAX_MODEL_BYTES`, its ``.keras``; the predictions without the
  compressed data of the test set's truths (:data:`SHARED_ARRAYS`), which
  every run of a cell holds alike and which are kept once, in
  ``shared/<sha256>``, and spliced back byte for byte;
* ``<name>.store.json``: the archive's size and SHA-256, every member's (as
  the run wrote it), the splices, the commit that stored it, and ``samples``:
  the samples file the run was made from and its content digest
  (:func:`replication.scheduling.identity.samples_sha256`).

``tmmoe store restore`` unpacks every stored run of a profile that
``RESULTS_DIR`` lacks, after checking the archive, every member and the run's
own digests, so a damaged or edited stored run is refused by name and never
served; a run made from other data than the local samples file is refused by
name too (:func:`replication.scheduling.identity.check`), so that nothing is
paired across different data. The restored files are written atomically and
dated now, so that make takes them as newer than the data and code of the
checkout they land in.

A run stored before records carried ``samples`` gets it from ``tmmoe store
attest`` (:func:`attest`), and only after its stored test targets were found
equal, window by window, to the test part that the local samples file gives
the run's split and fold.

    tmmoe store put --profile claims --data-dir data results/claims/runs/tmmoe_6s_random_f0.json
    tmmoe store restore --profile claims --data-dir data     # before `make claims` trains anything
    tmmoe store attest --profile claims --data-dir data      # a digest for every stored run lacking one
"""

from __future__ import annotations

import argparse
import hashlib
import io as _io
import json
import lzma
import os
import tarfile
import struct
import sys
import tempfile
import zipfile
from pathlib import Path

from replication import config, io, profiles, versions
from replication.errors import InputError
from replication.scheduling import identity, plan, verify
from replication.scheduling import record as record_cells
from replication.scheduling.plan import RunFiles

MAX_MODEL_BYTES = 1 << 20
"""A run's ``.keras`` is stored when at most this size: the LSTM's is, TMMOE's (2.2 MB) is not; but see
:data:`SHIP_MODEL_BYTES`."""
SHIP_MODEL_BYTES = 8 << 20
"""The limit for the models that ship: those of the record's runs (:mod:`.record`, TMMOE's included), while the
whole store stays under :data:`STORE_LIMIT_BYTES`."""
STORE_LIMIT_BYTES = 400 * 10 ** 6
"""What ``store/`` may hold in all before a record run's model is no longer kept (the run still is)."""
SHARED_ARRAYS = ("lon_true.npy", "lat_true.npy")
"""Members of a predictions file that every run of a cell holds alike (the test set's truths, half its bytes)."""
SHARED_DIR = "shared"
MEMBERS = ("history", "timing", "predictions", "model")
"""The companions of a run's result file that its archive holds (those that exist)."""


def store_dir(profile: str, root: str | Path | None = None) -> Path:
    """``STORE_DIR`` if set, else ``<root>/store/<profile>`` (the repository's, by default)."""
    env = os.environ.get("STORE_DIR")
    if root is None and env:
        return Path(env)
    return Path(config.ROOT if root is None else root) / "store" / profile


def _digest(data: bytes) -> dict:
    return {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}


def _refuse(what: str, path: Path, name: str) -> InputError:
    return InputError(f"stored run {name} is refused: {what}", path=path,
                      hint=f"restore it from git (`git checkout -- {path.parent}/{name}.*`), or delete "
                           f"{path.parent}/{name}.* so that `make claims` trains the run again")


def cut_shared(npz: bytes) -> tuple[bytes, list[dict], dict[str, bytes]]:
    """``npz`` without the compressed data of its :data:`SHARED_ARRAYS` members: the rest of its bytes,
    the cuts (``member``, ``offset`` into ``npz``, ``bytes``, ``sha256``) and the pieces cut, by SHA-256."""
    cuts, pieces = [], {}
    with zipfile.ZipFile(_io.BytesIO(npz)) as zf:
        for info in zf.infolist():
            if info.filename not in SHARED_ARRAYS:
                continue
            h = info.header_offset
            if npz[h:h + 4] != b"PK\x03\x04":
                raise ValueError(f"no local header for {info.filename} at {h}")
            name_len, extra_len = struct.unpack("<HH", npz[h + 26:h + 30])
            start = h + 30 + name_len + extra_len
            piece = npz[start:start + info.compress_size]
            cuts.append({"member": info.filename, "offset": start, **_digest(piece)})
            pieces[cuts[-1]["sha256"]] = piece
    cuts.sort(key=lambda c: c["offset"])
    rest, pos = [], 0
    for c in cuts:
        rest.append(npz[pos:c["offset"]])
        pos = c["offset"] + c["bytes"]
    rest.append(npz[pos:])
    return b"".join(rest), cuts, pieces


def splice(rest: bytes, cuts: list[dict], pieces: dict[str, bytes]) -> bytes:
    """The inverse of :func:`cut_shared`: ``rest`` with every cut piece put back at its offset."""
    out, pos, shift = [], 0, 0
    for c in sorted(cuts, key=lambda c: c["offset"]):
        at = c["offset"] - shift            # where the piece was cut out of ``rest``
        out += [rest[pos:at], pieces[c["sha256"]]]
        pos, shift = at, shift + c["bytes"]
    out.append(rest[pos:])
    return b"".join(out)


def stored_names(directory: Path) -> list[str]:
    return sorted(p.name.removesuffix(".store.json") for p in Path(directory).glob("*.store.json"))


def samples_entry(result: dict, data_dir: str | Path, checked: str) -> dict:
    """The record's ``samples``: the file a run's result names in ``data_dir``, its content digest, and
    how the two were tied (``checked``)."""
    name = result["data"]["file"]
    return {"file": name, "sha256": identity.samples_sha256(Path(data_dir) / name), "checked": checked}


def store_bytes(root: Path) -> int:
    """Bytes of every file under ``root`` (the repository's ``store/``)."""
    return sum(p.stat().st_size for p in Path(root).rglob("*") if p.is_file())


def model_limit(profile: str | None, directory: Path) -> int:
    """The largest ``.keras`` that a run of ``profile`` keeps in ``directory``: :data:`SHIP_MODEL_BYTES` for a
    record run while the store (``directory``'s parent) is under :data:`STORE_LIMIT_BYTES`, else
    :data:`MAX_MODEL_BYTES`."""
    if profile in record_cells.PROFILES and store_bytes(Path(directory).parent) < STORE_LIMIT_BYTES:
        return SHIP_MODEL_BYTES
    return MAX_MODEL_BYTES


def put(result_path: str | Path, directory: str | Path, *, data_dir: str | Path, replace: bool = False) -> dict:
    """Store the finished run ``result_path`` in ``directory``; returns its ``.store.json`` record.

    The run is verified first (:func:`verify.verify_run`); a run stored already is
    checked against the store and left as it is, unless ``replace`` (``tmmoe store put --replace``): then
    this run takes its place (never silently: a different run under a stored name is refused without it).
    ``data_dir``: the folder of the samples file the run was made from (make stores a run in the recipe
    that trained it), whose digest the record keeps.
    """
    files = RunFiles.of(result_path)
    name, directory = files.result.stem, Path(directory)
    verify.verify_run(files.result)
    result_bytes = files.result.read_bytes()
    if (directory / f"{name}.store.json").is_file() and not replace:
        record = read_record(directory, name)
        if record["members"][files.result.name] != _digest(result_bytes):
            raise InputError(f"a different run {name} is stored already", path=directory / f"{name}.json",
                             hint="store it with `tmmoe store put --replace` if this run is meant to replace it "
                                  "(then regenerate the pages that read it)")
        return record
    members = {files.result.name: result_bytes}
    limit = model_limit(json.loads(result_bytes)["run"].get("profile"), directory)
    for role in MEMBERS:
        path = getattr(files, role)
        if path.is_file() and (role != "model" or path.stat().st_size <= limit):
            members[path.name] = path.read_bytes()
    packed, cuts = dict(members), []
    if files.predictions.name in packed:
        packed[files.predictions.name], cuts, pieces = cut_shared(packed[files.predictions.name])
        for sha, piece in pieces.items():
            path = directory / SHARED_DIR / sha
            if not path.is_file():
                with io.atomic_path(path, suffix="") as tmp:
                    tmp.write_bytes(piece)
    buf = _io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:xz", preset=9 | lzma.PRESET_EXTREME) as tar:
        for member, data in sorted(packed.items()):
            if member == files.result.name:
                continue
            info = tarfile.TarInfo(member)
            info.size, info.mtime, info.mode = len(data), 0, 0o644
            tar.addfile(info, _io.BytesIO(data))
    archive = buf.getvalue()
    record = {"run": name, "archive": _digest(archive),
              "members": {m: _digest(d) for m, d in sorted(members.items())},
              "spliced": {files.predictions.name: cuts} if cuts else {},
              "stored_at_commit": (versions.git_state() or {}).get("commit"),
              "samples": samples_entry(json.loads(result_bytes), data_dir, "stored by the process that trained it")}
    with io.atomic_path(directory / f"{name}.tar.xz") as tmp:
        tmp.write_bytes(archive)
    with io.atomic_path(directory / f"{name}.json") as tmp:
        tmp.write_bytes(result_bytes)
    io.write_json(directory / f"{name}.store.json", record)   # written last: a run with a record is stored
    return record


def read_record(directory: Path, name: str) -> dict:
    path = Path(directory) / f"{name}.store.json"
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
        record["archive"]["sha256"], record["members"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise _refuse(f"its record is unreadable ({exc})", path, name) from None
    return record


def read_stored(directory: str | Path, name: str) -> dict[str, bytes]:
    """Every file of stored run ``name``, checked against its record: ``{file name: bytes}``.

    Raises:
        InputError: naming the stored file that is missing, damaged or edited.
    """
    directory = Path(directory)
    record = read_record(directory, name)
    archive_path, result_path = directory / f"{name}.tar.xz", directory / f"{name}.json"
    for path in (archive_path, result_path):
        if not path.is_file():
            raise _refuse("a file of it is missing", path, name)
    archive = archive_path.read_bytes()
    if _digest(archive) != record["archive"]:
        raise _refuse("its archive differs from the one stored (damaged or edited)", archive_path, name)
    out = {result_path.name: result_path.read_bytes()}
    try:
        with tarfile.open(fileobj=_io.BytesIO(archive), mode="r:xz") as tar:
            for info in tar.getmembers():
                if not info.isfile() or "/" in info.name or info.name.startswith("."):
                    raise _refuse(f"its archive holds an unexpected member '{info.name}'", archive_path, name)
                out[info.name] = tar.extractfile(info).read()
    except (tarfile.TarError, lzma.LZMAError, EOFError) as exc:
        raise _refuse(f"its archive is unreadable ({exc})", archive_path, name) from None
    for member, cuts in (record.get("spliced") or {}).items():
        if member not in out:
            raise _refuse(f"its archive lacks {member}", archive_path, name)
        pieces = {}
        for c in cuts:
            path = directory / SHARED_DIR / c["sha256"]
            piece = path.read_bytes() if path.is_file() else None
            if piece is None or _digest(piece) != {"bytes": c["bytes"], "sha256": c["sha256"]}:
                raise _refuse(f"the shared part of its {c['member']} is " + ("missing" if piece is None else
                              "damaged or edited"), path, name)
            pieces[c["sha256"]] = piece
        out[member] = splice(out[member], cuts, pieces)
    if set(out) != set(record["members"]):
        raise _refuse(f"it holds {sorted(out)}, its record names {sorted(record['members'])}", archive_path, name)
    for member, data in out.items():
        if _digest(data) != record["members"][member]:
            where = result_path if member == result_path.name else archive_path
            raise _refuse(f"{member} differs from what was stored (damaged or edited)", where, name)
    return out


def restore_run(directory: str | Path, name: str, runs_dir: str | Path) -> Path:
    """Write stored run ``name`` into ``runs_dir``; returns its result path.

    The files are unpacked into a folder beside, checked there against the run's own digests, then
    moved into place, the result file last: a refused run leaves nothing in ``runs_dir``.
    """
    runs_dir = Path(runs_dir)
    data = read_stored(directory, name)
    result_name = f"{name}.json"
    result = json.loads(data[result_name])
    try:
        runs_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise io.fs_error(exc, runs_dir, "create the directory") from None
    with tempfile.TemporaryDirectory(prefix=f".{name}.restoring.", dir=runs_dir) as tmp:
        staging = Path(tmp)
        for member, content in data.items():
            (staging / member).write_bytes(content)
        try:
            verify.verify_run(staging / result_name, result, model=(staging / f"{name}.keras").is_file())
        except InputError as exc:
            raise _refuse(exc.message, Path(directory) / result_name, name) from None
        for member in sorted(data, key=lambda m: m == result_name):   # the result file last
            os.replace(staging / member, runs_dir / member)
    return runs_dir / result_name


def restore(profile: profiles.Profile, results_dir: str | Path, directory: str | Path, *,
            data_dir: str | Path) -> dict[str, list[str]]:
    """Restore every stored run of ``profile`` that ``results_dir`` lacks.

    Returns ``{"restored": [...], "present": [...], "not stored": [...]}`` (run names). A run present
    in ``results_dir`` and in the store must be the stored run (its result file byte for byte). Every
    stored run, restored or present, must have been made from the samples file of ``data_dir``
    (:func:`replication.scheduling.identity.check`); one that was not stops the restore by name.
    """
    directory, runs_dir = Path(directory), Path(results_dir) / "runs"
    stored = set(stored_names(directory))
    out: dict[str, list[str]] = {"restored": [], "present": [], "not stored": []}
    for spec in planned(profile):
        if spec.name not in stored:
            out["not stored"].append(spec.name)
            continue
        record = read_record(directory, spec.name)
        identity.check(spec.name, record.get("samples"), data_dir, directory / f"{spec.name}.store.json")
        if spec.path(results_dir).is_file():
            if _digest(spec.path(results_dir).read_bytes()) != record["members"][f"{spec.name}.json"]:
                raise InputError(f"run {spec.name} differs from the stored run of that name",
                                 path=spec.path(results_dir),
                                 hint=f"delete {runs_dir}/{spec.name}.* to use the stored run, or "
                                      f"{directory}/{spec.name}.* to keep this one")
            out["present"].append(spec.name)
        else:
            restore_run(directory, spec.name, runs_dir)
            out["restored"].append(spec.name)
    return out


def planned(profile: profiles.Profile) -> list[plan.RunSpec]:
    """Every model run of the profile (Table 1's, then Table 2's, then the record's cells of it,
    :mod:`.record`), each once: the claims compare models with models, so the baselines runs are not
    part of them (docs/claims.md)."""
    specs = plan.table1_runs(profile) + plan.table2_runs(profile) + record_cells.model_runs(profile.name)
    return list({s.name: s for s in specs}.values())


TARGET_ARRAYS = {"sample_index": "index", "recording": "recording", "car_id": "car_id", "t_end": "t_end",
                 "intent_true": "y_intent", "lon_true": "y_lon", "lat_true": "y_lat"}
"""A stored run's test-set arrays (its predictions file) and the samples' fields they must equal."""


def attest(profile: profiles.Profile, directory: str | Path, data_dir: str | Path) -> dict[str, list[str]]:
    """Record the samples digest of every stored run of ``directory`` whose record lacks one, after checking
    that its stored test targets (:data:`TARGET_ARRAYS`) equal, window by window, the test part that the
    local samples give its split and fold (:func:`replication.experiments.dataset.prepare`).

    Returns ``{"attested": [...], "carried": [...], "differ": [...]}`` (run names; ``carried``: a digest
    recorded already). A run whose targets differ keeps its record as it is and is named in ``differ``.
    """
    import numpy as np

    from replication.experiments import dataset

    directory = Path(directory)
    out: dict[str, list[str]] = {"attested": [], "carried": [], "differ": []}
    for name in stored_names(directory):
        rec = read_record(directory, name)
        if rec.get("samples"):
            out["carried"].append(name)
            continue
        data = read_stored(directory, name)
        result = json.loads(data[f"{name}.json"])
        run = result["run"]
        samples, part = dataset.prepare(data_dir, run["duration"], profiles.get_profile(run["profile"]),
                                        run["split"], run["fold"], run.get("drop"))
        test = samples.take(part.test)
        with np.load(_io.BytesIO(data[f"{name}.predictions.npz"]), allow_pickle=False) as z:
            same = all(np.array_equal(z[a], getattr(test, f)) and z[a].dtype == getattr(test, f).dtype
                       for a, f in TARGET_ARRAYS.items())
        if not same:
            out["differ"].append(name)
            continue
        commit = (versions.git_state() or {}).get("commit")
        rec["samples"] = samples_entry(result, data_dir, f"its {len(test)} stored test windows equal the local "
                                                         f"samples' window by window (tmmoe store attest at "
                                                         f"commit {commit})")
        io.write_json(directory / f"{name}.store.json", rec)
        out["attested"].append(name)
    return out


def size_report(directory: str | Path) -> list[dict]:
    """Bytes in the store per run (result file, archive and record), and of the shared parts."""
    rows = []
    for name in stored_names(directory):
        files = [Path(directory) / f"{name}{s}" for s in (".json", ".tar.xz", ".store.json")]
        rows.append({"run": name, "bytes": sum(f.stat().st_size for f in files if f.is_file())})
    shared = sorted((Path(directory) / SHARED_DIR).glob("*"))
    rows.append({"run": f"{SHARED_DIR}/ ({len(shared)} pieces)", "bytes": sum(f.stat().st_size for f in shared)})
    return rows


# --- the command ----------------------------------------------------------------------------
def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("action", choices=("put", "restore", "check", "attest", "size"),
                        help="put: store finished runs; restore: unpack the stored runs RESULTS_DIR lacks; "
                             "check: verify every stored run; attest: record the samples digest of every stored "
                             "run lacking one, after checking its test targets against the local samples; "
                             "size: bytes per stored run")
    parser.add_argument("runs", nargs="*", help="put: the result files (X.json) to store "
                                                "(default: every finished run of the profile)")
    profiles.add_argument(parser, default="claims", what="the profile whose runs to store or restore")
    parser.add_argument("--results-dir", default=None, help="default: the profile's")
    parser.add_argument("--store-dir", default=None, help="default: STORE_DIR, else store/<profile>/")
    parser.add_argument("--data-dir", default=None,
                        help="the samples the runs were made from (put), are checked against (restore, attest); "
                             "default: the profile's (DATA_DIR if set)")
    parser.add_argument("--replace", action="store_true",
                        help="put: let this run take the place of a different stored run of its name")


def command(args: argparse.Namespace) -> int:
    profile = profiles.get_profile(args.profile)
    results_dir = Path(args.results_dir) if args.results_dir else profiles.default_dir("results", profile)
    directory = Path(args.store_dir) if args.store_dir else store_dir(profile.name)
    data_dir = Path(args.data_dir) if args.data_dir else profiles.default_dir("data", profile)
    if args.action == "put":
        paths = [Path(p) for p in args.runs] or [s.path(results_dir) for s in planned(profile)
                                                 if s.path(results_dir).is_file()]
        for p in paths:
            previous = read_record(directory, p.stem) if (directory / f"{p.stem}.store.json").is_file() else None
            record = put(p, directory, data_dir=data_dir, replace=args.replace)
            if args.replace and previous is not None:
                changed = sorted(m for m in set(previous["members"]) | set(record["members"])
                                 if previous["members"].get(m) != record["members"].get(m))
                print(f"store: {record['run']} replaced; files that changed: {', '.join(changed) or 'none'}")
            print(f"store: {record['run']} in {directory} ({record['archive']['bytes'] / 1e6:.2f} MB archive)")
        return 0
    if args.action == "restore":
        out = restore(profile, results_dir, directory, data_dir=data_dir)
        print(f"store: {len(out['restored'])} run(s) restored into {results_dir}/runs, "
              f"{len(out['present'])} present already, {len(out['not stored'])} not stored")
        return 0
    if args.action == "attest":
        out = attest(profile, directory, data_dir)
        print(f"store: {len(out['attested'])} run(s) attested against {data_dir}, {len(out['carried'])} carried a "
              f"digest already, {len(out['differ'])} differ")
        for name in out["differ"]:
            print(f"error: stored run {name}: its test targets differ from {data_dir}'s samples; no digest "
                  "recorded", file=sys.stderr)
        return 1 if out["differ"] else 0
    if args.action == "check":
        names = stored_names(directory)
        for name in names:
            read_stored(directory, name)
        print(f"store: {len(names)} stored run(s) in {directory}, none damaged")
        return 0
    rows = size_report(directory)
    for r in rows:
        print(f"{r['run']}\t{r['bytes'] / 1e6:.2f} MB")
    print(f"total\t{sum(r['bytes'] for r in rows) / 1e6:.2f} MB in {len(rows) - 1} run(s) and the shared parts")
    return 0
