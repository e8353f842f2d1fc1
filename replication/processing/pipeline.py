"""``tmmoe data``: the paper's processing chain from trajectory files to samples.

    tmmoe data --source DIR --data-dir DIR [--format auto|citysim|highd|ngsim]
               [--stride STEPS] [--lcd-stride STEPS] [--lcd-rule literature|paper]
               [--lane-keepers 400] [--durations 3 6 9]

``DIR`` holds CitySim trajectory CSVs and ``lane_markings.csv`` (real data or
the surrogate), or a highD or an NGSIM folder: each reader hands the chain the
same interface (:mod:`replication.data.sources`). Steps: lane reconstruction (:mod:`.lane_reconstruction`), smoothing
(:mod:`.smoothing`), road frame (:mod:`.roadframe`), lane-change events and
vehicle selection (:mod:`.events`), neighbours and features
(:mod:`.neighbours`, :mod:`.features`), windows (:mod:`.samples`) and the data
report (:mod:`.data_report`). Outputs in ``DATA_DIR``: ``events.csv``,
``samples_{D}s.npz``, ``data_report.{md,json}`` and what the data figures draw
(``road.json``, ``figure_vehicles.npz``, :mod:`.figure_data`), all written atomically.

From the same read, ``samples_{D}s_causal.npz`` holds the same windows, labels
and targets with inputs that use only frames up to each step (the trailing
smoothing and backward differences of :func:`.roadframe.causal_road_frame`,
the neighbours and features recomputed from them): the causal inputs of
docs/deviations.md, used by the ``*-causal`` profiles.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm import tqdm

from replication import config, datafiles, io, paper, profiles
from replication.data import formats as data_formats
from replication.errors import InputError
from replication.processing import (
    data_report, figure_data, lane_reconstruction, neighbours, roadframe, samples, smoothing,
)
from replication.processing import events as ev
from replication.processing import features as ft

DEFAULT_STRIDE = 5       # steps (0.5 s) between window ends; see docs/deviations.md
DEFAULT_LCD_STRIDE = 1   # every step inside the LCD stage (the only LCL/LCR labels)


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--source", type=Path, default=None,
                        help="directory of CitySim trajectory CSVs and lane_markings.csv "
                             "(default: the data directory's surrogate/)")
    parser.add_argument("--format", choices=("auto",) + data_formats.FORMATS, default="auto",
                        help="the dataset's format (default auto: detected by the files present)")
    parser.add_argument("--location", default=None,
                        help="NGSIM only: the location of a file that holds several (us-101, i-80, ...)")
    parser.add_argument("--data-dir", type=Path, default=None,
                        help="where events.csv, samples_*.npz and the report go (default: data/, DATA_DIR if set)")
    parser.add_argument("--stride", type=int, default=DEFAULT_STRIDE,
                        help=f"10 Hz steps between window ends (default {DEFAULT_STRIDE} = 0.5 s)")
    parser.add_argument("--lcd-stride", type=int, default=DEFAULT_LCD_STRIDE,
                        help="steps between window ends inside the LCD stage "
                             f"(default {DEFAULT_LCD_STRIDE}; equal to --stride for a uniform grid)")
    parser.add_argument("--lcd-rule", choices=("literature", "paper"), default="literature",
                        help="LCD start: |v_lat| > 0.1 m/s (literature, default) or the paper's image-frame rule")
    parser.add_argument("--lane-keepers", type=int, default=paper.DATASET["lane_keepers_sampled"],
                        help="lane keepers drawn at random (seeded; default 400)")
    parser.add_argument("--durations", type=int, nargs="+", default=list(config.INPUT_LENGTHS_S),
                        help="input lengths D in seconds (default 3 6 9)")
    parser.add_argument("--implausible", choices=("error", "drop"), default="error",
                        help="a vehicle with a physically implausible value (off the road, a jump faster "
                             "than 200 mph, a point far from its box, columns of different scales): "
                             "stop with an error naming the row (default), or drop the vehicle entirely "
                             "(it is then no one's neighbour) and count it in the data report")


@dataclass
class ChainResult:
    """Everything the chain produced, for the command and for tests."""

    road: object                   # lane_reconstruction.Road
    steps: object                  # DataFrame: road-frame 10 Hz steps of all vehicles
    candidates: object             # DataFrame: per-car kinds and event times
    events: object                 # DataFrame: events.csv
    rows: object                   # DataFrame: steps of the selected vehicles
    features: object               # ndarray (len(rows), F)
    feature_names: list[str]
    feature_groups: list[str]
    samples: dict = field(default_factory=dict)   # D -> arrays of one sample file
    causal_samples: dict = field(default_factory=dict)   # D -> the same windows with causal inputs
    timings: dict[str, float] = field(default_factory=dict)
    skipped: dict = field(default_factory=dict)   # valid but unusable vehicles, by reason (report)


def run_chain(tracks: pd.DataFrame, markings: pd.DataFrame, *, durations=config.INPUT_LENGTHS_S,
              stride: int = DEFAULT_STRIDE, lcd_stride: int | None = DEFAULT_LCD_STRIDE,
              lcd_rule: str = "literature",
              lane_keepers: int = paper.DATASET["lane_keepers_sampled"], progress: bool = False,
              markings_path: str = "lane_markings.csv", causal: bool = True) -> ChainResult:
    """The whole chain in memory (no files).

    Args:
        tracks: reader output (docs/design.md).
        markings: ``line_id, x, y`` (m).
        durations: input lengths D (s). stride: steps between window ends.
        lcd_stride: steps between window ends inside the LCD stage (``None``: ``stride`` grid only).
        lcd_rule: ``"literature"`` or ``"paper"``. lane_keepers: LK vehicles drawn.
        progress: show tqdm bars.
        causal: also build the causal inputs' samples (``ChainResult.causal_samples``).
    """
    timings: dict[str, float] = {}
    # lane reconstruction validates the markings against the traffic: it runs
    # before the progress bar, so its errors never share a line with the bar
    t0 = time.perf_counter()
    road = lane_reconstruction.reconstruct_lanes(markings, tracks, source=markings_path)
    timings["lanes"] = time.perf_counter() - t0
    bar = tqdm(total=5 + len(durations) + int(causal), desc="processing", unit="step", disable=not progress)

    def tick(name, start):
        timings[name] = time.perf_counter() - start
        bar.set_postfix_str(name)
        bar.update(1)
        return time.perf_counter()

    try:
        t0 = time.perf_counter()
        gaps: dict = {}
        steps = smoothing.smooth_and_downsample(tracks, counts=gaps)
        n_smoothed = steps.groupby(["recording", "car_id"]).ngroups
        t0 = tick("smoothing", t0)
        steps = roadframe.to_road_frame(steps, road)
        t0 = tick("road frame", t0)
        candidates = ev.detect_lane_changes(steps, lcd_rule)
        events = ev.select_vehicles(candidates, lane_keepers)
        t0 = tick("events", t0)
        chosen = pd.MultiIndex.from_frame(events[["recording", "carId"]].rename(columns={"carId": "car_id"}))
        key = pd.MultiIndex.from_frame(steps[["recording", "car_id"]])
        targets = np.flatnonzero(key.isin(chosen))
        nb = neighbours.find_neighbours(steps, targets)
        t0 = tick("neighbours", t0)
        feats = ft.build_features(steps, targets, nb)
        names, groups = ft.feature_names()
        rows = steps.iloc[targets].reset_index(drop=True)
        t0 = tick("features", t0)
        if causal:
            # the same rows from the past only: neighbours and features again, targets unchanged
            past = roadframe.causal_road_frame(steps, tracks, road)
            causal_feats = ft.build_features(past, targets, neighbours.find_neighbours(past, targets))
            t0 = tick("causal inputs", t0)
        # Valid tracks that cannot be used are skipped, not fatal; the report counts them.
        skipped = {
            "too_short_to_smooth": int(tracks.groupby(["recording", "car_id"]).ngroups - n_smoothed),
            "off_carriageway": int(n_smoothed - len(candidates)),
            "leaves_carriageway": int((candidates["kind"] == "off_road").sum()),
            "gap_pieces_dropped": int(gaps.get("gap_pieces_dropped", 0)),
            "no_window": {},
        }
        result = ChainResult(road, steps, candidates, events, rows, feats, names, groups, timings=timings,
                             skipped=skipped)
        for d in durations:
            arrays = samples.build_samples(rows, feats, events, int(d), stride, lcd_stride)
            result.samples[int(d)] = arrays
            if causal:
                result.causal_samples[int(d)] = samples.build_samples(rows, causal_feats, events, int(d), stride,
                                                                      lcd_stride)
            used = set(zip(arrays["recording"].tolist(), arrays["car_id"].tolist()))
            skipped["no_window"][str(int(d))] = int(sum(
                (r, c) not in used for r, c in zip(events["recording"].tolist(), events["carId"].tolist())))
            t0 = tick(f"samples {d}s", t0)
    finally:
        bar.close()      # an error below the bar starts on a line of its own
    return result


def _check_settings(source: Path, fmt: str, stride: int, lcd_stride: int, lane_keepers: int, durations) -> None:
    if stride < 1:
        raise InputError(f"stride {stride} must be at least 1", column="--stride")
    if lcd_stride < 1:
        raise InputError(f"LCD stride {lcd_stride} must be at least 1", column="--lcd-stride")
    if lane_keepers < 0:
        raise InputError(f"--lane-keepers {lane_keepers} must not be negative", column="--lane-keepers")
    bad = [d for d in durations if d < 1]
    if bad:
        raise InputError(f"input length {bad[0]} s must be a positive number of seconds", column="--durations")
    if not source.is_dir():
        raise InputError("source directory does not exist", path=source,
                         hint="run `tmmoe simulate --out DIR` or pass --source with trajectory files")
    if fmt == "citysim" and not (source / "lane_markings.csv").is_file():
        raise InputError("lane_markings.csv is missing", path=source,
                         hint="put the site's lane markings (lineId,x_ft,y_ft) beside the trajectory files")


def process(source: str | Path, data_dir: str | Path, *, fmt: str = "auto", location: str | None = None,
            durations=config.INPUT_LENGTHS_S, stride: int = DEFAULT_STRIDE, lcd_stride: int = DEFAULT_LCD_STRIDE,
            lcd_rule: str = "literature", lane_keepers: int = paper.DATASET["lane_keepers_sampled"],
            implausible: str = "error", progress: bool = True) -> str:
    """The paper's processing from a dataset folder to the files of ``data_dir`` (``tmmoe data``).

    Reads ``source`` with its format's reader (:mod:`replication.data.sources`), validates everything
    before writing anything, runs :func:`run_chain` and writes ``events.csv``, ``samples_{D}s.npz``,
    ``samples_{D}s_causal.npz``, the figure data and the data report, each atomically.

    Args:
        source: the dataset folder (CitySim CSVs and ``lane_markings.csv``, highD or NGSIM files).
        data_dir: where the outputs go.
        fmt: ``auto`` or one of :data:`replication.data.formats.FORMATS`. location: NGSIM only.
        durations, stride, lcd_stride, lcd_rule, lane_keepers: as :func:`run_chain`.
        implausible: ``error`` or ``drop`` for a physically implausible vehicle.
        progress: show the progress bar.

    Returns:
        The data report's Markdown text.
    """
    source, data_dir = Path(source), Path(data_dir)
    durations = [int(d) for d in durations]
    _check_settings(source, fmt, stride, lcd_stride, lane_keepers, durations)
    io.check_output_dir(data_dir, "--data-dir")
    io.check_output_files([data_dir / "events.csv", data_dir / "data_report.md", data_dir / "data_report.json",
                           *[datafiles.samples_path(data_dir, d, inputs) for d in durations
                             for inputs in datafiles.INPUTS]])
    wall = time.perf_counter()
    t0 = time.perf_counter()
    # Every input is validated before anything is written: the files, their
    # plausibility, the lane reconstruction and every sample (the reader cache
    # is written only after all of that).
    read = data_formats.read_source(source, fmt, cache_dir=data_dir / ".cache", implausible=implausible,
                                    location=location)
    tracks, markings = read.tracks, read.markings
    read_s = time.perf_counter() - t0
    result = run_chain(tracks, markings, durations=durations, stride=stride, lcd_stride=lcd_stride,
                       lcd_rule=lcd_rule, lane_keepers=lane_keepers, progress=progress,
                       markings_path=read.markings_path)
    result.skipped["implausible"] = len(read.dropped)
    for d, arrays in result.samples.items():
        samples.check_finite(datafiles.samples_path(data_dir, d), arrays, result.feature_names)
        samples.check_finite(datafiles.samples_path(data_dir, d, "causal"), result.causal_samples[d],
                             result.feature_names)
    t0 = time.perf_counter()
    read.save_cache()
    figure_data.write_figure_data(data_dir, tracks, markings, result.road, result.events, result.steps)
    io.write_csv(data_dir / "events.csv", result.events)
    counts = {}
    for d, arrays in result.samples.items():
        path = samples.write_samples(datafiles.samples_path(data_dir, d), arrays, result.feature_names,
                                     result.feature_groups)
        samples.write_samples(datafiles.samples_path(data_dir, d, "causal"), result.causal_samples[d],
                              result.feature_names, result.feature_groups)
        y = arrays["y_intent"]
        counts[d] = {"N": int(len(y)), **{c: int((y == i).sum()) for c, i in config.INTENT_INDEX.items()},
                     "bytes": path.stat().st_size}
    timings = {"read": read_s, **result.timings, "write": time.perf_counter() - t0}
    timings["total"] = time.perf_counter() - wall
    settings = {"source": str(source), "format": read.format, "stride": stride, "lcd_stride": lcd_stride,
                "lcd_rule": lcd_rule, "lane_keepers": lane_keepers, "durations": " ".join(map(str, durations)),
                "seed": config.SEED, "features": len(result.feature_names), "implausible": implausible}
    n_raw = tracks.groupby(["recording", "car_id"]).ngroups + len(read.dropped)
    stats = data_report.processing_stats(result.candidates, result.events, counts, result.road, settings,
                                         timings, n_raw, skipped=result.skipped, chain=result)
    if read.dropped:
        stats["vehicles"]["implausible"] = [{"recording": r, "car_id": c, "reason": why}
                                            for r, c, why in read.dropped]
    if read.format != "citysim":
        stats["source"] = read.report
    raw_stats, raw_text = data_report.raw_section(tracks, result.road.segment_length)
    return data_report.write_report(data_dir, stats, raw_stats, raw_text)


def command(args) -> int:
    """``tmmoe data``: parse, then :func:`process`."""
    data_dir = args.data_dir or profiles.default_dir("data", profiles.FAST)
    print(process(args.source or data_dir / "surrogate", data_dir, fmt=args.format, location=args.location,
                  durations=args.durations,
                  stride=args.stride, lcd_stride=args.lcd_stride, lcd_rule=args.lcd_rule,
                  lane_keepers=args.lane_keepers, implausible=args.implausible))
    return 0
