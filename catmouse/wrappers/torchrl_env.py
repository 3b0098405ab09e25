"""The single env for TorchRL: ``torchrl_env(**overrides)`` or ``task_torchrl_env(task)`` -> a
``PettingZooWrapper`` with groups ``cat`` and ``mouse``.

This is the route for users who wrap PettingZoo envs themselves; the native batched env,
many worlds per call, is :mod:`catmouse.torchrl`. TorchRL turns every info value into a tensor,
so :class:`NumericInfos` flattens the infos first: ``reward_terms`` become ``r_<term>`` floats,
``end_reason`` an integer code (the index in :data:`END_REASONS`, 0 while the episode runs) and
booleans floats. With ``return_state=True`` the wrapper also returns the env's global ``state``
(for centralised critics). :class:`ScriptedParallel` hides a task's scripted agents (its cat,
on the toy tasks) inside the env, so that only the learners are groups, as in the native env.
"""

from __future__ import annotations

from pettingzoo.utils.wrappers import BaseParallelWrapper

from catmouse.envs.single import parallel_env
from catmouse.core.rules import END_REASONS

__all__ = ["END_REASONS", "NumericInfos", "ScriptedParallel", "numeric_info",
           "task_torchrl_env", "torchrl_env"]


def numeric_info(info: dict) -> dict:
    out = {}
    for k, v in info.items():
        if k == "reward_terms":
            for term, x in v.items():
                out[f"r_{term}"] = float(x)
        elif k == "end_reason":
            out[k] = END_REASONS.index(v)
        else:
            out[k] = float(v)
    return out


class NumericInfos(BaseParallelWrapper):
    """A PettingZoo parallel wrapper whose infos hold numbers only."""

    def reset(self, seed=None, options=None):
        obs, infos = self.env.reset(seed=seed, options=options)
        return obs, {a: numeric_info(i) for a, i in infos.items()}

    def step(self, actions):
        obs, rew, term, trunc, infos = self.env.step(actions)
        return obs, rew, term, trunc, {a: numeric_info(i) for a, i in infos.items()}

    def state(self):
        return self.env.state()


class ScriptedParallel(BaseParallelWrapper):
    """A parallel env whose agents are only the free ones of a
    :class:`~catmouse.behaviours.ScriptedDriver`: the scripted agents act inside ``step``."""

    def __init__(self, driver):
        super().__init__(driver.env)
        self.driver = driver
        self.possible_agents = list(driver.free_agents)

    @property
    def agents(self):
        return [a for a in self.env.agents if a in self.possible_agents]

    def reset(self, seed=None, options=None):
        obs, infos = self.driver.reset(seed=seed, options=options)
        return {a: obs[a] for a in self.possible_agents}, {a: infos[a] for a in self.possible_agents}

    def step(self, actions):
        out = self.driver.step(actions)
        return tuple({a: d[a] for a in self.possible_agents} for d in out)

    def state(self):
        return self.env.state()


def torchrl_env(seed: int | None = None, device="cpu", return_state: bool = False, **overrides):
    """A TorchRL ``PettingZooWrapper`` over ``parallel_env(**overrides)``, agents grouped by name
    into ``cat`` and ``mouse`` (TorchRL's default map for ``cat_0…``, ``mouse_0``)."""
    return _wrap(NumericInfos(parallel_env(**overrides)), seed, device, return_state)


def task_torchrl_env(task, seed: int | None = None, device="cpu", return_state: bool = False, **overrides):
    """A TorchRL ``PettingZooWrapper`` over a task (a :class:`catmouse.tasks.Task` or its name)
    whose groups are its learners; its scripted agents act inside the env."""
    from catmouse.tasks import get_task
    task = get_task(task) if isinstance(task, str) else task
    env = task.make_env(**overrides)
    inner = ScriptedParallel(task.make_stepper(env)) if task.scripted else env
    return _wrap(NumericInfos(inner), seed, device, return_state)


def _wrap(env, seed, device, return_state):
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    return PettingZooWrapper(env, use_mask=True, categorical_actions=True, seed=seed, device=device,
                             done_on_any=True, return_state=return_state)
