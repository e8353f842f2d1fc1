"""The test tiers keep their meaning: a unit test may not start another Python, make or SUMO."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest_plugins = ["pytester"]

CONFTEST = Path(__file__).with_name("conftest.py")


@pytest.mark.e2e
def test_a_unit_test_that_starts_python_fails_and_an_e2e_one_passes(pytester):
    pytester.makeconftest(CONFTEST.read_text())
    pytester.makeini("[pytest]\nmarkers =\n    unit: u\n    e2e: e\n    slow: s\n")
    pytester.makepyfile(test_toy="""
        import subprocess, sys
        import pytest

        def test_starts_python():
            subprocess.run([sys.executable, "-c", "pass"], check=True)

        @pytest.mark.e2e
        def test_starts_python_as_e2e():
            subprocess.run([sys.executable, "-c", "pass"], check=True)

        def test_runs_git():
            subprocess.run(["git", "--version"], check=True, capture_output=True)
    """)
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    result.assert_outcomes(passed=2, failed=1)
    result.stdout.fnmatch_lines(["*FAILED test_toy.py::test_starts_python - Failed: a unit test started python*"])


def test_every_module_that_builds_a_shared_smoke_fixture_runs_in_its_unit():
    """A module calling a session-wide builder must share its xdist unit, or a second worker
    builds the same smoke pipeline again."""
    import conftest

    builders = {"smoke_outputs(": "smoke-figures", "smoke_table1(": "smoke-table1"}
    for path in sorted(set(CONFTEST.parent.glob("test_*.py")) - {Path(__file__)}):
        text = path.read_text()
        for call, unit in builders.items():
            if call in text and f"def {call}" not in text:
                assert conftest.SHARED_UNITS.get(path.stem) == unit, (path.name, call)


@pytest.mark.e2e
def test_units_of_work_run_slow_first_and_stay_whole(pytester):
    """Collection order: the shared units holding a slow test, other slow units, then the rest;
    a shared unit's modules in the order of conftest.SHARED_UNITS (the fixture's builder first)."""
    pytester.makeconftest(CONFTEST.read_text())
    pytester.makeini("[pytest]\nmarkers =\n    unit: u\n    e2e: e\n    slow: s\n    xdist_group: g\n")
    pytester.makepyfile(
        test_a="def test_a1(): pass\ndef test_a2(): pass\n",
        test_b="import pytest\n@pytest.mark.slow\ndef test_b1(): pass\ndef test_b2(): pass\n",
        test_engine="def test_e(): pass\n",
        test_reproducibility="import pytest\n@pytest.mark.slow\ndef test_r(): pass\n",
    )
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-p", "no:xdist", "--collect-only", "-q")
    ids = [line for line in result.stdout.lines if "::" in line]
    assert ids == ["test_reproducibility.py::test_r", "test_engine.py::test_e", "test_b.py::test_b1",
                   "test_b.py::test_b2", "test_a.py::test_a1", "test_a.py::test_a2"], result.stdout.lines
