"""The ``tmmoe`` command line.

Each sub-command lives in the module that owns the concept and provides two
functions: ``configure_parser(parser)`` (adds its arguments) and
``command(args) -> int`` (does the work, returns the exit code). This file only
dispatches, and turns :class:`replication.errors.InputError` and any
file-system failure (``OSError`` with a path) into one clear line on stderr
and exit code 2 (no traceback).

    tmmoe simulate --out data/surrogate --minutes 60
    tmmoe data --data-dir data [--citysim-dir DIR]
    tmmoe run --profile fast --model tmmoe --duration 6 --split random --fold 0
    tmmoe table1 --profile fast
    tmmoe figures --profile fast
    tmmoe bench
    tmmoe predict --run results/runs/tmmoe_6s_random_f0.json --samples data/samples_6s.npz --out p.csv
    tmmoe --version
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
from typing import Callable, NamedTuple

from replication.serving import predict
from replication.tools import bench, equivalence, fresh_clone, readme
from replication.data import lane_outlines, surrogate
from replication.errors import EXIT_INPUT_ERROR, InputError
from replication.experiments import baselines, claims, diagnosis, goal, lookahead, record, run, screen, tables
from replication.scheduling import engine, status, store, verify
from replication.plots import convergence, make_figures
from replication.processing import pipeline


class Command(NamedTuple):
    """One sub-command: how to add its arguments, what runs it, its one-line help."""

    configure: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    help: str


COMMANDS: dict[str, Command] = {
    "simulate": Command(surrogate.configure_parser, surrogate.command,
                        "simulate the SUMO FreewayB surrogate in CitySim schema"),
    "convert-lanes": Command(lane_outlines.configure_parser, lane_outlines.command,
                             "convert a CitySim lane .npy (pickle) into lane_markings.csv (opt-in)"),
    "data": Command(pipeline.configure_parser, pipeline.command,
                    "run the paper's processing chain: events, samples, data report"),
    "run": Command(run.configure_parser, run.command, "train and evaluate one (model, D, split, fold) run"),
    "baselines": Command(baselines.configure_parser, baselines.command,
                         "evaluate the non-deep baselines for one (D, split, fold)"),
    "table1": Command(functools.partial(tables.configure_parser, table="table1"), tables.command,
                      "collect run results into Table 1"),
    "table2": Command(functools.partial(tables.configure_parser, table="table2"), tables.command,
                      "collect run results into Table 2"),
    "claims": Command(claims.configure_parser, claims.command,
                      "the paper's claims on three models per cell, with a two-level bootstrap (make claims)"),
    "record": Command(record.configure_parser, record.command,
                      "the record's Table 1 or Table 2 from the record runs there are (make table1, make table2)"),
    "screen": Command(screen.configure_parser, screen.command,
                      "why TMMOE loses to the LSTM longitudinally: the diagnosis variants against the LSTM "
                      "(make diagnosis-screen)"),
    "extension": Command(goal.configure_parser, goal.command,
                         "whether the extension models (not the paper's) reach their goal against ridge and TMMOE"),
    "extension-summary": Command(goal.configure_summary_parser, goal.summary_command,
                                 "every extension profile's goal on one page (the cells not yet computed marked)"),
    "store": Command(store.configure_parser, store.command,
                     "keep finished runs in the repository (store/PROFILE/) and restore them"),
    "lookahead": Command(lookahead.configure_parser, lookahead.command,
                         "a profile's Table 1 against its causal twin's: what the inputs' look-ahead is worth"),
    "figures": Command(make_figures.configure_parser, make_figures.command,
                       "draw the paper's figures from saved data and results"),
    "bench": Command(bench.configure_parser, bench.command,
                     "training throughput, inference latency and processing wall time"),
    "control": Command(convergence.configure_parser, convergence.command,
                       "compare the fast run with its 3x-longer control (make control)"),
    "diagnose": Command(diagnosis.configure_parser, diagnosis.command,
                        "why ridge beats the deep models longitudinally: the experiments of docs/diagnosis.md"),
    "readme": Command(readme.configure_parser, readme.command,
                      "refresh the generated sections of README.md and docs/ from results/"),
    "predict": Command(predict.configure_parser, predict.command,
                       "a trained run's intention probabilities and displacements (m) for new windows"),
    "runs": Command(engine.configure_parser, engine.command,
                    "run every missing run of a profile (local processes or a Ray cluster)"),
    "equivalence": Command(equivalence.configure_parser, equivalence.command,
                           "whether two commits make the same results (the smoke pipeline in a clone of each)"),
    "fresh-clone": Command(fresh_clone.configure_parser, fresh_clone.command,
                           "time a make target (default table1) from a fresh clone -> results/fresh_clone_TARGET.md"),
    "verify-runs": Command(verify.configure_parser, verify.command,
                           "check every finished run's files against the digests its result file records"),
    "status": Command(status.configure_parser, status.command,
                      "runs done / running / missing of a profile, with an ETA"),
}


USES_TENSORFLOW = frozenset({"run", "predict", "bench", "control", "runs", "table1", "diagnose"})
"""Commands that load a model: TensorFlow is imported first, without its start-up lines on stderr."""


class _HelpFormatter(argparse.HelpFormatter):
    """argparse's, but a hyphenated word (``two-level``, ``--results-dir``) is never split across lines."""

    def _split_lines(self, text, width):
        import textwrap

        return textwrap.wrap(self._whitespace_matcher.sub(" ", text).strip(), width, break_on_hyphens=False)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tmmoe", description=__doc__.split("\n\n")[0],
                                     formatter_class=_HelpFormatter)
    parser.add_argument("--version", action="store_true",
                        help="print the package, Python and library versions and the git commit, then exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, cmd in COMMANDS.items():
        p = sub.add_parser(name, help=cmd.help, description=cmd.help, formatter_class=_HelpFormatter)
        cmd.configure(p)
        p.set_defaults(_run=cmd.run)
    return parser


INTERRUPT_EXIT = {"SIGINT": 130, "SIGTERM": 143}
"""Exit codes of an interrupted command: 128 + the signal number, as a shell reports them."""


class _Signals:
    """SIGINT and SIGTERM, recorded and turned into ``KeyboardInterrupt``.

    A library may catch the ``KeyboardInterrupt`` raised inside it and report
    something else (pandas' C parser turns it into "Calling read(nbytes) on
    source failed", an OSError) or nothing at all. The record survives that:
    a command that saw a signal ends as interrupted, whatever its code returned.
    """

    def __init__(self):
        self.received: list[str] = []
        self._saved = {}

    def __enter__(self):
        import signal
        import threading

        if threading.current_thread() is threading.main_thread():
            for name in INTERRUPT_EXIT:
                sig = getattr(signal, name)
                self._saved[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame):
        import signal

        self.received.append(signal.Signals(signum).name)
        raise KeyboardInterrupt

    def __exit__(self, *exc):
        import signal

        for sig, handler in self._saved.items():
            signal.signal(sig, handler)
        return False

    def exit_code(self) -> int:
        return INTERRUPT_EXIT.get(self.received[0] if self.received else "SIGINT", 130)


def _interrupted(signals: _Signals, leave_now: bool = False) -> int:
    """Report an interrupt; its exit code. With ``leave_now`` (``tmmoe`` itself, not a caller of :func:`main`)
    and TensorFlow loaded, the process ends here: every output is already complete or removed, and
    TensorFlow's teardown at interpreter exit would hold a stopped command for seconds."""
    print("interrupted; finished outputs are kept, rerun to resume", file=sys.stderr)
    code = signals.exit_code()
    if leave_now and "tensorflow" in sys.modules:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


def main(argv: list[str] | None = None) -> int:
    """``tmmoe ARGV`` (``None``: this process's own command line, :data:`sys.argv`); returns the exit code."""
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    own_command_line = argv is None
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "version", False):
        from replication.versions import version_text

        print(version_text())
        return 0
    if not getattr(args, "command", None):
        parser.print_help()
        return EXIT_INPUT_ERROR
    with _Signals() as signals:
        try:
            rc, message = _dispatch(args)
        except KeyboardInterrupt:
            return _interrupted(signals, own_command_line)
        if signals.received:
            # the interrupt was caught inside a library and came back as an error (or as nothing):
            # it is still an interrupt, never blamed on the data, never a success
            return _interrupted(signals, own_command_line)
    if message:
        print(message, file=sys.stderr)
    return rc


def import_tensorflow_quietly() -> None:
    """Import TensorFlow and Keras with the C++ start-up lines kept off stderr.

    Loading TensorFlow's shared libraries, and its first probe of the devices,
    print a few lines (CUDA probing, absl's pre-initialisation warning, a
    failed ``cuInit`` on a machine without a GPU) straight to file descriptor
    2, some of them at error level; a command's one-line error would follow
    them. The devices are probed here too, while the lines go nowhere. The
    ``tmmoe`` commands that use a model import TensorFlow through this
    function; ``TF_CPP_MIN_LOG_LEVEL=0`` (or 1) shows the lines again. A
    failing import still raises its Python error.
    """
    if "tensorflow" in sys.modules or os.environ.get("TF_CPP_MIN_LOG_LEVEL", "2") in ("0", "1"):
        import keras  # noqa: F401
        return
    sys.stderr.flush()
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        import tensorflow
        import keras  # noqa: F401,F811

        tensorflow.config.list_physical_devices()   # the device probe (cuInit) prints its own lines
    finally:
        sys.stderr.flush()
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)


def _dispatch(args) -> tuple[int, str | None]:
    """Run the command: its exit code, and for bad input or a file-system failure exit code 2 and
    the one line to print."""
    try:
        if args.command in USES_TENSORFLOW:
            import_tensorflow_quietly()
        return int(args._run(args) or 0), None
    except InputError as exc:
        return EXIT_INPUT_ERROR, f"error: {exc.format()}"
    except OSError as exc:
        # a file-system failure outside the atomic writers (replication/io.py):
        # the same one line, naming the path, what failed and what to do
        if exc.filename is None and exc.errno is None:
            raise
        import errno

        from replication.io import fs_error
        path = exc.filename if exc.filename is not None else "(unknown path)"
        doing = "write there" if exc.errno in (errno.EROFS, errno.ENOSPC, errno.EDQUOT, errno.EFBIG,
                                              errno.EACCES) else "access the path"
        return EXIT_INPUT_ERROR, f"error: {fs_error(exc, path, doing).format()}"


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
