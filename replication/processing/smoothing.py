"""Trajectory smoothing and down-sampling (paper, Data Processing, Fig. 7).

"The moving average filter is set to 15 frames (corresponding to a duration of
0.5 seconds), and the sampling rate is configured at 3." Every position column
(centre, head, tail, the four bounding-box corners) is averaged over a centred
window of 15 frames of the same car, then every 3rd frame is kept, giving 10 Hz.
Velocities and accelerations are then differentiated from the smoothed
positions (:func:`derivative`), never taken from the raw ``speed`` column.

Windows are full windows only: the first and last 7 frames of a car, and frames
whose window would cross a gap in its frame numbers, are dropped. The kept
frames are those with ``frame % 3 == 0``, so that all vehicles of a recording
share the same 10 Hz clock (needed for neighbours at each step). A car whose
frames have gaps keeps its longest contiguous 10 Hz piece.

Causal inputs (not in the paper; docs/deviations.md): the centred window uses
7 frames (0.23 s) after each step. :func:`causal_positions` is the deployable
counterpart: at every frame, the end point of the least-squares line through
the car's last ``window`` frames (fewer at the start of a contiguous run), so
it uses no frame after its own and has no lag on a constant-speed track (a
trailing mean would trail a car at 30 m/s by 7 m).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from replication import config

POSITION_COLUMNS: tuple[str, ...] = (
    "x", "y", "head_x", "head_y", "tail_x", "tail_y",
    "bb1_x", "bb1_y", "bb2_x", "bb2_y", "bb3_x", "bb3_y", "bb4_x", "bb4_y",
)


def _car_codes(frame: pd.DataFrame) -> np.ndarray:
    key = ["recording", "car_id"] if "recording" in frame.columns else ["car_id"]
    return frame.groupby(key, sort=False).ngroup().to_numpy()


def smooth_and_downsample(tracks: pd.DataFrame, window: int = config.SMOOTH_WINDOW_FRAMES,
                          step: int = config.DOWNSAMPLE, counts: dict | None = None) -> pd.DataFrame:
    """Centred ``window``-frame moving average of positions, then every ``step``-th frame.

    Args:
        tracks: reader output, sorted by ``recording, car_id, frame`` (30 Hz).
        window: odd number of frames (paper: 15).
        step: keep frames with ``frame % step == 0`` (paper: 3, i.e. 10 Hz).
        counts: if given, filled with ``cars_with_gaps`` (cars whose smoothed
            steps fall into several pieces at gaps in their frame numbers) and
            ``gap_pieces_dropped`` (the pieces other than the longest, dropped).

    Returns:
        DataFrame with ``recording, car_id, frame, t`` and the smoothed
        :data:`POSITION_COLUMNS`, sorted by ``recording, car_id, frame``, each
        car one contiguous run of 10 Hz steps.
    """
    if window % 2 != 1:
        raise ValueError("the moving-average window must be odd (centred)")
    half = window // 2
    tracks = tracks.reset_index(drop=True)
    car = _car_codes(tracks)
    fr = tracks["frame"].to_numpy(np.int64)
    n = len(tracks)
    idx = np.arange(n)
    lo, hi = idx - half, idx + half
    ok = (lo >= 0) & (hi < n)
    lo_c, hi_c = np.clip(lo, 0, n - 1), np.clip(hi, 0, n - 1)
    ok &= (car[lo_c] == car) & (car[hi_c] == car) & (fr[hi_c] - fr[lo_c] == 2 * half)
    ok &= fr % step == 0
    keep = np.flatnonzero(ok)
    out = {c: tracks[c].to_numpy()[keep] for c in ("recording", "car_id", "frame") if c in tracks}
    # Each kept frame's window lies inside its own car (``ok`` above), and the
    # sum is taken over those ``window`` values only: no running sum over the
    # file, so a value of one car can never reach another car's rows.
    for col in POSITION_COLUMNS:
        values = tracks[col].to_numpy(float)
        if len(keep):
            windows = np.lib.stride_tricks.sliding_window_view(values, window)[keep - half]
            out[col] = windows.sum(axis=1) / window
        else:
            out[col] = np.zeros(0)
    smoothed = pd.DataFrame(out)
    smoothed["t"] = smoothed["frame"].to_numpy(float) / config.FPS
    return _longest_piece(smoothed, step, counts)


def end_point_weights(n: int) -> np.ndarray:
    """Weights ``w`` (n,) with ``w @ p`` the value at the last of ``n`` equally spaced samples ``p`` of
    the least-squares line through them (``[1.0]`` for one sample); they sum to 1 and reproduce any line."""
    if n < 1:
        raise ValueError("at least one sample")
    if n == 1:
        return np.ones(1)
    k = np.arange(n, dtype=float)
    centre = (n - 1) / 2.0
    return 1.0 / n + (k - centre) * (n - 1 - centre) / np.sum((k - centre) ** 2)


def causal_positions(tracks: pd.DataFrame, window: int = config.SMOOTH_WINDOW_FRAMES,
                     at: np.ndarray | None = None) -> pd.DataFrame:
    """Trailing (causal) smoothing of every position column (module docstring).

    Args:
        tracks: reader output, sorted by ``recording, car_id, frame`` (30 Hz).
        window: frames of the trailing least-squares line (default the paper's 15, 0.5 s).
        at: row positions of ``tracks`` to smooth (``None``: every row).

    Returns:
        DataFrame with ``recording, car_id, frame`` and :data:`POSITION_COLUMNS`, one row per row of
        ``tracks`` (or of ``at``) in the same order: the value at a frame uses that frame and the
        ones before it in the same contiguous run of frames of its car, never a later one.
    """
    if window < 1:
        raise ValueError("the trailing window needs at least one frame")
    tracks = tracks.reset_index(drop=True)
    car = _car_codes(tracks)
    fr = tracks["frame"].to_numpy(np.int64)
    n = len(tracks)
    new_run = np.ones(n, bool)
    new_run[1:] = (car[1:] != car[:-1]) | (fr[1:] - fr[:-1] != 1)
    run_start = np.maximum.accumulate(np.where(new_run, np.arange(n), 0))
    at = np.arange(n) if at is None else np.asarray(at, np.int64)
    size = np.minimum(at - run_start[at] + 1, window)      # frames available, at most ``window``
    out = {c: tracks[c].to_numpy()[at] for c in ("recording", "car_id", "frame") if c in tracks}
    for col in POSITION_COLUMNS:
        values = tracks[col].to_numpy(float)
        smoothed = np.empty(len(at))
        for m in np.unique(size):
            sel = np.flatnonzero(size == m)
            # Shape: (rows, m): the m frames ending at each row, all in that row's own run
            past = at[sel][:, None] + np.arange(-m + 1, 1)[None, :]
            smoothed[sel] = values[past] @ end_point_weights(int(m))
        out[col] = smoothed
    return pd.DataFrame(out)


def backward_derivative(values: np.ndarray, back: np.ndarray, dt: float) -> np.ndarray:
    """``(v - v_back) / dt``: the causal counterpart of :func:`derivative` (``back`` one step earlier)."""
    return (np.asarray(values, float) - np.asarray(back, float)) / dt


def _longest_piece(steps: pd.DataFrame, step: int, counts: dict | None = None) -> pd.DataFrame:
    """Keep, per car, its longest run of consecutive ``step``-frame samples."""
    car = _car_codes(steps)
    fr = steps["frame"].to_numpy(np.int64)
    new_piece = np.ones(len(steps), bool)
    new_piece[1:] = (car[1:] != car[:-1]) | (fr[1:] - fr[:-1] != step)
    piece = np.cumsum(new_piece)
    if counts is not None:
        pieces = np.bincount(car[new_piece], minlength=int(car.max()) + 1 if len(car) else 0)
        counts["cars_with_gaps"] = int((pieces > 1).sum())
        counts["gap_pieces_dropped"] = int(np.maximum(pieces - 1, 0).sum())
    size = np.bincount(piece)[piece]
    best = pd.Series(size).groupby(car).transform("max").to_numpy()
    # the first piece of maximal size of each car
    first_best = pd.Series(np.where(size == best, piece, np.iinfo(np.int64).max)) \
        .groupby(car).transform("min").to_numpy()
    return steps[piece == first_best].reset_index(drop=True)


def derivative(values: np.ndarray, car: np.ndarray, dt: float) -> np.ndarray:
    """Time derivative per car: central differences inside, one-sided at a car's ends.

    Args:
        values: (N,) samples on a regular grid of ``dt`` seconds, grouped by car.
        car: (N,) car codes; consecutive equal codes are one contiguous track.
        dt: step (s), 0.1 at 10 Hz.

    Returns:
        (N,) ``(v[i+1] - v[i-1]) / (2 dt)``; ``(v[i+1] - v[i]) / dt`` at a car's
        first sample and ``(v[i] - v[i-1]) / dt`` at its last; 0 for a single sample.
    """
    values = np.asarray(values, float)
    n = len(values)
    out = np.zeros(n)
    if n < 2:
        return out
    same_next = np.zeros(n, bool)
    same_next[:-1] = car[1:] == car[:-1]
    same_prev = np.zeros(n, bool)
    same_prev[1:] = car[1:] == car[:-1]
    nxt = np.where(same_next, np.roll(values, -1), values)
    prv = np.where(same_prev, np.roll(values, 1), values)
    span = (same_next.astype(float) + same_prev.astype(float)) * dt
    np.divide(nxt - prv, span, out=out, where=span > 0)
    return out
