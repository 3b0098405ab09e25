"""Old module paths (from before the folders) keep importing for one release, through one table.

``import catmouse.config`` finds :data:`MOVED`'s entry, warns once with a ``DeprecationWarning``
that names the new path, and binds the new module itself under the old name (so classes, pickles
and ``isinstance`` checks are the same). Installed by ``catmouse/__init__.py``; removed in 0.3.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings

MOVED = {
    "catmouse.config": "catmouse.core.config",
    "catmouse.params": "catmouse.core.params",
    "catmouse.state": "catmouse.core.state",
    "catmouse.layouts": "catmouse.core.layouts",
    "catmouse.physics": "catmouse.core.physics",
    "catmouse.pymunk_shim": "catmouse.core.pymunk_shim",
    "catmouse.sensors": "catmouse.core.sensors",
    "catmouse.rules": "catmouse.core.rules",
    "catmouse.rules_numpy": "catmouse.core.rules_numpy",
    "catmouse.observations": "catmouse.core.observations",
    "catmouse.metrics": "catmouse.core.metrics",
    "catmouse.batch": "catmouse.envs.batched",
    "catmouse.supervised": "catmouse.learning.supervised",
    "catmouse.predictor": "catmouse.learning.predictor",
    "catmouse.qtable": "catmouse.learning.qtable",
    "catmouse.wrappers.discretize": "catmouse.learning.discretize",
    "catmouse.vector": "catmouse.wrappers.vector",
    "catmouse.registration": "catmouse.wrappers.registration",
}
"""Every moved module's old dotted name -> its new one."""


class MovedModuleFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds an old name of :data:`MOVED` and loads it as the new module object."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(fullname, self)

    def create_module(self, spec):
        new = MOVED[spec.name]
        warnings.warn(f"{spec.name} moved to {new}; import it from there (the old path goes in the "
                      "next release)",
                      DeprecationWarning, stacklevel=2)  # the importer (warnings skips importlib's frames)
        module = importlib.import_module(new)
        # importlib sets module.__spec__ to this alias spec: put it back below
        spec.loader_state = module.__spec__
        return module

    def exec_module(self, module):
        module.__spec__ = module.__spec__.loader_state  # the module is already executed: keep its own spec


def install() -> None:
    """Put the finder first on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, MovedModuleFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, MovedModuleFinder())
