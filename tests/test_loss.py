"""The uncertainty-weighted multi-task loss (eq. 16) against NumPy."""

from __future__ import annotations

import keras
import numpy as np
import pytest
import tensorflow as tf

from replication import config
from replication.models import TASKS, UncertaintyLoss
from replication.models.loss import stationary_sigma2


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
        layer.theta[task].assign(values[task] / layer.log_sigma_scale)


@pytest.mark.parametrize("label,scale", [("a", 1.0), ("b", 1.0), ("c", 1.0), ("d", 20.0)])
def test_loss_equals_eq16_in_numpy(label, scale):
    y_true, y_pred = random_batch(label=label)
    log_sigma = dict(zip(TASKS, config.rng("test_loss", "sigma", label).normal(scale=0.7, size=3)))
    layer = UncertaintyLoss(log_sigma_scale=scale)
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


@pytest.mark.parametrize("scale", [1.0, 20.0])
def test_gradients_reach_the_sigmas(scale):
    y_true, y_pred = random_batch(label="grad")
    log_sigma = {"intent": 0.3, "lon": -0.2, "lat": 0.5}
    layer = UncertaintyLoss(log_sigma_scale=scale)
    set_log_sigma(layer, log_sigma)
    with tf.GradientTape() as tape:
        out = layer(y_true, y_pred)
    variables = [layer.theta[t] for t in TASKS]
    grads = dict(zip(TASKS, (float(g) for g in tape.gradient(out["loss"], variables))))
    _, l_c, l_r1, l_r2 = numpy_eq16(y_true, y_pred, log_sigma)
    # d/ds [exp(-2s) L + s] = 1 - 2 exp(-2s) L ; d/ds [exp(-2s) L / 2 + s] = 1 - exp(-2s) L;
    # the trained variable is theta = s / scale, so d/dtheta = scale * d/ds
    assert grads["intent"] == pytest.approx(scale * (1 - 2 * np.exp(-2 * 0.3) * l_c), rel=1e-4)
    assert grads["lon"] == pytest.approx(scale * (1 - np.exp(0.4) * l_r1), rel=1e-4)
    assert grads["lat"] == pytest.approx(scale * (1 - np.exp(-1.0) * l_r2), rel=1e-4)
    assert layer.trainable_weights and len(layer.trainable_weights) == 3


def test_the_scale_lets_adam_reach_the_stationary_point():
    """Fixed task losses: Adam on the sigmas alone. At eq. 16's stationary point sigma^2 is 2 L
    (intention) and L (regression). With the literal parameterisation 300 updates at 1e-3 move
    log sigma by at most 0.3; with scale 20 the sigmas settle within 5 % of the stationary point."""
    y_true, y_pred = random_batch(n=64, label="stationary")
    y_pred = dict(y_pred, lon=y_true["lon"] + 0.3, lat=y_true["lat"] + 0.2)   # MSE 0.09 and 0.04
    reached = {}
    for scale in (1.0, 20.0):
        layer = UncertaintyLoss(log_sigma_scale=scale)
        adam = keras.optimizers.Adam(learning_rate=1e-3)
        for _ in range(300):
            with tf.GradientTape() as tape:
                out = layer(y_true, y_pred)
            variables = list(layer.theta.values())
            adam.apply_gradients(zip(tape.gradient(out["loss"], variables), variables))
        target = {t: float(stationary_sigma2(t, out[f"{t}_loss"])) for t in TASKS}
        reached[scale] = {t: float(s) ** 2 / target[t] for t, s in layer.sigmas().items()}
        moved = {t: abs(float(v)) for t, v in layer.log_sigma.items()}
        if scale == 1.0:
            assert max(moved.values()) <= 0.3 + 1e-6
    assert all(abs(r - 1) > 0.25 for r in reached[1.0].values()), reached
    assert all(abs(r - 1) < 0.05 for r in reached[20.0].values()), reached


def test_a_non_positive_scale_is_refused():
    with pytest.raises(ValueError, match="log_sigma_scale must be positive"):
        UncertaintyLoss(log_sigma_scale=0.0)


def test_loss_layer_config_round_trip():
    layer = UncertaintyLoss(initial_log_sigma=0.25, log_sigma_scale=8.0, name="uncertainty")
    revived = keras.saving.deserialize_keras_object(keras.saving.serialize_keras_object(layer))
    assert isinstance(revived, UncertaintyLoss)
    assert revived.get_config() == layer.get_config()
    assert revived.log_sigma_scale == 8.0
    assert float(revived.sigmas()["lat"]) == pytest.approx(np.exp(0.25))


# --- the diagnosis variants (docs/diagnosis.md; never the paper's TMMOE) --------------------------
def test_fixed_sigmas_give_lc_plus_half_the_regression_losses_and_never_move():
    y_true, y_pred = random_batch(label="fixed")
    _, l_c, l_r1, l_r2 = numpy_eq16(y_true, y_pred, {t: 0.0 for t in TASKS})
    layer = UncertaintyLoss(log_sigma_scale=100.0, trainable_sigmas=False)
    assert layer.trainable_weights == [] and len(layer.non_trainable_weights) == 3
    got = float(layer(y_true, y_pred)["loss"])
    assert got == pytest.approx(l_c + (l_r1 + l_r2) / 2, rel=1e-5)       # eq. 16 at sigma = 1, known answer
    # a step of Adam on the loss leaves them at 1
    opt = keras.optimizers.Adam(1e-2)
    with tf.GradientTape() as tape:
        loss = layer(y_true, y_pred)["loss"]
    assert tape.gradient(loss, layer.trainable_weights) == []
    opt.build(layer.trainable_weights)
    assert all(float(s) == 1.0 for s in layer.sigmas().values())


def test_a_bounded_sigma2_weights_its_task_by_at_most_one_over_the_bound():
    y_true, y_pred = random_batch(label="bounded")
    bound = 5e-3
    layer = UncertaintyLoss(initial_log_sigma=-5.0, min_sigma2={"intent": bound})   # log sigma -5: sigma^2 4.5e-5
    log_sigma = {"intent": 0.5 * np.log(bound), "lon": -5.0, "lat": -5.0}
    want, *_ = numpy_eq16(y_true, y_pred, log_sigma)
    assert float(layer(y_true, y_pred)["loss"]) == pytest.approx(want, rel=1e-5)     # known answer
    assert float(layer.sigmas()["intent"]) ** 2 == pytest.approx(bound, rel=1e-5)
    # above the bound the layer is eq. 16 itself
    free = UncertaintyLoss(initial_log_sigma=0.3, min_sigma2={"intent": bound})
    want, *_ = numpy_eq16(y_true, y_pred, {t: 0.3 for t in TASKS})
    assert float(free(y_true, y_pred)["loss"]) == pytest.approx(want, rel=1e-5)


def test_the_regression_tasks_only_leave_the_intention_out_of_eq16():
    y_true, y_pred = random_batch(label="regression")
    layer = UncertaintyLoss(tasks=("lon", "lat"))
    _, l_c, l_r1, l_r2 = numpy_eq16(y_true, y_pred, {t: 0.0 for t in TASKS})
    out = layer(y_true, y_pred)
    assert float(out["loss"]) == pytest.approx((l_r1 + l_r2) / 2, rel=1e-5)
    assert float(out["intent_loss"]) == pytest.approx(l_c, rel=1e-5)        # still reported
    assert [w.name for w in layer.trainable_weights] == ["log_sigma_lon", "log_sigma_lat"]


def test_the_default_layer_sums_eq16_in_the_order_it_always_did():
    """The paper's loss, bit for bit as before the variants existed (the stored runs' numbers depend on it)."""
    from keras import ops

    y_true, y_pred = random_batch(label="order")
    layer = UncertaintyLoss(initial_log_sigma=0.37, log_sigma_scale=100.0)
    l_c = float(layer(y_true, y_pred)["intent_loss"])
    l_r1, l_r2 = (float(layer(y_true, y_pred)[f"{t}_loss"]) for t in ("lon", "lat"))
    s = {t: layer.log_sigma[t] for t in TASKS}
    old = (ops.exp(-2.0 * s["intent"]) * l_c + 0.5 * ops.exp(-2.0 * s["lon"]) * l_r1
           + 0.5 * ops.exp(-2.0 * s["lat"]) * l_r2 + s["intent"] + s["lon"] + s["lat"])
    assert float(layer(y_true, y_pred)["loss"]) == float(old)


@pytest.mark.parametrize("bad", [{"tasks": ()}, {"tasks": ("speed",)}, {"min_sigma2": {"intent": 0.0}},
                                 {"min_sigma2": {"yaw": 1e-3}}])
def test_a_variant_naming_no_task_or_a_bad_bound_is_refused(bad):
    with pytest.raises(ValueError, match="tasks and min_sigma2"):
        UncertaintyLoss(**bad)


def test_the_variant_layers_round_trip_through_their_config():
    layer = UncertaintyLoss(log_sigma_scale=10.0, trainable_sigmas=False, min_sigma2={"intent": 5e-3},
                            tasks=("lon", "lat"))
    again = UncertaintyLoss.from_config(layer.get_config())
    assert (again.trainable_sigmas, again.min_sigma2, again.tasks) == (False, {"intent": 5e-3}, ("lon", "lat"))
