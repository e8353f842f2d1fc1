"""Whether two commits make the same results (``tmmoe equivalence``, ``make equivalence``).

The README's run tables name the commits of their runs, and
:func:`replication.tools.readme.check_provenance` fails when the result code
changed since then. A change that only moves or renames code (a module split
in two, a function given keyword arguments) changes the result code but none
of its results; retraining every run to show that costs hours. This command
shows it directly: it clones both commits, runs the smoke pipeline in each
(:data:`PIPELINE`: the surrogate, both processings, every run of Table 1 and
Table 2 on both inputs, the tables, the look-ahead and the diagnosis), writes
every profile's settings beside it (the README's tables come from ``fast``,
not ``smoke``: :data:`PROFILES_SCRIPT`), and compares every file they write
(:func:`compare_trees`). Only when nothing
differs does it write a record, ``docs/equivalence/OLD-NEW.md``, which the
provenance check reads: a table made at a commit equivalent to one whose
result code equals HEAD's is what HEAD makes.

    make equivalence OLD=ecf800f              # the commit of the README's runs against HEAD
    tmmoe equivalence --old ecf800f --new HEAD --dir /tmp/tmmoe-equivalence

What is compared, file by file (the two sides written under different folders):

* arrays (``.npz``): every array, exactly (dtype, shape and values);
* results (``.json``): every field but those that say when, where and how
  long (:data:`VOLATILE_KEYS`);
* tables and text (``.csv``, ``.md``, ``.txt``): every line, but the
  provenance line (which names the commits), wall-time columns and a
  Markdown section on wall time (the data report's);
* everything else (the surrogate's CSVs, SUMO's files): every byte.

Left out (:data:`SKIPPED`): make's own markers and fragments, logs, timing
files, saved models and checkpoints (their zip and HDF5 containers hold dates;
the predictions they make are compared instead).
"""

from __future__ import annotations

import argparse
import datetime
import fnmatch
import json
import os
import re
import subprocess
import time
from pathlib import Path

from replication import config, io, versions
from replication.errors import InputError

PIPELINE: tuple[tuple[str, ...], ...] = (
    ("tables", "PROFILE=smoke", "RESULTS_DIR={out}/smoke"),
    ("table1", "PROFILE=smoke-causal", "RESULTS_DIR={out}/smoke-causal"),
    ("lookahead", "PROFILE=smoke", "RESULTS_DIR={out}/smoke", "CAUSAL_RESULTS_DIR={out}/smoke-causal"),
    ("diagnosis", "PROFILE=smoke", "RESULTS_DIR={out}/smoke"),
)
"""The make goals run in each clone, in order, with ``DATA_DIR={out}/data`` and :data:`SIM_MINUTES`."""
SIM_MINUTES = 4
"""Minutes of surrogate traffic (the smoke figures' length, tests/figure_fixtures.py)."""
SKIPPED = (".done", ".source", ".cache", "installed", "*.mk", "*.tmp", "*.log", "*.keras", "*.timing.json",
           "*timings.csv", "*.ckpt*", "*checkpoint*", "*.lock")
"""File and folder names (shell patterns) that say nothing about a result (``.cache``: the reader's cache,
named by the source file's modification time)."""
VOLATILE_KEYS = frozenset({"environment", "wall_s", "timings_s", "seconds", "date", "started", "finished",
                           "elapsed_s", "host", "pid", "path", "command"})
"""Keys of a result file that say when, where or how long, not what (dropped at any depth)."""
WALL_COLUMNS = re.compile(r"wall|elapsed", re.I)
"""A CSV or Markdown-table column, or a Markdown section heading, that holds wall times."""
RECORD_DIR = Path("docs") / "equivalence"
RECORD = re.compile(r"^Equivalent: commit `(?P<old>[0-9a-f]{40})` and commit `(?P<new>[0-9a-f]{40})`", re.M)


def _skipped(rel: Path) -> bool:
    return any(fnmatch.fnmatch(part, pat) for part in rel.parts for pat in SKIPPED)


def _strip(value):
    if isinstance(value, dict):
        return {k: _strip(v) for k, v in value.items() if k not in VOLATILE_KEYS}
    if isinstance(value, list):
        return [_strip(v) for v in value]
    return value


def _lines(text: str) -> list[tuple[int, str]]:
    """``(line number, text)`` of every line of a Markdown file but the provenance line, the body of a
    section whose heading names wall time, and the wall-time columns of its tables."""
    from replication.experiments.provenance import PROVENANCE

    out, in_wall_section, drop, in_table = [], False, [], False
    for i, ln in enumerate(text.splitlines()):
        if ln.startswith(PROVENANCE):
            continue
        if ln.startswith("#"):
            in_wall_section = bool(WALL_COLUMNS.search(ln))
        elif in_wall_section:
            continue
        if ln.startswith("|"):
            cells = ln.strip().strip("|").split("|")
            if not in_table:              # a table's first row is its header
                drop = [j for j, c in enumerate(cells) if WALL_COLUMNS.search(c)]
            in_table = True
            ln = "|" + "|".join(c for j, c in enumerate(cells) if j not in drop) + "|"
        else:
            in_table = False
        out.append((i + 1, ln))
    return out


def _csv_rows(text: str) -> list[tuple[int, list[str]]]:
    """``(line number, cells)`` of every row, the wall-time columns left out."""
    import csv
    import io as _io

    rows = list(csv.reader(_io.StringIO(text)))
    if not rows:
        return []
    keep = [i for i, name in enumerate(rows[0]) if not WALL_COLUMNS.search(name)]
    return [(n + 1, [r[i] for i in keep if i < len(r)]) for n, r in enumerate(rows)]


def table_differences(a_text: str, b_text: str, csv: bool) -> tuple[int, list[str]]:
    """How table ``b`` differs from table ``a``, the one comparison of tables (here and :mod:`.fresh_clone`).

    A CSV cell by cell, a Markdown file line by line; the provenance line, wall-time columns and
    sections left out (:func:`_csv_rows`, :func:`_lines`). Returns the size of ``a`` (cells or lines)
    and one sentence per difference: ``row N, column 'c': 'new' against 'old'`` (``line N: ...`` in
    Markdown), or one sentence on a differing shape.
    """
    if csv:
        x, y = _csv_rows(a_text), _csv_rows(b_text)
        header = x[0][1] if x else []
        size = sum(len(cells) for _, cells in x[1:])
        if len(x) != len(y) or (y and y[0][1] != header):
            return size, [f"{len(y)} rows and columns {(y[0][1] if y else [])[:4]}... against {len(x)} and "
                          f"{header[:4]}..."]
        return size, [f"row {n}, column '{header[j]}': {q!r} against {p!r}"
                      for (n, old), (_, new) in zip(x[1:], y[1:]) for j, (p, q) in enumerate(zip(old, new)) if p != q]
    x, y = _lines(a_text), _lines(b_text)
    if len(x) != len(y):
        return len(x), [f"{len(y)} lines against {len(x)}"]
    return len(x), [f"line {n}: {q!r} against {p!r}" for (n, p), (_, q) in zip(x, y) if p != q]


def difference(a: Path, b: Path, root_a: Path, root_b: Path) -> str | None:
    """How ``b`` differs from ``a`` (one sentence), or ``None`` when they hold the same result.

    Text is compared with each side's own folder written as ``<out>`` (a file may name where it lies).
    """
    import numpy as np

    if a.suffix == ".npz":
        with np.load(a, allow_pickle=False) as x, np.load(b, allow_pickle=False) as y:
            if sorted(x.files) != sorted(y.files):
                return f"arrays {sorted(y.files)} against {sorted(x.files)}"
            for key in x.files:
                p, q = x[key], y[key]
                if p.dtype != q.dtype or p.shape != q.shape or not np.array_equal(p, q, equal_nan=p.dtype.kind in "fc"):
                    return f"array '{key}' differs"
        return None
    if a.name == PROFILES_FILE:
        return _profiles_difference(a, b)
    raw_a, raw_b = a.read_bytes(), b.read_bytes()
    if a.suffix not in (".json", ".csv", ".md", ".txt"):
        return None if raw_a == raw_b else f"{len(raw_b):,} bytes differ from {len(raw_a):,}"
    ta = raw_a.decode().replace(str(root_a), "<out>")
    tb = raw_b.decode().replace(str(root_b), "<out>")
    if a.suffix == ".json":
        x, y = _strip(json.loads(ta)), _strip(json.loads(tb))
        if x == y:
            return None
        if not (isinstance(x, dict) and isinstance(y, dict)):
            return "its content differs"
        return "its fields differ (" + ", ".join(sorted(k for k in set(x) | set(y) if x.get(k) != y.get(k))[:5]) + ")"
    _, found = table_differences(ta, tb, csv=a.suffix == ".csv")
    return found[0] if found else None


def compare_trees(a: Path, b: Path) -> tuple[int, list[str]]:
    """Every result file under ``a`` against the one at the same place under ``b``: how many were
    compared, and the differences (one sentence each, the file named; a file on one side only counts)."""
    def files(root: Path) -> set[Path]:
        return {p.relative_to(root) for p in root.rglob("*") if p.is_file() and not _skipped(p.relative_to(root))}

    fa, fb = files(a), files(b)
    out = [f"{rel}: only in {a}" for rel in sorted(fa - fb)] + [f"{rel}: only in {b}" for rel in sorted(fb - fa)]
    for rel in sorted(fa & fb):
        why = difference(a / rel, b / rel, a.resolve(), b.resolve())
        if why:
            out.append(f"{rel}: {why}")
    return len(fa & fb), out


def commit_id(root: Path, rev: str) -> str | None:
    """The full hash of the commit ``rev`` names in the checkout ``root`` (a hash, a ref, ``HEAD``), or ``None``."""
    return versions.git_output(root, "rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}") or None


def _full(root: Path, rev: str) -> str:
    full = commit_id(root, rev)
    if full is None:
        raise InputError(f"names no commit of this checkout ({rev!r})", column="--old/--new",
                         hint="give a commit hash or a ref, e.g. `--old ecf800f`")
    return full


PROFILES_SCRIPT = """
import json, sys
try:
    from replication import profiles
except ImportError:                      # before the profiles moved to the package's root
    from replication.experiments import profiles
json.dump({n: p.as_dict() for n, p in sorted(profiles.PROFILES.items())}, sys.stdout, indent=1, sort_keys=True)
"""
"""Every profile's settings, written as ``profiles.json``: the smoke pipeline runs one profile, the README's
tables another, so a change to the ``fast`` profile alone shows here."""


PROFILES_FILE = "profiles.json"


def added_profiles(a: Path, b: Path) -> list[str]:
    """The profiles of ``b``'s ``profiles.json`` that ``a``'s lacks (new protocols: no result of ``a`` came
    from them)."""
    return sorted(set(json.loads(b.read_text())) - set(json.loads(a.read_text())))


def _profiles_difference(a: Path, b: Path) -> str | None:
    """How the profiles both commits have differ, or a profile of ``a`` that ``b`` lacks; a profile
    that only ``b`` has changes no result of ``a`` and is named in the record instead."""
    x, y = json.loads(a.read_text()), json.loads(b.read_text())
    gone = sorted(set(x) - set(y))
    changed = sorted(n for n in set(x) & set(y) if x[n] != y[n])
    if gone or changed:
        return "its fields differ (" + ", ".join((gone + changed)[:5]) + ")"
    return None


def write_profiles(src: Path, out: Path) -> None:
    """``out/profiles.json``: :data:`PROFILES_SCRIPT` run with the package of the clone ``src``."""
    env = {**os.environ, "PYTHONPATH": str(src)}
    text = subprocess.run([str(src / ".venv" / "bin" / "python"), "-c", PROFILES_SCRIPT], cwd=src, env=env,
                          check=True, capture_output=True, text=True).stdout
    (out / PROFILES_FILE).write_text(text)


def build(root: Path, commit: str, work: Path, log) -> tuple[Path, float]:
    """Clone ``root`` at ``commit`` into ``work/src`` and run :data:`PIPELINE` there with this checkout's
    environment; the outputs lie in ``work/out``. Returns the output folder and the wall time."""
    src, out = work / "src", work / "out"
    subprocess.run(["git", "clone", "-q", "--no-checkout", str(root), str(src)], check=True)
    subprocess.run(["git", "-C", str(src), "checkout", "-q", commit], check=True)
    venv = root / ".venv"
    if not (venv / "bin" / "tmmoe").is_file():
        raise InputError("has no installed environment (.venv/bin/tmmoe)", path=root, hint="run `make install`")
    (src / ".venv").symlink_to(venv)
    out.mkdir(parents=True)
    stamp = out / "installed"
    stamp.touch()
    from replication.tools.fresh_clone import clone_env

    env = clone_env(PYTHONPATH=str(src), TF_CPP_MIN_LOG_LEVEL="3")   # the clone's package, not the installed one
    start = time.perf_counter()
    for goal, *variables in PIPELINE:
        cmd = ["make", "--no-print-directory", "-j", "2", goal, f"DATA_DIR={out}/data", f"SIM_MINUTES={SIM_MINUTES}",
               f"STAMP={stamp}", *[v.format(out=out) for v in variables]]
        log.write(f"$ {' '.join(cmd)}\n")
        log.flush()
        rc = subprocess.run(cmd, cwd=src, env=env, stdout=log, stderr=subprocess.STDOUT).returncode
        if rc != 0:
            raise InputError(f"`make {goal}` failed at commit {commit[:12]} (exit {rc})", path=log.name,
                             hint="read the log; a commit from before `make lookahead` cannot be compared")
    write_profiles(src, out)
    return out, time.perf_counter() - start


def render_record(old: str, new: str, compared: int, walls: tuple[float, float], date: str,
                  added: list[str] = ()) -> str:
    goals = "; ".join("make " + " ".join(g) for g in PIPELINE)
    extra = (f" Profiles added at `{new[:12]}`, which no result of `{old[:12]}` came from: "
             f"{', '.join(f'`{n}`' for n in added)}; every profile both commits have is the same." if added else "")
    return (f"# Commits `{old[:12]}` and `{new[:12]}` make the same results\n\n"
            f"Checked by `tmmoe equivalence --old {old[:12]} --new {new[:12]}` on {date}: both commits cloned, "
            f"the smoke pipeline run in each ({goals}; {SIM_MINUTES} minutes of surrogate traffic; "
            f"{walls[0]:.0f} s and {walls[1]:.0f} s), and every file they wrote compared "
            "(replication/tools/equivalence.py says how). None differs: a table made at either commit is "
            "what the other makes, and `tmmoe readme --check` counts them as one." + extra + "\n\n"
            f"Equivalent: commit `{old}` and commit `{new}`, {compared} files compared, none differing.\n")


def records(root: Path) -> list[tuple[str, str]]:
    """The ``(old, new)`` full commit pairs of the records in ``docs/equivalence/``."""
    folder = root / RECORD_DIR
    pairs = []
    for path in sorted(folder.glob("*.md")) if folder.is_dir() else ():
        pairs += [(m["old"], m["new"]) for m in RECORD.finditer(path.read_text())]
    return pairs


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--old", required=True, help="the commit the README's runs were made at")
    parser.add_argument("--new", default="HEAD", help="the commit to compare it with (default HEAD)")
    parser.add_argument("--dir", type=Path, default=Path("/tmp/tmmoe-equivalence"),
                        help="scratch folder: one clone and its outputs per commit (DIR/<commit>/), a finished one "
                             "reused by a later comparison with the same commit")
    parser.add_argument("--root", type=Path, default=config.ROOT, help="repository root (default: this checkout)")


def built(root: Path, commit: str, scratch: Path) -> tuple[Path, float]:
    """The pipeline's outputs of ``commit`` (:func:`build`), made once in ``scratch/<commit>/`` and reused."""
    work = scratch / commit[:12]
    done = work / "built"
    if done.is_file():
        if not (work / "out" / "profiles.json").is_file():      # a build from before the profiles were compared
            write_profiles(work / "src", work / "out")
        return work / "out", float(done.read_text())
    if work.exists():
        import shutil

        shutil.rmtree(work)          # an interrupted build: start again
    work.mkdir(parents=True)
    with open(work / "pipeline.log", "w") as log:
        out, wall = build(root, commit, work, log)
    done.write_text(f"{wall:.1f}\n")
    return out, wall


def command(args: argparse.Namespace) -> int:
    root = args.root
    old, new = _full(root, args.old), _full(root, args.new)
    outs, walls = [], []
    for label, commit in (("old", old), ("new", new)):
        print(f"{label}: {commit[:12]}: the smoke pipeline in {args.dir / commit[:12]} ...", flush=True)
        out, wall = built(root, commit, args.dir)
        outs.append(out)
        walls.append(wall)
    compared, diffs = compare_trees(*outs)
    if diffs:
        print(f"{len(diffs)} of {compared} files differ between {old[:12]} and {new[:12]}; no record written:")
        for d in diffs[:40]:
            print(f"  {d}")
        return 1
    added = added_profiles(outs[0] / PROFILES_FILE, outs[1] / PROFILES_FILE)
    text = render_record(old, new, compared, tuple(walls), datetime.date.today().isoformat(), added)
    path = root / RECORD_DIR / f"{old[:12]}-{new[:12]}.md"
    path.parent.mkdir(parents=True, exist_ok=True)
    io.write_text(path, text)
    print(f"{compared} files identical; wrote {path} (commit it)")
    return 0
