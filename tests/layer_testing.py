"""Shared checks for custom Keras layers and models (shapes, training, saving).

    from layer_testing import run_layer_test, assert_round_trip

    run_layer_test(ExpertMixture, {}, [experts, gate], expected_output_shape=(2, 64),
                   tmp_path=tmp_path)
    assert_round_trip(model, x, tmp_path)

``run_layer_test`` checks, for one layer class and constructor arguments:
the output shape on concrete inputs; that ``get_config`` holds every
constructor argument and ``from_config(get_config())`` gives the same config;
that the layer survives ``keras.saving.serialize_keras_object`` /
``deserialize_keras_object``; one optimiser step on a model wrapping the layer
(finite loss, and its trainable weights move); and the ``.keras`` round trip
of that model (same predictions). ``assert_round_trip`` does the last check
for any model.
"""

from __future__ import annotations

import json
from pathlib import Path

import keras
import numpy as np


def _as_list(x):
    return list(x) if isinstance(x, (list, tuple)) else [x]


def _plain(config):
    """A config as its JSON form (tuples become lists), for comparison."""
    return json.loads(json.dumps(config, sort_keys=True, default=str))


def _is_shape(value) -> bool:
    return isinstance(value, tuple) and all(isinstance(v, (int, type(None))) for v in value)


def _flat_numpy(outputs) -> list[np.ndarray]:
    return [np.asarray(keras.ops.convert_to_numpy(o)) for o in keras.tree.flatten(outputs)]


def assert_round_trip(model: keras.Model, x, tmp_path: str | Path, atol: float = 0.0) -> keras.Model:
    """Save ``model`` as ``.keras``, reload it, and check config and predictions.

    Args:
        model: a built model.
        x: an input batch accepted by ``model.predict``.
        tmp_path: a directory for the file.
        atol: tolerated absolute difference of the predictions (0: identical).

    Returns:
        The reloaded model.
    """
    path = Path(tmp_path) / f"{model.name}.keras"
    before = _flat_numpy(model.predict(x, verbose=0))
    model.save(path)
    loaded = keras.saving.load_model(path)
    assert type(loaded) is type(model), (type(loaded), type(model))
    assert _plain(loaded.get_config()) == _plain(model.get_config())
    after = _flat_numpy(loaded.predict(x, verbose=0))
    assert len(before) == len(after)
    for b, a in zip(before, after):
        np.testing.assert_allclose(a, b, rtol=0, atol=atol)
    assert len(loaded.weights) == len(model.weights)
    for w_loaded, w in zip(loaded.weights, model.weights):
        np.testing.assert_array_equal(keras.ops.convert_to_numpy(w_loaded), keras.ops.convert_to_numpy(w))
    return loaded


def run_layer_test(layer_cls, init_kwargs: dict, input_data, expected_output_shape=None,
                   tmp_path: str | Path | None = None, expect_trainable_weights: bool | None = None):
    """Run the standard checks on ``layer_cls(**init_kwargs)``.

    Args:
        layer_cls: the layer class.
        init_kwargs: constructor arguments.
        input_data: a NumPy array or a list of arrays (the layer's inputs, with
            a batch axis).
        expected_output_shape: a shape tuple, or for several outputs a list of
            shape tuples in ``keras.tree.flatten`` order (dicts: sorted keys);
            ``None`` skips the check.
        tmp_path: directory for the ``.keras`` round trip; ``None`` skips it.
        expect_trainable_weights: if given, assert whether the layer has any.

    Returns:
        The layer instance that was called on ``input_data``.
    """
    layer = layer_cls(**init_kwargs)
    output = layer(input_data)

    # --- output shapes (eager and symbolic agree)
    shapes = [tuple(o.shape) for o in keras.tree.flatten(output)]
    if expected_output_shape is not None:
        if _is_shape(expected_output_shape):
            expected = [tuple(expected_output_shape)]
        else:
            expected = [tuple(s) for s in expected_output_shape]
        assert shapes == expected, f"{layer_cls.__name__}: output shapes {shapes}, expected {expected}"
    inputs_list = _as_list(input_data)
    symbolic_inputs = [keras.Input(shape=np.shape(a)[1:], dtype=str(np.asarray(a).dtype)) for a in inputs_list]
    symbolic_layer = layer_cls(**init_kwargs)
    symbolic_out = symbolic_layer(symbolic_inputs if isinstance(input_data, (list, tuple)) else symbolic_inputs[0])
    symbolic_shapes = [tuple(o.shape)[1:] for o in keras.tree.flatten(symbolic_out)]
    assert symbolic_shapes == [s[1:] for s in shapes], (symbolic_shapes, shapes)

    # --- config: every constructor argument, and a faithful round trip
    config = layer.get_config()
    for key in init_kwargs:
        assert key in config, f"{layer_cls.__name__}.get_config() lacks constructor argument {key!r}"
    clone = layer_cls.from_config(config)
    assert _plain(clone.get_config()) == _plain(config)
    revived = keras.saving.deserialize_keras_object(keras.saving.serialize_keras_object(layer))
    assert type(revived) is layer_cls and _plain(revived.get_config()) == _plain(config)

    if expect_trainable_weights is not None:
        assert bool(layer.trainable_weights) == expect_trainable_weights

    # --- one training step on a model around the layer
    model = keras.Model(symbolic_inputs if isinstance(input_data, (list, tuple)) else symbolic_inputs[0],
                        symbolic_out)
    predictions = model.predict(input_data, verbose=0)
    targets = keras.tree.map_structure(lambda p: np.random.default_rng(0).normal(size=np.shape(p)).astype("float32"),
                                       predictions)
    model.compile(optimizer=keras.optimizers.SGD(learning_rate=0.1), loss="mse")
    before = [keras.ops.convert_to_numpy(w).copy() for w in model.trainable_weights]
    loss = model.train_on_batch(input_data, targets)
    assert np.all(np.isfinite(keras.tree.flatten(loss))), loss
    if before:
        after = [keras.ops.convert_to_numpy(w) for w in model.trainable_weights]
        assert any(not np.array_equal(b, a) for b, a in zip(before, after)), "no trainable weight moved"

    # --- .keras round trip of the trained model
    if tmp_path is not None:
        assert_round_trip(model, input_data, tmp_path)
    return layer
