"""Run files are checked against the digests their result file records (scheduling/verify.py)."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

from replication import io
from replication.errors import InputError
from replication.scheduling import verify
from replication.scheduling.plan import RunFiles

pytestmark = pytest.mark.unit


def _run(tmp_path, kind="model"):
    out = tmp_path / "runs" / "tmmoe_3s_random_f0.json"
    out.parent.mkdir(parents=True)
    files = RunFiles.of(out)
    io.write_npz(files.predictions, lon_pred=np.arange(1000.0))
    io.write_json(files.history, {"epoch": [1, 2], "loss": [1.0, 0.5]})
    if kind == "model":
        with zipfile.ZipFile(files.model, "w") as zf:
            zf.writestr("config.json", json.dumps({"class_name": "X"}))
            zf.writestr("model.weights.h5", b"\0" * 5000)
    result = {"run": {"kind": kind}}
    result["files"] = verify.digests(out)
    io.write_json(out, result)
    return out, files


def test_a_run_as_written_passes(tmp_path):
    out, _ = _run(tmp_path)
    got = verify.verify_run(out)
    assert set(got["files"]) == {"predictions", "history"}


@pytest.mark.parametrize("role", ["predictions", "history"])
def test_a_cut_or_changed_companion_is_named_with_its_rebuild(tmp_path, role):
    out, files = _run(tmp_path)
    path = getattr(files, role)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError) as info:
        verify.verify_run(out)
    assert info.value.path == str(path) and "damaged" in info.value.message
    assert "`make table1` trains it again" in info.value.hint and "tmmoe_3s_random_f0.*" in info.value.hint
    path.write_bytes(data[:-1] + bytes([data[-1] ^ 1]))        # same size, one bit flipped
    with pytest.raises(InputError, match="content differs"):
        verify.verify_run(out)
    path.unlink()
    with pytest.raises(InputError, match="missing"):
        verify.verify_run(out)


def test_a_truncated_model_archive_is_named(tmp_path):
    out, files = _run(tmp_path)
    data = files.model.read_bytes()
    files.model.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError) as info:
        verify.verify_run(out)
    assert info.value.path == str(files.model) and "Keras model archive" in info.value.message
    verify.verify_run(out, model=False)                        # tables read no model: they go on


def test_a_result_without_digests_is_refused(tmp_path):
    out, _ = _run(tmp_path)
    io.write_json(out, {"run": {"kind": "model"}})
    with pytest.raises(InputError, match="records no digests"):
        verify.verify_run(out)
