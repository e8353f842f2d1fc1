"""The provenance line of a result table: which commits, Python and libraries made it.

:func:`replication.tools.readme.check_provenance` reads the commits after
:data:`PROVENANCE` and checks each producer (model runs, baselines runs, the
rendering) against HEAD's code.
"""

from __future__ import annotations


PROVENANCE = "Made from"
"""The provenance line's opening words: :func:`replication.tools.readme.check_provenance` reads the commits after them."""


RUN_KINDS = {"model": "model runs", "baselines": "baselines runs"}


def commits_text(envs: list[dict]) -> str:
    commits = sorted({(e.get("git") or {}).get("commit") or "unknown" for e in envs})
    modified = any((e.get("git") or {}).get("code_modified") for e in envs)
    state = "with uncommitted changes under replication/" if modified else "clean checkout"
    return f"{', '.join(f'`{c[:12]}`' for c in commits)} ({state})"


def provenance_note(runs: dict[str, dict], rendered: dict | None = None) -> list[str]:
    """Which code and libraries made a table: the commit(s) of its model runs and of its baselines runs
    (each kind checked against its own code by ``tmmoe readme --check``), the commit that rendered it,
    whether each checkout was clean, Python and the library versions (from each result's ``environment``).

    Args:
        rendered: the ``environment`` of the process writing the table (``None``: not stated).
    """
    by_kind: dict[str, list[dict]] = {}
    for r in runs.values():
        by_kind.setdefault(r.get("run", {}).get("kind", "model"), []).append(r.get("environment") or {})
    envs = [e for group in by_kind.values() for e in group]
    libs: dict[str, set] = {}
    for e in envs:
        for name, version in (e.get("libraries") or {}).items():
            libs.setdefault(name, set()).add(version)
    pythons = sorted({e.get("python") or "unknown" for e in envs})
    lib_text = ", ".join(f"{n} {'/'.join(sorted(v))}" for n, v in libs.items())
    parts = [f"{RUN_KINDS.get(kind, kind)} of commit {commits_text(group)}" for kind, group in sorted(by_kind.items(),
             key=lambda kv: list(RUN_KINDS).index(kv[0]) if kv[0] in RUN_KINDS else 9)]
    if rendered is not None:
        parts.append(f"rendered at commit {commits_text([rendered])}")
    return [f"{PROVENANCE} {'; '.join(parts)}; Python {'/'.join(pythons)}" + (f", {lib_text}." if lib_text else ".")]
