"""The run's checkpoint is swapped in whole: a kill while it is written leaves the previous one."""

from __future__ import annotations

import json

import numpy as np

from replication.scheduling import checkpoint


def _model():
    import keras

    model = keras.Sequential([keras.Input((3,)), keras.layers.Dense(2)])
    model.compile(optimizer="adam", loss="mse")
    model(np.zeros((1, 3), np.float32))
    return model


def test_every_checkpoint_is_complete_and_replaces_the_previous_one(tmp_path):
    backup = tmp_path / "backup"
    cb = checkpoint.backup_and_restore(backup)
    cb.set_model(_model())
    for epoch in (1, 2):
        cb._current_epoch = epoch
        cb._save_model()
        assert sorted(p.name for p in backup.iterdir()) == ["latest.weights.h5", "training_metadata.json"]
        assert json.loads((backup / "training_metadata.json").read_text())["epoch"] == epoch
        assert sorted(p.name for p in tmp_path.iterdir()) == ["backup"]     # no .new / .old left


def test_recover_drops_a_half_written_checkpoint_and_restores_one_left_mid_swap(tmp_path):
    backup, new, old = tmp_path / "backup", tmp_path / "backup.new", tmp_path / "backup.old"
    new.mkdir()
    (new / "latest.weights.h5").write_bytes(b"\x89HDF truncated")
    old.mkdir()
    (old / "training_metadata.json").write_text('{"epoch": 3}')
    checkpoint.recover(backup)            # killed between the two renames: backup/ is gone
    assert not new.exists() and not old.exists()
    assert json.loads((backup / "training_metadata.json").read_text())["epoch"] == 3
    old.mkdir()
    (old / "training_metadata.json").write_text('{"epoch": 2}')
    checkpoint.recover(backup)            # killed after the swap, before removing the old one
    assert not old.exists() and json.loads((backup / "training_metadata.json").read_text())["epoch"] == 3
