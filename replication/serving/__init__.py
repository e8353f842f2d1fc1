"""Serving trained models: what a caller needs once the runs are made.

* :mod:`.export`: a signature-fixed ``tf.function`` for one window (or any batch), the SavedModel
  export and its loader (``Predictor``, ``compiled_call``, ``export_for_serving``, ``load_served``);
* :mod:`.predict`: ``tmmoe predict``, a run's model on samples or on trajectory files, in metres.

Nothing here imports TensorFlow at module level.
"""

from replication.serving.export import Predictor, compiled_call, export_for_serving, load_served

__all__ = ["Predictor", "compiled_call", "export_for_serving", "load_served"]
