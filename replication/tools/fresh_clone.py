"""Time a make target from a fresh clone (``tmmoe fresh-clone``, ``make fresh-clone``).

The README quotes how long ``make table1`` takes from a fresh clone, install
and data included. This command measures it: it clones the checkout's
committed ``HEAD`` into ``--dir`` (which must not exist), runs ``make TARGET``
there with nothing inherited from this checkout (no ``.venv``, ``data/`` or
``results/``), samples the machine's load average every 30 s, and writes
``RESULTS/fresh_clone_TARGET.md`` (the commit, the target, the wall time, the
exit code, cores and load) atomically. The clone's log is ``--dir``.log.

    make fresh-clone                              # make table1 in /tmp/tmmoe-fresh, results/fresh_clone_table1.md
    tmmoe fresh-clone --dir /tmp/f --target test  # any target: results/fresh_clone_test.md
    tmmoe fresh-clone --compare /tmp/f            # the clone's tables against this checkout's, cell by cell

After a ``make table1`` that succeeded, and with ``--compare DIR`` for a clone
made before, the clone's run tables are compared with this checkout's
``results/`` (:data:`COMPARED`: every CSV cell by cell, every Markdown table
line by line but its provenance line, which names the commits):
``RESULTS/fresh_clone_comparison.md`` says which files are identical and lists
the cells that differ.
"""

from __future__ import annotations

import argparse
import datetime
import os
import re
import subprocess
import threading
import time
from pathlib import Path

from replication import config, io, versions
from replication.tools import equivalence
from replication.errors import InputError


def clone_env(**extra: str) -> dict:
    """This process's environment for a make in a clone: nothing of this checkout's make variables, make's
    own job server or virtual environment inherited; ``extra`` set on top."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("DATA_DIR", "RESULTS_DIR", "FIGURES_DIR", "PROFILE", "MAKEFLAGS", "MFLAGS", "MAKELEVEL",
                        "VIRTUAL_ENV")}
    return {**env, **extra}


def measure(target: str, clone_dir: Path, log_path: Path) -> dict:
    """Clone ``HEAD`` into ``clone_dir``, run ``make target`` there; wall time, exit code, load."""
    commit = versions.git_output(config.ROOT, "rev-parse", "--short", "HEAD")
    if commit is None:
        raise InputError("is not a git checkout with a commit (or git is missing)", path=config.ROOT,
                         hint="run `tmmoe fresh-clone` from a clone of the repository")
    dirty = bool(versions.git_output(config.ROOT, "status", "--porcelain", "--untracked-files=no"))
    subprocess.run(["git", "clone", "-q", str(config.ROOT), str(clone_dir)], check=True)
    env = clone_env()
    loads: list[float] = []
    done = threading.Event()

    def sample():
        while not done.wait(30.0):
            loads.append(os.getloadavg()[0])

    threading.Thread(target=sample, daemon=True).start()
    start = time.perf_counter()
    with open(log_path, "w") as log:
        rc = subprocess.run(["make", target], cwd=clone_dir, env=env, stdout=log, stderr=subprocess.STDOUT).returncode
    wall = time.perf_counter() - start
    done.set()
    noise = sum(1 for line in log_path.read_text(errors="replace").splitlines() if TF_NOISE.search(line))
    return {"commit": commit, "dirty": dirty, "target": target, "wall_s": round(wall, 1), "exit": rc,
            "tf_noise": noise,
            "cores": os.cpu_count(), "load_mean": round(sum(loads) / len(loads), 2) if loads else None,
            "load_max": round(max(loads), 2) if loads else None,
            "date": datetime.date.today().isoformat(), "log": str(log_path)}


COMPARED: tuple[str, ...] = tuple(f"record/{name}" for name in (
    "table1.csv", "table1_verdicts.csv", "overlap.csv", "table1.md", "summary.md"))
"""The run tables ``make table1`` writes and the README quotes: the record's (docs/record.md)."""
TF_NOISE = re.compile(r"^[EWI]\d{4} |cuInit|NodeDef mentions attribute|oneDNN custom operations")
"""A line of TensorFlow's C++ start-up log (benign, but it reads as an error to a newcomer)."""


def compare(clone_results: Path, results: Path) -> list[dict]:
    """Each of :data:`COMPARED` in ``clone_results`` against ``results``: ``file``, ``size`` (cells or
    lines), ``differences`` (sentences), ``missing`` (which side lacks it)."""
    rows = []
    for name in COMPARED:
        a, b = results / name, clone_results / name
        if not (a.is_file() and b.is_file()):
            rows.append({"file": name, "size": 0, "differences": [],
                         "missing": "this checkout" if not a.is_file() else "the clone"})
            continue
        size, diff = equivalence.table_differences(a.read_text(), b.read_text(), csv=a.suffix == ".csv")
        rows.append({"file": name, "size": size, "differences": diff, "missing": None})
    return rows


def render_comparison(rows: list[dict], clone: Path, clone_commit: str | None, date: str) -> str:
    same = [r for r in rows if r["missing"] is None and not r["differences"]]
    lines = ["# A fresh clone's tables against this checkout's", "",
             f"Compared by `tmmoe fresh-clone` on {date}: the run tables of the clone {clone}"
             f"{f' (commit {clone_commit})' if clone_commit else ''} against this checkout's `results/`, every CSV "
             "cell by cell and every Markdown table line by line (its provenance line, which names the commits, "
             "left out).", "",
             "| file | compared | differing |", "|---|---|---|"]
    for r in rows:
        unit = "lines" if r["file"].endswith(".md") else "cells"
        what = (f"missing in {r['missing']}" if r["missing"] else
                "none" if not r["differences"] else f"{len(r['differences'])}")
        lines.append(f"| `{r['file']}` | {r['size']:,} {unit} | {what} |")
    lines += ["", f"{len(same)} of {len(rows)} files identical."]
    for r in rows:
        for d in r["differences"][:10]:
            lines.append(f"- `{r['file']}` {d}")
    return "\n".join(lines) + "\n"


def write_comparison(clone_dir: Path, results_dir: Path) -> tuple[Path, str, bool]:
    """:func:`compare` the clone's ``results/`` with ``results_dir``, written to ``fresh_clone_comparison.md``:
    the path, the text, and whether every file is there and identical."""
    commit = versions.git_output(clone_dir, "rev-parse", "--short", "HEAD")
    rows = compare(clone_dir / "results", results_dir)
    text = render_comparison(rows, clone_dir, commit, datetime.date.today().isoformat())
    same = all(r["missing"] is None and not r["differences"] for r in rows)
    return io.write_text(results_dir / "fresh_clone_comparison.md", text), text, same


def render(m: dict) -> str:
    status = "succeeded" if m["exit"] == 0 else f"FAILED (exit {m['exit']}, see {m['log']})"
    load = ("n/a" if m["load_mean"] is None else
            f"{m['load_mean']} on average, at most {m['load_max']} (1-minute load average, sampled every 30 s)")
    return "\n".join([
        f"# `make {m['target']}` from a fresh clone",
        "",
        f"Measured by `make fresh-clone` on {m['date']}: commit {m['commit']}"
        f"{' (the checkout had uncommitted changes, not in the clone)' if m['dirty'] else ''}, "
        f"install, data and everything the target needs included.",
        "",
        "| target | wall time | result | cores | load average during the run |",
        "|---|---|---|---|---|",
        f"| `make {m['target']}` | {m['wall_s']:,.0f} s ({m['wall_s'] / 60:.1f} min) | {status} | {m['cores']} | {load} |",
        "",
        f"Lines of TensorFlow's start-up log in its output: {m.get('tf_noise', 'not counted')}.",
        "",
    ])


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--target", default="table1", help="the make target (default table1)")
    parser.add_argument("--dir", type=Path, default=Path("/tmp/tmmoe-fresh"),
                        help="where to clone (must not exist; default /tmp/tmmoe-fresh)")
    parser.add_argument("--compare", type=Path, default=None, metavar="CLONE",
                        help="only compare the run tables of an earlier clone CLONE with this checkout's")
    parser.add_argument("--results-dir", type=Path, default=config.ROOT / "results",
                        help="where fresh_clone_TARGET.md goes (default results/ of this checkout)")


def command(args: argparse.Namespace) -> int:
    if args.compare is not None:
        if not (args.compare / "results").is_dir():
            raise InputError("holds no results/ directory", path=args.compare,
                             hint="give the directory of a clone that ran `make table1`")
        out, text, same = write_comparison(args.compare, args.results_dir)
        print(text)
        print(f"fresh-clone: wrote {out}")
        return 0 if same else 1
    if args.dir.exists():
        raise InputError("already exists", path=args.dir, hint="choose another --dir or remove it")
    log_path = args.dir.with_name(args.dir.name + ".log")
    m = measure(args.target, args.dir, log_path)
    text = render(m)
    out = io.write_text(args.results_dir / f"fresh_clone_{args.target}.md", text)
    print(text)
    print(f"fresh-clone: wrote {out}; the clone is {args.dir}")
    if m["exit"] == 0 and args.target == "table1":
        compared, text, _ = write_comparison(args.dir, args.results_dir)
        print(text)
        print(f"fresh-clone: wrote {compared}")
    return 0 if m["exit"] == 0 else 1
