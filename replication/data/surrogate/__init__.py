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

The steps live in one module each:

* :mod:`~replication.data.surrogate.scenario`: road, traffic, drivers and the bottleneck (1, 2);
* :mod:`~replication.data.surrogate.sumo`: running SUMO on it and checking its output;
* :mod:`~replication.data.surrogate.behaviour`: lateral behaviour and the 30 Hz sampling (3, 4);
* :mod:`~replication.data.surrogate.camera`: the camera and the tracking noise (5, 6);
* :mod:`~replication.data.surrogate.writer`: the CitySim schema and its CSV writer;
* :mod:`~replication.data.surrogate.simulation`: :func:`simulate` and ``tmmoe simulate``.
"""

from replication.data.surrogate.behaviour import (ABORT_AMPLITUDE_M, ABORT_SHARE, LATERAL_BIAS_SD_M, LC_DURATION_CV,
                                                  LC_DURATION_RANGE_S, LC_DURATION_SCALE, LC_RAMP, WANDER_DAMPING,
                                                  WANDER_SD_M, WANDER_VEL_SD, aborted_changes, course_angle,
                                                  fcd_to_frames, lateral_profile, lateral_speed_share,
                                                  lateral_wander, shape_lane_changes)
from replication.data.surrogate.camera import (HEADING_NOISE_DEG, IMAGE_PX, POSITION_NOISE_M, PX_PER_FT,
                                               REFERENCE_LATLON, frames_to_citysim, image_size_m, image_to_latlon,
                                               lane_id, lane_markings, road_to_image)
from replication.data.surrogate.scenario import (DEMAND_VPH, DRIVER_VARIANTS, LANE_W, LANES, MEDIAN_M, SEGMENT_M,
                                                 SPEED_LIMIT_MS, STEP_S, VEHICLE_TYPES, WARMUP_S, line_offsets)
from replication.data.surrogate.simulation import command, configure_parser, settings, simulate
from replication.data.surrogate.writer import (CITYSIM_COLUMNS, LANE_FILE, SETTINGS_FILE, TRAJECTORY_FILE,
                                               write_citysim_csv)

__all__ = [
    "ABORT_AMPLITUDE_M", "ABORT_SHARE", "CITYSIM_COLUMNS", "DEMAND_VPH", "DRIVER_VARIANTS", "HEADING_NOISE_DEG",
    "IMAGE_PX", "LANES", "LANE_FILE", "LANE_W", "LATERAL_BIAS_SD_M", "LC_DURATION_CV", "LC_DURATION_RANGE_S",
    "LC_DURATION_SCALE", "LC_RAMP", "MEDIAN_M", "POSITION_NOISE_M", "PX_PER_FT", "REFERENCE_LATLON", "SEGMENT_M",
    "SETTINGS_FILE", "SPEED_LIMIT_MS", "STEP_S", "TRAJECTORY_FILE", "VEHICLE_TYPES", "WANDER_DAMPING", "WANDER_SD_M",
    "WANDER_VEL_SD", "WARMUP_S", "aborted_changes", "command", "configure_parser", "course_angle", "fcd_to_frames",
    "frames_to_citysim", "image_size_m", "image_to_latlon", "lane_id", "lane_markings", "lateral_profile",
    "lateral_speed_share", "lateral_wander", "line_offsets", "road_to_image", "settings", "shape_lane_changes",
    "simulate", "write_citysim_csv",
]
