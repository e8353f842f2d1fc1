"""The Keras callback of a run: the epoch log, the per-epoch test evaluation, early stopping."""

from __future__ import annotations

import time
from pathlib import Path

import keras

from replication import io
from replication.errors import InputError
from replication.experiments import metrics
from replication.experiments.stopping import best_entry, epoch_line


def _rounded_logs(logs: dict) -> dict:
    return {k: metrics.rounded(v) for k, v in sorted(logs.items())}


class ProtocolLog(keras.callbacks.Callback):
    """Logs every epoch, evaluates the test set after it, saves the best weights, stops on a plateau.

    Everything it needs to resume lives in ``state_dir`` (``log.json``, ``best.weights.h5``), so
    early stopping continues correctly after an interruption.

    Args:
        state_dir: the run's ``X.partial/`` folder.
        x_test, y_test: the test set, evaluated after every epoch (paper, Fig. 10: "In each epoch,
            the loss function is computed independently for the test set"); ``x_test`` ``None``:
            not per epoch. It never selects weights.
        batch_size: the test evaluation's batch.
        patience: stop after this many epochs without a decrease of the stopping score by more
            than ``min_delta`` (:func:`~replication.experiments.stopping.best_entry`); ``None``
            trains every epoch.
        name, epochs: with ``name``, every epoch prints one line naming the run (epoch k of
            ``epochs``), so that the interleaved output of parallel runs stays readable.
    """

    def __init__(self, state_dir: Path, x_test, y_test, batch_size: int, patience: int | None,
                 min_delta: float = 0.0, name: str | None = None, epochs: int | None = None):
        super().__init__()
        self.state_dir = Path(state_dir)
        self.x_test, self.y_test, self.batch_size = x_test, y_test, batch_size   # the per-epoch test evaluation
        self.patience, self.min_delta = patience, min_delta                      # early stopping
        self.name, self.epochs = name, epochs                                    # the progress line
        self.log_path = self.state_dir / "log.json"
        self.best_path = self.state_dir / "best.weights.h5"
        self.entries: list[dict] = []
        self.epoch_seconds: list[float] = []
        self.stopped_on_plateau = False
        self._started = None

    @property
    def best(self) -> dict | None:
        return best_entry(self.entries, self.min_delta)

    @property
    def stopped(self) -> str:
        """Why training ended: ``plateau`` (early stopping), ``cap`` (the epoch limit with early
        stopping on) or ``fixed`` (all epochs, as the paper trains)."""
        if self.stopped_on_plateau:
            return "plateau"
        return "fixed" if self.patience is None else "cap"

    def on_train_begin(self, logs=None):
        if self.log_path.exists():
            log = io.read_json(self.log_path, rebuild="the same `tmmoe run` after deleting "
                               f"{self.state_dir} (the run then starts over)")
            if not isinstance(log, dict) or not isinstance(log.get("entries"), list):
                raise InputError("is not a training log (no list of entries)", path=self.log_path,
                                 hint=f"delete {self.state_dir} and rerun; the run then starts over")
            self.entries = log["entries"]

    def on_epoch_begin(self, epoch, logs=None):
        # BackupAndRestore resumes at ``epoch``; forget anything logged after it.
        self.entries = [e for e in self.entries if e["epoch"] < epoch]
        self._started = time.perf_counter()

    def on_epoch_end(self, epoch, logs=None):
        logs = logs if logs is not None else {}
        test = ({} if self.x_test is None else
                self.model.evaluate(self.x_test, self.y_test, batch_size=self.batch_size, verbose=0,
                                    return_dict=True))
        entry = {"epoch": epoch, "learning_rate": metrics.rounded(float(self.model.optimizer.learning_rate)),
                 **_rounded_logs(logs), **_rounded_logs({f"test_{k}": v for k, v in test.items()})}
        self.entries.append(entry)
        best = self.best
        if best is not None and best["epoch"] == epoch and self.patience is not None:
            with io.atomic_path(self.best_path, suffix=".weights.h5") as tmp:
                self.model.save_weights(tmp)
        io.write_json(self.log_path, {"entries": self.entries})
        self.epoch_seconds.append(time.perf_counter() - self._started)
        if self.name is not None:
            print(epoch_line(self.name, entry, best, self.epochs, self.epoch_seconds[-1]), flush=True)
        if self.patience is not None and best is not None and epoch - best["epoch"] >= self.patience:
            self.model.stop_training = True
            self.stopped_on_plateau = True
        logs.update({f"test_{k}": v for k, v in test.items()})
