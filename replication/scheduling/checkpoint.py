"""The run's resumable checkpoint: Keras ``BackupAndRestore``, written atomically.

Keras writes its backup in place: the weights file, then the epoch in
``training_metadata.json``. A process killed in between leaves a truncated
weights file (which cannot be loaded, so the run could never resume; with no
earlier checkpoint ``double_checkpoint`` has nothing to fall back on) or new
weights beside the previous epoch number (the run would resume from the wrong
state and end with other numbers than an uninterrupted run).

Here each checkpoint is written complete into ``backup.new/`` and then
swapped in by renames (``backup/`` -> ``backup.old/``, ``backup.new/`` ->
``backup/``), so ``backup/`` is always one whole checkpoint, and a kill in
the middle of the swap leaves the previous one in ``backup.old/``, which
:func:`recover` puts back before training resumes.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path


def recover(backup_dir: str | Path) -> None:
    """Before resuming: drop a half-written checkpoint, put back one left mid-swap."""
    backup_dir = Path(backup_dir)
    new, old = backup_dir.with_name(backup_dir.name + ".new"), backup_dir.with_name(backup_dir.name + ".old")
    shutil.rmtree(new, ignore_errors=True)
    if old.exists():
        if backup_dir.exists():
            shutil.rmtree(old)
        else:
            os.replace(old, backup_dir)


def backup_and_restore(backup_dir: str | Path):
    """A ``keras.callbacks.BackupAndRestore`` on ``backup_dir`` whose every checkpoint is atomic."""
    import keras

    backup_dir = Path(backup_dir)
    recover(backup_dir)

    class AtomicBackupAndRestore(keras.callbacks.BackupAndRestore):
        def _save_model(self):
            new = backup_dir.with_name(backup_dir.name + ".new")
            old = backup_dir.with_name(backup_dir.name + ".old")
            shutil.rmtree(new, ignore_errors=True)
            final = (self.backup_dir, self._weights_path, self._training_metadata_path)
            rel = [Path(p).relative_to(backup_dir) for p in final[1:]]
            self.backup_dir, self._weights_path, self._training_metadata_path = \
                str(new), str(new / rel[0]), str(new / rel[1])
            try:
                super()._save_model()
            finally:
                self.backup_dir, self._weights_path, self._training_metadata_path = final
            if backup_dir.exists():
                os.replace(backup_dir, old)
            os.replace(new, backup_dir)
            shutil.rmtree(old, ignore_errors=True)

    return AtomicBackupAndRestore(str(backup_dir), double_checkpoint=False)
