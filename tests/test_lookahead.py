"""What the look-ahead is worth (``tmmoe lookahead``): the pairing check on known arrays.

The command end to end, on the smoke profile and its causal twin, is in
``tests/test_processing_pipeline.py`` (it needs both smoke Table 1s).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from replication.errors import InputError
from replication.experiments import bootstrap, lookahead
from replication import profiles
from replication.scheduling import plan


def _cell(keys, truth, pred):
    return [bootstrap.Predictions(np.asarray(keys), np.asarray(truth, np.float32), np.asarray(pred, np.float32))]


@pytest.mark.unit
def test_two_runs_on_different_windows_are_refused_with_the_command_that_pairs_them(tmp_path):
    spec = plan.RunSpec("model", 3, "vehicle", 0, model="tmmoe")
    a = _cell(["r/1", "r/2"], [[1.0], [2.0]], [[1.0], [2.0]])
    lookahead._same_windows(a, _cell(["r/1", "r/2"], [[1.0], [2.0]], [[0.5], [2.5]]), spec, tmp_path)  # same windows
    with pytest.raises(InputError, match="not the paper run's") as err:
        lookahead._same_windows(a, _cell(["r/1", "r/3"], [[1.0], [2.0]], [[1.0], [2.0]]), spec, tmp_path)
    assert "make table1 PROFILE=<profile>-causal" in str(err.value)
    assert Path(tmp_path / "runs").name in str(err.value)


@pytest.mark.unit
def test_every_model_and_baseline_task_of_table1_is_a_row_and_the_majority_class_is_not():
    cells = lookahead._cells(profiles.get_profile("fast"))
    assert ("tmmoe", "model", "lon") in cells and ("lstm", "model", "intent") in cells
    assert ("idm", "baselines", "lon") in cells and ("idm", "baselines", "lat") not in cells
    assert ("logistic_regression", "baselines", "intent") in cells
    assert not any(m == "majority" for m, _, _ in cells)


@pytest.mark.unit
def test_a_causal_profile_is_refused_as_the_paper_side():
    import argparse

    args = argparse.Namespace(profile="fast-causal", results_dir=None, causal_results_dir=None, out_dir=None)
    with pytest.raises(InputError, match="already has causal inputs"):
        lookahead.command(args)
