"""The under-training control's figure and command (``tmmoe control``, ``make control``).

The report itself (both runs' learning curves and test metrics) is
:mod:`replication.experiments.control`; this module draws the curves and writes both.

    make table1 && make control      # results/control/convergence.md, figures/control/convergence.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from replication import config, io, profiles
from replication.experiments.control import TASKS, control_spec, report
from replication.plots import style


def figure(curves: dict):
    """Per-task learning curves of both runs: validation (solid) and test (dashed, where logged per epoch)."""
    fig, axes = style.figure(1, len(TASKS), width=4.0 * len(TASKS), height=3.4)
    for ax, task, letter in zip(axes[0], TASKS, "abc"):
        for name, colour in (("control", "#8c8c8c"), ("fast", "#c44e52")):
            for key, line in (("val_tasks", "-"), ("test_tasks", "--")):
                y = curves[name][key][task]
                if np.isnan(y).all():
                    continue
                ax.plot(np.arange(1, len(y) + 1), y, line, color=colour,
                        label=f"{name}, {'validation' if key == 'val_tasks' else 'test'} ({len(y)} epochs)")
        ax.set_xlabel("epoch")
        ax.set_ylabel(f"{task} loss (standardised)")
        ax.set_yscale("log")
        style.panel_label(ax, letter, task)
    axes[0][0].legend(loc="upper right", fontsize=7)
    fig.suptitle(f"under-training control: {control_spec().name}, fast vs {profiles.CONTROL.epochs} epochs",
                 fontsize=9)
    fig.tight_layout()
    return fig


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--citysim", action="store_true",
                        help="the runs on real CitySim data (their default directories)")
    parser.add_argument("--fast-results", type=Path, default=None,
                        help="results of the fast profile (default: its directory, RESULTS_DIR if set)")
    parser.add_argument("--control-results", type=Path, default=None,
                        help="results of the control profile (default: its directory)")
    parser.add_argument("--figures-dir", type=Path, default=None, help="default: the control profile's")


def command(args: argparse.Namespace) -> int:
    def default(kind: str, profile: profiles.Profile) -> Path:
        if args.citysim:
            return config.ROOT / profiles.default_dirs(profile, source="citysim")[kind]
        return profiles.default_dir(kind, profile) if profile is profiles.FAST else \
            config.ROOT / profiles.default_dirs(profile)[kind]

    args.fast_results = args.fast_results or default("results", profiles.FAST)
    args.control_results = args.control_results or default("results", profiles.CONTROL)
    args.figures_dir = args.figures_dir or default("figures", profiles.CONTROL)
    md, curves = report(args.fast_results, args.control_results)
    out = io.write_text(args.control_results / "convergence.md", md)
    paths = style.save(figure(curves), args.figures_dir, "convergence")
    print(md)
    print(f"control: wrote {out} and {paths[0]}")
    return 0
