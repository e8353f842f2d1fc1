"""The generated sections of the README and the docs (``tmmoe readme``, ``make readme``).

Sections of README.md and of the documents in :data:`DOCUMENTS` that quote
results are never edited by hand. Each lies between two markers naming the
file it comes from::

    <!-- generated from results/table1.md by `make readme` -->
    ...
    <!-- end of results/table1.md -->

``tmmoe readme`` copies every named file (e.g. ``results/table1.md``, which
``make table1`` writes) to a tracked snapshot under ``docs/results/`` and
replaces the block by it, headings moved two levels down so that they nest
under the README's own section. The test suite checks that every block
equals its snapshot, so a README number always comes from a file a command
wrote.

    make table1 table2 && make readme      # regenerate, then commit README.md and docs/results/

The result tables among them (:data:`RUN_TABLES`) say which commit their runs
were made at (:data:`replication.experiments.provenance.PROVENANCE`).
:func:`check_provenance` (``tmmoe readme --check``, and a test of ``make
test``) fails when the code that makes results (:data:`RESULT_CODE`) changed
between that commit and HEAD, or the runs were made from uncommitted code:
the README then no longer shows what HEAD produces. A change that moves code
without changing a result is shown so by ``tmmoe equivalence``
(:mod:`replication.tools.equivalence`): its record in ``docs/equivalence/``
links the two commits, and a table made at one counts for the other
(:func:`equivalent_to_head`).
"""

from __future__ import annotations

import argparse
import functools
import re
from pathlib import Path

from replication import config, io, profiles
from replication.errors import InputError

DOCUMENTS = (Path("README.md"), Path("docs") / "results.md", Path("docs") / "data.md",
             Path("docs") / "reproducibility.md", Path("docs") / "convergence.md", Path("docs") / "diagnosis.md",
             Path("docs") / "extension.md", Path("docs") / "extension-results.md", Path("docs") / "record.md",
             Path("docs") / "claims.md")
EXTENSION_PROFILES = tuple(name for name in profiles.PROFILES
                           if name.removesuffix(profiles.CAUSAL_SUFFIX) in (profiles.EXTENSION.name,
                                                                           profiles.EXTENSION_LON.name))
"""The extension profiles whose results the docs quote, both processings (what ``make extension`` makes)."""
EXTENSION_GOALS = ("results/extension/goal-summary.md", *(f"results/{p}/goal.md" for p in EXTENSION_PROFILES))
"""The extension's goal: its summary (README) and its pages (docs/extension.md), one per extension profile."""
RECORD_PAGES = ("results/record/table1.md", "results/record/table2.md")
"""The record's Table 1 and Table 2 (docs/record.md): ``make table1`` and ``make table2`` with no PROFILE."""
SCREEN_PAGES = ("results/diagnosis-screen/screen.md", "results/diagnosis-screen/answer.md")
"""The diagnosis of TMMOE's longitudinal error (docs/diagnosis.md) and its answer (README): ``make diagnosis-page``."""
RECORD_CODE = ("replication/experiments/record.py", "replication/scheduling/record.py")
"""The record's renderer and its cell list (which runs exist): the record's pages alone depend on them."""
RECORD_GOALS = ("table1", "table2")
"""Goals that print the record with no ``PROFILE=``: a profile's own page of that name needs ``PROFILE=``."""
EXTENSION_TABLES = tuple(f"results/{p}/{page}.md" for p in EXTENSION_PROFILES
                         for page in ("table1", "horizons", "anticipation"))
"""The extension profiles' Table 1, errors at fixed horizons and anticipation (docs/extension-results.md)."""
RUN_TABLES = ("results/table1.md", "results/horizons.md", "results/anticipation.md", "results/table2.md",
              "results/control/convergence.md", "results/diagnosis.md",
              "results/fast-causal/table1.md", "results/fast-causal/horizons.md",
              "results/fast-causal/anticipation.md", "results/fast-causal/diagnosis.md", "results/lookahead.md",
              "results/claims/claims.md", *EXTENSION_GOALS, *EXTENSION_TABLES, *RECORD_PAGES, *SCREEN_PAGES)
"""Generated sources made from trained runs: each names the commit of its runs."""
PAGE_GOALS = {"claims.md": "claims-table", "goal.md": "extension-goal", "goal-summary.md": "extension-goal",
              "table2.md": "table2", "convergence.md": "control", "lookahead.md": "lookahead",
              "diagnosis.md": "diagnosis", "screen.md": "diagnosis-page", "answer.md": "diagnosis-page"}
"""The make goal that writes a run table again, by its file name (``table1`` for Table 1's pages)."""
PROFILE_FREE_GOALS = ("claims-table", "extension-goal", "control", "lookahead", "diagnosis-page")
"""Goals of :data:`PAGE_GOALS` that make their pages for a fixed set of profiles (no ``PROFILE=``)."""
RESULT_CODE = ("replication", "setup.cfg", "pyproject.toml",
               ":(exclude)replication/plots", ":(exclude)replication/tools",
               # the tooling's paths before it moved to replication/tools/ (their deletion is no result change)
               ":(exclude)replication/readme.py", ":(exclude)replication/bench.py",
               ":(exclude)replication/check_install.py", ":(exclude)replication/fresh_clone.py",
               ":(exclude)replication/notebook.py", ":(exclude)replication/versions.py",
               ":(exclude)replication/cli.py", ":(exclude)replication/serving",
               # serving's modules before they moved to replication/serving/
               ":(exclude)replication/predict.py", ":(exclude)replication/serving.py",
               ":(exclude)replication/registration.py",
               ":(exclude)replication/scheduling/engine.py", ":(exclude)replication/scheduling/status.py",
               ":(exclude)replication/scheduling/store.py", ":(exclude)replication/scheduling/identity.py",
               # their paths before scheduling moved to replication/scheduling/
               ":(exclude)replication/experiments/engine.py", ":(exclude)replication/experiments/status.py")
"""Git pathspec of the code whose change changes a result: data, processing, models, the protocol,
the package's dependencies; not the figures, the tooling, serving or scheduling."""
TABLE_ONLY = ("replication/experiments/tables.py", "replication/experiments/collect.py",
              "replication/experiments/provenance.py", "replication/experiments/horizons.py",
              "replication/experiments/anticipation.py", "replication/experiments/bootstrap.py",
              "replication/experiments/lookahead.py", "replication/experiments/claims.py",
              "replication/experiments/goal.py", "replication/experiments/record.py",
              "replication/experiments/screen.py")
"""Modules that only read finished runs and render tables: no run imports them."""
ANALYSIS_ONLY = ("replication/experiments/diagnosis.py",)
"""Experiments beside the protocol (docs/diagnosis.md): no run of a table imports them."""
BASELINE_ONLY = ("replication/experiments/baselines.py", "replication/experiments/kalman.py",
                 "replication/experiments/idm.py")
"""The baselines' fits: the baselines runs alone run them."""
CELL_LIST = ("replication/scheduling/record.py",)
"""Which runs the record holds: no run imports it, so a new cell changes no run."""
RUN_KIND_EXCLUDES = {
    "model runs": TABLE_ONLY + ANALYSIS_ONLY + CELL_LIST + BASELINE_ONLY,
    "baselines runs": TABLE_ONLY + ANALYSIS_ONLY + CELL_LIST + ("replication/models", "replication/experiments/run.py",
                                                    "replication/scheduling/checkpoint.py",
                                                    "replication/experiments/checkpoint.py"),
    "runs": (),                 # tables made before they named the kind of their runs: all the result code
    # the process that wrote the table: all the result code but the analyses and the baselines' fits (no
    # renderer imports them: tests/test_readme.py)
    "rendered at": ANALYSIS_ONLY + BASELINE_ONLY,
    # a report whose process trained its own models (docs/diagnosis.md): all of it but the baselines' fits
    "experiments run at": BASELINE_ONLY,
}
"""What each kind of producer named on a provenance line does not run: a change there leaves its outputs
valid (the Makefile's run rules do not depend on it either; tests/test_readme.py checks each against the
imports of its entry module in :data:`RUN_KIND_ENTRY`)."""
OWN_RENDERER = {"results/claims/claims.md": "replication/experiments/claims.py",
                **{goal: "replication/experiments/goal.py" for goal in EXTENSION_GOALS},
                **{page: RECORD_CODE for page in RECORD_PAGES},
                **{page: "replication/experiments/screen.py" for page in SCREEN_PAGES}}
"""Modules that render one table only (no run and no other table's rendering imports them): a change there
is a change of that table's rendering alone."""
RUN_KIND_ENTRY = {"model runs": "replication/experiments/run.py",
                  "baselines runs": "replication/experiments/baselines.py",
                  "rendered at": "replication/experiments/tables.py"}
COMMIT_HASH = re.compile(r"[0-9a-f]{7,40}")
"""A commit as a provenance line names it (7 to 40 hex digits; a ref such as ``HEAD`` is none)."""
COMMIT = re.compile(f"`({COMMIT_HASH.pattern})`")
PRODUCER = re.compile(r"(?P<kind>model runs|baselines runs|runs|rendered at|experiments run at) (?:of )?commit "
                      rf"(?P<commits>(?:`{COMMIT_HASH.pattern}`"
                      r"(?:, )?)+)(?: \((?P<state>[^)]*)\))?")
SNAPSHOT_DIR = Path("docs") / "results"
BLOCK = re.compile(r"(<!-- generated from (?P<src>\S+) by `make readme` -->\n)(?P<body>.*?)(<!-- end of (?P=src) -->)",
                   re.S)


def snapshot_path(root: Path, source: str) -> Path:
    """``results/table1.md`` -> ``ROOT/docs/results/table1.md`` (``results/control/table1.md`` -> ``control/table1.md``)."""
    rel = Path(source)
    parts = rel.parts[1:] if rel.parts and rel.parts[0] == "results" else rel.parts
    return root / SNAPSHOT_DIR / Path(*parts)


def render(text: str) -> str:
    """A generated file as it appears in the README: headings two levels deeper."""
    out = [("##" + line) if line.startswith("#") else line for line in text.rstrip("\n").split("\n")]
    return "\n".join(out) + "\n"


def blocks(readme: str) -> list[tuple[str, str]]:
    """``(source, body)`` of every generated block of the README text."""
    return [(m["src"], m["body"]) for m in BLOCK.finditer(readme)]


def update(root: Path, results_root: Path | None = None, only: list[str] | None = None) -> list[str]:
    """Refresh the snapshots from ``results_root`` (default ``root``) and the documents from them.

    Every source is checked before anything is written.

    Returns:
        The sources whose blocks were refreshed, in document order.
    """
    results_root = root if results_root is None else results_root
    texts = {doc: (root / doc).read_text() for doc in DOCUMENTS if (root / doc).is_file()}
    sources = list(dict.fromkeys(src for text in texts.values() for src, _ in blocks(text)))
    if only:
        unknown = [o for o in only if o not in sources]
        if unknown:
            raise InputError(f"no generated block is made from {', '.join(unknown)}", column="--only",
                             hint=f"name one of: {', '.join(sources)}")
        for source in sources:
            if source not in only and not snapshot_path(root, source).is_file():
                raise InputError("the snapshot of a generated block is missing", path=snapshot_path(root, source),
                                 hint=f"regenerate {source} too (`{regenerate_command(source)}`), then `make readme`")
        sources = [s for s in sources if s in only]
    for source in sources:
        if not (results_root / source).is_file():
            raise InputError("file named by a generated block is missing", path=results_root / source,
                             hint=f"run `{regenerate_command(source)}`, which writes it, then `make readme`")
    for source in sources:
        io.write_text(snapshot_path(root, source), (results_root / source).read_text())

    def fill(m: re.Match) -> str:
        return m.group(1) + render(snapshot_path(root, m["src"]).read_text()) + m.group(4)

    for doc, text in texts.items():
        io.write_text(root / doc, BLOCK.sub(fill, text))
    return sources


def _code_of(text: str) -> str | None:
    """A Python module's syntax tree without its docstrings (comments are not in it), or ``None``.

    Every statement that is a bare string (a module, class or function
    docstring, or an attribute docstring after an assignment) does nothing
    and is left out.
    """
    import ast

    try:
        tree = ast.parse(text)
    except SyntaxError:
        return None

    def bare_string(stmt) -> bool:
        return isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant) and \
            isinstance(stmt.value.value, str)

    for node in ast.walk(tree):
        for field in ("body", "orelse", "finalbody"):
            body = getattr(node, field, None)
            if isinstance(body, list) and any(isinstance(b, ast.stmt) for b in body):
                kept = [b for b in body if not bare_string(b)]
                setattr(node, field, kept or [ast.Pass()])
    return ast.dump(tree, include_attributes=False)


ABSENT_BLOB = "0" * 40
"""``git diff --raw``'s blob of a file missing on one side."""


@functools.lru_cache(maxsize=None)
def _blob_code(root: str, blob: str) -> str | None:
    """The digest of :func:`_code_of` of one blob (a file's content at some commit); ``None`` when it
    does not parse. Kept for the process: the commits of the tables share most of their blobs."""
    import hashlib

    from replication.versions import git_output

    text = git_output(Path(root), "cat-file", "blob", blob)
    code = None if text is None else _code_of(text)
    return None if code is None else hashlib.sha256(code.encode()).hexdigest()


def _same_code(root: Path, path: str, blob: str, other_blob: str) -> bool:
    """Whether ``path`` differs between two of its blobs in its docstrings and comments only
    (never for a file that is not Python or is missing on one side)."""
    if not path.endswith(".py") or ABSENT_BLOB in (blob, other_blob):
        return False
    a = _blob_code(str(root), blob)
    return a is not None and a == _blob_code(str(root), other_blob)


def code_changes(root: Path, commit: str, other: str, scope: tuple[str, ...]) -> list[str] | None:
    """The files of ``scope`` (a git pathspec) whose code differs between ``commit`` and ``other``
    (docstrings and comments aside); ``None`` when either commit is not in this checkout's history.
    Each answer is kept for the process (the tables share their commits)."""
    ids = [_commit_id(root, c) for c in (commit, other)]
    if None in ids:
        return None
    found = _code_changes(str(root), ids[0], ids[1], tuple(scope))   # by hash: HEAD moves
    return None if found is None else list(found)


def _commit_id(root: Path, rev: str) -> str | None:
    """:func:`replication.tools.equivalence.commit_id`, kept for the process where ``rev`` is a hash
    (a ref such as ``HEAD`` moves, and is asked each time)."""
    from replication.tools.equivalence import commit_id

    return _commit_of_hash(str(root), rev) if COMMIT_HASH.fullmatch(rev) else commit_id(root, rev)


@functools.lru_cache(maxsize=None)
def _commit_of_hash(root: str, rev: str) -> str | None:
    from replication.tools.equivalence import commit_id

    return commit_id(Path(root), rev)


@functools.lru_cache(maxsize=None)
def _code_changes(root: str, commit: str, other: str, scope: tuple[str, ...]) -> tuple[str, ...] | None:
    from replication.versions import git_output

    # two NUL-ended fields a file: ":MODE MODE BLOB BLOB STATUS" and its path, never quoted
    # (no rename pairing: a moved file is a change)
    changed = git_output(Path(root), "diff", "--raw", "-z", "--no-abbrev", "--no-renames", commit, other,
                         "--", *scope)
    if changed is None:
        return None
    fields = changed.split("\0")
    return tuple(path for meta, path in zip(fields[0::2], fields[1::2])
                 if meta.startswith(":") and not _same_code(Path(root), path, *meta.split()[2:4]))


def equivalent_to_head(root: Path, commit: str, scope: tuple[str, ...]) -> bool:
    """Whether records of ``tmmoe equivalence`` (:mod:`replication.tools.equivalence`) link ``commit`` to
    HEAD: a chain of commits ``commit = X0, ..., Xn`` where each step goes through one record ``(A, B)``
    whose ``A`` has ``X``'s code in ``scope`` (and ``B`` is the next ``X``), and ``Xn`` has HEAD's code."""
    from replication.tools import equivalence

    pairs = equivalence.records(root)
    head = equivalence.commit_id(root, "HEAD") or "HEAD"
    start = equivalence.commit_id(root, commit) or commit
    seen, todo = {start}, [start]
    while todo:
        x = todo.pop()
        for a, b in pairs:
            for p, q in ((a, b), (b, a)):
                if q in seen or code_changes(root, x, p, scope) != []:
                    continue
                if code_changes(root, q, head, scope) == []:
                    return True
                seen.add(q)
                todo.append(q)
    return False


def imported_modules(root: Path, entry: str) -> set[str]:
    """Paths (relative to ``root``) of the package modules ``entry`` imports, directly or not.

    Every import statement of ``entry`` counts, inside its functions too; of the modules it reaches,
    the module-level imports (a dependency's lazy import inside one of its functions, such as
    :func:`replication.io.load_keras` importing the models to read a saved one, is not followed).
    """
    import ast

    seen: set[str] = set()
    todo = [entry]
    while todo:
        rel = todo.pop()
        if rel in seen or not (root / rel).is_file():
            continue
        seen.add(rel)
        tree = ast.parse((root / rel).read_text())
        nodes = ast.walk(tree) if rel == entry else iter(tree.body)
        for node in nodes:
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            for name in names:
                if not name.startswith("replication"):
                    continue
                parts = name.split(".")
                for k in range(1, len(parts) + 1):   # a package's __init__ runs before its modules
                    base = root / Path(*parts[:k])
                    for cand in (base.with_suffix(".py"), base / "__init__.py"):
                        if cand.is_file():
                            todo.append(str(cand.relative_to(root)))
    return seen


def check_provenance(root: Path) -> list[str]:
    """Problems (one sentence each) with the provenance of the README's run tables; empty when every
    one was made from clean code that equals HEAD's result code."""
    from replication.experiments.provenance import PROVENANCE

    problems = []
    texts = {doc: (root / doc).read_text() for doc in DOCUMENTS if (root / doc).is_file()}
    sources = [src for text in texts.values() for src, _ in blocks(text) if src in RUN_TABLES]
    for source in dict.fromkeys(sources):
        snap = snapshot_path(root, source)
        line = next((ln for ln in snap.read_text().splitlines() if ln.startswith(PROVENANCE)), None) \
            if snap.is_file() else None
        if line is None:
            problems.append(f"{source}: no provenance line (made before tables named their commit): "
                            f"regenerate it and run `make readme`")
            continue
        producers = list(PRODUCER.finditer(line))
        if not producers:
            problems.append(f"{source}: its provenance line names no commit: regenerate it and run `make readme`")
        for m in producers:
            kind = m["kind"]
            if "uncommitted changes" in (m["state"] or ""):
                who = {"rendered at": "rendering", "experiments run at": "experiments"}.get(kind, kind)
                problems.append(f"{source}: its {who} used uncommitted code: "
                                "commit, regenerate, `make readme`")
            mine = set(renderer_modules(OWN_RENDERER.get(source, ())))
            others = tuple(dict.fromkeys(m for r in OWN_RENDERER.values() for m in renderer_modules(r)
                                         if m not in mine))
            scope = RESULT_CODE + tuple(f":(exclude){p}" for p in RUN_KIND_EXCLUDES[kind] + others)
            for commit in COMMIT.findall(m["commits"]):
                files = code_changes(root, commit, "HEAD", scope)
                if files is None:
                    problems.append(f"{source}: commit {commit} of its {kind} is not in this checkout's history")
                    continue
                if files and not equivalent_to_head(root, commit, scope):
                    what = {"rendered at": "the code that renders it", "experiments run at": "the code that made it"
                            }.get(kind, f"the code of its {kind}")
                    problems.append(f"{source}: {what} changed since commit {commit} "
                                    f"({', '.join(files[:5])}{' ...' if len(files) > 5 else ''}): regenerate it "
                                    f"(`{regenerate_command(source)}`) and run `make readme`")
    return problems


def renderer_modules(renderer: str | tuple[str, ...]) -> tuple[str, ...]:
    """The modules of an :data:`OWN_RENDERER` entry (one module, or several)."""
    return (renderer,) if isinstance(renderer, str) else tuple(renderer)


def regenerate_command(source: str) -> str:
    """The make command that writes the generated source ``source`` (``results/[PROFILE/]PAGE.md``,
    the data report, a fresh-clone record) again."""
    path = Path(source)
    if path.name == "data_report.md":
        return "make data"
    if path.name.startswith("fresh_clone_"):
        target = path.stem.removeprefix("fresh_clone_")
        return "make fresh-clone" + ("" if target in ("table1", "comparison") else f" FRESH_TARGET={target}")
    # the profile whose results directory holds the page (profiles.default_dirs decides it)
    profile = next((name for name, p in profiles.PROFILES.items()
                    if profiles.default_dirs(p)["results"] == path.parent), None)
    goal = PAGE_GOALS.get(path.name, "table1")
    if goal == "table1" and profile in EXTENSION_PROFILES:
        return "make extension"      # restores the stored runs, then every extension profile's tables
    if goal in PROFILE_FREE_GOALS or profile is None or (profile == profiles.FAST.name and goal not in RECORD_GOALS):
        return f"make {goal}"
    return f"make {goal} PROFILE={profile}"


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--root", type=Path, default=config.ROOT, help="repository root (default: this checkout)")
    parser.add_argument("--results-root", type=Path, default=None,
                        help="directory the block's paths are relative to (default --root)")
    parser.add_argument("--only", action="append", default=None, metavar="SOURCE",
                        help="refresh only the blocks made from SOURCE (e.g. results/claims/claims.md; "
                             "repeatable); the others keep their snapshots")
    parser.add_argument("--check", action="store_true",
                        help="only check that the run tables were made from HEAD's result code (writes nothing)")


def command(args: argparse.Namespace) -> int:
    if args.check:
        problems = check_provenance(args.root)
        for p in problems:
            print(f"readme: {p}")
        if problems:
            raise InputError(f"{len(problems)} generated section(s) do not come from HEAD's code",
                             path=args.root / "README.md", hint="regenerate them as listed above")
        print("readme: every run table of README.md and docs/ was made from HEAD's result code")
        return 0
    for source in update(args.root, args.results_root, args.only):
        print(f"readme: {source} -> {snapshot_path(args.root, source).relative_to(args.root)} and README.md")
    return 0
