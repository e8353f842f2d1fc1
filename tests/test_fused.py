"""FusedLSTM equals separate keras.layers.LSTM layers (outputs, gradients, init)."""

from __future__ import annotations

import numpy as np
import pytest

keras = pytest.importorskip("keras")
tf = pytest.importorskip("tensorflow")

from replication import config  # noqa: E402
from replication.errors import InputError  # noqa: E402
from replication.models.fused import FusedLSTM  # noqa: E402

GROUPS, UNITS, FEATURES = 12, 64, 64


def _inputs(batch=4, steps=20, features=FEATURES, label="x"):
    return config.rng("test_fused", label).normal(size=(batch, steps, features)).astype("float32")


def _separate(x, groups=GROUPS, units=UNITS):
    config.set_global_seed(config.derive_seed("test_fused", "lstms"), deterministic_ops=False)
    lstms = [keras.layers.LSTM(units) for _ in range(groups)]
    for lstm in lstms:
        lstm(x[:1])
    # Non-trivial biases (the default is zeros/ones), so the bias layout is tested too.
    gen = config.rng("test_fused", "bias")
    for lstm in lstms:
        kernel, recurrent, bias = lstm.get_weights()
        lstm.set_weights([kernel, recurrent, bias + 0.3 * gen.normal(size=bias.shape).astype("float32")])
    return lstms


@pytest.mark.parametrize("static_steps", [True, False], ids=["unrolled", "scan"])
def test_outputs_equal_separate_lstms(static_steps):
    x = _inputs()
    lstms = _separate(x)
    expected = np.stack([keras.ops.convert_to_numpy(lstm(x)) for lstm in lstms], axis=1)
    fused = FusedLSTM.from_lstms(lstms)
    inp = keras.Input((x.shape[1] if static_steps else None, FEATURES))
    model = keras.Model(inp, fused(inp))
    got = keras.ops.convert_to_numpy(model(x))
    assert got.shape == (4, GROUPS, UNITS)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-5)
    assert np.abs(expected).max() > 0.1  # not a vacuous comparison of near-zeros


def test_gradients_equal_separate_lstms():
    """d loss / d (inputs, kernel, recurrent kernel, bias) agree per group.

    Tolerance: atol 1e-5 plus rtol 1e-4. Gradients are sums over 20 steps and a
    batch; the two graphs add the three terms of z = xW + hU + b in different
    orders, so float32 rounding differs by a few ulps of the larger summands.
    """
    x = tf.constant(_inputs(label="grad"))
    lstms = _separate(x.numpy())
    fused = FusedLSTM.from_lstms(lstms)
    probe = tf.constant(config.rng("test_fused", "probe").normal(size=(4, GROUPS, UNITS)).astype("float32"))

    with tf.GradientTape(persistent=True) as tape:
        tape.watch(x)
        ref = tf.stack([lstm(x) for lstm in lstms], axis=1)
        loss_ref = tf.reduce_sum(probe * ref)
        out = fused(x)
        loss_fused = tf.reduce_sum(probe * out)
    dx_ref, dx = tape.gradient(loss_ref, x), tape.gradient(loss_fused, x)
    np.testing.assert_allclose(dx.numpy(), dx_ref.numpy(), rtol=1e-4, atol=1e-5)
    assert np.abs(dx_ref.numpy()).max() > 1e-3

    d_fused = tape.gradient(loss_fused, [fused.kernel, fused.recurrent_kernel, fused.bias])
    for g, lstm in enumerate(lstms):
        cell = lstm.cell
        d_ref = tape.gradient(loss_ref, [cell.kernel, cell.recurrent_kernel, cell.bias])
        for name, a, b in zip(("kernel", "recurrent_kernel", "bias"), d_fused, d_ref):
            np.testing.assert_allclose(a.numpy()[g], b.numpy(), rtol=1e-4, atol=1e-5,
                                       err_msg=f"group {g} {name}")


def test_fresh_layer_is_initialised_like_separate_lstms():
    config.set_global_seed(config.derive_seed("test_fused", "init"), deterministic_ops=False)
    features, units, groups = 10, 8, 5
    layer = FusedLSTM(units, groups)
    layer.build((None, None, features))
    kernel, recurrent, bias = (w.numpy() for w in (layer.kernel, layer.recurrent_kernel, layer.bias))
    limit = np.sqrt(6.0 / (features + 4 * units))  # glorot_uniform of one LSTM's (F, 4u) kernel
    assert np.abs(kernel).max() <= limit
    assert np.abs(kernel).max() > 0.8 * limit
    for g in range(groups):
        # orthogonal (u, 4u): orthonormal rows, like keras.layers.LSTM's recurrent kernel
        np.testing.assert_allclose(recurrent[g] @ recurrent[g].T, np.eye(units), atol=1e-5)
        np.testing.assert_array_equal(bias[g], np.r_[np.zeros(units), np.ones(units), np.zeros(2 * units)])
    assert not np.allclose(kernel[0], kernel[1])  # every group draws its own weights
    assert not np.allclose(recurrent[0], recurrent[1])


def test_same_seed_same_initial_weights():
    def draw():
        config.set_global_seed(7, deterministic_ops=False)
        layer = FusedLSTM(4, 3)
        layer.build((None, 5, 6))
        return [w.numpy() for w in layer.weights]

    for a, b in zip(draw(), draw()):
        np.testing.assert_array_equal(a, b)


def test_to_lstms_inverts_from_lstms():
    x = _inputs(batch=3, steps=6, features=5, label="inverse")
    fused = FusedLSTM(4, 3)
    expected = keras.ops.convert_to_numpy(fused(x))
    lstms = fused.to_lstms()
    got = np.stack([keras.ops.convert_to_numpy(lstm(x)) for lstm in lstms], axis=1)
    np.testing.assert_allclose(got, expected, atol=1e-6)
    again = FusedLSTM.from_lstms(lstms)
    for a, b in zip(again.get_weights(), fused.get_weights()):
        np.testing.assert_array_equal(a, b)


def test_config_and_keras_round_trip(tmp_path):
    layer = FusedLSTM(6, groups=3, name="experts")
    config_ = layer.get_config()
    assert (config_["units"], config_["groups"]) == (6, 3)
    assert FusedLSTM.from_config(config_).get_config() == config_
    assert (layer.units, layer.groups) == (6, 3)

    inp = keras.Input((9, 4))
    model = keras.Model(inp, keras.layers.Dense(2)(keras.layers.Flatten()(layer(inp))))
    x = _inputs(batch=5, steps=9, features=4, label="save")
    before = model.predict(x, verbose=0)
    path = tmp_path / "fused.keras"
    model.save(path)
    loaded = keras.saving.load_model(path)
    assert isinstance(loaded.get_layer("experts"), FusedLSTM)
    np.testing.assert_array_equal(loaded.predict(x, verbose=0), before)


def test_trains_one_step_in_a_functional_model():
    config.set_global_seed(config.derive_seed("test_fused", "train"), deterministic_ops=False)
    inp = keras.Input((8, 3))
    h = FusedLSTM(5, groups=4, name="experts")(inp)          # (batch, 4, 5)
    assert tuple(h.shape) == (None, 4, 5)
    model = keras.Model(inp, keras.layers.Dense(1)(keras.layers.Flatten()(h)))
    model.compile(optimizer=keras.optimizers.Adam(1e-2), loss="mse")
    x = _inputs(batch=16, steps=8, features=3, label="train")
    y = x[:, -1, :1]
    before = [w.copy() for w in model.get_layer("experts").get_weights()]
    history = model.fit(x, y, batch_size=16, epochs=1, verbose=0)
    assert np.isfinite(history.history["loss"][0])
    after = model.get_layer("experts").get_weights()
    assert all(not np.allclose(a, b) for a, b in zip(before, after))


def test_bad_conversions_raise_input_error():
    x = _inputs(batch=2, steps=3, features=5, label="bad")
    a, b = keras.layers.LSTM(4), keras.layers.LSTM(3)
    a(x), b(x)
    with pytest.raises(InputError, match=r"lstms\[1\].*units=3"):
        FusedLSTM.from_lstms([a, b])
    with pytest.raises(InputError, match="not built"):
        FusedLSTM.from_lstms([a, keras.layers.LSTM(4)])
    relu = keras.layers.LSTM(4, activation="relu")
    relu(x)
    with pytest.raises(InputError, match="non-default settings"):
        FusedLSTM.from_lstms([relu])
    with pytest.raises(InputError, match="no LSTM"):
        FusedLSTM.from_lstms([])
    with pytest.raises(InputError, match="got 1 LSTMs"):
        FusedLSTM(4, groups=2).set_weights_from_lstms([a])
    with pytest.raises(InputError, match="positive"):
        FusedLSTM(0, groups=2)
