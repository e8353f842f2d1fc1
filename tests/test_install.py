"""The package installs outside make: one TensorFlow, its own dependencies, paths outside site-packages.

The slow test builds the wheel, installs it with plain pip in a fresh venv
(from the configured index) and predicts with it from a run trained here.
"""

from __future__ import annotations

import configparser
import json
import os
import re
import shutil
import subprocess
import sys
import venv
from importlib import metadata
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from protocol_fixtures import make_data_dir
from replication import profiles
from replication.scheduling.plan import RunFiles
from replication.serving import predict
from replication.tools import check_install

ROOT = Path(__file__).resolve().parent.parent


def _requirement_names(lines) -> set[str]:
    names = set()
    for line in lines:
        line = line.strip()
        if line and not line.startswith("#"):
            names.add(re.split(r"[\s<>=!~;\[]", line, maxsplit=1)[0].lower().replace("_", "-"))
    return names


def _install_requires() -> set[str]:
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / "setup.cfg")
    return _requirement_names(cfg["options"]["install_requires"].splitlines())


def test_keras_tcn_is_a_dependency_and_needs_no_second_tensorflow():
    """pip resolves keras-tcn's own requirements: the TensorFlow it names must be ours."""
    ours = _install_requires()
    assert "keras-tcn" in ours and "keras" in ours
    tf_ours = ours & set(check_install.TENSORFLOW_DISTRIBUTIONS)
    assert len(tf_ours) == 1, tf_ours
    tcn_needs = _requirement_names(r.split(";")[0] for r in metadata.requires("keras-tcn") or [])
    tf_tcn = tcn_needs & set(check_install.TENSORFLOW_DISTRIBUTIONS)
    assert tf_tcn <= tf_ours, f"keras-tcn requires {tf_tcn}, the package {tf_ours}: pip would install both"
    assert not (ROOT / "requirements-nodeps.txt").exists()


def test_this_environment_has_exactly_one_tensorflow():
    assert len(check_install.tensorflow_distributions()) == 1
    assert check_install.main() == 0


def test_check_install_refuses_two_tensorflows(monkeypatch, capsys):
    class Dist:
        def __init__(self, name):
            self.metadata = {"Name": name}

    monkeypatch.setattr(check_install.metadata, "distributions",
                        lambda: [Dist("tensorflow"), Dist("tensorflow_cpu"), Dist("numpy")])
    assert check_install.main() == 1
    err = capsys.readouterr().err
    assert "exactly one TensorFlow" in err and "tensorflow-cpu" in err and "pip uninstall" in err


def test_check_install_names_the_gpus_it_sees(monkeypatch, capsys):
    import tensorflow as tf

    class GPU:
        name, device_type = "/physical_device:GPU:0", "GPU"

    monkeypatch.setattr(tf.config, "list_physical_devices", lambda kind=None: [GPU()] if kind == "GPU" else [])
    assert check_install.main() == 0
    assert "devices: CPU and 1 GPU (/physical_device:GPU:0; CUDA " in capsys.readouterr().out


def test_the_models_use_cudnn_capable_lstms():
    """Keras runs an LSTM with cuDNN on a GPU only with the default activations, no recurrent
    dropout, bias, and no unrolling: every recurrent layer of both models must be such an LSTM."""
    import keras

    from replication.models import build_lstm, build_tmmoe

    kwargs = {"num_experts": 3, "expert_units": 4, "tcn_filters": 4, "tower_units": 4}
    models = [build_tmmoe((30, 4), **kwargs), build_lstm((30, 4), encoder_units=4, tower_units=4)]
    for model in models:
        recurrent = [layer for layer in model._flatten_layers(include_self=False)
                     if ("lstm" in type(layer).__name__.lower() or isinstance(layer, keras.layers.RNN))
                     and not isinstance(layer, keras.layers.LSTMCell)]  # the cell inside each LSTM
        assert recurrent, model.name
        for layer in recurrent:
            assert type(layer) is keras.layers.LSTM, (model.name, layer.name, type(layer).__name__)
            c = layer.get_config()
            assert (c["activation"], c["recurrent_activation"]) == ("tanh", "sigmoid"), layer.name
            assert c["recurrent_dropout"] == 0 and c["use_bias"] and not c["unroll"], layer.name


@pytest.mark.e2e
def test_an_installed_package_keeps_its_data_and_results_in_the_current_directory(tmp_path):
    """Outside a checkout (no setup.cfg and Makefile beside the package) the defaults follow the cwd."""
    site = tmp_path / "site-packages"
    shutil.copytree(ROOT / "replication", site / "replication", ignore=shutil.ignore_patterns("__pycache__"))
    work = tmp_path / "work"
    work.mkdir()
    code = ("from replication import config, profiles as p; "
            "print(config.ROOT, *(p.default_dir(k, p.FAST) for k in ('data', 'results', 'figures')), sep='|')")
    env = {k: v for k, v in os.environ.items() if k not in ("DATA_DIR", "RESULTS_DIR", "FIGURES_DIR")}
    env["PYTHONPATH"] = str(site)
    out = subprocess.run([sys.executable, "-c", code], cwd=work, capture_output=True, text=True, env=env,
                         check=True).stdout.strip().split("|")
    assert out == [str(work), str(work / "data"), str(work / "results"), str(work / "figures")]
    # in the checkout, the repository's own directories
    from replication import config

    assert config.ROOT == ROOT


def test_make_install_installs_the_package_with_its_extras():
    text = (ROOT / "Makefile").read_text()
    assert "pip install --quiet -e '.[dev,sumo]'" in text
    assert "requirements-nodeps" not in text


@pytest.mark.slow
def test_the_wheel_installs_and_predicts_in_a_fresh_venv(tmp_path):
    """``pip install <wheel>`` in a fresh venv, then ``tmmoe predict`` as the run predicted itself."""
    from replication.experiments import run

    dist = tmp_path / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", str(ROOT), "-w", str(dist)],
                   check=True, capture_output=True, text=True, cwd=tmp_path)
    (wheel,) = dist.glob("tmmoe_replication-*.whl")
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    py, tmmoe = env_dir / "bin" / "python", env_dir / "bin" / "tmmoe"
    # --no-compile: the installed files are the same; Python compiles what it imports on first use
    proc = subprocess.run([str(py), "-m", "pip", "install", "--quiet", "--no-compile", str(wheel)],
                          capture_output=True, text=True, cwd=tmp_path, timeout=1800)
    assert proc.returncode == 0, proc.stderr[-3000:]
    work = tmp_path / "work"
    work.mkdir()
    env = {"PATH": f"{env_dir / 'bin'}:/usr/bin:/bin", "TF_CPP_MIN_LOG_LEVEL": "3", "HOME": str(tmp_path)}

    def fresh(*args):
        p = subprocess.run([*map(str, args)], capture_output=True, text=True, cwd=work, env=env, timeout=600)
        assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-3000:]
        return p.stdout

    assert "install ok: tensorflow " in fresh(py, "-m", "replication.tools.check_install")
    listed = json.loads(fresh(py, "-m", "pip", "list", "--format=json"))
    names = {d["name"].lower().replace("_", "-") for d in listed}
    assert len(names & set(check_install.TENSORFLOW_DISTRIBUTIONS)) == 1, names
    assert {"keras", "keras-tcn", "numpy", "pandas", "scikit-learn", "matplotlib"} <= names
    assert "eclipse-sumo" not in names  # an extra
    site = fresh(py, "-c", "import replication, pathlib; print(pathlib.Path(replication.__file__).parent)").strip()
    assert "site-packages" in site and not site.startswith(str(ROOT))
    data_default = "from replication import profiles as p; print(p.default_dir('data', p.FAST))"
    assert fresh(py, "-c", data_default).strip() == str(work / "data")
    assert fresh(tmmoe, "--version").startswith("tmmoe-replication ")

    # a smoke run trained by this checkout, predicted by the installed package
    data = make_data_dir(tmp_path / "data", durations=(3,), n_vehicles=24, windows=4)
    out = tmp_path / "runs" / "lstm_3s_random_f0.json"
    assert run.run_model(profiles.SMOKE, "lstm", 3, "random", 0, out=out, data_dir=data) == 0
    fresh(tmmoe, "predict", "--run", out, "--samples", data / "samples_3s.npz", "--out", work / "p.csv")
    frame = pd.read_csv(work / "p.csv")
    with np.load(RunFiles.of(out).predictions) as z:
        rows = frame.iloc[z["sample_index"]]
        np.testing.assert_allclose(rows[list(predict.LON_COLUMNS)], z["lon_pred"], atol=1e-4)
        np.testing.assert_allclose(rows[list(predict.LAT_COLUMNS)], z["lat_pred"], atol=1e-4)
        np.testing.assert_allclose(rows[list(predict.PROBABILITY_COLUMNS)], z["intent_prob"], atol=1e-4)
