"""The environment, as users and the README import it: ``import catmouse.env``.

``catmouse.env.parallel_env(**overrides)`` (native PettingZoo ``ParallelEnv``), ``catmouse.env.env()``
(AEC) and ``catmouse.env.raw_env``; the class docstring of :class:`CatMouseEnv` is the
documentation page. The code lives in :mod:`catmouse.envs.single`; this module re-exports it.
"""

from catmouse.envs.single import CatMouseEnv, env, parallel_env, raw_env

__all__ = ["CatMouseEnv", "parallel_env", "env", "raw_env"]
