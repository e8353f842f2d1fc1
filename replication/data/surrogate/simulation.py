"""``tmmoe simulate``: the surrogate's steps in order, written as one source directory.

:func:`simulate` runs SUMO on the scenario, shapes the lateral behaviour, films it with the
camera and writes the three files of :mod:`replication.data.surrogate.writer` together (all
or none); :func:`settings` is everything that defines a surrogate (``simulation.json``).
"""

from __future__ import annotations

import contextlib
import math
import tempfile
import time
from pathlib import Path

from replication import config
from replication.data import freeway_b
from replication.data.surrogate.behaviour import (ABORT_AMPLITUDE_M, ABORT_SHARE, LATERAL_BIAS_SD_M, LC_DURATION_CV,
                                                  LC_DURATION_RANGE_S, LC_DURATION_SCALE, LC_RAMP, WANDER_DAMPING,
                                                  WANDER_SD_M, WANDER_VEL_SD, fcd_to_frames)
from replication.data.surrogate.camera import (HEADING_NOISE_DEG, IMAGE_PX, POSITION_NOISE_M, PX_PER_FT,
                                               REFERENCE_LATLON, frames_to_citysim, lane_markings)
from replication.data.surrogate.scenario import (
    ACCEL_FACTOR_RANGE, BOTTLENECK_DURATION_S, BOTTLENECK_MEAN_GAP_S, BOTTLENECK_OFFSET_M, BOTTLENECK_RAMP_S,
    BOTTLENECK_SPEED_SHARE, DEMAND_BLOCK_CV, DEMAND_BLOCK_S, DEMAND_VPH, DEPART_LANE_SHARES, DOWNSTREAM_M,
    DRIVER_VARIANTS, LANE_W, LANECHANGE_DURATION_S, LANECHANGE_PARAMS, LANES, MEDIAN_M, SEGMENT_M, SIGMA_RANGE,
    SIGMA_STEP_S, SPEED_LIMIT_MS, STEP_S, TAU_LOG_SD, TAU_MEDIAN_FACTOR, TAU_RANGE_S, UPSTREAM_M, VEHICLE_TYPES,
    WARMUP_S)
from replication.data.surrogate.sumo import run_sumo
from replication.data.surrogate.writer import LANE_FILE, SETTINGS_FILE, TRAJECTORY_FILE, _write_citysim_file
from replication.errors import InputError
from replication.io import atomic_path, check_output_dir, check_output_files, fs_error, json_text, remove_created_dirs


def settings(minutes: float, seed: int, sumo_seed: int) -> dict:
    """Everything that defines a surrogate; written to simulation.json."""
    return {
        "generator": "replication.data.surrogate", "seed": seed, "sumo_seed": sumo_seed,
        "noise_seed_labels": ["surrogate", "noise"], "minutes": minutes, "fps": config.FPS,
        "sumo_step_s": STEP_S, "warmup_s": WARMUP_S,
        "segment_length_m": SEGMENT_M, "lanes_per_direction": LANES, "lane_width_m": LANE_W,
        "median_m": MEDIAN_M, "upstream_m": UPSTREAM_M, "downstream_m": DOWNSTREAM_M,
        "speed_limit_ms": SPEED_LIMIT_MS, "demand_vph": DEMAND_VPH,
        "depart_lane_shares_right_to_left": list(DEPART_LANE_SHARES),
        "lanechange_duration_s": LANECHANGE_DURATION_S,
        "lateral_profile": "lateral speed: half-cosine ramp over lc_ramp of the change, constant, half-cosine down",
        "lc_ramp": LC_RAMP, "lc_duration_scale": LC_DURATION_SCALE, "lc_duration_cv": LC_DURATION_CV,
        "lc_duration_range_s": list(LC_DURATION_RANGE_S),
        "wander_sd_m": WANDER_SD_M, "wander_velocity_sd_ms": WANDER_VEL_SD, "wander_damping": WANDER_DAMPING,
        "lateral_bias_sd_m": LATERAL_BIAS_SD_M, "abort_share": ABORT_SHARE,
        "abort_amplitude_m": list(ABORT_AMPLITUDE_M),
        "driver_variants": DRIVER_VARIANTS, "tau_median_factor": TAU_MEDIAN_FACTOR, "tau_log_sd": TAU_LOG_SD,
        "tau_range_s": list(TAU_RANGE_S),
        "sigma_range": list(SIGMA_RANGE), "sigma_step_s": SIGMA_STEP_S,
        "accel_factor_range": list(ACCEL_FACTOR_RANGE),
        "bottleneck_offset_m": BOTTLENECK_OFFSET_M, "bottleneck_mean_gap_s": BOTTLENECK_MEAN_GAP_S,
        "bottleneck_duration_s": list(BOTTLENECK_DURATION_S), "bottleneck_ramp_s": BOTTLENECK_RAMP_S,
        "bottleneck_speed_share": list(BOTTLENECK_SPEED_SHARE),
        "demand_block_s": DEMAND_BLOCK_S, "demand_block_cv": DEMAND_BLOCK_CV,
        "lanechange_params": LANECHANGE_PARAMS,
        "vehicle_types": list(VEHICLE_TYPES),
        "road": freeway_b.summary(),
        "px_per_ft": PX_PER_FT, "image_px": list(IMAGE_PX), "reference_latlon": list(REFERENCE_LATLON),
        "projection": "local equirectangular around reference_latlon at the image centre, north up",
        "position_noise_m": POSITION_NOISE_M, "heading_noise_deg": HEADING_NOISE_DEG,
        "lane_markings": "the real Freeway B picks: tmmoe convert-lanes of citysim_lanes/FreewayBLanes.npy",
        "lane_id": "1..6 from the top of the image: 1-3 westbound (outer to median), 4-6 eastbound (median to outer)",
        "line_id": "1..8 from the top of the image: 1-4 westbound (outer edge to median edge), 5-8 eastbound",
        "files": {"trajectories": TRAJECTORY_FILE, "lane_markings": LANE_FILE},
    }


def simulate(out_dir: str | Path, minutes: float = 60.0, seed: int | None = None,
             log=print) -> dict:
    """Run the surrogate and write the source directory; returns the settings.

    Args:
        out_dir: directory to write ``freewayb_surrogate.csv``, ``lane_markings.csv``
            and ``simulation.json`` into.
        minutes: recorded minutes (the paper: 60).
        seed: base seed (default ``config.SEED``); SUMO's seed and the noise
            generator derive from it through ``config.derive_seed``.
    """
    if not (minutes > 0 and math.isfinite(minutes)):
        raise InputError(f"--minutes must be a positive number, got {minutes}", column="--minutes")
    seed = config.SEED if seed is None else int(seed)
    sumo_seed = config.derive_seed("surrogate", "sumo", base=seed)
    out = Path(out_dir)
    outputs = [out / TRAJECTORY_FILE, out / LANE_FILE, out / SETTINGS_FILE]
    check_output_dir(out, "--out")
    check_output_files(outputs)
    created = [p for p in (out, *out.parents) if not p.exists()][::-1]
    try:
        meta = _simulate(out, outputs, minutes, seed, sumo_seed, log)
    except BaseException:
        remove_created_dirs(created)      # a failed run leaves no empty --out behind
        raise
    return meta


def _simulate(out: Path, outputs: list[Path], minutes: float, seed: int, sumo_seed: int, log) -> dict:
    t0 = time.perf_counter()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise fs_error(exc, out, "create the directory") from None
    try:
        with tempfile.TemporaryDirectory(prefix=".sumo-", dir=out) as work:
            fcd, scen = run_sumo(Path(work), minutes, sumo_seed)
            log(f"simulate: SUMO {minutes:g} min in {time.perf_counter() - t0:.1f} s")
            frames = fcd_to_frames(fcd, minutes, seed)
    except OSError as exc:
        doing = f"write SUMO's output ({exc.filename})" if exc.filename else "write SUMO's working files"
        if exc.errno is None:
            raise InputError(f"could not {doing}: {exc.strerror}", path=out,
                             hint="check the disk (free space, quota) or choose an output directory on another "
                                  "disk") from None
        raise fs_error(exc, out, doing) from None
    if frames.empty:
        raise InputError(f"the simulation of {minutes:g} min produced no vehicle on the segment",
                         column="--minutes", hint="simulate at least 1 minute")
    noise = config.rng("surrogate", "noise", base=seed)
    cols = frames_to_citysim(frames, noise)
    markings = lane_markings()
    meta = settings(minutes, seed, sumo_seed)
    meta["driver_classes"] = [{k: v[k] for k in ("id", "probability", "tau", "sigma", "accel")} for v in scen["drivers"]]
    meta["bottleneck_events"] = {d: [[round(a, 2), round(b, 2), round(v, 3)] for a, b, v in ev]
                                 for d, ev in scen["bottleneck"].items()}
    meta["demand_factors"] = {d: [round(f[d], 4) for *_, f in scen["demand_blocks"]] for d in ("eb", "wb")}
    meta["realised"] = frames.attrs.get("lateral", {})
    writers = (lambda p: _write_citysim_file(p, cols), lambda p: markings.to_csv(p, index=False),
               lambda p: p.write_text(json_text(meta), encoding="utf-8"))
    # all three files or none: each is written to a temporary file, and they are renamed
    # only when every one is complete (a failure keeps an older surrogate in --out whole)
    with contextlib.ExitStack() as stack:
        temps = [stack.enter_context(atomic_path(p)) for p in outputs]
        for path, tmp, write in zip(outputs, temps, writers):
            try:
                write(tmp)
            except OSError as exc:
                raise fs_error(exc, path, "write the file") from None
    log(f"simulate: {frames['vid'].nunique()} vehicles, {len(frames)} rows -> {out} "
        f"({time.perf_counter() - t0:.1f} s)")
    return meta


def configure_parser(parser) -> None:
    parser.add_argument("--out", required=True, help="output directory (the source layout of `tmmoe data`)")
    parser.add_argument("--minutes", type=float, default=60.0, help="recorded minutes (paper: 60)")
    parser.add_argument("--seed", type=int, default=None, help=f"base seed (default {config.SEED}, env TMMOE_SEED)")


def command(args) -> int:
    simulate(args.out, minutes=args.minutes, seed=args.seed)
    return 0
