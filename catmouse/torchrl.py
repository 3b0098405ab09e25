"""The TorchRL env, as users import it: ``catmouse.torchrl.make_env(task, num_envs)``.

The code (and its documentation: keys, shapes, resets) lives in :mod:`catmouse.wrappers.torchrl`;
this module re-exports it. Importing it imports torch and torchrl.
"""

from catmouse.wrappers.torchrl import CatMouseParallelEnv, CatMouseTorchEnv, group_of, make_env, worker_seeds

__all__ = ["CatMouseTorchEnv", "CatMouseParallelEnv", "make_env", "group_of", "worker_seeds"]
