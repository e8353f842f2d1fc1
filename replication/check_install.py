"""Check that the environment has exactly one TensorFlow and a working keras-tcn.

Run by ``make install``; exits non-zero with a clear message otherwise.
"""

from __future__ import annotations

import sys
from importlib import metadata


def main() -> int:
    names = {(d.metadata["Name"] or "").lower().replace("_", "-") for d in metadata.distributions()}
    tf_dists = sorted(names & {"tensorflow", "tensorflow-cpu", "tensorflow-macos", "tensorflow-intel", "tf-nightly"})
    if len(tf_dists) != 1:
        print(f"error: expected exactly one TensorFlow distribution, found {tf_dists or 'none'}. "
              "Remove the extra ones (pip uninstall ...) and rerun `make install`.", file=sys.stderr)
        return 1
    import keras
    import tcn  # noqa: F401  (keras-tcn)
    if not keras.__version__.startswith("3."):
        print(f"error: Keras 3 is required, found {keras.__version__}", file=sys.stderr)
        return 1
    print(f"install ok: {tf_dists[0]} {metadata.version(tf_dists[0])}, keras {keras.__version__}, "
          f"keras-tcn {metadata.version('keras-tcn')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
