"""How far a profile's runs are, and when they will be done (``tmmoe status``).

    tmmoe status --profile fast --results-dir results

A run is *done* when its result file exists, *running* when its lock
(:mod:`.lock`) has a fresh heartbeat, else *missing* (``partly trained`` when
a checkpoint in ``X.partial/`` waits to be resumed). Counts are given per
table (the Table 2 runs include the full TMMOE runs at 6 s that Table 1 has
too; the total counts each run once).

The ETA comes from the measured wall time of the finished runs
(``X.timing.json``): per model (TMMOE, including its Table 2 variants; LSTM;
the baselines) the seconds of wall time per second of input length D, times
each unfinished run's D (the models' cost grows linearly with the number of
time steps). A running run is charged what is left of its estimate. The sum is
divided by the number of runs that run at a time (the running ones, or
``--workers``). With no finished run of a model yet, the mean rate of the other
models stands in; with none at all there is no ETA. A baselines run is
charged nothing until one has been measured (seconds against minutes).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from replication import profiles
from replication.scheduling import lock, plan


def table_runs(profile: profiles.Profile) -> dict[str, list[plan.RunSpec]]:
    """``{"Table 1": ..., "baselines": ..., "Table 2": ...}``: the runs each table reads."""
    return {"Table 1": plan.table1_runs(profile), "baselines": plan.baseline_runs(profile),
            "Table 2": plan.table2_runs(profile)}


def all_runs(profile: profiles.Profile) -> list[plan.RunSpec]:
    """Every run of the profile once, longest first (the order ``make -j`` and ``tmmoe runs`` use)."""
    seen: dict[str, plan.RunSpec] = {}
    for specs in table_runs(profile).values():
        for s in specs:
            seen.setdefault(s.name, s)
    return sorted(seen.values(), key=plan._cost)


def run_state(spec: plan.RunSpec, results_dir: Path) -> str:
    """``done``, ``running`` or ``missing``."""
    files = spec.files(results_dir)
    if files.result.exists():
        return "done"
    return "running" if lock.is_held(files.lock) else "missing"


def cost_key(spec: plan.RunSpec) -> str:
    return spec.model if spec.kind == "model" else "baselines"


def measured_rates(specs: list[plan.RunSpec], results_dir: Path) -> dict[str, list[float]]:
    """Wall seconds per second of D of the finished runs, by :func:`cost_key`."""
    rates: dict[str, list[float]] = {}
    for s in specs:
        files = s.files(results_dir)
        if not (files.result.exists() and files.timing.exists()):
            continue
        try:
            wall = float(json.loads(files.timing.read_text())["wall_s"])
        except (OSError, ValueError, KeyError, TypeError):
            continue
        rates.setdefault(cost_key(s), []).append(wall / s.duration)
    return rates


def estimate_s(spec: plan.RunSpec, rates: dict[str, list[float]]) -> float | None:
    """Estimated wall time of ``spec`` from ``rates`` (see the module docstring)."""
    own = rates.get(cost_key(spec))
    if own:
        return sum(own) / len(own) * spec.duration
    if spec.kind == "baselines":
        return 0.0       # seconds against the models' minutes: not worth waiting for a measurement
    pool = [r for k, v in rates.items() if k != "baselines" for r in v]
    return sum(pool) / len(pool) * spec.duration if pool else None


def fmt_duration(seconds: float) -> str:
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds} s"
    minutes = seconds // 60
    if minutes < 60:
        return f"{minutes} min {seconds % 60:02d} s"
    hours = minutes // 60
    if hours < 48:
        return f"{hours} h {minutes % 60:02d} min"
    return f"{hours / 24:.1f} days"


def summary(profile: profiles.Profile, results_dir: Path, workers: int | None = None,
            runs: list[plan.RunSpec] | None = None) -> dict:
    """Counts per table and in total, the ETA, and the running runs with their holders.

    ``runs``: the runs counted in the total and the ETA (default every run of the profile).
    """
    results_dir = Path(results_dir)
    every = all_runs(profile)
    runs = every if runs is None else runs
    rates = measured_rates(every, results_dir)
    state = {s.name: run_state(s, results_dir) for s in every}
    tables = {}
    for table, specs in table_runs(profile).items():
        counts = {"done": 0, "running": 0, "missing": 0}
        for s in specs:
            counts[state[s.name]] += 1
        tables[table] = {**counts, "total": len(specs)}
    total = {k: sum(1 for s in runs if state[s.name] == k) for k in ("done", "running", "missing")}
    total["total"] = len(runs)
    now = time.time()
    left, unknown, running = 0.0, 0, []
    for s in runs:
        if state[s.name] == "done":
            continue
        est = estimate_s(s, rates)
        if state[s.name] == "running":
            holder = lock.read_holder(s.files(results_dir).lock) or {}
            elapsed = now - float(holder.get("started") or now)
            running.append({"run": s.name, "holder": lock.describe(holder), "elapsed_s": elapsed})
            if est is not None:
                est = max(0.0, est - elapsed)
        if est is None:
            unknown += 1
        else:
            left += est
    at_once = workers or max(1, total["running"])
    eta = None if unknown else left / at_once
    n_measured = sum(len(v) for v in rates.values())
    partly = [s.name for s in runs if state[s.name] == "missing" and s.files(results_dir).partial.exists()]
    return {"profile": profile.name, "results_dir": str(results_dir), "tables": tables, "total": total,
            "eta_s": eta, "work_left_s": left, "at_once": at_once, "measured_runs": n_measured,
            "unknown_runs": unknown, "running": running, "partly_trained": partly}


def eta_text(s: dict) -> str:
    if s["total"]["done"] == s["total"]["total"]:
        return "all done"
    if s["eta_s"] is None:
        return "ETA unknown until a run of each kind has finished"
    return (f"ETA {fmt_duration(s['eta_s'])} at {s['at_once']} run(s) at a time "
            f"(from the wall time of {s['measured_runs']} finished run(s), scaled by input length)")


def progress_line(s: dict) -> str:
    t = s["total"]
    return f"[{t['done']}/{t['total']}] profile {s['profile']}: {t['running']} running, {t['missing']} missing; {eta_text(s)}"


def report(profile: profiles.Profile, out: str | Path) -> None:
    """After a run of ``tmmoe run`` / ``tmmoe baselines``: one progress line for its profile.

    Only when ``out`` is in a ``RESULTS_DIR/runs/`` directory and is a run of the profile.
    """
    out = Path(out)
    if out.parent.name != "runs":
        return
    if out.stem not in {s.name for s in all_runs(profile)}:
        return
    print(progress_line(summary(profile, out.parent.parent)), flush=True)


def render(s: dict) -> str:
    t = s["total"]
    lines = [f"profile {s['profile']}, results in {s['results_dir']}: {t['done']} of {t['total']} runs done, "
             f"{t['running']} running, {t['missing']} missing"]
    for table, c in s["tables"].items():
        lines.append(f"  {table:<10} {c['done']:>4}/{c['total']:<4} done  {c['running']:>3} running  "
                     f"{c['missing']:>4} missing")
    lines.append(eta_text(s))
    for r in s["running"]:
        lines.append(f"  running: {r['run']} ({r['holder']}, for {fmt_duration(r['elapsed_s'])})")
    if s["partly_trained"]:
        lines.append(f"  partly trained, resumed when run again: {', '.join(s['partly_trained'])}")
    return "\n".join(lines)


def configure_parser(parser: argparse.ArgumentParser) -> None:
    profiles.add_argument(parser)
    parser.add_argument("--results-dir", default=None,
                        help="directory holding runs/ (default: the profile's, RESULTS_DIR if set)")
    parser.add_argument("--workers", type=int, default=None,
                        help="runs at a time for the ETA (default: the runs running now, at least 1)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def command(args: argparse.Namespace) -> int:
    profile = profiles.get_profile(args.profile)
    results_dir = args.results_dir or profiles.default_dir("results", profile)
    s = summary(profile, Path(results_dir), args.workers)
    print(json.dumps(s, indent=2, sort_keys=True) if args.json else render(s))
    return 0
