"""Evaluation metrics (paper, Performance Evaluation Metrics).

"classification tasks were assessed using the area under the curve (AUC) and
accuracy metrics, while regression tasks were evaluated based on the Root Mean
Squared Error (RMSE) and Mean Absolute Error (MAE)."

* intention: accuracy of the arg-max class, macro-F1 and per-class recall,
  and per-class one-vs-rest ROC AUC (scikit-learn), keyed by
  ``config.INTENT_CLASSES``;
* longitudinal and lateral position: RMSE and MAE in metres over all samples
  and all 30 steps of the 3 s horizon, plus the RMSE at each horizon step.

All numbers are rounded to :data:`DIGITS` decimals so that result files are
byte-identical across identical runs.
"""

from __future__ import annotations

import numpy as np

from replication import config

DIGITS = 6


def rounded(x: float | None) -> float | None:
    """``x`` rounded to :data:`DIGITS` decimals (``None`` and NaN -> ``None``)."""
    if x is None or not np.isfinite(x):
        return None
    return round(float(x), DIGITS)


def intention_metrics(y_true: np.ndarray, prob: np.ndarray) -> dict:
    """Accuracy and per-class ROC AUC.

    Args:
        y_true: (N,) int class index (0 LK, 1 LCL, 2 LCR).
        prob: (N, 3) class probabilities.

    Returns:
        ``{"acc", "macro_f1", "recall": {class: ...}, "auc": {class: ...}}``;
        a class absent from ``y_true`` has recall ``None`` and is left out
        of the macro-F1; it (or the only class present) has AUC ``None``.
    """
    from sklearn.metrics import roc_auc_score

    y_true = np.asarray(y_true, dtype=np.int64)
    prob = np.asarray(prob, dtype=np.float64)
    pred = prob.argmax(axis=1)
    acc = float(np.mean(pred == y_true))
    auc, recall, f1 = {}, {}, []
    for c, name in enumerate(config.INTENT_CLASSES):
        positive = y_true == c
        auc[name] = (rounded(roc_auc_score(positive, prob[:, c]))
                     if 0 < positive.sum() < len(y_true) else None)
        tp = int(np.sum(positive & (pred == c)))
        recall[name] = rounded(tp / positive.sum()) if positive.any() else None
        if positive.any():
            f1.append(2 * tp / (2 * tp + np.sum(~positive & (pred == c)) + np.sum(positive & (pred != c))))
    return {"acc": rounded(acc), "macro_f1": rounded(np.mean(f1)) if f1 else None,
            "recall": recall, "auc": auc}


def trajectory_metrics(y_true: np.ndarray, y_pred: np.ndarray) -> dict:
    """RMSE and MAE in metres over the horizon and the RMSE per step.

    Args:
        y_true, y_pred: (N, 30) positions in metres.

    Returns:
        ``{"rmse": float, "mae": float, "rmse_per_step": [30 floats]}``.
    """
    err = np.asarray(y_pred, np.float64) - np.asarray(y_true, np.float64)
    return {
        "rmse": rounded(np.sqrt(np.mean(err ** 2))),
        "mae": rounded(np.mean(np.abs(err))),
        "rmse_per_step": [rounded(v) for v in np.sqrt(np.mean(err ** 2, axis=0))],
    }


def evaluate(y_intent=None, prob=None, y_lon=None, lon=None, y_lat=None, lat=None) -> dict:
    """All metrics for the tasks that are given: ``{"intent", "lon", "lat"}``."""
    out = {}
    if prob is not None:
        out["intent"] = intention_metrics(y_intent, prob)
    if lon is not None:
        out["lon"] = trajectory_metrics(y_lon, lon)
    if lat is not None:
        out["lat"] = trajectory_metrics(y_lat, lat)
    return out
