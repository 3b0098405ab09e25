"""An agent driven by a given callable: a frozen learned policy as a scripted opponent.

The callable is built by whoever holds the policy (``benchmarks.crossplay`` builds one from a
run folder's final policy; catmouse imports nothing of the learners) and passed as the
behaviour's ``policy`` parameter::

    policy(obs, rng) -> actions

Args:
    obs: (N, d) float32, the agent's own observations of N worlds (the env's observation, window
        included; N = 1 in the single env).
    rng: the ``np.random.Generator`` the env gives its scripted agents (the single env: the
        policy's own, seeded per episode by ``ScriptedDriver``; the batched env: the batch's).

Returns:
    (N,) integers in 0..8 (``action_mode="discrete"``) or (N, 2) floats in [-1, 1] (continuous).

Both classes set ``observes = True``: :class:`catmouse.behaviours.ScriptedDriver` and
:class:`catmouse.envs.batched.BatchEnv` then hand them their agent's observation (what a
learner of the agent would see) instead of the world. A deterministic callable makes a
deterministic agent; an action of the wrong shape, type or range is a ``ValueError`` naming the
agent. A task names it as ``scripted={"cat_0": ("external", {"policy": fn})}``; give the
callable a ``str()`` that names what it plays (a run's ``config.json`` records it).
"""

from __future__ import annotations

import numpy as np

from catmouse.core import observations
from catmouse.core.config import EnvConfig
from catmouse.core.params import Params
from catmouse.core.rules import N_ACTIONS

__all__ = ["ExternalPolicy", "BatchExternalPolicy"]


class _External:
    """What the single and the batched external agent share: the checks of the config, the agent,
    the callable and its actions."""

    observes = True

    def _setup(self, config: EnvConfig, agent: str, policy) -> None:
        name = type(self).__name__
        if not isinstance(config, EnvConfig):
            raise ValueError(f"{name}: config={config!r} must be the env's EnvConfig")
        if agent not in config.agents:
            raise ValueError(f"{name}: agent={agent!r} is not an agent of this config {config.agents}")
        if not callable(policy):
            raise ValueError(f"{name}: policy={policy!r} must be a callable policy(obs, rng) -> actions")
        self.config, self.agent, self.policy = config, agent, policy
        self.discrete = config.action_mode == "discrete"
        index = config.agents.index(agent)
        self.obs_dim = config.obs.window * observations.obs_size(Params.of(config), index)

    def _call(self, obs, rng, n: int) -> np.ndarray:
        """The callable's actions for `obs` (n, d), checked."""
        name = type(self).__name__
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"{name}.act(rng={rng!r}): rng must be a numpy Generator")
        obs = np.asarray(obs, dtype=np.float32)
        if obs.shape != (n, self.obs_dim):
            raise ValueError(f"{name}.act: observation for {self.agent!r} has shape {obs.shape}, expected "
                             f"({n}, {self.obs_dim}); this agent acts on its observation, not on the world")
        act = np.asarray(self.policy(obs, rng))
        if self.discrete:
            in_range = act.dtype.kind in "iu" and ((act >= 0) & (act < N_ACTIONS)).all()
            if act.shape != (n,) or not in_range:
                raise ValueError(f"{name}: policy {self.policy} gave {self.agent!r} actions of shape "
                                 f"{act.shape} dtype {act.dtype}; expected ({n},) integers in 0..8")
            return act.astype(np.int64)
        if act.shape != (n, 2) or act.dtype.kind != "f" or not ((act >= -1.0) & (act <= 1.0)).all():
            raise ValueError(f"{name}: policy {self.policy} gave {self.agent!r} actions of shape {act.shape} "
                             f"dtype {act.dtype}; expected ({n}, 2) floats in [-1, 1]")
        return act.astype(np.float32)


class ExternalPolicy(_External):
    """One world: ``ExternalPolicy(config, agent, policy=fn)``, ``reset(rng)``, ``act(obs)`` (the
    agent's observation, shape (d,)) -> an int (discrete) or a float32 (2,) array."""

    def __init__(self, config: EnvConfig, agent: str = "cat_0", policy=None):
        self._setup(config, agent, policy)
        self.rng = None

    def reset(self, rng: np.random.Generator) -> None:
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"ExternalPolicy.reset(rng={rng!r}): rng must be a numpy Generator")
        self.rng = rng

    def act(self, obs):
        if self.rng is None:
            raise ValueError("ExternalPolicy: call reset(rng) before act()")
        act = self._call(np.asarray(obs, dtype=np.float32)[None], self.rng, 1)[0]
        return int(act) if self.discrete else act


class BatchExternalPolicy(_External):
    """N worlds (the batched cats' interface): ``BatchExternalPolicy(config, n_worlds, layouts,
    agent, policy=fn)``, ``reset(mask, rng)``, ``act(obs, rng)`` with the agent's observations
    (N, d) -> (N,) int64 or (N, 2) float32. ``interest`` stays 1 (no interest model)."""

    def __init__(self, config: EnvConfig, n_worlds: int, layouts: tuple = (), agent: str = "cat_0",
                 policy=None):
        self._setup(config, agent, policy)
        if isinstance(n_worlds, bool) or not isinstance(n_worlds, (int, np.integer)) or n_worlds < 1:
            raise ValueError(f"BatchExternalPolicy: n_worlds={n_worlds!r} must be a positive integer")
        self.n_worlds = int(n_worlds)
        self.interest = np.ones(self.n_worlds)

    def reset(self, mask, rng: np.random.Generator) -> None:
        mask = np.asarray(mask)
        if mask.shape != (self.n_worlds,) or mask.dtype != bool:
            raise ValueError(f"BatchExternalPolicy.reset: mask must be a ({self.n_worlds},) bool array, "
                             f"got {mask.dtype} {mask.shape}")

    def act(self, obs, rng: np.random.Generator) -> np.ndarray:
        return self._call(obs, rng, self.n_worlds)
