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
