"""The epoch log of a run: its stopping score, the epoch whose weights are kept, its progress line.

Pure functions over the epoch entries that :class:`replication.experiments.protocol_log.ProtocolLog`
writes (one dict per epoch: Keras' logs, rounded, plus ``epoch`` and ``learning_rate``). Why the
score leaves out the intention and eq. 16's ``log sigma`` terms: docs/deviations.md and
docs/convergence.md.
"""

from __future__ import annotations

VALIDATION_KEYS = ("val_intent_loss", "val_lon_loss", "val_lat_loss")
STOPPING_KEYS = ("val_lon_loss", "val_lat_loss")


def stopping_score(entry: dict) -> float | None:
    """The early-stopping criterion of an epoch: the lon and lat validation losses, summed."""
    values = [entry.get(k) for k in STOPPING_KEYS]
    return None if any(v is None for v in values) else sum(values)


def best_entry(entries: list[dict], min_delta: float = 0.0) -> dict | None:
    """The epoch whose weights are kept: the last that improved the stopping score by more than ``min_delta``."""
    best = None
    for e in entries:
        score = stopping_score(e)
        if score is not None and (best is None or score < stopping_score(best) - min_delta):
            best = e
    return best


def epoch_line(name: str, entry: dict, best: dict | None, epochs: int | None, seconds: float) -> str:
    """One progress line of an epoch, naming its run."""
    score = stopping_score(entry)
    losses = " ".join(f"{k[4:-5]} {entry[k]:.4f}" for k in VALIDATION_KEYS if entry.get(k) is not None)
    total = f"/{epochs}" if epochs else ""
    best_text = "" if best is None else f", best epoch {best['epoch'] + 1}"
    score_text = "" if score is None else f" (score {score:.4f}{best_text})"
    return (f"run {name}: epoch {entry['epoch'] + 1}{total}, validation {losses}{score_text}, "
            f"lr {entry['learning_rate']:.3g}, {seconds:.1f} s")


def history_from_entries(entries: list[dict]) -> dict:
    """Epoch log -> ``{"epoch": [...], key: [...]}`` (one list per metric)."""
    keys = sorted({k for e in entries for k in e})
    return {k: [e.get(k) for e in entries] for k in keys}
