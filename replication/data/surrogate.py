"""SUMO surrogate of CitySim FreewayB, written in the exact CitySim schema.

The paper (DATASET): FreewayB is "a 680 meters basic freeway segment" with "six
lanes in two directions", "Each lane has a width of 3.75 meters", and "A total
of 5623 vehicle trajectories were extracted from 60 minutes of drone videos"
at 30 Hz. CitySim is distributed on request only, so ``tmmoe simulate``
produces a stand-in that the rest of the package reads through the very same
code path as the real files:

1. **Road.** The real Freeway B road (:mod:`replication.data.freeway_b`,
   from CitySim's own lane outlines): two one-way carriageways of three
   lanes at the lane spacing measured between the real lines (about 3.49 m
   westbound, 3.59 m eastbound), separated by the measured 3 m median. Each
   is five SUMO edges: an upstream approach (vehicles enter
   it at their desired speed and sort themselves into lanes before the
   camera sees them), the 680 m observed segment, a short edge, a 90 m
   bottleneck edge (a variable speed sign) and an exit.
2. **Traffic.** Poisson arrivals per direction, a Florida-freeway vehicle mix
   (cars, SUVs/pickups, single-unit trucks, tractor-trailers) with normal
   desired-speed factors around a 70 mph limit, SUMO's LC2013 lane-change
   model with *continuous* lane changes: ``--lanechange.duration`` plus a
   per-type ``maxSpeedLat`` give lateral motion at a constant lateral speed
   instead of SUMO's default instantaneous jump.
   Drivers come in 8 classes per type (tau, sigma, accel); demand varies in
   2-minute blocks; a bottleneck 60 m beyond the image sends speed waves
   back into it (docs/surrogate.md, "Behaviour that makes prediction hard").
3. **Lateral behaviour.** Every SUMO manoeuvre is re-drawn around its centre
   time with the driver's own duration and a gradual onset
   (:func:`shape_lane_changes`); every vehicle wanders inside its lane
   (:func:`lateral_wander`); a few lane keepers abort an attempt
   (:func:`aborted_changes`).
4. **Sampling.** SUMO counts time in integer milliseconds, so its step is
   33 ms; the floating-car output is interpolated per vehicle onto the exact
   CitySim clock ``frameNum / 30``.
5. **Camera.** The real camera: SUMO's straight road frame (``s`` along
   the median centre line, ``y`` across it) is bent onto the real Freeway B
   centre line in the image (:func:`freeway_b.road_to_image`: the bend the
   outlines show, about 7 m of lateral drift across the image, the paper's
   Fig. 6c "approximate lateral deviation of 8m"); image coordinates have the
   origin top left and y down; pixels are ``PX_PER_FT`` times feet, the scale
   that makes the real centre line 680 m; latitude and longitude come
   from a local equirectangular projection around ``REFERENCE_LATLON``.
6. **Tracking noise.** White Gaussian noise on the centre position and the
   heading of every frame (the drone tracker's error), so that the paper's
   15-frame moving average has something to remove. Bounding boxes, heads
   and tails are built from the noisy centre, the noisy heading and the
   vehicle's length and width (1 front-right, 2 rear-right, 3 rear-left,
   4 front-left).

Outputs in ``--out DIR`` (the source layout of docs/design.md):
``freewayb_surrogate.csv`` (CitySim columns, :data:`CITYSIM_COLUMNS` order),
``lane_markings.csv`` (``lineId,x_ft,y_ft``: the points picked by hand on
the real Freeway B image, ``tmmoe convert-lanes`` of CitySim's lane file) and ``simulation.json`` (every setting).
Same seed, same bytes.
"""

from __future__ import annotations

import contextlib
import errno
import math
import os
import resource
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from replication import config
from replication.data import freeway_b
from replication.errors import InputError
from replication.io import (atomic_path, check_output_dir, check_output_files, fs_error, json_text,
                            remove_created_dirs)

# --- the CitySim schema ----------------------------------------------------
_POINTS = ("carCenter", "head", "tail", "boundingBox1", "boundingBox2", "boundingBox3", "boundingBox4")
CITYSIM_COLUMNS: tuple[str, ...] = (
    ("frameNum", "carId")
    + tuple(f"{p}{a}" for p in _POINTS for a in ("X", "Y"))
    + tuple(f"{p}{a}ft" for p in _POINTS for a in ("X", "Y"))
    + tuple(f"{p}{a}" for p in _POINTS for a in ("Lat", "Lon"))
    + ("speed", "heading", "course", "laneId")
)
"""The 48 columns of a CitySim trajectory file, in the published order."""

TRAJECTORY_FILE = "freewayb_surrogate.csv"
LANE_FILE = "lane_markings.csv"
SETTINGS_FILE = "simulation.json"

# --- camera ----------------------------------------------------------------
PX_PER_FT = freeway_b.px_per_ft()   # ~2.17: the real outlines' centre line is the paper's 680 m
IMAGE_PX = (5120, 2880)          # CitySim FreewayB resolution (width, height)
REFERENCE_LATLON = (28.4419, -81.4431)   # image centre: I-4 near Orlando, Florida
EARTH_RADIUS_M = 6_371_008.8

# --- road --------------------------------------------------------------------
SEGMENT_M = config.PAPER_NUMBERS["segment_length_m"]   # 680 m observed
LANES = config.PAPER_NUMBERS["lanes_per_direction"]    # 3
LANE_W = dict(freeway_b.geometry().lane_width_m)   # measured on the real lines: {"eb": ~3.59, "wb": ~3.49}
MEDIAN_M = freeway_b.geometry().median_m           # measured between the two median edge lines: ~3.05 m
UPSTREAM_M = 650.0               # approach outside the image
DOWNSTREAM_M = 150.0             # exit outside the image
OBS_MARGIN_M = 10.0              # the observed SUMO edge overhangs the image by this at both ends
SPEED_LIMIT_MS = 70 * config.MPH_TO_MS

# --- traffic -----------------------------------------------------------------
DEMAND_VPH = {"eb": 2850.0, "wb": 2700.0}   # both directions 5,550 veh/h entering
WARMUP_S = 150.0                 # simulated before frame 0 so the road is full at frame 0
STEP_S = 0.033                   # SUMO's millisecond clock cannot hold 1/30 s exactly
LANECHANGE_DURATION_S = 5.6      # global continuous-lane-change switch; per type via maxSpeedLat
DEPART_LANE_SHARES = (0.24, 0.35, 0.41)   # entry lanes, SUMO order: right, middle, left (median)

# (id, probability, length m, width m, maxSpeed m/s, speedFactor, maxSpeedLat m/s, accel, decel, tau)
VEHICLE_TYPES: tuple[dict, ...] = (
    dict(id="car", probability=0.52, length=4.7, width=1.85, maxSpeed=45.0,
         speedFactor="normc(0.93,0.09,0.60,1.30)", maxSpeedLat=0.68, accel=2.6, decel=4.5, tau=1.1),
    dict(id="suv", probability=0.31, length=5.3, width=2.00, maxSpeed=45.0,
         speedFactor="normc(0.92,0.09,0.60,1.25)", maxSpeedLat=0.66, accel=2.4, decel=4.5, tau=1.2),
    dict(id="truck", probability=0.07, length=9.5, width=2.50, maxSpeed=31.3,
         speedFactor="normc(0.82,0.07,0.60,1.05)", maxSpeedLat=0.60, accel=1.3, decel=4.0, tau=1.5),
    dict(id="semi", probability=0.10, length=18.0, width=2.60, maxSpeed=29.1,
         speedFactor="normc(0.84,0.06,0.60,1.05)", maxSpeedLat=0.58, accel=1.0, decel=3.5, tau=1.7),
)
LANECHANGE_PARAMS = dict(lcStrategic=1.0, lcSpeedGain=0.07, lcKeepRight=0.56,
                         lcCooperative=1.0, lcAssertive=1.5, lcOvertakeRight=0.0)


# --- heterogeneous drivers (docs/surrogate.md, "Drivers") ----------------------
DRIVER_VARIANTS = 8              # driver classes per vehicle type, equally likely
TAU_MEDIAN_FACTOR = 0.70         # desired time headway: type tau x 0.7 x lognormal(0, 0.35), clipped
TAU_LOG_SD = 0.35
TAU_RANGE_S = (0.45, 2.5)
SIGMA_RANGE = (0.15, 0.65)       # Krauss sigma per driver class, uniform
SIGMA_STEP_S = 0.99              # Krauss dawdling redrawn every 0.99 s (30 SUMO steps), not every step
ACCEL_FACTOR_RANGE = (0.8, 1.2)  # accel of the type times a uniform factor

# --- a downstream bottleneck outside the image (docs/surrogate.md, "Disturbances") ----
BOTTLENECK_OFFSET_M = 60.0       # the bottleneck starts this far beyond the observed edge
BOTTLENECK_MEAN_GAP_S = 150.0    # slow-downs arrive as a Poisson process, mean gap
BOTTLENECK_DURATION_S = (20.0, 50.0)       # each lasts uniform(20, 50) s
BOTTLENECK_SPEED_SHARE = (0.02, 0.30)      # at uniform(2 %, 30 %) of the limit
BOTTLENECK_RAMP_S = 6.0          # the sign lowers (and raises) its limit in three steps over 6 s
DEMAND_BLOCK_S = 120.0           # demand varies in 2-minute blocks ...
DEMAND_BLOCK_CV = 0.20           # ... by a factor of mean 1 and sd 0.20 (normalised per direction)

# --- lateral behaviour (docs/surrogate.md, "Lateral behaviour") ---------------
WANDER_SD_M = 0.20               # in-lane lateral wander (within-drive sd of the lateral position)
WANDER_VEL_SD = 0.05             # its lateral-velocity sd (m/s): natural frequency 0.25 rad/s
WANDER_DAMPING = 0.7             # damping ratio of the second-order wander process
LATERAL_BIAS_SD_M = 0.10         # per-driver mean offset from the lane centre
LC_RAMP = 0.50                   # lateral speed builds up (and dies down) over this share of a change
# lane-change duration = scale x SUMO's W / maxSpeedLat x driver factor (1.38 x 3.75 / 3.54: the narrower real lanes)
LC_DURATION_SCALE = 1.46
LC_DURATION_CV = 0.40            # per-driver lognormal factor, mean 1
LC_DURATION_RANGE_S = (1.5, 13.0)
ABORT_SHARE = 0.05               # aborted attempts per completed lane change
ABORT_AMPLITUDE_M = (0.9, 1.3)   # how far an aborted attempt goes towards the line (centre offset)

# --- measurement error -----------------------------------------------------
POSITION_NOISE_M = 0.03          # tracker error per frame and axis (~0.2 px)
HEADING_NOISE_DEG = 0.3


def sumo_binary(name: str) -> str:
    """Path of a SUMO tool (``sumo``, ``netconvert``) from the eclipse-sumo wheel."""
    try:
        import sumo  # the eclipse-sumo wheel
        home = Path(sumo.SUMO_HOME)
    except ImportError:
        home = Path(os.environ.get("SUMO_HOME", ""))
    exe = home / "bin" / name
    if exe.exists():
        return str(exe)
    found = shutil.which(name)
    if found:
        return found
    raise InputError(f"SUMO tool '{name}' not found", hint="install the eclipse-sumo package (make install)")


def _sumo_env() -> dict:
    env = dict(os.environ)
    try:
        import sumo
        env["SUMO_HOME"] = str(sumo.SUMO_HOME)
    except ImportError:
        pass
    return env


# --- geometry ----------------------------------------------------------------
def image_size_m() -> tuple[float, float]:
    return (IMAGE_PX[0] / PX_PER_FT * config.FT_TO_M, IMAGE_PX[1] / PX_PER_FT * config.FT_TO_M)


def road_to_image(s: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Road frame (``s`` m along the real median centre line from the first picked point, ``y`` m up
    the image) to image metres (X right, Y down): :func:`freeway_b.road_to_image`."""
    return freeway_b.road_to_image(s, y)


def image_to_latlon(X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Local equirectangular projection; image north is up, the centre is the reference."""
    wx, wy = image_size_m()
    lat0, lon0 = REFERENCE_LATLON
    north = wy / 2 - np.asarray(Y)
    east = np.asarray(X) - wx / 2
    lat = lat0 + np.degrees(north / EARTH_RADIUS_M)
    lon = lon0 + np.degrees(east / (EARTH_RADIUS_M * math.cos(math.radians(lat0))))
    return lat, lon


def line_offsets() -> dict[str, float]:
    """Lateral position (road frame, m, y up) of the surrogate's 8 lane lines, top of the image first.

    Westbound (driving -s) lies at y > 0, eastbound (driving +s) at y < 0;
    each carriageway has its outer edge, two dividers and its median edge,
    spaced by its measured lane width.
    """
    half = MEDIAN_M / 2
    ys = [half + k * LANE_W["wb"] for k in range(LANES, -1, -1)] + \
         [-(half + k * LANE_W["eb"]) for k in range(LANES + 1)]
    return {str(i + 1): y for i, y in enumerate(ys)}


def lane_id(direction: np.ndarray, sumo_lane: np.ndarray) -> np.ndarray:
    """CitySim-style laneId 1..6 counted from the top of the image.

    SUMO lane 0 is the rightmost lane in the driving direction: westbound's
    lane 0 is the top lane (1), eastbound's lane 0 the bottom lane (6).
    """
    return np.where(direction == 0, 1 + sumo_lane, 2 * LANES - sumo_lane).astype(np.int64)


# --- SUMO scenario -----------------------------------------------------------
def _write_scenario(work: Path, minutes: float, seed: int) -> dict:
    """Nodes, edges, routes and the fcd filter for one run; returns the SUMO command pieces."""
    half = MEDIAN_M / 2
    a, b = -OBS_MARGIN_M, SEGMENT_M + OBS_MARGIN_M
    up, down = -UPSTREAM_M, SEGMENT_M + DOWNSTREAM_M
    # eastbound runs towards +x, westbound towards -x; each: approach, observed edge, a short
    # edge to the bottleneck, the bottleneck (BOTTLENECK_OFFSET_M beyond the image), an exit
    ne, nw = SEGMENT_M + BOTTLENECK_OFFSET_M, -BOTTLENECK_OFFSET_M
    nodes = {
        "e0": (up, -half), "e1": (a, -half), "e2": (b, -half), "e3": (ne, -half), "e4": (down, -half),
        "e5": (down + 200.0, -half),
        "w0": (down, half), "w1": (b, half), "w2": (a, half), "w3": (nw, half), "w4": (nw - 90.0, half),
        "w5": (up, half),
    }
    edges = [("eb_up", "e0", "e1"), ("eb_obs", "e1", "e2"), ("eb_down", "e2", "e3"),
             ("eb_neck", "e3", "e4"), ("eb_exit", "e4", "e5"),
             ("wb_up", "w0", "w1"), ("wb_obs", "w1", "w2"), ("wb_down", "w2", "w3"),
             ("wb_neck", "w3", "w4"), ("wb_exit", "w4", "w5")]
    (work / "road.nod.xml").write_text(
        "<nodes>\n" + "".join(f'  <node id="{k}" x="{x:.2f}" y="{y:.2f}"/>\n' for k, (x, y) in nodes.items())
        + "</nodes>\n")
    (work / "road.edg.xml").write_text(
        "<edges>\n" + "".join(
            f'  <edge id="{e}" from="{f}" to="{t}" numLanes="{LANES}" speed="{SPEED_LIMIT_MS:.4f}" '
            f'width="{LANE_W[e[:2]]:.4f}" priority="1"/>\n' for e, f, t in edges) + "</edges>\n")
    end = WARMUP_S + 60.0 * minutes
    gen = config.rng("surrogate", "drivers", base=seed)
    drivers = driver_classes(gen)
    lc = " ".join(f'{k}="{v}"' for k, v in LANECHANGE_PARAMS.items())
    vtypes = "".join(
        f'    <vType id="{v["id"]}" probability="{v["probability"]:.6f}" length="{v["length"]}" '
        f'width="{v["width"]}" minGap="2.5" maxSpeed="{v["maxSpeed"]}" speedFactor="{v["speedFactor"]}" '
        f'maxSpeedLat="{v["maxSpeedLat"]}" accel="{v["accel"]:.3f}" decel="{v["decel"]}" tau="{v["tau"]:.3f}" '
        f'sigma="{v["sigma"]:.3f}" sigmaStep="{SIGMA_STEP_S}" laneChangeModel="LC2013" {lc}/>\n'
        for v in drivers)
    blocks = demand_blocks(config.rng("surrogate", "demand", base=seed), end)
    flows = "".join(
        f'  <flow id="{d}{i}_{k}" type="mix" route="{d}" begin="{b0:.3f}" end="{b1:.3f}" '
        f'period="exp({DEMAND_VPH[d] * share * f / 3600.0:.6f})" departLane="{i}" departSpeed="desired" '
        f'departPos="base"/>\n'
        for k, (b0, b1, fac) in enumerate(blocks) for d in ("eb", "wb")
        for i, share in enumerate(DEPART_LANE_SHARES) for f in (fac[d],))
    (work / "traffic.rou.xml").write_text(
        "<routes>\n  <vTypeDistribution id=\"mix\">\n" + vtypes + "  </vTypeDistribution>\n"
        '  <route id="eb" edges="eb_up eb_obs eb_down eb_neck eb_exit"/>\n'
        '  <route id="wb" edges="wb_up wb_obs wb_down wb_neck wb_exit"/>\n' + flows + "</routes>\n")
    events = bottleneck_events(config.rng("surrogate", "bottleneck", base=seed), end)
    vss = "".join(
        f'  <variableSpeedSign id="vss_{d}" lanes="{" ".join(f"{d}_neck_{i}" for i in range(LANES))}">\n'
        + "".join(f'    <step time="{t:.2f}" speed="{v:.3f}"/>\n' for t, v in vss_steps(events[d]))
        + "  </variableSpeedSign>\n" for d in ("eb", "wb"))
    (work / "bottleneck.add.xml").write_text("<additional>\n" + vss + "</additional>\n")
    (work / "observed.txt").write_text("eb_obs wb_obs\n")
    return {"end": end, "drivers": drivers, "bottleneck": events, "demand_blocks": blocks}


def vss_steps(events: list[tuple[float, float, float]]) -> list[tuple[float, float]]:
    """(time, speed) steps of a variable speed sign: each slow-down and its end in 3 ramps over BOTTLENECK_RAMP_S."""
    out = []
    for t0, t1, v in events:
        for k in range(3):
            out.append((t0 + k * BOTTLENECK_RAMP_S / 3, SPEED_LIMIT_MS - (SPEED_LIMIT_MS - v) * (k + 1) / 3))
        for k in range(3):
            out.append((t1 + k * BOTTLENECK_RAMP_S / 3, v + (SPEED_LIMIT_MS - v) * (k + 1) / 3))
    return out


def driver_classes(gen: np.random.Generator) -> list[dict]:
    """``DRIVER_VARIANTS`` SUMO vTypes per vehicle type, with per-class tau, sigma and accel."""
    out = []
    for v in VEHICLE_TYPES:
        taus = np.clip(v["tau"] * TAU_MEDIAN_FACTOR * np.exp(gen.normal(0.0, TAU_LOG_SD, DRIVER_VARIANTS)),
                       *TAU_RANGE_S)
        sigmas = gen.uniform(*SIGMA_RANGE, DRIVER_VARIANTS)
        accels = v["accel"] * gen.uniform(*ACCEL_FACTOR_RANGE, DRIVER_VARIANTS)
        for k in range(DRIVER_VARIANTS):
            out.append({**v, "id": f"{v['id']}.{k}", "base": v["id"], "probability": v["probability"] / DRIVER_VARIANTS,
                        "tau": float(round(taus[k], 3)), "sigma": float(round(sigmas[k], 3)),
                        "accel": float(round(accels[k], 3))})
    return out


def demand_blocks(gen: np.random.Generator, end: float) -> list[tuple[float, float, dict]]:
    """(begin, end, {direction: factor}) blocks of :data:`DEMAND_BLOCK_S`; factors of mean exactly 1."""
    n = max(1, int(math.ceil(end / DEMAND_BLOCK_S)))
    fac = {}
    for d in ("eb", "wb"):
        f = np.clip(1.0 + gen.normal(0.0, DEMAND_BLOCK_CV, n), 0.4, 1.6)
        fac[d] = f / f.mean()
    return [(k * DEMAND_BLOCK_S, min(end, (k + 1) * DEMAND_BLOCK_S), {d: float(fac[d][k]) for d in fac})
            for k in range(n)]


def bottleneck_events(gen: np.random.Generator, end: float) -> dict[str, list[tuple[float, float, float]]]:
    """Per direction, (start, end, speed m/s) of the downstream slow-downs."""
    out = {}
    for d in ("eb", "wb"):
        ev, t = [], float(gen.exponential(BOTTLENECK_MEAN_GAP_S))
        while t < end:
            dur = float(gen.uniform(*BOTTLENECK_DURATION_S))
            v = float(gen.uniform(*BOTTLENECK_SPEED_SHARE)) * SPEED_LIMIT_MS
            ev.append((t, t + dur, v))
            t += dur + BOTTLENECK_RAMP_S + float(gen.exponential(BOTTLENECK_MEAN_GAP_S))
        out[d] = ev
    return out
    return {"end": end}


def run_sumo(work: Path, minutes: float, seed: int) -> tuple[Path, dict]:
    """Build the network and run SUMO; returns the FCD CSV (front-bumper positions) and the scenario."""
    scen = _write_scenario(work, minutes, seed)
    env = _sumo_env()
    net = [sumo_binary("netconvert"), "-n", "road.nod.xml", "-e", "road.edg.xml", "-o", "road.net.xml",
           "--no-internal-links", "--no-turnarounds", "--offset.disable-normalization", "true",
           "--no-warnings"]
    sim = [sumo_binary("sumo"), "-n", "road.net.xml", "-r", "traffic.rou.xml",
           "--seed", str(seed), "--begin", "0", "--end", f"{scen['end']:.3f}",
           "-a", "bottleneck.add.xml",
           "--step-length", f"{STEP_S}", "--lanechange.duration", f"{LANECHANGE_DURATION_S}",
           "--default.speeddev", "0", "--threads", "1",
           "--fcd-output", "fcd.csv", "--fcd-output.filter-edges.input-file", "observed.txt",
           "--fcd-output.attributes", "x,y,angle,speed,lane,type", "--fcd-output.skip-empty",
           "--device.fcd.begin", f"{WARMUP_S - 1.0:.3f}", "--precision", "4",
           "--no-step-log", "--duration-log.disable", "--no-warnings"]
    for cmd, output in ((net, "road.net.xml"), (sim, "fcd.csv")):
        proc = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True)
        if proc.returncode != 0:
            failure = _write_failure(work / output, proc.returncode)
            if failure is not None:
                raise failure
            last = next((line.strip() for line in reversed(proc.stderr.splitlines()) if line.strip()), "no message")
            raise InputError(f"{Path(cmd[0]).name} failed with exit code {proc.returncode} ({last[:300]})",
                             path=work.parent,  # --out: the working directory is removed
                             hint="check the SUMO installation (`make install` installs eclipse-sumo; "
                                  "`tmmoe --version` shows the one in use) and rerun")
    fcd = work / "fcd.csv"
    incomplete = _fcd_incomplete(fcd, scen["end"])
    if incomplete:
        # SUMO exits 0 when it cannot write its output (a full disk): the file just stops
        raise _write_failure(fcd, 0) or OSError(None, f"the file is incomplete ({incomplete})", fcd.name)
    return fcd, scen


def _fcd_incomplete(fcd: Path, end: float) -> str | None:
    """What is missing from SUMO's FCD CSV (no rows, a cut-off last line, the last steps), or None.

    The observed segment is never empty, so the last row is within a second of ``end``.
    """
    try:
        size = fcd.stat().st_size
        with open(fcd, "rb") as fh:
            fh.seek(max(0, size - 4096))
            tail = fh.read()
    except FileNotFoundError:
        return "it is missing"
    if not tail.endswith(b"\n"):
        return "it is empty" if not tail else "its last line is cut off"
    try:
        last = float(tail.rstrip(b"\n").rsplit(b"\n", 1)[-1].split(b";", 1)[0])
    except ValueError:                   # the header alone
        return "it holds no row"
    return None if last >= end - 1.0 else f"it ends at {last:g} s of {end:g} s"


def _write_failure(output: Path, returncode: int) -> OSError | None:
    """Why a SUMO tool could not write ``output`` (a file-size limit, a full disk), or None if not that."""
    limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    try:
        size = output.stat().st_size
    except OSError:
        size = 0
    if returncode == -signal.SIGXFSZ or (limit != resource.RLIM_INFINITY and size >= limit):
        code = errno.EFBIG
    else:
        try:
            st = os.statvfs(output.parent)
        except OSError:
            return None
        free = (st.f_bfree if os.geteuid() == 0 else st.f_bavail) * st.f_frsize
        if free >= 1 << 20 and not (st.f_files and st.f_favail == 0):
            return None
        code = errno.ENOSPC
    return OSError(code, os.strerror(code), output.name)


# --- from SUMO output to CitySim frames ---------------------------------------
def lateral_profile(u: np.ndarray, ramp: float = LC_RAMP) -> np.ndarray:
    """Share of the lateral move done at time share ``u`` of a lane change.

    The lateral speed builds up from 0 along a half cosine over the first
    ``ramp`` share of the manoeuvre, stays constant, and dies down the same
    way over the last ``ramp`` share (:func:`lateral_speed_share`), so the
    onset is gradual (no jump of lateral speed) while the line is crossed at
    a steady speed. ``f(0) = 0``, ``f(1) = 1``, monotone; ``ramp = 0`` is
    SUMO's constant lateral speed.
    """
    u = np.clip(np.asarray(u, float), 0.0, 1.0)
    r = float(ramp)
    if r <= 0:
        return u

    def g(x):          # integral of the unnormalised speed from 0 to x <= 0.5
        return np.where(x < r, x / 2 - r / (2 * np.pi) * np.sin(np.pi * np.minimum(x, r) / r), r / 2 + (x - r))

    total = 1.0 - r
    return np.where(u <= 0.5, g(np.minimum(u, 0.5)), total - g(np.minimum(1.0 - u, 0.5))) / total


def lateral_speed_share(u: np.ndarray, ramp: float = LC_RAMP) -> np.ndarray:
    """Lateral speed at time share ``u`` over the mean lateral speed (derivative of :func:`lateral_profile`)."""
    u = np.clip(np.asarray(u, float), 0.0, 1.0)
    if ramp <= 0:
        return np.ones_like(u)
    x = np.minimum(u, 1.0 - u)
    shape = np.where(x < ramp, (1 - np.cos(np.pi * np.minimum(x, ramp) / ramp)) / 2, 1.0)
    return shape / (1.0 - ramp)


def _vehicle_bounds(vid: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First index, end index and owner (vehicle number) of every sample, for ``vid``-sorted rows."""
    new = np.r_[True, vid[1:] != vid[:-1]]
    starts = np.flatnonzero(new)
    ends = np.r_[starts[1:], len(vid)]
    owner = np.cumsum(new) - 1
    return starts, ends, owner


def shape_lane_changes(vid: np.ndarray, t: np.ndarray, y: np.ndarray,
                       factor: np.ndarray | None = None) -> tuple[np.ndarray, list[dict]]:
    """Replace SUMO's linear lateral ramps by :func:`lateral_profile` of a per-driver duration.

    SUMO's continuous lane change moves ``y`` (road frame; the road runs along
    x) linearly between two lane centres in ``T0 = 3.75 m / maxSpeedLat``;
    lane keepers keep ``y`` exactly. Every run of samples of one vehicle in
    which ``y`` changes is one manoeuvre. It is re-timed around the same
    centre time (the moment SUMO's vehicle is half-way) with duration
    ``T = LC_DURATION_SCALE * T0 * factor[vid]`` (clipped to
    :data:`LC_DURATION_RANGE_S`), the driver's own pace. Runs cut by the first
    or last sample of a vehicle (a change under way where the FCD starts or
    stops) keep SUMO's ramp.

    Inputs sorted by ``vid`` then ``t``; ``factor`` is indexed by ``vid``
    (default 1). Returns the new ``y`` and one dict per re-timed manoeuvre
    (``vid, t_centre, duration, dy``).
    """
    y = np.asarray(y, float).copy()
    same = vid[1:] == vid[:-1]
    moving = same & (np.abs(np.diff(y)) > 1e-6)
    edges = np.diff(np.r_[0, moving.astype(np.int8), 0])
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)   # samples starts..stops
    first = np.r_[True, ~same]
    last = np.r_[~same, True]
    v_start, v_end, owner = _vehicle_bounds(vid)
    corr = np.zeros_like(y)
    done = []
    for j0, j1 in zip(starts, stops):
        if first[j0] or last[j1]:
            continue                                 # cut by the start/end of the FCD
        T0 = t[j1] - t[j0]
        if T0 <= 0:
            continue
        f = 1.0 if factor is None else float(factor[vid[j0]])
        T = float(np.clip(LC_DURATION_SCALE * T0 * f, *LC_DURATION_RANGE_S))
        dy = y[j1] - y[j0]
        tc = 0.5 * (t[j0] + t[j1])
        idx = np.arange(j0, j1 + 1)
        y[idx] = np.where(t[idx] < tc, y[j0], y[j1])          # a step at the centre time ...
        lo, hi = v_start[owner[j0]], v_end[owner[j0]]
        a = lo + int(np.searchsorted(t[lo:hi], tc - T / 2, side="left"))
        b = lo + int(np.searchsorted(t[lo:hi], tc + T / 2, side="right"))
        ii = np.arange(a, b)
        u = (t[ii] - (tc - T / 2)) / T
        corr[ii] += dy * (lateral_profile(u) - (t[ii] >= tc))   # ... smoothed over T
        done.append({"vid": int(vid[j0]), "t_centre": float(tc), "duration": T, "dy": float(dy)})
    return y + corr, done


def ar2_coefficients(dt: float, sd_pos: float = WANDER_SD_M, sd_vel: float = WANDER_VEL_SD,
                     damping: float = WANDER_DAMPING) -> tuple[float, float, float]:
    """AR(2) ``x_k = a1 x_(k-1) + a2 x_(k-2) + e_k`` of a damped oscillator sampled every ``dt``.

    The continuous process ``x'' + 2 z w x' + w^2 x = noise`` with
    ``w = sd_vel / sd_pos`` has stationary sd ``sd_pos`` of the position and
    ``sd_vel`` of its rate. Returns ``(a1, a2, sd_e)``: ``sd_e`` gives the
    stationary position sd ``sd_pos``.
    """
    w = sd_vel / sd_pos
    z = damping
    r = math.exp(-z * w * dt)
    theta = w * math.sqrt(max(1.0 - z * z, 1e-12)) * dt
    a1, a2 = 2.0 * r * math.cos(theta), -r * r
    var_unit = (1.0 - a2) / ((1.0 + a2) * ((1.0 - a2) ** 2 - a1 ** 2))
    return a1, a2, sd_pos / math.sqrt(var_unit)


def lateral_wander(n: np.ndarray, dt: float, scale: np.ndarray, gen: np.random.Generator) -> np.ndarray:
    """Concatenated stationary in-lane wander of vehicles with ``n[i]`` samples each (m).

    Each vehicle: a per-driver mean offset ``N(0, LATERAL_BIAS_SD_M)`` plus
    the AR(2) wander of :func:`ar2_coefficients`, both times ``scale[i]``
    (narrower margins for wide vehicles). The AR(2) starts from its
    stationary state (a burn-in of three time constants is discarded).
    """
    from scipy.signal import lfilter

    a1, a2, sd_e = ar2_coefficients(dt)
    w = WANDER_VEL_SD / WANDER_SD_M
    burn = int(math.ceil(3.0 / (WANDER_DAMPING * w) / dt))
    out = []
    for k, m in enumerate(np.asarray(n, int)):
        e = gen.normal(0.0, sd_e, m + burn)
        x = lfilter([1.0], [1.0, -a1, -a2], e)[burn:]
        out.append(scale[k] * (x + gen.normal(0.0, LATERAL_BIAS_SD_M)))
    return np.concatenate(out) if out else np.zeros(0)


def aborted_changes(vid: np.ndarray, t: np.ndarray, lane: np.ndarray, direction: np.ndarray,
                    changers: set, n_changes: int, duration0: np.ndarray, factor: np.ndarray,
                    gen: np.random.Generator) -> tuple[np.ndarray, list[dict]]:
    """Lateral excursions of aborted lane changes: towards a lane line and back (m, to add to ``y``).

    Vehicles without a manoeuvre are eligible if they are recorded for the
    attempt plus 2 s; each is chosen with probability ``ABORT_SHARE *
    n_changes / eligible`` (so there are about ``ABORT_SHARE`` aborted per
    completed change). An attempt goes towards an adjacent lane (either if
    both exist) by ``A ~ uniform(ABORT_AMPLITUDE_M)`` with the lateral speed
    profile ``A (1 - cos 2 pi u) / 2`` over the driver's lane-change
    duration, starting at a uniform time. The centre stays in its lane.
    """
    v_start, v_end, _ = _vehicle_bounds(vid)
    add = np.zeros(len(vid))
    n_veh = len(v_start)
    draws = gen.uniform(size=(n_veh, 4))            # select, side, amplitude, start: same draws whatever happens
    T = np.clip(LC_DURATION_SCALE * duration0 * factor[vid[v_start]], *LC_DURATION_RANGE_S)
    span = t[v_end - 1] - t[v_start]
    eligible = np.array([int(vid[a]) not in changers for a in v_start]) & (span > T + 2.0)
    p = min(1.0, ABORT_SHARE * n_changes / max(int(eligible.sum()), 1))
    done = []
    for k in np.flatnonzero(eligible & (draws[:, 0] < p)):
        a, b = v_start[k], v_end[k]
        ln = int(lane[a])
        left = ln < LANES - 1
        right = ln > 0
        side = 1.0 if (left and (not right or draws[k, 1] < 0.5)) else -1.0
        sign = side * (1.0 if direction[a] == 1 else -1.0)     # the driver's left is +y eastbound
        amp = ABORT_AMPLITUDE_M[0] + draws[k, 2] * (ABORT_AMPLITUDE_M[1] - ABORT_AMPLITUDE_M[0])
        t0 = t[a] + 1.0 + draws[k, 3] * (span[k] - T[k] - 2.0)
        u = np.clip((t[a:b] - t0) / T[k], 0.0, 1.0)
        add[a:b] = sign * amp * (1 - np.cos(2 * np.pi * u)) / 2
        done.append({"vid": int(vid[a]), "t_start": float(t0), "duration": float(T[k]), "amplitude": float(amp),
                     "side": "left" if side > 0 else "right"})
    return add, done


def course_angle(vid: np.ndarray, t: np.ndarray, y: np.ndarray, speed: np.ndarray,
                 direction: np.ndarray) -> np.ndarray:
    """SUMO angle (degrees clockwise from road +y) from the lateral rate of ``y`` and the speed."""
    same = vid[1:] == vid[:-1]
    rate = np.where(same, np.diff(y) / np.maximum(np.diff(t), 1e-9), 0.0)
    back = np.r_[0.0, rate]             # rate over the interval before each sample
    fwd = np.r_[rate, 0.0]              # ... and after it
    has_back = np.r_[False, same]
    has_fwd = np.r_[same, False]
    v_lat = np.where(has_back & has_fwd, 0.5 * (back + fwd), np.where(has_back, back, fwd))
    v_lon = np.where(direction == 1, 1.0, -1.0) * np.maximum(speed, 1e-3)
    return np.degrees(np.arctan2(v_lon, v_lat)) % 360.0


def _base_type(name: str) -> str:
    return name.split(".", 1)[0]


def fcd_to_frames(fcd_csv: Path, minutes: float, seed: int = config.SEED) -> pd.DataFrame:
    """Per-vehicle interpolation of the SUMO FCD onto the 30 Hz CitySim clock.

    Returns one row per (vehicle, frame) with the vehicle centre in the road
    frame (``s`` m along +x, ``y`` m up), course angle in the road frame
    (``angle``, SUMO convention: degrees clockwise from +y), ``speed`` (m/s),
    ``direction`` (0 westbound, 1 eastbound), ``sumo_lane``, ``type``,
    ``frame`` and ``vid`` (order of first appearance), restricted to frames
    whose centre lies on the observed 680 m.
    """
    cat = {"vehicle_id": "category", "vehicle_lane": "category", "vehicle_type": "category"}
    raw = pd.read_csv(fcd_csv, sep=";", dtype=cat)
    raw = raw.dropna(subset=["vehicle_id"])
    raw.columns = [c.split("_", 1)[1] if "_" in c else c for c in raw.columns]
    lane_cats = list(raw["lane"].cat.categories)            # e.g. "eb_obs_2"
    codes = raw["lane"].cat.codes.to_numpy()
    raw["lane_idx"] = np.array([int(c.rsplit("_", 1)[1]) for c in lane_cats], dtype=np.int64)[codes]
    raw["dir"] = np.array([c.startswith("eb") for c in lane_cats], dtype=np.int64)[codes]
    raw["t_ms"] = np.rint(raw["time"].to_numpy() * 1000).astype(np.int64)
    raw["id"] = raw["id"].cat.codes.to_numpy()
    raw = raw.sort_values(["id", "t_ms"], kind="stable").reset_index(drop=True)
    type_cats = list(raw["type"].cat.categories)
    base = np.array([_base_type(k) for k in type_cats], dtype=object)[raw["type"].cat.codes.to_numpy()]
    raw["type"] = base
    vid = raw["id"].to_numpy()
    t_s = raw["t_ms"].to_numpy() / 1000.0
    n_ids = int(vid.max()) + 1 if len(vid) else 0
    gen = config.rng("surrogate", "lateral", base=seed)
    # per-driver lane-change pace: lognormal factor of mean 1 and cv LC_DURATION_CV
    sig = math.sqrt(math.log(1.0 + LC_DURATION_CV ** 2))
    factor = np.exp(gen.normal(-0.5 * sig * sig, sig, n_ids))
    y, manoeuvres = shape_lane_changes(vid, t_s, raw["y"].to_numpy(), factor)
    v_start, v_end, _ = _vehicle_bounds(vid)
    dims = {v["id"]: v for v in VEHICLE_TYPES}
    vtype = raw["type"].to_numpy()[v_start]
    width = np.array([dims[k]["width"] for k in vtype])
    lane_w = np.where(raw["dir"].to_numpy()[v_start] == 1, LANE_W["eb"], LANE_W["wb"])
    scale = np.minimum(1.0, (lane_w - width) / (lane_w - dims["car"]["width"]))
    y = y + lateral_wander(v_end - v_start, STEP_S, scale, gen)
    duration0 = np.array([w / dims[k]["maxSpeedLat"] for w, k in zip(lane_w, vtype)])
    changers = {m["vid"] for m in manoeuvres}
    moved = np.flatnonzero(np.r_[False, (vid[1:] == vid[:-1]) & (np.abs(np.diff(raw["y"].to_numpy())) > 1e-6)])
    changers |= set(vid[moved].tolist())
    excursion, aborted = aborted_changes(vid, t_s, raw["lane_idx"].to_numpy(), raw["dir"].to_numpy(), changers,
                                         len(manoeuvres), duration0, factor, gen)
    y = y + excursion
    angle = course_angle(vid, t_s, y, raw["speed"].to_numpy(), raw["dir"].to_numpy())
    raw["angle"] = angle
    lengths = {v["id"]: v["length"] for v in VEHICLE_TYPES}
    length = np.array([lengths[k] for k in raw["type"].to_numpy()])
    ang = np.radians(angle)
    # FCD positions are the front bumper; the tracked point is the box centre.
    raw["cx"] = raw["x"].to_numpy() - 0.5 * length * np.sin(ang)
    raw["cy"] = y - 0.5 * length * np.cos(ang)

    n_frames = int(round(minutes * 60 * config.FPS))
    out = []
    ids = raw["id"].to_numpy()
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
    ends = np.r_[starts[1:], len(ids)]
    t_all = (raw["t_ms"].to_numpy() / 1000.0) - WARMUP_S
    cols = {k: raw[k].to_numpy() for k in ("cx", "cy", "angle", "speed", "lane_idx", "dir")}
    types = raw["type"].astype(str).to_numpy()
    first_t = []
    for i0, i1 in zip(starts, ends):
        t = t_all[i0:i1]
        if i1 - i0 < 2:
            continue
        f0 = max(0, math.ceil(t[0] * config.FPS - 1e-9))
        f1 = min(n_frames - 1, math.floor(t[-1] * config.FPS + 1e-9))
        if f1 <= f0:
            continue
        frames = np.arange(f0, f1 + 1)
        tf = frames / config.FPS
        cx = np.interp(tf, t, cols["cx"][i0:i1])
        cy = np.interp(tf, t, cols["cy"][i0:i1])
        angle = np.interp(tf, t, np.degrees(np.unwrap(np.radians(cols["angle"][i0:i1])))) % 360.0
        speed = np.interp(tf, t, cols["speed"][i0:i1])
        j = np.clip(np.searchsorted(t, tf, side="right") - 1, 0, i1 - i0 - 1)   # lane of the last sample
        lane = cols["lane_idx"][i0:i1][j]
        keep = (cx >= 0.0) & (cx <= SEGMENT_M)
        if keep.sum() < 2:
            continue
        out.append(pd.DataFrame({
            "frame": frames[keep], "s": cx[keep], "y": cy[keep], "angle": angle[keep], "speed": speed[keep],
            "sumo_lane": lane[keep], "direction": cols["dir"][i0], "type": types[i0]}))
        first_t.append(frames[keep][0])
    if not out:
        return pd.DataFrame(columns=["frame", "s", "y", "angle", "speed", "sumo_lane", "direction", "type", "vid"])
    # carId in order of first appearance in the image (then by SUMO order for ties)
    order = np.argsort(np.asarray(first_t), kind="stable")
    for vid, k in enumerate(order, start=1):
        out[k]["vid"] = vid
    result = pd.concat([out[k] for k in order], ignore_index=True)
    durations = np.array([m["duration"] for m in manoeuvres])
    result.attrs["lateral"] = {
        "lane_changes_retimed": len(manoeuvres),
        "lane_change_duration_s": _summary(durations),
        "aborted_lane_changes": len(aborted),
        "aborted_duration_s": _summary(np.array([a["duration"] for a in aborted])),
        "aborted_amplitude_m": _summary(np.array([a["amplitude"] for a in aborted])),
    }
    return result


def _summary(x: np.ndarray) -> dict:
    if len(x) == 0:
        return {"n": 0}
    return {"n": int(len(x)), "mean": round(float(x.mean()), 3), "sd": round(float(x.std(ddof=1)) if len(x) > 1 else 0.0, 3),
            "min": round(float(x.min()), 3), "max": round(float(x.max()), 3)}


def frames_to_citysim(frames: pd.DataFrame, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """CitySim columns (pixels, feet, lat/lon, mph, degrees) with tracking noise."""
    codes, names = pd.factorize(frames["type"])
    dims = {v["id"]: (v["length"], v["width"]) for v in VEHICLE_TYPES}
    L = np.array([dims[k][0] for k in names], dtype=float)[codes]
    W = np.array([dims[k][1] for k in names], dtype=float)[codes]
    n = len(frames)
    X, Y = road_to_image(frames["s"].to_numpy(), frames["y"].to_numpy())
    X = X + rng.normal(0.0, POSITION_NOISE_M, n)
    Y = Y + rng.normal(0.0, POSITION_NOISE_M, n)
    road = freeway_b.course_deg(frames["s"].to_numpy())     # the real road's own direction at s
    # SUMO angle: clockwise from road +y; course: from image +x towards image +y (down).
    course = (frames["angle"].to_numpy() - 90.0 + road + rng.normal(0.0, HEADING_NOISE_DEG, n)) % 360.0
    heading = (course + 90.0) % 360.0          # image north is up
    c = np.radians(course)
    fx, fy = np.cos(c), np.sin(c)              # forward, image axes
    rx, ry = -fy, fx                           # vehicle's right, image axes (y down)
    pts = {
        "carCenter": (X, Y),
        "head": (X + fx * L / 2, Y + fy * L / 2),
        "tail": (X - fx * L / 2, Y - fy * L / 2),
        "boundingBox1": (X + fx * L / 2 + rx * W / 2, Y + fy * L / 2 + ry * W / 2),
        "boundingBox2": (X - fx * L / 2 + rx * W / 2, Y - fy * L / 2 + ry * W / 2),
        "boundingBox3": (X - fx * L / 2 - rx * W / 2, Y - fy * L / 2 - ry * W / 2),
        "boundingBox4": (X + fx * L / 2 - rx * W / 2, Y + fy * L / 2 - ry * W / 2),
    }
    cols: dict[str, np.ndarray] = {
        "frameNum": frames["frame"].to_numpy(np.int64), "carId": frames["vid"].to_numpy(np.int64)}
    m_to_ft = 1.0 / config.FT_TO_M
    for p, (px, py) in pts.items():
        cols[f"{p}X"], cols[f"{p}Y"] = px * m_to_ft * PX_PER_FT, py * m_to_ft * PX_PER_FT
    for p, (px, py) in pts.items():
        cols[f"{p}Xft"], cols[f"{p}Yft"] = px * m_to_ft, py * m_to_ft
    for p, (px, py) in pts.items():
        cols[f"{p}Lat"], cols[f"{p}Lon"] = image_to_latlon(px, py)
    cols["speed"] = frames["speed"].to_numpy() / config.MPH_TO_MS
    cols["heading"] = heading
    cols["course"] = course
    cols["laneId"] = lane_id(frames["direction"].to_numpy(), frames["sumo_lane"].to_numpy())
    return {k: cols[k] for k in CITYSIM_COLUMNS}


def lane_markings() -> pd.DataFrame:
    """The points picked by hand on the real Freeway B image (image feet at :data:`PX_PER_FT`)."""
    return freeway_b.markings()


# --- a fast, exact, deterministic CSV writer ---------------------------------
_DECIMALS = {"frameNum": 0, "carId": 0, "laneId": 0, "speed": 3, "heading": 3, "course": 3}


def _decimals(col: str) -> int:
    if col in _DECIMALS:
        return _DECIMALS[col]
    return 8 if col.endswith(("Lat", "Lon")) else 3


def _fixed_point_width(k: np.ndarray, decimals: int) -> int:
    """Characters needed for the scaled integers ``k``: sign, integer digits, "." and decimals."""
    top = int(np.abs(k).max(initial=0)) // 10 ** decimals
    n_int = len(str(top))
    return 1 + n_int + (decimals + 1 if decimals else 0)


def _fixed_point_bytes(k: np.ndarray, decimals: int, out: np.ndarray) -> None:
    """Right-aligned ASCII of ``k / 10**decimals`` into the zeroed uint8 view ``out`` (n, width).

    Zero bytes pad the left; removing them row-major gives the text.
    """
    neg = k < 0
    ip, fp = np.divmod(np.abs(k), 10 ** decimals)
    if ip.size and ip.max() < 2**31 and 10 ** decimals < 2**31:
        ip, fp = ip.astype(np.int32), fp.astype(np.int32)   # twice as fast to divide
    col = out.shape[1] - 1
    if decimals:
        for _ in range(decimals):                       # fraction digits, right to left
            fp, digit = np.divmod(fp, 10)
            out[:, col] = 48 + digit
            col -= 1
        out[:, col] = 46                                # "."
        col -= 1
    ip, digit = np.divmod(ip, 10)                       # the units digit is always written
    out[:, col] = 48 + digit
    col -= 1
    signed = ~neg
    while col >= 0:
        more = ip > 0
        ip, digit = np.divmod(ip, 10)
        sign_here = ~more & ~signed                     # a negative number's digits just ended
        out[:, col] = np.where(more, 48 + digit, np.where(sign_here, 45, 0))
        signed |= sign_here
        col -= 1


def write_citysim_csv(path: Path, cols: dict[str, np.ndarray], chunk: int = 100_000) -> Path:
    """Write CitySim columns as CSV (header, then fixed decimals per column), atomically.

    A vectorised fixed-point formatter: each chunk of rows becomes one
    right-aligned byte matrix whose padding is dropped; about 10x faster than
    ``DataFrame.to_csv`` and byte-identical for identical input.
    """
    with atomic_path(path) as tmp:
        _write_citysim_file(tmp, cols, chunk)
    return Path(path)


def _write_citysim_file(path: Path, cols: dict[str, np.ndarray], chunk: int = 100_000) -> None:
    """The body of :func:`write_citysim_csv`, written to ``path`` directly."""
    names = list(cols)
    n = len(cols[names[0]])
    with open(path, "wb") as fh:
        fh.write((",".join(names) + "\n").encode())
        for a in range(0, n, chunk):
            b = min(n, a + chunk)
            scaled = []
            for name in names:
                d = _decimals(name)
                k = np.rint(np.asarray(cols[name][a:b], dtype=np.float64) * 10.0 ** d).astype(np.int64)
                scaled.append((k, d, _fixed_point_width(k, d)))
            block = np.zeros((b - a, sum(w for *_, w in scaled) + len(names)), dtype=np.uint8)
            pos = 0
            for i, (k, d, w) in enumerate(scaled):
                _fixed_point_bytes(k, d, block[:, pos:pos + w])
                pos += w
                block[:, pos] = 10 if i == len(names) - 1 else 44
                pos += 1
            fh.write(block[block != 0].tobytes())


# --- the command ---------------------------------------------------------------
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
