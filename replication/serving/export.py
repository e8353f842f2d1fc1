"""Serving a trained model: SavedModel export and a low-overhead predictor.

An ADAS-style caller predicts one window at a time. ``model.predict`` builds a
data pipeline and a step loop on every call (tens of milliseconds), and an eager
``model(x)`` dispatches every op from Python; both are far above the 2 ms
goal. A ``tf.function`` with a fixed input signature is traced once and then
runs the whole graph in one call (see ``docs/performance.md`` for the
measured paths).

    predictor = Predictor(model)            # XLA-compiled for (1, T, F)
    out = predictor(window)                 # window (T, F) -> {"intent": (3,), "lon": (30,), "lat": (30,)}
    export_for_serving(model, "results/serving/tmmoe")   # SavedModel, signature `serve`
    served = load_served("results/serving/tmmoe")        # no replication code needed to call it
    served.serve(x)                                         # dict of tensors, x (batch, T, F) float32

TensorFlow is imported inside the functions only (``tmmoe bench`` imports this
module).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from replication.errors import InputError


def _window_shape(model) -> tuple[int, int]:
    shape = tuple(model.inputs[0].shape)[1:] if getattr(model, "inputs", None) else None
    if shape is None or len(shape) != 2 or None in shape:
        raise InputError(f"the model's input shape {shape} is not a fixed (T, F)", column="model",
                         hint="build the model with build_tmmoe((T, F)) or build_lstm((T, F))")
    return int(shape[0]), int(shape[1])


def compiled_call(model, batch_size: int | None = None, jit_compile: bool = False):
    """``model(x, training=False)`` as a ``tf.function`` with a fixed signature.

    Args:
        model: a built functional model with input ``(batch, T, F)``.
        batch_size: fixed batch size of the signature, or ``None`` (any).
        jit_compile: compile the graph with XLA.

    Returns:
        A callable ``x (batch, T, F) float32 -> dict of tf.Tensor``, traced
        once on first call.
    """
    import tensorflow as tf

    steps, features = _window_shape(model)
    spec = tf.TensorSpec((batch_size, steps, features), tf.float32, name="window")

    @tf.function(input_signature=[spec], jit_compile=jit_compile, reduce_retracing=True)
    def call(x):
        return model(x, training=False)

    return call


class Predictor:
    """Single-window prediction with one graph call and no per-call pipeline.

    Args:
        model: a built model ``(batch, T, F) -> {"intent", "lon", "lat"}``.
        jit_compile: compile with XLA (default; 4-10x faster at batch 1 on
            CPU than the plain graph, see ``docs/performance.md``).

    Call with one window ``(T, F)`` (or ``(1, T, F)``); returns a dict of
    NumPy arrays without the batch axis: ``intent`` (3,), ``lon`` (30,),
    ``lat`` (30,).
    """

    def __init__(self, model, jit_compile: bool = True):
        self.model = model
        self.jit_compile = jit_compile
        self.steps, self.features = _window_shape(model)
        self._call = compiled_call(model, batch_size=1, jit_compile=jit_compile)
        self._call(np.zeros((1, self.steps, self.features), np.float32))  # trace now, not on first use

    def __call__(self, window) -> dict:
        x = np.asarray(window, dtype=np.float32)
        if x.ndim == 2:
            x = x[None]
        if x.shape != (1, self.steps, self.features):
            raise InputError(f"window of shape {tuple(np.shape(window))} does not match the model's "
                             f"({self.steps}, {self.features})", column="window",
                             hint="pass one (T, F) window in the model's feature order")
        if not np.isfinite(x).all():
            raise InputError("window contains NaN or infinite values", column="window",
                             hint="normalise the features as in training and fill gaps first")
        return {key: value.numpy()[0] for key, value in self._call(x).items()}


def export_for_serving(model, path: str | Path, verbose: bool = False) -> Path:
    """Export ``model``'s forward pass as a TensorFlow SavedModel at ``path``.

    Uses Keras 3 ``model.export(format="tf_saved_model")`` (an
    ``ExportArchive``) with a ``(None, T, F)`` float32 signature named
    ``serve``. The directory is written beside ``path`` under a temporary name
    and renamed into place, so an interrupted export leaves the old one.

    Returns:
        ``path``.
    """
    import tensorflow as tf

    steps, features = _window_shape(model)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    old = None
    try:
        target = tmp / "saved_model"
        model.export(target, format="tf_saved_model", verbose=verbose,
                     input_signature=[tf.TensorSpec((None, steps, features), tf.float32, name="window")])
        if path.exists():
            old = path.with_name(f".{path.name}.old")
            shutil.rmtree(old, ignore_errors=True)
            os.replace(path, old)
        os.replace(target, path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    return path


def load_served(path: str | Path):
    """Load a SavedModel written by :func:`export_for_serving`.

    Returns:
        The loaded object; call ``loaded.serve(x)`` with ``x`` ``(batch, T, F)``
        float32 (keep the object alive while calling ``serve``: it owns the
        variables).
    """
    import tensorflow as tf

    path = Path(path)
    if not (path / "saved_model.pb").is_file():
        raise InputError("not a SavedModel directory (no saved_model.pb)", path=path,
                         hint="write one with replication.serving.export_for_serving(model, path)")
    return tf.saved_model.load(str(path))
