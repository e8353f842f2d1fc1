"""The files of ``tmmoe data``: ``events.csv`` and ``samples_{D}s.npz``.

One module owns their contract (columns, arrays, shapes, loading and
validation); processing writes them, experiments and figures read them
through here.

``events.csv``: one row per selected vehicle, :data:`EVENT_COLUMNS`
(``intention`` LK/LCL/LCR, ``lcd_start_s``/``lce_start_s``/``lce_end_s`` in
s, empty for lane keepers).

``samples_{D}s.npz`` (``allow_pickle=False``), ``N`` windows of ``T = 10 D``
steps and ``F`` features:

* ``X`` (N, T, F) float32, features in physical units;
* ``y_intent`` (N,) int64 0 LK / 1 LCL / 2 LCR (``config.INTENT_CLASSES``);
* ``y_lon``, ``y_lat`` (N, 30) float32, displacement from the window's last
  step over the next 3 s, in metres;
* ``recording`` (N,) str, ``car_id`` (N,) int64, ``t_end`` (N,) float64 s;
* ``feature_names``, ``feature_groups`` (F,) str.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd

from replication import config, io
from replication.errors import InputError

EVENT_COLUMNS = ("recording", "carId", "direction", "intention", "from_lane", "to_lane",
                 "lcd_start_s", "lce_start_s", "lce_end_s")
EVENTS_FILE = "events.csv"


ARRAYS = ("X", "y_intent", "y_lon", "y_lat", "recording", "car_id", "t_end",
          "feature_names", "feature_groups")


def vehicle_keys(recording: np.ndarray, car_id: np.ndarray) -> np.ndarray:
    """One string key ``"recording/car_id"`` per sample, shape (N,)."""
    return np.char.add(np.char.add(np.asarray(recording).astype(str), "/"),
                       np.asarray(car_id).astype(np.int64).astype(str))


@dataclasses.dataclass(frozen=True)
class Samples:
    """All windows of one input length D (shapes in docs/design.md)."""

    path: Path
    X: np.ndarray
    y_intent: np.ndarray
    y_lon: np.ndarray
    y_lat: np.ndarray
    recording: np.ndarray
    car_id: np.ndarray
    t_end: np.ndarray
    feature_names: np.ndarray
    feature_groups: np.ndarray
    index: np.ndarray  # (N,) row of each sample in the file

    def __len__(self) -> int:
        return len(self.y_intent)

    def take(self, idx: np.ndarray) -> "Samples":
        """The samples at ``idx`` (features unchanged)."""
        per_sample = ("X", "y_intent", "y_lon", "y_lat", "recording", "car_id", "t_end", "index")
        return dataclasses.replace(self, **{k: getattr(self, k)[idx] for k in per_sample})

    def keys(self) -> np.ndarray:
        return vehicle_keys(self.recording, self.car_id)


INPUTS: tuple[str, ...] = ("paper", "causal")
"""The two input processings of ``tmmoe data``: the paper's centred smoothing (``samples_{D}s.npz``) and
inputs from the past only (``samples_{D}s_causal.npz``; docs/deviations.md)."""


def samples_path(data_dir: str | Path, duration: int, inputs: str = "paper") -> Path:
    """``DATA_DIR/samples_{D}s.npz`` for the paper's inputs, ``samples_{D}s_causal.npz`` for the causal ones."""
    if inputs not in INPUTS:
        raise ValueError(f"inputs must be one of {INPUTS}, got {inputs!r}")
    return Path(data_dir) / f"samples_{int(duration)}s{'' if inputs == 'paper' else '_' + inputs}.npz"


def load_samples(path: str | Path) -> Samples:
    """Read and validate a samples file; :class:`InputError` on any defect."""
    path = Path(path)
    if not path.exists():
        raise InputError("samples file not found", path=path,
                         hint="run `tmmoe data` (or `make data`) first, or pass --data-dir")
    a = io.load_npz(path, rebuild="`make data` (or `tmmoe data --data-dir DIR`)", keys=tuple(ARRAYS))

    X = a["X"]
    if X.ndim != 3:
        raise InputError(f"X has shape {X.shape}, expected (N, T, F)", path=path, column="X")
    n, _, f = X.shape
    if n == 0:
        raise InputError("the file holds no samples", path=path, hint="check the data report of `tmmoe data`")
    expect = {"y_intent": (n,), "y_lon": (n, config.HORIZON_STEPS), "y_lat": (n, config.HORIZON_STEPS),
              "recording": (n,), "car_id": (n,), "t_end": (n,), "feature_names": (f,), "feature_groups": (f,)}
    for k, shape in expect.items():
        if a[k].shape != shape:
            raise InputError(f"shape {a[k].shape}, expected {shape}", path=path, column=k,
                             hint="regenerate it with `tmmoe data`")
    for k in ("X", "y_lon", "y_lat"):
        bad = ~np.isfinite(a[k]).reshape(n, -1).all(axis=1)
        if bad.any():
            raise InputError(f"{int(bad.sum())} samples hold NaN or infinite values "
                             f"(first at sample {int(np.flatnonzero(bad)[0])})", path=path, column=k,
                             hint="fix the processing step that wrote it")
    y = a["y_intent"].astype(np.int64)
    bad = (y < 0) | (y >= len(config.INTENT_CLASSES))
    if bad.any():
        raise InputError(f"intention label {int(y[bad][0])} at sample {int(np.flatnonzero(bad)[0])} "
                         f"is not one of 0..{len(config.INTENT_CLASSES) - 1}", path=path, column="y_intent")
    return Samples(path=path, X=X.astype(np.float32), y_intent=y,
                   y_lon=a["y_lon"].astype(np.float32), y_lat=a["y_lat"].astype(np.float32),
                   recording=a["recording"].astype(str), car_id=a["car_id"].astype(np.int64),
                   t_end=a["t_end"].astype(np.float64), feature_names=a["feature_names"].astype(str),
                   feature_groups=a["feature_groups"].astype(str), index=np.arange(n, dtype=np.int64))


def load_events(data_dir: str | Path) -> pd.DataFrame:
    """Read and check ``DATA_DIR/events.csv``; :class:`InputError` on any defect."""
    path = Path(data_dir) / EVENTS_FILE
    if not path.is_file():
        raise InputError("events.csv not found", path=path, hint="run `make data` or `tmmoe data` first")
    try:
        events = pd.read_csv(path, dtype={"recording": str})
    except (OSError, ValueError) as exc:
        raise InputError(f"not a readable CSV file ({exc})", path=path,
                         hint="regenerate it with `tmmoe data`") from None
    missing = [c for c in EVENT_COLUMNS if c not in events.columns]
    if missing:
        raise InputError(f"missing column '{missing[0]}'", path=path, column=missing[0],
                         hint="regenerate it with `tmmoe data`")
    if events.empty:
        raise InputError("events.csv holds no vehicles", path=path, hint="check the data report of `tmmoe data`")
    bad = ~events["intention"].isin(config.INTENT_CLASSES)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(f"intention '{events['intention'].iloc[i]}' is not one of {config.INTENT_CLASSES}",
                         path=path, row=i + 2, column="intention", hint="regenerate it with `tmmoe data`")
    return events


def lane_change_timing(samples: Samples, events: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """The coming lane change of each window's vehicle and the time to its LCE start.

    Returns:
        ``(lc_class, time_to_lce)``: (N,) int64 1 LCL / 2 LCR (0 for lane
        keepers) and (N,) float64 ``lce_start_s - t_end`` (NaN for lane keepers).
    """
    ev = events.assign(key=vehicle_keys(events["recording"], events["carId"])).set_index("key")
    keys = samples.keys()
    unknown = ~np.isin(keys, ev.index)
    if unknown.any():
        raise InputError(f"vehicle {keys[unknown][0]} of the samples is not in events.csv",
                         path=samples.path, column="car_id",
                         hint="the samples and events.csv are from different runs of `tmmoe data`: rerun it")
    rows = ev.loc[keys]
    lc_class = rows["intention"].map(config.INTENT_INDEX).to_numpy(np.int64)
    lce = pd.to_numeric(rows["lce_start_s"], errors="coerce").to_numpy(np.float64)
    time_to_lce = np.where(lc_class > 0, np.round(lce - samples.t_end, 4), np.nan)
    return lc_class, time_to_lce
