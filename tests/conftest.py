"""Shared pytest set-up and the test tiers (markers registered in pyproject.toml).

``e2e`` marks a test that starts another process: it runs a command end to
end (the tmmoe CLI on files, make, SUMO, the notebooks) or races Python
processes; ``slow`` a test of 10 s or more on its own (it trains a model, or
builds the smoke outputs with make). Every other test is ``unit``: in-process,
on toy inputs. A unit test that starts Python, the tmmoe CLI, make or SUMO
fails and names the process, so the tiers keep their meaning. ``make test``
runs all of them; ``pytest -m unit`` (``make test-unit``) is the quick check.

``make test`` spreads the tests over the cores with pytest-xdist
(``--dist loadgroup``): each test module is one unit of work, so its module
fixtures are built once; modules that share a session fixture (the smoke
outputs of ``make figures``, the smoke ``make table1`` runs) form one unit;
the units holding a slow test are handed out first, so that no long test
starts last. Run without ``-n``, the same order holds.
"""

from __future__ import annotations

import multiprocessing.process
import os
import subprocess
from pathlib import Path

import pytest


os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
os.environ.setdefault("MPLBACKEND", "Agg")

# programs a unit test may not start (git, mount, uname and the like are fine)
E2E_PROGRAMS = ("python", "tmmoe", "make", "sumo", "netconvert", "duarouter", "jupyter", "ray")


# modules that share a session fixture run as one unit of work on one xdist worker
# (tests/test_tiers.py checks that every module calling one of these builders is listed)
SHARED_UNITS = {
    # figure_fixtures.smoke_outputs: `make figures PROFILE=smoke` on a SUMO surrogate
    "test_figures": "smoke-figures", "test_notebooks": "smoke-figures", "test_processing_pipeline": "smoke-figures",
    # smoke_runs.smoke_table1: clean `make table1 PROFILE=smoke` runs
    "test_reproducibility": "smoke-table1", "test_resume": "smoke-table1", "test_engine": "smoke-table1",
}  # in a shared unit the modules run in this order


def _module(item) -> str:
    return Path(str(item.fspath)).stem


@pytest.hookimpl(tryfirst=True)  # before xdist reads the xdist_group marks
def pytest_collection_modifyitems(items):
    units: dict[str, list] = {}
    for item in items:
        if item.get_closest_marker("e2e") is None and item.get_closest_marker("slow") is None:
            item.add_marker(pytest.mark.unit)
        unit = SHARED_UNITS.get(_module(item), _module(item))
        item.add_marker(pytest.mark.xdist_group(unit))
        units.setdefault(unit, []).append(item)
    # a shared unit's modules in the order of SHARED_UNITS (a stable sort keeps each module's order)
    order = list(SHARED_UNITS)
    for unit in units.values():
        unit.sort(key=lambda item: order.index(m) if (m := _module(item)) in order else 0)

    def weight(unit):
        marks = {m for item in units[unit] for m in ("slow", "e2e") if item.get_closest_marker(m)}
        # the shared units are the longest (each builds a smoke pipeline with make)
        return (0 if "slow" in marks else 1 if "e2e" in marks else 2, unit not in SHARED_UNITS.values())

    # units holding a slow test first, then those holding an end-to-end test, then the rest;
    # a unit's tests stay together
    items[:] = [item for unit in sorted(units, key=weight) for item in units[unit]]


def _program(args) -> str:
    first = args if isinstance(args, (str, os.PathLike)) else args[0]
    return Path(str(first).split()[0]).name


def _record_started(item) -> list[str]:
    """Patch process creation so that what ``item`` starts is recorded; return the record."""
    started: list[str] = []
    popen_init = subprocess.Popen.__init__
    process_start = multiprocessing.process.BaseProcess.start

    def init(self, args, *a, **k):
        if _program(args).startswith(E2E_PROGRAMS):
            started.append(_program(args))
        popen_init(self, args, *a, **k)

    def start(self):
        started.append("a multiprocessing worker")
        process_start(self)

    item._tier_restore = [(subprocess.Popen, "__init__", popen_init),
                          (multiprocessing.process.BaseProcess, "start", process_start)]
    subprocess.Popen.__init__ = init
    multiprocessing.process.BaseProcess.start = start
    return started


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    """Every process a ``unit`` test's set-up or body starts is recorded (its fixtures too)."""
    if item.get_closest_marker("unit") is not None:
        item._tier_started = _record_started(item)


@pytest.hookimpl(trylast=True)
def pytest_runtest_call(item):
    """Fail a ``unit`` test that started an end-to-end process (mark it ``e2e``)."""
    started = getattr(item, "_tier_started", None)
    if started:
        pytest.fail(f"a unit test started {', '.join(sorted(set(started)))}: mark it e2e "
                    "(tests/conftest.py, pyproject.toml)", pytrace=False)


@pytest.hookimpl(trylast=True)
def pytest_runtest_teardown(item):
    for owner, name, original in getattr(item, "_tier_restore", []):
        setattr(owner, name, original)


# --- the bad-input gallery's sources (tests/gallery.py, tests/test_bad_inputs_*.py) ---------------
@pytest.fixture(scope="module")
def valid(tmp_path_factory) -> Path:
    """A valid CitySim source directory (one recording of toy traffic and its lane markings)."""
    import gallery
    return gallery.write_valid_source(tmp_path_factory.mktemp("valid"))


@pytest.fixture
def source(valid, tmp_path) -> Path:
    """A fresh copy of the valid source directory, to be broken by a test."""
    import shutil
    d = tmp_path / "citysim"
    shutil.copytree(valid, d)
    return d
