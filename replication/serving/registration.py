"""Register the package's Keras objects as soon as Keras is in the process.

A saved ``.keras`` file names its custom layers (``replication>TMMOE``,
``replication>ScaledPredictor``, keras-tcn's ``TCN``, ...), and
``keras.saving.load_model`` finds them only once their modules have been
imported. Importing :mod:`replication.models` means importing TensorFlow
(seconds, and most of a gigabyte), which ``import replication`` must not cost:
the ``tmmoe`` commands that never touch a model (``data``, ``table1``,
``--version``) import the package too.

So ``import replication`` calls :func:`install`:

* if Keras and TensorFlow are imported already, the models are imported now;
* otherwise a finder on ``sys.meta_path`` waits for the first import of
  ``keras`` or ``tensorflow`` and imports :mod:`replication.models` right after
  the outermost of the two has finished (each imports the other, and the
  registration needs both complete).

Either way, ``import replication`` followed by ``keras.saving.load_model(path)``
works in any order of imports, and costs nothing in a process without Keras.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import sys

_WATCHED = ("keras", "tensorflow")
_state = {"depth": 0, "done": False}


def register_now() -> None:
    """Import the modules that register the custom Keras objects (idempotent)."""
    if _state["done"]:
        return
    _state["done"] = True
    try:
        importlib.import_module("replication.models")
    except ImportError as exc:  # a broken install must not break `import keras` itself
        import warnings

        warnings.warn(f"replication: the custom Keras layers are not registered ({exc}); "
                      "run `python -m replication.tools.check_install`", stacklevel=2)


class _Loader(importlib.abc.Loader):
    """Delegates to the real loader; registers once the outermost watched import is complete."""

    def __init__(self, loader):
        self.loader = loader

    def create_module(self, spec):
        return self.loader.create_module(spec)

    def exec_module(self, module):
        _state["depth"] += 1
        try:
            self.loader.exec_module(module)
        finally:
            _state["depth"] -= 1
        if _state["depth"] == 0 and all(name in sys.modules for name in _WATCHED):
            _uninstall()
            register_now()

    def __getattr__(self, name):  # is_package, get_code, get_resource_reader, ...
        return getattr(self.loader, name)


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        if fullname not in _WATCHED or fullname in sys.modules:
            return None
        spec = importlib.machinery.PathFinder.find_spec(fullname, path)
        if spec is None or spec.loader is None:
            return None
        spec.loader = _Loader(spec.loader)
        return spec


_FINDER = _Finder()


def _uninstall() -> None:
    while _FINDER in sys.meta_path:
        sys.meta_path.remove(_FINDER)


def install() -> None:
    """Register now if Keras and TensorFlow are loaded, else when they are first imported."""
    if _state["done"]:
        return
    if all(sys.modules.get(name) is not None for name in _WATCHED) and _state["depth"] == 0:
        register_now()
    elif _FINDER not in sys.meta_path:
        sys.meta_path.insert(0, _FINDER)
