"""Check the environment: exactly one TensorFlow, Keras 3, a working keras-tcn; report the devices.

Run by ``make install`` (and by hand after ``pip install``); exits non-zero
with a clear message otherwise:

    python -m replication.tools.check_install
    install ok: tensorflow 2.21.0, keras 3.15.1, keras-tcn 3.5.6; devices: CPU (no GPU visible)
"""

from __future__ import annotations

import os
import sys
from importlib import metadata

TENSORFLOW_DISTRIBUTIONS = ("tensorflow", "tensorflow-cpu", "tensorflow-macos", "tensorflow-intel", "tf-nightly")


def _normalise(name: str) -> str:
    return name.lower().replace("_", "-")


def tensorflow_distributions() -> list[str]:
    """The installed distributions that each provide the ``tensorflow`` module."""
    names = {_normalise(d.metadata["Name"] or "") for d in metadata.distributions()}
    return sorted(names & set(TENSORFLOW_DISTRIBUTIONS))


def describe_devices(tf) -> str:
    """The devices TensorFlow sees, e.g. ``CPU (no GPU visible)`` or ``CPU and 1 GPU (...; CUDA 12.5, cuDNN 9)``."""
    gpus = tf.config.list_physical_devices("GPU")
    if not gpus:
        return "CPU (no GPU visible)"
    build = tf.sysconfig.get_build_info()
    return (f"CPU and {len(gpus)} GPU{'s' if len(gpus) > 1 else ''} ({', '.join(g.name for g in gpus)}; "
            f"CUDA {build.get('cuda_version', '?')}, cuDNN {build.get('cudnn_version', '?')})")


def main() -> int:
    tf_dists = tensorflow_distributions()
    if len(tf_dists) != 1:
        extra = [d for d in tf_dists if d != "tensorflow"]
        fix = (f"pip uninstall {' '.join(extra)} tensorflow, then pip install --force-reinstall tensorflow"
               if extra else "pip install tensorflow")
        print(f"error: expected exactly one TensorFlow distribution, found {tf_dists or 'none'} "
              f"(each installs the same `tensorflow` module over the other). Fix: {fix}, "
              "or remove .venv and rerun `make install`.", file=sys.stderr)
        return 1
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    from replication.cli import import_tensorflow_quietly

    import_tensorflow_quietly()     # TensorFlow's C++ start-up lines kept off the install's output
    import keras
    import tcn  # noqa: F401  (keras-tcn)
    import tensorflow as tf

    if not keras.__version__.startswith("3."):
        print(f"error: Keras 3 is required, found {keras.__version__}", file=sys.stderr)
        return 1
    devices = describe_devices(tf)
    print(f"install ok: {tf_dists[0]} {metadata.version(tf_dists[0])}, keras {keras.__version__}, "
          f"keras-tcn {metadata.version('keras-tcn')}; devices: {devices}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
