"""The longitudinal diagnosis (``tmmoe diagnose``): every experiment on a toy with a known answer."""

from __future__ import annotations

import argparse

import numpy as np
import pandas as pd
import pytest

from protocol_fixtures import make_data_dir
from replication.experiments import diagnosis


@pytest.mark.e2e
def test_every_experiment_runs_and_the_linear_toy_is_solved_by_the_linear_models(tmp_path, capsys):
    """The toy's future is v t + a t^2 / 2 from the last step: ridge and the residual network are near exact."""
    data = make_data_dir(tmp_path / "data", durations=(3,), n_vehicles=40, windows=5)
    args = argparse.Namespace(profile="smoke", duration=3, split="vehicle", fold=0, data_dir=str(data),
                              results_dir=str(tmp_path / "results"), only=None)
    assert diagnosis.command(args) == 0
    frame = pd.read_csv(tmp_path / "results" / "diagnosis.csv")
    assert list(frame.experiment) == list(diagnosis.EXPERIMENTS)
    ridge = frame.set_index("experiment").loc["ridge_last"]
    assert ridge.lon_rmse < 0.3 and ridge.lo <= ridge.lon_rmse <= ridge.hi
    assert (frame.n_fit[frame.experiment.str.contains("all")] > frame.n_fit[frame.experiment == "lstm_lon"].iloc[0]).all()
    assert set(frame.vs_ridge_last) <= {"better", "worse", "not resolved"}
    md = (tmp_path / "results" / "diagnosis.md").read_text()
    assert md.startswith("# Diagnosis: the longitudinal gap to ridge (profile `smoke`, D = 3 s, vehicle split, fold 0)")
    assert "Made from experiments run at commit" in md and "| Ridge, whole window |" in md
    assert "Inputs: the paper's processing" in md and "Not measured: TMMOE on all windows." in md
    assert np.isfinite(frame.wall_s).all()
    assert not list((tmp_path / "results" / "diagnosis" / "runs").glob("*.partial"))   # no training state left


@pytest.mark.unit
def test_the_report_names_the_inputs_of_its_profile():
    """The causal twin's report says its inputs are causal and names the command for the paper's."""
    from replication import profiles

    frame = pd.DataFrame(columns=["experiment"])
    paper = diagnosis.markdown(frame, profiles.get_profile("fast"), 6, "vehicle", 0, [])
    causal = diagnosis.markdown(frame, profiles.get_profile("fast-causal"), 6, "vehicle", 0, [])
    assert "Inputs: the paper's processing" in paper and "Inputs: causal" not in paper
    assert "Inputs: causal" in causal and "`make diagnosis PROFILE=fast`" in causal
    assert causal.startswith("# Diagnosis: the longitudinal gap to ridge (profile `fast-causal`")
