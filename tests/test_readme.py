"""The README's generated sections equal the files they are generated from."""

from __future__ import annotations

import re

import pytest

from git_fixtures import git, table1_repo
from replication import config
from replication.tools import readme
from replication.errors import InputError


def test_every_generated_block_equals_its_snapshot():
    found = [b for doc in readme.DOCUMENTS for b in readme.blocks((config.ROOT / doc).read_text())]
    assert {s for s, _ in found} >= {"data/data_report.md"}
    for source, body in found:
        snap = readme.snapshot_path(config.ROOT, source)
        assert snap.is_file(), f"{snap} is missing: run `make readme`"
        assert body == readme.render(snap.read_text()), f"README block of {source} is stale: run `make readme`"


def test_the_readmes_fresh_clone_time_is_the_one_measured():
    """The two commands' paragraph quotes what `make fresh-clone` measured for `make table1`."""
    record = (config.ROOT / "docs" / "results" / "fresh_clone_table1.md").read_text()
    measured = re.search(r"\| `make table1` \| [\d,]+ s \(([\d.]+) min\) \| succeeded", record)
    quoted = re.search(r"\(([\d.]+) minutes from a fresh clone", " ".join((config.ROOT / "README.md").read_text().split()))
    assert measured and quoted, "the README or docs/results/fresh_clone_table1.md no longer says how long make table1 took"
    assert quoted.group(1) == measured.group(1), "README.md: quote the time of docs/results/fresh_clone_table1.md"


def test_the_readmes_prose_numbers_are_the_code_s():
    """The README's prose numbers outside its generated blocks: each tied to the setting it quotes (the fresh-clone
    time has its own test above; the findings are generated from the record)."""
    from replication import profiles

    text = " ".join(re.sub(r"<!-- generated from .*?<!-- end of [^>]*-->", "", (config.ROOT / "README.md").read_text(),
                           flags=re.S).split())
    fast = profiles.FAST
    fit = fast.max_samples * (fast.folds - 1) // fast.folds
    assert f"simulates {fast.sim_minutes} minutes of the real Freeway B road" in text
    assert text.count(f"{fit:,} training windows") >= 2 and len(profiles.CLAIMS.fold_ids) == 3
    assert "three models per cell" in text and "(three folds" in text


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


def test_update_only_refreshes_the_named_blocks_and_keeps_the_other_snapshots(tmp_path):
    test_update_copies_the_results_and_rewrites_only_the_blocks(tmp_path)   # leaves both snapshots, table1.md gone
    before = (tmp_path / "README.md").read_text()
    (tmp_path / "results" / "control" / "table1.md").write_text("# Control\n\nnew text\n")
    assert readme.update(tmp_path, only=["results/control/table1.md"]) == ["results/control/table1.md"]
    text = (tmp_path / "README.md").read_text()
    assert "new text" in text and text.replace("new text", "text") == before
    with pytest.raises(InputError, match="no generated block is made from results/nothing.md"):
        readme.update(tmp_path, only=["results/nothing.md"])
    (tmp_path / "docs" / "results" / "table1.md").unlink()
    with pytest.raises(InputError, match="snapshot of a generated block is missing"):
        readme.update(tmp_path, only=["results/control/table1.md"])


def test_provenance_check_follows_the_result_code_not_its_docstrings(tmp_path):
    from replication.experiments.provenance import PROVENANCE

    root = tmp_path
    made = table1_repo(root, {"replication/data/x.py": '"""Module."""\n\nWIDTH = 3.75  # m\n\n\ndef f():\n'
                                                       '    """Doc."""\n    return WIDTH\n'})
    code = root / "replication" / "data" / "x.py"
    snap = readme.snapshot_path(root, "results/table1.md")
    snap.parent.mkdir(parents=True)
    snap.write_text(f"# Table 1\n\n{PROVENANCE} model runs of commit `{made[:12]}` (clean checkout); Python 3.11.\n")
    assert readme.check_provenance(root) == []
    # docstrings and comments change: still the same code
    code.write_text('"""Module, better described."""\n\nWIDTH = 3.75  # metres\n"""The lane width."""\n\n\n'
                    'def f():\n    """More doc."""\n    return WIDTH\n')
    git(root, "commit", "-qam", "b")
    assert readme.check_provenance(root) == []
    # the code changes: the table no longer shows what HEAD makes
    code.write_text(code.read_text().replace("3.75", "3.5"))
    git(root, "commit", "-qam", "c")
    problems = readme.check_provenance(root)
    assert len(problems) == 1 and "replication/data/x.py" in problems[0]
    assert "regenerate it (`make table1 PROFILE=fast`) and run `make readme`" in problems[0]
    # runs from uncommitted code, and a table without the line, are named too
    snap.write_text(f"# Table 1\n\n{PROVENANCE} model runs of commit `{made[:12]}` (with uncommitted changes "
                    "under replication/).\n")
    assert any("uncommitted" in p for p in readme.check_provenance(root))
    snap.write_text("# Table 1\n\nold\n")
    assert "no provenance line" in readme.check_provenance(root)[0]
    snap.write_text(f"# Table 1\n\n{PROVENANCE} nothing.\n")
    assert "names no commit" in readme.check_provenance(root)[0]


@pytest.mark.parametrize("source, command", [
    ("results/table1.md", "make table1 PROFILE=fast"), ("results/fast-causal/horizons.md", "make table1 PROFILE=fast-causal"),
    ("results/fast-causal/diagnosis.md", "make diagnosis PROFILE=fast-causal"),
    ("results/table2.md", "make table2 PROFILE=fast"), ("results/diagnosis.md", "make diagnosis"),
    ("results/record/table1.md", "make table1"), ("results/record/table2.md", "make table2"),
    ("results/claims/claims.md", "make claims-table"), ("results/control/convergence.md", "make control"),
    ("results/extension-lon-causal/goal.md", "make extension-goal"), ("results/extension/table1.md", "make extension"),
    ("data/data_report.md", "make data"), ("results/fresh_clone_test.md", "make fresh-clone FRESH_TARGET=test"),
])
def test_a_stale_or_missing_page_names_the_make_command_that_writes_it_again(source, command):
    assert readme.regenerate_command(source) == command


def test_each_producer_of_a_table_is_checked_against_the_code_it_runs(tmp_path):
    """A change of the baselines' code leaves model runs valid, not baselines runs; the table code
    invalidates only the rendering; the older one-kind line ("runs of commit") covers everything."""
    from replication.experiments.provenance import PROVENANCE

    root = tmp_path
    a = table1_repo(root, {f"replication/experiments/{name}": "X = 1\n"
                           for name in ("baselines.py", "tables.py", "run.py")})[:12]
    exp = root / "replication" / "experiments"
    snap = readme.snapshot_path(root, "results/table1.md")
    snap.parent.mkdir(parents=True)

    def problems(line):
        snap.write_text(f"# Table 1\n\n{PROVENANCE} {line}; Python 3.11.\n")
        return readme.check_provenance(root)

    both = f"model runs of commit `{a}` (clean checkout); baselines runs of commit `{a}` (clean checkout)"
    assert problems(both + f"; rendered at commit `{a}` (clean checkout)") == []
    (exp / "baselines.py").write_text("X = 2\n")
    git(root, "commit", "-qam", "b")
    got = problems(both)
    assert len(got) == 1 and "baselines runs" in got[0] and "baselines.py" in got[0]
    (exp / "tables.py").write_text("X = 2\n")
    git(root, "commit", "-qam", "c")
    b = git(root, "rev-parse", "HEAD")[:12]
    got = problems(f"model runs of commit `{a}` (clean checkout); baselines runs of commit `{b}` (clean checkout); "
                   f"rendered at commit `{a}` (clean checkout)")
    assert len(got) == 1 and "renders" in got[0] and "tables.py" in got[0]
    assert len(problems(f"runs of commit `{a}` (clean checkout)")) == 1     # all the result code
    (exp / "run.py").write_text("X = 2\n")
    git(root, "commit", "-qam", "d")
    got = problems(f"model runs of commit `{a}` (clean checkout)")
    assert len(got) == 1 and "model runs" in got[0] and "run.py" in got[0]


@pytest.mark.parametrize("kind", sorted(readme.RUN_KIND_ENTRY))
def test_what_a_kind_of_run_is_said_not_to_run_it_does_not_import(kind):
    imported = readme.imported_modules(config.ROOT, readme.RUN_KIND_ENTRY[kind])
    assert readme.RUN_KIND_ENTRY[kind] in imported and len(imported) > 10
    wrong = sorted(m for m in imported for x in readme.RUN_KIND_EXCLUDES[kind] if m == x or m.startswith(x + "/"))
    assert not wrong, f"{kind} import {wrong}: take them out of readme.RUN_KIND_EXCLUDES and the Makefile's deps"


@pytest.mark.parametrize("renderer", sorted({"replication/experiments/tables.py", "replication/experiments/control.py",
                                              "replication/experiments/lookahead.py"}
                                             | {m for r in readme.OWN_RENDERER.values() for m in readme.renderer_modules(r)
                                                if m.endswith(".py") and "/experiments/" in m}))
def test_no_renderer_imports_what_the_rendering_is_said_not_to_run(renderer):
    imported = readme.imported_modules(config.ROOT, renderer)
    wrong = sorted(m for m in imported for x in readme.RUN_KIND_EXCLUDES["rendered at"] if m == x)
    # the diagnosis's experiments (its own trainings) do not run the baselines' fits either
    wrong += sorted(m for m in readme.imported_modules(config.ROOT, "replication/experiments/diagnosis.py")
                    for x in readme.RUN_KIND_EXCLUDES["experiments run at"] if m == x)
    assert not wrong, f"{renderer} imports {wrong}: take them out of RUN_KIND_EXCLUDES['rendered at']"


@pytest.mark.parametrize("kind", sorted(readme.RUN_KIND_ENTRY))
def test_a_module_that_renders_one_table_is_imported_by_no_run_and_no_other_table(kind):
    imported = readme.imported_modules(config.ROOT, readme.RUN_KIND_ENTRY[kind])
    assert not {m for r in readme.OWN_RENDERER.values() for m in readme.renderer_modules(r)} & imported


def test_the_readme_run_tables_come_from_heads_result_code():
    problems = readme.check_provenance(config.ROOT)
    assert not problems, "\n".join(problems)
