"""The uncertainty-weighted multi-task loss (eq. 16) against NumPy."""

from __future__ import annotations

import keras
import numpy as np
import pytest
import tensorflow as tf

from replication import config
from replication.models import TASKS, UncertaintyLoss


def random_batch(n: int = 12, label: str = "batch"):
    gen = config.rng("test_loss", label)
    logits = gen.normal(size=(n, 3))
    probs = np.exp(logits) / np.exp(logits).sum(axis=1, keepdims=True)
    y_true = {
        "intent": gen.integers(0, 3, size=n).astype("int64"),
        "lon": gen.normal(scale=5.0, size=(n, 30)).astype("float32"),
        "lat": gen.normal(scale=0.5, size=(n, 30)).astype("float32"),
    }
    y_pred = {
        "intent": probs.astype("float32"),
        "lon": gen.normal(scale=5.0, size=(n, 30)).astype("float32"),
        "lat": gen.normal(scale=0.5, size=(n, 30)).astype("float32"),
    }
    return y_true, y_pred


def numpy_eq16(y_true, y_pred, log_sigma):
    n = len(y_true["intent"])
    l_c = -np.mean(np.log(y_pred["intent"][np.arange(n), y_true["intent"]]))     # eq. 10
    l_r1 = np.mean((y_true["lon"].astype(float) - y_pred["lon"]) ** 2)           # eq. 11
    l_r2 = np.mean((y_true["lat"].astype(float) - y_pred["lat"]) ** 2)
    s_c, s_r1, s_r2 = (np.exp(log_sigma[t]) for t in TASKS)                      # sigmas
    total = (l_c / s_c**2 + l_r1 / (2 * s_r1**2) + l_r2 / (2 * s_r2**2)
             + np.log(s_c) + np.log(s_r1) + np.log(s_r2))                        # eq. 16
    return total, l_c, l_r1, l_r2


def set_log_sigma(layer, values):
    for task in TASKS:
        layer.log_sigma[task].assign(values[task])


@pytest.mark.parametrize("label", ["a", "b", "c"])
def test_loss_equals_eq16_in_numpy(label):
    y_true, y_pred = random_batch(label=label)
    log_sigma = dict(zip(TASKS, config.rng("test_loss", "sigma", label).normal(scale=0.7, size=3)))
    layer = UncertaintyLoss()
    set_log_sigma(layer, log_sigma)
    out = {k: float(v) for k, v in layer(y_true, y_pred).items()}
    total, l_c, l_r1, l_r2 = numpy_eq16(y_true, y_pred, log_sigma)
    assert out["intent_loss"] == pytest.approx(l_c, rel=1e-5)
    assert out["lon_loss"] == pytest.approx(l_r1, rel=1e-5)
    assert out["lat_loss"] == pytest.approx(l_r2, rel=1e-5)
    assert out["loss"] == pytest.approx(total, rel=1e-5, abs=1e-5)
    for task, sigma in layer.sigmas().items():
        assert float(sigma) == pytest.approx(np.exp(log_sigma[task]), rel=1e-6)


def test_initial_sigmas_are_one_and_positive_always():
    layer = UncertaintyLoss()
    assert {t: float(s) for t, s in layer.sigmas().items()} == {t: 1.0 for t in TASKS}
    set_log_sigma(layer, {t: -30.0 for t in TASKS})
    assert all(float(s) > 0 for s in layer.sigmas().values())


def test_gradients_reach_the_sigmas():
    y_true, y_pred = random_batch(label="grad")
    log_sigma = {"intent": 0.3, "lon": -0.2, "lat": 0.5}
    layer = UncertaintyLoss()
    set_log_sigma(layer, log_sigma)
    with tf.GradientTape() as tape:
        out = layer(y_true, y_pred)
    variables = [layer.log_sigma[t] for t in TASKS]
    grads = dict(zip(TASKS, (float(g) for g in tape.gradient(out["loss"], variables))))
    _, l_c, l_r1, l_r2 = numpy_eq16(y_true, y_pred, log_sigma)
    # d/ds [exp(-2s) L + s] = 1 - 2 exp(-2s) L ; d/ds [exp(-2s) L / 2 + s] = 1 - exp(-2s) L
    assert grads["intent"] == pytest.approx(1 - 2 * np.exp(-2 * 0.3) * l_c, rel=1e-4)
    assert grads["lon"] == pytest.approx(1 - np.exp(0.4) * l_r1, rel=1e-4)
    assert grads["lat"] == pytest.approx(1 - np.exp(-1.0) * l_r2, rel=1e-4)
    assert layer.trainable_weights and len(layer.trainable_weights) == 3


def test_loss_layer_config_round_trip():
    layer = UncertaintyLoss(initial_log_sigma=0.25, name="uncertainty")
    revived = keras.saving.deserialize_keras_object(keras.saving.serialize_keras_object(layer))
    assert isinstance(revived, UncertaintyLoss)
    assert revived.get_config() == layer.get_config()
    assert float(revived.sigmas()["lat"]) == pytest.approx(np.exp(0.25))
