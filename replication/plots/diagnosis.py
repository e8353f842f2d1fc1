"""The diagnosis's loss curves (``tmmoe screen``, ``make diagnosis-page``; docs/diagnosis.md).

TMMOE, the LSTM and the variants that explain the gap (at most two), fold 0 at 6 s on the random split: one panel per task
loss and one for the intention sigma^2 (eq. 16's weight of the intention is 1 / sigma^2), each on a log axis so
that every curve is readable; training solid, validation dashed. The figure reads the runs' saved histories
and never trains.

    make diagnosis-page            # figures/diagnosis-screen/loss_curves.{png,pdf}
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from replication.plots import style

PANELS = (("intent_loss", "intention loss (cross-entropy)"), ("lon_loss", "longitudinal loss (MSE, standardised)"),
          ("lat_loss", "lateral loss (MSE, standardised)"), ("sigma_intent", "intention σ² (eq. 16)"))
COLOURS = ("#c44e52", "#4c72b0", "#55a868", "#8172b2")


def _series(history: dict, key: str, square: bool = False) -> np.ndarray:
    y = np.asarray([np.nan if v is None else v for v in history.get(key, [])], float)
    y = y ** 2 if square else y
    return np.where(y > 0, y, np.nan)          # a log axis: a value at or below 0 is not drawn


def figure(curves: dict[str, dict]):
    """``curves``: ``label -> history`` (the run's ``.history.json``)."""
    fig, axes = style.figure(1, len(PANELS), width=3.4 * len(PANELS), height=3.2)
    for ax, (key, title), letter in zip(axes[0], PANELS, "abcd"):
        for (label, h), colour in zip(curves.items(), COLOURS):
            square = key.startswith("sigma")
            ep = np.arange(1, len(h.get(key, [])) + 1)
            if not len(ep):
                continue
            ax.plot(ep, _series(h, key, square), "-", color=colour, label=f"{label}, training")
            if f"val_{key}" in h and not square:
                ax.plot(ep, _series(h, f"val_{key}"), "--", color=colour, label=f"{label}, validation")
        ax.set_yscale("log")
        ax.set_xlabel("epoch")
        ax.xaxis.get_major_locator().set_params(integer=True)
        style.panel_label(ax, letter, title)
    handles, labels = axes[0][1].get_legend_handles_labels()     # the longitudinal panel holds every curve
    ncol = 4
    rows = -(-len(labels) // ncol)
    fig.legend(handles, labels, loc="lower center", ncol=ncol, fontsize=7, frameon=False)
    fig.suptitle("loss per task, fold 0, D = 6 s, random split (`fast`): training solid, validation dashed",
                 fontsize=9)
    fig.tight_layout(rect=(0, 0.05 + 0.045 * rows, 1, 1))     # the legend below the panels, clear of every curve
    return fig


def save_curves(curves: dict[str, dict], figures_dir: str | Path) -> list[Path]:
    return style.save(figure(curves), figures_dir, "loss_curves")
