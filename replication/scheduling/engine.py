"""Every missing run of a profile, on this machine or on a Ray cluster (``tmmoe runs``).

    tmmoe runs --profile fast                                   # local processes, one core each
    tmmoe runs --profile paper --engine ray --address auto      # one Ray task per run
    make table1 ENGINE=ray RAY_ADDRESS=head-node:6379

Each run is the same ``tmmoe run`` / ``tmmoe baselines`` command that make
executes (:meth:`plan.RunSpec.argv`), in its own process, with the same
environment (``PYTHONHASHSEED=0``), so a run made here is byte-identical to the
one made by ``make`` on the same software stack. The run's lock
(:mod:`.lock`) keeps two engines, two machines or ``make -j`` from training a
run twice: a run locked by a live process elsewhere is skipped, its lock
checked every few seconds, and the run started again when the lock is
released without a result or goes stale (its holder died). A run that was interrupted (its process or
its machine died) resumes from its checkpoint the next time it is started.

The ``ray`` engine submits one task per run, declaring the profile's
``threads`` as the task's CPUs and one GPU where the cluster has GPUs
(``--gpus-per-run`` overrides). The results and data directories must be
the same shared directory at the same path on every node (docs/cluster.md).
Ray is an optional extra: ``pip install '.[ray]'``.

Every run's output goes to ``RESULTS_DIR/logs/<run>.log``; this command prints
one line per finished run with k/N and the ETA (:mod:`.status`).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import fnmatch
import logging
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from replication import datafiles, profiles
from replication.errors import InputError
from replication.scheduling import lock, plan, status

TABLE_RUNS = {"table1": ("Table 1", "baselines"), "table2": ("Table 2",)}
LOCKED_RETRY_S = 5.0
RAY_HINT = "install it with `pip install '.[ray]'` (or `pip install ray`), or use --engine local"


def selected_runs(profile: profiles.Profile, tables: list[str] | None = None,
                  match: list[str] | None = None) -> list[plan.RunSpec]:
    """The profile's runs (all, or those the named tables read, or whose names match a glob of
    ``match``), longest first, each once."""
    runs = status.all_runs(profile)
    if tables:
        groups = status.table_runs(profile)
        names = {s.name for t in tables for g in TABLE_RUNS[t] for s in groups[g]}
        runs = [s for s in runs if s.name in names]
    if match:
        runs = [s for s in runs if any(fnmatch.fnmatchcase(s.name, m) for m in match)]
    return runs


def run_env() -> dict:
    """The environment of a run's process: the one make gives it."""
    return {**os.environ, "PYTHONHASHSEED": "0", "TF_CPP_MIN_LOG_LEVEL": "2"}


def _die_with_parent() -> None:  # pragma: no cover - runs in the child
    """Linux: the run's process gets SIGKILL when the thread that started it dies (a killed Ray
    worker; the local engine's pool threads live until every run has ended)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except OSError:
        pass


def execute(argv: list[str], log: str | Path) -> dict:
    """Run ``tmmoe ARGV`` in a new process, output appended to ``log``.

    Returns ``{"rc", "wall_s", "host"}``. Used by both engines (inside a Ray task on a worker node).
    """
    log = Path(log)
    log.parent.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    with open(log, "a") as fh:
        fh.write(f"# {socket.gethostname()} pid {os.getpid()}: tmmoe {' '.join(argv)}\n")
        fh.flush()
        rc = subprocess.call([sys.executable, "-m", "replication.cli", *argv], stdout=fh,
                             stderr=subprocess.STDOUT, env=run_env(), stdin=subprocess.DEVNULL,
                             preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None)
    return {"rc": rc, "wall_s": time.perf_counter() - start, "host": socket.gethostname()}


class Runner:
    """The runs of one ``tmmoe runs`` call and its progress lines."""

    def __init__(self, profile: profiles.Profile, results_dir: Path, data_dir: Path, workers: int,
                 specs: list[plan.RunSpec]):
        self.profile = profile
        self.specs = specs
        self.results_dir = results_dir
        self.data_dir = data_dir
        self.workers = workers
        self.failed: list[tuple[plan.RunSpec, int, Path]] = []
        self.locked: list[plan.RunSpec] = []
        self.elsewhere: list[plan.RunSpec] = []
        self.walls: dict[str, float] = {}      # wall time of each run's process, as its task saw it
        self.ran: list[plan.RunSpec] = []

    def argv(self, spec: plan.RunSpec) -> list[str]:
        return [*spec.argv(self.profile.name, self.data_dir, spec.path(self.results_dir)), "--if-locked", "skip"]

    def log(self, spec: plan.RunSpec) -> Path:
        return self.results_dir / "logs" / f"{spec.name}.log"

    def finished(self, spec: plan.RunSpec, outcome: dict) -> None:
        """Record one finished process and print its progress line."""
        log = self.log(spec)
        if outcome["rc"] == lock.EXIT_LOCKED:
            self.locked.append(spec)
            print(f"{spec.name}: running elsewhere ({lock.describe(lock.read_holder(spec.files(self.results_dir).lock))}); "
                  "started again when its lock is released or stale", flush=True)
            return
        if outcome["rc"] == lock.EXIT_DONE_ELSEWHERE:
            self.elsewhere.append(spec)
            return
        if outcome["rc"] != 0:
            self.failed.append((spec, outcome["rc"], log))
            tail = log.read_text(errors="replace").strip().splitlines()[-3:] if log.exists() else []
            print(f"{spec.name}: failed (exit {outcome['rc']}) on {outcome['host']}; log {log}"
                  + "".join(f"\n    {line}" for line in tail), flush=True)
            return
        self.ran.append(spec)
        self.walls[spec.name] = outcome["wall_s"]
        s = status.summary(self.profile, self.results_dir, workers=self.workers, runs=self.specs)
        print(f"{status.progress_line(s)} | {spec.name} done in {outcome['wall_s']:.1f} s on "
              f"{outcome['host']}", flush=True)


def run_local(runner: Runner, specs: list[plan.RunSpec]) -> None:
    with concurrent.futures.ThreadPoolExecutor(max_workers=runner.workers) as pool:
        futures = {pool.submit(execute, runner.argv(s), runner.log(s)): s for s in specs}
        for f in concurrent.futures.as_completed(futures):
            runner.finished(futures[f], f.result())


def import_ray():
    try:
        import ray
    except ImportError:
        raise InputError("the ray engine needs the `ray` package, which is not installed",
                         column="--engine", hint=RAY_HINT) from None
    return ray


def _ray_task(argv: list[str], log: str) -> dict:
    """One run on a Ray worker (a module-level function: workers import it from this package)."""
    return execute(argv, log)


def ray_connect(ray, address: str | None, **init_kwargs) -> None:
    """Join the cluster at ``address`` (``auto``, ``HOST:PORT`` or ``ray://HOST:10001``; default
    ``RAY_ADDRESS``, else Ray's own default: the cluster ``ray start`` started on this machine, or a
    new one for this process), unless this process is connected already."""
    if ray.is_initialized():
        return
    address = address or os.environ.get("RAY_ADDRESS") or None
    _check_reachable(address)
    if address is None:   # a new cluster on this machine: no dashboard
        init_kwargs.setdefault("include_dashboard", False)
    init_kwargs.setdefault("logging_level", logging.WARNING)   # Ray's INFO lines would precede a one-line error
    try:
        ray.init(address=address, log_to_driver=False, **init_kwargs)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        reason = " ".join(str(exc).split())
        hint = ("copy the head node's ~/.ray/auth_token to ~/.ray/auth_token here, or point RAY_AUTH_TOKEN_PATH "
                "at a copy (docs/cluster.md, \"Starting a Ray cluster\")" if "token" in reason.lower() else
                "start it with `ray start --head` (docs/cluster.md) or leave --address out "
                "for a cluster on this machine")
        raise InputError(f"cannot connect to the Ray cluster at '{address}' ({reason[:300]})",
                         column="--address", hint=hint) from None


def _check_reachable(address: str | None, timeout: float = 5.0) -> None:
    """A HOST:PORT address must accept a connection (Ray itself keeps retrying for minutes)."""
    if not address or address == "auto" or "://" in address or ":" not in address:
        return
    host, _, port = address.rpartition(":")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except (OSError, ValueError) as exc:
        raise InputError(f"no Ray cluster answers at '{address}' ({exc})", column="--address",
                         hint="start it with `ray start --head --port PORT` (docs/cluster.md), or check "
                              "RAY_ADDRESS") from None


def ray_slots(ray, threads: int, gpus: float) -> int:
    res = ray.cluster_resources()
    slots = int(res.get("CPU", 1) // max(threads, 1))
    if gpus:
        slots = min(slots, int(res.get("GPU", 0) // gpus))
    return max(1, slots)


def run_ray(runner: Runner, specs: list[plan.RunSpec], ray, gpus: float) -> None:
    task = ray.remote(_ray_task).options(num_cpus=runner.profile.threads, num_gpus=gpus, max_retries=3,
                                         retry_exceptions=False)
    refs = {task.remote(runner.argv(s), str(runner.log(s))): s for s in specs}
    pending = list(refs)
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        for ref in ready:
            spec = refs[ref]
            try:
                outcome = ray.get(ref)
            except Exception as exc:   # the task's worker or node died more often than the retries allow
                outcome = {"rc": -1, "wall_s": 0.0, "host": f"? ({type(exc).__name__})"}
            runner.finished(spec, outcome)


def configure_parser(parser: argparse.ArgumentParser) -> None:
    profiles.add_argument(parser)
    parser.add_argument("--engine", choices=("local", "ray"), default="local",
                        help="local: processes on this machine (default); ray: one task per run on a Ray cluster")
    parser.add_argument("--address", default=None,
                        help="Ray cluster address (auto, HOST:PORT, ray://HOST:10001; default RAY_ADDRESS, "
                             "else a new cluster on this machine)")
    parser.add_argument("--results-dir", default=None,
                        help="directory holding runs/ (shared by every node; default: the profile's)")
    parser.add_argument("--data-dir", default=None,
                        help="directory holding samples_{D}s.npz (shared by every node; default: the profile's)")
    parser.add_argument("--table", action="append", choices=tuple(TABLE_RUNS), default=None,
                        help="only the runs of this table (table1: models and baselines; repeatable; default all)")
    parser.add_argument("--match", action="append", default=None, metavar="GLOB",
                        help="only the runs whose names match, e.g. 'tmmoe_6s_*' (repeatable)")
    parser.add_argument("--jobs", type=int, default=None,
                        help="local engine: runs at a time (default: cores / the profile's threads)")
    parser.add_argument("--gpus-per-run", type=float, default=None,
                        help="ray engine: GPUs declared per run (default 1 if the cluster has GPUs, else 0)")


def command(args: argparse.Namespace) -> int:
    profile = profiles.get_profile(args.profile)
    results_dir = Path(args.results_dir or profiles.default_dir("results", profile)).resolve()
    data_dir = Path(args.data_dir or profiles.default_dir("data", profile)).resolve()
    specs = selected_runs(profile, args.table, args.match)
    if not specs:
        raise InputError("no run of the profile matches", column="--match", hint="see `tmmoe status` for the run names")
    for d in sorted({s.duration for s in specs}):
        path = datafiles.samples_path(data_dir, d, profile.inputs)
        if not path.exists():
            raise InputError("samples file not found", path=path, hint=f"run `make data DATA_DIR={data_dir}` first")
    todo = [s for s in specs if not s.path(results_dir).exists()]
    ray = None
    if args.engine == "ray":
        ray = import_ray()
        ray_connect(ray, args.address)
        gpus = args.gpus_per_run if args.gpus_per_run is not None else \
            (1.0 if ray.cluster_resources().get("GPU", 0) >= 1 else 0.0)
        workers = ray_slots(ray, profile.threads, gpus)
    else:
        if args.jobs is not None and args.jobs < 1:
            raise InputError(f"--jobs must be at least 1, got {args.jobs}", column="--jobs")
        workers = args.jobs or max(1, (os.cpu_count() or 1) // profile.threads)
    print(f"profile {profile.name}: {len(specs) - len(todo)} of {len(specs)} runs done, {len(todo)} to run "
          f"({args.engine} engine, {workers} at a time); logs in {results_dir / 'logs'}", flush=True)
    runner = Runner(profile, results_dir, data_dir, workers, specs)
    start = time.perf_counter()
    batch, waiting = todo, []
    while batch or waiting:
        if batch:
            if ray is not None:
                run_ray(runner, batch, ray, gpus)
            else:
                run_local(runner, batch)
            waiting, runner.locked = waiting + runner.locked, []
        # runs held by other processes: start them again once their lock is released or stale
        time.sleep(LOCKED_RETRY_S if waiting else 0)
        runner.elsewhere += [s for s in waiting if s.path(results_dir).exists()]
        waiting = [s for s in waiting if not s.path(results_dir).exists()]
        batch = [s for s in waiting if not lock.is_held(s.files(results_dir).lock)]
        waiting = [s for s in waiting if s not in batch]
    print(f"{len(runner.ran)} run(s) made in {status.fmt_duration(time.perf_counter() - start)}"
          + (f"; {len(runner.elsewhere)} made by other processes meanwhile" if runner.elsewhere else ""), flush=True)
    if runner.failed:
        names = ", ".join(s.name for s, _, _ in runner.failed[:4]) + (" ..." if len(runner.failed) > 4 else "")
        raise InputError(f"{len(runner.failed)} run(s) failed ({names})", path=runner.failed[0][2],
                         hint="see the logs; rerun `tmmoe runs` to resume them")
    return 0
