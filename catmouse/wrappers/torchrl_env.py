"""The env for TorchRL: ``torchrl_env(**overrides)`` -> a ``PettingZooWrapper`` with groups
``cat`` and ``mouse``.

TorchRL turns every info value into a tensor, so :class:`NumericInfos` flattens the infos first:
``reward_terms`` become ``r_<term>`` floats, ``end_reason`` an integer code (the index in
:data:`END_REASONS`, 0 while the episode runs) and booleans floats.
"""

from __future__ import annotations

from pettingzoo.utils.wrappers import BaseParallelWrapper

from catmouse.env import parallel_env
from catmouse.rules import END_REASONS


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


def torchrl_env(seed: int | None = None, device="cpu", **overrides):
    """A TorchRL ``PettingZooWrapper`` over ``parallel_env(**overrides)``, agents grouped by name
    into ``cat`` and ``mouse`` (TorchRL's default map for ``cat_0…``, ``mouse_0``)."""
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    env = NumericInfos(parallel_env(**overrides))
    return PettingZooWrapper(env, use_mask=True, categorical_actions=True, seed=seed, device=device,
                             done_on_any=True)
