"""``tmmoe bench``: training throughput, inference latency, processing wall time.

Prints, for this machine (medians of repeated ``time.perf_counter`` timings
after warm-up; nothing here is a timed test):

* training throughput (samples/s; 6 s input, batch 256) of TMMOE and of the
  LSTM baseline (``train_on_batch``: forward, eq. 16 loss, backward, Adam);
* inference latency of both at batch 1 and batch 256 (``replication.serving``'s
  XLA-compiled call; ``--latency-paths`` adds ``serving.Predictor``, the call
  without XLA, the exported SavedModel, ``model.predict`` and an eager call);
* the wall time of ``tmmoe data``, read from ``DATA_DIR/data_report.json``
  (``processing.timings_s.total``), or measured with ``--with-data``;
* the estimated wall time of the paper profile of Table 1 (10 folds x 200
  epochs x 2 models x 3 input lengths) from the measured throughputs and the
  windows in ``DATA_DIR/samples_{D}s.npz``.

    tmmoe bench
    tmmoe bench --quick          # tiny sizes, a plumbing check (seconds)

A measured output, and what each figure means: docs/performance.md.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from replication import config, io, paper, profiles, serving
from replication.tools import check_install
from replication.errors import InputError

LABELS = {"tmmoe": "TMMOE", "lstm": "LSTM baseline"}
VEHICLES = paper.DATASET["selected_vehicles"]   # 1047
TRAVEL_STEPS = int(paper.DATASET["mean_travel_time_s"] * config.STEP_HZ)   # 26 s -> 260 steps


def configure_parser(parser) -> None:
    parser.add_argument("--quick", action="store_true",
                        help="tiny sizes (T=10, F=4, batch 16, 2 experts); checks that everything runs")
    parser.add_argument("--duration", type=int, default=6, help="input length D in s (default 6)")
    parser.add_argument("--batch-size", type=int, default=256, help="training batch (default 256)")
    parser.add_argument("--features", type=int, default=None,
                        help="input features F (default: from DATA_DIR/samples_6s.npz, else 40)")
    parser.add_argument("--repeats", type=int, default=5, help="timed repetitions (default 5)")
    parser.add_argument("--threads", type=int, default=0,
                        help="TensorFlow intra-/inter-op threads (0: TensorFlow's default, all cores)")
    parser.add_argument("--jit", action="store_true", help="also time training with XLA (jit_compile=True)")
    parser.add_argument("--latency-paths", action="store_true",
                        help="time every batch-1 inference path (predict, eager, SavedModel, XLA)")
    parser.add_argument("--data-dir", type=Path, default=None,
                        help="where tmmoe data wrote samples and data_report.json (default: data/, DATA_DIR if set)")
    parser.add_argument("--with-data", action="store_true",
                        help="time `tmmoe data --source DATA_DIR/surrogate` here (rewrites DATA_DIR outputs)")


# --- measurements -------------------------------------------------------------
def median_time(fn, repeats: int, warmup: int = 2) -> float:
    """Median wall time (s) of ``fn()`` over ``repeats`` calls after ``warmup`` calls."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _batch(n: int, steps: int, features: int, label: str):
    gen = config.rng("bench", label, n, steps, features)
    x = gen.normal(size=(n, steps, features)).astype("float32")
    y = {"intent": gen.integers(0, len(config.INTENT_CLASSES), size=n).astype("int64"),
         "lon": gen.normal(size=(n, config.HORIZON_STEPS)).astype("float32"),
         "lat": gen.normal(size=(n, config.HORIZON_STEPS)).astype("float32")}
    return x, y


def build(model_name: str, steps: int, features: int, quick: bool = False):
    """The predictive model of the benchmark (paper sizes, or tiny with ``quick``)."""
    from replication.models import build_lstm, build_tmmoe

    if model_name == "lstm":
        return build_lstm((steps, features), **({"encoder_units": 8, "tower_units": 8} if quick else {}))
    sizes = {"num_experts": 2, "expert_units": 8, "tcn_filters": 8, "tower_units": 8} if quick else {}
    return build_tmmoe((steps, features), **sizes)


def training_throughput(model_name: str, steps: int, features: int, batch: int,
                        repeats: int, jit: bool = False, quick: bool = False):
    """Samples/s of ``train_on_batch`` (forward, eq. 16 loss, backward, Adam).

    Returns:
        ``(samples_per_second, model)``, the trained predictive model.
    """
    from replication.models import make_trainer

    config.set_global_seed(config.derive_seed("bench", model_name), deterministic_ops=False)
    trainer = make_trainer(build(model_name, steps, features, quick))
    if jit:
        trainer.jit_compile = True
    x, y = _batch(batch, steps, features, "train")
    seconds = median_time(lambda: trainer.train_on_batch(x, y), repeats, warmup=1 if quick else 2)
    return batch / seconds, trainer.predictor


def latency_paths(model, batch: int, repeats: int, paths, export_dir: Path | None = None) -> dict:
    """Median seconds per call of ``model`` on ``batch`` windows, per inference path."""
    steps, features = (int(v) for v in model.inputs[0].shape[1:])
    x, _ = _batch(batch, steps, features, "latency")
    out = {}
    for path in paths:
        if path == "compiled":
            call = serving.compiled_call(model, batch_size=batch)
            fn = lambda: [v.numpy() for v in call(x).values()]  # noqa: E731
        elif path == "xla":
            call = serving.compiled_call(model, batch_size=batch, jit_compile=True)
            fn = lambda: [v.numpy() for v in call(x).values()]  # noqa: E731
        elif path == "predict":
            fn = lambda: model.predict(x, batch_size=batch, verbose=0)  # noqa: E731
        elif path == "eager":
            fn = lambda: [np.asarray(v) for v in model(x, training=False).values()]  # noqa: E731
        elif path == "saved_model":
            served = serving.load_served(serving.export_for_serving(model, export_dir / model.name))
            fn = lambda: [v.numpy() for v in served.serve(x).values()]  # noqa: E731
        elif path == "predictor":
            predictor = serving.Predictor(model)
            fn = lambda: predictor(x[0])  # noqa: E731
        else:  # pragma: no cover - internal list
            raise ValueError(path)
        out[path] = median_time(fn, repeats if path not in ("predict", "eager") else max(3, repeats // 4),
                                warmup=3)
    return out


def processing_wall_time(data_dir: Path) -> tuple[float | None, str]:
    """``tmmoe data``'s total wall time from ``data_report.json`` and where it came from."""
    report = Path(data_dir) / "data_report.json"
    if not report.is_file():
        return None, f"{report} absent (run `make data`, or pass --with-data)"
    try:
        total = json.loads(report.read_text())["processing"]["timings_s"]["total"]
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise InputError(f"no processing.timings_s.total ({exc.__class__.__name__}: {exc})", path=report,
                         column="processing.timings_s.total", hint="rerun `make data` to rewrite the report") from None
    minutes = _surrogate_minutes(Path(data_dir))
    return float(total), f"{report}" + (f", surrogate of {minutes:g} min" if minutes else "")


def _surrogate_minutes(data_dir: Path):
    sim = data_dir / "surrogate" / "simulation.json"
    try:
        return float(json.loads(sim.read_text())["minutes"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def time_processing(data_dir: Path) -> float:
    """Run ``tmmoe data`` on ``DATA_DIR/surrogate`` and return its wall time (s)."""
    source = Path(data_dir) / "surrogate"
    if not source.is_dir():
        raise InputError("no surrogate to process", path=source, hint="run `make surrogate` first")
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "replication.cli", "data", "--source", str(source),
                           "--data-dir", str(data_dir)], stdout=subprocess.DEVNULL)
    if done.returncode != 0:
        raise InputError(f"`tmmoe data` failed with exit code {done.returncode}", path=source)
    return time.perf_counter() - t0


def sample_counts(data_dir: Path) -> tuple[dict, str]:
    """Windows per input length D: from ``samples_{D}s.npz`` if present, else assumed.

    The assumption (no samples on disk): the paper's 1047 selected vehicles,
    each with ``260 - 30 - T + 1`` windows at stride 1 (26 s mean travel time
    at 10 Hz, 3 s horizon).
    """
    counts, sources = {}, []
    for d in config.INPUT_LENGTHS_S:
        path = Path(data_dir) / f"samples_{d}s.npz"
        if path.is_file():
            counts[d] = int(io.load_npz(path, "`make data`", keys=("y_intent",))["y_intent"].shape[0])
            sources.append(f"D={d}s from {path.name}")
        else:
            steps = d * config.STEP_HZ
            counts[d] = VEHICLES * max(1, TRAVEL_STEPS - config.HORIZON_STEPS - steps + 1)
            sources.append(f"D={d}s assumed {VEHICLES} vehicles x {TRAVEL_STEPS - config.HORIZON_STEPS - steps + 1} windows")
    return counts, "; ".join(sources)


def paper_profile_seconds(counts: dict, train_sps: dict, infer_sps: dict) -> dict:
    """Estimated wall time (s) of Table 1's paper profile per (model, D).

    Per fold: 72 % of the windows train (8:2 split, 9 of 10 folds) and 8 %
    validate every epoch; ``folds x epochs`` such epochs per (model, D).
    """
    out = {}
    for (model_name, d), sps in train_sps.items():
        n = counts[d]
        epoch = 0.8 * 0.9 * n / sps + 0.8 * 0.1 * n / infer_sps[(model_name, d)]
        out[(model_name, d)] = paper.FOLDS * paper.EPOCHS * epoch
    return out


def _fmt_s(seconds: float) -> str:
    if seconds >= 86400:
        return f"{seconds / 86400:.1f} d"
    if seconds >= 3600:
        return f"{seconds / 3600:.1f} h"
    if seconds >= 60:
        return f"{seconds / 60:.1f} min"
    return f"{seconds:.2f} s"


def _features(features: int | None, data_dir: Path) -> int:
    """F: ``features`` if given, else that of the 6 s samples in ``data_dir``, else 40."""
    if features is not None:
        if features < 1:
            raise InputError(f"--features must be positive, got {features}", column="--features")
        return features
    path = Path(data_dir) / "samples_6s.npz"
    if path.is_file():
        return int(io.load_npz(path, "`make data`", keys=("feature_names",))["feature_names"].shape[0])
    return 40


# --- command ------------------------------------------------------------------
def command(args) -> int:
    """``tmmoe bench``: the parsed arguments handed to :func:`run_bench`."""
    return run_bench(Path(args.data_dir or profiles.default_dir("data", profiles.FAST)), repeats=args.repeats,
                     batch_size=args.batch_size, duration=args.duration, features=args.features,
                     threads=args.threads, quick=args.quick, jit=args.jit, all_latency_paths=args.latency_paths,
                     with_data=args.with_data)


def run_bench(data_dir: Path, *, repeats: int = 5, batch_size: int = 256, duration: int = 6,
              features: int | None = None, threads: int = 0, quick: bool = False, jit: bool = False,
              all_latency_paths: bool = False, with_data: bool = False) -> int:
    """Print training throughput, inference latency, the data processing wall time and the paper
    profile's estimate (module docstring); ``quick``: tiny sizes, for the tests."""
    import tensorflow as tf

    if repeats < 1 or batch_size < 1 or duration < 1:
        raise InputError("--repeats, --batch-size and --duration must be positive", column="--repeats")
    if threads:
        tf.config.threading.set_intra_op_parallelism_threads(threads)
        tf.config.threading.set_inter_op_parallelism_threads(threads)
    steps = 10 if quick else duration * config.STEP_HZ
    features = 4 if quick else _features(features, data_dir)
    batch = 16 if quick else batch_size
    repeats = 1 if quick else repeats
    print(f"tmmoe bench: T={steps} steps ({steps / config.STEP_HZ:g} s), F={features}, batch {batch}, "
          f"median of {repeats} after warm-up, {tf.config.threading.get_intra_op_parallelism_threads() or 'all'} "
          f"intra-op threads{'  [--quick: tiny sizes, numbers mean nothing]' if quick else ''}")
    print(f"device: {check_install.describe_devices(tf)}")
    sps, models = {}, {}
    for name in paper.MODELS:
        sps[name], models[name] = training_throughput(name, steps, features, batch, repeats, quick=quick)
        print(f"training throughput {LABELS[name] + ':':14} {sps[name]:9.1f} samples/s")
    if jit:
        for name in paper.MODELS:
            jit_sps, _ = training_throughput(name, steps, features, batch, repeats, jit=True, quick=quick)
            print(f"training throughput {LABELS[name]} + XLA: {jit_sps:9.1f} samples/s")
    lat = _print_latency(models, batch, quick, all_latency_paths)
    if with_data:
        wall, source = time_processing(data_dir), f"measured now on {data_dir}/surrogate"
    else:
        wall, source = processing_wall_time(data_dir)
    print(f"data processing wall time: {'n/a' if wall is None else _fmt_s(wall)}  ({source})")
    _print_estimate(data_dir, steps, batch, sps, lat)
    return 0


def _print_latency(models: dict, batch: int, quick: bool, all_paths: bool) -> dict:
    """Inference latency of the XLA-compiled call (:class:`replication.serving.Predictor`'s path) at batch 1
    and ``batch``; with ``all_paths``, every batch-1 path. Returns ``{(model, batch): seconds}``."""
    lat = {(name, b): latency_paths(models[name], b, 10 if quick else 50, ["xla"])["xla"]
           for name in paper.MODELS for b in (1, batch)}
    for b in (1, batch):
        print(f"inference latency batch {b}: TMMOE {lat['tmmoe', b] * 1000:8.2f} ms, LSTM "
              f"{lat['lstm', b] * 1000:8.2f} ms  (XLA tf.function; TMMOE {b / lat['tmmoe', b]:.0f} samples/s)")
    if all_paths:
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            for name in paper.MODELS:
                paths = latency_paths(models[name], 1, 10 if quick else 50,
                                      ["predictor", "compiled", "xla", "saved_model", "predict", "eager"], Path(tmp))
                print(f"batch-1 latency {LABELS[name]}: " + ", ".join(f"{k} {v * 1000:.2f} ms" for k, v in paths.items()))
    return lat


def _print_estimate(data_dir: Path, steps: int, batch: int, sps: dict, lat: dict) -> None:
    """The paper profile's wall time, from the throughput measured at ``steps`` (scaled linearly in T)."""
    counts, count_source = sample_counts(data_dir)
    train, infer = {}, {}
    for d in config.INPUT_LENGTHS_S:
        scale = steps / (d * config.STEP_HZ)
        for name in paper.MODELS:
            train[(name, d)], infer[(name, d)] = sps[name] * scale, batch / lat[name, batch] * scale
    est = paper_profile_seconds(counts, train, infer)
    print(f"paper profile (Table 1: {paper.FOLDS} folds x {paper.EPOCHS} epochs x 2 models x 3 lengths): "
          f"estimated {_fmt_s(sum(est.values()))}")
    print("  per (model, D): " + ", ".join(f"{m} {d}s {_fmt_s(s)}" for (m, d), s in sorted(est.items())))
    print(f"  samples: {count_source}; epoch = 72% train + 8% validation; other D scaled linearly in T")
