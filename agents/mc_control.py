"""Every-visit Monte Carlo control with an ε-soft policy: ``--algo mc_control``.

What the authors' public code actually runs (Crista2019/Cat_And_mouse ``main.py``,
``control_func``): each agent keeps a Q table and, after every episode, walks the episode
backwards with ``G ← γ · G + r_t`` and sets Q(s_t, a_t) to the mean of every return that followed
a visit of (s_t, a_t) (every visit counts, incrementally: ``N += 1; Q += (G − Q) / N``). The
policy is ε-soft around the greedy action: probability 1 − ε + ε/9 for argmax Q(s, ·) and ε/9
for each other action, i.e. ε-greedy with a uniform draw over all 9 actions; ε = 0.1 and
γ = 0.99 as in the code, fixed (no decay).

Differences from the authors' code, on purpose: their episode tuples pair each action with the
position *after* it and drop the last step (whose reward is the string ``"done"``); here
(s_t, a_t, r_t+1) is the standard triple and the last step's reward counts. As in their code, an
episode cut at the time limit is treated as complete (returns are not bootstrapped).
"""

from __future__ import annotations

from dataclasses import dataclass

from agents.tabular import (N_ACTIONS, VECTORS, TabularConfig, TabularLearner, _check, epsilon_greedy,
                            new_table)


@dataclass
class MCControlConfig(TabularConfig):
    """Arguments of every-visit Monte Carlo control (``--set name=value``): these, and those of
    :class:`agents.tabular.TabularConfig` (γ 0.99 and Q initialised to 0, as in the authors' code)."""

    epsilon: float = 0.1
    """ε of the ε-soft policy (the authors' code: 0.1), fixed."""

    def validate(self) -> None:
        o = "MCControlConfig"
        _check(o, "epsilon", self.epsilon, 0.0, 1.0)
        super().validate()


class MCControl(TabularLearner):
    Config = MCControlConfig
    extra_tables = ("visits",)

    def __init__(self, task, config, seed):
        super().__init__(task, config, seed)
        self.visits = [new_table(d.n, 0.0) for d in self.disc]
        self.episode = [[] for _ in self.agents]  # per learner: (s, a, r) of the running episode

    def epsilon(self, steps: int, total: int) -> float:
        return self.cfg.epsilon

    def train(self, session) -> None:
        stepper = session.stepper
        agents = self.agents
        ks = range(len(agents))
        index = [d.index for d in self.disc]
        tables = self.q
        rnd = self.rng.random
        eps = self.cfg.epsilon
        values = VECTORS if self.continuous else range(N_ACTIONS)
        while not session.done:
            # --- play one episode with the epsilon-soft policy, recording (s, a, r) per learner
            obs, _ = stepper.reset(seed=session.env_seed(session.episodes))
            S = [index[i](obs[agents[i]]) for i in ks]
            A = [epsilon_greedy(tables[i][S[i]], eps, rnd) for i in ks]
            acts = {agents[i]: values[A[i]] for i in ks}
            while True:
                obs, rew, term, trunc, _ = stepper.step(acts)
                over = term["mouse_0"] or trunc["mouse_0"]
                for i in ks:
                    a = agents[i]
                    self.episode[i].append((S[i], A[i], rew[a]))
                    if not over:
                        S[i] = index[i](obs[a])
                        A[i] = epsilon_greedy(tables[i][S[i]], eps, rnd)
                        acts[a] = values[A[i]]
                if over:
                    break
            # --- then every visit's return updates the running mean of its Q(s, a)
            self.end_of_episode()
            session.end_steps((eps,))

    def end_of_episode(self):
        """Every-visit update from the recorded episode: Q(s, a) is the mean of the returns
        that followed each visit of (s, a)."""
        gamma = self.cfg.gamma
        for i, traj in enumerate(self.episode):
            q, n = self.q[i], self.visits[i]
            g = 0.0
            for s, a, r in reversed(traj):
                g = gamma * g + r
                n[s][a] += 1.0
                q[s][a] += (g - q[s][a]) / n[s][a]
            traj.clear()


