"""Run scripted policies in the env: :class:`ScriptedDriver`, and :func:`rollout`, which plays
one episode and returns its metrics (defined, and measured, by :mod:`catmouse.core.metrics`).
"""

from __future__ import annotations

import numpy as np

from catmouse.core.metrics import RecordEpisodeStatistics

__all__ = ["ScriptedDriver", "make_policy", "rollout", "policy_seeds"]


def make_policy(config, agent: str, spec, params: dict | None = None, what: str = "opponents"):
    """A scripted policy for `agent` from a behaviour name (of ``SCRIPTED_CATS`` for a cat, of
    ``SCRIPTED_TOYS`` for a toy), a policy class (built as ``cls(config, agent, **params)``) or a
    ready policy: the one builder behind every view that hides scripted agents (the Gymnasium
    view's opponents, ``Task.make_stepper``). `what` names the argument in the errors."""
    from catmouse.behaviours import SCRIPTED_CATS, SCRIPTED_TOYS
    params = dict(params or {})
    if isinstance(spec, str):
        table = SCRIPTED_CATS if agent in config.cats else SCRIPTED_TOYS
        if spec not in table:
            kind = "cat" if agent in config.cats else "toy"
            raise ValueError(f"{what}[{agent!r}]={spec!r}: not a scripted {kind}; one of {sorted(table)}")
        return table[spec](config, agent, **params)
    if isinstance(spec, type):
        return spec(config, agent, **params)
    if params:
        raise ValueError(f"{what}[{agent!r}]: params given for a ready policy instance")
    if not (hasattr(spec, "act") and hasattr(spec, "reset")):
        raise ValueError(f"{what}[{agent!r}]={spec!r}: must be a behaviour name, a policy "
                         "class or a policy")
    return spec


def policy_seeds(seed_seq: np.random.SeedSequence, agents) -> dict:
    """One independent generator per agent, spawned from `seed_seq` in the given agent order."""
    return {a: np.random.Generator(np.random.PCG64(s)) for a, s in zip(agents, seed_seq.spawn(len(agents)))}


class ScriptedDriver:
    """Steps `env` with scripted `policies` filling in their agents' actions.

    ``reset(seed, options)`` resets the env and every policy. Each policy gets its own generator,
    spawned (``np.random.SeedSequence``) from the episode's seed sequence: ``SeedSequence(seed)``
    when a seed is given; otherwise the next child of the driver's root sequence (itself
    ``SeedSequence(seed)`` of the last seeded reset, or fresh OS entropy before any). The same
    seed thus gives the same episode, and the env's own RNG is never touched.

    ``step(actions)`` takes the actions of the agents without a policy (``{}`` or ``None`` when
    every agent is scripted), asks each scripted agent's policy for its action from ``env.world``
    (a policy with ``observes = True``, :mod:`catmouse.behaviours.external`: from its agent's observation),
    passes each cat policy's ``interest`` (where it has one) to ``env.set_interest``, and returns
    ``env.step``'s ``(obs, rewards, terminations, truncations, infos)``.
    """

    def __init__(self, env, policies: dict):
        if not isinstance(policies, dict):
            raise ValueError(f"policies={policies!r}: must be a dict {{agent: policy}}")
        for a, p in policies.items():
            if a not in env.possible_agents:
                raise ValueError(f"policies[{a!r}]: not an agent of the env {env.possible_agents}")
            if not (hasattr(p, "act") and hasattr(p, "reset")):
                raise ValueError(f"policies[{a!r}]={p!r}: needs reset(rng) and act(x)")
            if getattr(p, "agent", a) != a:
                raise ValueError(f"policies[{a!r}] was built for agent {p.agent!r}")
        self.env = env
        self.policies = dict(policies)
        self._order = [a for a in env.possible_agents if a in self.policies]
        self._cats = set(env.possible_agents[: env.config.n_cats])
        self._root = np.random.SeedSequence()
        self.last_obs = None

    @property
    def free_agents(self) -> list:
        """The agents without a policy: the caller acts for them."""
        return [a for a in self.env.possible_agents if a not in self.policies]

    def reset(self, seed=None, options=None):
        obs, infos = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self._root = np.random.SeedSequence(int(seed))
            episode = np.random.SeedSequence(int(seed))
        else:
            episode = self._root.spawn(1)[0]
        for a, rng in policy_seeds(episode, self._order).items():
            self.policies[a].reset(rng)
        self._push_interest()
        self.last_obs = obs
        return obs, infos

    def actions(self, actions=None) -> dict:
        """The full action dict: `actions` for the free agents plus the policies' actions."""
        env = self.env
        acts = dict(actions or {})
        for a in acts:
            if a in self.policies:
                raise ValueError(f"action given for agent {a!r}, which follows a scripted policy")
        world = env.world
        for a in self._order:
            if a in env.agents:  # one that ``observes`` acts on its agent's observation, not the world
                policy = self.policies[a]
                acts[a] = policy.act(self.last_obs[a] if getattr(policy, "observes", False) else world)
        return acts

    def step(self, actions=None):
        acts = self.actions(actions)
        self._push_interest()
        out = self.env.step(acts)
        self.last_obs = out[0]
        return out

    def _push_interest(self):
        env = self.env
        for a in self._order:
            if a in self._cats:
                v = getattr(self.policies[a], "interest", None)
                if v is not None:
                    env.set_interest(a, min(max(float(v), 0.0), 1.0))


def rollout(driver: ScriptedDriver, seed=None, options=None, free_policy=None) -> dict:
    """Play one episode to its end and return its metrics (:mod:`catmouse.core.metrics`: duration,
    length, end reason, catch rate, catches, bumps, prohibited-zone events, engagement, returns).

    `free_policy(obs) -> {agent: action}` acts for agents without a scripted policy (none needed
    when every agent is scripted).
    """
    recorder = RecordEpisodeStatistics(driver)
    obs, _ = recorder.reset(seed=seed, options=options)
    while driver.env.agents:
        obs, *_ = recorder.step(free_policy(obs) if free_policy is not None else None)
    return recorder.episode
