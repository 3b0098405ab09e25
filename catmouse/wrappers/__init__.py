"""Views of the env for other kinds of learners.

* :class:`SingleAgentEnv` (``catmouse.wrappers.single_agent``): a ``gymnasium.Env`` that controls
  one agent while scripted policies play the others (registered as ``catmouse/<task>``, see
  :mod:`catmouse.wrappers.registration`).
* ``catmouse.wrappers.torchrl_env``: the TorchRL env over one PettingZoo env; ``catmouse.wrappers.torchrl``
  (public face ``catmouse.torchrl``): the native TorchRL env over the batched env (both need torchrl).
* ``catmouse.wrappers.vector``: a ``gymnasium.vector.VectorEnv`` over the batched env.
* :class:`Discretize` (its home is ``catmouse.learning.discretize``: the table index, not a
  wrapper; importable from here too).
"""

import importlib

__all__ = ["SingleAgentEnv", "Discretize"]
_HOMES = {"SingleAgentEnv": "catmouse.wrappers.single_agent", "Discretize": "catmouse.learning.discretize"}


def __getattr__(name):
    """Each view is imported when first asked for (PEP 562): importing ``Discretize`` (as the
    turret's learned toy does) then loads no env and no physics."""
    if name in _HOMES:
        return getattr(importlib.import_module(_HOMES[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
