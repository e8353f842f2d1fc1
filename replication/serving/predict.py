"""``tmmoe predict``: a trained run's predictions for new windows, in metres.

    tmmoe predict --run results/runs/tmmoe_6s_random_f0.json --samples data/samples_6s.npz --out p.csv
    tmmoe predict --run results/runs/tmmoe_6s_random_f0.keras --source DIR --out p.parquet

``--run`` is a run's result file (``X.json``) or its model (``X.keras``). The
windows come from a samples file of the run's input length
(``samples_{D}s.npz``, as ``tmmoe data`` writes it) or from a directory of
CitySim trajectory CSVs with ``lane_markings.csv``, which go through the
processing chain of ``tmmoe data`` first (same lane reconstruction,
smoothing, features, vehicle selection and windows; only the run's D).

The output has one row per window, in the order of the samples:

* ``recording``, ``carId``, ``t_end`` (s): the window's vehicle and last step;
* ``p_LK``, ``p_LCL``, ``p_LCR``: intention probabilities; ``intention``: the
  most probable class;
* ``lon_0.1`` ... ``lon_3.0`` and ``lat_0.1`` ... ``lat_3.0``: predicted
  longitudinal and lateral displacements (m) from the window's last position,
  0.1 ... 3.0 s ahead (the targets of ``samples_{D}s.npz``).

It is written atomically as CSV (``.csv``) or Parquet (``.parquet``, needs
``pyarrow`` or ``fastparquet``: ``pip install 'tmmoe-replication[parquet]'``).

In Python:

    import replication
    run = replication.load_run("results/runs/tmmoe_6s_random_f0.json")
    frame = run.predict_samples("data/samples_6s.npz")    # the rows above, as a DataFrame
    out = run.predict(X)      # raw windows (N, T, F) -> {"intent": (N, 3), "lon": (N, 30) m, "lat": (N, 30) m}
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import importlib.util
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from replication import config, datafiles, io
from replication.errors import InputError

PROBABILITY_COLUMNS: tuple[str, ...] = tuple(f"p_{c}" for c in config.INTENT_CLASSES)
HORIZON_LABELS: tuple[str, ...] = tuple(f"{k / config.STEP_HZ:.1f}" for k in range(1, config.HORIZON_STEPS + 1))
LON_COLUMNS: tuple[str, ...] = tuple(f"lon_{h}" for h in HORIZON_LABELS)
LAT_COLUMNS: tuple[str, ...] = tuple(f"lat_{h}" for h in HORIZON_LABELS)
COLUMNS: tuple[str, ...] = ("recording", "carId", "t_end", *PROBABILITY_COLUMNS, "intention",
                            *LON_COLUMNS, *LAT_COLUMNS)
FORMATS = {".csv": "CSV", ".parquet": "Parquet"}
PARQUET_ENGINES = ("pyarrow", "fastparquet")


@dataclasses.dataclass
class Run:
    """A trained model ready for prediction in physical units.

    Attributes:
        model: the loaded ``ScaledPredictor`` (raw windows in, metres out).
        path: the ``.keras`` file.
        result: the run's result dict, if it was loaded from ``X.json`` (else ``None``).
    """

    model: object
    path: Path
    result: dict | None = None

    @property
    def inputs(self) -> str:
        """The input processing the run was trained on (its profile's ``inputs``; ``"paper"`` for a bare
        ``.keras`` file, which does not record it)."""
        return ((self.result or {}).get("profile") or {}).get("inputs", "paper")

    @property
    def timesteps(self) -> int:
        """Input length T (10 Hz steps)."""
        return int(self.model.inputs[0].shape[1])

    @property
    def duration(self) -> int:
        """Input length D in seconds."""
        return int(round(self.timesteps / config.STEP_HZ))

    @property
    def feature_names(self) -> list[str]:
        """The F input features, in the model's order."""
        return list(self.model.feature_names)

    def predict(self, X, batch_size: int = 256) -> dict[str, np.ndarray]:
        """Raw windows ``(N, T, F)`` (units of the samples file) -> outputs in metres.

        Returns:
            ``{"intent": (N, 3) probabilities, "lon": (N, 30) m, "lat": (N, 30) m}``.
        """
        X = np.asarray(X, dtype=np.float32)
        expected = (self.timesteps, len(self.feature_names))
        if X.ndim != 3 or X.shape[1:] != expected:
            raise InputError(f"windows of shape {X.shape}, the model takes (N, {expected[0]}, {expected[1]})",
                             column="X", hint=f"pass windows of {self.duration} s in the order of feature_names")
        if not np.isfinite(X).all():
            bad = int(np.flatnonzero(~np.isfinite(X).reshape(len(X), -1).all(axis=1))[0])
            raise InputError(f"window {bad} holds NaN or infinite values", column="X")
        if len(X) == 0:
            return {"intent": np.zeros((0, len(config.INTENT_CLASSES)), np.float32),
                    "lon": np.zeros((0, config.HORIZON_STEPS), np.float32),
                    "lat": np.zeros((0, config.HORIZON_STEPS), np.float32)}
        out = self.model.predict(X, batch_size=batch_size, verbose=0)
        return {k: np.asarray(out[k], np.float32) for k in ("intent", "lon", "lat")}

    def predict_samples(self, path: str | Path) -> pd.DataFrame:
        """One row per window of a samples file (``samples_{D}s.npz``); columns :data:`COLUMNS`."""

        samples = datafiles.load_samples(path)
        return self._frame(samples, self._windows(samples))

    def predict_source(self, source: str | Path) -> pd.DataFrame:
        """One row per window of a directory of CitySim CSVs with ``lane_markings.csv``.

        The trajectories go through ``tmmoe data`` (default settings, the
        run's D only) in a temporary directory; its data report goes to stderr.
        """
        from replication.processing import pipeline

        with tempfile.TemporaryDirectory(prefix="tmmoe-predict-") as tmp:
            with contextlib.redirect_stdout(sys.stderr):
                print(pipeline.process(source, tmp, durations=[self.duration]))
            samples = datafiles.load_samples(datafiles.samples_path(tmp, self.duration, self.inputs))
            return self._frame(samples, self._windows(samples, source=Path(source)))

    def _windows(self, samples, source: Path | None = None) -> np.ndarray:
        where = samples.path if source is None else source
        if samples.X.shape[1] != self.timesteps:
            raise InputError(f"windows of {samples.X.shape[1]} steps; the model {self.path.name} takes "
                             f"{self.timesteps} ({self.duration} s)", path=where, column="X",
                             hint=f"pass samples_{self.duration}s.npz")
        names = [str(n) for n in samples.feature_names]
        missing = [n for n in self.feature_names if n not in names]
        if missing:
            raise InputError(f"features {missing} of the model are not in the samples", path=where,
                             column="feature_names", hint="regenerate the samples with this version's `tmmoe data`")
        return samples.X[:, :, [names.index(n) for n in self.feature_names]]

    def _frame(self, samples, X) -> pd.DataFrame:
        out = self.predict(X)
        frame = pd.DataFrame({"recording": samples.recording.astype(str), "carId": samples.car_id,
                              "t_end": samples.t_end})
        probs = pd.DataFrame(out["intent"], columns=list(PROBABILITY_COLUMNS))
        intention = pd.Series(np.asarray(config.INTENT_CLASSES)[out["intent"].argmax(axis=1)]
                              if len(out["intent"]) else [], name="intention", dtype=object)
        lon = pd.DataFrame(out["lon"], columns=list(LON_COLUMNS))
        lat = pd.DataFrame(out["lat"], columns=list(LAT_COLUMNS))
        return pd.concat([frame, probs, intention, lon, lat], axis=1)[list(COLUMNS)]


def _model_path(path: Path) -> tuple[Path, dict | None]:
    if not path.exists():
        raise InputError("run not found", path=path, column="--run",
                         hint="pass a result file results/.../runs/X.json or its model X.keras")
    if path.suffix == ".keras":
        return path, None
    if path.suffix != ".json":
        raise InputError(f"'{path.suffix}' is neither a run's result (.json) nor a model (.keras)", path=path,
                         column="--run")
    try:
        result = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"not a readable result file ({exc})", path=path, column="--run") from None
    kind = result.get("run", {}).get("kind") if isinstance(result, dict) else None
    if kind != "model":
        raise InputError(f"not the result of a model run (kind {kind!r}); baselines save no model", path=path,
                         column="run.kind", hint="pass a tmmoe_* or lstm_* run")
    from replication.scheduling import verify
    # the companions as the run wrote them; the model archive (missing, cut short) is checked by io.load_keras
    verify.verify_run(path, result, model=False)
    return path.with_suffix(".keras"), result


def load_run(path: str | Path) -> Run:
    """Load a run (``X.json`` or ``X.keras``) for prediction in physical units.

    Raises:
        InputError: the file is missing, not a model run, or a model saved
            without its scaling (written before the models carried it).
    """
    model_path, result = _model_path(Path(path))
    from replication.models.scaling import ScaledPredictor

    # one loader for every saved model: a damaged or truncated archive is named as such
    model = io.load_keras(model_path, rebuild="the run again (`make table1`, same PROFILE, after deleting "
                          "the run's files)")
    if not isinstance(model, ScaledPredictor) or model.feature_names is None:
        raise InputError(f"the model ({type(model).__name__}) takes standardised windows: it was saved "
                         "before the models carried their scaling", path=model_path, column="model",
                         hint="rerun the run with this version (`make table1`)")
    return Run(model=model, path=model_path, result=result)


def check_output(out: str | Path) -> Path:
    """``out`` if it can be written (a known suffix, a Parquet engine for ``.parquet``), else InputError."""
    out = Path(out)
    if out.suffix not in FORMATS:
        raise InputError(f"unknown output format '{out.suffix}'", path=out, column="--out",
                         hint="end the file name with .csv or .parquet")
    if out.suffix == ".parquet" and not any(importlib.util.find_spec(m) for m in PARQUET_ENGINES):
        raise InputError("writing Parquet needs pyarrow or fastparquet, neither is installed", path=out,
                         column="--out", hint="pip install 'tmmoe-replication[parquet]', or write .csv")
    return out


def write_frame(frame: pd.DataFrame, out: str | Path) -> Path:
    """Write ``frame`` atomically as CSV or Parquet (by ``out``'s suffix)."""
    out = check_output(out)
    if out.suffix == ".csv":
        return io.write_csv(out, frame)
    with io.atomic_path(out) as tmp:
        frame.to_parquet(tmp, index=False)
    return out


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--run", required=True, type=Path, help="a run's result file (X.json) or model (X.keras)")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--samples", type=Path, help="samples file of the run's D (samples_{D}s.npz)")
    source.add_argument("--source", type=Path,
                        help="directory of CitySim trajectory CSVs with lane_markings.csv (processed as `tmmoe data`)")
    parser.add_argument("--out", required=True, type=Path, help="predictions to write (.csv or .parquet)")


def command(args: argparse.Namespace) -> int:
    out = check_output(args.out)  # before any work
    run = load_run(args.run)
    frame = run.predict_samples(args.samples) if args.samples is not None else run.predict_source(args.source)
    write_frame(frame, out)
    counts = frame["intention"].value_counts()
    summary = ", ".join(f"{c} {int(counts.get(c, 0))}" for c in config.INTENT_CLASSES)
    print(f"predict: {len(frame)} windows ({summary}) from {run.path.name} -> {out} ({FORMATS[out.suffix]})")
    return 0
