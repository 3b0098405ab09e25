"""Views of the env for other kinds of learners.

* :class:`SingleAgentEnv` (``catmouse.wrappers.single_agent``): a ``gymnasium.Env`` that controls
  one agent while scripted policies play the others (registered as ``catmouse/<task>``, see
  :mod:`catmouse.registration`).
* :class:`Discretize` (``catmouse.wrappers.discretize``): observations to one table index.
* ``catmouse.wrappers.torchrl_env``: the TorchRL env (imported on demand: it needs torchrl).
"""

import importlib

__all__ = ["SingleAgentEnv", "Discretize"]
_HOMES = {"SingleAgentEnv": "catmouse.wrappers.single_agent", "Discretize": "catmouse.wrappers.discretize"}


def __getattr__(name):
    """Each view is imported when first asked for (PEP 562): importing ``Discretize`` (as the
    turret's learned toy does) then loads no env and no physics."""
    if name in _HOMES:
        return getattr(importlib.import_module(_HOMES[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
