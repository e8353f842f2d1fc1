"""Scaling of ``tmmoe runs --engine ray`` on this machine: 1 and 2 single-thread workers, back to back.

Not a test (pytest does not collect it); run by hand, with ``ray`` installed:

    nice -n 15 .venv/bin/python tests/cluster_bench.py --match 'lstm_6s_*' --out /tmp/cluster_bench.json

For each worker count a fresh local Ray cluster (loopback, small object
store) runs the same slice of the smoke profile from an empty results
directory on the same synthetic samples; the runs are the real ``tmmoe run``
processes. Reported: the cluster's start time, the slice's wall time, the
speedup, the mean wall time of a run measured inside its task, and Ray's
overhead per task, both as the round trip of an empty task and as
``(wall x workers - sum of run walls) / runs``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
os.environ["PYTHONHASHSEED"] = "0"

from protocol_fixtures import make_data_dir  # noqa: E402
from replication import profiles  # noqa: E402
from replication.scheduling import engine


def _noop():
    return 0


def one(ray, workers: int, match: list[str], data: Path, base: Path, noop_tasks: int) -> dict:
    results = base / f"results-{workers}"
    shutil.rmtree(results, ignore_errors=True)
    t0 = time.perf_counter()
    ray.init(address="local", num_cpus=workers, include_dashboard=False, object_store_memory=80 * 2 ** 20,
             _node_ip_address="127.0.0.1", log_to_driver=False)
    start_s = time.perf_counter() - t0
    try:
        noop = ray.remote(_noop).options(num_cpus=1)
        ray.get(noop.remote())                       # a worker process exists
        rt = []
        for _ in range(noop_tasks):
            t = time.perf_counter()
            ray.get(noop.remote())
            rt.append(time.perf_counter() - t)
        profile = profiles.get_profile("smoke")
        specs = engine.selected_runs(profile, None, match)
        runner = engine.Runner(profile, results, data, workers, specs)
        t = time.perf_counter()
        engine.run_ray(runner, specs, ray, 0.0)
        wall = time.perf_counter() - t
    finally:
        ray.shutdown()
    assert not runner.failed and len(runner.ran) == len(specs), (runner.failed, runner.ran)
    train_walls = [json.loads(s.files(results).timing.read_text())["wall_s"] for s in specs]
    proc_walls = list(runner.walls.values())   # each run's process as its task saw it (python start, imports, run)
    return {"workers": workers, "runs": len(specs), "cluster_start_s": round(start_s, 2),
            "wall_s": round(wall, 2), "run_process_wall_s_mean": round(statistics.mean(proc_walls), 2),
            "run_train_wall_s_mean": round(statistics.mean(train_walls), 2),
            "noop_task_roundtrip_ms_median": round(1000 * statistics.median(rt), 2),
            "overhead_per_task_s": round((wall * workers - sum(proc_walls)) / len(specs), 2),
            "load_average_after": [round(x, 2) for x in os.getloadavg()]}


# --- projection of the paper profile (docs/performance.md) -----------------------------
# Per-run costs come from the `fast` runs that `make table1` trained on this machine (one thread
# each, two at a time): the median epoch wall time of each (model, D), per window it handled.
SAMPLES = {3: 38571, 6: 31882, 9: 25454}                   # windows of the 60-minute surrogate (data/)
EVAL_COST = 1 / 3   # evaluating a window costs about a third of training on it (forward vs forward + backward)


def seconds_per_window(results_dir: Path) -> dict[tuple[str, int], float]:
    """Training seconds per window of each (model, D), from the fast runs' timing and result files."""
    out: dict[tuple[str, int], list[float]] = {}
    for timing in sorted(p for m in ("tmmoe", "lstm") for p in (results_dir / "runs").glob(f"{m}_*s_*_f0.timing.json")):
        result = json.loads(timing.with_name(timing.name.replace(".timing.json", ".json")).read_text())
        run, data = result["run"], result["data"]
        epoch = statistics.median(json.loads(timing.read_text())["epoch_s"][1:] or [float("nan")])
        out.setdefault((run["model"], run["duration"]), []).append(
            epoch / (data["n_fit"] + EVAL_COST * data["n_val"]))
    return {k: statistics.median(v) for k, v in out.items()}


def paper_run_seconds(model: str, d: int, per_window: dict, epochs: int = 200, folds: int = 10) -> float:
    """One paper-profile run: per epoch 72 % of the windows train, 8 % validate and 20 % (test) are
    evaluated (the paper's per-epoch test losses)."""
    n = SAMPLES[d]
    return epochs * per_window[(model, d)] * n * ((1 - 1 / folds) * 0.8 + EVAL_COST * (0.8 / folds + 0.2))


def paper_runs(per_window: dict) -> list[float]:
    """Seconds of every model run of the paper profile (Table 1 both splits, Table 2 drops)."""
    p = profiles.PAPER
    costs = [paper_run_seconds(m, d, per_window)
             for d in p.durations for m in p.models for _ in p.splits for _ in p.fold_ids]
    costs += [paper_run_seconds("tmmoe", 6, per_window)
              for _ in profiles.DROPS for _ in p.table2_splits for _ in p.fold_ids]
    return costs


def makespan(costs: list[float], slots: int, overhead_s: float = 0.0) -> float:
    """Longest-first list scheduling of ``costs`` on ``slots`` identical slots (what Ray's FIFO
    queue of longest-first tasks does), plus ``overhead_s`` per task."""
    import heapq

    heap = [0.0] * slots
    for c in sorted(costs, reverse=True):
        heapq.heappush(heap, heapq.heappop(heap) + c + overhead_s)
    return max(heap)


RUNS_PER_MACHINE = 2  # one-thread runs side by side on a 2-core machine, as `make table1` runs them


def projection(costs: list[float], overhead_s: float) -> list[dict]:
    """Wall time of the paper profile on N such machines, longest run first."""
    return [{"machines": n, "wall_h": round(makespan(costs, RUNS_PER_MACHINE * n, overhead_s) / 3600, 1)}
            for n in (1, 2, 4, 8, 16, 32, 80)]


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--project", action="store_true", help="print the paper-profile projection only")
    parser.add_argument("--results-dir", type=Path, default=Path("results"),
                        help="the fast profile's results (its runs' timing files), for --project")
    parser.add_argument("--match", action="append", default=None)
    parser.add_argument("--out", default=None)
    parser.add_argument("--noop-tasks", type=int, default=20)
    parser.add_argument("--repeat", type=int, default=1, help="alternate 1 and 2 workers this many times")
    args = parser.parse_args()
    if args.project:
        per_window = seconds_per_window(args.results_dir)
        costs = paper_runs(per_window)
        print(json.dumps({"ms_per_training_window": {f"{m} {d}s": round(1000 * v, 3)
                                                     for (m, d), v in sorted(per_window.items())},
                          "runs": len(costs), "run_hours": round(sum(costs) / 3600, 1),
                          "per_run_h": {f"{m} {d}s": round(paper_run_seconds(m, d, per_window) / 3600, 2)
                                        for m in ("tmmoe", "lstm") for d in (3, 6, 9)},
                          "projection": projection(costs, 0.0)}, indent=2))
        return 0
    import ray

    base = Path(tempfile.mkdtemp(prefix="cluster-bench-"))
    data = make_data_dir(base / "data", durations=(6,), n_vehicles=30, windows=8)
    rows = []
    for _ in range(args.repeat):
        for workers in (1, 2):
            rows.append(one(ray, workers, args.match or ["lstm_6s_*"], data, base, args.noop_tasks))
            print(json.dumps(rows[-1]), flush=True)
    for i, r in enumerate(rows):   # against the 1-worker case measured just before
        r["speedup_vs_1"] = round(rows[i - i % 2]["wall_s"] / r["wall_s"], 3)
    out = {"load_average": os.getloadavg(), "rows": rows, "match": args.match or ["lstm_6s_*"],
           "date": time.strftime("%Y-%m-%d %H:%M:%S %Z")}
    print(json.dumps(out, indent=2))
    if args.out:
        Path(args.out).write_text(json.dumps(out, indent=2) + "\n")
    shutil.rmtree(base, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
