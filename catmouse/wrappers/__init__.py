"""Views of the env for other kinds of learners.

* :class:`SingleAgentEnv` (``catmouse.wrappers.single_agent``): a ``gymnasium.Env`` that controls
  one agent while scripted policies play the others (registered as ``catmouse/...-v0``, see
  :mod:`catmouse.registration`).
* :class:`Discretize` (``catmouse.wrappers.discretize``): observations to one table index.
* ``catmouse.wrappers.torchrl_env``: the TorchRL env (imported on demand: it needs torchrl).
"""

from catmouse.wrappers.discretize import Discretize
from catmouse.wrappers.single_agent import SingleAgentEnv

__all__ = ["SingleAgentEnv", "Discretize"]
