"""The README's generated sections equal the files they are generated from."""

from __future__ import annotations

import pytest

from replication import config, readme
from replication.errors import InputError


def test_every_generated_block_equals_its_snapshot():
    found = [b for doc in readme.DOCUMENTS for b in readme.blocks((config.ROOT / doc).read_text())]
    assert {s for s, _ in found} >= {"data/data_report.md"}
    for source, body in found:
        snap = readme.snapshot_path(config.ROOT, source)
        assert snap.is_file(), f"{snap} is missing: run `make readme`"
        assert body == readme.render(snap.read_text()), f"README block of {source} is stale: run `make readme`"


def test_update_copies_the_results_and_rewrites_only_the_blocks(tmp_path):
    (tmp_path / "results" / "control").mkdir(parents=True)
    (tmp_path / "results" / "table1.md").write_text("# Table 1\n\n| a | b |\n|---|---|\n| 1 | 2 |\n")
    (tmp_path / "results" / "control" / "table1.md").write_text("# Control\n\ntext\n")
    (tmp_path / "README.md").write_text(
        "# Title\n\nintro\n\n<!-- generated from results/table1.md by `make readme` -->\nold\n"
        "<!-- end of results/table1.md -->\n\nmiddle\n\n"
        "<!-- generated from results/control/table1.md by `make readme` -->\n"
        "<!-- end of results/control/table1.md -->\nend\n")
    assert readme.update(tmp_path) == ["results/table1.md", "results/control/table1.md"]
    text = (tmp_path / "README.md").read_text()
    assert "### Table 1\n\n| a | b |" in text and "old" not in text and "### Control\n\ntext\n<!-- end" in text
    assert text.startswith("# Title\n\nintro\n") and "\nmiddle\n" in text and text.endswith("end\n")
    assert (tmp_path / "docs" / "results" / "control" / "table1.md").read_text() == "# Control\n\ntext\n"
    assert readme.update(tmp_path) and (tmp_path / "README.md").read_text() == text  # idempotent
    (tmp_path / "results" / "table1.md").unlink()
    with pytest.raises(InputError, match=r"table1.md.*missing.*make table1"):
        readme.update(tmp_path)


def _git(root, *args):
    import subprocess
    return subprocess.run(["git", "-C", str(root), *args], check=True, capture_output=True, text=True).stdout.strip()


def test_provenance_check_follows_the_result_code_not_its_docstrings(tmp_path):
    from replication.experiments.tables import PROVENANCE

    root = tmp_path
    _git(root, "init", "-q")
    _git(root, "config", "user.email", "t@example.org")
    _git(root, "config", "user.name", "t")
    code = root / "replication" / "data" / "x.py"
    code.parent.mkdir(parents=True)
    code.write_text('"""Module."""\n\nWIDTH = 3.75  # m\n\n\ndef f():\n    """Doc."""\n    return WIDTH\n')
    (root / "README.md").write_text("<!-- generated from results/table1.md by `make readme` -->\nx\n"
                                    "<!-- end of results/table1.md -->\n")
    _git(root, "add", "-A")
    _git(root, "commit", "-qm", "a")
    made = _git(root, "rev-parse", "HEAD")
    snap = readme.snapshot_path(root, "results/table1.md")
    snap.parent.mkdir(parents=True)
    snap.write_text(f"# Table 1\n\n{PROVENANCE} `{made[:12]}` (clean checkout); Python 3.11.\n")
    assert readme.check_provenance(root) == []
    # docstrings and comments change: still the same code
    code.write_text('"""Module, better described."""\n\nWIDTH = 3.75  # metres\n"""The lane width."""\n\n\n'
                    'def f():\n    """More doc."""\n    return WIDTH\n')
    _git(root, "commit", "-qam", "b")
    assert readme.check_provenance(root) == []
    # the code changes: the table no longer shows what HEAD makes
    code.write_text(code.read_text().replace("3.75", "3.5"))
    _git(root, "commit", "-qam", "c")
    problems = readme.check_provenance(root)
    assert len(problems) == 1 and "replication/data/x.py" in problems[0] and "make readme" in problems[0]
    # runs from uncommitted code, and a table without the line, are named too
    snap.write_text(f"# Table 1\n\n{PROVENANCE} `{made[:12]}` (with uncommitted changes under replication/).\n")
    assert any("uncommitted" in p for p in readme.check_provenance(root))
    snap.write_text("# Table 1\n\nold\n")
    assert "no provenance line" in readme.check_provenance(root)[0]


def test_the_readme_run_tables_come_from_heads_result_code():
    problems = readme.check_provenance(config.ROOT)
    assert not problems, "\n".join(problems)
