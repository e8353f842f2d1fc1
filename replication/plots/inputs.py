"""What the figures read: the processing outputs and the saved runs.

Figures never train and never go back to the trajectory files. The data
figures (Figs. 6 to 9) read what ``tmmoe data`` saved for them
(``DATA_DIR/road.json``, ``DATA_DIR/figure_vehicles.npz``, see
:mod:`replication.processing.figure_data`) and ``DATA_DIR/events.csv``. The
result figures (Figs. 10 to 16) read the files a ``tmmoe run`` saved beside its result JSON (``.history.json``,
``.predictions.npz``, ``.keras``) and the baseline result files.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from replication import io
from replication.datafiles import EVENT_COLUMNS  # the events.csv contract
from replication.errors import InputError
from replication.experiments import dataset
from replication.scheduling import plan, verify
from replication.processing import figure_data

FIGURE_DURATION = 6   # paper, Figs. 10 and 11: "with 6s as input"


# --- data --------------------------------------------------------------------


@dataclass
class DataView:
    """What ``tmmoe data`` saved for the data figures (:mod:`replication.processing.figure_data`).

    Attributes:
        markings: ``line_id, x, y`` (m), the hand-picked marking points.
        road: :class:`replication.processing.lane_reconstruction.Road`.
        events: ``events.csv`` (one row per selected vehicle).
        cloud: ``(x, y)`` arrays, a seeded sub-sample of all raw vehicle centres (m).
        raw: 30 Hz raw rows of the example vehicles (``recording, car_id, t, x, y, speed``).
        steps: their smoothed 10 Hz road-frame steps.
        lane_change_keys: ``[(recording, carId)]`` of the lane change of Figs. 7 and 9 (empty if none).
        trajectory_keys: ``(recording, carId)`` of the vehicles of Fig. 8.
    """

    markings: pd.DataFrame
    road: object
    events: pd.DataFrame
    cloud: tuple
    raw: pd.DataFrame
    steps: pd.DataFrame
    lane_change_keys: list
    trajectory_keys: list

    def _event_rows(self, keys) -> pd.DataFrame:
        index = self.events.set_index(["recording", "carId"])
        missing = [k for k in keys if k not in index.index]
        if missing:
            raise InputError(f"vehicle {missing[0][1]} of recording '{missing[0][0]}' is in "
                             f"{figure_data.VEHICLES_FILE} but not in events.csv", column="carId",
                             hint="the data files are from different runs: rerun `tmmoe data`")
        return index.loc[list(keys)].reset_index()

    def example_lane_change(self) -> pd.Series:
        """The ``events.csv`` row of the lane change of Figs. 7 and 9."""
        if not self.lane_change_keys:
            raise InputError("no lane change with an observed end in events.csv", column="lce_end_s",
                             hint="use more data (a longer surrogate or more recordings)")
        return self._event_rows(self.lane_change_keys).iloc[0]

    def example_vehicles(self) -> pd.DataFrame:
        """The ``events.csv`` rows of the vehicles of Fig. 8."""
        return self._event_rows(self.trajectory_keys)

    def _rows(self, frame: pd.DataFrame, keys: list[tuple[str, int]]) -> pd.DataFrame:
        wanted = pd.MultiIndex.from_tuples([(r, int(c)) for r, c in keys])
        rows = frame[pd.MultiIndex.from_frame(frame[["recording", "car_id"]]).isin(wanted)]
        if rows[["recording", "car_id"]].drop_duplicates().shape[0] != len(set(wanted)):
            raise InputError(f"vehicles {keys} are not all in {figure_data.VEHICLES_FILE}", column="carId",
                             hint="the figures draw the example vehicles `tmmoe data` saved")
        return rows.reset_index(drop=True)

    def raw_of(self, recording: str, car_id: int) -> pd.DataFrame:
        """30 Hz raw rows of one example vehicle."""
        return self._rows(self.raw, [(recording, car_id)])

    def steps_of(self, keys: list[tuple[str, int]]) -> pd.DataFrame:
        """Smoothed 10 Hz road-frame steps of the example vehicles ``keys`` (paper, Data Processing)."""
        return self._rows(self.steps, keys)


def load_data(data_dir: str | Path) -> DataView:
    """Read ``road.json``, ``figure_vehicles.npz`` and ``events.csv`` (InputError when one is missing)."""
    data_dir = Path(data_dir)
    road, markings = figure_data.read_road(data_dir)
    vehicles = figure_data.read_vehicles(data_dir)
    events_path = data_dir / "events.csv"
    if not events_path.is_file():
        raise InputError("events.csv not found", path=events_path, hint="run `make data` or `tmmoe data` first")
    events = pd.read_csv(events_path, dtype={"recording": str})
    missing = [c for c in EVENT_COLUMNS if c not in events.columns]
    if missing:
        raise InputError(f"missing column '{missing[0]}'", path=events_path, column=missing[0],
                         hint="regenerate it with `tmmoe data`")
    if events.empty:
        raise InputError("events.csv holds no vehicles", path=events_path,
                         hint="check the data report of `tmmoe data`")
    return DataView(markings, road, events, vehicles["cloud"], vehicles["raw"], vehicles["steps"],
                    vehicles["lane_change"], vehicles["trajectories"])


# --- runs ----------------------------------------------------------------------
def run_path(results_dir: str | Path, model: str, duration: int = FIGURE_DURATION,
             split: str = "random", fold: int = 0) -> Path:
    """Result JSON of one model run (the same names ``make table1`` writes)."""
    return plan.RunSpec("model", duration, split, fold, model=model).path(results_dir)


def baselines_path(results_dir: str | Path, duration: int, split: str, fold: int) -> Path:
    return plan.RunSpec("baselines", duration, split, fold).path(results_dir)


def run_files(result: Path) -> plan.RunFiles:
    """Every file of the run whose result file is ``result``."""
    return plan.RunFiles.of(result)


def _need(path: Path) -> Path:
    if not path.is_file():
        raise InputError("run output not found", path=path,
                         hint="run `make table1` (same PROFILE) first, or pass --results-dir")
    return path


def read_json(path: str | Path) -> dict:
    path = _need(Path(path))
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON ({exc.msg})", path=path, row=exc.lineno,
                         hint="delete it and rerun `make table1`") from None
    except UnicodeDecodeError:
        raise InputError("is not UTF-8 text, the file is damaged", path=path,
                         hint="delete it and rerun `make table1`") from None


def read_history(result: Path) -> dict[str, list]:
    """Per-epoch history of a run: ``{"epoch": [...], "loss": [...], "test_loss": [...], ...}``."""
    path = _need(run_files(result).history)
    verify.verify_run(_need(Path(result)), model=False)      # as the run wrote it, or named as damaged
    history = read_json(path)
    for key in ("epoch", "loss", "intent_loss", "lon_loss", "lat_loss"):
        if key not in history:
            raise InputError(f"history has no '{key}'", path=path, column=key,
                             hint="delete the run's files and rerun `make table1`")
    return history


PREDICTION_ARRAYS = ("sample_index", "intent_true", "intent_prob", "lon_true", "lon_pred",
                     "lat_true", "lat_pred")


def read_predictions(result: Path) -> dict[str, np.ndarray]:
    """Test-set predictions of a run (``X.predictions.npz``), all arrays."""
    path = _need(run_files(result).predictions)
    verify.verify_run(_need(Path(result)), model=False)
    out = io.load_npz(path, rebuild="`make table1` after deleting the run's files")
    missing = [k for k in PREDICTION_ARRAYS if k not in out]
    if missing:
        raise InputError(f"missing array '{missing[0]}'", path=path, column=missing[0],
                         hint="delete the run's files and rerun `make table1`")
    return out


def test_windows(result: Path, data_dir: str | Path, duration: int = FIGURE_DURATION
                 ) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """The raw test windows of a run, as the run saw them.

    Returns:
        ``(X_raw, X_std, predictions)``: ``X_raw`` (N, T, F) in physical units,
        ``X_std`` standardised with the run's saved statistics (the model input),
        and the run's predictions, in the same sample order.
    """
    pred = read_predictions(result)
    samples = dataset.load_samples(dataset.samples_path(data_dir, duration))
    idx = pred["sample_index"].astype(np.int64)
    if idx.size and (idx.max() >= len(samples) or idx.min() < 0):
        raise InputError(f"sample index {int(idx.max())} is beyond the {len(samples)} samples of "
                         f"{samples.path.name}", path=run_files(result).predictions, column="sample_index",
                         hint="the samples were regenerated after the run: rerun `make table1`")
    X = samples.X[idx]
    names = list(samples.feature_names)
    saved = list(pred.get("feature_names", names))
    if saved != names:
        keep = [names.index(n) for n in saved if n in names]
        if len(keep) != len(saved):
            raise InputError("the run's features are not those of the samples file", path=samples.path,
                             column="feature_names", hint="rerun `make table1` on these data")
        X = X[:, :, keep]
    X_std = X
    if "norm_x_mean" in pred:
        X_std = ((X - pred["norm_x_mean"]) / pred["norm_x_std"]).astype(np.float32)
    pred["feature_names"] = np.asarray(saved)
    return X, X_std, pred
