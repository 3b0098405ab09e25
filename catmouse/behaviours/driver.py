"""Run scripted policies in the env: :class:`ScriptedDriver`, and :func:`rollout` with the
episode metrics used by ``benchmarks/eval_scripted.py``.

Episode metrics (:data:`EPISODE_METRICS`; SPEC §5, the one place they are defined here):

* ``duration_s``: steps played × the control period (s) — the engagement time of both papers.
* ``steps``: env steps of the episode.
* ``end_reason``: ``caught``, ``cat_tired``, ``bump``, ``abandoned``, ``time_limit``.
* ``caught``: 1 when the episode ended ``caught`` (averaged: the catch rate).
* ``engaged_fraction``: the fraction of the episode's steps after which a cat was engaged
  (the env's indicator, ``infos[cat]["engaged"]``: the cat faces the toy within 45° and closes on
  it faster than 0.2 m/s, or is within 0.3 m of it while interested).
* ``engaged_s``: seconds engaged (steps engaged × the control period).
* ``bumps``: new contacts of the toy with walls or furniture (``infos["mouse_0"]["bumps"]``, summed).
* ``prohibited``: prohibited-zone events (``infos["mouse_0"]["prohibited"]``, summed over steps).
* ``return_<agent>``: the sum of the agent's rewards.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ScriptedDriver", "rollout", "EPISODE_METRICS", "policy_seeds"]

EPISODE_METRICS = ("duration_s", "steps", "end_reason", "caught", "engaged_fraction", "engaged_s", "bumps",
                   "prohibited")
"""The per-episode metrics :func:`rollout` returns (plus ``return_<agent>`` per agent)."""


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
    every agent is scripted), asks each scripted agent's policy for its action from ``env.world``,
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
            if a in env.agents:
                acts[a] = self.policies[a].act(world)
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
    """Play one episode to its end and return its metrics (see the module docstring).

    `free_policy(obs) -> {agent: action}` acts for agents without a scripted policy (none needed
    when every agent is scripted).
    """
    env = driver.env
    obs, _ = driver.reset(seed=seed, options=options)
    dt = env.config.dt
    cats = env.possible_agents[: env.config.n_cats]
    steps = engaged = bumps = prohibited = 0
    returns = dict.fromkeys(env.possible_agents, 0.0)
    reason = None
    while env.agents:
        acts = free_policy(obs) if free_policy is not None else None
        obs, rewards, _, _, infos = driver.step(acts)
        steps += 1
        for a, r in rewards.items():
            returns[a] += float(r)
        engaged += any(infos[c]["engaged"] for c in cats)
        bumps += infos["mouse_0"]["bumps"]
        prohibited += infos["mouse_0"]["prohibited"]
        reason = infos["mouse_0"]["end_reason"]
    out = {"duration_s": steps * dt, "steps": steps, "end_reason": reason, "caught": int(reason == "caught"),
           "engaged_fraction": engaged / steps if steps else 0.0, "engaged_s": engaged * dt,
           "bumps": bumps, "prohibited": prohibited}
    out.update({f"return_{a}": v for a, v in returns.items()})
    return out
