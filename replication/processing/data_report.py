"""The data report: what the processing chain kept, beside the paper's numbers.

Written as ``DATA_DIR/data_report.json`` (machine-readable) and
``DATA_DIR/data_report.md`` (the same figures as tables) and printed by
``tmmoe data``. The raw-data section of :mod:`replication.data.raw_report`
(vehicles, travel times, speeds of the source) is merged in.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from replication import io, paper
from replication.data import raw_report
from replication.processing.realism import format_realism, realism_stats


def _mean_sd(values) -> dict:
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return {"n": 0, "mean": None, "sd": None}
    return {"n": int(len(v)), "mean": float(v.mean()), "sd": float(v.std(ddof=1)) if len(v) > 1 else 0.0}


def processing_stats(candidates: pd.DataFrame, events: pd.DataFrame,
                     sample_counts: dict[int, dict[str, int]], road, settings: dict,
                     timings: dict[str, float], n_raw_vehicles: int, skipped: dict | None = None,
                     chain=None) -> dict:
    """Figures of the processed data (see module docstring).

    Args:
        candidates: per-car table of :func:`.events.detect_lane_changes`.
        events: the selected vehicles (``events.csv``).
        sample_counts: ``{D: {"LK": n, "LCL": n, "LCR": n, "N": n, "bytes": size}}``.
        road: the reconstructed :class:`.lane_reconstruction.Road`.
        settings: the command's options.
        timings: wall time (s) per step.
        n_raw_vehicles: vehicles in the trajectory files.
        skipped: valid vehicles that could not be used, by reason
            (``too_short_to_smooth``: fewer frames than one 15-frame smoothing
            window; ``off_carriageway``: on no carriageway; ``leaves_carriageway``:
            the centre leaves the lanes (e.g. leaves the image sideways);
            ``no_window``: per D, selected vehicles too short for any window).
    """
    kinds = candidates["kind"].value_counts().to_dict()
    lc = events[events["intention"] != "LK"]
    return {
        "settings": settings,
        "carriageways": {name: {"lanes": c.n_lanes, "lines": list(c.line_ids), "length_m": round(c.length, 1),
                                "lane_spacing_m": round(c.lane_width, 3), "bandwidth_m": round(c.bandwidth, 1),
                                "residuals": [dict(r) for r in c.residuals]}
                         for name, c in road.carriageways.items()},
        "vehicles": {
            "in_files": int(n_raw_vehicles),
            "on_carriageways": int(len(candidates)),
            "by_kind": {k: int(v) for k, v in sorted(kinds.items())},
            "selected": int(len(events)),
            "lane_changers": int(len(lc)),
            "lcl": int((events["intention"] == "LCL").sum()),
            "lcr": int((events["intention"] == "LCR").sum()),
            "lane_keepers_sampled": int((events["intention"] == "LK").sum()),
            "skipped": skipped or {},
        },
        "durations_s": {
            "lcd": _mean_sd(lc["lce_start_s"] - lc["lcd_start_s"]),
            "lce": _mean_sd(lc["lce_end_s"] - lc["lce_start_s"]),
            "travel_time": _mean_sd(candidates["t_last"] - candidates["t_first"]),
        },
        "samples": {str(d): c for d, c in sample_counts.items()},
        "timings_s": {k: round(v, 2) for k, v in timings.items()},
        "realism": realism_stats(chain) if chain is not None else None,
        "paper": {k: paper.DATASET[k] for k in ("vehicles_60min", "selected_vehicles", "lane_changers", "lcl",
                                                "lcr", "lane_keepers_sampled", "mean_lcd_s", "mean_lce_s",
                                                "mean_travel_time_s")},
    }


def _fmt(x, digits=2) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, float):
        return f"{x:.{digits}f}"
    return str(x)


def _lane_lines(carriageways: dict) -> list[str]:
    """The rebuilt lane lines: measured lane spacing, the moving average's sd, and the residuals of the
    marking points against the rebuilt lines (per line, max and RMS)."""
    rows = ["Lane lines rebuilt from the marking points (paper Fig. 6): the lane spacing measured per "
            "carriageway (paper: 3.75 m, the check of the lane count), the moving average's Gaussian sd, and "
            "the distance of each line's marking points to its rebuilt line:", "",
            "| carriageway | lane spacing (m) | sd (m) | line | k | points | max (m) | RMS (m) |",
            "|---|---|---|---|---|---|---|---|"]
    for name, c in carriageways.items():
        for i, r in enumerate(c.get("residuals", [])):
            head = (f"{name} | {c['lane_spacing_m']:.3f} | {c['bandwidth_m']:.0f}" if i == 0 else " | | ")
            rows.append(f"| {head} | {r['line']} | {r['k']} | {r['n']} | {r['max_m']:.3f} | {r['rms_m']:.3f} |")
    return rows + [""]


def _skipped_rows(skipped: dict) -> list[str]:
    """Report rows of the valid but unusable vehicles (skipped, not fatal)."""
    labels = {"too_short_to_smooth": "skipped: shorter than the 15-frame smoothing window",
              "off_carriageway": "skipped: on no carriageway",
              "leaves_carriageway": "skipped: centre leaves the lanes",
              "implausible": "dropped: implausible values (--implausible drop)",
              "gap_pieces_dropped": "pieces dropped at gaps in a car's frames (longest kept)"}
    rows = [f"| {label} | {skipped[k]} | |" for k, label in labels.items() if k in skipped]
    for d, n in (skipped.get("no_window") or {}).items():
        rows.append(f"| skipped at D = {d} s: selected but too short for any window | {n} | |")
    return rows


def _source_line(source: dict) -> str:
    """What a highD or NGSIM adapter did (replication/data/sources.py), in one line."""
    if source.get("format") == "highd":
        recs = source.get("recordings", [])
        return (f"Source: highD, {len(recs)} recording(s) (" + ", ".join(
            f"{r['id']}: {r['vehicles']} vehicles at {r['frame_rate_hz']:g} Hz, location {r['location']}" for r in recs)
            + f"), resampled linearly onto {source.get('resampled_to_hz')} Hz frames; lane lines at the published "
              "upperLaneMarkings/lowerLaneMarkings.")
    if source.get("format") == "ngsim":
        files = source.get("files", [])
        return (f"Source: NGSIM, {len(files)} file(s) (" + ", ".join(
            f"{f['file']}: {f['vehicles']} vehicles" + (f", location {f['location']}" if f.get("location") else "")
            for f in files) + f"), 10 Hz resampled linearly onto {source.get('resampled_to_hz')} Hz frames; "
            f"{source.get('duplicate_rows', 0)} repeated row(s) kept once; {source.get('mainline_lanes')} mainline "
            f"lanes, lines from the Lane_ID medians (spacing "
            f"{', '.join(f'{v:.2f}' for v in source.get('lane_spacing_m', []))} m).")
    return f"Source: {source}"


def format_report(stats: dict, raw_text: str | None = None) -> str:
    """Markdown text of the report."""
    v, d, p = stats["vehicles"], stats["durations_s"], stats["paper"]
    lines = ["# Data report", ""]
    if raw_text:
        lines += ["## Raw data", "", raw_text.rstrip(), ""]
    lines += ["## Processing", "",
              "Settings: " + ", ".join(f"{k}={_fmt(val)}" for k, val in sorted(stats["settings"].items())), "",
              *([_source_line(stats["source"]), ""] if stats.get("source") else []),
              "Carriageways: " + "; ".join(f"{n} ({c['lanes']} lanes, lines {', '.join(c['lines'])}, "
                                           f"{c['length_m']} m)" for n, c in stats["carriageways"].items()), "",
              ] + _lane_lines(stats["carriageways"]) + [
              "| quantity | this data | paper |", "|---|---|---|",
              f"| vehicles in the trajectory files | {v['in_files']} | {p['vehicles_60min']} (60 min) |",
              f"| vehicles on a carriageway | {v['on_carriageways']} | |",
              "| by kind | " + ", ".join(f"{k} {n}" for k, n in v["by_kind"].items()) + " | |",
              f"| selected vehicles | {v['selected']} | {p['selected_vehicles']} |",
              f"| lane changers (one change) | {v['lane_changers']} | {p['lane_changers']} |",
              f"| left (LCL) | {v['lcl']} | {p['lcl']} |",
              f"| right (LCR) | {v['lcr']} | {p['lcr']} |",
              f"| lane keepers drawn | {v['lane_keepers_sampled']} | {p['lane_keepers_sampled']} |",
              *_skipped_rows(v.get("skipped") or {}),
              f"| LCD duration, mean (sd) s | {_fmt(d['lcd']['mean'])} ({_fmt(d['lcd']['sd'])}) | "
              f"{p['mean_lcd_s']:.2f} |",
              f"| LCE duration, mean (sd) s | {_fmt(d['lce']['mean'])} ({_fmt(d['lce']['sd'])}) | "
              f"{p['mean_lce_s']:.2f} |",
              f"| time on the segment, mean (sd) s | {_fmt(d['travel_time']['mean'])} "
              f"({_fmt(d['travel_time']['sd'])}) | {p['mean_travel_time_s']:.0f} |",
              "", "### Samples", "",
              "| D (s) | N | LK | LCL | LCR | file MB |", "|---|---|---|---|---|---|"]
    for dur, c in stats["samples"].items():
        lines.append(f"| {dur} | {c['N']} | {c['LK']} | {c['LCL']} | {c['LCR']} | {c['bytes'] / 1e6:.1f} |")
    if stats.get("realism"):
        lines += ["", *format_realism(stats["realism"])]
    lines += ["", "The paper reports no sample counts per class.", "",
              "### Wall time", "",
              ", ".join(f"{k} {t:.1f} s" for k, t in stats["timings_s"].items()), ""]
    return "\n".join(lines)


def raw_section(tracks: pd.DataFrame, segment_length_m: float) -> tuple[dict | None, str | None]:
    """The raw-data section of ``replication.data.raw_report``."""
    stats = raw_report.raw_stats(tracks, segment_length_m)
    return stats, raw_report.format_raw_report(stats)


def write_report(data_dir: Path, stats: dict, raw_stats: dict | None, raw_text: str | None) -> str:
    """Write ``data_report.json`` and ``data_report.md`` atomically; return the markdown."""
    text = format_report(stats, raw_text)
    io.write_json(Path(data_dir) / "data_report.json", {"processing": stats, "raw": raw_stats})
    io.write_text(Path(data_dir) / "data_report.md", text)
    return text
