"""Whether two commits make the same results: the file comparison and the records the provenance check reads."""

from __future__ import annotations

import json

import numpy as np
import pytest

from git_fixtures import git, table1_repo
from replication.errors import InputError
from replication.tools import equivalence, readme


def _outputs(root, value=1.0, wall=12.5, provenance="`aaaaaaa`"):
    """A small output tree as the pipeline writes one: arrays, a run result, tables, a surrogate file."""
    from replication.experiments.provenance import PROVENANCE

    (root / "data" / "surrogate").mkdir(parents=True)
    (root / "smoke" / "runs").mkdir(parents=True)
    np.savez(root / "data" / "samples_6s.npz", x=np.array([[value, 2.0]]), y=np.array([1, 2]))
    (root / "data" / "surrogate" / "freewayb_surrogate.csv").write_text("frameNum,carId\n0,1\n")
    (root / "data" / ".done").write_text(str(wall))
    result = {"data": {"file": "samples_6s.npz", "dir": str(root / "data")}, "metrics": {"rmse": value},
              "environment": {"commit": provenance, "python": "3.11"}, "training": {"wall_s": wall}}
    (root / "smoke" / "runs" / "lstm_6s_random_f0.json").write_text(json.dumps(result))
    (root / "smoke" / "runs" / "lstm_6s_random_f0.timing.json").write_text(json.dumps({"wall_s": wall}))
    (root / "smoke" / "table1.md").write_text(f"# Table 1\n\n{PROVENANCE} model runs of commit {provenance}.\n"
                                              f"| a | {value} |\n")
    (root / "smoke" / "table2.timings.csv").write_text(f"run,wall_s\nx,{wall}\n")
    (root / "smoke" / "diagnosis.csv").write_text(f"experiment,lon_rmse,wall_s\nridge,{value},{wall}\n")
    (root / "smoke" / "diagnosis.md").write_text(f"# Diagnosis\n\n| Experiment | RMSE | wall (s) |\n|---|---|---|\n"
                                                 f"| ridge | {value} | {wall} |\n\n### Wall time\n\nread {wall} s\n\n"
                                                 "## After\n\nthe end\n")
    (root / "data" / ".cache").mkdir()
    (root / "data" / ".cache" / f"rec-{int(wall)}.npz").write_bytes(b"x")
    (root / "smoke" / ".runs-smoke.mk").write_text(f"# {root}\n")


def test_two_trees_with_the_same_results_compare_equal_whatever_they_say_of_when_and_where(tmp_path):
    a, b = tmp_path / "old" / "out", tmp_path / "new" / "out"
    _outputs(a)
    _outputs(b, wall=99.0, provenance="`bbbbbbb`")        # other wall times, commits and folders
    compared, diffs = equivalence.compare_trees(a, b)
    assert diffs == [] and compared == 6     # npz, the surrogate's csv, run json, table, diagnosis csv and md


def test_a_changed_result_a_changed_byte_and_a_missing_file_are_each_named(tmp_path):
    a, b = tmp_path / "old" / "out", tmp_path / "new" / "out"
    _outputs(a)
    _outputs(b, value=1.0000001)
    _, diffs = equivalence.compare_trees(a, b)
    named = " | ".join(diffs)
    assert "samples_6s.npz: array 'x' differs" in named
    assert "lstm_6s_random_f0.json: its fields differ (metrics)" in named
    assert "table1.md: line 4: " in named and "diagnosis.csv: row 2, column " in named
    assert "diagnosis.md: line 5: " in named
    (b / "data" / "surrogate" / "freewayb_surrogate.csv").write_text("frameNum,carId\n0,2\n")
    (a / "data" / "figure.bin").write_bytes(b"\x00\x01")
    (b / "data" / "figure.bin").write_bytes(b"\x00\x02\x03")
    (b / "smoke" / "table1.md").unlink()
    _, diffs = equivalence.compare_trees(a, b)
    assert "data/surrogate/freewayb_surrogate.csv: row 2, column 'carId': '2' against '1'" in diffs, diffs
    assert f"smoke/table1.md: only in {a}" in diffs
    assert "data/figure.bin: 3 bytes differ from 2" in diffs


def test_a_record_links_two_commits_for_the_provenance_check_and_a_later_change_breaks_the_link(tmp_path):
    from replication.experiments.provenance import PROVENANCE

    root = tmp_path
    made = table1_repo(root, {"replication/experiments/lock.py": "def run(x):\n    return x + 1\n"})
    old = root / "replication" / "experiments" / "lock.py"
    snap = readme.snapshot_path(root, "results/table1.md")
    snap.parent.mkdir(parents=True)
    snap.write_text(f"# Table 1\n\n{PROVENANCE} model runs of commit `{made[:12]}` (clean checkout).\n")
    assert readme.check_provenance(root) == []
    # the module moves: the code of the runs' commit is no longer HEAD's ...
    new = root / "replication" / "scheduling" / "lock.py"
    new.parent.mkdir(parents=True)
    git(root, "mv", str(old), str(new))
    git(root, "commit", "-qm", "b")
    moved = git(root, "rev-parse", "HEAD")
    problems = readme.check_provenance(root)
    assert len(problems) == 1 and "lock.py" in problems[0]
    # ... until a record says the two commits make the same results (a docs-only commit after it)
    record = root / equivalence.RECORD_DIR / f"{made[:12]}-{moved[:12]}.md"
    record.parent.mkdir(parents=True)
    record.write_text(equivalence.render_record(made, moved, 412, (300.0, 310.0), "2026-12-18"))
    git(root, "add", "-A")
    git(root, "commit", "-qm", "c")
    assert equivalence.records(root) == [(made, moved)]
    assert readme.check_provenance(root) == []
    # a record of other commits links nothing
    record.write_text(equivalence.render_record(moved, moved, 1, (1.0, 1.0), "2026-12-18"))
    assert len(readme.check_provenance(root)) == 1
    record.write_text(equivalence.render_record(made, moved, 412, (300.0, 310.0), "2026-12-18"))
    # a real change after the record: the table is stale again
    new.write_text("def run(x):\n    return x + 2\n")
    git(root, "commit", "-qam", "d")
    problems = readme.check_provenance(root)
    assert len(problems) == 1 and "lock.py" in problems[0]


def test_a_commit_that_is_not_there_is_refused_with_the_flag_and_an_example(tmp_path):
    with pytest.raises(InputError, match=r"--old/--new.*names no commit.*nosuchref.*--old ecf800f"):
        equivalence._full(tmp_path if (tmp_path / ".git").exists() else readme.config.ROOT, "nosuchref")


@pytest.mark.e2e
def test_every_profile_is_written_beside_the_pipeline_so_a_change_to_fast_alone_shows(tmp_path):
    from replication import config, profiles

    a, b = tmp_path / "a", tmp_path / "b"
    for d in (a, b):
        d.mkdir()
        equivalence.write_profiles(config.ROOT, d)
    got = json.loads((a / "profiles.json").read_text())
    # the package's own profiles (another test of this process may have registered one more)
    assert {"smoke", "fast", "control", "paper", "fast-causal"} <= set(got) <= set(profiles.PROFILES)
    assert got["fast"]["epochs"] == profiles.FAST.epochs
    assert equivalence.compare_trees(a, b) == (1, [])
    got["fast"]["epochs"] += 1
    (b / "profiles.json").write_text(json.dumps(got))
    assert equivalence.compare_trees(a, b)[1] == ["profiles.json: its fields differ (fast)"]
    # a profile only the new commit has changes no result of the old one; one it dropped does
    got["fast"]["epochs"] -= 1
    added = {**got, "claims-new": dict(got["fast"], name="claims-new")}
    (b / "profiles.json").write_text(json.dumps(added))
    assert equivalence.compare_trees(a, b) == (1, [])
    assert equivalence.added_profiles(a / "profiles.json", b / "profiles.json") == ["claims-new"]
    dropped = {n: v for n, v in got.items() if n != "control"}
    (b / "profiles.json").write_text(json.dumps(dropped))
    assert equivalence.compare_trees(a, b)[1] == ["profiles.json: its fields differ (control)"]
    text = equivalence.render_record("a" * 40, "b" * 40, 115, (1.0, 2.0), "2026-12-19", ["claims-new"])
    assert "Profiles added at `bbbbbbbbbbbb`, which no result of `aaaaaaaaaaaa` came from: `claims-new`" in text
    assert equivalence.RECORD.search(text)
