"""A throw-away git repository for the provenance tests: a README with one generated block, committed."""

from __future__ import annotations

import subprocess
from pathlib import Path


def git(root: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(root), *args], check=True, capture_output=True, text=True).stdout.strip()


def table1_repo(root: Path, files: dict[str, str]) -> str:
    """``root`` made a repository holding ``files`` (path -> text) and a README that quotes
    ``results/table1.md``, all committed; returns the commit."""
    git(root, "init", "-q")
    git(root, "config", "user.email", "t@example.org")
    git(root, "config", "user.name", "t")
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    (root / "README.md").write_text("<!-- generated from results/table1.md by `make readme` -->\nx\n"
                                    "<!-- end of results/table1.md -->\n")
    git(root, "add", "-A")
    git(root, "commit", "-qm", "a")
    return git(root, "rev-parse", "HEAD")
