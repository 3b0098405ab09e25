"""A Gymnasium single-agent view of the catmouse env: one agent learns, scripted policies play
the others (SPEC §3).

``SingleAgentEnv(agent="mouse_0", opponents={"cat_0": "stalker"}, **env_overrides)`` is a
``gymnasium.Env`` whose observation and action spaces are the controlled agent's in the
underlying :class:`catmouse.env.CatMouseEnv`. Each ``step(action)`` is one env step: the
opponents' actions come from their scripted policies (through
:class:`catmouse.behaviours.ScriptedDriver`, which also feeds the cats' interest to the env).

## Arguments
* ``agent``: the controlled agent (``"mouse_0"`` or ``"cat_i"``).
* ``opponents``: ``{agent: spec}`` for every other agent; a spec is a behaviour name
  (:data:`catmouse.behaviours.SCRIPTED_CATS` for cats, :data:`~catmouse.behaviours.SCRIPTED_TOYS`
  for the toy), a policy class (built as ``cls(config, agent, **params)``) or a ready policy.
  Default: ``"stalker"`` for every cat when the toy is controlled, ``"random_walk"`` for the toy
  when a cat is.
* ``opponent_params``: ``{agent: {param: value}}`` for the named or class specs.
* ``config`` / ``**env_overrides``: as for :func:`catmouse.env.parallel_env`; ``render_mode`` too.

## Spaces, rewards, episode end
Observation and action space: the controlled agent's (see :class:`catmouse.env.CatMouseEnv`).
Reward: the controlled agent's reward. ``terminated``/``truncated``: the env's for that agent
(``caught``, ``cat_tired``, ``bump``, ``abandoned`` / ``time_limit``). ``info``: the controlled
agent's info (``reward_terms``, ``end_reason``, …) plus ``"others"``: every other agent's info.

## Seeding
``reset(seed=s)`` seeds the env and the opponents (their generators are spawned from ``s``, see
:class:`~catmouse.behaviours.ScriptedDriver`); the same seed and actions give the same episode.

## Example
The toy learns against the default stalking cat; a seeded reset and one step (action 4 keeps the
velocity level):

>>> env = SingleAgentEnv(agent="mouse_0")
>>> obs, info = env.reset(seed=0)
>>> obs.shape, env.action_space
((16,), Discrete(9))
>>> obs, reward, terminated, truncated, info = env.step(4)
>>> type(reward).__name__, terminated, truncated
('float', False, False)

## Version History
* v0: initial release.
"""

from __future__ import annotations

import gymnasium as gym

from catmouse.behaviours.driver import make_policy
from catmouse.envs.single import CatMouseEnv

__all__ = ["SingleAgentEnv", "make_policy"]


class SingleAgentEnv(gym.Env):
    __doc__ = __doc__

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 10}

    def __init__(self, agent: str = "mouse_0", opponents: dict | None = None,
                 opponent_params: dict | None = None, config=None, render_mode=None, **env_overrides):
        from catmouse.behaviours import ScriptedDriver
        if render_mode is not None:
            env_overrides["render_mode"] = render_mode
        self.par_env = CatMouseEnv(config, **env_overrides)
        cfg = self.par_env.config
        if agent not in cfg.agents:
            raise ValueError(f"SingleAgentEnv: agent={agent!r} is not one of {cfg.agents}")
        self.agent = agent
        others = [a for a in cfg.agents if a != agent]
        if opponents is None:
            opponents = {a: ("stalker" if a in cfg.cats else "random_walk") for a in others}
        if not isinstance(opponents, dict):
            raise ValueError(f"SingleAgentEnv: opponents={opponents!r} must be a dict {{agent: spec}}")
        missing = [a for a in others if a not in opponents]
        extra = [a for a in opponents if a not in others]
        if missing or extra:
            raise ValueError(f"SingleAgentEnv: opponents must give exactly the agents {others} "
                             f"(missing {missing}, unexpected {extra})")
        opponent_params = dict(opponent_params or {})
        for a in opponent_params:
            if a not in others:
                raise ValueError(f"SingleAgentEnv: opponent_params[{a!r}]: not an opponent")
        policies = {a: make_policy(cfg, a, opponents[a], opponent_params.get(a)) for a in others}
        self.driver = ScriptedDriver(self.par_env, policies)
        self.config = cfg
        self.render_mode = cfg.render_mode
        self.observation_space = self.par_env.observation_space(agent)
        self.action_space = self.par_env.action_space(agent)
        self.metadata = dict(self.metadata, render_fps=int(round(cfg.control_hz)))

    @property
    def policies(self) -> dict:
        return self.driver.policies

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is None and self.driver.last_obs is None:
            # first reset without a seed: draw one from the Gymnasium RNG so env and opponents agree
            seed = int(self.np_random.integers(2 ** 31))
        obs, infos = self.driver.reset(seed=seed, options=options)
        return obs[self.agent], self._info(infos)

    def step(self, action):
        obs, rewards, terms, truncs, infos = self.driver.step({self.agent: action})
        a = self.agent
        return obs[a], float(rewards[a]), bool(terms[a]), bool(truncs[a]), self._info(infos)

    def _info(self, infos):
        out = dict(infos[self.agent])
        out["others"] = {b: i for b, i in infos.items() if b != self.agent}
        return out

    def render(self):
        return self.par_env.render()

    def close(self):
        self.par_env.close()

    @property
    def world(self):
        """The live :class:`catmouse.core.state.WorldState`."""
        return self.par_env.world
