"""Figs. 10 to 17: training curves, ROC, position predictions, and four extras.

Every function reads saved run files (:mod:`replication.plots.inputs`) and
returns a matplotlib figure. The runs drawn are those of one split and fold
(default: the paper's random split, fold 0) at D = 6 s, the input length of
the paper's Figs. 10 and 11.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from replication import config
from replication.errors import InputError
from replication.plots import inputs, style

TASKS = ("intent", "lon", "lat")


def _epochs(history: dict) -> np.ndarray:
    return np.asarray(history["epoch"], float) + 1


def _series(history: dict, key: str) -> np.ndarray:
    return np.asarray([np.nan if v is None else v for v in history.get(key, [])], float)


def fig10_convergence(result: Path):
    """Paper Fig. 10: (a) the cumulative uncertainty-weighted loss (eq. 16) and (b) the three task losses
    per epoch on training and test data; (c) intention accuracy per epoch. "In each epoch, the loss
    function is computed independently for the test set." For a profile that evaluates the test set only
    at the end (``fast``), the validation fold is drawn instead.

    The paper draws (a) and (b) on one linear axis. Here eq. 16's total has an axis of its own (symmetric
    log: it is negative once a sigma falls below 1, and its validation value can climb by orders of
    magnitude when a sigma^2 is small) and the task losses a log axis, so that every curve is readable.

    Args:
        result: result JSON of the TMMOE run (D = 6 s).
    """
    h = inputs.read_history(result)
    ep = _epochs(h)
    fig, axes = style.figure(1, 3, width=12.0, height=3.4)
    a, b, c = axes[0]

    def draw(ax, key, label, colour, positive=False):
        y = _series(h, key)
        ax.plot(ep, np.where(y > 0, y, np.nan) if positive else y, "-o", ms=3, color=colour,
                label=f"{label}, training")
        for prefix, name in (("test_", "test"), ("val_", "validation")):
            if f"{prefix}{key}" in h:  # the test set when the profile evaluates it every epoch
                y = _series(h, f"{prefix}{key}")
                ax.plot(ep, np.where(y > 0, y, np.nan) if positive else y, "--s", ms=3, color=colour,
                        mfc="none", label=f"{label}, {name}")
                break

    draw(a, "loss", "cumulative loss (eq. 16)", style.TRUTH)
    a.set_yscale("symlog", linthresh=1.0)
    a.set_ylabel("eq. 16 (symmetric log)")
    style.panel_label(a, "a", "cumulative loss per epoch")
    a.legend(loc="upper left")
    for t, colour in zip(TASKS, ("#4c72b0", "#dd8452", "#55a868")):
        draw(b, f"{t}_loss", style.TASK_LABELS[t], colour, positive=True)
    b.set_yscale("log")
    b.set_ylabel("task loss (standardised targets, log)")
    style.panel_label(b, "b", "task losses per epoch")
    b.legend(ncol=2, loc="upper center", bbox_to_anchor=(0.5, -0.2))
    draw(c, "intent_accuracy", "intention accuracy", style.PREDICTION)
    c.set_ylabel("intention accuracy")
    style.panel_label(c, "c", "intention accuracy per epoch")
    c.legend(loc="best")
    for ax in (a, b, c):
        ax.set_xlabel("epoch")
        ax.xaxis.get_major_locator().set_params(integer=True)
    fig.suptitle(f"TMMOE, {inputs.FIGURE_DURATION} s input ({Path(result).stem})", fontsize=9)
    fig.tight_layout()
    return fig


def _roc(ax, pred: dict, title: str) -> None:
    from sklearn.metrics import auc, roc_curve

    y, p = pred["intent_true"].astype(int), pred["intent_prob"]
    for k, name in enumerate(config.INTENT_CLASSES):
        pos = y == k
        if pos.all() or not pos.any():
            ax.plot([], [], color=style.CLASS_COLOURS[name], label=f"class {k} ({name}, n = {int(pos.sum())}): no AUC")
            continue
        fpr, tpr, _ = roc_curve(pos, p[:, k])
        ax.plot(fpr, tpr, color=style.CLASS_COLOURS[name],
                label=f"class {k} ({name}, n = {int(pos.sum())}), AUC = {auc(fpr, tpr):.3f}")
    ax.plot([0, 1], [0, 1], ":", color="#999999", lw=0.8)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.01)
    ax.set_xlabel("false positive rate")
    ax.set_ylabel("true positive rate")
    ax.set_aspect("equal")
    ax.legend(loc="lower right")
    ax.set_title(title, loc="left")


def fig11_roc(tmmoe_result: Path, lstm_result: Path):
    """Paper Fig. 11: one-versus-rest ROC curves per intention class on the
    test set, (a) TMMOE, (b) LSTM, D = 6 s; AUC and the number n of test
    windows of the class in the legend (few lane-change windows make a
    curve coarse)."""
    fig, axes = style.figure(1, 2, width=8.4, height=4.0)
    n = len(inputs.read_predictions(tmmoe_result)["intent_true"])
    _roc(axes[0][0], inputs.read_predictions(tmmoe_result), f"(a) TMMOE, {inputs.FIGURE_DURATION} s input")
    _roc(axes[0][1], inputs.read_predictions(lstm_result), f"(b) LSTM, {inputs.FIGURE_DURATION} s input")
    fig.suptitle(f"ROC of driving-intention classification, {n} test windows", fontsize=9)
    fig.tight_layout()
    return fig


def select_samples(pred: dict, n: int = 2) -> list[int]:
    """Rows of the predictions drawn in Figs. 12 and 13.

    One lane change of each direction when the test set has them (LCR first,
    then LCL, then LK): within a class, the window whose TMMOE longitudinal
    RMSE is the median of that class, i.e. a typical case, not the best one.
    """
    y = pred["intent_true"].astype(int)
    err = np.sqrt(np.mean((pred["lon_pred"] - pred["lon_true"]) ** 2, axis=1))
    chosen = []
    for name in ("LCR", "LCL", "LK"):
        rows = np.flatnonzero(y == config.INTENT_INDEX[name])
        if len(rows):
            order = rows[np.argsort(err[rows], kind="stable")]
            chosen.append(int(order[len(order) // 2]))
        if len(chosen) == n:
            return chosen
    rest = [i for i in np.argsort(err, kind="stable") if i not in chosen]
    chosen += [int(i) for i in rest[: n - len(chosen)]]
    if not chosen:
        raise InputError("the run's predictions hold no test windows", column="sample_index")
    return chosen


class _Sample:
    """History and future of one test window in the road frame (m)."""

    def __init__(self, X: np.ndarray, names: list[str], pred: dict, row: int, lstm: dict | None):
        lon_i, lat_i = names.index("lon"), names.index("lat")
        T = X.shape[1]
        self.t_past = (np.arange(T) - (T - 1)) / config.STEP_HZ
        self.t_future = style.horizon_s()
        self.lon_past = X[row, :, lon_i] - X[row, -1, lon_i]
        self.lat0 = float(X[row, -1, lat_i])
        self.lat_past = X[row, :, lat_i]
        self.lon_true, self.lon_pred = pred["lon_true"][row], pred["lon_pred"][row]
        self.lat_true, self.lat_pred = self.lat0 + pred["lat_true"][row], self.lat0 + pred["lat_pred"][row]
        self.intent = config.INTENT_CLASSES[int(pred["intent_true"][row])]
        self.prob = pred["intent_prob"][row]
        self.car, self.t_end = int(pred["car_id"][row]), float(pred["t_end"][row])
        self.lstm = None
        if lstm is not None:
            hit = np.flatnonzero(lstm["sample_index"] == pred["sample_index"][row])
            if len(hit):
                j = int(hit[0])
                self.lstm = (lstm["lon_pred"][j], self.lat0 + lstm["lat_pred"][j])

    @property
    def probabilities(self) -> str:
        return "TMMOE p: " + ", ".join(f"{c} {q:.2f}" for c, q in zip(config.INTENT_CLASSES, self.prob))


def _samples(result: Path, lstm_result: Path | None, data_dir: Path, n: int = 2) -> list[_Sample]:
    X, _, pred = inputs.test_windows(result, data_dir)
    names = list(pred["feature_names"])
    for need in ("lon", "lat"):
        if need not in names:
            raise InputError(f"the samples have no '{need}' feature", column="feature_names",
                             hint="Figs. 12 and 13 need the target's own positions (feature group 'target')")
    lstm = inputs.read_predictions(lstm_result) if lstm_result is not None and Path(lstm_result).exists() else None
    return [_Sample(X, names, pred, row, lstm) for row in select_samples(pred, n)]


def _time_axis(ax, sample: _Sample, past, true, pred, lstm, ylabel: str) -> None:
    ax.plot(sample.t_past, past, color=style.HISTORY, label="input history")
    ax.plot(sample.t_future, true, color=style.TRUTH, lw=1.8, label="ground truth")
    ax.plot(sample.t_future, pred, "--", color=style.PREDICTION, lw=1.6, label="TMMOE prediction")
    if lstm is not None:
        ax.plot(sample.t_future, lstm, ":", color=style.MODEL_COLOURS["lstm"], lw=1.6, label="LSTM prediction")
    ax.axvline(0, color="#999999", lw=0.8)
    ax.set_xlabel("time from window end (s)")
    ax.set_ylabel(ylabel)


def fig12_longitudinal(result: Path, lstm_result: Path | None, data_dir: Path):
    """Paper Fig. 12: longitudinal position, prediction versus truth over the
    3 s horizon, for two selected test windows (:func:`select_samples`); the
    input history before ``t = 0``; positions relative to the window end.
    The lower row shows the prediction error (prediction minus truth), which
    the 75 m scale of the upper row hides."""
    samples = _samples(result, lstm_result, data_dir)
    n = len(samples)
    fig, axes = style.figure(2, n, width=5.0 * n, height=5.2, gridspec_kw={"height_ratios": [2, 1]})
    for i, s in enumerate(samples):
        top, bottom = axes[0][i], axes[1][i]
        lstm = None if s.lstm is None else s.lstm[0]
        _time_axis(top, s, s.lon_past, s.lon_true, s.lon_pred, lstm, "longitudinal position (m)")
        style.panel_label(top, "abcd"[i], f"sample {i + 1}: vehicle {s.car}, true {s.intent}\n{s.probabilities}")
        err = np.sqrt(np.mean((s.lon_pred - s.lon_true) ** 2))
        top.text(0.98, 0.04, f"TMMOE RMSE {err:.2f} m", transform=top.transAxes, ha="right", fontsize=7.5)
        bottom.axhline(0, color=style.TRUTH, lw=1.0)
        bottom.plot(s.t_future, s.lon_pred - s.lon_true, "--", color=style.PREDICTION, label="TMMOE")
        if lstm is not None:
            bottom.plot(s.t_future, lstm - s.lon_true, ":", color=style.MODEL_COLOURS["lstm"], label="LSTM")
        bottom.set_xlim(0, s.t_future[-1] + 0.1)
        bottom.set_xlabel("time from window end (s)")
        bottom.set_ylabel("prediction - truth (m)")
        style.panel_label(bottom, "abcd"[n + i], f"sample {i + 1}: longitudinal error")
    axes[0][0].legend(loc="upper left")
    axes[1][0].legend(loc="lower left")
    fig.tight_layout()
    return fig


def fig13_lateral(result: Path, lstm_result: Path | None, data_dir: Path):
    """Paper Fig. 13: (a, c) lateral position over time and (b, d) the
    trajectory in space (longitudinal versus lateral position) for the two
    samples of Fig. 12. Lateral is positive to the driver's left, 0 at the
    middle lane; dashed grey lines are lane boundaries (3.75 m lanes)."""
    samples = _samples(result, lstm_result, data_dir)
    fig, axes = style.figure(len(samples), 2, width=10.0, height=3.0 * len(samples))
    w = config.LANE_WIDTH_M
    for i, s in enumerate(samples):
        a, b = axes[i]
        lstm = None if s.lstm is None else s.lstm[1]
        _time_axis(a, s, s.lat_past, s.lat_true, s.lat_pred, lstm, "lateral position (m, + left)")
        style.panel_label(a, "abcd"[2 * i], f"sample {i + 1}: lateral position over time")
        b.plot(s.lon_past, s.lat_past, color=style.HISTORY, label="input history")
        b.plot(s.lon_true, s.lat_true, color=style.TRUTH, lw=1.8, label="ground truth")
        b.plot(s.lon_pred, s.lat_pred, "--", color=style.PREDICTION, lw=1.6, label="TMMOE prediction")
        if s.lstm is not None:
            b.plot(*s.lstm, ":", color=style.MODEL_COLOURS["lstm"], lw=1.6, label="LSTM prediction")
        b.set_xlabel("longitudinal position from window end (m)")
        b.set_ylabel("lateral position (m, + left)")
        style.panel_label(b, "abcd"[2 * i + 1], f"sample {i + 1}: trajectory in space ({s.intent})")
        for ax in (a, b):
            lo, hi = ax.get_ylim()
            for k in range(-3, 4):
                edge = (k + 0.5) * w
                if lo - 0.5 <= edge <= hi + 0.5:
                    ax.axhline(edge, color="#aaaaaa", lw=0.8, ls="--")
        if i == 0:
            a.legend(loc="best")
    fig.tight_layout()
    return fig


BASELINE_CURVES = ("constant_velocity", "constant_acceleration", "ridge", "kalman_cv", "kalman_ca", "idm")
LONGITUDINAL_ONLY = ("idm",)


def fig14_rmse_horizon(model_results: dict[str, Path], baselines_result: Path):
    """Beyond the paper: test RMSE at each of the 30 horizon steps (0.1 ... 3 s)
    for every model and baseline, (a) longitudinal, (b) lateral (D = 6 s)."""
    curves = {}
    for model, path in model_results.items():
        test = inputs.read_json(path).get("test", {})
        curves[model] = {t: test.get(t, {}).get("rmse_per_step") for t in ("lon", "lat")}
    base = inputs.read_json(baselines_result).get("baselines", {})
    for name in BASELINE_CURVES:
        if name in base:
            curves[name] = {t: base[name].get(t, {}).get("rmse_per_step") for t in ("lon", "lat")}
    h = style.horizon_s()
    fig, axes = style.figure(1, 2, width=10.0, height=3.4)
    for ax, task, letter, label in zip(axes[0], ("lon", "lat"), "ab", ("longitudinal", "lateral")):
        for name, c in curves.items():
            if c[task] is None and name in LONGITUDINAL_ONLY:
                continue
            if c[task] is None or len(c[task]) != len(h):
                raise InputError(f"no {len(h)}-step RMSE for '{name}'", column=f"{task}.rmse_per_step",
                                 path=model_results.get(name, baselines_result),
                                 hint="rerun the run with the current `tmmoe run` / `tmmoe baselines`")
            ax.plot(h, c[task], "-" if name in model_results else "--", color=style.MODEL_COLOURS.get(name),
                    label=style.MODEL_LABELS.get(name, name))
        ax.set_xlabel("prediction horizon (s)")
        ax.set_ylabel(f"{label} RMSE (m)")
        style.panel_label(ax, letter, f"{label} position")
    axes[0][0].legend(loc="upper left")
    fig.suptitle(f"test RMSE against horizon, {inputs.FIGURE_DURATION} s input "
                 f"({Path(baselines_result).stem.replace('baselines_', '')})", fontsize=9)
    fig.tight_layout()
    return fig


ANTICIPATION_COLUMNS = ("split", "duration_s", "model", "t_before_s", "recall", "lo", "hi")


def fig17_lead_time(curve_csv: Path, split: str):
    """Beyond the paper: how long before the crossing a lane change is recognised
    (``tmmoe table1``'s ``anticipation_curve.csv``, :mod:`replication.experiments.anticipation`).
    One panel per input length: the share of the test lane changes recognised
    at least t s before the vehicle's centre crosses the line, with its 95 %
    bootstrap band over the test vehicles, for TMMOE, LSTM and the logistic
    regression (threshold chosen on the validation part for 5 % false alarms
    on lane keepers' windows)."""
    curve_csv = Path(curve_csv)
    if not curve_csv.is_file():
        raise InputError("anticipation curve not found", path=curve_csv,
                         hint="run `make table1` (it writes the anticipation table and its curve)")
    frame = pd.read_csv(curve_csv)
    missing = [c for c in ANTICIPATION_COLUMNS if c not in frame.columns]
    if missing:
        raise InputError(f"missing column '{missing[0]}'", path=curve_csv, column=missing[0],
                         hint="regenerate it with `make table1`")
    frame = frame[frame.split == split]
    if frame.empty:
        raise InputError(f"no rows of the {split} split", path=curve_csv, column="split",
                         hint="run `make table1` with this split in the profile")
    durations = sorted(frame.duration_s.unique())
    fig, axes = style.figure(1, len(durations), width=3.6 * len(durations), height=3.3)
    for ax, d, letter in zip(axes[0], durations, "abcdef"):
        g = frame[frame.duration_s == d]
        for model in dict.fromkeys(g.model):
            m = g[g.model == model]
            colour = style.MODEL_COLOURS.get(model)
            ax.plot(m.t_before_s, m.recall, "-" if model in ("tmmoe", "lstm") else "--", color=colour,
                    label=style.MODEL_LABELS.get(model, model))
            ax.fill_between(m.t_before_s, m.lo, m.hi, color=colour, alpha=0.2, lw=0)
        ax.set_xlim(float(g.t_before_s.max()), 0)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("time before the crossing (s)")
        ax.set_ylabel("lane changes recognised")
        style.panel_label(ax, letter, f"{d} s input")
    axes[0][0].legend(loc="lower right")
    fig.suptitle(f"lane-change anticipation ({split} split; bands: 95 % bootstrap over test vehicles)", fontsize=9)
    fig.tight_layout()
    return fig


def gate_weights(result: Path, data_dir: Path) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The TMMOE gates ``g^k(x)`` (eqs. 4-9) of each task on the run's test windows.

    Loads the saved ``.keras`` model (no training) and feeds it the run's
    test windows (it standardises them with the run's statistics itself).

    Returns:
        ``({task: (N, n_experts)}, intent_true (N,))``.
    """

    from replication.models import ScaledPredictor  # (also registers the custom layers)

    path = inputs.run_files(result).model
    if not path.is_file():
        raise InputError("saved model not found", path=path, hint="run `make table1` (same PROFILE) first")
    from replication import io
    model = io.load_keras(path, rebuild="`make table1` (same PROFILE) after deleting the run's files")
    if not hasattr(getattr(model, "predictor", model), "gate_weights"):
        raise InputError("the saved model is not a TMMOE model (no gates)", path=path)
    X, X_std, pred = inputs.test_windows(result, data_dir)
    # a run's model takes raw windows (it standardises them itself); older files took standardised ones
    x = X if isinstance(model, ScaledPredictor) else X_std
    return {t: np.asarray(g) for t, g in model.gate_weights(x).items()}, pred["intent_true"].astype(int)


def fig15_gate_weights(result: Path, data_dir: Path):
    """Beyond the paper: the mean gate weight each task gives each expert on the
    test windows, by true intention class (one panel per task)."""
    gates, y = gate_weights(result, data_dir)
    n = next(iter(gates.values())).shape[1]
    fig, axes = style.figure(1, 3, width=11.0, height=3.2, sharey=True)
    width = 0.8 / len(config.INTENT_CLASSES)
    x = np.arange(n)
    for ax, task, letter in zip(axes[0], TASKS, "abc"):
        g = gates[task]
        for k, name in enumerate(config.INTENT_CLASSES):
            rows = y == k
            if rows.any():
                ax.bar(x + (k - 1) * width, g[rows].mean(axis=0), width, color=style.CLASS_COLOURS[name],
                       label=f"{name} ({int(rows.sum())} window{'' if rows.sum() == 1 else 's'})")
        ax.axhline(1.0 / n, color="k", ls=":", lw=0.8, label=f"uniform 1/{n}")
        ax.set_xticks(x, [str(i + 1) for i in x])
        ax.set_xlabel("expert")
        style.panel_label(ax, letter, style.TASK_LABELS[task])
    axes[0][0].set_ylabel("mean gate weight")
    axes[0][-1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0))
    fig.suptitle(f"TMMOE gate weights on the test windows ({Path(result).stem})", fontsize=9)
    fig.tight_layout()
    return fig


def fig16_sigmas(result: Path):
    """Beyond the paper: the learned uncertainties sigma_k of eq. 16 per epoch (training: mean over the
    epoch's steps; validation: end of epoch), and where eq. 16 would put them: the square root of the
    stationary sigma^2 of the epoch's training loss (the loss itself for lon and lat, twice it for the
    intention; :func:`replication.models.loss.stationary_sigma2`), with the reported epoch marked."""
    from replication.models.loss import stationary_sigma2

    h = inputs.read_history(result)
    ep = _epochs(h)
    fig, axes = style.figure(1, 1, width=5.6, height=3.4)
    ax = axes[0][0]
    for task, colour in zip(TASKS, ("#4c72b0", "#dd8452", "#55a868")):
        key = f"sigma_{task}"
        if key not in h:
            raise InputError(f"history has no '{key}'", path=inputs.run_files(result).history, column=key,
                             hint="rerun the run with the current `tmmoe run`")
        ax.plot(ep, _series(h, key), "-o", ms=3, color=colour, label=f"{style.TASK_LABELS[task]}, training")
        if f"{task}_loss" in h:
            stationary = np.sqrt([stationary_sigma2(task, v) for v in _series(h, f"{task}_loss")])
            ax.plot(ep, stationary, ":", lw=1.6, color=colour,
                    label=f"{style.TASK_LABELS[task]}, eq. 16 stationary point")
    best = (json.loads(Path(result).read_text()).get("training") or {}).get("best_epoch")
    if best is not None:
        ax.axvline(best, color="0.5", lw=0.8, ls="--", label=f"reported epoch ({best})")
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("sigma (eq. 16)")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.legend(loc="best", fontsize=6)
    ax.set_title(f"task uncertainties, TMMOE {inputs.FIGURE_DURATION} s ({Path(result).stem})", loc="left")
    fig.tight_layout()
    return fig
