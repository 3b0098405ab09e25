"""Tabular Q-learning, exactly Game of Cat and Mouse §3.3: ``python -m benchmarks.run --algo qlearning``.

Every learning agent (cat and toy on ``cat_and_mouse-v0``, the toy alone against a scripted cat)
has its own table over its own ``Discretize`` index and learns independently, at the same time,
from its own reward. After every env step, for each learner:

    Q(s, a) ← Q(s, a) + α · [r + γ · max_a′ Q(s′, a′) − Q(s, a)]

with ``max Q(s′, ·)`` taken as 0 when the step terminated the episode (caught, bump, abandoned,
cat tired: a terminal state's value is 0) and bootstrapped from the last observation when the
episode was only truncated at the time limit. Actions are ε-greedy (ties broken at random); ε
falls linearly from ``eps_start`` to ``eps_end`` over the first ``eps_decay`` fraction of the
training budget (set at the start of each episode) and then stays. The paper initialises Q to 0
and leaves α, γ and ε unstated; the defaults below are ours.

The evaluation plays the saved tables (``tables.npz``) greedily.
"""

from __future__ import annotations

from dataclasses import dataclass

from agents.tabular import N_ACTIONS, VECTORS, TabularConfig, TabularLearner, _check, epsilon_greedy


@dataclass
class QLearningConfig(TabularConfig):
    """Arguments of tabular Q-learning (``--set name=value``): these, and those of
    :class:`agents.tabular.TabularConfig` (γ, Q initialised to 0 as in the paper, the discretiser)."""

    alpha: float = 0.1
    """Step size α of the update."""
    eps_start: float = 1.0
    """ε at the start of training (1: uniformly random actions)."""
    eps_end: float = 0.05
    """ε after the decay."""
    eps_decay: float = 0.5
    """Fraction of the training budget (env steps) over which ε falls linearly to eps_end."""

    def validate(self) -> None:
        o = "QLearningConfig"
        _check(o, "alpha", self.alpha, 0.0, 1.0, lo_open=True)
        _check(o, "eps_start", self.eps_start, 0.0, 1.0)
        _check(o, "eps_end", self.eps_end, 0.0, 1.0)
        _check(o, "eps_decay", self.eps_decay, 0.0, 1.0, lo_open=True)
        super().validate()


class QLearning(TabularLearner):
    Config = QLearningConfig

    def __init__(self, task, config, seed):
        super().__init__(task, config, seed)
        self._alpha, self._gamma = float(config.alpha), float(config.gamma)

    def epsilon(self, steps: int, total: int) -> float:
        c = self.cfg
        frac = min(1.0, steps / max(1.0, c.eps_decay * total))
        return c.eps_start + (c.eps_end - c.eps_start) * frac

    def update(self, i, s, a, r, s2, terminal) -> None:
        """The §3.3 update of learner i's Q(s, a) after reward r and next state s2 (what the loop
        in :meth:`train` does inline)."""
        table = self.q[i]
        row = table[s]
        target = r if terminal else r + self._gamma * max(table[s2])
        row[a] += self._alpha * (target - row[a])

    def train(self, session) -> None:
        stepper = session.stepper
        agents = self.agents
        ks = range(len(agents))
        index = [d.index for d in self.disc]
        tables = self.q
        rnd = self.rng.random
        alpha, gamma = self._alpha, self._gamma
        values = VECTORS if self.continuous else range(N_ACTIONS)
        while not session.done:
            # --- a new episode: its env seed, this episode's epsilon, the first actions
            eps = self.epsilon(session.steps, session.total_steps)
            obs, _ = stepper.reset(seed=session.env_seed(session.episodes))
            S = [index[i](obs[agents[i]]) for i in ks]
            A = [epsilon_greedy(tables[i][S[i]], eps, rnd) for i in ks]
            acts = {agents[i]: values[A[i]] for i in ks}
            while True:
                obs, rew, term, trunc, _ = stepper.step(acts)
                terminal = term["mouse_0"]
                over = terminal or trunc["mouse_0"]
                # --- every learner: Q(s,a) += alpha [r + gamma max Q(s',.) - Q(s,a)], then its next action
                for i in ks:
                    a = agents[i]
                    q = tables[i]
                    s2 = index[i](obs[a])
                    row2 = q[s2]
                    m = max(row2)
                    row = q[S[i]]
                    x = A[i]
                    row[x] += alpha * ((rew[a] if terminal else rew[a] + gamma * m) - row[x])
                    S[i] = s2
                    if not over:
                        if rnd() < eps:
                            x = int(rnd() * N_ACTIONS)
                        else:
                            if row is row2:
                                m = max(row2)
                            if row2.count(m) == 1:
                                x = row2.index(m)
                            else:
                                ties = [j for j, v in enumerate(row2) if v == m]
                                x = ties[int(rnd() * len(ties))]
                        A[i] = x
                        acts[a] = values[x]
                if over:
                    break
            session.end_steps((eps,))
