"""The SUMO scenario of the surrogate: road, traffic, drivers and the bottleneck (steps 1 and 2).

The real Freeway B road (:mod:`replication.data.freeway_b`) as two one-way carriageways of
five SUMO edges each, Poisson demand in 2-minute blocks, a Florida-freeway vehicle mix,
8 driver classes per vehicle type, and a variable speed sign 60 m beyond the image;
:func:`write_scenario` writes the network and route files SUMO runs
(docs/surrogate.md: "Drivers", "Disturbances").
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from replication import config, paper
from replication.data import freeway_b

# --- road --------------------------------------------------------------------
SEGMENT_M = paper.DATASET["segment_length_m"]   # 680 m observed
LANES = paper.DATASET["lanes_per_direction"]    # 3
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
def write_scenario(work: Path, minutes: float, seed: int) -> dict:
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
