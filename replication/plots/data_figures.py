"""Figs. 6 to 9: lane reconstruction, smoothing, road frame and one lane change.

Each function takes a :class:`replication.plots.inputs.DataView` and returns a
matplotlib figure; :mod:`replication.plots.make_figures` saves it.
"""

from __future__ import annotations

import numpy as np

from replication.plots import style
from replication.processing.events import LITERATURE_THRESHOLD


def _vehicle_cloud(view, ax) -> None:
    """The saved sub-sample of all raw vehicle centres, light grey (image metres)."""
    x, y = view.cloud
    ax.scatter(x, y, s=0.8, c="#999999", alpha=0.5, linewidths=0, rasterized=True, label="vehicle centres")


def _image_axes(ax) -> None:
    ax.set_xlabel("image x (m)")
    ax.set_ylabel("image y (m, down)")
    if not ax.yaxis_inverted():
        ax.invert_yaxis()


def fig06_lane_reconstruction(view):
    """Paper Fig. 6: (a) picked marking points, (b) their projection onto the
    outermost line, (c) the reconstructed lines, (d) the lines over the traffic.

    Panels (b) and (c) show the carriageway with the most marking lines, in its
    own frame: distance along the road ``s`` and raw lateral offset.
    """
    road = view.road
    m = view.markings
    name = max(road.names, key=lambda n: (len(road.carriageways[n].line_ids), n))
    c = road.carriageways[name]
    w = c.lane_width
    fig, axes = style.figure(2, 2, width=10.0, height=6.4)
    (a, b), (cc, d) = axes

    _vehicle_cloud(view, a)
    for line_id, pts in m.groupby("line_id", sort=True):
        a.plot(pts["x"], pts["y"], "o", ms=3, label=None)
    _image_axes(a)
    style.panel_label(a, "a", "picked marking points (one colour per line), raw traffic")

    colours = style.pyplot().rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (line_id, k) in enumerate(zip(c.line_ids, c.line_k)):
        pts = m[m["line_id"] == line_id]
        p = pts[["x", "y"]].to_numpy(float)
        s = (p - c.origin) @ c.forward - c.s_start
        off = (p - c.origin) @ c.left
        col = colours[i % len(colours)]
        b.plot(s, off, "x", ms=4, color=col, alpha=0.6, label=f"line {line_id} (k={k})")
        b.plot(s, off - k * w, "o", ms=3, color=col)
    b.plot(c.knots_s - c.s_start, c.knots_edge, "-", color="k", lw=1.5, label="moving average")
    b.set_xlabel("s along the road (m)")
    b.set_ylabel("lateral offset (m)")
    b.legend(ncol=2, loc="best")
    style.panel_label(b, "b", f"{name}: points (x) minus k x {w:.2f} m (measured) = projection (o)")

    for i, (line_id, k) in enumerate(zip(c.line_ids, c.line_k)):
        pts = m[m["line_id"] == line_id]
        p = pts[["x", "y"]].to_numpy(float)
        col = colours[i % len(colours)]
        cc.plot((p - c.origin) @ c.forward - c.s_start, (p - c.origin) @ c.left, "x", ms=4, color=col, alpha=0.6)
        cc.plot(c.knots_s - c.s_start, c.knots_edge + k * w, "-", color=col, label=f"line {line_id}")
    cc.set_xlabel("s along the road (m)")
    cc.set_ylabel("lateral offset (m)")
    cc.legend(ncol=2, loc="best")
    style.panel_label(cc, "c", "reconstructed lines: smoothed outermost line + k x w")

    _vehicle_cloud(view, d)
    for cname in road.names:
        cw = road.carriageways[cname]
        for k in range(cw.n_lanes + 1):
            xy = cw.line_points(k)
            d.plot(xy[:, 0], xy[:, 1], "-", color="k", lw=1.0 if 0 < k < cw.n_lanes else 1.6)
        mid = cw.line_points(0).mean(axis=0) + 0.5 * cw.n_lanes * cw.lane_width * cw.left
        d.annotate("", xy=mid + 60 * cw.forward, xytext=mid - 60 * cw.forward,
                   arrowprops={"arrowstyle": "-|>", "color": style.PREDICTION, "lw": 2.0})
        d.text(*(mid - 90 * cw.forward), cname, color=style.PREDICTION, va="center", ha="center",
               fontweight="bold")
    _image_axes(d)
    style.panel_label(d, "d", "reconstructed lines over the traffic, driving directions")
    fig.tight_layout()
    return fig


def _road_coordinates(view, raw, direction: str):
    c = view.road.carriageways[direction]
    s = c.longitudinal(raw["x"].to_numpy(float), raw["y"].to_numpy(float))
    lat = c.lateral_from_edge(raw["x"].to_numpy(float), raw["y"].to_numpy(float)) - 0.5 * c.n_lanes * c.lane_width
    return s, lat


def fig07_smoothing(view, event=None):
    """Paper Fig. 7: one raw (30 Hz) versus processed (15-frame moving average,
    every 3rd frame, 10 Hz) trajectory: lateral position and both velocities.

    Raw velocities are finite differences of the raw 30 Hz positions (and the
    CitySim ``speed`` column); processed ones are derivatives of the smoothed
    positions, as the processing chain computes them.
    """
    event = view.example_lane_change() if event is None else event
    raw = view.raw_of(event["recording"], event["carId"])
    steps = view.steps_of([(event["recording"], event["carId"])])
    s_raw, lat_raw = _road_coordinates(view, raw, event["direction"])
    t_raw = raw["t"].to_numpy(float)
    t0 = t_raw[0]
    v_lon_raw = np.gradient(s_raw, t_raw)
    v_lat_raw = np.gradient(lat_raw, t_raw)

    fig, axes = style.figure(1, 3, width=10.5, height=3.0)
    a, b, c = axes[0]
    kw_raw = {"color": style.HISTORY, "lw": 0.8, "label": "raw (30 Hz)"}
    kw_new = {"color": style.PREDICTION, "lw": 1.6, "label": "processed (MA 15 frames, 10 Hz)"}
    a.plot(t_raw - t0, lat_raw, **kw_raw)
    a.plot(steps["t"] - t0, steps["lat"], **kw_new)
    a.set_ylabel("lateral position (m, + left)")
    style.panel_label(a, "a", "lateral position")
    b.plot(t_raw - t0, v_lon_raw, **kw_raw)
    b.plot(t_raw - t0, raw["speed"], color="#4c72b0", lw=0.8, ls="--", label="CitySim speed column")
    b.plot(steps["t"] - t0, steps["v_lon"], **kw_new)
    b.set_ylabel("longitudinal velocity (m/s)")
    style.panel_label(b, "b", "longitudinal velocity")
    c.plot(t_raw - t0, v_lat_raw, **kw_raw)
    c.plot(steps["t"] - t0, steps["v_lat"], **kw_new)
    c.set_ylabel("lateral velocity (m/s)")
    style.panel_label(c, "c", "lateral velocity")
    for ax in (a, b, c):
        ax.set_xlabel("time since first frame (s)")
    b.legend(loc="best")
    fig.suptitle(f"vehicle {event['carId']} ({event['intention']}), recording {event['recording']}", fontsize=9)
    fig.tight_layout()
    return fig


def fig08_trajectories(view, vehicles=None):
    """Paper Fig. 8: (a) raw trajectories in image coordinates, (b) the same
    vehicles processed: smoothed, in the road frame with the lateral origin at
    the middle of the carriageway (paper: "all vehicle trajectory origins are
    shifted to the middle lane").
    """
    vehicles = view.example_vehicles() if vehicles is None else vehicles
    keys = list(zip(vehicles["recording"], vehicles["carId"]))
    steps = view.steps_of(keys)
    direction = vehicles["direction"].iloc[0]
    cw = view.road.carriageways[direction]
    fig, axes = style.figure(1, 2, width=10.5, height=3.4)
    a, b = axes[0]
    seen = set()
    for (rec, car), intent in zip(keys, vehicles["intention"]):
        raw = view.raw_of(rec, car)
        label = None if intent in seen else intent
        seen.add(intent)
        # lane keepers wide and underneath, so that lane changers sharing their lane leave them visible
        kw = {"color": style.CLASS_COLOURS[intent], "label": label,
              "lw": 2.4 if intent == "LK" else 0.9, "alpha": 0.55 if intent == "LK" else 1.0,
              "zorder": 1 if intent == "LK" else 2}
        a.plot(raw["x"], raw["y"], "-", **kw)
        st = steps[(steps["recording"] == rec) & (steps["car_id"] == car)]
        b.plot(st["s"], st["lat"], "-", **kw)
    for k in range(cw.n_lanes + 1):
        xy = cw.line_points(k)
        a.plot(xy[:, 0], xy[:, 1], color="k", lw=0.6, ls="-" if k in (0, cw.n_lanes) else "--")
        b.axhline(k * cw.lane_width - 0.5 * cw.n_lanes * cw.lane_width, color="k", lw=0.6,
                  ls="-" if k in (0, cw.n_lanes) else "--")
    _image_axes(a)
    style.panel_label(a, "a", f"raw trajectories (carriageway {direction}), image coordinates")
    b.set_xlabel("longitudinal position s (m)")
    b.set_ylabel("lateral position (m, + left, 0 = middle lane)")
    style.panel_label(b, "b", "processed trajectories, road frame")
    b.legend(loc="best")
    fig.tight_layout()
    return fig


def fig09_lane_change(view, event=None):
    """Paper Fig. 9: one lane change divided into its LCD and LCE stages.

    (a) lateral position of the centre and of the front and rear bounding-box
    corners that touch first and enter last, with the crossed lane boundary; (b) the
    lateral velocity with the LCD threshold. The LCE starts when a front corner
    touches the boundary and ends when both rear corners are across it; the LCD
    starts at the last rising crossing of the threshold before the LCE
    (``replication.processing.events``).
    """
    event = view.example_lane_change() if event is None else event
    st = view.steps_of([(event["recording"], event["carId"])])
    n, w = int(st["n_lanes"].iloc[0]), float(st["lane_width"].iloc[0])
    shift = 0.5 * n * w
    boundary = (max(int(event["from_lane"]), int(event["to_lane"])) - 1) * w - shift
    left = event["intention"] == "LCL"
    # the front corner on the target side touches first; the rear corner on the
    # far side enters last (corners: 1 front-right, 2 rear-right, 3 rear-left, 4 front-left)
    front, rear = ("d_bb4", "d_bb2") if left else ("d_bb1", "d_bb3")
    t0 = float(event["lce_start_s"])
    t = st["t"].to_numpy(float) - t0
    lcd0 = float(event["lcd_start_s"]) - t0
    lce1 = (float(event["lce_end_s"]) if np.isfinite(event["lce_end_s"]) else st["t"].iloc[-1]) - t0

    fig, axes = style.figure(1, 2, width=10.0, height=3.2)
    a, b = axes[0]
    for ax in (a, b):
        ax.axvspan(lcd0, 0.0, color="#f2c14e", alpha=0.35, label=f"LCD ({-lcd0:.1f} s)")
        ax.axvspan(0.0, lce1, color="#78a1bb", alpha=0.35, label=f"LCE ({lce1:.1f} s)")
        ax.set_xlabel("time from LCE start (s)")
    a.plot(t, st["lat"], color=style.TRUTH, label="centre")
    near, far = ("left", "right") if left else ("right", "left")
    a.plot(t, st[front] - shift, color=style.PREDICTION, ls="--", label=f"front {near} corner")
    a.plot(t, st[rear] - shift, color="#4c72b0", ls=":", label=f"rear {far} corner")
    a.axhline(boundary, color="k", lw=1.0, label="crossed lane boundary")
    a.set_ylabel("lateral position (m, + left)")
    style.panel_label(a, "a", "lateral position")
    a.legend(loc="best")
    b.plot(t, st["v_lat"], ".-", ms=2.5, color=style.TRUTH, label="lateral velocity (10 Hz)")
    sign = 1 if left else -1
    b.axhline(sign * LITERATURE_THRESHOLD, color="k", ls="--", lw=0.8,
              label=f"LCD threshold {sign * LITERATURE_THRESHOLD:+.1f} m/s")
    b.set_ylabel("lateral velocity (m/s, + left)")
    style.panel_label(b, "b", "lateral velocity")
    b.legend(loc="best")
    fig.suptitle(f"{event['intention']} of vehicle {event['carId']}, lane {event['from_lane']} -> "
                 f"{event['to_lane']} (lanes counted from the right edge)", fontsize=9)
    fig.tight_layout()
    return fig
