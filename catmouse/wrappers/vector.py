"""A Gymnasium vector env over the batched simulator, for the tasks where one agent learns:
``catmouse.wrappers.vector.make_vector_env(task, num_envs, seed=0)``.

For CleanRL-style training without TorchRL: a ``gymnasium.vector.VectorEnv`` whose
``num_envs`` sub-envs are the worlds of one :class:`catmouse.envs.batched.BatchEnv` of the task (the
task's scripted agents act inside it), seen by its one learner. Spaces: the learner's single-env
spaces (:class:`catmouse.wrappers.SingleAgentEnv`) batched. Rewards are the learner's;
``terminated``/``truncated`` are the world's; an ended world restarts in the same step
(``metadata["autoreset_mode"]`` is ``AutoresetMode.SAME_STEP``): the observation returned for it
is the new episode's first, the last one of the ended episode is in ``infos["final_obs"]``
(with ``infos["_final_obs"]`` marking those worlds) and its figures in ``infos["episode"]``
(:meth:`catmouse.envs.batched.BatchEnv.pop_episodes`, one dict per ended episode).

Both cores: ``make_vector_env(task, num_envs, seed=s, workers=W)`` with ``W > 1`` steps the
worlds in ``W`` processes, ``num_envs / W`` each: the view then reads the TorchRL env
``catmouse.torchrl.make_env(task, num_envs, seed=s, workers=W)`` (TorchRL's ``ParallelEnv``
over shared memory; it needs the ``rl`` extra), with the same spaces, autoreset, infos and
seeding of the workers (:func:`catmouse.wrappers.torchrl.worker_seeds`); the same seed and ``W``
give the same run every time, not the run of ``workers=1``. Close it (``close()``) to end the
processes. ``workers=1`` (the default) is the one process, as before the option existed.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from catmouse.envs.batched import BatchEnv
from catmouse.core.rules import N_ACTIONS
from catmouse.core.validate import check_int
from catmouse.tasks import Task, get_task

__all__ = ["CatMouseVectorEnv", "make_vector_env"]


class CatMouseVectorEnv(VectorEnv):
    """The learner of a one-learner task on ``num_envs`` batched worlds (see the module docstring)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, task: Task | str, num_envs: int, seed: int | None = 0, workers: int = 1,
                 **batch_kwargs):
        task = get_task(task) if isinstance(task, str) else task
        if len(task.learners) != 1:
            raise ValueError(f"task {task.name}: {len(task.learners)} agents learn; a Gymnasium "
                             "vector env has one (use catmouse.torchrl.make_env for several)")
        check_int(None, "workers", workers, lo=1)
        self.task = task
        self.workers = workers
        """Processes that step the worlds (see the module docstring)."""
        self.batch = BatchEnv(num_envs, seed=seed, scripted=dict(task.scripted), **task.env, **batch_kwargs)
        self._parallel = None
        if workers > 1:  # the worlds live in the workers; this batch only describes them
            from catmouse.wrappers.torchrl import group_of, make_env
            self._parallel = make_env(task, num_envs, seed=seed, workers=workers, **batch_kwargs)
            self._td = None
        (self.agent,) = task.learners
        self.num_envs = num_envs
        d = self.batch.obs_sizes[self.agent]
        self.single_observation_space = spaces.Box(-1.0, 1.0, (d,), np.float32)
        if self.batch.params.discrete:
            self.single_action_space = spaces.Discrete(N_ACTIONS)
        else:
            self.single_action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._seed = seed
        if workers > 1:
            self._group = group_of(self.agent)
            self._action_shape = (num_envs, 1) + self.single_action_space.shape

    def reset(self, *, seed=None, options=None):
        """A fresh batch (seeded when `seed` is given: an int; a list takes its first entry);
        returns ``(obs, infos)``."""
        if isinstance(seed, (list, tuple)):
            seed = seed[0]
        if self._parallel is not None:
            if seed is not None:
                self._parallel.set_seed(seed)
            self._td = self._parallel.reset()
            return self._td[self._group, "observation"][:, 0].numpy().copy(), {}
        obs = self.batch.reset(seed=seed if seed is not None
                               else (self._seed if self.batch.st is None else None))
        return obs[self.agent], {}

    def step(self, actions):
        if self._parallel is not None:
            return self._step_parallel(actions)
        obs, rewards, terminated, truncated, _ = self.batch.step({self.agent: np.asarray(actions)})
        infos = {}
        done = terminated | truncated
        out = obs[self.agent]
        if done.any():
            infos["final_obs"] = out.copy()
            infos["_final_obs"] = done.copy()
            out = self.batch.reset_worlds(done)[self.agent]
            infos["episode"] = self.batch.pop_episodes()
        return out, rewards[self.agent].astype(np.float32), terminated, truncated, infos

    def _step_parallel(self, actions):
        """:meth:`step` on the workers: TorchRL's ``step_and_maybe_reset`` restarts the ended worlds."""
        import torch

        if self._td is None:
            raise ValueError("step() before reset(): call reset() first")
        g = self._group
        self._td[g, "action"] = torch.as_tensor(np.asarray(actions)).reshape(self._action_shape)
        out, self._td = self._parallel.step_and_maybe_reset(self._td)
        nxt = out["next"]

        def array(tensor):  # a copy: TorchRL may reuse the tensors' memory at the next step
            return tensor.numpy().copy()

        terminated, truncated = array(nxt["terminated"][:, 0]), array(nxt["truncated"][:, 0])
        infos = {}
        done = terminated | truncated
        if done.any():
            infos["final_obs"] = array(nxt[g, "observation"][:, 0])
            infos["_final_obs"] = done
            infos["episode"] = self._parallel.pop_episodes()
        return (array(self._td[g, "observation"][:, 0]), array(nxt[g, "reward"][:, 0, 0]), terminated,
                truncated, infos)

    def close_extras(self, **kwargs):
        """Ends the workers' processes (``workers > 1``)."""
        if self._parallel is not None and not self._parallel.is_closed:
            self._parallel.close()


def make_vector_env(task: Task | str, num_envs: int, seed: int | None = 0, workers: int = 1,
                    **batch_kwargs) -> CatMouseVectorEnv:
    """A Gymnasium vector env of a one-learner task on `num_envs` batched worlds, stepped in
    `workers` processes (see the module docstring)."""
    return CatMouseVectorEnv(task, num_envs, seed=seed, workers=workers, **batch_kwargs)
